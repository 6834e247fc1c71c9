//! `auvnav bench` end to end: the JSON of a small CPU run has every field
//! present, positive and finite, its clocked stages nest inside the timed
//! loop (propagate + update <= step; weight + normalise + after <=
//! update), for every particle filter kind, with the state traffic of the
//! roofline accounting equal to the count from the layout (8 bytes per
//! state component per pass) and positive roofline fractions, at most
//! 1.5 on the GPU;
//! the figure is written beside the JSON; bad arguments fail naming the
//! parameter and what is accepted, without writing a file; with no Vulkan
//! driver visible the CPU part is still written and the run exits
//! non-zero naming the adapter; the GPU variant (bootstrap, MAPR, and a
//! kind without a GPU path) runs where an adapter is (`gpu_or_skip`).
//! Timings are never asserted, only their presence and arithmetic.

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

/// A short run: one repeat, 20 ms samples, 2 IMU steps per estimate.
fn quick<'a>(backend: &'a str, out: &'a str) -> Vec<&'a str> {
    quick_filter("bootstrap", backend, out)
}

fn quick_filter<'a>(filter: &'a str, backend: &'a str, out: &'a str) -> Vec<&'a str> {
    vec![
        "bench",
        "--filter",
        filter,
        "--steps",
        "2",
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

// the CPU record has every figure, `noise` (its RNG share) included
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
    assert_eq!(r["stage_timing"], "clock");
    check_cpu_stages(r);
    assert!(out.with_extension("png").exists() && out.with_extension("svg").exists());
}

fn stage<'a>(r: &'a Value, set: &str, name: &str) -> &'a Value {
    let s = &r[set][name];
    assert!(s.is_object(), "{set}.{name} missing: {}", r[set]);
    s
}

/// The CPU record's stage clock: the stages nest inside the timed loop
/// and the roofline figures are consistent.
fn check_cpu_stages(r: &Value) {
    let ns = |name: &str| positive(stage(r, "stages", name), "ns_per_step");
    let step = positive(r, "step_ns");
    let tol = 1.0 + 1e-9;
    // propagate and the updates are timed inside the loop (the estimate
    // and the loop's own work are the rest)
    assert!(
        ns("propagate") + ns("update") <= step * tol,
        "stages exceed the step: {r}"
    );
    let after = ns("after");
    assert!(ns("weight") + ns("normalise") + after <= ns("update") * tol);
    let inner: f64 = ["resample", "jitter"]
        .iter()
        .filter(|s| r["stages"][**s].is_object())
        .map(|s| ns(s))
        .sum();
    // resampling and kernels run inside the update (in `after`, or in the
    // auxiliary filter's two-stage weight)
    assert!(inner <= ns("update") * tol, "resample + jitter > update");
    // the record's keys come from the same sample
    let prop = positive(r, "propagate_ns");
    assert!(
        (prop - ns("propagate")).abs() <= 1e-9 * prop,
        "propagate_ns"
    );
    roofline_in_range(r, "stages", f64::INFINITY);
    roofline_in_range(r, "sir_stages", f64::INFINITY);
    let floor = positive(r, "floor_ns");
    assert!((floor / step - positive(r, "floor_fraction")).abs() < 1e-9);
}

/// Every stage with a byte count has a positive roofline fraction, at
/// most `cap`: 1.5 on the GPU (its kernels hold a submission each, far
/// below the copy peak); on the CPU none (`f64::INFINITY`): at N = 1000 a
/// stage's data sits in cache and may beat the DRAM copy peak.
fn roofline_in_range(r: &Value, set: &str, cap: f64) {
    let stages = r[set].as_object().expect("stages");
    assert!(!stages.is_empty(), "{set} empty");
    for (name, s) in stages {
        if s["bytes_per_particle"].is_null() {
            continue;
        }
        let f = positive(s, "roofline_fraction");
        assert!(f <= cap, "{set}.{name}: roofline fraction {f}");
        positive(s, "gbps");
    }
}

/// State words of a kind's model: the chapter's 10-state model (12)
/// (velocity 3, position 3, quaternion 4), or 16 with the gyro and
/// accelerometer biases (the RBPF's particles).
fn state_words(filter: &str) -> f64 {
    if filter == "rbpf" {
        16.0
    } else {
        3.0 + 3.0 + 4.0
    }
}

#[test]
fn every_particle_filter_runs_on_the_cpu() {
    let dir = tempfile::tempdir().expect("tempdir");
    for filter in [
        "bootstrap",
        "regularized",
        "mcl",
        "auxiliary",
        "mapr",
        "rbpf",
    ] {
        let out = dir.path().join(format!("{filter}.json"));
        let out_s = out.to_str().expect("utf-8 path");
        let o = auvnav(&quick_filter(filter, "cpu", out_s), &[]);
        assert!(o.status.success(), "{filter}: {}", stderr(&o));
        let v = read_json(&out);
        assert_eq!(v["filter"], filter);
        positive(&v, "host_bandwidth_gbps");
        let r = &v["records"][0];
        assert!(r["error"].is_null(), "{filter}: {}", r["error"]);
        for k in [
            "propagate_ns",
            "weight_ns",
            "weight_mix_ns",
            "resample_ns",
            "step_ns",
            "sir_step_ns",
        ] {
            positive(r, k);
        }
        let nx = positive(r, "state_components");
        assert_eq!(nx, state_words(filter), "{filter}");
        check_cpu_stages(r);
        if filter != "rbpf" {
            // read and write the state once per propagation call
            let b = positive(stage(r, "stages", "propagate"), "bytes_per_particle");
            assert_eq!(b, 2.0 * 4.0 * nx, "{filter}");
        }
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
        &with("--filter", "ekf"),
        &[
            "--filter",
            "not benchmarked",
            "bootstrap, regularized, mcl, auxiliary, mapr, rbpf",
        ],
    );
    fails_with(&with("--filter", "kalman"), &["--filter", "unknown filter"]);
    fails_with(&with("--threads", "0"), &["--threads"]);
    fails_with(&with("--repeats", "0"), &["--repeats"]);
    let mut a = quick("cpu", out_s);
    a.extend(["--resampling", "best"]);
    fails_with(
        &auvnav(&a, &[]),
        &["resampling", "`best`", "residual, metropolis"],
    );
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
    for k in [
        "propagate_ns",
        "weight_ns",
        "weight_mix_ns",
        "resample_ns",
        "step_ns",
        "sir_step_ns",
    ] {
        positive(r, k);
    }
    // the RNG share is a CPU figure
    assert!(r["noise_ns"].is_null(), "{}", r["noise_ns"]);
    check_gpu_record(&v, r);
}

