//! The mission log folder (mission-log-format.md): one CSV per sensor stream
//! plus `mission.toml`, read and written exactly as the format says.

pub mod columns;
pub mod csv_read;
pub mod csv_write;
pub mod estimate;
pub mod folder;
pub mod limits;
pub mod meta;
pub mod meta_toml;
pub mod number;
pub mod records;

pub use columns::{Column, Kind, Record};
pub use csv_read::{
    read_csv, read_csv_from, read_csv_if_present, read_csv_limited, ReadOptions, StreamReport,
};
pub use csv_write::{write_csv, CsvWriter};
pub use estimate::{read_estimates, read_estimates_with, write_estimates};
pub use folder::{MissionLog, ReadReport, META_FILE, QUAT_NORM_TOL};
pub use limits::{
    check_output_rate, StreamLimits, MAX_IMU_GAP_S, MAX_MISSION_SPAN_S, MAX_OUTPUT_RATE_HZ,
};
pub use meta::*;
pub use meta_toml::{meta_to_toml, parse_meta, read_meta, write_meta};
pub use records::*;
