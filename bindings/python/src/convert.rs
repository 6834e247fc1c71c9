//! Conversions between the library's values and Python's: errors to
//! exceptions, stream rows to dicts of numpy arrays by column and back,
//! estimates to dicts, an initial-state mapping to a [`HostInitial`].

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use auvnav::filter::Estimate;
use auvnav::log::columns::MAX_COLUMNS;
use auvnav::log::{EstimateRow, Kind, Record};
use auvnav::study::host::HostInitial;
use auvnav::Error;

/// A library error as the Python exception a caller expects: `ValueError`
/// for a bad parameter or malformed file, `FileNotFoundError`/`OSError`
/// for I/O, `RuntimeError` otherwise; the message is the library's.
pub fn to_py_err(e: Error) -> PyErr {
    let msg = e.to_string();
    match e {
        Error::Param { .. } | Error::Parse { .. } => PyValueError::new_err(msg),
        Error::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
            PyFileNotFoundError::new_err(msg)
        }
        Error::Io { .. } => PyOSError::new_err(msg),
        Error::Other(_) => PyRuntimeError::new_err(msg),
    }
}

/// Rows of a stream as `{column: numpy array}` in the format's column
/// order: float64 columns, int64 for counts (`sat`); an optional column
/// (`ess`) only when every row has it.
pub fn rows_to_dict<'py, R: Record>(py: Python<'py>, rows: &[R]) -> PyResult<Bound<'py, PyDict>> {
    let ncols = R::COLUMNS.len();
    let mut cols: Vec<Vec<f64>> = vec![Vec::with_capacity(rows.len()); ncols];
    let mut have = vec![true; ncols];
    let mut buf = [0.0; MAX_COLUMNS];
    for r in rows {
        let mask = r.to_values(&mut buf);
        for (i, c) in R::COLUMNS.iter().enumerate() {
            cols[i].push(buf[i]);
            have[i] &= !c.optional || mask & (1 << i) != 0;
        }
    }
    let d = PyDict::new(py);
    for ((c, v), keep) in R::COLUMNS.iter().zip(cols).zip(have) {
        if !keep {
            continue;
        }
        match c.kind {
            Kind::Real => d.set_item(c.name, v.into_pyarray(py))?,
            Kind::Count => {
                let ints: Vec<i64> = v.iter().map(|&x| x as i64).collect();
                d.set_item(c.name, ints.into_pyarray(py))?
            }
        }
    }
    Ok(d)
}

/// A float64 column of `d`, named `name`, as a vector.
fn column(d: &Bound<'_, PyDict>, name: &str) -> PyResult<Option<Vec<f64>>> {
    let Some(v) = d.get_item(name)? else {
        return Ok(None);
    };
    if let Ok(a) = v.extract::<PyReadonlyArray1<'_, f64>>() {
        return Ok(Some(a.as_array().to_vec()));
    }
    v.extract::<Vec<f64>>().map(Some).map_err(|_| {
        PyValueError::new_err(format!(
            "estimate column `{name}`: expected a 1-D float64 array or a sequence of floats"
        ))
    })
}

/// Estimate rows from `{column: array}` (what `run` returns): every column
/// of estimate.csv but `ess`, which is optional, all of one length.
pub fn dict_to_estimates(d: &Bound<'_, PyDict>) -> PyResult<Vec<EstimateRow>> {
    let cols = EstimateRow::COLUMNS;
    let mut data = Vec::with_capacity(cols.len());
    for c in cols {
        match column(d, c.name)? {
            Some(v) => data.push(Some(v)),
            None if c.optional => data.push(None),
            None => {
                let names: Vec<&str> = cols.iter().map(|c| c.name).collect();
                return Err(PyValueError::new_err(format!(
                    "estimate: missing column `{}`; expected the columns {} (ess optional)",
                    c.name,
                    names.join(",")
                )));
            }
        }
    }
    let n = data[0].as_ref().map_or(0, Vec::len);
    if let Some((i, v)) = data
        .iter()
        .enumerate()
        .find_map(|(i, v)| v.as_ref().filter(|v| v.len() != n).map(|v| (i, v)))
    {
        return Err(PyValueError::new_err(format!(
            "estimate: column `{}` has {} values, column `t` {n}",
            cols[i].name,
            v.len()
        )));
    }
    let present: Vec<bool> = data.iter().map(Option::is_some).collect();
    let mut vals = vec![0.0; cols.len()];
    Ok((0..n)
        .map(|k| {
            for (slot, v) in vals.iter_mut().zip(&data) {
                *slot = v.as_ref().map_or(0.0, |v| v[k]);
            }
            EstimateRow::from_values(&vals, &present)
        })
        .collect())
}

