//! Reading a Parquet fleet archive: the footer, the schema check, and one row group at a
//! time.

use super::pairing::Pairing;
use super::{
    PARQUET_COLUMNS, PARQUET_FORMAT_VERSION, PARQUET_INFO_KEY, PARQUET_OPTIONAL_COLUMNS,
    READ_BATCH_ROWS, arrow_err, invalid, pq_err,
};
use crate::dataset::folder::{OnError, ReadOptions, Skipped};
use crate::dataset::{DatasetError, DatasetInfo, Operation, io_err, parse_info_toml};
use arrow_schema::DataType;
use parquet::arrow::ProjectionMask;
use parquet::arrow::arrow_reader::{ArrowReaderMetadata, ParquetRecordBatchReaderBuilder};
use std::fs::File;
use std::path::{Path, PathBuf};

/// A Parquet fleet archive whose footer has been read and whose schema has been checked.
#[derive(Debug, Clone)]
pub struct ParquetSource {
    pub(super) path: PathBuf,
    pub(super) len: u64,
    pub(super) meta: ArrowReaderMetadata,
    /// Leaf column index of each layout column (for the projection).
    pub(super) leaves: Vec<usize>,
    /// First file row of each row group, and the total at the end.
    pub(super) group_starts: Vec<u64>,
    pub(super) info: DatasetInfo,
    pub(super) has_info: bool,
    pub(super) ignored: Vec<String>,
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

    pub(super) fn row_context(&self, row: u64, id: Option<&str>) -> String {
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
