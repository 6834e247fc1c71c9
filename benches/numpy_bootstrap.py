#!/usr/bin/env python3
"""The baseline a user would write instead of auvnav: one bootstrap step of
the chapter's 10-state model in numpy, with the `particles` package's
(Chopin) systematic resampling, timed at N = 10^3 .. 10^6.

The step is the one `benches/particle.rs` times as `step`:
  1. propagate every particle through one IMU sample (100 Hz) with process
     noise: the same second-order scheme as src/backend/cpu/propagate.rs
     (quaternion increment, averaged gravity, Heun velocity, trapezoid
     position), float32 arrays, structure of arrays;
  2. weight by a DVL row (four beams, eq. (30)), log-domain;
  3. normalise (`particles.resampling.exp_and_normalise`: max, exp, sum, in
     float64) and resample by `particles.resampling.systematic` (numba-compiled
     inverse CDF), then gather.
If `particles` is not importable it falls back to numpy's own systematic
resampling (searchsorted) and says so.

Usage: python3 benches/numpy_bootstrap.py [--n 1000,10000,100000,1000000]
       [--reps R] [--json OUT] [--stages]
With --stages, each N's record also has `stages_ns_per_particle`: the median
ns per particle of propagate, weight, resample (normalise + systematic +
gather) and noise (the six normals alone), timed stage by stage after the
whole steps, to set beside `auvnav bench --steps 1`'s columns.
Threads: numpy's element-wise operations and its RNG are single-threaded;
OMP_NUM_THREADS / OPENBLAS_NUM_THREADS / NUMBA_NUM_THREADS change nothing
measurable here (no BLAS call), but the script reports what they were.
"""

import argparse
import json
import os
import sys
import time

import numpy as np

try:
    from particles import resampling as pres

    def systematic(W, M, rng):
        return pres.systematic(W, M=M)

    def normalise(logw):
        # the package's own log-domain normalisation, in float64: its
        # inverse_cdf has no bounds check and runs off the end of W when
        # float32-normalised weights sum to slightly less than 1
        return pres.exp_and_normalise(logw.astype(np.float64))

    RESAMPLER = "particles.resampling.systematic"
except Exception:  # pragma: no cover - fallback
    def systematic(W, M, rng):
        u = (rng.random() + np.arange(M)) / M
        return np.minimum(np.searchsorted(np.cumsum(W), u), len(W) - 1)

    def normalise(logw):
        w = np.exp(logw.astype(np.float64) - logw.max())
        return w / w.sum()

    RESAMPLER = "numpy searchsorted (particles not importable)"

F32 = np.float32
G = F32(9.81)
DT = F32(0.01)
SIG_A = F32(0.0063)
SIG_G = F32(0.0045)
SIG_DVL = F32(0.0055)


def dvl_matrix():
    j = np.radians(30.0)
    az = np.radians([45.0, 135.0, 225.0, 315.0])
    return np.stack([np.cos(az) * np.sin(j), np.sin(az) * np.sin(j),
                     np.full(4, np.cos(j))], axis=1).astype(F32)


D = dvl_matrix()


def population(n, rng):
    x = {}
    x["u"] = (1.5 + 0.1 * rng.standard_normal(n)).astype(F32)
    x["v"] = (0.1 * rng.standard_normal(n)).astype(F32)
    x["w"] = (0.1 * rng.standard_normal(n)).astype(F32)
    for k in ("pn", "pe", "pd"):
        x[k] = (2.0 * rng.standard_normal(n)).astype(F32)
    th = 0.02 * rng.standard_normal((3, n))
    q = np.vstack([np.ones(n), 0.5 * th]).astype(F32)
    q /= np.sqrt((q * q).sum(axis=0))
    x["qw"], x["qx"], x["qy"], x["qz"] = q
    return x


def rot(qw, qx, qy, qz):
    return (
        (1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)),
        (2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)),
        (2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)),
    )


