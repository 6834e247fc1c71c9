//! The benchmark's output: [`BenchReport`] (the JSON of `auvnav bench
//! --out`, keys stable, SPEC "CLI contract") with one [`BenchRecord`] per
//! (backend, N), the environment it ran in, and the readable table.
//!
//! Every `*_ns` figure is nanoseconds per particle-step (see
//! [`crate::bench`] for what each stage's step is): the median over the
//! repeats, and `*_ns_min` the fastest repeat; `null` where the backend
//! lacks the stage (the GPU weight stage) or a part of a derived figure.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use serde::Serialize;

use super::grid::BenchOptions;
use super::inputs::MissionRates;

/// The GPU adapter the records ran on, or why there was none.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum AdapterJson {
    /// The adapter in use.
    Found {
        /// Name as the driver reports it (lavapipe: `llvmpipe (LLVM ..)`).
        name: String,
        /// `DiscreteGpu`, `IntegratedGpu`, `VirtualGpu`, `Cpu` or `Other`.
        device_type: String,
        /// Graphics API backend (`Vulkan`).
        backend: String,
        /// Driver name and version.
        driver: String,
        /// True for a software adapter.
        software: bool,
    },
    /// No adapter could be used.
    Missing {
        /// What went wrong.
        error: String,
    },
}

/// One stage (CPU, [`crate::filter::particle::stage_clock`]) or kernel
/// (GPU, `file::entry`) of one sample, with its roofline accounting
/// ([`super::roofline`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StageFigure {
    /// Calls (dispatches) in the sample.
    pub calls: u64,
    /// ns per particle and call.
    pub ns_per_call: f64,
    /// The stage's share of the step: ns per particle and IMU step.
    pub ns_per_step: f64,
    /// Bytes read plus written per particle and call (`null`: no fixed
    /// count).
    pub bytes_per_particle: Option<f64>,
    /// Arithmetic per particle and call (documented estimate).
    pub flops_per_particle: Option<f64>,
    /// Achieved bandwidth (GB/s).
    pub gbps: Option<f64>,
    /// `gbps` over the measured peak (host copy on the CPU, device copy on
    /// the GPU): the fraction of the memory roofline.
    pub roofline_fraction: Option<f64>,
}

impl StageFigure {
    /// The figure of `calls` calls over `n` particles taking `secs` in a
    /// sample of `steps` IMU steps, with traffic `tr` and peak `peak_gbps`.
    pub fn new(
        secs: f64,
        n: usize,
        calls: u64,
        steps: u64,
        tr: Option<super::roofline::Traffic>,
        peak_gbps: Option<f64>,
    ) -> StageFigure {
        let nn = n as f64;
        let gbps = tr.and_then(|t| super::roofline::achieved_gbps(t.bytes, n, calls, secs));
        StageFigure {
            calls,
            ns_per_call: secs * 1e9 / (nn * calls.max(1) as f64),
            ns_per_step: secs * 1e9 / (nn * steps.max(1) as f64),
            bytes_per_particle: tr.map(|t| t.bytes),
            flops_per_particle: tr.map(|t| t.flops),
            gbps,
            roofline_fraction: gbps.zip(peak_gbps).map(|(g, p)| g / p),
        }
    }
}

