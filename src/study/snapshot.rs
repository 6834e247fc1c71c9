//! The snapshot file of `auvnav run --snapshot-at T --snapshot FILE`, read
//! back by `auvnav run --restore FILE`: one JSON object with a format
//! version, the run's recipe, the identity of the log it was taken on, the
//! replay position and the navigator's snapshot (README, "Snapshots").
//!
//! The recipe, the log identity, the replay position and the navigator are
//! each a [`Snapshot`] (`kind`, `version`, `data` with every float
//! bit-encoded, so that they come back exactly); `filter`, `backend` and
//! `t_snapshot_s` beside them are for people and scripts and are not read
//! back.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::replay::ReplayPosition;
use super::run::RunSpec;
use crate::filter::{InitialState, Snapshot};
use crate::log::number::f64_to_string;
use crate::log::{MissionLog, Record};
use crate::{Error, Result};

/// The `format` of a run snapshot file.
pub const FORMAT: &str = "auvnav-run-snapshot";
/// The `version` this build writes and reads.
pub const VERSION: u32 = 1;

/// How the run was built: enough to build the same filter again.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecipe {
    /// The run's options, the full filter config and the backend resolved
    /// (`cpu` or `gpu`, never `auto`).
    pub spec: RunSpec,
    /// The log was read with `--skip-bad-rows`.
    pub skip_bad_rows: bool,
    /// The initial state the filter was built from.
    pub init: InitialState,
}

/// What identifies a log: its row counts, its IMU time span and a hash of
/// everything read from it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogIdentity {
    /// Data rows per file (`imu.csv`, ..., `truth.csv`); absent files are left out.
    pub rows: std::collections::BTreeMap<String, usize>,
    /// First IMU time (s).
    pub imu_first_t: f64,
    /// Last IMU time (s).
    pub imu_last_t: f64,
    /// FNV-1a 64 of `mission.toml` as read and every row's values (bits),
    /// as 16 hex digits.
    pub hash: String,
}

/// A run snapshot file (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSnapshotFile {
    /// Always [`FORMAT`].
    pub format: String,
    /// The file's format version ([`VERSION`]).
    pub version: u32,
    /// The filter's name (informative).
    pub filter: String,
    /// `cpu` or `gpu` (informative).
    pub backend: String,
    /// The output instant the snapshot was taken at (s; informative, the
    /// exact value is in `replay`).
    pub t_snapshot_s: f64,
    /// [`RunRecipe`].
    pub recipe: Snapshot,
    /// [`LogIdentity`].
    pub log: Snapshot,
    /// [`SnapshotPosition`].
    pub replay: Snapshot,
    /// The navigator's own snapshot (filter and buffer).
    pub navigator: Snapshot,
}

/// Where the run stood when the snapshot was taken.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SnapshotPosition {
    /// The output instant of the snapshot (s): the estimate row written
    /// just before it; a restored run writes the rows with `t` after it.
    pub t_snapshot: f64,
    /// The replay's position (next row of each stream, next output instant).
    pub replay: ReplayPosition,
}

/// A run snapshot file read back and decoded.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSnapshot {
    /// The recipe.
    pub recipe: RunRecipe,
    /// The identity of the log it was taken on.
    pub log: LogIdentity,
    /// Where the run stood.
    pub position: SnapshotPosition,
    /// The navigator's snapshot.
    pub navigator: Snapshot,
}

struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
    fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 ^= u64::from(x);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
}

fn hash_rows<R: Record>(h: &mut Fnv, rows: Option<&[R]>, counts: &mut LogRows) {
    h.bytes(R::FILE.as_bytes());
    let Some(rows) = rows else {
        h.bytes(b"absent");
        return;
    };
    counts.insert(R::FILE.to_string(), rows.len());
    h.bytes(&(rows.len() as u64).to_le_bytes());
    let mut v = vec![0.0; R::COLUMNS.len()];
    for r in rows {
        let mask = r.to_values(&mut v);
        h.bytes(&mask.to_le_bytes());
        for x in &v {
            h.bytes(&x.to_bits().to_le_bytes());
        }
    }
}

type LogRows = std::collections::BTreeMap<String, usize>;

impl LogIdentity {
    /// The identity of `log`.
    pub fn of(log: &MissionLog) -> Result<Self> {
        let mut h = Fnv::new();
        let meta = serde_json::to_string(&log.meta)
            .map_err(|e| Error::Other(format!("mission.toml to JSON: {e}")))?;
        h.bytes(meta.as_bytes());
        let mut rows = LogRows::new();
        hash_rows(&mut h, log.truth.as_deref(), &mut rows);
        hash_rows(&mut h, log.imu.as_deref(), &mut rows);
        hash_rows(&mut h, log.compass.as_deref(), &mut rows);
        hash_rows(&mut h, log.dvl.as_deref(), &mut rows);
        hash_rows(&mut h, log.gps.as_deref(), &mut rows);
        hash_rows(&mut h, log.gps_fix.as_deref(), &mut rows);
        hash_rows(&mut h, log.depth.as_deref(), &mut rows);
        let imu = log.imu.as_deref().unwrap_or(&[]);
        Ok(LogIdentity {
            rows,
            imu_first_t: imu.first().map_or(f64::NAN, |r| r.t),
            imu_last_t: imu.last().map_or(f64::NAN, |r| r.t),
            hash: format!("{:016x}", h.0),
        })
    }

