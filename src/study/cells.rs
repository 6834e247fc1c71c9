//! The compacted form of a study folder's runs (`auvnav compact`): one
//! [`CellAggregate`] per (case, filter, N) cell at
//! `DIR/cells/case{c}/{filter}[-n{N}].json`, holding every folded run's
//! record without its error series (metrics, seeds, wall time, ...) and the
//! per-instant sums of those series ([`TimeSums`]), which add across runs
//! and shards. A seed-mission run's record is about 150 kB, its share of an
//! aggregate about 1 kB, so a 400-run study folder can be committed and
//! resumed: `montecarlo` counts a folded run as done, `report` merges
//! aggregates with run records (a run found in both counts once).
//!
//! Precision: an aggregate's sums are rounded to 7 significant digits and
//! added in the order the runs were folded, then the records' on top, so a
//! report from aggregates can differ from the report of the same runs as
//! records at the 7th digit of the per-time figures and of the share of
//! instants with the NEES inside its interval; the tables' per-run scalars
//! are the same numbers.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::records::{read_json, write_json_atomic, CellKey, RunRecord, SeriesRecord};
use crate::{Error, Result};

/// Sums over runs of the error series at each instant (keyed by the time in
/// milliseconds), the figures' inputs.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TimeSums {
    /// Instant, ms of mission time.
    pub t_ms: Vec<i64>,
    /// Runs with a sample there.
    pub n: Vec<usize>,
    /// Sum of squared position errors (m^2).
    pub pos2: Vec<f64>,
    /// Sum of squared surge residuals (m^2/s^2).
    pub surge2: Vec<f64>,
    /// Sum of squared cross-track errors (m^2).
    pub cross2: Vec<f64>,
    /// Sum of signed cross-track errors (m).
    pub cross: Vec<f64>,
    /// Sum of NEES values, over the runs that had one.
    pub nees: Vec<f64>,
    /// Runs with a NEES there.
    pub nees_n: Vec<usize>,
    /// Submerged at that instant (the first run's).
    pub submerged: Vec<bool>,
}

/// One instant's sums (see [`TimeSums`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct InstantSums {
    /// Runs.
    pub n: usize,
    /// Squared position errors.
    pub pos2: f64,
    /// Squared surge residuals.
    pub surge2: f64,
    /// Squared cross-track errors.
    pub cross2: f64,
    /// Signed cross-track errors.
    pub cross: f64,
    /// NEES values.
    pub nees: f64,
    /// Runs with a NEES.
    pub nees_n: usize,
    /// Submerged (first run's).
    pub submerged: Option<bool>,
}

impl InstantSums {
    fn add(&mut self, o: &InstantSums) {
        self.n += o.n;
        self.pos2 += o.pos2;
        self.surge2 += o.surge2;
        self.cross2 += o.cross2;
        self.cross += o.cross;
        self.nees += o.nees;
        self.nees_n += o.nees_n;
        self.submerged = self.submerged.or(o.submerged);
    }
}

/// Per-instant sums being built, keyed by ms.
pub type SumsMap = BTreeMap<i64, InstantSums>;

/// The instant key of a series time (s), as [`TimeSums::t_ms`] holds it.
pub fn instant_key(t: f64) -> i64 {
    (t * 1e3).round() as i64
}

/// Add one run's series to `map`.
pub fn add_series(map: &mut SumsMap, s: &SeriesRecord) {
    for i in 0..s.t.len() {
        let a = map.entry(instant_key(s.t[i])).or_default();
        let nees = s.nees.get(i).copied().flatten();
        a.add(&InstantSums {
            n: 1,
            pos2: s.pos_err[i] * s.pos_err[i],
            surge2: s.surge_err[i] * s.surge_err[i],
            cross2: s.cross_track[i] * s.cross_track[i],
            cross: s.cross_track[i],
            nees: nees.unwrap_or(0.0),
            nees_n: usize::from(nees.is_some()),
            submerged: Some(s.submerged.get(i).copied().unwrap_or(false)),
        });
    }
}

impl TimeSums {
    /// Add these sums to `map`.
    pub fn add_to(&self, map: &mut SumsMap) {
        for k in 0..self.t_ms.len() {
            map.entry(self.t_ms[k]).or_default().add(&InstantSums {
                n: self.n[k],
                pos2: self.pos2[k],
                surge2: self.surge2[k],
                cross2: self.cross2[k],
                cross: self.cross[k],
                nees: self.nees[k],
                nees_n: self.nees_n[k],
                submerged: self.submerged.get(k).copied(),
            });
        }
    }

    /// The sums of `map`, in time order, rounded to 7 significant digits
    /// (they feed figures; the rounding keeps an aggregate's file small).
    pub fn from_map(map: &SumsMap) -> TimeSums {
        let r = |x: f64| {
            if x.is_finite() && x != 0.0 {
                format!("{x:.6e}").parse().unwrap_or(x)
            } else {
                x
            }
        };
        let mut s = TimeSums::default();
        for (t, a) in map {
            s.t_ms.push(*t);
            s.n.push(a.n);
            s.pos2.push(r(a.pos2));
            s.surge2.push(r(a.surge2));
            s.cross2.push(r(a.cross2));
            s.cross.push(r(a.cross));
            s.nees.push(r(a.nees));
            s.nees_n.push(a.nees_n);
            s.submerged.push(a.submerged.unwrap_or(false));
        }
        s
    }
}

