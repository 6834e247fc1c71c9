"""auvnav.run, auvnav.score, auvnav.read_log and auvnav.simulate against the
command line on the same simulated log (acceptance: estimate.csv's numbers
within 1e-9 for eskf and for MAPR, N = 300, cpu)."""

import filecmp

import numpy as np
import pytest

import auvnav
from conftest import cli, cli_run, cli_score, read_estimate_csv

CASES = [
    ("eskf", {}, []),
    ("mapr", {"particles": 300, "backend": "cpu"}, ["--particles", "300", "--backend", "cpu"]),
]


def max_abs_diff(a, b):
    assert list(a) == list(b), f"columns differ: {list(a)} vs {list(b)}"
    return max(float(np.max(np.abs(a[c] - b[c]))) for c in a)


@pytest.mark.parametrize("filter,kwargs,flags", CASES, ids=[c[0] for c in CASES])
def test_run_gives_the_cli_estimates(quick_log, tmp_path, filter, kwargs, flags):
    want = cli_run(quick_log, tmp_path / "cli", filter, *flags)
    got = auvnav.run(quick_log, filter, **kwargs)
    assert len(got["t"]) == len(want["t"]) > 3000
    assert max_abs_diff(got, want) <= 1e-9


def test_run_writes_the_cli_folder(quick_log, tmp_path):
    cli_run(quick_log, tmp_path / "cli", "ekf")
    auvnav.run(quick_log, "ekf", out=tmp_path / "py")
    assert filecmp.cmp(tmp_path / "cli" / "estimate.csv", tmp_path / "py" / "estimate.csv", shallow=False)


def test_score_gives_the_cli_summary(quick_log, tmp_path):
    est = auvnav.run(quick_log, "eskf", out=tmp_path / "run")
    want = cli_score(quick_log, tmp_path / "run" / "estimate.csv")
    assert auvnav.score(quick_log, tmp_path / "run" / "estimate.csv") == want
    from_arrays = auvnav.score(quick_log, est)
    assert from_arrays["rmse_pos_m"] == pytest.approx(want["rmse_pos_m"], rel=1e-12)
    assert 0.0 < want["rmse_pos_m"] < 5.0


def test_read_log_columns_are_the_csv_columns(quick_log):
    log = auvnav.read_log(quick_log)
    assert set(log) == {"truth", "imu", "compass", "dvl", "gps", "gps_fix", "depth"}
    for stream, cols in log.items():
        want = read_estimate_csv(quick_log / f"{stream}.csv")  # any CSV with a header
        assert list(cols) == list(want), stream
        for c in cols:
            assert np.array_equal(cols[c], want[c]), (stream, c)
    assert log["gps"]["sat"].dtype == np.int64
    assert log["imu"]["t"].dtype == np.float64


def test_simulate_writes_the_cli_log(tmp_path):
    summary = auvnav.simulate("quick", 2, tmp_path / "py", seed=5)
    cli("simulate", "--scenario", "quick", "--case", "2", "--seed", "5", "--out", tmp_path / "cli", "--quiet")
    cmp = filecmp.dircmp(tmp_path / "py", tmp_path / "cli")
    assert not cmp.left_only and not cmp.right_only and not cmp.diff_files
    files = sorted(p.name for p in (tmp_path / "py").iterdir())
    _, mismatch, errors = filecmp.cmpfiles(tmp_path / "py", tmp_path / "cli", files, shallow=False)
    assert not mismatch and not errors
    assert summary["seed"] == 5 and summary["case"] == 2 and summary["imu_rows"] > 30000


def test_errors_are_exceptions_with_the_library_message(quick_log, tmp_path):
    with pytest.raises(ValueError, match="expected one of ekf, ukf"):
        auvnav.run(quick_log, "kalman")
    with pytest.raises(ValueError, match="backend"):
        auvnav.run(quick_log, "ekf", backend="fast")
    with pytest.raises(FileNotFoundError, match="mission.toml"):
        auvnav.run(tmp_path / "nowhere", "ekf")
    with pytest.raises(ValueError, match="missing column `x`"):
        auvnav.score(quick_log, {"t": np.zeros(3)})
    bad = tmp_path / "bad"
    auvnav.simulate("quick", 1, bad)
    text = (bad / "dvl.csv").read_text().splitlines()
    text[3] = text[3].replace(",", ",x", 1)
    (bad / "dvl.csv").write_text("\n".join(text) + "\n")
    with pytest.raises(ValueError, match=r"dvl\.csv:4:2"):
        auvnav.read_log(bad)