/// The `rows x cols` matrix with elements `at(row, col)` as a numpy array.
fn matrix<'py>(
    py: Python<'py>,
    (rows, cols): (usize, usize),
    at: impl Fn(usize, usize) -> f64,
) -> Bound<'py, PyAny> {
    Array2::from_shape_fn((rows, cols), |(r, c)| at(r, c))
        .into_pyarray(py)
        .into_any()
}

/// The estimate as a dict: estimate.csv's columns (floats; `ess` a float
/// or None), `cov_pos` and `cov_vel` (3x3), `cov_nav` (9x9, or None),
/// `gyro_bias` and `accel_bias` (3, or None).
pub fn estimate_to_dict<'py>(py: Python<'py>, e: &Estimate) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let row = e.to_row();
    let mut buf = [0.0; MAX_COLUMNS];
    row.to_values(&mut buf);
    for (i, c) in EstimateRow::COLUMNS.iter().enumerate() {
        if !c.optional {
            d.set_item(c.name, buf[i])?;
        }
    }
    d.set_item("ess", row.ess)?;
    let (cp, cv) = (e.cov_pos, e.cov_vel);
    d.set_item("cov_pos", matrix(py, (3, 3), |r, c| cp[(r, c)]))?;
    d.set_item("cov_vel", matrix(py, (3, 3), |r, c| cv[(r, c)]))?;
    match &e.cov_nav {
        Some(n) => d.set_item("cov_nav", matrix(py, (9, 9), |r, c| n[(r, c)]))?,
        None => d.set_item("cov_nav", py.None())?,
    }
    for (key, b) in [("gyro_bias", e.gyro_bias), ("accel_bias", e.accel_bias)] {
        match b {
            Some(v) => d.set_item(key, PyArray1::from_slice(py, v.as_slice()))?,
            None => d.set_item(key, py.None())?,
        }
    }
    Ok(d)
}

/// The scalar keys an initial state needs.
const INITIAL_KEYS: [&str; 11] = ["t", "x", "y", "z", "qw", "qx", "qy", "qz", "u", "v", "w"];

/// An initial state from a mapping with the keys t, x, y, z, qw, qx, qy,
/// qz, u, v, w and, optionally, `cov_nav` (9x9; None or absent: the
/// config's `[initial]` sigmas), as `Navigator.estimate()` returns.
pub fn initial_from_mapping(m: &Bound<'_, PyAny>) -> PyResult<HostInitial> {
    let mut v = [0.0; 11];
    for (slot, key) in v.iter_mut().zip(INITIAL_KEYS) {
        let item = m.get_item(key).map_err(|_| {
            PyValueError::new_err(format!(
                "initial_state: missing `{key}`; expected a mapping with the keys {} and \
                 optionally cov_nav (9x9)",
                INITIAL_KEYS.join(", ")
            ))
        })?;
        *slot = item.extract::<f64>().map_err(|_| {
            PyValueError::new_err(format!("initial_state[`{key}`]: expected a number"))
        })?;
    }
    let cov = match m.get_item("cov_nav") {
        Ok(c) if !c.is_none() => Some(matrix9(&c)?),
        _ => None,
    };
    Ok(HostInitial {
        t: v[0],
        pos: [v[1], v[2], v[3]],
        q: [v[4], v[5], v[6], v[7]],
        vel: [v[8], v[9], v[10]],
        cov,
    })
}

/// A 9x9 matrix (numpy array or nested sequences) as row-major values.
fn matrix9(c: &Bound<'_, PyAny>) -> PyResult<[f64; 81]> {
    let bad = || PyValueError::new_err("initial_state[`cov_nav`]: expected a 9x9 matrix of floats");
    let rows: Vec<Vec<f64>> = match c.extract::<PyReadonlyArray2<'_, f64>>() {
        Ok(a) => a.as_array().outer_iter().map(|r| r.to_vec()).collect(),
        Err(_) => c.extract().map_err(|_| bad())?,
    };
    if rows.len() != 9 || rows.iter().any(|r| r.len() != 9) {
        return Err(bad());
    }
    let mut out = [0.0; 81];
    for (k, x) in rows.iter().flatten().enumerate() {
        out[k] = *x;
    }
    Ok(out)
}

/// One row's values from a Python sequence or a 1-D float64 array.
pub fn row_values(row: &Bound<'_, PyAny>, stream: &str) -> PyResult<Vec<f64>> {
    if let Ok(a) = row.extract::<PyReadonlyArray1<'_, f64>>() {
        return Ok(a.as_array().to_vec());
    }
    if let Ok(l) = row.cast::<PyList>() {
        return l.iter().map(|x| x.extract::<f64>()).collect();
    }
    row.extract::<Vec<f64>>().map_err(|_| {
        PyValueError::new_err(format!(
            "{stream} row: expected a sequence of numbers (t first, in the CSV's column order)"
        ))
    })
}
