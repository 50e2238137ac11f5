//! The door-cycle interchange format: data types, readers and writers.
//!
//! A *dataset* is a folder:
//!
//! - `manifest.csv`, header exactly `operation_id,door_id,direction,profile_s,label,file`,
//!   one row per stroke. An *operation* is one opening and one closing stroke of the same
//!   door with the same `operation_id`. `direction` is `open` or `close`; `profile_s` the
//!   EDCU open/close time setting in seconds; `label` is `normal`, `roller`, `nut`,
//!   another fault name, or empty when unknown; `file` is the stroke's CSV path relative
//!   to the folder.
//! - One CSV per stroke, header exactly `time_s,current_a,voltage_v,angle_rad`.
//! - Optional `truth.csv` (`operation_id,direction,J,alpha,beta,Ke`) and `answers.csv`
//!   (`operation_id,label,severity`).
//! - Optional `dataset.toml` (for example `torque_constant = 0.12`).
//!
//! The JSON Lines form holds one [`Operation`] per line, exactly the serde form of the
//! struct (the same object the service accepts).

mod types;
mod writer;

pub use types::*;
pub use writer::*;

/// Errors of reading and writing datasets.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// An operating-system I/O error on a path.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: std::path::PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A value in a file is not what the format requires.
    #[error("{path}:{line}:{column}: {message}")]
    Parse {
        /// The file.
        path: std::path::PathBuf,
        /// 1-based line number.
        line: usize,
        /// 1-based column (field) number.
        column: usize,
        /// What was found and what was expected.
        message: String,
    },
    /// A stroke or operation that parses but breaks a rule of the format.
    #[error("{context}: {message}")]
    Invalid {
        /// Which operation, stroke or file.
        context: String,
        /// What is wrong.
        message: String,
    },
}
