//! The table reader: numeric CSV tables with a header row of names (`pca fit|score`,
//! any table of features or parameters) and the record rules the other CSV readers share.
//!
//! [`TableFile::parse`] takes the bytes of a file: an optional UTF-8 byte-order mark,
//! UTF-8 text, lines ended by `\n` or `\r\n`; the first line names the columns (trimmed,
//! one pair of quotes removed, none empty, none repeated). The caller then picks its
//! columns by name ([`TableFile::column`]) and [`TableFile::read`] reads the numeric
//! ones as `f64` (every cell a finite number in any decimal form, surrounding spaces
//! allowed) and keeps the text ones as trimmed strings; the other columns are skipped.
//! Blank lines are allowed only at the end. Every error names the file, the line and the
//! column and says what was expected.
//!
//! Two paths read a row, with the same result bit for bit:
//!
//! - the fast path, for rows whose selected numeric cells are plain decimals
//!   `-?d{1,8}(.d{1,16})?` (what doorwatch, pandas and most exports write): the body is
//!   classified 64 bytes at a time into bit masks ([`blocks`]), two blocks in a window
//!   that slides along the rows (so rows of any length, cells up to 63 bytes), bit
//!   operations find each field and check its shape, and [`decimal`](super::decimal)
//!   converts it exactly;
//! - the general path, line by line, for everything else (spaces, exponents, long
//!   numbers, the last 128 bytes of the file, and every error): `fast-float2` on each
//!   trimmed cell.
//!
//! [`lines`] holds the line and field rules shared with the small CSV files of a dataset
//! and the decision tables of `identify` (quoted fields).

pub(crate) mod blocks;
mod fast;
pub(crate) mod lines;

use super::DatasetError;
use super::text::{BOM, parse_err};
use lines::{header_names, shown_cell};
use rayon::prelude::*;
use std::path::Path;

/// What the reader does with a column.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Role {
    /// Skipped.
    Skip,
    /// The k-th numeric value of the row.
    Number(usize),
    /// The k-th text of the row.
    Text(usize),
}

/// A CSV table whose header has been read: the names, and the body still to read.
#[derive(Debug)]
pub struct TableFile<'a> {
    path: &'a Path,
    /// The whole text after the byte-order mark.
    text: &'a str,
    header: Vec<String>,
    /// Byte offset of the body (the line after the header) in `text`.
    body_start: usize,
}

/// The selected columns of a table, row by row.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Table {
    /// Every column name of the header, in file order.
    pub header: Vec<String>,
    /// 1-based line number of each data row.
    pub lines: Vec<usize>,
    /// The numeric cells, row-major, in the order the numeric columns were asked for.
    pub values: Vec<f64>,
    /// The text cells (trimmed), row-major, in the order the text columns were asked for.
    pub texts: Vec<String>,
}

impl Table {
    /// Number of data rows.
    pub fn rows(&self) -> usize {
        self.lines.len()
    }
}

impl<'a> TableFile<'a> {
    /// Checks the encoding and reads the header of the table `bytes` (the contents of
    /// `path`, which only names the file in errors).
    pub fn parse(bytes: &'a [u8], path: &'a Path) -> Result<Self, DatasetError> {
        let bytes = bytes.strip_prefix(BOM).unwrap_or(bytes);
        let text = std::str::from_utf8(bytes).map_err(|e| {
            let line = 1 + memchr::memchr_iter(b'\n', &bytes[..e.valid_up_to()]).count();
            parse_err(path, line, 1, "invalid UTF-8: the table must be UTF-8 text")
        })?;
        let (head, body_start) = match memchr::memchr(b'\n', text.as_bytes()) {
            Some(p) => (&text[..p], p + 1),
            None => (text, text.len()),
        };
        let head = head.strip_suffix('\r').unwrap_or(head);
        if head.trim().is_empty() {
            return Err(parse_err(
                path,
                1,
                1,
                "empty header; expected a header row of column names",
            ));
        }
        let header = header_names(head);
        for (i, h) in header.iter().enumerate() {
            if h.is_empty() {
                return Err(parse_err(path, 1, i + 1, "empty column name in the header"));
            }
            if let Some(j) = header[..i].iter().position(|x| x == h) {
                return Err(parse_err(
                    path,
                    1,
                    i + 1,
                    format!("column name `{h}` repeats column {}", j + 1),
                ));
            }
        }
        Ok(Self {
            path,
            text,
            header,
            body_start,
        })
    }

