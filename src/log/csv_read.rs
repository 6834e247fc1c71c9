//! Reading one mission-log CSV stream: columns found by name, every field
//! parsed with an error that names the file, line and column, times checked
//! to be non-decreasing; bad rows optionally skipped and counted.

use std::fs::File;
use std::io::{self, Read};
use std::path::{Path, PathBuf};

use super::columns::{Column, Kind, Record, MAX_COLUMNS};
use super::limits::StreamLimits;
use super::number::f64_to_string;
use crate::{Error, Result};

/// How strictly a log is read.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReadOptions {
    /// Skip a malformed row (bad number, non-finite value, wrong field count,
    /// time going backwards; for a log read for navigation also a value out
    /// of its instrument's range) and count it, instead of failing. Errors in the
    /// header or the file as a whole (missing column, empty file, I/O) still
    /// fail.
    pub skip_bad_rows: bool,
}

/// What reading one CSV stream found.
#[derive(Debug)]
pub struct StreamReport {
    /// The file read.
    pub path: PathBuf,
    /// Rows accepted.
    pub rows: usize,
    /// Rows skipped as bad (only with [`ReadOptions::skip_bad_rows`]).
    pub skipped: usize,
    /// The first skipped row's error, naming its line and column.
    pub first_skipped: Option<Error>,
}

/// Appended to a plausibility error: how to go on past such rows.
const SKIP_HINT: &str = " (`auvnav run --skip-bad-rows` skips and counts such rows)";

/// Most characters of a bad field quoted back in an error message.
const QUOTE_MAX: usize = 40;

fn parse_error(path: &Path, line: u64, column: u64, message: String) -> Error {
    Error::Parse {
        path: path.to_path_buf(),
        line,
        column,
        message,
    }
}

/// A field quoted for an error message, shortened when long.
fn quote(field: &[u8]) -> String {
    let s = String::from_utf8_lossy(field);
    let mut q: String = s.chars().take(QUOTE_MAX).collect();
    if s.chars().count() > QUOTE_MAX {
        q.push_str("...");
    }
    q
}

fn names(cols: &[Column]) -> String {
    cols.iter().map(|c| c.name).collect::<Vec<_>>().join(",")
}

fn csv_error(path: &Path, err: csv::Error) -> Error {
    let pos = err.position().map(|p| p.line()).unwrap_or(0);
    match err.into_kind() {
        csv::ErrorKind::Io(e) => Error::io(path, e),
        other => parse_error(path, pos, 1, format!("malformed CSV: {other:?}")),
    }
}

/// Parses one field of column `col`; `Err` holds the message.
fn parse_field(col: &Column, field: &[u8]) -> Result<f64, String> {
    let text = std::str::from_utf8(field).ok();
    match col.kind {
        Kind::Real => match text.and_then(|s| s.parse::<f64>().ok()) {
            Some(x) if x.is_finite() => Ok(x),
            Some(_) => Err(format!(
                "expected a finite number for column `{}`, found `{}` (NaN and infinities are not allowed)",
                col.name,
                quote(field)
            )),
            None => Err(format!(
                "expected a finite number for column `{}`, found `{}`",
                col.name,
                quote(field)
            )),
        },
        Kind::Count => match text.and_then(|s| s.parse::<u32>().ok()) {
            Some(n) => Ok(f64::from(n)),
            None => Err(format!(
                "expected a non-negative integer (at most {}) for column `{}`, found `{}`",
                u32::MAX,
                col.name,
                quote(field)
            )),
        },
    }
}

/// Reads the stream `R` from the file at `path`.
///
/// The header must name every required column of `R` (in any order; extra
/// columns are ignored); each row must have as many fields as the header;
/// every field of a known column must parse (finite `f64`, or a `u32` for
/// `sat`); `t` must never decrease. Errors are [`Error::Parse`] with the
/// 1-based file line and 1-based field index, or [`Error::Io`].
pub fn read_csv<R: Record>(path: &Path, opts: &ReadOptions) -> Result<(Vec<R>, StreamReport)> {
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    read_csv_from(file, path, opts)
}

/// As [`read_csv`], but returns `Ok(None)` when the file does not exist.
pub fn read_csv_if_present<R: Record>(
    path: &Path,
    opts: &ReadOptions,
) -> Result<Option<(Vec<R>, StreamReport)>> {
    match File::open(path) {
        Ok(file) => read_csv_from(file, path, opts).map(Some),
        Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(Error::io(path, e)),
    }
}

/// As [`read_csv`], from any reader; `path` names the source in errors.
pub fn read_csv_from<R: Record, Rd: Read>(
    source: Rd,
    path: &Path,
    opts: &ReadOptions,
) -> Result<(Vec<R>, StreamReport)> {
    read_csv_limited(source, path, opts, None)
}

