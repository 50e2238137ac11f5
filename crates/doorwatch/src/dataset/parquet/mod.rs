//! The columnar fleet archive: a Parquet file with one row per stroke (cargo feature
//! `parquet`).
//!
//! # Layout
//!
//! | column | Arrow type | |
//! |---|---|---|
//! | `operation_id` | `Utf8` | not null |
//! | `door_id` | `Utf8` | not null |
//! | `direction` | `Utf8` | `open` or `close` |
//! | `profile_s` | `Float64` | the EDCU open/close time setting, s |
//! | `label` | `Utf8` | nullable (`null` or empty: unknown) |
//! | `time_s`, `current_a`, `voltage_v`, `angle_rad` | `List<Float64>` | the samples, not null, no null items |
//! | `started_at` | `Timestamp(Nanosecond, "UTC")` | optional column, nullable: the operation's start |
//! | `ambient_c` | `Float64` | optional column, nullable: ambient temperature, °C |
//!
//! The two strokes of an operation are **adjacent rows of the same row group** (either
//! order; the writer puts the opening stroke first) and agree on `door_id`, `profile_s`,
//! `label`, `started_at` and `ambient_c`. The writer always writes the two optional
//! columns (null when unknown); the reader takes files without them (written before
//! they existed) and a `started_at` of any timestamp unit (a timestamp without a time
//! zone is read as UTC). `LargeUtf8` and `LargeList` are accepted as well; other columns are
//! ignored (and listed by [`ParquetSource::ignored_columns`]). The file's key-value
//! metadata `doorwatch:dataset.toml` holds the dataset's `dataset.toml` (e.g. the torque
//! constant), `doorwatch:format` is `doorwatch-strokes` and `doorwatch:format_version`
//! is `1`. Floats are stored as IEEE doubles, so a round trip is bit-exact.
//!
//! A row group is the unit of parallel reading and of resuming: readers decode one row
//! group per worker, a few operations at a time, so memory is bounded by the row group's
//! compressed size and a few operations per worker, not by the file.

mod columns;
mod pairing;
mod source;
mod writer;

pub use source::ParquetSource;
pub use writer::{ParquetWriteOptions, ParquetWriter};

use super::DatasetError;
use arrow_schema::{DataType, Field, Schema, SchemaRef, TimeUnit};
use std::path::Path;
use std::sync::Arc;

/// `doorwatch:format` of the files this module writes.
pub const PARQUET_FORMAT: &str = "doorwatch-strokes";
/// `doorwatch:format_version` of the files this module writes and reads.
pub const PARQUET_FORMAT_VERSION: &str = "1";
/// The key of the `dataset.toml` text in the file metadata.
pub const PARQUET_INFO_KEY: &str = "doorwatch:dataset.toml";

/// The columns of the layout, in the order the writer writes them.
pub const PARQUET_COLUMNS: [&str; 9] = [
    "operation_id",
    "door_id",
    "direction",
    "profile_s",
    "label",
    "time_s",
    "current_a",
    "voltage_v",
    "angle_rad",
];

/// The optional columns of the layout (nullable), written after [`PARQUET_COLUMNS`].
pub const PARQUET_OPTIONAL_COLUMNS: [&str; 2] = ["started_at", "ambient_c"];

/// Rows decoded at a time by the reader (one operation is two rows).
pub(super) const READ_BATCH_ROWS: usize = 8;

pub(super) fn invalid(path: &Path, message: impl Into<String>) -> DatasetError {
    DatasetError::Invalid {
        context: path.display().to_string(),
        message: message.into(),
    }
}

pub(super) fn pq_err(path: &Path) -> impl Fn(parquet::errors::ParquetError) -> DatasetError + '_ {
    move |e| invalid(path, format!("Parquet: {e}"))
}

pub(super) fn arrow_err(path: &Path) -> impl Fn(arrow_schema::ArrowError) -> DatasetError + '_ {
    move |e| invalid(path, format!("Arrow: {e}"))
}

/// The Arrow schema the writer writes.
pub fn parquet_schema() -> SchemaRef {
    let list = || DataType::List(Arc::new(Field::new("item", DataType::Float64, false)));
    Arc::new(Schema::new(vec![
        Field::new("operation_id", DataType::Utf8, false),
        Field::new("door_id", DataType::Utf8, false),
        Field::new("direction", DataType::Utf8, false),
        Field::new("profile_s", DataType::Float64, false),
        Field::new("label", DataType::Utf8, true),
        Field::new("time_s", list(), false),
        Field::new("current_a", list(), false),
        Field::new("voltage_v", list(), false),
        Field::new("angle_rad", list(), false),
        Field::new(
            "started_at",
            DataType::Timestamp(TimeUnit::Nanosecond, Some("UTC".into())),
            true,
        ),
        Field::new("ambient_c", DataType::Float64, true),
    ]))
}