/// One (backend, N): every stage's figures, ns per particle-step.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BenchRecord {
    /// `cpu` or `gpu`.
    pub backend: String,
    /// Particles.
    pub n: usize,
    /// Rayon threads of the CPU path (`null` for the GPU path).
    pub threads: Option<usize>,
    /// Adapter name (GPU records).
    pub adapter: Option<String>,
    /// IMU steps per timed propagate batch.
    pub steps: usize,
    /// Propagate, per particle and IMU step (median).
    pub propagate_ns: Option<f64>,
    /// Propagate, fastest repeat.
    pub propagate_ns_min: Option<f64>,
    /// One DVL update, per particle (median).
    pub weight_ns: Option<f64>,
    /// One DVL update, fastest repeat.
    pub weight_ns_min: Option<f64>,
    /// The mission's update mix, per particle and update (median).
    pub weight_mix_ns: Option<f64>,
    /// The update mix, fastest repeat.
    pub weight_mix_ns_min: Option<f64>,
    /// The resample tail, per particle and update (median).
    pub resample_ns: Option<f64>,
    /// The resample tail, fastest repeat.
    pub resample_ns_min: Option<f64>,
    /// The bootstrap filter per IMU step at the mission's rates (formula in
    /// [`crate::bench`]), from the medians.
    pub step_ns: Option<f64>,
    /// The same from the fastest repeats.
    pub step_ns_min: Option<f64>,
    /// One numpy-baseline step (propagate 1 IMU step + DVL weight +
    /// resample tail), per particle (median).
    pub sir_step_ns: Option<f64>,
    /// The same, fastest repeat.
    pub sir_step_ns_min: Option<f64>,
    /// The random draws of one propagation step alone, per particle
    /// (median; CPU only, `None` on the GPU).
    pub noise_ns: Option<f64>,
    /// The same, fastest repeat.
    pub noise_ns_min: Option<f64>,
    /// Iterations per timed repeat, by stage.
    pub iters: BTreeMap<String, u64>,
    /// Why this record has no figures (setup or run failed, or the filter
    /// does not run on this backend).
    pub error: Option<String>,
    /// How the stage figures were taken: `clock` (the CPU filter's stage
    /// clock) or `submission` (GPU: each kernel its own submission and
    /// wait).
    pub stage_timing: Option<String>,
    /// State components per particle (10: the model (12); 16 with biases).
    pub state_components: Option<usize>,
    /// Per stage (CPU) or kernel (GPU) of the mission phase.
    pub stages: BTreeMap<String, StageFigure>,
    /// The same for the SIR phase (one IMU step, one DVL update).
    pub sir_stages: BTreeMap<String, StageFigure>,
    /// Bytes per particle and IMU step of the mission step (the stages
    /// with a fixed count).
    pub bytes_per_particle_step: Option<f64>,
    /// Memory floor of the step: `bytes_per_particle_step` over the
    /// measured peak bandwidth (ns per particle and IMU step).
    pub floor_ns: Option<f64>,
    /// `floor_ns / step_ns`: how close the step is to its memory floor.
    pub floor_fraction: Option<f64>,
    /// GPU: bytes per particle of one SIR step (kernels with a count).
    pub sir_bytes_per_particle: Option<f64>,
    /// GPU: dispatches per SIR step.
    pub sir_dispatches: Option<f64>,
    /// GPU: predicted time of one SIR step at N = 10^6 on an H100 from
    /// the byte accounting at 3.35 TB/s (ms; bandwidth-bound, dispatch
    /// latency not included). SPEC's target: 0.2 ms.
    pub h100_step_ms_at_1e6: Option<f64>,
    /// GPU Rao-Blackwellised filter: words moved between host and device
    /// per measurement update of the mission loop, in units of N (both
    /// ways, estimates included; `gpu::rbpf_stages::Traffic`). Reading the
    /// whole population back at every update would be 122.
    pub host_device_words_per_update: Option<f64>,
}

impl BenchRecord {
    /// A record with no figures yet.
    pub fn empty(backend: &str, n: usize, steps: usize) -> BenchRecord {
        BenchRecord {
            backend: backend.to_string(),
            n,
            threads: None,
            adapter: None,
            steps,
            propagate_ns: None,
            propagate_ns_min: None,
            weight_ns: None,
            weight_ns_min: None,
            weight_mix_ns: None,
            weight_mix_ns_min: None,
            resample_ns: None,
            resample_ns_min: None,
            step_ns: None,
            step_ns_min: None,
            sir_step_ns: None,
            sir_step_ns_min: None,
            noise_ns: None,
            noise_ns_min: None,
            iters: BTreeMap::new(),
            error: None,
            stage_timing: None,
            state_components: None,
            stages: BTreeMap::new(),
            sir_stages: BTreeMap::new(),
            bytes_per_particle_step: None,
            floor_ns: None,
            floor_fraction: None,
            sir_bytes_per_particle: None,
            sir_dispatches: None,
            host_device_words_per_update: None,
            h100_step_ms_at_1e6: None,
        }
    }

    /// Sets the step's byte count and its floor at `peak_gbps`.
    pub fn set_floor(&mut self, bytes_per_particle_step: f64, peak_gbps: Option<f64>) {
        self.bytes_per_particle_step = Some(bytes_per_particle_step);
        self.floor_ns = peak_gbps
            .filter(|p| *p > 0.0)
            .map(|p| bytes_per_particle_step / p);
        self.floor_fraction = self.floor_ns.zip(self.step_ns).map(|(f, s)| f / s);
    }
}

