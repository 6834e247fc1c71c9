//! `ParticleConfig`: the parameters of the particle filters (population,
//! state model, resampling, regularisation, injection, MAPR), a serde struct
//! with a documented default for every key, so a TOML `[particle]` table
//! needs only the keys it changes. The shared filter parameters (process
//! noise, initial sigmas, sensors used) stay in
//! [`crate::filter::FilterConfig`].
//!
//! ```toml
//! particles = 1000
//! model = "nav10"            # or "bias16"
//! resampling = "systematic"  # multinomial | stratified | systematic | residual | metropolis
//! resample = "ess"           # "always" (SIR) or "ess" (SIS with resampling)
//! ess_threshold = 0.5        # resample when N_eff < threshold * N
//! collapse_ess = 1.5         # N_eff below this (particles) is a degeneracy event
//! kernel_scale = 1.0         # x h_opt
//! mcl_fraction = 0.05        # MCL: share of particles drawn from the measurement
//! compass_injection = true   # compass pins the attitude for MCL/MAPR draws
//! filter_index = 0           # Philox key word (batched filters)
//! [roughening]               # after every resampling (0 = none), 1-sigma
//! vel = 0.0
//! pos = 0.0
//! att = 0.0
//! gyro_bias = 0.0
//! accel_bias = 0.0
//! [kernel_floor]             # added to every kernel, 1-sigma
//! vel = 5e-4
//! pos = 5e-3
//! att = 2e-4
//! gyro_bias = 2e-5
//! accel_bias = 2e-4
//! [mapr]
//! rho_min = 0.05
//! rho_max = 0.5
//! beta = 0.1
//! resample_below = 0.02      # full regularised resampling below this N_eff / N
//! ```

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::backend::cpu::store::StateModel;
use crate::filter::resampling::ResamplingScheme;
use crate::{Error, Result};

/// When to resample (bootstrap, regularised, MCL).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ResamplePolicy {
    /// After every update (SIR, (71)-(72) with resampling each step).
    Always,
    /// When `N_eff < ess_threshold * N` (SIS with resampling).
    #[default]
    Ess,
}

/// Per-component 1-sigmas in the error space `[v, p, theta, b_g, b_a]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ErrorSigmas {
    /// Body velocity (m/s).
    pub vel: f64,
    /// Position (m).
    pub pos: f64,
    /// Attitude (rad, body-frame rotation vector).
    pub att: f64,
    /// Gyro bias (rad/s), 16-state model.
    pub gyro_bias: f64,
    /// Accelerometer bias (m/s^2), 16-state model.
    pub accel_bias: f64,
}

impl ErrorSigmas {
    /// All zero.
    pub const ZERO: ErrorSigmas = ErrorSigmas {
        vel: 0.0,
        pos: 0.0,
        att: 0.0,
        gyro_bias: 0.0,
        accel_bias: 0.0,
    };

    /// The first `n_err` (9 or 15) per-component sigmas.
    pub fn expand(&self, n_err: usize) -> Vec<f64> {
        let mut v = Vec::with_capacity(n_err);
        for (k, s) in [
            self.vel,
            self.pos,
            self.att,
            self.gyro_bias,
            self.accel_bias,
        ]
        .into_iter()
        .enumerate()
        {
            if 3 * k < n_err {
                v.extend([s; 3]);
            }
        }
        v
    }

    fn all(&self) -> [(&'static str, f64); 5] {
        [
            ("vel", self.vel),
            ("pos", self.pos),
            ("att", self.att),
            ("gyro_bias", self.gyro_bias),
            ("accel_bias", self.accel_bias),
        ]
    }
}

impl Default for ErrorSigmas {
    /// The kernel floor's defaults (a tenth of the finest sensor's figure
    /// for each sub-state, so they never dominate a healthy kernel).
    fn default() -> Self {
        ErrorSigmas {
            vel: 5e-4,
            pos: 5e-3,
            att: 2e-4,
            gyro_bias: 2e-5,
            accel_bias: 2e-4,
        }
    }
}

/// MAPR's parameters (SPEC, "MAPR notes"; a reconstruction).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MaprParams {
    /// Least proportion of particles replaced per update. Default 0.05.
    pub rho_min: f64,
    /// Largest proportion replaced per update. Default 0.5.
    pub rho_max: f64,
    /// Share of the replacements drawn from the measurement likelihood.
    /// Default 0.1.
    pub beta: f64,
    /// Full (regularised) resampling when `N_eff < resample_below * N`,
    /// before the partial step: MAPR's degeneracy recovery (the kept
    /// particles would otherwise keep a collapsed weight set for ever).
    /// Default 0.02; 0 disables.
    pub resample_below: f64,
}

