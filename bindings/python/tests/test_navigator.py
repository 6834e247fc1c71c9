"""auvnav.Navigator: a Python loop pushing every sample of a log ends at the
CLI's estimates; snapshot/restore; the mission.toml constructor; what push
says about bad samples; errors; the GIL released during long calls."""

import math
import threading
import time

import numpy as np
import pytest

import auvnav
from conftest import cli_run, merged_samples, stream_through

CASES = [
    ("eskf", {}, []),
    ("mapr", {"particles": 300, "backend": "cpu"}, ["--particles", "300", "--backend", "cpu"]),
]


@pytest.mark.parametrize("filter,kwargs,flags", CASES, ids=[c[0] for c in CASES])
def test_streaming_every_sample_ends_at_the_cli_estimate(quick_log, tmp_path, filter, kwargs, flags):
    want = cli_run(quick_log, tmp_path / "cli", filter, *flags)
    nav = auvnav.Navigator.from_log(quick_log, filter, **kwargs)
    got = stream_through(nav, merged_samples(auvnav.read_log(quick_log), nav.time))
    assert len(got["t"]) == len(want["t"])
    final = {c: got[c][-1] for c in want}
    for c in want:
        assert abs(final[c] - want[c][-1]) <= 1e-9, c
        assert np.max(np.abs(got[c] - want[c])) <= 1e-9, c


def test_snapshot_restore_continues_bit_for_bit(quick_log):
    nav = auvnav.Navigator.from_log(quick_log, "mapr", particles=200, backend="cpu")
    samples = merged_samples(auvnav.read_log(quick_log), nav.time)
    half = len(samples) // 2
    for stream, row in samples[:half]:
        nav.push(stream, row)
    text = nav.snapshot()
    assert isinstance(text, str) and '"kind":"host"' in text
    twin = auvnav.Navigator.restore(text)
    assert (twin.filter, twin.backend, twin.time) == ("mapr", "cpu", nav.time)
    for stream, row in samples[half:]:
        nav.push(stream, row)
        twin.push(stream, row)
        if stream == "imu" and len(row) and int(round(row[0] * 100)) % 500 == 0:
            a, b = nav.estimate(), twin.estimate()
            assert all(a[k] == b[k] for k in ("t", "x", "y", "z", "qw", "u", "ess"))
    a, b = nav.estimate(), twin.estimate()
    assert np.array_equal(a["cov_nav"], b["cov_nav"]) and a["x"] == b["x"]
    with pytest.raises(ValueError, match="snapshot"):
        auvnav.Navigator.restore("{not json")


def test_mission_toml_constructor_equals_from_log(quick_log):
    log = auvnav.read_log(quick_log)
    truth = {c: float(v[0]) for c, v in log["truth"].items()}
    mission = (quick_log / "mission.toml").read_text()
    by_log = auvnav.Navigator.from_log(quick_log, "ekf", init="truth")
    by_toml = auvnav.Navigator("ekf", mission, truth)
    # The same start given as an explicit covariance: [initial]'s default
    # sigmas, 0.1 m/s, 2 m, 0.02 rad (README, default_config).
    cov = np.diag([0.1**2] * 3 + [2.0**2] * 3 + [0.02**2] * 3)
    by_cov = auvnav.Navigator("ekf", mission, {**truth, "cov_nav": cov})
    samples = merged_samples(log, by_log.time)[:20000]
    for stream, row in samples:
        for nav in (by_log, by_toml, by_cov):
            nav.push(stream, row)
    a, b, c = by_log.estimate(), by_toml.estimate(), by_cov.estimate()
    assert a["t"] > 100.0
    assert a["x"] == b["x"] and a["sx"] == b["sx"] and np.array_equal(a["cov_nav"], b["cov_nav"])
    assert a["x"] == pytest.approx(c["x"], abs=1e-9)
    with pytest.raises(ValueError, match="missing `x`"):
        auvnav.Navigator("ekf", mission, {"t": 0.0})
    with pytest.raises(ValueError, match="mission.toml"):
        auvnav.Navigator("ekf", "[imu]\nrate_hz = 'fast'\n", truth)