    /// The column names, in file order.
    pub fn header(&self) -> &[String] {
        &self.header
    }

    /// The 0-based index of the column `name`.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.header.iter().position(|h| h == name)
    }

    /// Length of the body in bytes (for progress).
    pub fn body_len(&self) -> usize {
        self.text.len() - self.body_start
    }

    /// Reads every data row: the columns `numeric` (0-based header indices, in the
    /// order wanted) as finite numbers, the columns `text` as trimmed text, the others
    /// skipped. `progress(bytes)` is called now and then with the body bytes read so
    /// far. An index out of range, a column asked twice or a table without data rows
    /// is an error.
    pub fn read(
        &self,
        numeric: &[usize],
        text: &[usize],
        progress: &mut dyn FnMut(u64),
    ) -> Result<Table, DatasetError> {
        self.read_chunked(numeric, text, progress, CHUNK)
    }

    /// [`read`](Self::read) in chunks of about `chunk` bytes (see [`Self::read_in_chunks`]).
    fn read_chunked(
        &self,
        numeric: &[usize],
        text: &[usize],
        progress: &mut dyn FnMut(u64),
        chunk: usize,
    ) -> Result<Table, DatasetError> {
        let width = self.header.len();
        let mut roles = vec![Role::Skip; width];
        let wanted = numeric
            .iter()
            .enumerate()
            .map(|(k, &c)| (c, Role::Number(k)))
            .chain(text.iter().enumerate().map(|(k, &c)| (c, Role::Text(k))));
        for (c, role) in wanted {
            match roles.get_mut(c) {
                Some(r @ Role::Skip) => *r = role,
                _ => {
                    return Err(DatasetError::Invalid {
                        context: self.path.display().to_string(),
                        message: format!(
                            "column {} asked for twice or not in the header ({width} columns)",
                            c + 1
                        ),
                    });
                }
            }
        }
        self.read_in_chunks(&roles, numeric.len(), text.len(), progress, chunk)
    }

    /// The body cut into chunks of about `chunk` bytes (each ended at a `\n`), read in
    /// parallel on the current rayon pool in waves of a few chunks per thread (progress
    /// after each wave). The result is that of one sequential pass: the lines of every
    /// chunk are counted first, so that each chunk writes its rows straight into its own
    /// part of the table's vectors (no copy, no growing) and knows the number of its first
    /// line; every chunk reads its rows as the whole file would (the fast path may look
    /// past the chunk's end, never across a row); the first error in file order wins — a
    /// blank line is an error when a non-blank line follows it in any later chunk.
    fn read_in_chunks(
        &self,
        roles: &[Role],
        numbers: usize,
        texts: usize,
        progress: &mut dyn FnMut(u64),
        chunk: usize,
    ) -> Result<Table, DatasetError> {
        let start = self.body_start;
        let bytes = self.text.as_bytes();
        let n = bytes.len();
        let threads = rayon::current_num_threads().max(1);
        // Chunks: about `chunk` bytes, or fewer so that every thread gets some.
        let size = chunk.min((n - start) / threads + 1).max(1);
        let mut bounds = vec![start];
        let mut at = start;
        while at < n {
            let target = at.saturating_add(size).min(n);
            at = match memchr::memchr(b'\n', &bytes[target.saturating_sub(1)..]) {
                Some(p) => (target + p).min(n),
                None => n,
            };
            bounds.push(at);
        }
        // Each chunk's lines (its rows at most): its `\n`s, and the last line of a text
        // without a final `\n`.
        let counts: Vec<usize> = bounds
            .par_windows(2)
            .map(|w| {
                let c = &bytes[w[0]..w[1]];
                memchr::memchr_iter(b'\n', c).count() + usize::from(c.last() != Some(&b'\n'))
            })
            .collect();
        let total = counts.iter().sum::<usize>();
        let mut out = Table {
            header: self.header.clone(),
            lines: vec![0; total],
            values: vec![0.0; total.checked_mul(numbers).ok_or_else(|| self.too_large())?],
            texts: Vec::new(),
        };
        // Every chunk's slices of `lines` and `values`, in file order.
        let mut slots = Vec::with_capacity(counts.len());
        {
            let (mut lines, mut values) = (&mut out.lines[..], &mut out.values[..]);
            let mut base = 1usize; // the header is line 1
            for (w, &c) in bounds.windows(2).zip(&counts) {
                let (l, rest_l) = lines.split_at_mut(c);
                let (v, rest_v) = values.split_at_mut(c * numbers);
                slots.push(Slot {
                    range: (w[0], w[1]),
                    base,
                    lines: l,
                    values: v,
                });
                (lines, values) = (rest_l, rest_v);
                base += c;
            }
        }
        // Rows written so far (a chunk with blank lines writes fewer than its lines).
        let mut rows = 0usize;
        // Where each chunk's rows went and how many, to close the gaps of blank lines.
        let mut placed: Vec<(usize, usize)> = Vec::with_capacity(counts.len());
        // A blank line (absolute) that only blank lines have followed so far.
        let mut blank: Option<usize> = None;
        let mut at_line = 0usize;
        for wave in slots.chunks_mut(WAVE * threads) {
            let parts: Vec<Result<Part, DatasetError>> = wave
                .par_iter_mut()
                .map(|slot| {
                    let mut r = Rows {
                        file: self,
                        roles,
                        row: vec![0.0; numbers],
                        texts: vec![(0, 0); texts],
                        slot,
                        out: Part::default(),
                    };
                    let (s, e) = r.slot.range;
                    r.run(s, e).map(|()| r.out)
                })
                .collect();
            for (part, slot) in parts.into_iter().zip(wave.iter()) {
                if let Some(b) = blank
                    && part.as_ref().map_or(true, |p| p.rows > 0)
                {
                    return Err(self.blank_line(roles.len(), b));
                }
                let part = part.map_err(|e| shifted(e, slot.base))?;
                if blank.is_none() {
                    blank = part.blank.map(|b| b + slot.base);
                }
                placed.push((at_line, part.rows));
                at_line += slot.lines.len();
                rows += part.rows;
                out.texts.extend(part.texts);
            }
            progress((wave.last().map_or(n, |w| w.range.1) - start) as u64);
        }
        drop(slots);
        // Close the gaps that blank lines left (only trailing blank lines can, the others
        // are errors), then cut the vectors to the rows read.
        let mut to = 0usize;
        for (from, len) in placed {
            if from != to {
                out.lines.copy_within(from..from + len, to);
                out.values
                    .copy_within(from * numbers..(from + len) * numbers, to * numbers);
            }
            to += len;
        }
        out.lines.truncate(rows);
        out.values.truncate(rows * numbers);
        progress((n - start) as u64);
        if out.lines.is_empty() {
            return Err(DatasetError::Invalid {
                context: self.path.display().to_string(),
                message: "no data rows after the header".into(),
            });
        }
        Ok(out)
    }

    /// The error of a table whose cells do not fit in memory's address space.
    fn too_large(&self) -> DatasetError {
        DatasetError::Invalid {
            context: self.path.display().to_string(),
            message: "too many cells for this machine's address space".into(),
        }
    }

    /// The error of a blank line `line` followed by a non-blank one.
    fn blank_line(&self, width: usize, line: usize) -> DatasetError {
        parse_err(
            self.path,
            line,
            1,
            format!("empty line; expected {width} comma-separated fields"),
        )
    }
}

