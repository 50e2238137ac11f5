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
        let mut r = Rows {
            file: self,
            roles: &roles,
            values: vec![0.0; numeric.len()],
            texts: vec![(0, 0); text.len()],
            out: Table {
                header: self.header.clone(),
                ..Table::default()
            },
        };
        r.run(progress)?;
        if r.out.lines.is_empty() {
            return Err(DatasetError::Invalid {
                context: self.path.display().to_string(),
                message: "no data rows after the header".into(),
            });
        }
        Ok(r.out)
    }
}

/// The state of one read: the row being read and the table so far.
struct Rows<'f, 'a> {
    file: &'f TableFile<'a>,
    roles: &'f [Role],
    /// The numeric cells of the current row.
    values: Vec<f64>,
    /// The text cells of the current row, as byte ranges of the file's text.
    texts: Vec<(usize, usize)>,
    out: Table,
}

impl Rows<'_, '_> {
    fn run(&mut self, progress: &mut dyn FnMut(u64)) -> Result<(), DatasetError> {
        let text = self.file.text;
        let bytes = text.as_bytes();
        let start = self.file.body_start;
        let n = bytes.len();
        // Room for the rows, guessed from the first line's length (at most 2× too much
        // for realistic tables; the vectors grow if the guess is short).
        let first = memchr::memchr(b'\n', &bytes[start..]).map_or(n - start, |p| p + 1);
        let guess = (n - start) / first.max(1) + 16;
        self.out.lines.reserve(guess);
        self.out
            .values
            .reserve(guess.saturating_mul(self.values.len()));
        let mut window = fast::Window::new();
        let mut pos = start;
        let mut line = 1usize;
        // A blank line is an error unless only blank lines follow it (the final newline).
        let mut blank: Option<usize> = None;
        while pos < n {
            line += 1;
            if line.is_multiple_of(65536) {
                progress((pos - start) as u64);
            }
            if blank.is_none()
                && let Some(next) =
                    window.row(bytes, pos, self.roles, &mut self.values, &mut self.texts)
            {
                self.push(line);
                pos = next;
                continue;
            }
            let end = memchr::memchr(b'\n', &bytes[pos..]).map_or(n, |p| pos + p);
            let raw = &text[pos..end];
            let content = raw.strip_suffix('\r').unwrap_or(raw);
            if content.trim().is_empty() {
                blank.get_or_insert(line);
            } else if let Some(b) = blank {
                let width = self.roles.len();
                return Err(parse_err(
                    self.file.path,
                    b,
                    1,
                    format!("empty line; expected {width} comma-separated fields"),
                ));
            } else {
                self.general_row(content, pos, line)?;
                self.push(line);
            }
            pos = end + 1;
        }
        progress((n - start) as u64);
        Ok(())
    }

    /// Appends the current row.
    #[inline(always)]
    fn push(&mut self, line: usize) {
        self.out.values.extend_from_slice(&self.values);
        let text = self.file.text;
        self.out.texts.extend(
            self.texts
                .iter()
                .map(|&(s, e)| text[s..e].trim().to_string()),
        );
        self.out.lines.push(line);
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
                Role::Number(slot) => {
                    let raw = l[start..end].trim();
                    match fast_float2::parse::<f64, _>(raw) {
                        Ok(v) if v.is_finite() => self.values[slot] = v,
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
                Role::Text(slot) => self.texts[slot] = (at + start, at + end),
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