def test_push_reports_bad_and_late_samples(quick_log):
    nav = auvnav.Navigator.from_log(quick_log, "eskf")
    t0 = nav.time
    assert nav.push("imu", [t0 + 0.01, 0.0, 0.0, -9.81, 0.0, 0.0, 0.0]) == "accepted"
    assert nav.push("imu", np.array([t0 + 0.02, 0.0, 0.0, -9.81, 0.0, 0.0, 0.0])) == "accepted"
    assert nav.push("imu", [t0 + 0.03, math.nan, 0.0, -9.81, 0.0, 0.0, 0.0]) == "nonfinite"
    assert nav.push("dvl", [t0 + 0.03, 0.1, 0.1, 0.1, math.inf]) == "nonfinite"
    assert nav.push("imu", [t0 + 0.005, 0.0, 0.0, -9.81, 0.0, 0.0, 0.0]) == "late_dropped"
    assert nav.push("depth", [t0 + 0.01, 0.2]) == "late_applied"
    assert nav.push("depth", [t0 - 5.0, 0.2]) == "late_dropped"
    s = nav.stats()["navigator"]
    assert (s["pushed"], s["nonfinite"], s["late_dropped"], s["late_applied"]) == (7, 2, 2, 1)
    assert nav.time == pytest.approx(t0 + 0.02)
    e = nav.estimate()
    assert all(math.isfinite(e[k]) for k in ("x", "y", "z", "qw", "u"))
    with pytest.raises(ValueError, match="expected one of imu, compass"):
        nav.push("sonar", [0.0])
    with pytest.raises(ValueError, match="expected 5 in the order t,b1,b2,b3,b4"):
        nav.push("dvl", [1.0, 2.0])
    with pytest.raises(ValueError, match="gps.sat"):
        nav.push("gps", [t0 + 0.03, 1.5, 0.0, 0.0, 0.0, 2.0e7])
    # a far-future timestamp is refused (nothing is sized from it) and counted
    with pytest.raises(ValueError, match="imu.t.*max_ahead_s"):
        nav.push("imu", [1e15, 0.0, 0.0, -9.81, 0.0, 0.0, 0.0])
    assert nav.stats()["navigator"]["too_far_ahead"] == 1
    assert nav.time == pytest.approx(t0 + 0.02)


def test_estimate_dict(quick_log):
    kalman = auvnav.Navigator.from_log(quick_log, "eskf").estimate()
    particle = auvnav.Navigator.from_log(quick_log, "bootstrap", particles=64, backend="cpu").estimate()
    assert kalman["ess"] is None and particle["ess"] == pytest.approx(64.0)
    for e in (kalman, particle):
        assert e["cov_pos"].shape == (3, 3) and e["cov_vel"].shape == (3, 3)
        assert e["sx"] == pytest.approx(math.sqrt(e["cov_pos"][0, 0]), rel=1e-12)
        assert e["su"] == pytest.approx(math.sqrt(e["cov_vel"][0, 0]), rel=1e-12)
        assert abs(e["qw"] ** 2 + e["qx"] ** 2 + e["qy"] ** 2 + e["qz"] ** 2 - 1.0) < 1e-12
    assert kalman["cov_nav"].shape == (9, 9)
    np.testing.assert_array_equal(kalman["cov_nav"][3:6, 3:6], kalman["cov_pos"])


def test_long_calls_release_the_gil(quick_log):
    # While auvnav.run works in another thread, this thread keeps running
    # Python code: it stamps the time at each turn of its loop. Were the GIL
    # held inside the library, no stamp could fall inside the run.
    span = {}
    done = threading.Event()

    def work():
        span["start"] = time.perf_counter()
        auvnav.run(quick_log, "mapr", particles=300, backend="cpu")
        span["end"] = time.perf_counter()
        done.set()

    stamps = []
    worker = threading.Thread(target=work)
    worker.start()
    while not done.is_set():
        time.sleep(0.001)
        stamps.append(time.perf_counter())
    worker.join()
    start, end = span["start"], span["end"]
    margin = 0.1 * (end - start)
    inside = [s for s in stamps if start + margin < s < end - margin]
    assert len(inside) >= 10, f"{len(inside)} of {len(stamps)} turns inside the run"