/// As [`read_csv_from`], each row also checked against `limits` (time
/// window, value ranges, longest step of `t`): a row outside them is a bad
/// row, an error naming its line and column or, with
/// [`ReadOptions::skip_bad_rows`], skipped and counted.
pub fn read_csv_limited<R: Record, Rd: Read>(
    source: Rd,
    path: &Path,
    opts: &ReadOptions,
    limits: Option<&StreamLimits>,
) -> Result<(Vec<R>, StreamReport)> {
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .trim(csv::Trim::All)
        .buffer_capacity(1 << 16)
        .from_reader(source);
    let cols = R::COLUMNS;
    let mut rec = csv::ByteRecord::new();

    // Header: find each column by name.
    if !rdr
        .read_byte_record(&mut rec)
        .map_err(|e| csv_error(path, e))?
    {
        return Err(parse_error(
            path,
            1,
            1,
            format!("empty file: expected a header line `{}`", names(cols)),
        ));
    }
    let head_line = rec.position().map(|p| p.line()).unwrap_or(1);
    let head: Vec<String> = rec
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let s = String::from_utf8_lossy(f);
            let s = if i == 0 {
                s.trim_start_matches('\u{feff}')
            } else {
                &s
            };
            s.trim().to_string()
        })
        .collect();
    let n_fields = head.len();
    let mut index: [Option<usize>; MAX_COLUMNS] = [None; MAX_COLUMNS];
    for (c, col) in cols.iter().enumerate() {
        let mut found = head.iter().enumerate().filter(|(_, h)| *h == col.name);
        index[c] = found.next().map(|(i, _)| i);
        if let (Some(first), Some((dup, _))) = (index[c], found.next()) {
            return Err(parse_error(
                path,
                head_line,
                dup as u64 + 1,
                format!(
                    "duplicate column `{}` (also column {})",
                    col.name,
                    first + 1
                ),
            ));
        }
        if index[c].is_none() && !col.optional {
            return Err(parse_error(
                path,
                head_line,
                1,
                format!(
                    "missing column `{}`: the header must name the columns {} (in any order; extra columns are ignored), found `{}`",
                    col.name,
                    names(cols),
                    head.join(",")
                ),
            ));
        }
    }

    let mut rows = Vec::new();
    let mut report = StreamReport {
        path: path.to_path_buf(),
        rows: 0,
        skipped: 0,
        first_skipped: None,
    };
    let mut values = [0.0f64; MAX_COLUMNS];
    let mut present = [false; MAX_COLUMNS];
    let mut last: Option<(f64, u64)> = None;
    let col_names: Vec<&str> = cols.iter().map(|c| c.name).collect();
    while rdr
        .read_byte_record(&mut rec)
        .map_err(|e| csv_error(path, e))?
    {
        let line = rec.position().map(|p| p.line()).unwrap_or(0);
        let t_col = index[0].unwrap_or(0) as u64 + 1;
        let row = parse_row(&rec, line, n_fields, cols, &index, &mut values, &mut present)
            .and_then(|()| match limits {
                Some(l) => l.check(&values[..cols.len()], &col_names).map_err(|(c, m)| {
                    (index[c].unwrap_or(0) as u64 + 1, format!("{m}{SKIP_HINT}"))
                }),
                None => Ok(()),
            })
            .and_then(|()| {
                let t = values[0];
                let gap = limits.and_then(|l| l.max_gap);
                match last {
                    Some((t0, l0)) if t < t0 => Err((
                        t_col,
                        format!(
                            "time goes backwards: `t` = {} s on line {line} is before `t` = {} s on line {l0}; rows must be sorted by time",
                            f64_to_string(t),
                            f64_to_string(t0)
                        ),
                    )),
                    Some((t0, l0)) if gap.is_some_and(|g| t - t0 > g) => Err((
                        t_col,
                        format!(
                            "time jumps ahead: `t` = {} s on line {line} is {} s after `t` = {} s on line {l0}; consecutive samples of this stream may be at most {} s apart{SKIP_HINT}",
                            f64_to_string(t),
                            f64_to_string(t - t0),
                            f64_to_string(t0),
                            f64_to_string(gap.unwrap_or(0.0))
                        ),
                    )),
                    _ => Ok(t),
                }
            });
        match row {
            Ok(t) => {
                last = Some((t, line));
                rows.push(R::from_values(
                    &values[..cols.len()],
                    &present[..cols.len()],
                ));
            }
            Err((column, message)) => {
                let err = parse_error(path, line, column, message);
                if !opts.skip_bad_rows {
                    return Err(err);
                }
                report.skipped += 1;
                report.first_skipped.get_or_insert(err);
            }
        }
    }
    report.rows = rows.len();
    Ok((rows, report))
}

/// Parses the known columns of one record into `values`/`present`;
/// `Err((column, message))` on the first bad field.
fn parse_row(
    rec: &csv::ByteRecord,
    line: u64,
    n_fields: usize,
    cols: &[Column],
    index: &[Option<usize>; MAX_COLUMNS],
    values: &mut [f64; MAX_COLUMNS],
    present: &mut [bool; MAX_COLUMNS],
) -> Result<(), (u64, String)> {
    if rec.len() != n_fields {
        let column = rec.len().min(n_fields) as u64 + 1;
        return Err((
            column,
            format!(
                "expected {n_fields} fields as in the header, found {} on line {line}",
                rec.len()
            ),
        ));
    }
    for (c, col) in cols.iter().enumerate() {
        present[c] = false;
        let Some(i) = index[c] else { continue };
        let field = rec.get(i).unwrap_or_default();
        if col.optional && field.is_empty() {
            continue;
        }
        values[c] = parse_field(col, field).map_err(|m| (i as u64 + 1, m))?;
        present[c] = true;
    }
    Ok(())
}
