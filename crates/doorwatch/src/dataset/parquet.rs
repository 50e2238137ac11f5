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

use super::folder::{OnError, ReadOptions, Skipped};
use super::{DatasetError, DatasetInfo, Direction, Operation, Stroke, io_err, parse_info_toml};
use arrow_array::cast::AsArray;
use arrow_array::types::{
    Float64Type, TimestampMicrosecondType, TimestampMillisecondType, TimestampNanosecondType,
    TimestampSecondType,
};
use arrow_array::{
    Array, ArrayRef, Float64Array, GenericListArray, OffsetSizeTrait, RecordBatch,
    builder::{Float64Builder, ListBuilder, StringBuilder, TimestampNanosecondBuilder},
};
use arrow_schema::{DataType, Field, Schema, SchemaRef, TimeUnit};
use jiff::Timestamp;
use parquet::arrow::ArrowWriter;
use parquet::arrow::ProjectionMask;
use parquet::arrow::arrow_reader::{ArrowReaderMetadata, ParquetRecordBatchReaderBuilder};
use parquet::basic::Compression;
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use std::collections::HashSet;
use std::fs::File;
use std::path::{Path, PathBuf};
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
const READ_BATCH_ROWS: usize = 8;

fn invalid(path: &Path, message: impl Into<String>) -> DatasetError {
    DatasetError::Invalid {
        context: path.display().to_string(),
        message: message.into(),
    }
}

fn pq_err(path: &Path) -> impl Fn(parquet::errors::ParquetError) -> DatasetError + '_ {
    move |e| invalid(path, format!("Parquet: {e}"))
}

fn arrow_err(path: &Path) -> impl Fn(arrow_schema::ArrowError) -> DatasetError + '_ {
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

/// A Parquet fleet archive whose footer has been read and whose schema has been checked.
#[derive(Debug, Clone)]
pub struct ParquetSource {
    path: PathBuf,
    len: u64,
    meta: ArrowReaderMetadata,
    /// Leaf column index of each layout column (for the projection).
    leaves: Vec<usize>,
    /// First file row of each row group, and the total at the end.
    group_starts: Vec<u64>,
    info: DatasetInfo,
    has_info: bool,
    ignored: Vec<String>,
}

