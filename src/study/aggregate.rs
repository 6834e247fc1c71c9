//! Monte Carlo aggregation of run records into the report's figures:
//! per (case, filter, N) cell, each metric's mean over runs with its Monte
//! Carlo standard error and the number of runs behind it, the NEES against
//! its chi-square interval, and the per-time statistics over runs for the
//! figures.
//!
//! Definitions (R runs, metric `x_i` of run `i`):
//! - mean: `m = sum x_i / R`, standard error `s / sqrt(R)` with `s` the
//!   sample standard deviation (n - 1);
//! - RMS over runs (position and surge RMSE): `sqrt(sum x_i^2 / R)`, the RMS
//!   over every sample of every run (runs have equal lengths); its standard
//!   error by the delta method, `se(mean x_i^2) / (2 RMS)`;
//! - average NEES (ANEES): the mean over runs of each run's time-averaged
//!   NEES. Its 95% two-sided interval is that of the average of R
//!   independent chi-square(d) NEES values at one instant (Bar-Shalom, Li &
//!   Kirubarajan 2001, 5.4.2): `[chi2_0.025(R d) / R, chi2_0.975(R d) / R]`.
//!   A time average of one run spreads less than one instant's NEES, so for
//!   the time-averaged statistic the interval is conservative: outside it,
//!   the filter is inconsistent. Beside it, the fraction of the series
//!   instants at which the average over runs lies inside the interval (about
//!   0.95 for a consistent filter);
//! - per-time statistics: at each series instant, the RMS over runs of the
//!   position error, surge residual and cross-track error, and the mean NEES.
//!
//! Every sum runs over the records in (cell, run) order, so the same records
//! give the same numbers bit for bit, however they were sharded.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::cells::{add_series, CellAggregate, SumsMap};
use super::records::{CellKey, RunRecord};
use crate::filter::kalman::chi2::chi2_quantile;

/// A mean over runs with its Monte Carlo standard error.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeanSe {
    /// The mean (or RMS, see the field's docs).
    pub mean: f64,
    /// Standard error; NaN with fewer than 2 runs.
    pub se: f64,
    /// Runs behind the figure.
    pub n: usize,
}

/// Mean and standard error of `x`; `None` when empty.
pub fn mean_se(x: &[f64]) -> Option<MeanSe> {
    let n = x.len();
    if n == 0 {
        return None;
    }
    let m = x.iter().sum::<f64>() / n as f64;
    let se = if n > 1 {
        let v = x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (n - 1) as f64;
        (v / n as f64).sqrt()
    } else {
        f64::NAN
    };
    Some(MeanSe { mean: m, se, n })
}

/// RMS over runs of per-run RMS values `x` (`sqrt(mean x^2)`), standard
/// error by the delta method; `None` when empty.
pub fn rms_se(x: &[f64]) -> Option<MeanSe> {
    let sq: Vec<f64> = x.iter().map(|v| v * v).collect();
    let m = mean_se(&sq)?;
    let rms = m.mean.sqrt();
    let se = if rms > 0.0 { m.se / (2.0 * rms) } else { 0.0 };
    Some(MeanSe {
        mean: rms,
        se,
        n: m.n,
    })
}

/// The 95% two-sided interval of the average of `runs` independent
/// chi-square(`dof`) values: `[chi2_0.025(R d) / R, chi2_0.975(R d) / R]`.
pub fn nees_interval(runs: usize, dof: u32) -> (f64, f64) {
    let r = runs.max(1) as f64;
    let k = r * f64::from(dof);
    (chi2_quantile(0.025, k) / r, chi2_quantile(0.975, k) / r)
}

/// The average NEES of a cell against its interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NeesSummary {
    /// ANEES over runs, with its standard error and run count.
    pub anees: MeanSe,
    /// Degrees of freedom of one NEES value.
    pub dof: u32,
    /// Lower end of the 95% interval for R runs.
    pub lo: f64,
    /// Upper end.
    pub hi: f64,
    /// `lo <= ANEES <= hi`.
    pub inside: bool,
    /// Fraction of the series instants (with every run's NEES known) at
    /// which the mean over runs lies in `[lo, hi]`; `None` without series.
    pub frac_time_inside: Option<f64>,
}

