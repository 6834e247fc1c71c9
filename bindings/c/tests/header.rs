//! The committed header `include/auvnav.h` is what cbindgen makes of this
//! crate now: the test regenerates it and fails, showing the first line
//! that differs, when the committed file is stale.
//! `AUVNAV_BLESS=1 cargo test --release -p auvnav-c --test header` rewrites it.

use std::path::Path;

fn generated() -> String {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = cbindgen::Config::from_file(dir.join("cbindgen.toml"))
        .unwrap_or_else(|e| panic!("reading cbindgen.toml: {e}"));
    let bindings = cbindgen::Builder::new()
        .with_config(config)
        .with_src(dir.join("src/lib.rs"))
        .generate()
        .unwrap_or_else(|e| panic!("cbindgen could not parse the crate: {e}"));
    let mut out = Vec::new();
    bindings.write(&mut out);
    String::from_utf8(out).expect("cbindgen writes UTF-8")
}

#[test]
fn committed_header_is_current() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("include/auvnav.h");
    let fresh = generated();
    if std::env::var_os("AUVNAV_BLESS").is_some() {
        std::fs::write(&path, &fresh).expect("writing include/auvnav.h");
        return;
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    if committed != fresh {
        let (line, (old, new)) = committed
            .lines()
            .chain(std::iter::repeat("<end of file>"))
            .zip(fresh.lines().chain(std::iter::repeat("<end of file>")))
            .enumerate()
            .find(|(_, (a, b))| a != b)
            .unwrap_or((0, ("", "")));
        panic!(
            "include/auvnav.h is stale: line {} is `{old}` but cbindgen now writes `{new}`; \
             rerun with AUVNAV_BLESS=1 to regenerate it and commit the result",
            line + 1
        );
    }
    // What the header must declare for the example and hosts.
    for name in [
        "auvnav_navigator_from_log",
        "auvnav_navigator_new",
        "auvnav_push_imu",
        "auvnav_push_gps_fix",
        "auvnav_estimate",
        "auvnav_snapshot",
        "auvnav_restore",
        "auvnav_last_error",
        "AUVNAV_STATUS_NON_FINITE",
    ] {
        assert!(fresh.contains(name), "the header lacks `{name}`");
    }
}
