//! `auvnav bench` end to end: the JSON of a small CPU run has every field
//! present, positive and finite, and its derived `step_ns` follows the
//! documented formula; bad arguments fail naming the parameter and what is
//! accepted, without writing a file; with no Vulkan driver visible the CPU
//! part is still written and the run exits non-zero naming the adapter;
//! the GPU variant runs where an adapter is (`gpu_or_skip`). Timings are
//! never asserted, only their presence and arithmetic.

use std::path::Path;
use std::process::{Command, Output};

use serde_json::Value;

fn auvnav(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_auvnav"));
    c.args(args).env_remove("RUST_BACKTRACE");
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("auvnav runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn fails_with(o: &Output, needles: &[&str]) {
    let err = stderr(o);
    assert!(!o.status.success(), "expected failure; stderr: {err}");
    for n in needles {
        assert!(err.contains(n), "stderr lacks `{n}`: {err}");
    }
    assert!(!err.contains("panicked"), "panic: {err}");
}

fn read_json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).expect("JSON written")).expect("valid JSON")
}

/// A short run: one repeat, 20 ms samples.
fn quick<'a>(backend: &'a str, out: &'a str) -> Vec<&'a str> {
    vec![
        "bench",
        "--filter",
        "bootstrap",
        "--n",
        "1000",
        "--backend",
        backend,
        "--repeats",
        "1",
        "--sample-ms",
        "20",
        "--threads",
        "1",
        "--quiet",
        "--out",
        out,
    ]
}

fn positive(rec: &Value, key: &str) -> f64 {
    let v = rec[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} is not a number: {}", rec[key]));
    assert!(v.is_finite() && v > 0.0, "{key} = {v}");
    v
}

// the CPU path has every stage, `noise` (its RNG share) included
const STAGES: [&str; 6] = [
    "propagate",
    "weight",
    "weight_mix",
    "resample",
    "sir_step",
    "noise",
];

#[test]
fn cpu_run_writes_complete_json() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("sub/b.json");
    let out_s = out.to_str().expect("utf-8 path");
    let o = auvnav(&quick("cpu", out_s), &[]);
    assert!(o.status.success(), "stderr: {}", stderr(&o));
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(
        table.contains("propagate") && table.contains("1000"),
        "{table}"
    );
    let v = read_json(&out);
    assert_eq!(v["auvnav_version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(v["filter"], "bootstrap");
    assert_eq!(v["threads"], 1);
    assert!(v["adapter"].is_null(), "no GPU asked for: {}", v["adapter"]);
    assert_eq!(v["errors"].as_array().map(Vec::len), Some(0));
    let date = v["date"].as_str().expect("date");
    assert!(
        date.len() == 20 && date.ends_with('Z') && date.as_bytes()[10] == b'T',
        "{date}"
    );
    let rates = &v["mission"];
    let u = positive(rates, "updates_per_imu_step");
    let sum =
        positive(rates, "dvl_hz") + positive(rates, "compass_hz") + positive(rates, "depth_hz");
    assert!((u - sum / positive(rates, "imu_hz")).abs() < 1e-12);
    let recs = v["records"].as_array().expect("records");
    assert_eq!(recs.len(), 1);
    let r = &recs[0];
    assert_eq!(r["backend"], "cpu");
    assert_eq!(r["n"], 1000);
    assert_eq!(r["threads"], 1);
    assert!(r["error"].is_null());
    for s in STAGES.iter().copied().chain(["step"]) {
        let med = positive(r, &format!("{s}_ns"));
        let min = positive(r, &format!("{s}_ns_min"));
        assert!(min <= med * (1.0 + 1e-12), "{s}: min {min} > median {med}");
    }
    // the documented formula: step = propagate + u (weight_mix + resample)
    for suffix in ["_ns", "_ns_min"] {
        let g = |s: &str| positive(r, &format!("{s}{suffix}"));
        let want = g("propagate") + u * (g("weight_mix") + g("resample"));
        assert!((g("step") - want).abs() <= 1e-9 * want, "step{suffix}");
    }
}

#[test]
fn bad_arguments_name_the_parameter() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("never.json");
    let out_s = out.to_str().expect("utf-8 path");
    let with = |key: &str, val: &'static str| {
        let mut a = quick("cpu", out_s);
        let i = a.iter().position(|x| *x == key).expect("key in args");
        a[i + 1] = val;
        auvnav(&a, &[])
    };
    fails_with(
        &with("--n", "1000,abc"),
        &["--n", "`abc`", "comma-separated"],
    );
    fails_with(&with("--n", "0"), &["--n", "`0`"]);
    fails_with(
        &with("--backend", "cuda"),
        &["--backend", "`cuda`", "accepted: cpu, gpu"],
    );
    fails_with(&with("--backend", "cpu,cpu"), &["--backend", "twice"]);
    fails_with(
        &with("--filter", "mapr"),
        &["--filter", "not benchmarked", "bootstrap"],
    );
    fails_with(&with("--filter", "kalman"), &["--filter", "unknown filter"]);
    fails_with(&with("--threads", "0"), &["--threads"]);
    fails_with(&with("--repeats", "0"), &["--repeats"]);
    assert!(!out.exists(), "bad arguments must not write the JSON");
}

#[test]
fn no_adapter_keeps_the_cpu_records_and_fails() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("b.json");
    let out_s = out.to_str().expect("utf-8 path");
    // hide every Vulkan driver from the loader: no adapter at all
    let none = [
        ("VK_ICD_FILENAMES", "/nonexistent/icd.json"),
        ("VK_DRIVER_FILES", "/nonexistent/icd.json"),
    ];
    let o = auvnav(&quick("cpu,gpu", out_s), &none);
    fails_with(&o, &["--backend gpu", "adapter", out_s]);
    let v = read_json(&out);
    let err = v["adapter"]["error"].as_str().expect("adapter.error");
    assert!(err.contains("adapter"), "{err}");
    let recs = v["records"].as_array().expect("records");
    assert_eq!(recs.len(), 1, "only the CPU record");
    assert_eq!(recs[0]["backend"], "cpu");
    positive(&recs[0], "step_ns");
}

#[cfg(feature = "gpu")]
#[test]
fn gpu_run_records_the_adapter() {
    let Some(ctx) = auvnav::backend::gpu::gpu_or_skip() else {
        return;
    };
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("g.json");
    let out_s = out.to_str().expect("utf-8 path");
    let o = auvnav(&quick("gpu", out_s), &[]);
    assert!(o.status.success(), "stderr: {}", stderr(&o));
    let v = read_json(&out);
    let a = &v["adapter"];
    assert_eq!(a["name"], ctx.adapter_info().name.as_str());
    assert_eq!(a["device_type"], ctx.adapter_info().device_type.as_str());
    assert!(a["driver"].is_string());
    let r = &v["records"][0];
    assert_eq!(r["backend"], "gpu");
    assert_eq!(r["adapter"], a["name"]);
    assert!(r["threads"].is_null());
    positive(r, "propagate_ns");
    positive(r, "resample_ns");
    // until the GPU weight stage exists its figures (and the step built on
    // them) are null; once it does they must be positive
    for s in ["weight", "weight_mix", "sir_step", "step"] {
        let key = format!("{s}_ns");
        assert!(
            r[&key].is_null() || r[&key].as_f64().is_some_and(|x| x > 0.0),
            "{key}"
        );
    }
    assert_eq!(r["step_ns"].is_null(), r["weight_mix_ns"].is_null());
    // the RNG share is a CPU figure
    assert!(r["noise_ns"].is_null(), "{}", r["noise_ns"]);
}