fn nees_summary(values: &[f64], dof: u32, frac: Option<f64>) -> Option<NeesSummary> {
    let anees = mean_se(values)?;
    let (lo, hi) = nees_interval(anees.n, dof);
    Some(NeesSummary {
        anees,
        dof,
        lo,
        hi,
        inside: anees.mean >= lo && anees.mean <= hi,
        frac_time_inside: frac,
    })
}

/// Statistics over runs at each series instant (for the figures).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TimeStats {
    /// Mission time (s).
    pub t: Vec<f64>,
    /// Runs with a sample at that instant.
    pub n: Vec<usize>,
    /// RMS over runs of the 3-D position error (m).
    pub rms_pos: Vec<f64>,
    /// RMS over runs of the surge residual (m/s).
    pub rms_surge: Vec<f64>,
    /// RMS over runs of the cross-track error (m).
    pub rms_cross: Vec<f64>,
    /// Mean over runs of the cross-track error (m), signed.
    pub mean_cross: Vec<f64>,
    /// Mean over runs of the NEES, where every run there has one.
    pub mean_nees: Vec<Option<f64>>,
    /// Submerged at that instant (from the first run).
    pub submerged: Vec<bool>,
}

/// The aggregate of one (case, filter, N) cell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CellSummary {
    /// The cell.
    pub cell: CellKey,
    /// Runs aggregated.
    pub runs: usize,
    /// Run indices aggregated (first and last; `runs` of them in all).
    pub run_range: (u64, u64),
    /// RMS over runs of the submerged position RMSE (m).
    pub rmse_pos_submerged_m: Option<MeanSe>,
    /// RMS over runs of the whole-mission position RMSE (m).
    pub rmse_pos_m: Option<MeanSe>,
    /// Mean position error at resurfacing (m).
    pub final_pos_err_m: Option<MeanSe>,
    /// Mean of the runs' largest position errors (m).
    pub max_pos_err_m: Option<MeanSe>,
    /// RMS over runs of the surge RMSE (m/s).
    pub rmse_surge_mps: Option<MeanSe>,
    /// Mean of the runs' mean absolute cross-track errors (m).
    pub cross_track_mean_m: Option<MeanSe>,
    /// Mean of the runs' largest absolute cross-track errors (m).
    pub cross_track_max_m: Option<MeanSe>,
    /// NEES of the full state.
    pub nees: Option<NeesSummary>,
    /// NEES of the velocity, position and attitude blocks (3 dof each).
    pub nees_blocks: Option<[NeesSummary; 3]>,
    /// Mean re-acquire time over the runs that re-acquired (s).
    pub reacquire_s: Option<MeanSe>,
    /// Runs that re-acquired (error below 2 GPS sigmas after resurfacing).
    pub reacquired: usize,
    /// Mean filter wall time per run (s).
    pub wall_s: Option<MeanSe>,
    /// Total filter wall time over the runs (s).
    pub wall_total_s: f64,
    /// Backends the runs used (`cpu`, `gpu`).
    pub backends: Vec<String>,
    /// Per-time statistics (not in summary.json).
    #[serde(skip)]
    pub time: TimeStats,
}

fn time_stats(map: &SumsMap) -> TimeStats {
    let mut ts = TimeStats::default();
    for (t, a) in map {
        let n = a.n as f64;
        ts.t.push(*t as f64 / 1e3);
        ts.n.push(a.n);
        ts.rms_pos.push((a.pos2 / n).sqrt());
        ts.rms_surge.push((a.surge2 / n).sqrt());
        ts.rms_cross.push((a.cross2 / n).sqrt());
        ts.mean_cross.push(a.cross / n);
        ts.mean_nees
            .push((a.nees_n == a.n).then(|| a.nees / a.nees_n as f64));
        ts.submerged.push(a.submerged.unwrap_or(false));
    }
    ts
}

