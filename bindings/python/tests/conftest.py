"""Shared fixtures: a simulated quick mission (the CLI's and the module's
runs read the same folder) and the ``auvnav`` command line to compare with.

The CLI is ``$AUVNAV_BIN``, else ``target/release/auvnav`` of this checkout
(``bindings/python/test.sh`` builds it first); the tests fail, not skip,
when it is missing, since the comparison with it is what they check.
"""

import csv
import json
import os
import pathlib
import subprocess

import numpy as np
import pytest

import auvnav

REPO = pathlib.Path(__file__).resolve().parents[3]


def cli_path():
    path = pathlib.Path(os.environ.get("AUVNAV_BIN", REPO / "target" / "release" / "auvnav"))
    if not path.exists():
        pytest.fail(f"the auvnav CLI is not at {path}: run `cargo build --release` or set AUVNAV_BIN")
    return path


def cli(*args):
    """Run the CLI; its stdout."""
    done = subprocess.run([str(cli_path()), *map(str, args)], capture_output=True, text=True)
    assert done.returncode == 0, f"auvnav {' '.join(map(str, args))}: {done.stderr}"
    return done.stdout


def read_estimate_csv(path):
    """estimate.csv as {column: float64 array}."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    return {c: np.array([float(r[i]) for r in body]) for i, c in enumerate(header)}


def cli_run(log_dir, out_dir, filter, *options):
    """``auvnav run`` into ``out_dir``; its estimate.csv as arrays."""
    cli("run", "--log", log_dir, "--filter", filter, *options, "--out", out_dir, "--quiet")
    return read_estimate_csv(pathlib.Path(out_dir) / "estimate.csv")


def cli_score(log_dir, estimate_csv):
    return json.loads(cli("score", "--log", log_dir, "--estimate", estimate_csv))


@pytest.fixture(scope="session")
def quick_log(tmp_path_factory):
    """The quick mission, case 1, simulated by the module."""
    d = tmp_path_factory.mktemp("quick")
    auvnav.simulate("quick", 1, d)
    return d


# At equal times the measurements come before the IMU sample (as auvnav run).
RANK = {"compass": 1, "dvl": 2, "gps": 3, "gps_fix": 4, "depth": 5, "imu": 9}


def merged_samples(log, t0):
    """Every sample of ``auvnav.read_log``'s dict from ``t0`` on, merged by
    time, as (stream, row) pairs."""
    merged = []
    for stream, rank in RANK.items():
        cols = log.get(stream)
        if cols is None:
            continue
        for row in zip(*(c.tolist() for c in cols.values())):
            if row[0] >= t0:
                merged.append((row[0], rank, stream, row))
    merged.sort(key=lambda s: (s[0], s[1]))
    return [(stream, row) for _, _, stream, row in merged]


def stream_through(nav, samples, rate_hz=10.0):
    """Push ``samples`` one by one, reading the estimate at the first IMU
    sample at or after each output instant, as ``auvnav run`` does; the
    estimates as estimate.csv-like arrays."""
    import math

    period, next_out = 1.0 / rate_hz, nav.time
    rows = []
    for stream, row in samples:
        assert nav.push(stream, row) == "accepted"
        if stream == "imu" and nav.time >= next_out - 1e-9:
            rows.append(nav.estimate())
            next_out += period * max(math.floor((nav.time - next_out) / period + 1.0), 1.0)
    nav.flush()
    keys = [k for k in rows[0] if isinstance(rows[0][k], float)]
    return {k: np.array([r[k] for r in rows]) for k in keys}
