//! The JSON form of an operation (the HTTP body of the service) and JSON Lines files.

use super::folder::{Loaded, OnError, ReadOptions, Skipped};
use super::{DatasetError, Operation, Stroke, Strokes, io_err};
use rayon::prelude::*;
use serde::Deserialize;
use std::collections::{HashMap, HashSet};
use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

// The wire form: the serde form of `Operation`, with unknown fields rejected at every
// level (a misspelt `lable` or `curent_a` must not be silently ignored).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct OperationWire {
    operation_id: String,
    door_id: String,
    profile_s: f64,
    #[serde(default)]
    label: Option<String>,
    #[serde(default)]
    started_at: Option<jiff::Timestamp>,
    #[serde(default)]
    ambient_c: Option<f64>,
    strokes: StrokesWire,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct StrokesWire {
    open: StrokeWire,
    close: StrokeWire,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct StrokeWire {
    time_s: Vec<f64>,
    current_a: Vec<f64>,
    voltage_v: Vec<f64>,
    angle_rad: Vec<f64>,
}

impl From<StrokeWire> for Stroke {
    fn from(w: StrokeWire) -> Self {
        Stroke {
            time_s: w.time_s,
            current_a: w.current_a,
            voltage_v: w.voltage_v,
            angle_rad: w.angle_rad,
        }
    }
}

/// Parses one operation from JSON: the serde form of [`Operation`],
///
/// ```json
/// {"operation_id": "17", "door_id": "T01-D3", "profile_s": 3.0, "label": null,
///  "strokes": {"open": {"time_s": [...], "current_a": [...], "voltage_v": [...],
///                       "angle_rad": [...]},
///              "close": {...}}}
/// ```
///
/// Strict: unknown fields are rejected at every level; `label` may be omitted, `null` or
/// a string (an empty string means unknown, like `null`); `started_at` (an RFC 3339
/// string with `Z` or an offset, see [`super::parse_time`]) and `ambient_c` (°C) may be
/// omitted or `null` (unknown); numbers must be JSON numbers;
/// then [`Operation::validate`] (equal lengths, at least [`Operation::MIN_SAMPLES`]
/// samples, strictly increasing time, positive `profile_s`). Never panics: every
/// problem is a [`DatasetError::Json`] naming the JSON path of the bad value (e.g.
/// `strokes.open.current_a[17]`) and its line and column.
pub fn parse_operation_json(bytes: &[u8]) -> Result<Operation, DatasetError> {
    parse_at(bytes, None, None)
}

/// [`parse_operation_json`] for a line `line` of file `path` (for the error location).
fn parse_at(
    bytes: &[u8],
    path: Option<&Path>,
    line: Option<usize>,
) -> Result<Operation, DatasetError> {
    let bytes = super::text::strip_bom(bytes);
    let first = bytes.iter().position(|c| !c.is_ascii_whitespace());
    if let Some(k) = first
        && bytes[k] != b'{'
    {
        let l = 1 + bytes[..k].iter().filter(|&&c| c == b'\n').count();
        let c = k - bytes[..k]
            .iter()
            .rposition(|&c| c == b'\n')
            .map_or(0, |p| p + 1)
            + 1;
        return Err(DatasetError::Json {
            path: path.map(Path::to_path_buf),
            line: line.or(Some(l)),
            column: Some(c),
            message: "expected a JSON object `{\"operation_id\": ..., \"strokes\": {...}}`".into(),
        });
    }
    let json_err = |e: &serde_json::Error, at: &str| {
        let text = e.to_string();
        let suffix = format!(" at line {} column {}", e.line(), e.column());
        let msg = text.strip_suffix(&suffix).unwrap_or(&text);
        let message = if at.is_empty() || at == "." {
            msg.to_string()
        } else {
            format!("{at}: {msg}")
        };
        let (l, c) = if e.line() == 0 {
            (None, None)
        } else {
            (Some(e.line()), Some(e.column()))
        };
        DatasetError::Json {
            path: path.map(Path::to_path_buf),
            // In a JSON Lines file the document is one line: report the file's line.
            line: line.or(l),
            column: c,
            message,
        }
    };
    let mut de = serde_json::Deserializer::from_slice(bytes);
    let w: OperationWire = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let at = e.path().to_string();
        json_err(e.inner(), &at)
    })?;
    de.end().map_err(|e| json_err(&e, ""))?;
    let op = Operation {
        operation_id: w.operation_id,
        door_id: w.door_id,
        profile_s: w.profile_s,
        label: w.label.filter(|l| !l.is_empty()),
        started_at: w.started_at,
        ambient_c: w.ambient_c,
        strokes: Strokes {
            open: w.strokes.open.into(),
            close: w.strokes.close.into(),
        },
    };
    op.validate().map_err(|m| DatasetError::Json {
        path: path.map(Path::to_path_buf),
        line,
        column: None,
        message: if op.operation_id.is_empty() {
            m
        } else {
            format!("operation `{}`: {m}", op.operation_id)
        },
    })?;
    Ok(op)
}

