//! The stroke CSV reader: the hot path of reading a dataset.
//!
//! One pass over the bytes, four numbers per row, straight into the caller's [`Stroke`]
//! buffers (which keep their capacity from one stroke to the next, so the steady state
//! does not allocate). Two paths:
//!
//! - the fast path, for rows of four plain decimals within 64 bytes (every row doorwatch
//!   or an EDCU export writes): vector compares classify the row's bytes into bit masks,
//!   bit operations find and check its fields, and `decimal` converts them exactly, with
//!   no field waiting on the length of the one before;
//! - the general path, for everything else (exponents, long numbers, the last rows of a
//!   file, errors): `fast-float2` field by field, as a reader of any decimal form.
//!
//! Both give the correctly rounded double of every field — the same bits. The checks of
//! the format (four columns, finite values, strictly increasing time, line endings) are
//! made on the way at a cost of a few comparisons per row; when one fails, a cold path
//! works out the exact line, column and offending text.

use super::table::blocks::{Field, classify};
use super::text::{BOM, check_header, parse_err, shown};
use super::{DatasetError, Operation, STROKE_HEADER, Stroke, io_err};
use std::io::Read;
use std::path::Path;

/// Names of the stroke columns, in order.
pub const STROKE_COLUMNS: [&str; 4] = ["time_s", "current_a", "voltage_v", "angle_rad"];

/// Reads the whole file at `path` into `buf` (cleared first; its capacity is reused).
pub fn read_file_into(path: &Path, buf: &mut Vec<u8>) -> Result<(), DatasetError> {
    buf.clear();
    let mut f = std::fs::File::open(path).map_err(io_err(path))?;
    if let Ok(m) = f.metadata() {
        let want = usize::try_from(m.len()).unwrap_or(0);
        buf.reserve(want.saturating_add(1));
    }
    f.read_to_end(buf).map_err(io_err(path))?;
    Ok(())
}

/// Reads the stroke CSV at `path` into `out`, using `buf` as the byte buffer; see
/// [`parse_stroke_csv`].
pub fn read_stroke_csv(
    path: &Path,
    buf: &mut Vec<u8>,
    out: &mut Stroke,
) -> Result<(), DatasetError> {
    read_file_into(path, buf)?;
    parse_stroke_csv(buf, path, out)
}

/// What went wrong on the fast path, resolved into a message by [`row_error`].
#[derive(Clone, Copy)]
enum Fault {
    /// Field `col` (0-based) starting at this offset is not a number or is followed by
    /// the wrong byte.
    Field { col: usize, start: usize },
    /// Field `col` parsed as a non-finite number.
    NotFinite { col: usize, start: usize },
    /// Time does not increase.
    Time { start: usize, prev: f64, t: f64 },
}