/// A GPU record's kernel accounting: the state kernels move 8 bytes per
/// component, fractions in (0, 1.5], an H100 prediction.
fn check_gpu_record(v: &Value, r: &Value) {
    positive(v, "device_bandwidth_gbps");
    assert!(v["timestamp_query"].is_boolean());
    assert_eq!(r["stage_timing"], "submission");
    let nx = positive(r, "state_components");
    assert_eq!(nx, 3.0 + 3.0 + 4.0);
    let b = |k: &str| positive(stage(r, "stages", k), "bytes_per_particle");
    assert_eq!(b("propagate::propagate"), 8.0 * nx);
    assert_eq!(b("resample::gather"), 4.0 + 8.0 * nx, "ancestor + state");
    roofline_in_range(r, "stages", 1.5);
    roofline_in_range(r, "sir_stages", 1.5);
    let ms = positive(r, "h100_step_ms_at_1e6");
    let want = positive(r, "sir_bytes_per_particle") * 1e6 / 3.35e12 * 1e3;
    assert!((ms - want).abs() <= 1e-12 * want.max(1.0));
}

#[cfg(feature = "gpu")]
#[test]
fn gpu_runs_mapr_and_the_auxiliary_filter() {
    if auvnav::backend::gpu::gpu_or_skip().is_none() {
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("m.json");
    let out_s = out.to_str().expect("utf-8 path");
    let o = auvnav(&quick_filter("mapr", "gpu", out_s), &[]);
    assert!(o.status.success(), "stderr: {}", stderr(&o));
    let v = read_json(&out);
    let r = &v["records"][0];
    assert!(r["error"].is_null(), "{}", r["error"]);
    positive(r, "step_ns");
    check_gpu_record(&v, r);
    // every particle kind has a GPU path now, the auxiliary filter last:
    // both backends time it, nothing unsupported
    let out = dir.path().join("r.json");
    let out_s = out.to_str().expect("utf-8 path");
    let o = auvnav(&quick_filter("auxiliary", "cpu,gpu", out_s), &[]);
    assert!(o.status.success(), "stderr: {}", stderr(&o));
    let v = read_json(&out);
    let recs = v["records"].as_array().expect("records");
    assert_eq!(recs.len(), 2);
    for r in recs {
        assert!(r["error"].is_null(), "{}", r["error"]);
        positive(r, "step_ns");
    }
    assert_eq!(v["errors"].as_array().map(Vec::len), Some(0));
    assert_eq!(v["unsupported"].as_array().map(Vec::len), Some(0));
}

/// `--resampling` reaches the GPU filter: the residual and Metropolis
/// kernels are among the timed stages, the JSON names the scheme.
#[cfg(feature = "gpu")]
#[test]
fn gpu_bench_times_residual_and_metropolis() {
    if auvnav::backend::gpu::gpu_or_skip().is_none() {
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    for (scheme, kernel) in [
        ("residual", "residual::residual_draw"),
        ("metropolis", "resample::metropolis"),
    ] {
        let out = dir.path().join(format!("{scheme}.json"));
        let out_s = out.to_str().expect("utf-8 path");
        let mut a = quick("gpu", out_s);
        a.extend(["--resampling", scheme]);
        let o = auvnav(&a, &[]);
        assert!(o.status.success(), "{scheme}: stderr: {}", stderr(&o));
        let v = read_json(&out);
        assert_eq!(v["resampling"], scheme);
        let r = &v["records"][0];
        assert!(r["error"].is_null(), "{scheme}: {}", r["error"]);
        positive(r, "step_ns");
        positive(stage(r, "sir_stages", kernel), "ns_per_step");
    }
}

/// The GPU Rao-Blackwellised filter's record: its step timed, and the
/// host-device words of its updates counted (population resident on the
/// device: well under the 122 N words a measurement of reading it back at
/// every update, and more than the N log-weights alone).
#[cfg(feature = "gpu")]
#[test]
fn gpu_rbpf_record_counts_its_host_device_words() {
    if auvnav::backend::gpu::gpu_or_skip().is_none() {
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("rbpf.json");
    let out_s = out.to_str().expect("utf-8 path");
    let o = auvnav(&quick_filter("rbpf", "gpu", out_s), &[]);
    assert!(o.status.success(), "stderr: {}", stderr(&o));
    let v = read_json(&out);
    let r = &v["records"][0];
    assert!(r["error"].is_null(), "{}", r["error"]);
    positive(r, "step_ns");
    positive(r, "sir_step_ns");
    let words = positive(r, "host_device_words_per_update");
    assert!((1.0..61.0).contains(&words), "{words} N words an update");
}
