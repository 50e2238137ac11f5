//! Strict line and field handling shared by the small CSV files (`manifest.csv`,
//! `truth.csv`, `answers.csv`) and the error paths of the stroke parser.
//!
//! The rules: UTF-8, an optional UTF-8 byte-order mark, lines ended by `\n` or `\r\n`
//! (the last line may lack its ending), no empty lines, fields separated by `,`, no
//! quoting (a field may not hold a comma, a quote or a line break). Lines are split by
//! the table reader's record decoder ([`split_lines`]).

use super::DatasetError;
use super::table::lines::split_lines;
use std::path::Path;

/// The UTF-8 byte-order mark.
pub(crate) const BOM: &[u8] = b"\xEF\xBB\xBF";

/// `bytes` without a leading UTF-8 byte-order mark.
pub(crate) fn strip_bom(bytes: &[u8]) -> &[u8] {
    bytes.strip_prefix(BOM).unwrap_or(bytes)
}

/// Shortens `s` for an error message and shows it between backticks.
pub(crate) fn shown(s: &[u8]) -> String {
    const MAX: usize = 40;
    let text = String::from_utf8_lossy(s);
    let mut out: String = text.chars().take(MAX).collect();
    if text.chars().count() > MAX {
        out.push('…');
    }
    format!("`{}`", out.escape_debug())
}

/// A [`DatasetError::Parse`].
pub(crate) fn parse_err(
    path: &Path,
    line: usize,
    column: usize,
    message: impl Into<String>,
) -> DatasetError {
    DatasetError::Parse {
        path: path.to_path_buf(),
        line,
        column,
        message: message.into(),
    }
}

/// One line of a small CSV file, split into fields.
pub(crate) struct Record<'a> {
    /// 1-based line number.
    pub line: usize,
    /// The fields, in order.
    pub fields: Vec<&'a str>,
}

/// A record, or the error of its line (with the line number, for sorting).
pub(crate) type RecordResult<'a> = Result<Record<'a>, (usize, DatasetError)>;

/// Splits a whole small CSV file into records after checking its header.
///
/// The header must be exactly `header`. Each record is checked for its ending
/// (`\n` / `\r\n` / end of file), emptiness and quotes; the number of fields is *not*
/// checked here (the caller decides whether a short row is fatal or skippable), but a
/// row whose field count differs is returned as an `Err` per line so that the caller can
/// attribute it.
pub(crate) fn records<'a>(
    bytes: &'a [u8],
    path: &Path,
    header: &str,
) -> Result<Vec<RecordResult<'a>>, DatasetError> {
    let body = strip_bom(bytes);
    let text = std::str::from_utf8(body).map_err(|e| {
        let off = e.valid_up_to();
        let line = 1 + memchr::memchr_iter(b'\n', &body[..off]).count();
        let line_start = memchr::memrchr(b'\n', &body[..off]).map_or(0, |p| p + 1);
        let column = 1 + memchr::memchr_iter(b',', &body[line_start..off]).count();
        parse_err(
            path,
            line,
            column,
            "invalid UTF-8: the file must be UTF-8 text",
        )
    })?;
    if text.is_empty() {
        return Err(parse_err(
            path,
            1,
            1,
            format!("empty file; expected the header `{header}`"),
        ));
    }
    let n_fields = header.split(',').count();
    let mut out = Vec::new();
    let mut lines = 0usize;
    for (line, content) in split_lines(text) {
        lines = line;
        if let Some(p) = content.find('\r') {
            let column = 1 + content[..p].matches(',').count();
            let e = parse_err(
                path,
                line,
                column,
                "carriage return not followed by a line feed (lines end with \\n or \\r\\n)",
            );
            if line == 1 {
                return Err(e);
            }
            out.push(Err((line, e)));
            continue;
        }
        if line == 1 {
            check_header(content, header, path)?;
            continue;
        }
        if content.is_empty() {
            out.push(Err((
                line,
                parse_err(
                    path,
                    line,
                    1,
                    format!("empty line; expected {n_fields} comma-separated fields"),
                ),
            )));
            continue;
        }
        if let Some(p) = content.find('"') {
            let column = 1 + content[..p].matches(',').count();
            out.push(Err((
                line,
                parse_err(
                    path,
                    line,
                    column,
                    "quote character: quoting is not supported (fields may not hold commas, \
                     quotes or line breaks)",
                ),
            )));
            continue;
        }
        out.push(Ok(Record {
            line,
            fields: content.split(',').collect(),
        }));
    }
    if lines == 0 {
        return Err(parse_err(
            path,
            1,
            1,
            format!("empty file; expected the header `{header}`"),
        ));
    }
    Ok(out)
}

