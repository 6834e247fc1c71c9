//! The navigator handle the Python and C bindings hand to a navigation host:
//! a [`Navigator`] started as `auvnav run` starts it (from a log folder, or
//! from `mission.toml` text and an initial state), samples given as the
//! values of one CSV row of their stream, what became of each pushed sample,
//! and a snapshot that carries its own recipe, so that [`HostNavigator::restore`]
//! rebuilds the filter from the snapshot text alone.

use std::path::Path;

use nalgebra::{SMatrix, Vector4};
use serde::{Deserialize, Serialize};

use super::cli::RunArgs;
use super::run::{initial_state, start_navigator, BackendChoice, RunSpec};
use crate::filter::{InitialState, Navigator, SensorSample, Snapshot};
use crate::log::{
    parse_meta, Column, CompassRow, DepthRow, DvlRow, GpsFixRow, GpsRow, ImuRow, Kind, MissionLog,
    MissionMeta, Record, TruthRow,
};
use crate::{Error, Result};

/// The streams a host pushes, by their mission-log file stems.
pub const STREAMS: [&str; 6] = ["imu", "compass", "dvl", "gps", "gps_fix", "depth"];

/// The columns of stream `stream` (one of [`STREAMS`]) in the format's
/// order, `t` first.
pub fn stream_columns(stream: &str) -> Result<&'static [Column]> {
    Ok(match stream {
        "imu" => ImuRow::COLUMNS,
        "compass" => CompassRow::COLUMNS,
        "dvl" => DvlRow::COLUMNS,
        "gps" => GpsRow::COLUMNS,
        "gps_fix" => GpsFixRow::COLUMNS,
        "depth" => DepthRow::COLUMNS,
        other => return Err(unknown_stream(other)),
    })
}

fn unknown_stream(name: &str) -> Error {
    Error::param(
        "stream",
        format!("got `{name}`; expected one of {}", STREAMS.join(", ")),
    )
}

/// The sample of stream `stream` whose CSV row holds `values` in column
/// order, `t` first (mission-log-format.md, "Streams"). A wrong number of
/// values, or a count column (`gps`'s `sat`) that is not an integer in
/// `0..=u32::MAX`, is an error naming the column; other non-finite values
/// pass, for the navigator to count and skip.
pub fn sample_from_values(stream: &str, values: &[f64]) -> Result<SensorSample> {
    let cols = stream_columns(stream)?;
    if values.len() != cols.len() {
        let names: Vec<&str> = cols.iter().map(|c| c.name).collect();
        return Err(Error::param(
            stream,
            format!(
                "got {} values; expected {} in the order {}",
                values.len(),
                cols.len(),
                names.join(",")
            ),
        ));
    }
    for (c, &v) in cols.iter().zip(values) {
        let whole = v >= 0.0 && v <= f64::from(u32::MAX) && v.fract() == 0.0;
        if c.kind == Kind::Count && !whole {
            return Err(Error::param(
                format!("{stream}.{}", c.name),
                format!("got {v}; expected an integer from 0 to {}", u32::MAX),
            ));
        }
    }
    let present = vec![true; cols.len()];
    Ok(match stream {
        "imu" => SensorSample::Imu(ImuRow::from_values(values, &present)),
        "compass" => SensorSample::Compass(CompassRow::from_values(values, &present)),
        "dvl" => SensorSample::Dvl(DvlRow::from_values(values, &present)),
        "gps" => SensorSample::Gps(GpsRow::from_values(values, &present)),
        "gps_fix" => SensorSample::GpsFix(GpsFixRow::from_values(values, &present)),
        _ => SensorSample::Depth(DepthRow::from_values(values, &present)),
    })
}

/// What [`HostNavigator::push`] did with a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PushOutcome {
    /// Buffered and, in time order, used (now or once its IMU bracket arrives).
    Accepted,
    /// A measurement older than the filter's time, at most `max_latency_s`
    /// late: applied at the current time.
    LateApplied,
    /// Older than the filter's time and not applicable (an IMU sample, or a
    /// measurement more than `max_latency_s` late): dropped, counted.
    LateDropped,
    /// Holds a non-finite number: not used, counted.
    NonFinite,
}

impl PushOutcome {
    /// `accepted`, `late_applied`, `late_dropped` or `nonfinite`.
    pub fn name(self) -> &'static str {
        match self {
            PushOutcome::Accepted => "accepted",
            PushOutcome::LateApplied => "late_applied",
            PushOutcome::LateDropped => "late_dropped",
            PushOutcome::NonFinite => "nonfinite",
        }
    }
}

/// A host's starting point when there is no log: the state at time `t` and,
/// optionally, the covariance of its error `[dv_body, dp_ned, dtheta]`
/// (as [`InitialState::cov`]); without one, the config's `[initial]` sigmas.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HostInitial {
    /// Time (s since mission start).
    pub t: f64,
    /// NED position (m).
    pub pos: [f64; 3],
    /// Attitude, quaternion body -> NED, scalar first (normalised here).
    pub q: [f64; 4],
    /// Body velocity `[u, v, w]` (m/s).
    pub vel: [f64; 3],
    /// Error covariance `[dv (m/s), dp (m), dtheta (rad)]`, row-major 9x9.
    pub cov: Option<[f64; 81]>,
}

