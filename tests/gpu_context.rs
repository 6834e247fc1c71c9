//! The GPU context on whatever adapter this machine has (lavapipe in CI).
#![cfg(feature = "gpu")]

use auvnav::backend::gpu::{gpu_or_skip, GpuContext};

#[test]
fn context_reports_adapter_and_limits() {
    let Some(ctx) = gpu_or_skip() else { return };
    let info = ctx.adapter_info();
    println!("adapter: {info} driver {}", info.driver);
    println!("limits: {:?}", ctx.limits());
    assert!(!info.name.is_empty());
    let l = ctx.limits();
    assert!(l.max_workgroups_per_dimension >= 65535);
    assert!(l.max_invocations_per_workgroup >= 256);
    assert!(l.max_storage_buffer_binding_size >= 128 << 20);
    // The shared context is built once.
    let again = GpuContext::shared().expect("shared context");
    assert!(std::ptr::eq(ctx, again));
}

/// Runs this binary's adapter test again with no Vulkan driver visible
/// (`VK_ICD_FILENAMES` and `VK_DRIVER_FILES` point at nothing) and the
/// given environment; returns (success, stdout + stderr).
fn without_adapter(env: &[(&str, &str)]) -> (bool, String) {
    let exe = std::env::current_exe().expect("the test binary");
    let mut c = std::process::Command::new(exe);
    c.args([
        "--exact",
        "context_reports_adapter_and_limits",
        "--test-threads",
        "1",
    ])
    .env("VK_ICD_FILENAMES", "/nonexistent/icd.json")
    .env("VK_DRIVER_FILES", "/nonexistent/icd.json")
    .env_remove("AUVNAV_SKIP_GPU")
    .env_remove("CI")
    .env_remove("RUST_BACKTRACE");
    for (k, v) in env {
        c.env(k, v);
    }
    let o = c.output().expect("the test binary runs");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    (o.status.success(), text)
}

/// No silent skip: without an adapter a GPU test fails, unless
/// `AUVNAV_SKIP_GPU=1` is set; a skip is written to stderr past libtest's
/// capture (the child runs without `--nocapture`) and names the test; under
/// `CI` a missing adapter fails even with `AUVNAV_SKIP_GPU=1`.
#[test]
fn a_missing_adapter_fails_unless_skipping_is_asked_for() {
    let (ok, out) = without_adapter(&[]);
    assert!(
        !out.contains("adapter: "),
        "VK_ICD_FILENAMES=/nonexistent still found an adapter:\n{out}"
    );
    assert!(!ok, "passed without an adapter:\n{out}");
    assert!(
        out.contains("no GPU adapter is usable") && out.contains("AUVNAV_SKIP_GPU=1"),
        "the failure does not say why or how to skip:\n{out}"
    );
    for off in ["0", "", "true"] {
        let (ok, out) = without_adapter(&[("AUVNAV_SKIP_GPU", off)]);
        assert!(!ok, "AUVNAV_SKIP_GPU={off:?} skipped:\n{out}");
    }
    let (ok, out) = without_adapter(&[("AUVNAV_SKIP_GPU", "1")]);
    assert!(ok, "AUVNAV_SKIP_GPU=1 did not skip:\n{out}");
    assert!(
        out.contains("SKIPPED context_reports_adapter_and_limits: no GPU adapter"),
        "the skip is not on stderr:\n{out}"
    );
    for ci in ["true", "1"] {
        let (ok, out) = without_adapter(&[("AUVNAV_SKIP_GPU", "1"), ("CI", ci)]);
        assert!(!ok, "CI={ci} with AUVNAV_SKIP_GPU=1 skipped:\n{out}");
        assert!(out.contains("no GPU adapter is usable"), "{out}");
    }
}