fn summarize_cell(cell: &CellKey, recs: &[&RunRecord], sums: &SumsMap) -> CellSummary {
    let col = |f: &dyn Fn(&RunRecord) -> Option<f64>| -> Vec<f64> {
        recs.iter()
            .filter_map(|r| f(r))
            .filter(|v| v.is_finite())
            .collect()
    };
    let time = time_stats(sums);
    let nees_vals = col(&|r| r.metrics.nees_mean);
    let dof = recs.iter().find_map(|r| r.metrics.nees_dof).unwrap_or(9);
    let frac = {
        let (mut inside, mut total) = (0usize, 0usize);
        for (k, v) in time.mean_nees.iter().enumerate() {
            if let (Some(v), true) = (v, time.n[k] == recs.len()) {
                let (lo, hi) = nees_interval(time.n[k], dof);
                total += 1;
                inside += usize::from(*v >= lo && *v <= hi);
            }
        }
        (total > 0).then(|| inside as f64 / total as f64)
    };
    let blocks = {
        let b: Vec<_> = recs.iter().filter_map(|r| r.nees_blocks).collect();
        let get =
            |f: fn(&super::records::NeesBlocks) -> f64| -> Vec<f64> { b.iter().map(f).collect() };
        match (
            nees_summary(&get(|b| b.vel), 3, None),
            nees_summary(&get(|b| b.pos), 3, None),
            nees_summary(&get(|b| b.att), 3, None),
        ) {
            (Some(v), Some(p), Some(a)) => Some([v, p, a]),
            _ => None,
        }
    };
    let reacq = col(&|r| r.metrics.reacquire_s);
    let walls = col(&|r| Some(r.wall_s));
    let mut backends: Vec<String> = recs.iter().map(|r| r.backend.clone()).collect();
    backends.sort();
    backends.dedup();
    CellSummary {
        cell: cell.clone(),
        runs: recs.len(),
        run_range: (
            recs.first().map_or(0, |r| r.run),
            recs.last().map_or(0, |r| r.run),
        ),
        rmse_pos_submerged_m: rms_se(&col(&|r| r.metrics.rmse_pos_submerged_m)),
        rmse_pos_m: rms_se(&col(&|r| Some(r.metrics.rmse_pos_m))),
        final_pos_err_m: mean_se(&col(&|r| r.metrics.final_pos_err_m)),
        max_pos_err_m: mean_se(&col(&|r| Some(r.metrics.max_pos_err_m))),
        rmse_surge_mps: rms_se(&col(&|r| Some(r.metrics.rmse_surge_mps))),
        cross_track_mean_m: mean_se(&col(&|r| Some(r.metrics.cross_track_mean_m))),
        cross_track_max_m: mean_se(&col(&|r| Some(r.metrics.cross_track_max_m))),
        nees: nees_summary(&nees_vals, dof, frac),
        nees_blocks: blocks,
        reacquired: reacq.len(),
        reacquire_s: mean_se(&reacq),
        wall_total_s: walls.iter().sum(),
        wall_s: mean_se(&walls),
        backends,
        time,
    }
}

/// Aggregate run records (any order) into one summary per cell, in cell
/// order (case, filter name, N). Records are sorted by (cell, run) first.
pub fn aggregate(records: &[RunRecord]) -> Vec<CellSummary> {
    aggregate_with(records, &[])
}

/// [`aggregate`] of run records together with compacted cells
/// ([`super::cells`]): a cell's runs are its aggregate's and the records'
/// (a run in both counts once, the aggregate's), its per-time sums the
/// aggregate's plus the records' series in run order.
pub fn aggregate_with(records: &[RunRecord], cells: &[CellAggregate]) -> Vec<CellSummary> {
    let mut by_cell: BTreeMap<&CellKey, (Vec<&RunRecord>, SumsMap)> = BTreeMap::new();
    for c in cells {
        let e = by_cell.entry(&c.cell).or_default();
        e.0.extend(c.runs.iter());
        c.sums.add_to(&mut e.1);
    }
    let mut fresh: Vec<&RunRecord> = records.iter().collect();
    fresh.sort_by(|a, b| a.cell.cmp(&b.cell).then(a.run.cmp(&b.run)));
    for r in fresh {
        let e = by_cell.entry(&r.cell).or_default();
        if e.0.iter().any(|x| x.run == r.run) {
            continue;
        }
        e.0.push(r);
        add_series(&mut e.1, &r.series);
    }
    by_cell
        .into_iter()
        .map(|(cell, (mut recs, sums))| {
            recs.sort_by_key(|r| r.run);
            summarize_cell(cell, &recs, &sums)
        })
        .collect()
}
