//! The `auvnav run` options as the Python functions take them, and JSON
//! text (the library's summaries and counters) as Python objects.

use std::path::PathBuf;

use pyo3::prelude::*;

use auvnav::study::cli::RunArgs;

/// `auvnav run`'s options from the keyword arguments of the same names
/// (`init` None: the CLI's default); `rate` stays at its default.
#[allow(clippy::too_many_arguments)]
pub fn run_args(
    filter: &str,
    particles: Option<usize>,
    resampling: Option<String>,
    backend: &str,
    gps: Option<String>,
    init: Option<&str>,
    seed: u64,
    config: Option<PathBuf>,
) -> RunArgs {
    let mut a = RunArgs::new(filter);
    a.particles = particles;
    a.seed = seed;
    let f = &mut a.options;
    f.resampling = resampling;
    f.backend = backend.to_string();
    f.gps = gps;
    if let Some(i) = init {
        f.init = i.to_string();
    }
    f.config = config;
    a
}

/// JSON text as Python objects (`json.loads`).
pub fn json_to_py<'py>(py: Python<'py>, text: &str) -> PyResult<Bound<'py, PyAny>> {
    py.import("json")?.call_method1("loads", (text,))
}