impl ParquetSource {
    /// Opens `path`: reads the footer, checks the schema (every column of the layout
    /// present with an accepted type) and the format version, and reads
    /// `dataset.toml` from the metadata.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, DatasetError> {
        let path = path.as_ref().to_path_buf();
        let file = File::open(&path).map_err(io_err(&path))?;
        let len = file.metadata().map_err(io_err(&path))?.len();
        let meta = ArrowReaderMetadata::load(&file, Default::default()).map_err(pq_err(&path))?;
        let schema = meta.schema().clone();
        for (k, name) in PARQUET_COLUMNS.iter().enumerate() {
            let Some((_, f)) = schema.column_with_name(name) else {
                return Err(invalid(
                    &path,
                    format!(
                        "no column `{name}`: a doorwatch Parquet archive has the columns {} \
                         (docs/format.md)",
                        PARQUET_COLUMNS.join(", ")
                    ),
                ));
            };
            let ok = match k {
                0..=2 | 4 => matches!(f.data_type(), DataType::Utf8 | DataType::LargeUtf8),
                3 => f.data_type() == &DataType::Float64,
                _ => match f.data_type() {
                    DataType::List(item) | DataType::LargeList(item) => {
                        item.data_type() == &DataType::Float64
                    }
                    _ => false,
                },
            };
            if !ok {
                let want = match k {
                    0..=2 | 4 => "Utf8",
                    3 => "Float64",
                    _ => "List<Float64>",
                };
                return Err(invalid(
                    &path,
                    format!("column `{name}` is {}, expected {want}", f.data_type()),
                ));
            }
        }
        for name in PARQUET_OPTIONAL_COLUMNS {
            let Some((_, f)) = schema.column_with_name(name) else {
                continue;
            };
            let ok = match name {
                "started_at" => matches!(f.data_type(), DataType::Timestamp(_, _)),
                _ => f.data_type() == &DataType::Float64,
            };
            if !ok {
                let want = if name == "started_at" {
                    "a Timestamp"
                } else {
                    "Float64"
                };
                return Err(invalid(
                    &path,
                    format!("column `{name}` is {}, expected {want}", f.data_type()),
                ));
            }
        }
        let known = |n: &str| PARQUET_COLUMNS.contains(&n) || PARQUET_OPTIONAL_COLUMNS.contains(&n);
        let ignored = schema
            .fields()
            .iter()
            .filter(|f| !known(f.name()))
            .map(|f| f.name().clone())
            .collect();
        // Leaf columns of the projection: a top-level field maps to the leaves whose
        // path starts with its name.
        let descr = meta.metadata().file_metadata().schema_descr();
        let mut leaves = Vec::new();
        for (i, c) in descr.columns().iter().enumerate() {
            let top = c.path().parts().first().map(String::as_str).unwrap_or("");
            if known(top) {
                leaves.push(i);
            }
        }
        let kv = meta.metadata().file_metadata().key_value_metadata();
        let get = |key: &str| {
            kv.and_then(|kv| kv.iter().find(|e| e.key == key))
                .and_then(|e| e.value.clone())
        };
        if let Some(v) = get("doorwatch:format_version")
            && v != PARQUET_FORMAT_VERSION
        {
            return Err(invalid(
                &path,
                format!(
                    "doorwatch:format_version is {v}; this doorwatch reads version \
                     {PARQUET_FORMAT_VERSION}"
                ),
            ));
        }
        let (info, has_info) = match get(PARQUET_INFO_KEY) {
            Some(text) => {
                let at = PathBuf::from(format!("{}[{PARQUET_INFO_KEY}]", path.display()));
                (parse_info_toml(text.as_bytes(), &at)?, true)
            }
            None => (DatasetInfo::default(), false),
        };
        let mut group_starts = Vec::with_capacity(meta.metadata().num_row_groups() + 1);
        let mut total = 0u64;
        for g in meta.metadata().row_groups() {
            group_starts.push(total);
            total += g.num_rows().max(0) as u64;
        }
        group_starts.push(total);
        Ok(Self {
            path,
            len,
            meta,
            leaves,
            group_starts,
            info,
            has_info,
            ignored,
        })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Its length in bytes when opened.
    pub fn len_bytes(&self) -> u64 {
        self.len
    }

    /// Number of rows (strokes).
    pub fn rows(&self) -> u64 {
        self.group_starts.last().copied().unwrap_or(0)
    }

    /// Number of operations (rows / 2; a file with an unpaired row reports it when read).
    pub fn operations(&self) -> u64 {
        self.rows().div_ceil(2)
    }

    /// Number of row groups.
    pub fn row_groups(&self) -> usize {
        self.group_starts.len().saturating_sub(1)
    }

    /// Number of rows of row group `g`.
    pub fn group_rows(&self, g: usize) -> u64 {
        self.group_starts[g + 1] - self.group_starts[g]
    }

    /// Operations (rows / 2) in the row groups before `g`.
    pub fn operations_before(&self, g: usize) -> u64 {
        self.group_starts[g.min(self.row_groups())] / 2
    }

    /// `dataset.toml` from the file metadata (the default if there is none).
    pub fn info(&self) -> &DatasetInfo {
        &self.info
    }

    /// True when the file carries a `dataset.toml`.
    pub fn has_info(&self) -> bool {
        self.has_info
    }

    /// Columns of the file that are not part of the layout (not read).
    pub fn ignored_columns(&self) -> &[String] {
        &self.ignored
    }

