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
//!
//! # Reading
//!
//! - [`Dataset::open`] parses and checks `manifest.csv` and groups its rows into
//!   [`OperationEntry`]s (manifest order); [`Dataset::load`] reads one operation into the
//!   caller's [`ReadScratch`]; [`Dataset::read_all`] reads every operation in parallel
//!   (order preserved); [`Dataset::batches`] streams them in parallel batches with
//!   bounded memory.
//! - [`parse_stroke_csv`] is the hot path: a hand-rolled parser (a vectorised fast path
//!   for rows of plain decimals with exact conversion, `fast-float2` for any other form)
//!   that fills the caller's [`Stroke`] buffers without allocating.
//! - [`parse_operation_json`] parses one JSON operation (the HTTP body and the JSON Lines
//!   line), [`JsonlReader`] / [`JsonlWriter`] read and write JSON Lines.
//! - [`Source`] opens either form, so that every command can take either — and a folder
//!   of datasets ([`Archive`]) or, with the cargo feature `parquet`, a Parquet fleet
//!   archive (`ParquetSource`, `ParquetWriter`).
//!
//! # Writing
//!
//! [`push_f64`] writes a float as `Display` does (shortest round-trip, no exponent), for
//! the CSV and table outputs of the commands, several times faster than `write!`.
//!
//! Every error names the file, the line and the column (field) and what was expected.
//! With [`OnError::Skip`] a bad operation is skipped and reported in
//! [`Loaded::skipped`] with its error — counted, never silently dropped.

mod archive;
mod decimal;
mod display;
mod events;
mod folder;
mod jsonl;
mod leaf;
mod manifest;
#[cfg(feature = "parquet")]
mod parquet;
mod source;
mod stroke_csv;
mod table;
mod tables;
mod text;
mod types;
mod work;
mod writer;

pub use archive::{Archive, MAX_ARCHIVE_DEPTH, Member};
pub use display::push_f64;
pub use events::{
    EVENTS_COLUMNS, EVENTS_HEADER, EVENTS_HEADER_NOTE, Event, EventKind, parse_events_csv,
    read_events, write_events_csv,
};
pub use folder::{Dataset, FolderBatches, Loaded, OnError, ReadOptions, ReadScratch, Skipped};
pub use jsonl::{JsonlBatches, JsonlReader, JsonlWriter, operation_to_json, parse_operation_json};
pub use leaf::{Leaf, LeafRef, SizeHint, SourceKind, is_jsonl_path, is_parquet_path};
pub use manifest::{
    MANIFEST_COLUMNS, MANIFEST_OPTIONAL_COLUMNS, OperationEntry, ParsedManifest, parse_manifest,
};
#[cfg(feature = "parquet")]
pub use parquet::{
    PARQUET_COLUMNS, PARQUET_FORMAT, PARQUET_FORMAT_VERSION, PARQUET_INFO_KEY,
    PARQUET_OPTIONAL_COLUMNS, ParquetSource, ParquetWriteOptions, ParquetWriter, parquet_schema,
};
pub use source::{Batches, Source};
pub use stroke_csv::{STROKE_COLUMNS, parse_stroke_csv, read_file_into, read_stroke_csv};
pub use table::lines::{RecordError, split_lines, split_quoted};
pub use table::{Table, TableFile};
pub use tables::{
    ANSWERS_COLUMNS, TRUTH_COLUMNS, parse_answers_csv, parse_info_toml, parse_truth_csv,
};
pub use types::{
    Answer, DatasetInfo, Direction, Operation, Stroke, Strokes, TIME_EXAMPLE, Truth, format_time,
    parse_time,
};
pub use work::{Cursor, Part, Work, WorkBatches, WorkKind, WorkReader, WorkScratch, read_work};
pub use writer::{
    ANSWERS_HEADER, DatasetWriter, MANIFEST_HEADER, STROKE_HEADER, TRUTH_HEADER, write_stroke_csv,
};

use std::path::{Path, PathBuf};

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
    /// A JSON operation (an HTTP body or a line of a JSON Lines file) that is not valid.
    #[error("{}", json_display(.path, .line, .column, .message))]
    Json {
        /// The JSON Lines file, or `None` for a document that did not come from a file.
        path: Option<PathBuf>,
        /// 1-based line: of the file for JSON Lines, of the document otherwise; `None`
        /// for a rule broken by the whole operation (e.g. too few samples).
        line: Option<usize>,
        /// 1-based character column in that line, when known.
        column: Option<usize>,
        /// What is wrong, with the JSON path of the offending value when known, e.g.
        /// ``strokes.open.current_a[17]: invalid type: string "x", expected f64``.
        message: String,
    },
}

fn json_display(
    path: &Option<PathBuf>,
    line: &Option<usize>,
    column: &Option<usize>,
    message: &str,
) -> String {
    let at = match (path, line, column) {
        (Some(p), Some(l), Some(c)) => format!("{}:{l}:{c}", p.display()),
        (Some(p), Some(l), None) => format!("{}:{l}", p.display()),
        (Some(p), None, _) => p.display().to_string(),
        (None, Some(l), Some(c)) => format!("JSON line {l}, column {c}"),
        (None, Some(l), None) => format!("JSON line {l}"),
        (None, None, _) => "JSON operation".to_string(),
    };
    format!("{at}: {message}")
}

impl DatasetError {
    /// The file the error is in, when it is about one file.
    pub fn file(&self) -> Option<&Path> {
        match self {
            DatasetError::Io { path, .. } | DatasetError::Parse { path, .. } => Some(path),
            DatasetError::Json { path, .. } => path.as_deref(),
            DatasetError::Invalid { .. } => None,
        }
    }

    /// The 1-based line, when known.
    pub fn line(&self) -> Option<usize> {
        match self {
            DatasetError::Parse { line, .. } => Some(*line),
            DatasetError::Json { line, .. } => *line,
            _ => None,
        }
    }

    /// The 1-based column (CSV field number, or JSON character column), when known.
    pub fn column(&self) -> Option<usize> {
        match self {
            DatasetError::Parse { column, .. } => Some(*column),
            DatasetError::Json { column, .. } => *column,
            _ => None,
        }
    }

    /// The message without its location.
    pub fn message(&self) -> String {
        match self {
            DatasetError::Io { source, .. } => source.to_string(),
            DatasetError::Parse { message, .. } | DatasetError::Json { message, .. } => {
                message.clone()
            }
            DatasetError::Invalid { context, message } => format!("{context}: {message}"),
        }
    }
}

/// Builds a [`DatasetError::Io`] for `path`.
/// Writes `bytes` to `path` through a temporary file (`path` + `.tmp`) renamed into
/// place, so that a reader never sees half a file.
pub(crate) fn write_replacing(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path)
}

pub(crate) fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> DatasetError + '_ {
    move |source| DatasetError::Io {
        path: path.to_path_buf(),
        source,
    }
}