/// The whole benchmark run (the JSON file).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BenchReport {
    /// `auvnav` version (Cargo).
    pub auvnav_version: String,
    /// `git describe --always --dirty` of the source tree, when git and the
    /// tree are there.
    pub git: Option<String>,
    /// UTC time the run started, `YYYY-MM-DDTHH:MM:SSZ`.
    pub date: String,
    /// The filter (`bootstrap`).
    pub filter: String,
    /// Its resampling scheme (`systematic`, `residual`, ...).
    pub resampling: String,
    /// True when the CPU filter ran its stages apart (`--cpu-staged`),
    /// false when it fused a resampling with the move after it (default).
    pub cpu_staged: bool,
    /// CPU model (`/proc/cpuinfo`), when readable.
    pub cpu_model: Option<String>,
    /// Logical CPUs the OS offers this process.
    pub host_cpus: usize,
    /// Rayon threads of the CPU path.
    pub threads: usize,
    /// Environment variables that change thread counts.
    pub env: BTreeMap<String, Option<String>>,
    /// The GPU adapter (`null` when the GPU was not asked for).
    pub adapter: Option<AdapterJson>,
    /// The rates behind `step_ns`.
    pub mission: MissionRates,
    /// Timed repeats per stage.
    pub repeats: usize,
    /// Least wall time per repeat (s).
    pub sample_s: f64,
    /// One record per (backend, N).
    pub records: Vec<BenchRecord>,
    /// Everything that failed (the CLI exits non-zero when not empty).
    pub errors: Vec<String>,
    /// Records of a filter that does not run on a backend (the GPU path
    /// has bootstrap, regularised, MCL and MAPR): not failures, the CLI exits zero.
    pub unsupported: Vec<String>,
    /// Host copy bandwidth (GB/s, read + write), measured at start when
    /// the CPU is benchmarked.
    pub host_bandwidth_gbps: Option<f64>,
    /// Device copy bandwidth (GB/s, read + write), measured at start when
    /// the GPU is benchmarked.
    pub device_bandwidth_gbps: Option<f64>,
    /// True when the adapter offers timestamp queries (the stage figures
    /// use submissions either way; see `stage_timing`).
    pub timestamp_query: Option<bool>,
    /// The bandwidth of the H100 prediction (TB/s).
    pub h100_tbps: f64,
}

fn cpu_model() -> Option<String> {
    let s = std::fs::read_to_string("/proc/cpuinfo").ok()?;
    s.lines()
        .find(|l| l.starts_with("model name") || l.starts_with("Model"))
        .and_then(|l| l.split_once(':'))
        .map(|(_, v)| v.trim().to_string())
}

fn git_describe() -> Option<String> {
    let dir = env!("CARGO_MANIFEST_DIR");
    let out = std::process::Command::new("git")
        .args(["-C", dir, "describe", "--always", "--dirty"])
        .stderr(std::process::Stdio::null())
        .output()
        .ok()?;
    let s = String::from_utf8(out.stdout).ok()?.trim().to_string();
    (out.status.success() && !s.is_empty()).then_some(s)
}

/// `secs` since the Unix epoch as `YYYY-MM-DDTHH:MM:SSZ` (proleptic
/// Gregorian, UTC; days-to-civil after H. Hinnant).
pub fn utc_timestamp(secs: u64) -> String {
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    )
}

impl BenchReport {
    /// An empty report for `opts`, with the environment filled in.
    pub fn new(opts: &BenchOptions, mission: MissionRates, threads: usize) -> BenchReport {
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        let env = ["RAYON_NUM_THREADS", "LP_NUM_THREADS"]
            .into_iter()
            .map(|k| (k.to_string(), std::env::var(k).ok()))
            .collect();
        BenchReport {
            auvnav_version: env!("CARGO_PKG_VERSION").to_string(),
            git: git_describe(),
            date: utc_timestamp(now),
            filter: opts.filter.clone(),
            resampling: opts.resampling.name().to_string(),
            cpu_staged: opts.timing.cpu_staged,
            cpu_model: cpu_model(),
            host_cpus: std::thread::available_parallelism().map_or(1, |n| n.get()),
            threads,
            env,
            adapter: None,
            mission,
            repeats: opts.timing.repeats,
            sample_s: opts.timing.sample_s,
            records: Vec::new(),
            errors: Vec::new(),
            unsupported: Vec::new(),
            host_bandwidth_gbps: None,
            device_bandwidth_gbps: None,
            timestamp_query: None,
            h100_tbps: super::roofline::H100_TBPS,
        }
    }

    /// Adds a record (its error, if any, to `errors` too).
    pub fn push(&mut self, r: BenchRecord) {
        if let Some(e) = &r.error {
            self.errors.push(format!("{} N={}: {e}", r.backend, r.n));
        }
        self.records.push(r);
    }

    /// Adds the record of a filter that does not run on its backend (its
    /// `error` says so; not a failure).
    pub fn push_unsupported(&mut self, r: BenchRecord) {
        if let Some(e) = &r.error {
            self.unsupported
                .push(format!("{} N={}: {e}", r.backend, r.n));
        }
        self.records.push(r);
    }