def propagate(x, accel, gyro, rng):
    n = x["u"].shape[0]
    na = rng.standard_normal((3, n), dtype=F32)
    ng = rng.standard_normal((3, n), dtype=F32)
    f = [F32(accel[k]) + SIG_A * na[k] for k in range(3)]
    w = [F32(gyro[k]) + SIG_G * ng[k] for k in range(3)]
    qw, qx, qy, qz = x["qw"], x["qx"], x["qy"], x["qz"]
    th = [wk * DT for wk in w]
    th2 = th[0] * th[0] + th[1] * th[1] + th[2] * th[2]
    hs = F32(0.5) * (1 - th2 / F32(24))
    dw, dx, dy, dz = 1 - th2 / F32(8), th[0] * hs, th[1] * hs, th[2] * hs
    nw = qw * dw - qx * dx - qy * dy - qz * dz
    nx = qw * dx + qx * dw + qy * dz - qz * dy
    ny = qw * dy - qx * dz + qy * dw + qz * dx
    nz = qw * dz + qx * dy - qy * dx + qz * dw
    inv = 1 / np.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
    nw, nx, ny, nz = nw * inv, nx * inv, ny * inv, nz * inv
    r0 = rot(qw, qx, qy, qz)
    r1 = rot(nw, nx, ny, nz)
    gb = [F32(0.5) * G * (r0[2][k] + r1[2][k]) for k in range(3)]
    v = [x["u"], x["v"], x["w"]]

    def acc(vv):
        c = (w[1] * vv[2] - w[2] * vv[1], w[2] * vv[0] - w[0] * vv[2], w[0] * vv[1] - w[1] * vv[0])
        return [f[k] + gb[k] - c[k] for k in range(3)]

    a0 = acc(v)
    vp = [v[k] + DT * a0[k] for k in range(3)]
    am = acc([F32(0.5) * (v[k] + vp[k]) for k in range(3)])
    v1 = [v[k] + DT * am[k] for k in range(3)]
    for k, key in enumerate(("pn", "pe", "pd")):
        x[key] = x[key] + F32(0.5) * DT * (
            r0[k][0] * v[0] + r0[k][1] * v[1] + r0[k][2] * v[2]
            + r1[k][0] * v1[0] + r1[k][1] * v1[1] + r1[k][2] * v1[2])
    x["u"], x["v"], x["w"] = v1
    x["qw"], x["qx"], x["qy"], x["qz"] = nw, nx, ny, nz


def weight_dvl(x, beams):
    logw = np.zeros_like(x["u"])
    for i in range(4):
        r = beams[i] - (D[i, 0] * x["u"] + D[i, 1] * x["v"] + D[i, 2] * x["w"])
        logw -= F32(0.5) / (SIG_DVL * SIG_DVL) * r * r
    return logw


STAGES = ("propagate", "weight", "resample")


def step(x, beams, rng, laps=None):
    """One bootstrap step; with `laps` (a dict of lists), the seconds of each
    of STAGES are appended to it: `propagate` (one IMU step, its draws
    included), `weight` (the DVL log-likelihood), `resample` (normalise,
    systematic resampling, gather), the split `auvnav bench` reports."""
    t0 = time.perf_counter()
    propagate(x, (0.0, 0.0, -9.81), (0.0, 0.0, 0.0), rng)
    t1 = time.perf_counter()
    logw = weight_dvl(x, beams)
    t2 = time.perf_counter()
    w = normalise(logw)
    a = systematic(w, len(w), rng)
    for k in x:
        x[k] = x[k][a]
    if laps is not None:
        t3 = time.perf_counter()
        for name, dt in zip(STAGES, (t1 - t0, t2 - t1, t3 - t2)):
            laps[name].append(dt)


def noise(n, rng):
    """The propagation's random draws alone (six float32 normals per
    particle, as `propagate` draws them): `auvnav bench`'s `noise` stage."""
    rng.standard_normal((3, n), dtype=F32)
    rng.standard_normal((3, n), dtype=F32)


def stage_medians(x, beams, rng, reps):
    """Median ns per particle of each stage over `reps` steps, and of the
    draws alone."""
    n = x["u"].shape[0]
    laps = {name: [] for name in STAGES + ("noise",)}
    for _ in range(reps):
        step(x, beams, rng, laps)
        t0 = time.perf_counter()
        noise(n, rng)
        laps["noise"].append(time.perf_counter() - t0)
    return {name: float(np.median(v)) / n * 1e9 for name, v in laps.items()}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", default="1000,10000,100000,1000000")
    ap.add_argument("--reps", type=int, default=0, help="steps timed per N (0: auto)")
    ap.add_argument("--json", default=None)
    ap.add_argument("--stages", action="store_true",
                    help="after the timed steps, time each stage alone (medians of as many "
                         "steps): propagate, weight, resample, and the draws alone (noise)")
    args = ap.parse_args()
    rng = np.random.default_rng(2016)
    beams = (D @ np.array([1.5, 0.0, 0.0])).astype(F32)
    out = []
    for n in [int(s) for s in args.n.split(",")]:
        x = population(n, rng)
        step(x, beams, rng)  # warm-up (numba compilation)
        reps = args.reps or max(3, int(2e6 / n))
        t0 = time.perf_counter()
        for _ in range(reps):
            step(x, beams, rng)
        dt = (time.perf_counter() - t0) / reps
        rec = {"n": n, "step_s": dt, "step_ns_per_particle": dt / n * 1e9, "reps": reps}
        line = f"numpy bootstrap N={n:>8}: {dt * 1e3:9.3f} ms/step  {dt / n * 1e9:8.1f} ns/particle-step"
        if args.stages:
            rec["stages_ns_per_particle"] = stage_medians(x, beams, rng, reps)
            line += "  (" + ", ".join(f"{k} {v:.1f}" for k, v in
                                      rec["stages_ns_per_particle"].items()) + ")"
        out.append(rec)
        print(line)
    meta = {
        "resampler": RESAMPLER,
        "numpy": np.__version__,
        "threads_env": {k: os.environ.get(k) for k in
                        ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS")},
        "python": sys.version.split()[0],
    }
    print(json.dumps(meta))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"meta": meta, "records": out}, fh, indent=1)


if __name__ == "__main__":
    main()