/// Parses a stroke CSV (header exactly [`STROKE_HEADER`], then rows of four numbers)
/// into `out`, replacing its contents. `path` only names the file in errors.
///
/// Rules: UTF-8 byte-order mark allowed; lines end with `\n` or `\r\n`, the last one may
/// lack its ending; no empty lines; every value a finite decimal number (`1`, `-0.5`,
/// `2.5e-3`; no spaces, no quotes, no `nan`/`inf`); `time_s` strictly increasing; at least
/// [`Operation::MIN_SAMPLES`] rows. Errors name the line (1-based, header = line 1) and
/// the column (1-based field number).
pub fn parse_stroke_csv(bytes: &[u8], path: &Path, out: &mut Stroke) -> Result<(), DatasetError> {
    out.time_s.clear();
    out.current_a.clear();
    out.voltage_v.clear();
    out.angle_rad.clear();
    let b = bytes.strip_prefix(BOM).unwrap_or(bytes);
    let (header, body_start) = match memchr::memchr(b'\n', b) {
        Some(p) => (&b[..p], p + 1),
        None => (b, b.len()),
    };
    let header = header.strip_suffix(b"\r").unwrap_or(header);
    if header != STROKE_HEADER.as_bytes() {
        return Err(header_error(header, path));
    }
    let body = &b[body_start..];
    // A row of realistic data is 40–80 bytes; reserving for 32-byte rows never reallocates
    // on such data and wastes at most a factor 2 of capacity, which is kept for reuse.
    let want = body.len() / 32 + 1;
    for col in [
        &mut out.time_s,
        &mut out.current_a,
        &mut out.voltage_v,
        &mut out.angle_rad,
    ] {
        col.reserve(want);
    }
    let mut pos = 0usize;
    let mut line = 1usize;
    let mut prev = f64::NEG_INFINITY;
    let n = body.len();
    while pos < n {
        line += 1;
        let (vals, next) = match fast_row(b, body_start, pos) {
            Some(x) => x,
            // Any other number form, a row longer than 64 bytes, the last rows of the
            // file, and every error.
            None => general_row(body, pos, line, path)?,
        };
        let [t, i, v, a] = vals;
        if t <= prev {
            let start = pos;
            return Err(row_error(body, line, Fault::Time { start, prev, t }, path));
        }
        prev = t;
        out.time_s.push(t);
        out.current_a.push(i);
        out.voltage_v.push(v);
        out.angle_rad.push(a);
        pos = next;
    }
    let rows = out.time_s.len();
    if rows < Operation::MIN_SAMPLES {
        return Err(DatasetError::Invalid {
            context: path.display().to_string(),
            message: format!(
                "{rows} samples, at least {} needed for a stroke",
                Operation::MIN_SAMPLES
            ),
        });
    }
    Ok(())
}

/// The general path for the row at body offset `pos`: `fast-float2` field by field, any
/// decimal form; returns the values and the offset of the next row, or the error with its
/// line and column.
fn general_row(
    body: &[u8],
    mut pos: usize,
    line: usize,
    path: &Path,
) -> Result<([f64; 4], usize), DatasetError> {
    let n = body.len();
    let mut vals = [0.0f64; 4];
    for (col, slot) in vals.iter_mut().enumerate() {
        let start = pos;
        let (v, used) = match fast_float2::parse_partial::<f64, _>(&body[pos..]) {
            Ok(x) => x,
            Err(_) => return Err(row_error(body, line, Fault::Field { col, start }, path)),
        };
        pos += used;
        if !v.is_finite() {
            return Err(row_error(body, line, Fault::NotFinite { col, start }, path));
        }
        *slot = v;
        let ok = if col < 3 {
            let ok = pos < n && body[pos] == b',';
            pos += 1;
            ok
        } else if pos == n {
            true
        } else if body[pos] == b'\n' {
            pos += 1;
            true
        } else if body[pos] == b'\r' && pos + 1 < n && body[pos + 1] == b'\n' {
            pos += 2;
            true
        } else {
            false
        };
        if !ok {
            return Err(row_error(body, line, Fault::Field { col, start }, path));
        }
    }
    Ok((vals, pos))
}

