//! The resumable, bounded-memory work stream ([`WorkReader`]) behind `doorwatch estimate`
//! / `diagnose` on whole archives.
//!
//! [`WorkReader`] hands out units of work in source order — one operation of a folder,
//! one line of a JSON Lines file, one row group of a Parquet file — each with the
//! [`Cursor`] just after it. [`read_work`] reads a unit (in any thread) into the
//! caller's [`WorkScratch`]. A cursor can be stored and given back to
//! [`WorkReader::new`] to go on from there without reading what came before (a JSON Lines
//! file is re-opened at the byte offset), which is what makes a fleet run resumable.

use super::archive::Member;
use super::folder::{Loaded, OnError, ReadOptions, ReadScratch, Skipped, copy_error};
use super::leaf::{LeafRef, SizeHint};
use super::source::Source;
use super::{DatasetError, Operation, parse_operation_json};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::fs::File;
use std::io::{BufRead, BufReader, Seek, SeekFrom};

/// One dataset of a source: the source itself, or one member of an archive.
#[derive(Debug, Clone, Copy)]
pub struct Part<'a> {
    /// The member name for an archive member (`None` for a plain source).
    pub name: Option<&'a str>,
    /// The dataset (never an archive).
    pub source: LeafRef<'a>,
}

/// A position in a source's work stream (see [`WorkReader`]); serialisable, so that a
/// run can be resumed from it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Cursor {
    /// Index of the part ([`Source::parts`]); `parts().len()` at the end.
    pub part: usize,
    /// Within the part: operations done (folder), row groups done (Parquet), or the byte
    /// offset of the next line (JSON Lines).
    pub pos: u64,
    /// JSON Lines: lines done (for line numbers in errors).
    pub line: u64,
    /// Folder: the operations left out when the folder was opened (skip mode) have been
    /// handed out.
    pub opened: bool,
}

/// What a unit of work is.
#[derive(Debug)]
pub enum WorkKind {
    /// The operations a folder left out when opened (skip mode): reported first.
    Opening,
    /// One manifest entry of a folder (index into [`Dataset::entries`]).
    Entry(usize),
    /// One line of a JSON Lines file (1-based line number, bytes without the line end).
    Line(u64, Vec<u8>),
    /// One row group of a Parquet file.
    RowGroup(usize),
}

/// A unit of work of a [`WorkReader`].
#[derive(Debug)]
pub struct Work {
    /// The part ([`Source::parts`] index).
    pub part: usize,
    /// What to read.
    pub kind: WorkKind,
    /// The cursor just after this unit.
    pub end: Cursor,
}

/// Buffers of [`read_work`], one per thread: the steady state does not allocate.
#[derive(Debug, Default)]
pub struct WorkScratch {
    read: ReadScratch,
    op: Operation,
}

impl Source {
    /// The datasets of the source in order: the members of an archive, or the source
    /// itself.
    pub fn parts(&self) -> Vec<Part<'_>> {
        match self.leaf() {
            Err(a) => a
                .members()
                .iter()
                .map(|m| Part {
                    name: Some(m.name()),
                    source: m.source(),
                })
                .collect(),
            Ok(l) => vec![Part {
                name: None,
                source: l,
            }],
        }
    }

    /// Progress at cursor `c`, in the unit of [`Source::size_hint`].
    pub fn progress_at(&self, c: &Cursor) -> u64 {
        let by_bytes = matches!(self.size_hint(), SizeHint::Bytes(_));
        let within = |s: LeafRef<'_>, bytes: u64, c: &Cursor| -> u64 {
            match s {
                LeafRef::Folder(d) => {
                    let n = d.entries().len() as u64;
                    if !by_bytes {
                        c.pos
                    } else if n == 0 {
                        0
                    } else {
                        (bytes as u128 * c.pos as u128 / n as u128) as u64
                    }
                }
                LeafRef::Jsonl { .. } => c.pos,
                #[cfg(feature = "parquet")]
                LeafRef::Parquet(p) => {
                    let done = p.operations_before(c.pos as usize);
                    if by_bytes {
                        let n = p.operations().max(1);
                        (bytes as u128 * done as u128 / n as u128) as u64
                    } else {
                        done
                    }
                }
            }
        };
        match self.leaf() {
            Err(a) => {
                let unit = |m: &Member| {
                    if by_bytes {
                        m.bytes()
                    } else {
                        match m.source().size_hint() {
                            SizeHint::Operations(n) | SizeHint::Bytes(n) => n,
                        }
                    }
                };
                let before: u64 = a.members().iter().take(c.part).map(unit).sum();
                before
                    + a.members()
                        .get(c.part)
                        .map_or(0, |m| within(m.source(), m.bytes(), c))
            }
            Ok(s) => {
                if c.part > 0 {
                    match s.size_hint() {
                        SizeHint::Operations(n) | SizeHint::Bytes(n) => n,
                    }
                } else {
                    let bytes = match s.size_hint() {
                        SizeHint::Bytes(n) => n,
                        SizeHint::Operations(_) => 0,
                    };
                    within(s, bytes, c)
                }
            }
        }
    }
}