/// The folded runs of one cell (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CellAggregate {
    /// The cell.
    pub cell: CellKey,
    /// Every folded run's record, its series emptied (the top view's track
    /// of run 0 kept), in run order.
    pub runs: Vec<RunRecord>,
    /// The folded runs' series, summed per instant.
    pub sums: TimeSums,
}

/// The aggregate file of `cell` in study folder `dir`.
pub fn cell_path(dir: &Path, cell: &CellKey) -> PathBuf {
    let name = match cell.particles {
        Some(n) => format!("{}-n{n}", cell.filter),
        None => cell.filter.clone(),
    };
    dir.join("cells")
        .join(format!("case{}", cell.case))
        .join(format!("{name}.json"))
}

/// Every cell aggregate of study folder `dir` (none when it has no
/// `cells/`), in cell order.
pub fn load_cells(dir: &Path) -> Result<Vec<CellAggregate>> {
    let root = dir.join("cells");
    let mut out = Vec::new();
    if !root.is_dir() {
        return Ok(out);
    }
    let mut files = Vec::new();
    for case in std::fs::read_dir(&root).map_err(|e| Error::io(&root, e))? {
        let case = case.map_err(|e| Error::io(&root, e))?.path();
        if !case.is_dir() {
            continue;
        }
        for f in std::fs::read_dir(&case).map_err(|e| Error::io(&case, e))? {
            let f = f.map_err(|e| Error::io(&case, e))?.path();
            let hidden = f
                .file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with('.'));
            if f.extension().is_some_and(|e| e == "json") && !hidden {
                files.push(f);
            }
        }
    }
    files.sort();
    for f in files {
        let agg: CellAggregate = read_json(&f)?;
        if cell_path(dir, &agg.cell) != f {
            return Err(Error::Other(format!(
                "{}: holds cell {:?}, which belongs in {}",
                f.display(),
                agg.cell,
                cell_path(dir, &agg.cell).display()
            )));
        }
        out.push(agg);
    }
    out.sort_by(|a, b| a.cell.cmp(&b.cell));
    Ok(out)
}

/// What [`compact`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CompactOutcome {
    /// Run records folded into aggregates (and removed).
    pub folded: usize,
    /// Run records already in their cell's aggregate (removed; their
    /// metrics equal the aggregate's).
    pub duplicates: usize,
    /// Cells whose aggregate was written.
    pub cells: usize,
}

/// Fold every run record of study folder `dir` into its cell's aggregate
/// and remove the record: each aggregate is written (atomically) before any
/// of its records is removed, so a stop in between leaves runs in both
/// places, which [`compact`] and `report` count once. A record whose run the
/// aggregate already holds with other metrics is an error (two studies
/// mixed in one folder).
pub fn compact(dir: &Path) -> Result<CompactOutcome> {
    let records = super::records::load_records(dir)?;
    let mut by_cell: BTreeMap<CellKey, Vec<RunRecord>> = BTreeMap::new();
    for r in records {
        by_cell.entry(r.cell.clone()).or_default().push(r);
    }
    let mut existing: BTreeMap<CellKey, CellAggregate> = load_cells(dir)?
        .into_iter()
        .map(|a| (a.cell.clone(), a))
        .collect();
    let mut out = CompactOutcome::default();
    for (cell, recs) in by_cell {
        let mut agg = existing.remove(&cell).unwrap_or(CellAggregate {
            cell: cell.clone(),
            runs: Vec::new(),
            sums: TimeSums::default(),
        });
        let mut map = SumsMap::new();
        agg.sums.add_to(&mut map);
        let mut paths = Vec::new();
        for r in recs {
            paths.push(cell.run_path(dir, r.run));
            match agg.runs.iter().find(|a| a.run == r.run) {
                Some(a) if a.metrics == r.metrics => out.duplicates += 1,
                Some(_) => {
                    return Err(Error::Other(format!(
                        "{}: run {} is already in {} with other metrics",
                        cell.run_path(dir, r.run).display(),
                        r.run,
                        cell_path(dir, &cell).display()
                    )))
                }
                None => {
                    add_series(&mut map, &r.series);
                    agg.runs.push(RunRecord {
                        series: SeriesRecord::default(),
                        ..r
                    });
                    out.folded += 1;
                }
            }
        }
        agg.runs.sort_by_key(|r| r.run);
        agg.sums = TimeSums::from_map(&map);
        write_json_atomic(&cell_path(dir, &cell), &agg, false)?;
        out.cells += 1;
        for p in paths {
            std::fs::remove_file(&p).map_err(|e| Error::io(&p, e))?;
        }
    }
    Ok(out)
}
