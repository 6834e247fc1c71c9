//! The mission log folder as a whole (mission-log-format.md): `mission.toml`
//! plus one CSV per stream the vehicle has, read, written and validated.

use std::collections::BTreeMap;
use std::fs::File;
use std::io;
use std::path::{Path, PathBuf};

use super::columns::Record;
use super::csv_read::{read_csv_limited, ReadOptions, StreamReport};
use super::csv_write::write_csv;
use super::limits::{StreamLimits, MAX_IMU_GAP_S};
use super::meta::MissionMeta;
use super::meta_toml::{parse_meta, read_meta, write_meta};
use super::number::f64_to_string;
use super::records::{CompassRow, DepthRow, DvlRow, GpsFixRow, GpsRow, ImuRow, TruthRow};
use crate::{Error, Result};

/// File name of the metadata inside a log folder.
pub const META_FILE: &str = "mission.toml";

/// Largest accepted `| |q| - 1 |` for a truth quaternion in [`MissionLog::validate`].
pub const QUAT_NORM_TOL: f64 = 1e-6;

/// A whole mission log: the metadata and every stream, `None` where the
/// stream's file is absent. Rows are sorted by time `t` (s).
#[derive(Debug, Clone, PartialEq)]
pub struct MissionLog {
    /// `mission.toml`.
    pub meta: MissionMeta,
    /// `truth.csv` (simulator only).
    pub truth: Option<Vec<TruthRow>>,
    /// `imu.csv` (a filter needs it; a log may lack it).
    pub imu: Option<Vec<ImuRow>>,
    /// `compass.csv`.
    pub compass: Option<Vec<CompassRow>>,
    /// `dvl.csv`.
    pub dvl: Option<Vec<DvlRow>>,
    /// `gps.csv`: several rows per epoch, with equal `t`.
    pub gps: Option<Vec<GpsRow>>,
    /// `gps_fix.csv`.
    pub gps_fix: Option<Vec<GpsFixRow>>,
    /// `depth.csv`.
    pub depth: Option<Vec<DepthRow>>,
}

/// What [`MissionLog::read_with`] found: one report per stream file present.
#[derive(Debug, Default)]
pub struct ReadReport {
    /// Reports of the streams read, in the format's order.
    pub streams: Vec<StreamReport>,
}

impl ReadReport {
    /// Rows skipped in the file named `file` (e.g. `imu.csv`); 0 when the file
    /// was absent or clean.
    pub fn skipped(&self, file: &str) -> usize {
        self.streams
            .iter()
            .filter(|s| s.path.file_name().is_some_and(|n| n == file))
            .map(|s| s.skipped)
            .sum()
    }

    /// Rows skipped over all files.
    pub fn total_skipped(&self) -> usize {
        self.streams.iter().map(|s| s.skipped).sum()
    }
}

/// Where a log's files come from: a folder, or files held in memory.
#[derive(Clone, Copy)]
enum Source<'a> {
    Dir(&'a Path),
    Memory(&'a Path, &'a BTreeMap<String, Vec<u8>>),
}

impl Source<'_> {
    fn dir(&self) -> &Path {
        match self {
            Source::Dir(d) | Source::Memory(d, _) => d,
        }
    }

    fn meta(&self) -> Result<MissionMeta> {
        let path = self.dir().join(META_FILE);
        match self {
            Source::Dir(_) => read_meta(&path),
            Source::Memory(_, files) => {
                let bytes = files
                    .get(META_FILE)
                    .ok_or_else(|| Error::io(&path, io::Error::from(io::ErrorKind::NotFound)))?;
                let text = std::str::from_utf8(bytes)
                    .map_err(|e| Error::io(&path, io::Error::new(io::ErrorKind::InvalidData, e)))?;
                parse_meta(text, &path)
            }
        }
    }

    fn read<R: Record>(
        &self,
        opts: &ReadOptions,
        limits: Option<&StreamLimits>,
        report: &mut ReadReport,
    ) -> Result<Option<Vec<R>>> {
        let path = self.dir().join(R::FILE);
        let got = match self {
            Source::Dir(_) => match File::open(&path) {
                Ok(f) => Some(read_csv_limited::<R, _>(f, &path, opts, limits)?),
                Err(e) if e.kind() == io::ErrorKind::NotFound => None,
                Err(e) => return Err(Error::io(&path, e)),
            },
            Source::Memory(_, files) => match files.get(R::FILE) {
                Some(b) => Some(read_csv_limited::<R, _>(&b[..], &path, opts, limits)?),
                None => None,
            },
        };
        Ok(got.map(|(rows, rep)| {
            report.streams.push(rep);
            rows
        }))
    }

    /// The whole log; with `check`, every row also within the limits of
    /// its stream ([`StreamLimits::for_file`]): the IMU is read first, and
    /// the other streams' times must lie within [`MAX_IMU_GAP_S`] of its span.
    fn read_log(&self, opts: &ReadOptions, check: bool) -> Result<(MissionLog, ReadReport)> {
        let meta = self.meta()?;
        let lim = |file: &str, window: Option<(f64, f64, String)>| {
            check.then(|| StreamLimits::for_file(file, &meta, window))
        };
        // The IMU first: its span bounds the other streams' times.
        let mut imu_rep = ReadReport::default();
        let imu: Option<Vec<ImuRow>> =
            self.read(opts, lim(ImuRow::FILE, None).as_ref(), &mut imu_rep)?;
        let span = imu
            .as_deref()
            .and_then(|r| Some((r.first()?.t, r.last()?.t)));
        let window = span.map(|(a, b)| {
            (
                a - MAX_IMU_GAP_S,
                b + MAX_IMU_GAP_S,
                format!(
                    "samples more than {} s outside the IMU's time span (imu.csv, t = {} to {} s) cannot be navigated",
                    f64_to_string(MAX_IMU_GAP_S),
                    f64_to_string(a),
                    f64_to_string(b)
                ),
            )
        });
        let mut rep = ReadReport::default();
        macro_rules! stream {
            ($t:ty) => {{
                let l = lim(<$t>::FILE, window.clone());
                self.read::<$t>(opts, l.as_ref(), &mut rep)?
            }};
        }
        let mut log = MissionLog::new(meta.clone());
        log.truth = stream!(TruthRow);
        rep.streams.append(&mut imu_rep.streams);
        log.imu = imu;
        log.compass = stream!(CompassRow);
        log.dvl = stream!(DvlRow);
        log.gps = stream!(GpsRow);
        log.gps_fix = stream!(GpsFixRow);
        log.depth = stream!(DepthRow);
        Ok((log, rep))
    }
}