impl Default for MaprParams {
    fn default() -> Self {
        MaprParams {
            rho_min: 0.05,
            rho_max: 0.5,
            beta: 0.1,
            resample_below: 0.02,
        }
    }
}

fn zero_roughening() -> ErrorSigmas {
    ErrorSigmas::ZERO
}

/// The particle filters' parameters (see the module docs for the TOML form).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ParticleConfig {
    /// Number of particles N. Default 1000 (the chapter's).
    pub particles: usize,
    /// `nav10` (the chapter's 10 states) or `bias16` (plus gyro and
    /// accelerometer biases). Default `nav10`.
    pub model: StateModel,
    /// Resampling scheme of (73). Default `systematic`.
    pub resampling: ResamplingScheme,
    /// `always` (SIR) or `ess` (SIS with resampling). Default `ess`.
    pub resample: ResamplePolicy,
    /// Resample when `N_eff < ess_threshold * N`. Default 0.5.
    pub ess_threshold: f64,
    /// An update leaving `N_eff` below this many particles (or every weight
    /// zero) is a degeneracy event: counted, and recovered from (see the
    /// filters' docs). Default 1.5.
    pub collapse_ess: f64,
    /// Metropolis resampling: bias bound per chain. Default 0.01.
    pub metropolis_epsilon: f64,
    /// Metropolis resampling: cap on iterations. Default 256.
    pub metropolis_max_iter: usize,
    /// Roughening after resampling (Gordon, Salmond & Smith 1993), 1-sigma
    /// per component. Default 0 (none).
    #[serde(default = "zero_roughening")]
    pub roughening: ErrorSigmas,
    /// Multiplies the kernel bandwidth `h_opt` (74). Default 1.
    pub kernel_scale: f64,
    /// Added (in quadrature) to every kernel, so that a collapsed population
    /// is still spread. Defaults in [`ErrorSigmas::default`].
    pub kernel_floor: ErrorSigmas,
    /// MCL (75): the share of particles drawn from the measurement at each
    /// resampling. Default 0.05.
    pub mcl_fraction: f64,
    /// MCL/MAPR: the compass pins the attitude (roll, pitch, heading from
    /// the field) for measurement draws. Default true.
    pub compass_injection: bool,
    /// MAPR.
    pub mapr: MaprParams,
    /// The filter's index in the Philox key ([`crate::rng::philox_key`]).
    /// Default 0.
    pub filter_index: u32,
}

impl Default for ParticleConfig {
    fn default() -> Self {
        ParticleConfig {
            particles: 1000,
            model: StateModel::Nav10,
            resampling: ResamplingScheme::Systematic,
            resample: ResamplePolicy::Ess,
            ess_threshold: 0.5,
            collapse_ess: 1.5,
            metropolis_epsilon: 0.01,
            metropolis_max_iter: 256,
            roughening: ErrorSigmas::ZERO,
            kernel_scale: 1.0,
            kernel_floor: ErrorSigmas::default(),
            mcl_fraction: 0.05,
            compass_injection: true,
            mapr: MaprParams::default(),
            filter_index: 0,
        }
    }
}

fn check(name: &str, x: f64, ok: bool, expected: &str) -> Result<()> {
    if ok && x.is_finite() {
        Ok(())
    } else {
        Err(Error::param(name, format!("got {x}; expected {expected}")))
    }
}

impl ParticleConfig {
    /// True when every parameter has its default value.
    pub fn is_default(&self) -> bool {
        *self == ParticleConfig::default()
    }