/// Checks that `found` is exactly `expected`, naming the first differing column.
pub(crate) fn check_header(found: &str, expected: &str, path: &Path) -> Result<(), DatasetError> {
    if found == expected {
        return Ok(());
    }
    let f: Vec<&str> = found.split(',').collect();
    let e: Vec<&str> = expected.split(',').collect();
    let k = f
        .iter()
        .zip(&e)
        .position(|(a, b)| a != b)
        .unwrap_or(f.len().min(e.len()));
    let detail = match (f.get(k), e.get(k)) {
        (Some(a), Some(b)) if a.trim() == *b => {
            format!("column {} is `{a}` (stray spaces), expected `{b}`", k + 1)
        }
        (Some(a), Some(b)) if a.eq_ignore_ascii_case(b) => {
            format!(
                "column {} is `{a}`, expected `{b}` (names are case-sensitive)",
                k + 1
            )
        }
        (Some(a), Some(b)) => format!("column {} is `{a}`, expected `{b}`", k + 1),
        (None, Some(b)) => format!("column {} `{b}` is missing", k + 1),
        (Some(a), None) => format!("extra column {} `{a}`", k + 1),
        (None, None) => "header differs".to_string(),
    };
    Err(parse_err(
        path,
        1,
        k + 1,
        format!("bad header: {detail}; the header must be exactly `{expected}`"),
    ))
}

/// Checks that a record has exactly `names.len()` fields.
pub(crate) fn check_field_count(
    rec: &Record<'_>,
    names: &[&str],
    path: &Path,
) -> Result<(), DatasetError> {
    let n = rec.fields.len();
    if n == names.len() {
        return Ok(());
    }
    let (column, what) = if n < names.len() {
        (
            n + 1,
            format!(
                "{n} fields, expected {} (`{}` is missing)",
                names.len(),
                names[n]
            ),
        )
    } else {
        (
            names.len() + 1,
            format!(
                "{n} fields, expected {} (`{}`); a field may not hold a comma",
                names.len(),
                names.join(",")
            ),
        )
    };
    Err(parse_err(path, rec.line, column, what))
}

/// Checks an identifier-like field: not empty, no leading or trailing white space.
pub(crate) fn check_name<'a>(
    value: &'a str,
    name: &str,
    rec_line: usize,
    column: usize,
    path: &Path,
    allow_empty: bool,
) -> Result<&'a str, DatasetError> {
    if value.is_empty() && !allow_empty {
        return Err(parse_err(
            path,
            rec_line,
            column,
            format!("`{name}` is empty"),
        ));
    }
    if value.trim() != value {
        return Err(parse_err(
            path,
            rec_line,
            column,
            format!(
                "`{name}` {} has leading or trailing white space",
                shown(value.as_bytes())
            ),
        ));
    }
    Ok(value)
}

/// Parses a finite number field (the whole field must be the number).
pub(crate) fn parse_number(
    value: &str,
    name: &str,
    line: usize,
    column: usize,
    path: &Path,
) -> Result<f64, DatasetError> {
    if value.is_empty() {
        return Err(parse_err(
            path,
            line,
            column,
            format!("`{name}` is empty, expected a number"),
        ));
    }
    match fast_float2::parse::<f64, _>(value) {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err(parse_err(
            path,
            line,
            column,
            format!(
                "`{name}` is {}, expected a finite number",
                shown(value.as_bytes())
            ),
        )),
        Err(_) => Err(parse_err(
            path,
            line,
            column,
            format!("`{name}` is {}, expected a number", shown(value.as_bytes())),
        )),
    }
}