/// Hands out the units of work of a source in order, from a [`Cursor`].
pub struct WorkReader<'a> {
    parts: Vec<Part<'a>>,
    opts: ReadOptions,
    cur: Cursor,
    jsonl: Option<BufReader<File>>,
    pool: Vec<Vec<u8>>,
}

impl<'a> WorkReader<'a> {
    /// A reader of `src` from `start` (`Cursor::default()` for the beginning). Errors
    /// when the cursor does not fit the source (a different source, or one that
    /// changed).
    pub fn new(src: &'a Source, opts: &ReadOptions, start: Cursor) -> Result<Self, DatasetError> {
        let parts = src.parts();
        let bad = |m: String| DatasetError::Invalid {
            context: src.path().display().to_string(),
            message: format!("cannot resume here: {m}"),
        };
        if start.part > parts.len() {
            return Err(bad(format!(
                "the journal names dataset {} of {}",
                start.part + 1,
                parts.len()
            )));
        }
        if let Some(p) = parts.get(start.part) {
            let limit = match p.source {
                LeafRef::Folder(d) => d.entries().len() as u64,
                LeafRef::Jsonl { len, .. } => len,
                #[cfg(feature = "parquet")]
                LeafRef::Parquet(q) => q.row_groups() as u64,
            };
            if start.pos > limit {
                return Err(bad(format!(
                    "position {} is beyond the end ({limit}) of {}",
                    start.pos,
                    p.source.path().display()
                )));
            }
        }
        Ok(Self {
            parts,
            opts: *opts,
            cur: start,
            jsonl: None,
            pool: Vec::new(),
        })
    }

    /// The datasets read.
    pub fn parts(&self) -> &[Part<'a>] {
        &self.parts
    }

    /// The cursor after the units handed out so far.
    pub fn cursor(&self) -> Cursor {
        self.cur
    }

    /// Gives a JSON Lines buffer back for reuse.
    pub fn recycle(&mut self, w: Work) {
        if let WorkKind::Line(_, mut b) = w.kind {
            b.clear();
            if self.pool.len() < 64 {
                self.pool.push(b);
            }
        }
    }

    fn next_part(&mut self) {
        self.cur = Cursor {
            part: self.cur.part + 1,
            ..Cursor::default()
        };
        self.jsonl = None;
    }