    /// Check every value's range.
    pub fn validate(&self) -> Result<()> {
        if self.particles < 2 || self.particles > (1 << 28) {
            return Err(Error::param(
                "particle.particles",
                format!("got {}; expected 2 ..= 2^28", self.particles),
            ));
        }
        check(
            "particle.ess_threshold",
            self.ess_threshold,
            (0.0..=1.0).contains(&self.ess_threshold),
            "0 ..= 1",
        )?;
        check(
            "particle.collapse_ess",
            self.collapse_ess,
            self.collapse_ess >= 0.0,
            ">= 0",
        )?;
        check(
            "particle.metropolis_epsilon",
            self.metropolis_epsilon,
            self.metropolis_epsilon > 0.0 && self.metropolis_epsilon < 1.0,
            "0 < epsilon < 1",
        )?;
        check(
            "particle.kernel_scale",
            self.kernel_scale,
            self.kernel_scale >= 0.0,
            ">= 0",
        )?;
        check(
            "particle.mcl_fraction",
            self.mcl_fraction,
            (0.0..=1.0).contains(&self.mcl_fraction),
            "0 ..= 1",
        )?;
        for (group, s) in [
            ("roughening", &self.roughening),
            ("kernel_floor", &self.kernel_floor),
        ] {
            for (k, x) in s.all() {
                check(&format!("particle.{group}.{k}"), x, x >= 0.0, ">= 0")?;
            }
        }
        let m = &self.mapr;
        check(
            "particle.mapr.rho_min",
            m.rho_min,
            m.rho_min >= 0.0 && m.rho_min <= m.rho_max,
            "0 <= rho_min <= rho_max",
        )?;
        check(
            "particle.mapr.rho_max",
            m.rho_max,
            m.rho_max < 1.0,
            "rho_min <= rho_max < 1",
        )?;
        check(
            "particle.mapr.resample_below",
            m.resample_below,
            (0.0..=1.0).contains(&m.resample_below),
            "0 ..= 1",
        )?;
        check(
            "particle.mapr.beta",
            m.beta,
            (0.0..=1.0).contains(&m.beta),
            "0 ..= 1",
        )?;
        Ok(())
    }

    /// Parse a TOML table (the keys of the module docs).
    pub fn from_toml_str(text: &str) -> Result<Self> {
        let c: ParticleConfig =
            toml::from_str(text).map_err(|e| Error::param("particle", e.message().to_string()))?;
        c.validate()?;
        Ok(c)
    }
}

/// The particle filters: `bootstrap`, `regularized`, `mcl`, `auxiliary`,
/// `mapr` (CLI `--filter`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ParticleKind {
    /// Bootstrap filter (71)-(72): SIR, or SIS with resampling.
    Bootstrap,
    /// Regularised particle filter (74), post-resampling Gaussian kernel.
    Regularized,
    /// Likelihood injection (75), Mixture-MCL style.
    Mcl,
    /// Auxiliary particle filter (76)-(77), Pitt & Shephard 1999.
    Auxiliary,
    /// Measurement Assisted Partial Resampling (reconstruction, SPEC).
    Mapr,
}

impl ParticleKind {
    /// Every kind.
    pub const ALL: [ParticleKind; 5] = [
        ParticleKind::Bootstrap,
        ParticleKind::Regularized,
        ParticleKind::Mcl,
        ParticleKind::Auxiliary,
        ParticleKind::Mapr,
    ];

    /// The name the CLI and summaries use.
    pub fn name(self) -> &'static str {
        match self {
            ParticleKind::Bootstrap => "bootstrap",
            ParticleKind::Regularized => "regularized",
            ParticleKind::Mcl => "mcl",
            ParticleKind::Auxiliary => "auxiliary",
            ParticleKind::Mapr => "mapr",
        }
    }
}

impl fmt::Display for ParticleKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for ParticleKind {
    type Err = Error;

    /// `bootstrap`, `regularized` (or `regularised`), `mcl`, `auxiliary`,
    /// `mapr`.
    fn from_str(s: &str) -> Result<Self> {
        if s == "regularised" {
            return Ok(ParticleKind::Regularized);
        }
        ParticleKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                Error::param(
                    "filter",
                    format!("got `{s}`; expected bootstrap, regularized, mcl, auxiliary or mapr"),
                )
            })
    }
}