    /// Reads row group `g`, a few operations at a time, handing each operation (in file
    /// order) to `each`: `Ok` with the operation, reusing `op`'s buffers (no allocation
    /// in the steady state), or `Err` with an operation that breaks a rule of the layout
    /// (with [`OnError::Fail`] the first such error is returned instead). Problems with
    /// the file as a whole (I/O, a corrupt page) are returned.
    pub fn read_row_group(
        &self,
        g: usize,
        opts: &ReadOptions,
        op: &mut Operation,
        each: &mut dyn FnMut(Result<&Operation, Skipped>),
    ) -> Result<(), DatasetError> {
        if g >= self.row_groups() {
            return Err(invalid(
                &self.path,
                format!(
                    "row group {g} does not exist ({} row groups)",
                    self.row_groups()
                ),
            ));
        }
        let file = File::open(&self.path).map_err(io_err(&self.path))?;
        let mask = ProjectionMask::leaves(
            self.meta.metadata().file_metadata().schema_descr(),
            self.leaves.iter().copied(),
        );
        let reader = ParquetRecordBatchReaderBuilder::new_with_metadata(file, self.meta.clone())
            .with_row_groups(vec![g])
            .with_projection(mask)
            .with_batch_size(READ_BATCH_ROWS)
            .build()
            .map_err(pq_err(&self.path))?;
        let mut pairing = Pairing {
            src: self,
            row: self.group_starts[g],
            pending: None,
            bad: None,
            fail: opts.on_error == OnError::Fail,
        };
        for batch in reader {
            let batch = batch.map_err(arrow_err(&self.path))?;
            pairing.batch(&batch, op, each)?;
        }
        pairing.finish(each)
    }

    fn row_context(&self, row: u64, id: Option<&str>) -> String {
        match id {
            Some(id) => format!(
                "{}: row {} (operation `{id}`)",
                self.path.display(),
                row + 1
            ),
            None => format!("{}: row {}", self.path.display(), row + 1),
        }
    }
}

/// One stroke row read but not yet joined with its partner.
struct Pending {
    row: u64,
    operation_id: String,
    door_id: String,
    profile_s: f64,
    label: Option<String>,
    started_at: Option<Timestamp>,
    ambient_c: Option<f64>,
    direction: Direction,
    stroke: Stroke,
}

/// Joins consecutive rows into operations.
struct Pairing<'a> {
    src: &'a ParquetSource,
    /// File row of the next row.
    row: u64,
    pending: Option<Pending>,
    /// The operation of the last bad row, whose partner row is left out with it.
    bad: Option<String>,
    fail: bool,
}

/// The columns of one record batch, typed.
struct Cols<'a> {
    id: StrCol<'a>,
    door: StrCol<'a>,
    dir: StrCol<'a>,
    profile: &'a Float64Array,
    label: StrCol<'a>,
    lists: [ListCol<'a>; 4],
    started_at: Option<TimeCol<'a>>,
    ambient_c: Option<&'a Float64Array>,
}

/// A `started_at` column of any timestamp unit.
enum TimeCol<'a> {
    S(&'a arrow_array::PrimitiveArray<TimestampSecondType>),
    Ms(&'a arrow_array::PrimitiveArray<TimestampMillisecondType>),
    Us(&'a arrow_array::PrimitiveArray<TimestampMicrosecondType>),
    Ns(&'a arrow_array::PrimitiveArray<TimestampNanosecondType>),
}

impl TimeCol<'_> {
    fn of(a: &ArrayRef) -> Option<TimeCol<'_>> {
        a.as_primitive_opt::<TimestampNanosecondType>()
            .map(TimeCol::Ns)
            .or_else(|| {
                a.as_primitive_opt::<TimestampMicrosecondType>()
                    .map(TimeCol::Us)
            })
            .or_else(|| {
                a.as_primitive_opt::<TimestampMillisecondType>()
                    .map(TimeCol::Ms)
            })
            .or_else(|| a.as_primitive_opt::<TimestampSecondType>().map(TimeCol::S))
    }

    /// The instant of row `i`, `Ok(None)` when null, `Err` when out of jiff's range.
    fn get(&self, i: usize) -> Result<Option<Timestamp>, String> {
        let (null, t) = match self {
            TimeCol::S(a) => (a.is_null(i), Timestamp::from_second(a.value(i))),
            TimeCol::Ms(a) => (a.is_null(i), Timestamp::from_millisecond(a.value(i))),
            TimeCol::Us(a) => (a.is_null(i), Timestamp::from_microsecond(a.value(i))),
            TimeCol::Ns(a) => (a.is_null(i), Timestamp::from_nanosecond(a.value(i).into())),
        };
        if null {
            return Ok(None);
        }
        t.map(Some)
            .map_err(|e| format!("`started_at` is out of range: {e}"))
    }
}

enum StrCol<'a> {
    Small(&'a arrow_array::StringArray),
    Large(&'a arrow_array::LargeStringArray),
}

impl StrCol<'_> {
    fn get(&self, i: usize) -> Option<&str> {
        match self {
            StrCol::Small(a) => (!a.is_null(i)).then(|| a.value(i)),
            StrCol::Large(a) => (!a.is_null(i)).then(|| a.value(i)),
        }
    }
}

enum ListCol<'a> {
    Small(&'a GenericListArray<i32>, &'a Float64Array),
    Large(&'a GenericListArray<i64>, &'a Float64Array),
}

