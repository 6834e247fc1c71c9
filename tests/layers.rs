//! The study's layering, read from the sources: the Monte Carlo study's
//! two schedulers (the per-run CPU path `study/montecarlo.rs` and the
//! batched GPU path `study/gpu_study.rs`) share their jobs through
//! `study/jobs.rs` and the GPU scheduler does not import the CPU one; the
//! `auto` backend rule is written once (`study::run::auto_gpu`).

use std::path::Path;

fn source(rel: &str) -> String {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join(rel);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("reading {}: {e}", p.display()))
}

/// `use` lines and `super::`/`crate::` paths of a file that name `module`.
fn imports_of(text: &str, module: &str) -> Vec<String> {
    text.lines()
        .filter(|l| !l.trim_start().starts_with("//"))
        .filter(|l| {
            l.contains(&format!("super::{module}")) || l.contains(&format!("study::{module}"))
        })
        .map(str::to_string)
        .collect()
}

#[test]
fn the_study_schedulers_do_not_import_each_other() {
    let gpu = source("src/study/gpu_study.rs");
    let cpu = source("src/study/montecarlo.rs");
    let jobs = source("src/study/jobs.rs");
    assert!(
        imports_of(&gpu, "montecarlo").is_empty(),
        "{:?}",
        imports_of(&gpu, "montecarlo")
    );
    assert!(imports_of(&jobs, "montecarlo").is_empty());
    assert!(imports_of(&jobs, "gpu_study").is_empty());
    assert!(
        !imports_of(&gpu, "jobs").is_empty(),
        "the GPU scheduler runs the shared jobs"
    );
    assert!(
        !imports_of(&cpu, "jobs").is_empty(),
        "the CPU scheduler runs the shared jobs"
    );
}

#[test]
fn the_auto_backend_rule_is_written_once() {
    let files = [
        "src/study/run.rs",
        "src/study/gpu_study.rs",
        "src/study/montecarlo.rs",
    ];
    let mut software_checks = 0;
    for f in files {
        software_checks += source(f).matches("adapter_info().software").count();
    }
    assert_eq!(
        software_checks, 1,
        "the software-adapter test of `auto` is written once"
    );
    assert!(source("src/study/gpu_study.rs").contains("auto_gpu()"));
    assert!(source("src/study/run.rs").contains("match auto_gpu()"));
}