/// Bytes per chunk of a parallel read (a few milliseconds of work each).
const CHUNK: usize = 4 << 20;

/// Chunks per thread in one wave of a parallel read.
const WAVE: usize = 4;

/// `e` with its line counted from the line after `base` instead of from the chunk's
/// start.
fn shifted(mut e: DatasetError, base: usize) -> DatasetError {
    if let DatasetError::Parse { line, .. } = &mut e {
        *line += base;
    }
    e
}

/// One chunk of a parallel read: its bytes, the number of its first line, and its part
/// of the table's line numbers and numeric cells (one entry or row per line).
struct Slot<'t> {
    range: (usize, usize),
    base: usize,
    lines: &'t mut [usize],
    values: &'t mut [f64],
}

/// What a chunk read besides what it wrote into its slot.
#[derive(Default)]
struct Part {
    /// Rows written into the slot (its lines, less blank ones).
    rows: usize,
    texts: Vec<String>,
    /// The first blank line that only blank lines follow, to the chunk's end (counted
    /// from the chunk's first line, 1).
    blank: Option<usize>,
}

/// The state of one chunk's read: the row being read and the chunk's rows so far.
struct Rows<'f, 'a, 's, 't> {
    file: &'f TableFile<'a>,
    roles: &'f [Role],
    /// The numeric cells of the current row.
    row: Vec<f64>,
    /// The text cells of the current row, as byte ranges of the file's text.
    texts: Vec<(usize, usize)>,
    slot: &'s mut Slot<'t>,
    out: Part,
}