fn list_slice<'a, O: OffsetSizeTrait>(
    l: &GenericListArray<O>,
    v: &'a Float64Array,
    i: usize,
) -> Result<&'a [f64], String> {
    if l.is_null(i) {
        return Err("is null".into());
    }
    let off = l.value_offsets();
    let (a, b) = (off[i].as_usize(), off[i + 1].as_usize());
    if v.null_count() > 0 && (a..b).any(|k| v.is_null(k)) {
        let k = (a..b).find(|&k| v.is_null(k)).unwrap_or(a) - a;
        return Err(format!("sample {k} is null"));
    }
    v.values()
        .get(a..b)
        .ok_or_else(|| "offsets out of range".to_string())
}

impl ListCol<'_> {
    fn get(&self, i: usize) -> Result<&[f64], String> {
        match self {
            ListCol::Small(l, v) => list_slice(l, v, i),
            ListCol::Large(l, v) => list_slice(l, v, i),
        }
    }
}

fn str_col<'a>(a: &'a ArrayRef) -> Option<StrCol<'a>> {
    a.as_string_opt::<i32>()
        .map(StrCol::Small)
        .or_else(|| a.as_string_opt::<i64>().map(StrCol::Large))
}

fn list_col<'a>(a: &'a ArrayRef) -> Option<ListCol<'a>> {
    if let Some(l) = a.as_list_opt::<i32>() {
        return l
            .values()
            .as_primitive_opt::<Float64Type>()
            .map(|v| ListCol::Small(l, v));
    }
    a.as_list_opt::<i64>().and_then(|l| {
        l.values()
            .as_primitive_opt::<Float64Type>()
            .map(|v| ListCol::Large(l, v))
    })
}