/// Writes `rows` to `dir/R::FILE`, or removes a stale file of that name when
/// the stream is absent.
fn write_stream<R: Record>(dir: &Path, rows: &Option<Vec<R>>) -> Result<()> {
    let path: PathBuf = dir.join(R::FILE);
    match rows {
        Some(rows) => write_csv(&path, rows),
        None => match std::fs::remove_file(&path) {
            Ok(()) => Ok(()),
            Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(()),
            Err(e) => Err(Error::io(&path, e)),
        },
    }
}

impl MissionLog {
    /// A log with `meta` and no streams.
    pub fn new(meta: MissionMeta) -> Self {
        MissionLog {
            meta,
            truth: None,
            imu: None,
            compass: None,
            dvl: None,
            gps: None,
            gps_fix: None,
            depth: None,
        }
    }

    /// Reads the log folder `dir`, strictly: the first bad row is an error.
    ///
    /// `mission.toml` is required ([`Error::Io`] naming it when absent); each
    /// stream file is optional. Errors name the file, line and column.
    pub fn read(dir: impl AsRef<Path>) -> Result<MissionLog> {
        Self::read_with(dir, &ReadOptions::default()).map(|(log, _)| log)
    }

    /// Reads the log folder `dir` with `opts`; the report counts, per file,
    /// the rows accepted and skipped.
    pub fn read_with(
        dir: impl AsRef<Path>,
        opts: &ReadOptions,
    ) -> Result<(MissionLog, ReadReport)> {
        Source::Dir(dir.as_ref()).read_log(opts, false)
    }

    /// Reads the log folder `dir` for navigation (what `auvnav run`, the
    /// bindings' run and navigator-from-log paths read): as
    /// [`MissionLog::read_with`], and every row also within its stream's
    /// plausibility limits ([`StreamLimits::for_file`]: times within
    /// [`super::limits::MAX_MISSION_SPAN_S`], IMU steps at most [`MAX_IMU_GAP_S`], the other
    /// streams within that of the IMU's span, values within their
    /// instrument's range). A row outside them is an [`Error::Parse`] naming
    /// its line and column, or with `opts.skip_bad_rows` skipped and counted.
    pub fn read_checked(
        dir: impl AsRef<Path>,
        opts: &ReadOptions,
    ) -> Result<(MissionLog, ReadReport)> {
        Source::Dir(dir.as_ref()).read_log(opts, true)
    }

    /// As [`MissionLog::read_checked`] (with `check`) or
    /// [`MissionLog::read_with`], from files held in memory, keyed by file
    /// name (`mission.toml`, `imu.csv`, ...); `dir` names them in errors.
    /// For tests and fuzzing.
    pub fn read_memory(
        dir: &Path,
        files: &BTreeMap<String, Vec<u8>>,
        opts: &ReadOptions,
        check: bool,
    ) -> Result<(MissionLog, ReadReport)> {
        Source::Memory(dir, files).read_log(opts, check)
    }

    /// Writes the log into `dir` (created if needed): `mission.toml` and one
    /// CSV per present stream. The file of an absent stream is removed if a
    /// previous log left one there, so the folder holds exactly this log;
    /// other files are left alone. Identical logs give byte-identical files.
    ///
    /// Fails, before writing that file's remaining rows, on anything the
    /// reader would reject (a non-finite value, time going backwards).
    pub fn write(&self, dir: impl AsRef<Path>) -> Result<()> {
        let dir = dir.as_ref();
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        write_meta(&dir.join(META_FILE), &self.meta)?;
        write_stream(dir, &self.truth)?;
        write_stream(dir, &self.imu)?;
        write_stream(dir, &self.compass)?;
        write_stream(dir, &self.dvl)?;
        write_stream(dir, &self.gps)?;
        write_stream(dir, &self.gps_fix)?;
        write_stream(dir, &self.depth)
    }

    /// Checks what no single row shows: every truth quaternion is a unit
    /// quaternion within [`QUAT_NORM_TOL`]. [`Error::Other`] names the row
    /// (0-based index among the truth rows) and its time.
    pub fn validate(&self) -> Result<()> {
        for (i, r) in self.truth.iter().flatten().enumerate() {
            let n = r.q.iter().map(|c| c * c).sum::<f64>().sqrt();
            if n.is_nan() || (n - 1.0).abs() > QUAT_NORM_TOL {
                return Err(Error::Other(format!(
                    "truth.csv row {i} (t = {} s): |q| = {}, expected within {QUAT_NORM_TOL:e} of 1",
                    f64_to_string(r.t),
                    n
                )));
            }
        }
        Ok(())
    }
}