    /// The next unit of work, `None` at the end, or an error reading a JSON Lines file.
    pub fn next_work(&mut self) -> Option<Result<Work, DatasetError>> {
        loop {
            let p = *self.parts.get(self.cur.part)?;
            let part = self.cur.part;
            match p.source {
                LeafRef::Folder(d) => {
                    if !self.cur.opened {
                        self.cur.opened = true;
                        if self.cur.pos == 0 && !d.skipped().is_empty() {
                            return Some(Ok(Work {
                                part,
                                kind: WorkKind::Opening,
                                end: self.cur,
                            }));
                        }
                    }
                    if self.cur.pos >= d.entries().len() as u64 {
                        self.next_part();
                        continue;
                    }
                    let k = self.cur.pos as usize;
                    self.cur.pos += 1;
                    return Some(Ok(Work {
                        part,
                        kind: WorkKind::Entry(k),
                        end: self.cur,
                    }));
                }
                #[cfg(feature = "parquet")]
                LeafRef::Parquet(q) => {
                    if self.cur.pos >= q.row_groups() as u64 {
                        self.next_part();
                        continue;
                    }
                    let g = self.cur.pos as usize;
                    self.cur.pos += 1;
                    return Some(Ok(Work {
                        part,
                        kind: WorkKind::RowGroup(g),
                        end: self.cur,
                    }));
                }
                LeafRef::Jsonl { path, .. } => {
                    if self.jsonl.is_none() {
                        let r = File::open(path)
                            .and_then(|mut f| f.seek(SeekFrom::Start(self.cur.pos)).map(|_| f));
                        match r {
                            Ok(f) => self.jsonl = Some(BufReader::with_capacity(1 << 16, f)),
                            Err(e) => {
                                return Some(Err(DatasetError::Io {
                                    path: path.clone(),
                                    source: e,
                                }));
                            }
                        }
                    }
                    let mut buf = self.pool.pop().unwrap_or_default();
                    let r = self.jsonl.as_mut().map(|r| r.read_until(b'\n', &mut buf));
                    match r {
                        Some(Ok(0)) | None => {
                            self.next_part();
                            continue;
                        }
                        Some(Ok(n)) => {
                            self.cur.pos += n as u64;
                            self.cur.line += 1;
                            if buf.last() == Some(&b'\n') {
                                buf.pop();
                                if buf.last() == Some(&b'\r') {
                                    buf.pop();
                                }
                            }
                            if self.cur.line == 1 && buf.starts_with(&[0xEF, 0xBB, 0xBF]) {
                                buf.drain(..3);
                            }
                            return Some(Ok(Work {
                                part,
                                kind: WorkKind::Line(self.cur.line, buf),
                                end: self.cur,
                            }));
                        }
                        Some(Err(e)) => {
                            return Some(Err(DatasetError::Io {
                                path: path.clone(),
                                source: e,
                            }));
                        }
                    }
                }
            }
        }
    }

    /// The options the reader was made with.
    pub fn options(&self) -> &ReadOptions {
        &self.opts
    }
}

/// The id of an otherwise bad JSON operation, when it can be read.
fn salvage_id(bytes: &[u8]) -> Option<String> {
    #[derive(Deserialize)]
    struct IdOnly {
        operation_id: String,
    }
    serde_json::from_slice::<IdOnly>(bytes)
        .ok()
        .map(|x| x.operation_id)
        .filter(|s| !s.is_empty())
}