    fn describe(&self) -> String {
        let files: Vec<String> = self
            .rows
            .iter()
            .map(|(f, n)| format!("{f} {n} rows"))
            .collect();
        format!(
            "IMU from t = {} to {} s; {}",
            f64_to_string(self.imu_first_t),
            f64_to_string(self.imu_last_t),
            files.join(", ")
        )
    }

    /// `Ok` when `found` (the log in `log_dir`) is the log this identity
    /// was taken of; else an error naming `file` and both logs.
    pub fn check(&self, found: &LogIdentity, file: &Path, log_dir: &Path) -> Result<()> {
        let same_shape = self.rows == found.rows
            && self.imu_first_t.to_bits() == found.imu_first_t.to_bits()
            && self.imu_last_t.to_bits() == found.imu_last_t.to_bits();
        if !same_shape {
            return Err(Error::Other(format!(
                "{}: this snapshot was taken on another log: expected a log with {}; {} has {}; \
                 restore on the log the snapshot was taken on",
                file.display(),
                self.describe(),
                log_dir.display(),
                found.describe()
            )));
        }
        if self.hash != found.hash {
            return Err(Error::Other(format!(
                "{}: this snapshot was taken on another log: {} has the same rows and IMU span \
                 but other content (hash {} expected, {} found); restore on the log the snapshot \
                 was taken on, read with the same --skip-bad-rows",
                file.display(),
                log_dir.display(),
                self.hash,
                found.hash
            )));
        }
        Ok(())
    }
}

impl RunSnapshot {
    /// The file's text (one JSON object and a newline).
    pub fn to_text(&self) -> Result<String> {
        let f = RunSnapshotFile {
            format: FORMAT.to_string(),
            version: VERSION,
            filter: self.recipe.spec.filter.clone(),
            backend: match self.recipe.spec.backend {
                super::run::BackendChoice::Gpu => "gpu".into(),
                _ => "cpu".into(),
            },
            t_snapshot_s: self.position.t_snapshot,
            recipe: Snapshot::new("recipe", VERSION, &self.recipe)?,
            log: Snapshot::new("log", VERSION, &self.log)?,
            replay: Snapshot::new("replay", VERSION, &self.position)?,
            navigator: self.navigator.clone(),
        };
        serde_json::to_string(&f)
            .map(|s| s + "\n")
            .map_err(|e| Error::Other(format!("snapshot to JSON: {e}")))
    }

    /// Write the file `path` (the error names it and `--snapshot`).
    pub fn write(&self, path: &Path) -> Result<()> {
        let text = self.to_text()?;
        std::fs::write(path, text).map_err(|e| {
            Error::param(
                "snapshot",
                format!(
                    "writing {}: {e}; expected a writable file path",
                    path.display()
                ),
            )
        })
    }

    /// The snapshot in `text`, read from `path` (named in every error,
    /// which says what was expected).
    pub fn from_text(text: &str, path: &Path) -> Result<Self> {
        let bad = |what: String| {
            Error::Other(format!(
                "{}: {what}; expected a snapshot file written by `auvnav run --snapshot-at T \
                 --snapshot FILE` (JSON, format `{FORMAT}` version {VERSION})",
                path.display()
            ))
        };
        let v: serde_json::Value =
            serde_json::from_str(text).map_err(|e| bad(format!("not JSON ({e})")))?;
        let format = v.get("format").and_then(|f| f.as_str());
        if format != Some(FORMAT) {
            return Err(bad(match format {
                Some(f) => format!("format `{f}` is not a run snapshot"),
                None => "no `format` key: not a run snapshot".into(),
            }));
        }
        let version = v.get("version").and_then(|f| f.as_u64());
        if version != Some(u64::from(VERSION)) {
            return Err(bad(format!(
                "format version {}, which this auvnav does not read",
                version.map_or("missing".into(), |x| x.to_string())
            )));
        }
        let f: RunSnapshotFile =
            serde_json::from_value(v).map_err(|e| bad(format!("malformed ({e})")))?;
        let part = |e: Error| bad(format!("malformed ({e})"));
        Ok(RunSnapshot {
            recipe: f.recipe.payload("recipe", VERSION).map_err(part)?,
            log: f.log.payload("log", VERSION).map_err(part)?,
            position: f.replay.payload("replay", VERSION).map_err(part)?,
            navigator: f.navigator,
        })
    }

    /// Read the file `path` ([`RunSnapshot::from_text`]).
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| {
            Error::param(
                "restore",
                format!("reading {}: {e}; expected a snapshot file", path.display()),
            )
        })?;
        Self::from_text(&text, path)
    }
}