impl HostInitial {
    /// The initial state, the covariance from `spec`'s `[initial]` sigmas
    /// where none is given. Non-finite numbers and a zero quaternion are
    /// errors naming the field.
    fn into_initial_state(self, spec: &RunSpec) -> Result<InitialState> {
        let fields: [(&str, &[f64]); 4] = [
            ("t", &[self.t]),
            ("pos", &self.pos),
            ("q", &self.q),
            ("vel", &self.vel),
        ];
        for (name, v) in fields {
            if v.iter().any(|x| !x.is_finite()) {
                return Err(Error::param(
                    format!("initial_state.{name}"),
                    format!("got {v:?}; expected finite numbers"),
                ));
            }
        }
        if Vector4::from(self.q).norm() == 0.0 {
            return Err(Error::param(
                "initial_state.q",
                "got a zero quaternion; expected a unit quaternion qw,qx,qy,qz",
            ));
        }
        let row = TruthRow {
            t: self.t,
            pos: self.pos,
            q: self.q,
            vel: self.vel,
            rate: [0.0; 3],
        };
        let mut init = InitialState::from_truth(&row, &spec.config.initial);
        if let Some(c) = &self.cov {
            if c.iter().any(|x| !x.is_finite()) {
                return Err(Error::param(
                    "initial_state.cov",
                    "expected a finite 9x9 covariance of [dv, dp, dtheta]",
                ));
            }
            init.cov = SMatrix::<f64, 9, 9>::from_row_slice(c);
        }
        Ok(init)
    }
}

/// How a [`HostNavigator`] was built: enough to build it again on restore.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Recipe {
    spec: RunSpec,
    meta: MissionMeta,
    init: InitialState,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct HostSnapshot {
    recipe: Recipe,
    /// The navigator's snapshot as JSON text (kept as text so that its own
    /// bit-encoded floats are not decoded twice).
    navigator: String,
}

const SNAPSHOT_KIND: &str = "host";
const SNAPSHOT_VERSION: u32 = 1;

/// A [`Navigator`] as `auvnav run` starts it, with its recipe (see the
/// module docs).
pub struct HostNavigator {
    nav: Navigator,
    recipe: Recipe,
}

impl HostNavigator {
    /// The navigator `auvnav run --log DIR` with these options replays the
    /// log through: the log's metadata, the initial state of `args.options.init`.
    pub fn from_log(dir: &Path, args: &RunArgs) -> Result<Self> {
        let spec = args.to_spec()?;
        let (log, _) = MissionLog::read_checked(dir, &Default::default())?;
        let init = initial_state(&log, spec.init, &spec.config)?;
        Self::start(spec, log.meta, init)
    }

    /// A navigator from the text of a `mission.toml` (its sensor sections
    /// give the noise figures) and an initial state; `args.options.init`
    /// and `args.options.rate` are not used.
    pub fn from_mission(mission_toml: &str, init: &HostInitial, args: &RunArgs) -> Result<Self> {
        let spec = args.to_spec()?;
        let meta = parse_meta(mission_toml, Path::new("mission.toml"))?;
        let init = init.into_initial_state(&spec)?;
        Self::start(spec, meta, init)
    }

    fn start(mut spec: RunSpec, meta: MissionMeta, init: InitialState) -> Result<Self> {
        let started = start_navigator(&spec, &init, &meta)?;
        // A restore rebuilds the filter on the backend it ran on.
        spec.backend = match started.backend.as_str() {
            "gpu" => BackendChoice::Gpu,
            _ => BackendChoice::Cpu,
        };
        Ok(HostNavigator {
            nav: started.nav,
            recipe: Recipe { spec, meta, init },
        })
    }

    /// Push one sample (see [`Navigator::push`]) and say what became of it.
    pub fn push(&mut self, sample: SensorSample) -> Result<PushOutcome> {
        let before = self.nav.stats().clone();
        self.nav.push(sample)?;
        let after = self.nav.stats();
        Ok(if after.nonfinite > before.nonfinite {
            PushOutcome::NonFinite
        } else if after.late_dropped > before.late_dropped {
            PushOutcome::LateDropped
        } else if after.late_applied > before.late_applied {
            PushOutcome::LateApplied
        } else {
            PushOutcome::Accepted
        })
    }

    /// The navigator (estimate, time, counters).
    pub fn navigator(&self) -> &Navigator {
        &self.nav
    }

    /// The navigator, mutably (flush, or pushing without the outcome).
    pub fn navigator_mut(&mut self) -> &mut Navigator {
        &mut self.nav
    }

    /// The filter's name (`ekf`, ..., `mapr`).
    pub fn filter_name(&self) -> &str {
        &self.recipe.spec.filter
    }

    /// `cpu` or `gpu`: where the filter runs.
    pub fn backend(&self) -> &'static str {
        match self.recipe.spec.backend {
            BackendChoice::Gpu => "gpu",
            _ => "cpu",
        }
    }

    /// The whole state as JSON text: the navigator's snapshot and the
    /// recipe (filter, options, config, mission metadata, initial state);
    /// every float bit-exact.
    pub fn snapshot(&self) -> Result<String> {
        let hs = HostSnapshot {
            recipe: self.recipe.clone(),
            navigator: self.nav.snapshot()?.to_json()?,
        };
        Snapshot::new(SNAPSHOT_KIND, SNAPSHOT_VERSION, &hs)?.to_json()
    }

    /// The navigator a [`HostNavigator::snapshot`] text describes: the
    /// filter rebuilt from its recipe, then its state restored; it goes on
    /// with bit-identical estimates.
    pub fn restore(text: &str) -> Result<Self> {
        let hs: HostSnapshot =
            Snapshot::from_json(text)?.payload(SNAPSHOT_KIND, SNAPSHOT_VERSION)?;
        let r = hs.recipe;
        let mut host = Self::start(r.spec, r.meta, r.init)?;
        host.nav.restore(&Snapshot::from_json(&hs.navigator)?)?;
        Ok(host)
    }
}
