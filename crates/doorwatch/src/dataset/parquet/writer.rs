//! Writing a Parquet fleet archive: one row per stroke, a row group every few operations.

use super::{
    PARQUET_FORMAT, PARQUET_FORMAT_VERSION, PARQUET_INFO_KEY, arrow_err, invalid, parquet_schema,
    pq_err,
};
use crate::dataset::{DatasetError, DatasetInfo, Direction, Operation, io_err};
use arrow_array::{
    ArrayRef, RecordBatch,
    builder::{Float64Builder, ListBuilder, StringBuilder, TimestampNanosecondBuilder},
};
use arrow_schema::{DataType, Field};
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use std::collections::HashSet;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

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
