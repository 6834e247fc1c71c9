//! Generates the C header of `auvnav-c` with cbindgen from its sources
//! (`bindings/c/src`, settings in `bindings/c/cbindgen.toml`):
//!
//! ```text
//! cargo run --manifest-path bindings/c/header-gen/Cargo.toml -- --check   # exit 1 when include/auvnav.h is stale
//! cargo run --manifest-path bindings/c/header-gen/Cargo.toml -- --write   # rewrite it
//! ```

use std::path::Path;
use std::process::ExitCode;

/// The header cbindgen makes of the crate in `crate_dir` now.
fn generate(crate_dir: &Path) -> Result<String, String> {
    let config = cbindgen::Config::from_file(crate_dir.join("cbindgen.toml"))
        .map_err(|e| format!("reading cbindgen.toml: {e}"))?;
    let bindings = cbindgen::Builder::new()
        .with_config(config)
        .with_src(crate_dir.join("src/lib.rs"))
        .generate()
        .map_err(|e| format!("cbindgen could not parse bindings/c/src: {e}"))?;
    let mut out = Vec::new();
    bindings.write(&mut out);
    String::from_utf8(out).map_err(|e| format!("cbindgen wrote non-UTF-8: {e}"))
}

/// The first line (1-based) where `a` and `b` differ, with both lines.
fn first_difference(a: &str, b: &str) -> Option<(usize, String, String)> {
    let end = || std::iter::repeat("<end of file>");
    a.lines()
        .chain(end())
        .zip(b.lines().chain(end()))
        .take(a.lines().count().max(b.lines().count()) + 1)
        .enumerate()
        .find(|(_, (x, y))| x != y)
        .map(|(i, (x, y))| (i + 1, x.to_string(), y.to_string()))
}

fn main() -> ExitCode {
    let crate_dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let header = crate_dir.join("include/auvnav.h");
    let mode = std::env::args().nth(1).unwrap_or_default();
    let fresh = match generate(&crate_dir) {
        Ok(h) => h,
        Err(e) => {
            eprintln!("auvnav-c-header: {e}");
            return ExitCode::FAILURE;
        }
    };
    match mode.as_str() {
        "--write" => match std::fs::write(&header, &fresh) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("auvnav-c-header: writing {}: {e}", header.display());
                ExitCode::FAILURE
            }
        },
        "--check" => {
            let committed = std::fs::read_to_string(&header).unwrap_or_default();
            match first_difference(&committed, &fresh) {
                None => ExitCode::SUCCESS,
                Some((line, old, new)) => {
                    eprintln!(
                        "{} is stale: line {line} is `{old}` but cbindgen now writes `{new}`; \
                         run `cargo run --manifest-path bindings/c/header-gen/Cargo.toml -- --write` \
                         and commit the header",
                        header.display()
                    );
                    ExitCode::FAILURE
                }
            }
        }
        other => {
            eprintln!("usage: auvnav-c-header --check|--write (got `{other}`)");
            ExitCode::from(2)
        }
    }
}