/// Reads one unit of work of `parts` into `scratch`, handing each operation to `each`
/// in order: `Ok` with the operation (valid by the format's rules), or `Err` with one
/// left out. With [`OnError::Fail`] the first bad operation is returned as the error
/// instead; problems with a file as a whole are always returned.
pub fn read_work(
    parts: &[Part<'_>],
    work: &Work,
    opts: &ReadOptions,
    scratch: &mut WorkScratch,
    each: &mut dyn FnMut(Result<&Operation, Skipped>),
) -> Result<(), DatasetError> {
    let Some(p) = parts.get(work.part) else {
        return Err(DatasetError::Invalid {
            context: "work".into(),
            message: format!("part {} does not exist", work.part),
        });
    };
    let fail = opts.on_error == OnError::Fail;
    let bad = |each: &mut dyn FnMut(Result<&Operation, Skipped>),
               id: Option<String>,
               error: DatasetError| {
        if fail {
            Err(error)
        } else {
            each(Err(Skipped {
                operation_id: id,
                error,
            }));
            Ok(())
        }
    };
    match (&work.kind, p.source) {
        (WorkKind::Opening, LeafRef::Folder(d)) => {
            for s in d.skipped() {
                bad(each, s.operation_id.clone(), copy_error(&s.error))?;
            }
            Ok(())
        }
        (WorkKind::Entry(k), LeafRef::Folder(d)) => {
            let Some(e) = d.entries().get(*k) else {
                return Err(DatasetError::Invalid {
                    context: d.dir().display().to_string(),
                    message: format!("entry {k} does not exist"),
                });
            };
            match d.load_into(e, &mut scratch.read, &mut scratch.op) {
                Ok(()) => {
                    each(Ok(&scratch.op));
                    Ok(())
                }
                Err(error) => bad(each, Some(e.operation_id.clone()), error),
            }
        }
        (WorkKind::Line(line, bytes), LeafRef::Jsonl { path, .. }) => {
            let located = |e: DatasetError| match e {
                DatasetError::Json {
                    column, message, ..
                } => DatasetError::Json {
                    path: Some(path.clone()),
                    line: Some(*line as usize),
                    column,
                    message,
                },
                other => other,
            };
            if bytes.iter().all(u8::is_ascii_whitespace) {
                return bad(
                    each,
                    None,
                    DatasetError::Json {
                        path: Some(path.clone()),
                        line: Some(*line as usize),
                        column: None,
                        message: "empty line: JSON Lines holds one operation per line".into(),
                    },
                );
            }
            match parse_operation_json(bytes) {
                Ok(op) => {
                    scratch.op = op;
                    each(Ok(&scratch.op));
                    Ok(())
                }
                Err(e) => bad(each, salvage_id(bytes), located(e)),
            }
        }
        #[cfg(feature = "parquet")]
        (WorkKind::RowGroup(g), LeafRef::Parquet(q)) => {
            q.read_row_group(*g, opts, &mut scratch.op, each)
        }
        (k, s) => Err(DatasetError::Invalid {
            context: s.path().display().to_string(),
            message: format!("work {k:?} does not fit this {} source", s.kind().as_str()),
        }),
    }
}

/// [`Source::batches`] of an archive or a Parquet file: batches of at most `size` units
/// of work (operations, lines or row groups), each read in parallel.
pub struct WorkBatches<'a> {
    reader: WorkReader<'a>,
    src: &'a Source,
    size: usize,
    done: bool,
}

impl<'a> WorkBatches<'a> {
    pub(crate) fn new(
        src: &'a Source,
        opts: &ReadOptions,
        size: usize,
    ) -> Result<Self, DatasetError> {
        Ok(Self {
            reader: WorkReader::new(src, opts, Cursor::default())?,
            src,
            size: size.max(1),
            done: false,
        })
    }

    /// Progress so far, in the unit of [`Source::size_hint`].
    pub fn position(&self) -> u64 {
        self.src.progress_at(&self.reader.cursor())
    }
}

impl Iterator for WorkBatches<'_> {
    type Item = Result<Loaded, DatasetError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let mut works = Vec::new();
        while works.len() < self.size {
            match self.reader.next_work() {
                None => break,
                Some(Ok(w)) => works.push(w),
                Some(Err(e)) => {
                    self.done = true;
                    return Some(Err(e));
                }
            }
        }
        if works.is_empty() {
            self.done = true;
            return None;
        }
        let opts = *self.reader.options();
        let parts = self.reader.parts();
        type Got = Vec<Result<Operation, Skipped>>;
        let results: Vec<Result<Got, DatasetError>> = works
            .par_iter()
            .map_init(WorkScratch::default, |s, w| {
                let mut got: Got = Vec::new();
                read_work(parts, w, &opts, s, &mut |r| {
                    got.push(r.cloned());
                })
                .map(|()| got)
            })
            .collect();
        let mut out = Loaded::default();
        for r in results {
            match r {
                Ok(got) => {
                    for g in got {
                        match g {
                            Ok(op) => out.operations.push(op),
                            Err(s) => out.skipped.push(s),
                        }
                    }
                }
                Err(e) => {
                    self.done = true;
                    return Some(Err(e));
                }
            }
        }
        for w in works {
            self.reader.recycle(w);
        }
        Some(Ok(out))
    }
}
