//! The Python module `auvnav` (built by maturin: `pip install
//! ./bindings/python`): simulate a mission, read a log, run a filter over a
//! log, score an estimate, and the streaming [`navigator::PyNavigator`]. Each
//! function calls the library entry point the CLI calls, with the CLI's
//! option names and defaults; the GIL is released while the library works.

mod convert;
mod navigator;
mod options;

use std::path::PathBuf;

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use auvnav::log::{read_estimates, MissionLog};
use auvnav::study::cli::{DEFAULT_BACKEND, DEFAULT_INIT, DEFAULT_RATE_HZ, DEFAULT_SEED};
use auvnav::study::commands::{score_estimates, simulate_to_folder, write_run_folder};
use auvnav::study::host::STREAMS;
use auvnav::study::run::{run_log, FILTER_NAMES};

use convert::{dict_to_estimates, rows_to_dict, to_py_err};
use options::{json_to_py, run_args};

/// Simulate a mission and write its mission log folder ``out``, as
/// ``auvnav simulate`` does: ``scenario`` is "seed" (the chapter's mission),
/// "quick" (about five minutes) or a scenario TOML file; ``case`` 1 (ideal
/// IMU) or 2 (biased IMU); ``seed`` the noise seed (None: the scenario's);
/// ``noise_free`` writes noise-free measurements. Returns a summary dict:
/// scenario, case, seed, duration_s, distance_m, imu_rows.
#[pyfunction]
#[pyo3(signature = (scenario, case, out, seed=None, noise_free=false))]
fn simulate<'py>(
    py: Python<'py>,
    scenario: &str,
    case: u32,
    out: PathBuf,
    seed: Option<u64>,
    noise_free: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let sim = py
        .detach(|| simulate_to_folder(scenario, case, seed, noise_free, false, &out))
        .map_err(to_py_err)?;
    let s = auvnav::sim::log_summary(&sim.log);
    let d = PyDict::new(py);
    d.set_item("scenario", &sim.scenario.name)?;
    d.set_item("case", case)?;
    d.set_item("seed", sim.options.seed)?;
    d.set_item("duration_s", s.duration_s)?;
    d.set_item("distance_m", s.distance_m)?;
    d.set_item("imu_rows", s.imu_rows)?;
    Ok(d)
}

/// Read a mission log folder: a dict with one entry per stream present
/// (truth, imu, compass, dvl, gps, gps_fix, depth), each a dict of numpy
/// arrays by column in the format's column order (float64; gps's ``sat``
/// int64). Malformed files raise ValueError naming file, line and column.
#[pyfunction]
fn read_log<'py>(py: Python<'py>, log_dir: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let log = py
        .detach(|| MissionLog::read(&log_dir))
        .map_err(to_py_err)?;
    let d = PyDict::new(py);
    macro_rules! put {
        ($name:literal, $field:ident) => {
            if let Some(rows) = &log.$field {
                d.set_item($name, rows_to_dict(py, rows)?)?;
            }
        };
    }
    put!("truth", truth);
    put!("imu", imu);
    put!("compass", compass);
    put!("dvl", dvl);
    put!("gps", gps);
    put!("gps_fix", gps_fix);
    put!("depth", depth);
    Ok(d)
}

