//! The committed header `include/auvnav.h` is what cbindgen makes of this
//! crate now: the test runs the generator (`bindings/c/header-gen`, its own
//! workspace so that cbindgen's dependencies leave the engine's builds
//! alone) in check mode, which fails, naming the first line that differs,
//! when the committed file is stale.

use std::path::Path;
use std::process::Command;

#[test]
fn committed_header_is_current() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args(["run", "--quiet", "--locked", "--manifest-path"])
        .arg(dir.join("header-gen/Cargo.toml"))
        .args(["--", "--check"])
        .output()
        .expect("running cargo for the header generator");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // What hosts and the example rely on is declared.
    let header = std::fs::read_to_string(dir.join("include/auvnav.h")).expect("include/auvnav.h");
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
        assert!(header.contains(name), "the header lacks `{name}`");
    }
}