impl Pairing<'_> {
    fn cols<'b>(&self, batch: &'b RecordBatch) -> Result<Cols<'b>, DatasetError> {
        let by = |name: &str| {
            batch
                .column_by_name(name)
                .ok_or_else(|| invalid(&self.src.path, format!("column `{name}` not decoded")))
        };
        let bad = |name: &str| {
            invalid(
                &self.src.path,
                format!("column `{name}` has an unexpected type"),
            )
        };
        let s = |name: &str| -> Result<StrCol<'b>, DatasetError> {
            str_col(by(name)?).ok_or_else(|| bad(name))
        };
        let l = |name: &str| -> Result<ListCol<'b>, DatasetError> {
            list_col(by(name)?).ok_or_else(|| bad(name))
        };
        Ok(Cols {
            id: s("operation_id")?,
            door: s("door_id")?,
            dir: s("direction")?,
            profile: by("profile_s")?
                .as_primitive_opt::<Float64Type>()
                .ok_or_else(|| bad("profile_s"))?,
            label: s("label")?,
            lists: [
                l("time_s")?,
                l("current_a")?,
                l("voltage_v")?,
                l("angle_rad")?,
            ],
            started_at: match batch.column_by_name("started_at") {
                Some(a) => Some(TimeCol::of(a).ok_or_else(|| bad("started_at"))?),
                None => None,
            },
            ambient_c: match batch.column_by_name("ambient_c") {
                Some(a) => Some(
                    a.as_primitive_opt::<Float64Type>()
                        .ok_or_else(|| bad("ambient_c"))?,
                ),
                None => None,
            },
        })
    }

    /// Reports `e` for operation `id`: returned in fail mode, handed to `each` otherwise.
    fn problem(
        &self,
        id: Option<String>,
        error: DatasetError,
        each: &mut dyn FnMut(Result<&Operation, Skipped>),
    ) -> Result<(), DatasetError> {
        if self.fail {
            return Err(error);
        }
        each(Err(Skipped {
            operation_id: id,
            error,
        }));
        Ok(())
    }

    fn batch(
        &mut self,
        batch: &RecordBatch,
        op: &mut Operation,
        each: &mut dyn FnMut(Result<&Operation, Skipped>),
    ) -> Result<(), DatasetError> {
        let c = self.cols(batch)?;
        for i in 0..batch.num_rows() {
            let row = self.row;
            self.row += 1;
            let id = c.id.get(i);
            let ctx = |m: String| DatasetError::Invalid {
                context: self.src.row_context(row, id),
                message: m,
            };
            // One row → a stroke with its header fields, or the problem.
            let parsed = (|| -> Result<Pending, String> {
                let operation_id = id
                    .filter(|s| !s.is_empty())
                    .ok_or("`operation_id` is null or empty")?;
                let door_id = c
                    .door
                    .get(i)
                    .filter(|s| !s.is_empty())
                    .ok_or("`door_id` is null or empty")?;
                let direction: Direction = c
                    .dir
                    .get(i)
                    .ok_or("`direction` is null")?
                    .parse()
                    .map_err(|e| format!("`direction`: {e}"))?;
                if c.profile.is_null(i) {
                    return Err("`profile_s` is null".into());
                }
                let label = c.label.get(i).filter(|s| !s.is_empty()).map(str::to_string);
                let started_at = match &c.started_at {
                    Some(t) => t.get(i)?,
                    None => None,
                };
                let ambient_c = c
                    .ambient_c
                    .and_then(|a| (!a.is_null(i)).then(|| a.value(i)));
                let mut stroke = Stroke::default();
                for (k, (col, out)) in c
                    .lists
                    .iter()
                    .zip([
                        &mut stroke.time_s,
                        &mut stroke.current_a,
                        &mut stroke.voltage_v,
                        &mut stroke.angle_rad,
                    ])
                    .enumerate()
                {
                    let v = col
                        .get(i)
                        .map_err(|m| format!("`{}` {m}", PARQUET_COLUMNS[5 + k]))?;
                    out.extend_from_slice(v);
                }
                Ok(Pending {
                    row,
                    operation_id: operation_id.to_string(),
                    door_id: door_id.to_string(),
                    profile_s: c.profile.value(i),
                    label,
                    started_at,
                    ambient_c,
                    direction,
                    stroke,
                })
            })();
            let cur = match parsed {
                Ok(p) => p,
                Err(m) => {
                    // A bad row: its partner (if it is the pending one) goes with it.
                    if let Some(p) = self.pending.take()
                        && Some(p.operation_id.as_str()) != id
                    {
                        self.orphan(p, each)?;
                    }
                    self.bad = id.map(str::to_string);
                    self.problem(id.map(str::to_string), ctx(m), each)?;
                    continue;
                }
            };
            if self.pending.is_none() && self.bad.as_deref() == Some(cur.operation_id.as_str()) {
                // The partner of a bad row: its operation is already reported.
                self.bad = None;
                continue;
            }
            self.bad = None;
            match self.pending.take() {
                None => self.pending = Some(cur),
                Some(p) if p.operation_id != cur.operation_id => {
                    self.orphan(p, each)?;
                    self.pending = Some(cur);
                }
                Some(p) => self.join(p, cur, op, each)?,
            }
        }
        Ok(())
    }

    fn orphan(
        &self,
        p: Pending,
        each: &mut dyn FnMut(Result<&Operation, Skipped>),
    ) -> Result<(), DatasetError> {
        let e = DatasetError::Invalid {
            context: self.src.row_context(p.row, Some(&p.operation_id)),
            message: format!(
                "the {} stroke has no partner: the two strokes of an operation must be \
                 adjacent rows of one row group",
                p.direction
            ),
        };
        self.problem(Some(p.operation_id), e, each)
    }

    fn join(
        &self,
        a: Pending,
        b: Pending,
        op: &mut Operation,
        each: &mut dyn FnMut(Result<&Operation, Skipped>),
    ) -> Result<(), DatasetError> {
        let ctx = format!(
            "{}: rows {}–{} (operation `{}`)",
            self.src.path.display(),
            a.row + 1,
            b.row + 1,
            a.operation_id
        );
        let mismatch = if a.direction == b.direction {
            Some(format!("both strokes are `{}`", a.direction))
        } else if a.door_id != b.door_id {
            Some(format!(
                "`door_id` differs: `{}` and `{}`",
                a.door_id, b.door_id
            ))
        } else if a.profile_s.to_bits() != b.profile_s.to_bits() {
            Some(format!(
                "`profile_s` differs: {} and {}",
                a.profile_s, b.profile_s
            ))
        } else if a.label != b.label {
            Some("`label` differs between the two strokes".to_string())
        } else if a.started_at != b.started_at {
            Some("`started_at` differs between the two strokes".to_string())
        } else if a.ambient_c.map(f64::to_bits) != b.ambient_c.map(f64::to_bits) {
            Some("`ambient_c` differs between the two strokes".to_string())
        } else {
            None
        };
        if let Some(m) = mismatch {
            let e = DatasetError::Invalid {
                context: ctx,
                message: m,
            };
            return self.problem(Some(a.operation_id), e, each);
        }
        let (open, close) = if a.direction == Direction::Open {
            (a, b)
        } else {
            (b, a)
        };
        op.operation_id = open.operation_id;
        op.door_id = open.door_id;
        op.profile_s = open.profile_s;
        op.label = open.label;
        op.started_at = open.started_at;
        op.ambient_c = open.ambient_c;
        op.strokes.open = open.stroke;
        op.strokes.close = close.stroke;
        if let Err(m) = op.validate() {
            let e = DatasetError::Invalid {
                context: ctx,
                message: m,
            };
            return self.problem(Some(op.operation_id.clone()), e, each);
        }
        each(Ok(op));
        Ok(())
    }

    fn finish(
        mut self,
        each: &mut dyn FnMut(Result<&Operation, Skipped>),
    ) -> Result<(), DatasetError> {
        match self.pending.take() {
            Some(p) => self.orphan(p, each),
            None => Ok(()),
        }
    }
}