/// The fast path for the row at body offset `pos` (`b[body_start..]` is the body).
///
/// One pass of vector compares over the 64 bytes from the row's start ([`classify`])
/// gives bit masks of its commas and newlines, points, minus signs and of the bytes that
/// may appear at all; bit operations on those masks find the four fields, check that each
/// is a plain decimal `-?d{1,8}(.d{1,16})?` of at most 19 digits, and locate its point,
/// and [`Field::value`] converts it exactly. No field waits on
/// the length of the one before, so the processor overlaps them. Returns the values and
/// the offset of the next row, or `None` when the row is anything else (another number
/// form, longer than 64 bytes, among the last 64 bytes of the file, or wrong) — then the
/// general path reads it or says what is wrong with it.
#[inline(always)]
fn fast_row(b: &[u8], body_start: usize, pos: usize) -> Option<([f64; 4], usize)> {
    let p = body_start + pos;
    // The window: the row's 64 bytes and the 16 before them (the header is longer), which
    // the mantissa loads may touch (masked out).
    let win: &[u8; 80] = b.get(p.checked_sub(16)?..p + 64)?.try_into().ok()?;
    let row: &[u8; 64] = win[16..].try_into().ok()?;
    let m = classify(row);
    let c0 = m.seps.trailing_zeros() as usize;
    let r = m.seps & m.seps.wrapping_sub(1);
    let c1 = r.trailing_zeros() as usize;
    let r = r & r.wrapping_sub(1);
    let c2 = r.trailing_zeros() as usize;
    let r = r & r.wrapping_sub(1);
    if r == 0 {
        return None; // fewer than four separators in the window
    }
    let c3 = r.trailing_zeros() as usize;
    // Three commas, then the newline: the only newline at or before c3 is c3.
    let upto = (1u64 << c3) | ((1u64 << c3) - 1);
    if m.newlines & upto != 1 << c3 {
        return None;
    }
    let e3 = c3 - usize::from(row[(c3 - 1) & 63] == b'\r');
    let span = (1u64 << e3) - 1;
    // Only digits, separators, points and minus signs, and minus signs only where a field
    // starts.
    let starts = 1 | (2 << c0) | (2 << c1) | (2 << c2);
    if (span & !m.allowed) | (span & m.minus & !starts) != 0 {
        return None;
    }
    let f = [
        Field::new(&m, 0, c0),
        Field::new(&m, c0 + 1, c1),
        Field::new(&m, c1 + 1, c2),
        Field::new(&m, c2 + 1, e3),
    ];
    if !(f[0].ok & f[1].ok & f[2].ok & f[3].ok) {
        return None;
    }
    // The eight bytes ending at row offset `at` (window offset `at + 16`).
    let word = |at: usize| {
        let i = at.wrapping_add(8).min(72);
        u64::from_le_bytes(win[i..i + 8].try_into().unwrap_or([0; 8]))
    };
    let vals = [
        f[0].value(word, false)?,
        f[1].value(word, false)?,
        f[2].value(word, false)?,
        f[3].value(word, true)?,
    ];
    Some((vals, pos + c3 + 1))
}

#[cold]
fn header_error(header: &[u8], path: &Path) -> DatasetError {
    if header.is_empty() {
        return parse_err(
            path,
            1,
            1,
            format!("empty first line; expected the header `{STROKE_HEADER}`"),
        );
    }
    match std::str::from_utf8(header) {
        Ok(h) => match check_header(h, STROKE_HEADER, path) {
            Err(e) => e,
            Ok(()) => parse_err(path, 1, 1, "bad header"),
        },
        Err(_) => parse_err(
            path,
            1,
            1,
            format!("the header is not UTF-8 text; expected `{STROKE_HEADER}`"),
        ),
    }
}