/// The operation id of a JSON document that is otherwise bad, if it can be read (used
/// to attribute skipped lines).
fn salvage_id(bytes: &[u8]) -> Option<String> {
    #[derive(Deserialize)]
    struct IdOnly {
        operation_id: String,
    }
    serde_json::from_slice::<IdOnly>(super::text::strip_bom(bytes))
        .ok()
        .map(|x| x.operation_id)
        .filter(|s| !s.is_empty())
}

/// Writes one operation as one line of JSON (no line ending).
pub fn operation_to_json(op: &Operation) -> String {
    // Serialising our own plain structs to a String cannot fail: no maps with non-string
    // keys, no custom serializers. Non-finite numbers (rejected by the writers) would
    // come out as `null`.
    serde_json::to_string(op).unwrap_or_default()
}

/// Reads a JSON Lines file: one operation per line (see [`parse_operation_json`]).
///
/// Lines end with `\n` or `\r\n`; a UTF-8 byte-order mark at the start and a missing
/// final line ending are accepted; an empty line is an error; an operation id may
/// appear only once. Errors name the file and the line (and the column, for JSON
/// errors). After a bad line the iterator goes on with the next one (the caller decides
/// whether to stop); after an I/O error it ends.
pub struct JsonlReader<R> {
    r: R,
    path: Option<PathBuf>,
    line: usize,
    bytes_read: u64,
    buf: Vec<u8>,
    seen: HashMap<String, usize>,
    done: bool,
}

impl JsonlReader<BufReader<File>> {
    /// Opens a JSON Lines file.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, DatasetError> {
        let path = path.as_ref();
        let f = File::open(path).map_err(io_err(path))?;
        Ok(Self::new(
            BufReader::with_capacity(1 << 16, f),
            Some(path.to_path_buf()),
        ))
    }
}

impl<R: BufRead> JsonlReader<R> {
    /// Reads JSON Lines from `r`; `path` names the input in errors.
    pub fn new(r: R, path: Option<PathBuf>) -> Self {
        Self {
            r,
            path,
            line: 0,
            bytes_read: 0,
            buf: Vec::new(),
            seen: HashMap::new(),
            done: false,
        }
    }

    /// Bytes read so far (for progress).
    pub fn bytes_read(&self) -> u64 {
        self.bytes_read
    }

    fn err_at(&self, line: usize, message: String) -> DatasetError {
        DatasetError::Json {
            path: self.path.clone(),
            line: Some(line),
            column: None,
            message,
        }
    }

    /// Reads the next raw line into `out` (without its line ending); returns its line
    /// number, `None` at the end, or an error for an empty line / I/O error.
    fn next_raw(&mut self, out: &mut Vec<u8>) -> Option<Result<usize, DatasetError>> {
        if self.done {
            return None;
        }
        out.clear();
        match self.r.read_until(b'\n', out) {
            Ok(0) => {
                self.done = true;
                return None;
            }
            Ok(n) => self.bytes_read += n as u64,
            Err(e) => {
                self.done = true;
                let p = self
                    .path
                    .clone()
                    .unwrap_or_else(|| PathBuf::from("<input>"));
                return Some(Err(DatasetError::Io { path: p, source: e }));
            }
        }
        self.line += 1;
        if out.last() == Some(&b'\n') {
            out.pop();
            if out.last() == Some(&b'\r') {
                out.pop();
            }
        }
        if self.line == 1 && out.starts_with(super::text::BOM) {
            out.drain(..3);
        }
        if out.iter().all(|c| c.is_ascii_whitespace()) {
            let line = self.line;
            return Some(Err(self.err_at(
                line,
                "empty line: JSON Lines holds one operation per line".into(),
            )));
        }
        Some(Ok(self.line))
    }

    /// Checks that `op`'s id has not been seen before.
    fn check_unique(&mut self, op: &Operation, line: usize) -> Result<(), DatasetError> {
        if let Some(first) = self.seen.get(&op.operation_id) {
            let msg = format!(
                "operation `{}` appears twice (first on line {first})",
                op.operation_id
            );
            return Err(self.err_at(line, msg));
        }
        self.seen.insert(op.operation_id.clone(), line);
        Ok(())
    }
}

impl<R: BufRead> Iterator for JsonlReader<R> {
    type Item = Result<Operation, DatasetError>;

    fn next(&mut self) -> Option<Self::Item> {
        let mut buf = std::mem::take(&mut self.buf);
        let r = match self.next_raw(&mut buf)? {
            Err(e) => Err(e),
            Ok(line) => parse_at(&buf, self.path.as_deref(), Some(line))
                .and_then(|op| self.check_unique(&op, line).map(|()| op)),
        };
        self.buf = buf;
        Some(r)
    }
}

/// Streams a JSON Lines file in batches of at most `size` operations, parsed in parallel
/// (rayon), in file order; memory is bounded by `size` lines. See
/// [`super::Dataset::read_all`] for `opts`.
pub struct JsonlBatches<R> {
    reader: JsonlReader<R>,
    size: usize,
    opts: ReadOptions,
    pool: Vec<Vec<u8>>,
    done: bool,
}