/// Options of [`ParquetWriter`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ParquetWriteOptions {
    /// Operations per row group (the unit of parallel reading and resuming); default 16
    /// (32 rows, about 12 MB of samples for 3 s strokes at 256 µs).
    pub operations_per_group: usize,
}

impl Default for ParquetWriteOptions {
    fn default() -> Self {
        Self {
            operations_per_group: 16,
        }
    }
}

/// Writes a Parquet fleet archive (layout: docs/format.md, "Fleet archives"), a row
/// group at a time: memory is bounded by one row group. Each operation is validated
/// first ([`Operation::validate`]) and ids must be unique. Call
/// [`ParquetWriter::finish`]: a file not finished has no footer and cannot be read.
pub struct ParquetWriter {
    path: PathBuf,
    w: ArrowWriter<File>,
    opts: ParquetWriteOptions,
    buf: Vec<Operation>,
    ids: HashSet<String>,
    written: usize,
}

impl ParquetWriter {
    /// Creates (or truncates) `path`; `info` goes to the metadata when given.
    pub fn create(
        path: impl AsRef<Path>,
        info: Option<&DatasetInfo>,
        opts: ParquetWriteOptions,
    ) -> Result<Self, DatasetError> {
        let path = path.as_ref().to_path_buf();
        if opts.operations_per_group == 0 {
            return Err(invalid(&path, "operations_per_group must be at least 1"));
        }
        let mut kv = vec![
            KeyValue::new("doorwatch:format".into(), PARQUET_FORMAT.to_string()),
            KeyValue::new(
                "doorwatch:format_version".into(),
                PARQUET_FORMAT_VERSION.to_string(),
            ),
        ];
        if let Some(info) = info {
            let text = toml::to_string(info).map_err(|e| invalid(&path, e.to_string()))?;
            kv.push(KeyValue::new(PARQUET_INFO_KEY.into(), text));
        }
        let props = WriterProperties::builder()
            .set_compression(Compression::SNAPPY)
            .set_max_row_group_row_count(Some(2 * opts.operations_per_group))
            .set_key_value_metadata(Some(kv))
            .build();
        let file = File::create(&path).map_err(io_err(&path))?;
        let w = ArrowWriter::try_new(file, parquet_schema(), Some(props)).map_err(pq_err(&path))?;
        Ok(Self {
            path,
            w,
            opts,
            buf: Vec::new(),
            ids: HashSet::new(),
            written: 0,
        })
    }

