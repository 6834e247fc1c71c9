//! `auvnav.Navigator`: the streaming host API for Python, around the
//! library's [`HostNavigator`] (started as `auvnav run` starts it).

use std::path::PathBuf;
use std::sync::{Mutex, MutexGuard};

use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use auvnav::study::host::{sample_from_values, HostNavigator};

use crate::convert::{estimate_to_dict, initial_from_mapping, row_values, to_py_err};
use crate::options::{json_to_py, run_args};

/// A navigation filter fed sample by sample, as a vehicle host feeds it.
///
/// Build one with ``Navigator.from_log(log_dir, filter, ...)`` (the filter,
/// initial state and noise figures ``auvnav.run`` would use on that log) or
/// ``Navigator(filter, mission_toml, initial_state, ...)``; push samples with
/// ``push(stream, row)`` in any interleaving (the IMU is the clock; samples
/// older than ``time`` are late), read ``estimate()`` at any time,
/// ``snapshot()`` to a string and ``Navigator.restore(text)`` to resume.
#[pyclass(module = "auvnav", name = "Navigator")]
pub struct PyNavigator {
    inner: Mutex<HostNavigator>,
}

impl PyNavigator {
    fn wrap(host: HostNavigator) -> Self {
        PyNavigator {
            inner: Mutex::new(host),
        }
    }

    fn host(&self) -> PyResult<MutexGuard<'_, HostNavigator>> {
        self.inner.lock().map_err(|_| {
            PyRuntimeError::new_err(
                "this Navigator was left unusable by an earlier internal error (a Rust panic)",
            )
        })
    }
}