/// The slow path: works out what is wrong at `fault` on `line` and says so.
#[cold]
#[inline(never)]
fn row_error(body: &[u8], line: usize, fault: Fault, path: &Path) -> DatasetError {
    let is_end = |c: u8| c == b',' || c == b'\n' || c == b'\r';
    let field_end = |start: usize| {
        body[start..]
            .iter()
            .position(|&c| is_end(c))
            .map_or(body.len(), |p| start + p)
    };
    match fault {
        Fault::Time { start, prev, t } => {
            let text = &body[start..field_end(start)];
            let rel = if t == prev { "equals" } else { "is before" };
            parse_err(
                path,
                line,
                1,
                format!(
                    "`time_s` {} {rel} the previous row's {prev}: time must increase strictly",
                    shown(text)
                ),
            )
        }
        Fault::NotFinite { col, start } => {
            let text = &body[start..field_end(start)];
            parse_err(
                path,
                line,
                col + 1,
                format!(
                    "`{}` is {}, expected a finite number",
                    STROKE_COLUMNS[col],
                    shown(text)
                ),
            )
        }
        Fault::Field { col, start } => {
            let name = STROKE_COLUMNS[col];
            let end = field_end(start);
            let text = &body[start..end];
            let line_start = body[..start]
                .iter()
                .rposition(|&c| c == b'\n')
                .map_or(0, |p| p + 1);
            let line_end = memchr::memchr(b'\n', &body[start..]).map_or(body.len(), |p| start + p);
            let whole = &body[line_start..line_end];
            let whole = whole.strip_suffix(b"\r").unwrap_or(whole);
            if col == 0 && whole.is_empty() {
                return parse_err(
                    path,
                    line,
                    1,
                    "empty line; expected 4 comma-separated numbers \
                     `time_s,current_a,voltage_v,angle_rad`",
                );
            }
            // A field that is a number in full but followed by the wrong separator is a
            // column-count problem; anything else is a bad number.
            let whole_number = !text.is_empty()
                && fast_float2::parse::<f64, _>(text).is_ok_and(|v: f64| v.is_finite());
            if whole_number {
                let fields = 1 + whole.iter().filter(|&&c| c == b',').count();
                let after = body.get(end).copied();
                if after == Some(b'\r') && body.get(end + 1) != Some(&b'\n') {
                    return parse_err(
                        path,
                        line,
                        col + 1,
                        "carriage return not followed by a line feed \
                         (lines end with \\n or \\r\\n)",
                    );
                }
                let hint = if fields > 4 && whole.contains(&b';') {
                    ""
                } else if fields > 4 {
                    "; a decimal comma? use `.` for decimals"
                } else {
                    ""
                };
                let column = if fields < 4 { fields + 1 } else { 5 };
                return parse_err(
                    path,
                    line,
                    column,
                    format!(
                        "{fields} fields, expected 4 (`time_s,current_a,voltage_v,angle_rad`){hint}"
                    ),
                );
            }
            let what = if text.is_empty() {
                format!("`{name}` is empty, expected a number")
            } else if text.first().is_some_and(|c| c.is_ascii_whitespace())
                || text.last().is_some_and(|c| c.is_ascii_whitespace())
            {
                format!(
                    "`{name}` is {}, expected a number (no spaces around values)",
                    shown(text)
                )
            } else if text.contains(&b'"') {
                format!(
                    "`{name}` is {}, expected a number (values are not quoted)",
                    shown(text)
                )
            } else if text.contains(&b';') {
                format!(
                    "`{name}` is {}, expected a number (the separator is `,`, not `;`)",
                    shown(text)
                )
            } else {
                format!("`{name}` is {}, expected a number", shown(text))
            };
            parse_err(path, line, col + 1, what)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::decimal::tests::Mix;

    fn rows(n: usize) -> String {
        let mut s = String::from("time_s,current_a,voltage_v,angle_rad\n");
        for k in 0..n {
            s.push_str(&format!(
                "{},{},{},{}\n",
                k as f64 * 0.001,
                1.5,
                24.0,
                k as f64 * 0.01
            ));
        }
        s
    }

    fn err(text: &str) -> (usize, usize, String) {
        let mut s = Stroke::default();
        match parse_stroke_csv(text.as_bytes(), Path::new("s.csv"), &mut s) {
            Err(DatasetError::Parse {
                line,
                column,
                message,
                ..
            }) => (line, column, message),
            other => panic!("expected a parse error, got {other:?}"),
        }
    }

    #[test]
    fn parses_valid_rows() {
        let mut s = Stroke::default();
        parse_stroke_csv(rows(60).as_bytes(), Path::new("s.csv"), &mut s).unwrap();
        assert_eq!(s.len(), 60);
        assert_eq!(s.time_s[59], 59.0 * 0.001);
        assert_eq!(s.angle_rad[3], 3.0 * 0.01);
    }

    #[test]
    fn crlf_bom_and_missing_final_newline() {
        let text = rows(60).replace('\n', "\r\n");
        let text = format!("\u{feff}{}", text.trim_end());
        let mut s = Stroke::default();
        parse_stroke_csv(text.as_bytes(), Path::new("s.csv"), &mut s).unwrap();
        assert_eq!(s.len(), 60);
    }

    #[test]
    fn bad_values_name_line_and_column() {
        let text = rows(60).replacen("1.5,24", "1.5,abc", 1);
        let (l, c, m) = err(&text);
        assert_eq!((l, c), (2, 3), "{m}");
        assert!(m.contains("voltage_v") && m.contains("abc"), "{m}");
        let text = rows(60).replacen("1.5,24,0.03", "1.5,inf,0.03", 1);
        let (l, c, m) = err(&text);
        assert_eq!((l, c), (5, 3), "{m}");
        assert!(m.contains("finite"), "{m}");
        let text = rows(60).replacen("1.5,24,0.02\n", "1.5,24\n", 1);
        let (l, c, m) = err(&text);
        assert_eq!((l, c), (4, 4), "{m}");
        assert!(m.contains("3 fields"), "{m}");
        let text = rows(60).replacen("1.5,24,0.02\n", "1.5,24,0.02,9\n", 1);
        let (l, c, m) = err(&text);
        assert_eq!((l, c), (4, 5), "{m}");
        assert!(m.contains("5 fields"), "{m}");
    }

    #[test]
    fn time_must_increase() {
        let text = rows(60).replacen("0.003,", "0.001,", 1);
        let (l, c, m) = err(&text);
        assert_eq!((l, c), (5, 1), "{m}");
        assert!(
            m.contains("`0.001` is before") || m.contains("equals"),
            "{m}"
        );
    }

    #[test]
    fn empty_line_and_header() {
        let text = rows(60).replacen("\n", "\n\n", 2);
        let (l, _, m) = err(&text);
        assert_eq!(l, 2, "{m}");
        assert!(m.contains("empty line"), "{m}");
        let text = rows(60).replacen("voltage_v", "Voltage_V", 1);
        let (l, c, m) = err(&text);
        assert_eq!((l, c), (1, 3), "{m}");
        assert!(m.contains("case-sensitive"), "{m}");
    }

    #[test]
    fn too_few_samples() {
        let mut s = Stroke::default();
        let e = parse_stroke_csv(rows(10).as_bytes(), Path::new("s.csv"), &mut s).unwrap_err();
        assert!(e.to_string().contains("10 samples"), "{e}");
    }

    /// A field as a stroke file may hold it: mostly plain decimals of the files' ranges,
    /// sometimes another valid form, sometimes something wrong.
    fn token(g: &mut Mix) -> String {
        token_of(g).0
    }

    /// [`token`] and whether it is of the fast path's form by construction.
    fn token_of(g: &mut Mix) -> (String, bool) {
        const ODD: [&str; 24] = [
            "0",
            "-0",
            "-0.0",
            "1e-3",
            "2.5E2",
            ".5",
            "5.",
            "+1",
            "-.5",
            "inf",
            "nan",
            "",
            " 1",
            "1 ",
            "1.5x",
            "--1",
            "1.2.3",
            "0x1",
            "\"1\"",
            "1;2",
            "-",
            "12345678901234567890",
            "0.12345678901234567",
            "-123456789.5",
        ];
        let kind = g.next() % 10;
        let t = match kind {
            0 => ODD[(g.next() % ODD.len() as u64) as usize].to_string(),
            1 => format!("{}", (g.unit() - 0.5) * 1e9),
            2 => format!("{}", g.unit() * 1e-6),
            3 => format!("{}", f64::from_bits(g.next())),
            4 | 5 => format!("{}", (g.unit() - 0.5) * 400.0),
            6 => format!("{}", ((g.unit() - 0.5) * 4096.0).round() / 1024.0),
            _ => format!("{}", (g.next() % 5000) as f64 * 0.001),
        };
        let (int, frac) = t
            .trim_start_matches('-')
            .split_once('.')
            .unwrap_or((&t, ""));
        let plain = kind >= 4 && int.len() <= 8 && frac.len() <= 16;
        (t, plain)
    }

    #[test]
    fn fast_path_agrees_with_the_general_reader() {
        let mut g = Mix(7);
        let (mut fast, mut total) = (0, 0);
        for _ in 0..200_000 {
            let fields = match g.next() % 20 {
                0 => 3,
                1 => 5,
                _ => 4,
            };
            let (toks, plain): (Vec<String>, Vec<bool>) =
                (0..fields).map(|_| token_of(&mut g)).unzip();
            let end = if g.next().is_multiple_of(4) {
                "\r\n"
            } else {
                "\n"
            };
            let row = format!("{}{end}", toks.join(","));
            let must = fields == 4 && plain.iter().all(|&p| p) && row.len() <= 64;
            let text = format!("{STROKE_HEADER}\n{row}{}", "0,0,0,0\n".repeat(10));
            let b = text.as_bytes();
            let body_start = STROKE_HEADER.len() + 1;
            total += 1;
            let Some((vals, next)) = fast_row(b, body_start, 0) else {
                // Rare values near a rounding boundary may decline; none of these forms.
                assert!(!must, "{row:?}");
                continue;
            };
            fast += 1;
            assert_eq!(next, row.len(), "{row:?}");
            assert_eq!(toks.len(), 4, "{row:?}");
            for (v, t) in vals.iter().zip(&toks) {
                let want: f64 = fast_float2::parse(t).unwrap_or_else(|_| panic!("{row:?}: {t:?}"));
                assert_eq!(v.to_bits(), want.to_bits(), "{row:?}: {t:?}");
                assert_eq!(want.to_bits(), t.parse::<f64>().unwrap().to_bits(), "{t:?}");
            }
        }
        assert!(fast > total / 10, "{fast} of {total}");
    }

    #[test]
    fn whole_files_of_mixed_forms_read_as_the_general_reader_does() {
        let mut g = Mix(8);
        for _ in 0..200 {
            let n = 60 + (g.next() % 400) as usize;
            let mut text = format!("{STROKE_HEADER}\n");
            let mut want = [vec![], vec![], vec![], vec![]];
            for k in 0..n {
                let mut toks = vec![format!("{}", k as f64 * 0.001 + 1.0)];
                while toks.len() < 4 {
                    // Any token the general reader takes whole: plain or not.
                    let t = token(&mut g);
                    let whole = fast_float2::parse_partial::<f64, _>(t.as_bytes())
                        .is_ok_and(|(v, used)| used == t.len() && v.is_finite());
                    if whole {
                        toks.push(t);
                    }
                }
                for (col, t) in want.iter_mut().zip(&toks) {
                    col.push(fast_float2::parse::<f64, _>(t).unwrap());
                }
                text.push_str(&toks.join(","));
                text.push_str(if g.next().is_multiple_of(8) {
                    "\r\n"
                } else {
                    "\n"
                });
            }
            if g.next().is_multiple_of(2) {
                text.pop(); // the last line may lack its ending
                if text.ends_with('\r') {
                    text.pop();
                }
            }
            let mut s = Stroke::default();
            parse_stroke_csv(text.as_bytes(), Path::new("s.csv"), &mut s).unwrap();
            for (got, want) in [&s.time_s, &s.current_a, &s.voltage_v, &s.angle_rad]
                .iter()
                .zip(&want)
            {
                let got: Vec<u64> = got.iter().map(|v| v.to_bits()).collect();
                let want: Vec<u64> = want.iter().map(|v| v.to_bits()).collect();
                assert_eq!(got, want);
            }
        }
    }

    #[test]
    fn errors_on_the_fast_path_name_the_row() {
        // Rows that the fast path reads in full still get the time check, with the line.
        let text = rows(100).replacen("0.05,", "0.049,", 1);
        let (l, c, m) = err(&text);
        assert_eq!((l, c), (52, 1), "{m}");
    }
}
