//! The C side, compiled with `cc` against `include/auvnav.h` and
//! `libauvnav_c`: `examples/replay.c` writes the estimate rows of `auvnav
//! run` (default options) on a simulated quick mission, number for number;
//! `tests/bad_input.c` gets status codes, not a crash, for NaN,
//! out-of-order and malformed input.

use std::path::{Path, PathBuf};
use std::process::Command;

use auvnav::log::{read_estimates, MissionLog};
use auvnav::sim::{simulate, Case, Scenario, SimOptions};
use auvnav::study::cli::RunArgs;
use auvnav::study::run::run_log;

/// Where cargo put `libauvnav_c.so` for this test: `target/<profile>/deps`
/// (beside this test's executable, where `cargo test` builds the cdylib as
/// a dependency and does not always copy it up), else `target/<profile>`
/// (where `cargo build` puts it).
fn lib_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("the test's path");
    let deps = exe.parent().expect("target/<profile>/deps/<test>");
    if deps.join("libauvnav_c.so").exists() {
        return deps.to_path_buf();
    }
    deps.parent()
        .expect("target/<profile>/deps/<test>")
        .to_path_buf()
}

/// Compile the C file `source` (relative to this crate) into `out`.
fn compile(source: &str, out: &Path) {
    let here = Path::new(env!("CARGO_MANIFEST_DIR"));
    let lib = lib_dir();
    assert!(
        lib.join("libauvnav_c.so").exists(),
        "no libauvnav_c.so in {} or its deps/",
        lib.display()
    );
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let status = Command::new(&cc)
        .args([
            "-std=c99",
            "-O2",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-pedantic",
        ])
        .arg("-I")
        .arg(here.join("include"))
        .arg(here.join(source))
        .arg("-L")
        .arg(&lib)
        .arg(format!("-Wl,-rpath,{}", lib.display()))
        .args(["-lauvnav_c", "-lm", "-o"])
        .arg(out)
        .status()
        .unwrap_or_else(|e| panic!("running the C compiler `{cc}`: {e}"));
    assert!(status.success(), "{cc} failed on {source}");
}

/// The quick mission, case 1, in `dir`.
fn quick_log(dir: &Path) -> MissionLog {
    let log = simulate(
        &Scenario::quick(),
        &SimOptions {
            case: Case::Ideal,
            seed: 7,
            noise: true,
            progress: false,
        },
    )
    .expect("simulating the quick mission");
    log.write(dir).expect("writing the log");
    log
}

#[test]
fn replay_c_writes_the_cli_estimate_rows() {
    let tmp = tempfile::tempdir().expect("a temporary folder");
    let log = quick_log(&tmp.path().join("log"));
    let exe = tmp.path().join("replay");
    compile("examples/replay.c", &exe);
    for filter in ["eskf", "mapr"] {
        // What `auvnav run --log LOG --filter FILTER` computes (the CLI is
        // this call: RunArgs with the defaults, run_log).
        let spec = RunArgs::new(filter).to_spec().expect("default options");
        let want = run_log(&log, &spec, |_, _| {}).expect("run_log").rows;
        let out = tmp.path().join(format!("{filter}.csv"));
        let run = Command::new(&exe)
            .env("LD_LIBRARY_PATH", lib_dir())
            .env("LD_LIBRARY_PATH", lib_dir())
            .arg(tmp.path().join("log"))
            .arg(filter)
            .arg(&out)
            .output()
            .expect("running replay");
        assert!(
            run.status.success(),
            "replay {filter}: {}",
            String::from_utf8_lossy(&run.stderr)
        );
        let got = read_estimates(&out).expect("replay's CSV reads as an estimate file");
        assert_eq!(got.len(), want.len(), "{filter}: row count");
        assert!(want.len() > 3000);
        for (i, (g, w)) in got.iter().zip(&want).enumerate() {
            // %.17g round-trips every f64: the numbers are equal, not close.
            assert_eq!(g, w, "{filter}: row {i} differs");
        }
        assert_eq!(want[0].ess.is_some(), filter == "mapr");
    }
}

#[test]
fn bad_input_gives_status_codes() {
    let tmp = tempfile::tempdir().expect("a temporary folder");
    quick_log(&tmp.path().join("log"));
    let exe = tmp.path().join("bad_input");
    compile("tests/bad_input.c", &exe);
    let run = Command::new(&exe)
        .arg(tmp.path().join("log"))
        .output()
        .expect("running bad_input");
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success() && stdout.contains("all checks passed"),
        "bad_input (status {:?}):\n{}{}",
        run.status.code(),
        stdout,
        String::from_utf8_lossy(&run.stderr)
    );
}