    /// Number of operations written so far.
    pub fn operations(&self) -> usize {
        self.written + self.buf.len()
    }

    /// Writes one operation (two rows, open first).
    pub fn write(&mut self, op: &Operation) -> Result<(), DatasetError> {
        let context = || format!("operation `{}`", op.operation_id);
        op.validate().map_err(|m| DatasetError::Invalid {
            context: context(),
            message: m,
        })?;
        if let Some(t) = op.started_at
            && i64::try_from(t.as_nanosecond()).is_err()
        {
            return Err(DatasetError::Invalid {
                context: context(),
                message: format!(
                    "`started_at` {t} is outside the years 1677–2262 that a Parquet \
                     nanosecond timestamp holds"
                ),
            });
        }
        if !self.ids.insert(op.operation_id.clone()) {
            return Err(DatasetError::Invalid {
                context: context(),
                message: "written twice: operation ids must be unique".into(),
            });
        }
        self.buf.push(op.clone());
        if self.buf.len() >= self.opts.operations_per_group {
            self.flush_group()?;
        }
        Ok(())
    }

    fn flush_group(&mut self) -> Result<(), DatasetError> {
        if self.buf.is_empty() {
            return Ok(());
        }
        let rows = 2 * self.buf.len();
        let mut id = StringBuilder::with_capacity(rows, rows * 8);
        let mut door = StringBuilder::with_capacity(rows, rows * 8);
        let mut dir = StringBuilder::with_capacity(rows, rows * 5);
        let mut profile = Float64Builder::with_capacity(rows);
        let mut label = StringBuilder::with_capacity(rows, rows * 6);
        let mut started = TimestampNanosecondBuilder::with_capacity(rows).with_timezone("UTC");
        let mut ambient = Float64Builder::with_capacity(rows);
        let item = Arc::new(Field::new("item", DataType::Float64, false));
        let samples: usize = self
            .buf
            .iter()
            .map(|o| o.strokes.open.len() + o.strokes.close.len())
            .sum();
        let mut lists: Vec<ListBuilder<Float64Builder>> = (0..4)
            .map(|_| {
                ListBuilder::with_capacity(Float64Builder::with_capacity(samples), rows)
                    .with_field(item.clone())
            })
            .collect();
        for op in &self.buf {
            for d in Direction::BOTH {
                id.append_value(&op.operation_id);
                door.append_value(&op.door_id);
                dir.append_value(d.as_str());
                profile.append_value(op.profile_s);
                label.append_option(op.label.as_deref());
                // In range: checked by `write`.
                started.append_option(
                    op.started_at
                        .and_then(|t| i64::try_from(t.as_nanosecond()).ok()),
                );
                ambient.append_option(op.ambient_c);
                let s = op.strokes.get(d);
                for (b, col) in
                    lists
                        .iter_mut()
                        .zip([&s.time_s, &s.current_a, &s.voltage_v, &s.angle_rad])
                {
                    b.values().append_slice(col);
                    b.append(true);
                }
            }
        }
        let mut columns: Vec<ArrayRef> = vec![
            Arc::new(id.finish()),
            Arc::new(door.finish()),
            Arc::new(dir.finish()),
            Arc::new(profile.finish()),
            Arc::new(label.finish()),
        ];
        columns.extend(lists.iter_mut().map(|b| Arc::new(b.finish()) as ArrayRef));
        columns.push(Arc::new(started.finish()));
        columns.push(Arc::new(ambient.finish()));
        let batch =
            RecordBatch::try_new(parquet_schema(), columns).map_err(arrow_err(&self.path))?;
        self.w.write(&batch).map_err(pq_err(&self.path))?;
        self.w.flush().map_err(pq_err(&self.path))?;
        self.written += self.buf.len();
        self.buf.clear();
        Ok(())
    }

    /// Writes the last row group and the footer.
    pub fn finish(mut self) -> Result<(), DatasetError> {
        self.flush_group()?;
        self.w.close().map_err(pq_err(&self.path))?;
        Ok(())
    }
}