impl Rows<'_, '_, '_, '_> {
    /// Reads the lines of `[start, end)` (`end` just after a `\n`, or the end of the text).
    fn run(&mut self, start: usize, end: usize) -> Result<(), DatasetError> {
        let text = self.file.text;
        let bytes = text.as_bytes();
        let mut window = fast::Window::new();
        let mut pos = start;
        let mut line = 0usize;
        // A blank line is an error unless only blank lines follow it (the final newline).
        let mut blank: Option<usize> = None;
        while pos < end {
            line += 1;
            if blank.is_none()
                && let Some(next) =
                    window.row(bytes, pos, self.roles, &mut self.row, &mut self.texts)
            {
                self.push(line)?;
                pos = next;
                continue;
            }
            let stop = memchr::memchr(b'\n', &bytes[pos..end]).map_or(end, |p| pos + p);
            let raw = &text[pos..stop];
            let content = raw.strip_suffix('\r').unwrap_or(raw);
            if content.trim().is_empty() {
                blank.get_or_insert(line);
            } else if let Some(b) = blank {
                return Err(self.file.blank_line(self.roles.len(), b));
            } else {
                self.general_row(content, pos, line)?;
                self.push(line)?;
            }
            pos = stop + 1;
        }
        self.out.blank = blank;
        Ok(())
    }

    /// Writes the current row (the chunk's line `line`) into the slot.
    #[inline(always)]
    fn push(&mut self, line: usize) -> Result<(), DatasetError> {
        let r = self.out.rows;
        let width = self.row.len();
        let (Some(l), Some(v)) = (
            self.slot.lines.get_mut(r),
            self.slot.values.get_mut(r * width..(r + 1) * width),
        ) else {
            // The lines were counted before: a row more than lines cannot happen.
            return Err(DatasetError::Invalid {
                context: self.file.path.display().to_string(),
                message: format!("internal: more rows than lines in a chunk at line {line}"),
            });
        };
        *l = self.slot.base + line;
        v.copy_from_slice(&self.row);
        let text = self.file.text;
        self.out.texts.extend(
            self.texts
                .iter()
                .map(|&(s, e)| text[s..e].trim().to_string()),
        );
        self.out.rows += 1;
        Ok(())
    }

    /// The general path: the non-blank line `l` (starting at byte `at` of the text, its
    /// ending removed) field by field, into the current row.
    #[cold]
    #[inline(never)]
    fn general_row(&mut self, l: &str, at: usize, ln: usize) -> Result<(), DatasetError> {
        let path = self.file.path;
        let width = self.roles.len();
        let bytes = l.as_bytes();
        let mut col = 0;
        let mut start = 0;
        loop {
            // `,` is ASCII, so byte positions of commas are char boundaries.
            let end = memchr::memchr(b',', &bytes[start..]).map_or(bytes.len(), |p| start + p);
            if col == width {
                let n = l.split(',').count();
                return Err(parse_err(
                    path,
                    ln,
                    width + 1,
                    format!("{n} fields, the header has {width}"),
                ));
            }
            match self.roles[col] {
                Role::Number(k) => {
                    let raw = l[start..end].trim();
                    match fast_float2::parse::<f64, _>(raw) {
                        Ok(v) if v.is_finite() => self.row[k] = v,
                        _ => {
                            let name = &self.file.header[col];
                            let msg = if raw.is_empty() {
                                format!("`{name}`: empty cell; expected a finite number")
                            } else {
                                format!(
                                    "`{name}`: expected a finite number, found {}",
                                    shown_cell(raw)
                                )
                            };
                            return Err(parse_err(path, ln, col + 1, msg));
                        }
                    }
                }
                Role::Text(k) => self.texts[k] = (at + start, at + end),
                Role::Skip => {}
            }
            col += 1;
            if end == bytes.len() {
                break;
            }
            start = end + 1;
        }
        if col != width {
            return Err(parse_err(
                path,
                ln,
                col + 1,
                format!("{col} fields, the header has {width}"),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests;