    /// True when something asked for could not be measured.
    pub fn failed(&self) -> bool {
        !self.errors.is_empty()
    }

    /// Pretty JSON.
    pub fn to_json(&self) -> crate::Result<String> {
        serde_json::to_string_pretty(self)
            .map_err(|e| crate::Error::Other(format!("bench JSON: {e}")))
    }

    /// The readable table: one line per record, medians in ns per
    /// particle-step, `-` where a figure is missing.
    pub fn table(&self) -> String {
        let f = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.2}"));
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{} filter, {} resampling, ns per particle-step (median of {}; step: wall per IMU step of the mission loop, {:.2} updates per IMU step)",
            self.filter, self.resampling, self.repeats, self.mission.updates_per_imu_step
        );
        if let Some(c) = &self.cpu_model {
            let _ = writeln!(s, "cpu: {c} ({} logical CPUs)", self.host_cpus);
        }
        match &self.adapter {
            Some(AdapterJson::Found {
                name, device_type, ..
            }) => {
                let _ = writeln!(s, "gpu: {name} ({device_type})");
            }
            Some(AdapterJson::Missing { error }) => {
                let _ = writeln!(s, "gpu: {error}");
            }
            None => {}
        }
        let _ = writeln!(
            s,
            "{:<7} {:>4} {:>9} {:>10} {:>9} {:>10} {:>9} {:>9} {:>9} {:>9} {:>8}",
            "backend",
            "thr",
            "N",
            "propagate",
            "weight",
            "weight_mix",
            "resample",
            "step",
            "sir_step",
            "noise",
            "floor"
        );
        let bw = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.1} GB/s"));
        let _ = writeln!(
            s,
            "peak copy bandwidth: host {}, device {}; floor = the step's bytes over it, as a share of step",
            bw(self.host_bandwidth_gbps),
            bw(self.device_bandwidth_gbps)
        );
        for r in &self.records {
            let thr = r.threads.map_or("-".to_string(), |t| t.to_string());
            if let Some(e) = &r.error {
                let _ = writeln!(s, "{:<7} {thr:>4} {:>9} error: {e}", r.backend, r.n);
                continue;
            }
            let _ = writeln!(
                s,
                "{:<7} {thr:>4} {:>9} {:>10} {:>9} {:>10} {:>9} {:>9} {:>9} {:>9} {:>8}",
                r.backend,
                r.n,
                f(r.propagate_ns),
                f(r.weight_ns),
                f(r.weight_mix_ns),
                f(r.resample_ns),
                f(r.step_ns),
                f(r.sir_step_ns),
                f(r.noise_ns),
                r.floor_fraction
                    .map_or("-".to_string(), |x| format!("{:.1}%", 100.0 * x))
            );
            if let Some(ms) = r.h100_step_ms_at_1e6 {
                let _ = writeln!(
                    s,
                    "        predicted H100 SIR step at N = 10^6: {ms:.3} ms ({:.0} B per particle over {} TB/s, {:.0} dispatches; SPEC target 0.2 ms)",
                    r.sir_bytes_per_particle.unwrap_or(f64::NAN),
                    self.h100_tbps,
                    r.sir_dispatches.unwrap_or(f64::NAN)
                );
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timestamps_match_known_dates() {
        assert_eq!(utc_timestamp(0), "1970-01-01T00:00:00Z");
        // 2000-02-29 12:34:56 UTC (a leap day in a year divisible by 400)
        assert_eq!(utc_timestamp(951_827_696), "2000-02-29T12:34:56Z");
        // 2024-12-31 23:59:59 UTC
        assert_eq!(utc_timestamp(1_735_689_599), "2024-12-31T23:59:59Z");
    }

    #[test]
    fn missing_figures_are_null_in_json_and_dashes_in_the_table() {
        let opts = BenchOptions::default();
        let rates = crate::bench::BenchInputs::seed().expect("inputs").rates;
        let mut rep = BenchReport::new(&opts, rates, 2);
        let mut r = BenchRecord::empty("gpu", 1000, 10);
        r.propagate_ns = Some(12.5);
        rep.push(r);
        let v: serde_json::Value =
            serde_json::from_str(&rep.to_json().expect("json")).expect("parses");
        assert_eq!(v["records"][0]["propagate_ns"], 12.5);
        assert!(v["records"][0]["weight_ns"].is_null());
        assert!(!rep.failed());
        let t = rep.table();
        assert!(t.contains("12.50") && t.contains(" - "), "{t}");
        rep.push(BenchRecord {
            error: Some("out of memory".into()),
            ..BenchRecord::empty("gpu", 10, 10)
        });
        assert!(rep.failed());
    }
}
