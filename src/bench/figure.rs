//! The bench's figure: ns per particle-step against N, per backend and
//! stage (`propagate`, `weight_mix`, `resample`, `step`), log-log, written
//! as PNG and SVG beside the JSON with the report's plotting conventions
//! ([`crate::study::figures`]). CPU curves solid, GPU curves dashed; one
//! colour per stage.

use std::path::{Path, PathBuf};

use super::report::{BenchRecord, BenchReport};
use crate::study::figures::{Chart, Curve};
use crate::Result;

/// The stages drawn, with their colour index.
const DRAWN: [(&str, usize); 4] = [
    ("propagate", 0),
    ("weight_mix", 1),
    ("resample", 2),
    ("step", 3),
];

fn value(r: &BenchRecord, stage: &str) -> Option<f64> {
    match stage {
        "propagate" => r.propagate_ns,
        "weight_mix" => r.weight_mix_ns,
        "resample" => r.resample_ns,
        _ => r.step_ns,
    }
}

/// The chart of `rep` (curves with at least one point).
pub fn chart(rep: &BenchReport) -> Chart {
    let mut curves = Vec::new();
    for backend in ["cpu", "gpu"] {
        for (stage, color) in DRAWN {
            let points: Vec<(f64, f64)> = rep
                .records
                .iter()
                .filter(|r| r.backend == backend && r.error.is_none())
                .filter_map(|r| value(r, stage).map(|v| (r.n as f64, v)))
                .filter(|(_, v)| v.is_finite() && *v > 0.0)
                .collect();
            if points.is_empty() {
                continue;
            }
            let mut c = Curve::line(format!("{backend} {stage}"), points, color);
            c.dashed = backend == "gpu";
            curves.push(c);
        }
    }
    Chart {
        title: format!("bench --filter {}: cpu solid, gpu dashed", rep.filter),
        x_label: "particles N".into(),
        y_label: "ns per particle and IMU step (propagate, step) or update".into(),
        log_y: true,
        log_x: true,
        equal_aspect: false,
        shade_x: Vec::new(),
        curves,
    }
}

/// Writes the figure of `rep` beside `json` (`b.json` -> `b.png`,
/// `b.svg`); `Ok(None)` when there is nothing to draw.
pub fn write_beside(rep: &BenchReport, json: &Path) -> Result<Option<[PathBuf; 2]>> {
    let c = chart(rep);
    if c.curves.is_empty() {
        return Ok(None);
    }
    c.write(&json.with_extension("")).map(Some)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bench::{BenchInputs, BenchOptions};

    #[test]
    fn curves_per_backend_and_stage_with_gpu_dashed() {
        let rates = BenchInputs::seed().expect("inputs").rates;
        let mut rep = BenchReport::new(&BenchOptions::default(), rates, 2);
        for (b, n) in [("cpu", 1000), ("cpu", 10_000), ("gpu", 1000)] {
            let mut r = BenchRecord::empty(b, n, 10);
            r.propagate_ns = Some(10.0);
            r.step_ns = Some(40.0);
            rep.push(r);
        }
        let c = chart(&rep);
        let names: Vec<&str> = c.curves.iter().map(|c| c.label.as_str()).collect();
        assert_eq!(
            names,
            ["cpu propagate", "cpu step", "gpu propagate", "gpu step"]
        );
        assert_eq!(c.curves[0].points, vec![(1000.0, 10.0), (10_000.0, 10.0)]);
        assert!(!c.curves[0].dashed && c.curves[2].dashed);
    }
}
