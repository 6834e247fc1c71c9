//! `estimate.csv` (mission-log-format.md, "Estimates"): a filter's estimated
//! state and 1-sigma figures, with the effective sample size for particle
//! filters.

use std::path::Path;

use super::csv_read::{read_csv, ReadOptions, StreamReport};
use super::csv_write::write_csv;
use super::records::EstimateRow;
use crate::{Error, Result};

/// Reads `estimate.csv` at `path` strictly; `ess` is `None` where the column
/// is absent or its field empty. Errors as [`super::read_csv`].
pub fn read_estimates(path: impl AsRef<Path>) -> Result<Vec<EstimateRow>> {
    read_csv(path.as_ref(), &ReadOptions::default()).map(|(rows, _)| rows)
}

/// Reads `estimate.csv` at `path` with `opts`, reporting skipped rows.
pub fn read_estimates_with(
    path: impl AsRef<Path>,
    opts: &ReadOptions,
) -> Result<(Vec<EstimateRow>, StreamReport)> {
    read_csv(path.as_ref(), opts)
}

/// Writes `rows` to `path`: columns
/// `t,x,y,z,qw,qx,qy,qz,u,v,w,sx,sy,sz,su,sv,sw`, plus `ess` only when some
/// row has one (a row without gets an empty field).
///
/// Written to `path` with `.partial` appended, then renamed onto `path`, so
/// that a write that fails part way (a non-finite value, a full disk)
/// leaves no partial file named `path`: the partial one is removed.
pub fn write_estimates(path: impl AsRef<Path>, rows: &[EstimateRow]) -> Result<()> {
    let path = path.as_ref();
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".partial");
    let tmp = std::path::PathBuf::from(tmp);
    match write_csv(&tmp, rows) {
        Ok(()) => std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e)),
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}