impl<R: BufRead> JsonlBatches<R> {
    /// Batches of `size` operations from `reader`.
    pub fn new(reader: JsonlReader<R>, opts: &ReadOptions, size: usize) -> Self {
        Self {
            reader,
            size: size.max(1),
            opts: *opts,
            pool: Vec::new(),
            done: false,
        }
    }

    /// Bytes read so far (for progress).
    pub fn bytes_read(&self) -> u64 {
        self.reader.bytes_read()
    }
}

impl<R: BufRead> Iterator for JsonlBatches<R> {
    type Item = Result<Loaded, DatasetError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        // Read up to `size` raw lines (empty lines are errors of their own).
        let mut lines: Vec<(usize, Result<Vec<u8>, DatasetError>)> = Vec::new();
        let cap = self.size.min(4096);
        lines.reserve(cap);
        while lines.len() < self.size {
            let mut buf = self.pool.pop().unwrap_or_default();
            match self.reader.next_raw(&mut buf) {
                None => {
                    self.pool.push(buf);
                    break;
                }
                Some(Ok(l)) => lines.push((l, Ok(buf))),
                Some(Err(e)) => {
                    self.pool.push(buf);
                    if matches!(e, DatasetError::Io { .. }) {
                        self.done = true;
                        return Some(Err(e));
                    }
                    let l = e.line().unwrap_or(0);
                    lines.push((l, Err(e)));
                }
            }
        }
        if lines.is_empty() {
            self.done = true;
            return None;
        }
        let path = self.reader.path.clone();
        let parsed: Vec<Result<Operation, (Option<String>, DatasetError)>> = lines
            .par_iter()
            .map(|(l, r)| match r {
                Ok(bytes) => {
                    parse_at(bytes, path.as_deref(), Some(*l)).map_err(|e| (salvage_id(bytes), e))
                }
                Err(e) => Err((None, super::folder::copy_error(e))),
            })
            .collect();
        let line_nos: Vec<usize> = lines.iter().map(|(l, _)| *l).collect();
        for (_, r) in lines {
            if let Ok(b) = r {
                self.pool.push(b);
            }
        }
        let mut out = Loaded::default();
        out.operations.reserve(parsed.len());
        for (r, line) in parsed.into_iter().zip(line_nos) {
            let r = r.and_then(|op| match self.reader.check_unique(&op, line) {
                Ok(()) => Ok(op),
                Err(e) => Err((Some(op.operation_id.clone()), e)),
            });
            match r {
                Ok(op) => out.operations.push(op),
                Err((operation_id, error)) => match self.opts.on_error {
                    OnError::Fail => {
                        self.done = true;
                        return Some(Err(error));
                    }
                    OnError::Skip => out.skipped.push(Skipped {
                        operation_id,
                        error,
                    }),
                },
            }
        }
        Some(Ok(out))
    }
}

/// Writes JSON Lines: one operation per line, `\n` endings, floats in shortest
/// round-trip form (reading gives back the same bits). Each operation is validated
/// first ([`Operation::validate`]) and ids must be unique, so that what is written can be
/// read back.
pub struct JsonlWriter<W: Write> {
    w: W,
    path: Option<PathBuf>,
    ids: HashSet<String>,
}

impl JsonlWriter<BufWriter<File>> {
    /// Creates (or truncates) the file at `path`.
    pub fn create(path: impl AsRef<Path>) -> Result<Self, DatasetError> {
        let path = path.as_ref();
        let f = File::create(path).map_err(io_err(path))?;
        Ok(Self {
            w: BufWriter::with_capacity(1 << 16, f),
            path: Some(path.to_path_buf()),
            ids: HashSet::new(),
        })
    }
}

impl<W: Write> JsonlWriter<W> {
    /// Writes JSON Lines to `w`.
    pub fn new(w: W) -> Self {
        Self {
            w,
            path: None,
            ids: HashSet::new(),
        }
    }

    /// Number of operations written so far.
    pub fn operations(&self) -> usize {
        self.ids.len()
    }

    fn io(&self, e: std::io::Error) -> DatasetError {
        DatasetError::Io {
            path: self
                .path
                .clone()
                .unwrap_or_else(|| PathBuf::from("<output>")),
            source: e,
        }
    }

    /// Writes one operation as one line.
    pub fn write(&mut self, op: &Operation) -> Result<(), DatasetError> {
        op.validate().map_err(|m| DatasetError::Invalid {
            context: format!("operation `{}`", op.operation_id),
            message: m,
        })?;
        if !self.ids.insert(op.operation_id.clone()) {
            return Err(DatasetError::Invalid {
                context: format!("operation `{}`", op.operation_id),
                message: "written twice: operation ids must be unique".into(),
            });
        }
        let r = serde_json::to_writer(&mut self.w, op).map_err(std::io::Error::other);
        r.and_then(|()| self.w.write_all(b"\n"))
            .map_err(|e| self.io(e))
    }

    /// Flushes and returns the inner writer.
    pub fn finish(mut self) -> Result<W, DatasetError> {
        self.w.flush().map_err(|e| self.io(e))?;
        Ok(self.w)
    }
}