#[pymethods]
impl PyNavigator {
    /// A navigator from the text of a mission.toml (its sensor sections give
    /// the noise figures) and an initial state: a mapping with the keys t, x,
    /// y, z, qw, qx, qy, qz, u, v, w (s, NED m, quaternion body -> NED, body
    /// m/s) and optionally cov_nav, the 9x9 covariance of the error
    /// [dv_body, dp_ned, dtheta] (absent or None: the config's [initial]
    /// sigmas); ``estimate()``'s dict is accepted. ``config`` is a filter
    /// config TOML file; the options are ``auvnav run``'s.
    #[new]
    #[pyo3(signature = (filter, mission_toml, initial_state, config=None, *, particles=None,
                        resampling=None, backend="auto", gps=None, seed=1))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        filter: &str,
        mission_toml: &str,
        initial_state: &Bound<'_, PyAny>,
        config: Option<PathBuf>,
        particles: Option<usize>,
        resampling: Option<String>,
        backend: &str,
        gps: Option<String>,
        seed: u64,
    ) -> PyResult<Self> {
        let init = initial_from_mapping(initial_state)?;
        let args = run_args(
            filter, particles, resampling, backend, gps, None, seed, config,
        );
        let host = py
            .detach(|| HostNavigator::from_mission(mission_toml, &init, &args))
            .map_err(to_py_err)?;
        Ok(Self::wrap(host))
    }

    /// The navigator ``auvnav run --log log_dir --filter filter`` (with the
    /// same options and defaults) replays the log through, before its first
    /// sample: the initial state of ``init`` (sensors: the first GPS fix,
    /// compass and DVL; truth: the first truth row), its time ``time``.
    #[staticmethod]
    #[pyo3(signature = (log_dir, filter, *, particles=None, resampling=None, backend="auto",
                        gps=None, init="sensors", seed=1, config=None))]
    #[allow(clippy::too_many_arguments)]
    fn from_log(
        py: Python<'_>,
        log_dir: PathBuf,
        filter: &str,
        particles: Option<usize>,
        resampling: Option<String>,
        backend: &str,
        gps: Option<String>,
        init: &str,
        seed: u64,
        config: Option<PathBuf>,
    ) -> PyResult<Self> {
        let args = run_args(
            filter,
            particles,
            resampling,
            backend,
            gps,
            Some(init),
            seed,
            config,
        );
        let host = py
            .detach(|| HostNavigator::from_log(&log_dir, &args))
            .map_err(to_py_err)?;
        Ok(Self::wrap(host))
    }

    /// Push one sample: ``stream`` is one of imu, compass, dvl, gps, gps_fix,
    /// depth and ``row`` the values of one CSV row of that stream in column
    /// order, t first (a sequence or a 1-D float64 array). Returns what
    /// became of it: "accepted", "late_applied" (a measurement up to 0.5 s
    /// older than ``time``, applied now), "late_dropped" or "nonfinite" (a
    /// NaN or infinity: not used). Raises ValueError for an unknown stream or
    /// a row of the wrong length.
    fn push(&self, py: Python<'_>, stream: &str, row: &Bound<'_, PyAny>) -> PyResult<&'static str> {
        let values = row_values(row, stream)?;
        let sample = sample_from_values(stream, &values).map_err(to_py_err)?;
        // A particle filter's update can take long: other threads run meanwhile.
        let outcome = py.detach(|| self.host()?.push(sample).map_err(to_py_err))?;
        Ok(outcome.name())
    }

    /// Process everything buffered (end of stream): measurements after the
    /// last IMU sample are applied, predicting with that sample held.
    fn flush(&self, py: Python<'_>) -> PyResult<()> {
        py.detach(|| self.host()?.navigator_mut().flush().map_err(to_py_err))
    }

    /// The estimate at the filter's time: t, x, y, z, qw, qx, qy, qz, u, v,
    /// w, the 1-sigmas sx, sy, sz, su, sv, sw (floats, estimate.csv's
    /// columns), ess (particle filters; else None), cov_pos and cov_vel
    /// (3x3 arrays), cov_nav (9x9 covariance of [dv_body, dp_ned, dtheta],
    /// or None), gyro_bias and accel_bias (arrays, or None). A particle
    /// filter moves its f32 position reference to the mean here, as
    /// ``auvnav.run`` does at each output instant.
    fn estimate<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let e = self.host()?.navigator().estimate();
        estimate_to_dict(py, &e)
    }

    /// The filter's time (s since mission start).
    #[getter]
    fn time(&self) -> PyResult<f64> {
        Ok(self.host()?.navigator().time())
    }

    /// The filter's name (ekf, ukf, eskf, bootstrap, ..., mapr).
    #[getter]
    fn filter(&self) -> PyResult<String> {
        Ok(self.host()?.filter_name().to_string())
    }

    /// Where the filter runs: "cpu" or "gpu".
    #[getter]
    fn backend(&self) -> PyResult<&'static str> {
        Ok(self.host()?.backend())
    }

    /// Samples waiting in the buffer.
    #[getter]
    fn buffered(&self) -> PyResult<usize> {
        Ok(self.host()?.navigator().buffered())
    }

    /// The counters: "navigator" (pushed, imu_samples, measurements,
    /// late_applied, late_dropped, nonfinite, too_far_ahead) and "filter" (per-sensor
    /// accepted/rejected/skipped/resets, predictions, covariance recoveries,
    /// ...).
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let host = self.host()?;
        let nav = host.navigator();
        let text = serde_json_text(nav.stats(), nav.filter_stats());
        json_to_py(py, &text)
    }

    /// The whole state as JSON text: the filter, its options, mission
    /// metadata and initial state, and the navigator's buffer, every number
    /// bit-exact. ``Navigator.restore(text)`` resumes from it.
    fn snapshot(&self, py: Python<'_>) -> PyResult<String> {
        py.detach(|| self.host()?.snapshot().map_err(to_py_err))
    }

    /// A navigator from ``snapshot()``'s text: the filter rebuilt with its
    /// options, its state restored; it goes on with the estimates the
    /// snapshotted navigator would give.
    #[staticmethod]
    fn restore(py: Python<'_>, text: &str) -> PyResult<Self> {
        let host = py
            .detach(|| HostNavigator::restore(text))
            .map_err(to_py_err)?;
        Ok(Self::wrap(host))
    }

    fn __repr__(&self) -> PyResult<String> {
        let host = self.host()?;
        Ok(format!(
            "Navigator(filter={:?}, backend={:?}, time={})",
            host.filter_name(),
            host.backend(),
            host.navigator().time()
        ))
    }
}

fn serde_json_text(
    nav: &auvnav::filter::navigator::NavigatorStats,
    filter: &auvnav::filter::FilterStats,
) -> String {
    #[derive(serde::Serialize)]
    struct Stats<'a> {
        navigator: &'a auvnav::filter::navigator::NavigatorStats,
        filter: &'a auvnav::filter::FilterStats,
    }
    serde_json::to_string(&Stats {
        navigator: nav,
        filter,
    })
    .unwrap_or_else(|_| "{}".into())
}
