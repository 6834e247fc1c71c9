//! The WGSL sources and the tiny expander that stands in for `#include`.
//!
//! A kernel file names the shared modules it needs on lines of the form
//! `//#import NAME` (NAME one of [`SHARED`]: `layout`, `rng`, `attitude`, `expfix`, `streams`, `moves`, `trig`, `state`,
//! `kinematics`, `kf`, `imu_batch`, `cdf`);
//! [`expand`] replaces each such line by the module's text, recursively, each
//! module once (a second import of the same module is dropped), so the
//! shared Philox and quaternion code is written once and compiled into every
//! kernel that uses it. Every file is embedded at build time, so the binary
//! needs no shader directory at run time.

use crate::{Error, Result};

/// Shared modules under `shaders/shared/`, by import name.
pub const SHARED: &[(&str, &str)] = &[
    (
        "layout",
        include_str!("../../../shaders/shared/layout.wgsl"),
    ),
    ("rng", include_str!("../../../shaders/shared/rng.wgsl")),
    (
        "attitude",
        include_str!("../../../shaders/shared/attitude.wgsl"),
    ),
    (
        "expfix",
        include_str!("../../../shaders/shared/expfix.wgsl"),
    ),
    (
        "streams",
        include_str!("../../../shaders/shared/streams.wgsl"),
    ),
    ("moves", include_str!("../../../shaders/shared/moves.wgsl")),
    ("trig", include_str!("../../../shaders/shared/trig.wgsl")),
    ("state", include_str!("../../../shaders/shared/state.wgsl")),
    (
        "kinematics",
        include_str!("../../../shaders/shared/kinematics.wgsl"),
    ),
    ("kf", include_str!("../../../shaders/shared/kf.wgsl")),
    ("cdf", include_str!("../../../shaders/shared/cdf.wgsl")),
    (
        "imu_batch",
        include_str!("../../../shaders/shared/imu_batch.wgsl"),
    ),
];

/// Kernel files under `shaders/`, by stage name (the file stem, the CPU
/// twin's module name and the dispatch's function name).
pub const KERNELS: &[(&str, &str)] = &[
    (
        "philox_test",
        include_str!("../../../shaders/philox_test.wgsl"),
    ),
    ("propagate", include_str!("../../../shaders/propagate.wgsl")),
    ("reduce", include_str!("../../../shaders/reduce.wgsl")),
    ("scan", include_str!("../../../shaders/scan.wgsl")),
    ("resample", include_str!("../../../shaders/resample.wgsl")),
    ("residual", include_str!("../../../shaders/residual.wgsl")),
    ("weight", include_str!("../../../shaders/weight.wgsl")),
    ("normalize", include_str!("../../../shaders/normalize.wgsl")),
    ("jitter", include_str!("../../../shaders/jitter.wgsl")),
    (
        "regularize",
        include_str!("../../../shaders/regularize.wgsl"),
    ),
    ("mapr", include_str!("../../../shaders/mapr.wgsl")),
    ("inject", include_str!("../../../shaders/inject.wgsl")),
    (
        "rbpf_propagate",
        include_str!("../../../shaders/rbpf_propagate.wgsl"),
    ),
    (
        "rbpf_update",
        include_str!("../../../shaders/rbpf_update.wgsl"),
    ),
    (
        "rbpf_kernel",
        include_str!("../../../shaders/rbpf_kernel.wgsl"),
    ),
    ("auxiliary", include_str!("../../../shaders/auxiliary.wgsl")),
    (
        "error_moments",
        include_str!("../../../shaders/error_moments.wgsl"),
    ),
];

const IMPORT: &str = "//#import ";

fn shared(name: &str) -> Result<&'static str> {
    SHARED
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, s)| *s)
        .ok_or_else(|| Error::Other(format!("shader import `{name}`: no such shared module")))
}

fn expand_into(source: &str, out: &mut String, seen: &mut Vec<String>, depth: u32) -> Result<()> {
    if depth > 8 {
        return Err(Error::Other("shader imports nest deeper than 8".into()));
    }
    for line in source.lines() {
        match line.trim().strip_prefix(IMPORT) {
            Some(name) => {
                let name = name.trim();
                if !seen.iter().any(|s| s == name) {
                    seen.push(name.to_string());
                    out.push_str(&format!("// ---- begin import {name}\n"));
                    expand_into(shared(name)?, out, seen, depth + 1)?;
                    out.push_str(&format!("// ---- end import {name}\n"));
                }
            }
            None => {
                out.push_str(line);
                out.push('\n');
            }
        }
    }
    Ok(())
}

/// `source` with every `//#import NAME` line replaced by the shared module's
/// text (each module once). Errors on an unknown module.
pub fn expand(source: &str) -> Result<String> {
    let mut out = String::with_capacity(source.len() * 2);
    expand_into(source, &mut out, &mut Vec::new(), 0)?;
    Ok(out)
}

/// The expanded source of kernel file `name` (a [`KERNELS`] entry).
pub fn kernel_source(name: &str) -> Result<String> {
    let src = KERNELS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, s)| *s)
        .ok_or_else(|| Error::Other(format!("no shader `{name}`")))?;
    expand(src)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn imports_expand_once_and_unknown_ones_fail() {
        let out = expand("//#import rng\n//#import rng\nfn f() {}\n").unwrap();
        assert_eq!(out.matches("fn philox4x32_10(").count(), 1);
        assert!(out.ends_with("fn f() {}\n"));
        assert!(expand("//#import nosuch\n").is_err());
    }
}