/// Replay the log ``log_dir`` through a filter, as ``auvnav run`` does with
/// the same options (same names, same defaults): ``filter`` one of
/// ``auvnav.FILTERS``; ``particles`` and ``resampling`` (None: the config's,
/// 1000 and systematic); ``backend`` auto, cpu or gpu; ``gps`` fix or
/// pseudorange (None: the config's, fix); ``init`` sensors or truth;
/// ``seed`` of the filter's random numbers; ``config`` a filter config TOML
/// file; ``rate`` the estimate output rate (Hz); ``out`` (optional) a folder
/// to write estimate.csv and summary.json into, as the CLI does. Returns the
/// estimates as a dict of numpy arrays keyed by estimate.csv's columns (t, x,
/// y, z, qw, qx, qy, qz, u, v, w, sx, sy, sz, su, sv, sw, and ess for
/// particle filters): the numbers ``auvnav run`` writes.
#[pyfunction]
#[pyo3(
    signature = (log_dir, filter, *, particles=None, resampling=None, backend="auto", gps=None,
                 init="sensors", seed=1, config=None, rate=10.0, out=None),
    text_signature = "(log_dir, filter, *, particles=None, resampling=None, backend='auto', \
                      gps=None, init='sensors', seed=1, config=None, rate=10.0, out=None)"
)]
#[allow(clippy::too_many_arguments)]
fn run<'py>(
    py: Python<'py>,
    log_dir: PathBuf,
    filter: &str,
    particles: Option<usize>,
    resampling: Option<String>,
    backend: &str,
    gps: Option<String>,
    init: &str,
    seed: u64,
    config: Option<PathBuf>,
    rate: f64,
    out: Option<PathBuf>,
) -> PyResult<Bound<'py, PyDict>> {
    let mut args = run_args(
        filter,
        particles,
        resampling,
        backend,
        gps,
        Some(init),
        seed,
        config,
    );
    args.options.rate = rate;
    let result = py
        .detach(|| {
            let spec = args.to_spec()?;
            let (log, _) = MissionLog::read_checked(&log_dir, &Default::default())?;
            let result = run_log(&log, &spec, |_, _| {})?;
            if let Some(out) = &out {
                write_run_folder(out, &result)?;
            }
            Ok(result)
        })
        .map_err(to_py_err)?;
    rows_to_dict(py, &result.rows)
}

/// Score an estimate against the truth of the log ``log_dir``, as ``auvnav
/// score`` does: ``estimate`` is the path of an estimate.csv (any tool's) or
/// a dict of arrays keyed by its columns (what ``run`` returns). Returns the
/// summary as a dict: rmse_pos_m, rmse_pos_submerged_m, final_pos_err_m,
/// max_pos_err_m, rmse_surge_mps, cross_track_mean_m, cross_track_max_m,
/// nees_mean, nees_dof, reacquire_s, ... (the keys of summary.json).
#[pyfunction]
fn score<'py>(
    py: Python<'py>,
    log_dir: PathBuf,
    estimate: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let rows = match estimate.cast::<PyDict>() {
        Ok(d) => Some(dict_to_estimates(d)?),
        Err(_) => None,
    };
    let path: Option<PathBuf> = match rows {
        Some(_) => None,
        None => Some(estimate.extract().map_err(|_| {
            PyValueError::new_err(
                "estimate: expected the path of an estimate.csv or a dict of arrays by column",
            )
        })?),
    };
    let text = py
        .detach(|| {
            let log = MissionLog::read(&log_dir)?;
            let rows = match (rows, &path) {
                (Some(r), _) => r,
                (None, Some(p)) => read_estimates(p)?,
                (None, None) => Vec::new(),
            };
            score_estimates(&log, &log_dir, &rows)?.to_json()
        })
        .map_err(to_py_err)?;
    json_to_py(py, &text)
}

/// The Python module `auvnav`.
#[pymodule]
#[pyo3(name = "auvnav")]
fn auvnav_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(read_log, m)?)?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(score, m)?)?;
    m.add_class::<navigator::PyNavigator>()?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("FILTERS", PyTuple::new(py, FILTER_NAMES)?)?;
    m.add("STREAMS", PyTuple::new(py, STREAMS)?)?;
    let defaults = PyDict::new(py);
    defaults.set_item("backend", DEFAULT_BACKEND)?;
    defaults.set_item("init", DEFAULT_INIT)?;
    defaults.set_item("seed", DEFAULT_SEED)?;
    defaults.set_item("rate", DEFAULT_RATE_HZ)?;
    m.add("DEFAULTS", defaults)?;
    let public = [
        "simulate",
        "read_log",
        "run",
        "score",
        "Navigator",
        "FILTERS",
        "STREAMS",
        "DEFAULTS",
        "__version__",
    ];
    m.add("__all__", PyTuple::new(py, public)?.to_list())?;
    Ok(())
}
