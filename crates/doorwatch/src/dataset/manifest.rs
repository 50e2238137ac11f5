//! `manifest.csv`: parsing, checking and grouping its rows into operations.

use super::text::{
    Record, check_field_count, check_header, check_name, parse_err, parse_number, records, shown,
    strip_bom,
};
use super::{DatasetError, Direction, MANIFEST_HEADER, OnError, ReadOptions, Skipped, parse_time};
use jiff::Timestamp;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Names of the manifest columns, in order.
pub const MANIFEST_COLUMNS: [&str; 6] = [
    "operation_id",
    "door_id",
    "direction",
    "profile_s",
    "label",
    "file",
];

/// The optional columns a manifest may have after the six required ones, by name, in
/// any order (format version 2): `started_at` (RFC 3339, empty = unknown) and
/// `ambient_c` (°C, empty = unknown).
pub const MANIFEST_OPTIONAL_COLUMNS: [&str; 2] = ["started_at", "ambient_c"];

/// One operation of a dataset as listed by `manifest.csv`: its two rows, checked and
/// joined.
#[derive(Debug, Clone, PartialEq)]
pub struct OperationEntry {
    /// Operation identifier (unique in the dataset).
    pub operation_id: String,
    /// Door identifier.
    pub door_id: String,
    /// EDCU open/close time setting, s.
    pub profile_s: f64,
    /// Label, `None` when the manifest's `label` is empty.
    pub label: Option<String>,
    /// Start of the operation (column `started_at`), `None` when unknown or absent.
    pub started_at: Option<Timestamp>,
    /// Ambient temperature, °C (column `ambient_c`), `None` when unknown or absent.
    pub ambient_c: Option<f64>,
    /// Opening stroke file (the dataset folder joined with the manifest's `file`).
    pub open: PathBuf,
    /// Closing stroke file.
    pub close: PathBuf,
    /// Manifest line of the operation's first row (1-based; the header is line 1).
    pub line: usize,
    /// Manifest lines of the `open` and `close` rows.
    pub lines: [usize; 2],
}

impl OperationEntry {
    /// The stroke file of one direction.
    pub fn file(&self, d: Direction) -> &Path {
        match d {
            Direction::Open => &self.open,
            Direction::Close => &self.close,
        }
    }
}

/// The result of [`parse_manifest`]: the operations in manifest order (by first row),
/// and, with [`OnError::Skip`], the operations (or unattributable rows) left out.
#[derive(Debug, Default)]
pub struct ParsedManifest {
    /// Operations whose rows are complete and consistent, in manifest order.
    pub entries: Vec<OperationEntry>,
    /// Operations left out, each with the first problem found (sorted by line).
    pub skipped: Vec<Skipped>,
    /// Every operation id the manifest names, good or bad (for cross-checks of
    /// `truth.csv` and `answers.csv`).
    pub all_ids: Vec<String>,
}

struct Row<'a> {
    line: usize,
    door: &'a str,
    direction: Direction,
    profile_s: f64,
    label: &'a str,
    file: PathBuf,
    started_at: Option<(Timestamp, &'a str)>,
    ambient_c: Option<(f64, &'a str)>,
}

/// The columns of a manifest's header: the six required ones, then the optional ones
/// that are present (their 0-based field index).
struct Columns {
    names: Vec<&'static str>,
    started_at: Option<usize>,
    ambient_c: Option<usize>,
}

impl Columns {
    /// The six required columns only (format version 1).
    fn required() -> Self {
        Columns {
            names: MANIFEST_COLUMNS.to_vec(),
            started_at: None,
            ambient_c: None,
        }
    }
}

/// Reads and checks the header line: the six required columns in order, then optional
/// columns of [`MANIFEST_OPTIONAL_COLUMNS`] by name, each at most once. Returns the
/// columns, or `None` when the header line cannot be taken apart here (not UTF-8, a
/// stray `\r`, an empty file): [`records`] then reports it against the six-column
/// header.
fn header_columns(bytes: &[u8], path: &Path) -> Result<Option<Columns>, DatasetError> {
    let body = strip_bom(bytes);
    let end = memchr::memchr(b'\n', body).unwrap_or(body.len());
    let raw = &body[..end];
    let raw = raw.strip_suffix(b"\r").unwrap_or(raw);
    let Ok(line) = std::str::from_utf8(raw) else {
        return Ok(None);
    };
    if line.is_empty() || line.contains('\r') {
        return Ok(None);
    }
    let found: Vec<&str> = line.split(',').collect();
    let n = MANIFEST_COLUMNS.len();
    if found.len() <= n || found[..n] != MANIFEST_COLUMNS {
        // Six columns (or a broken required part): the exact check of format version 1.
        check_header(
            &found[..found.len().min(n)].join(","),
            MANIFEST_HEADER,
            path,
        )?;
        if found.len() <= n {
            return Ok(Some(Columns::required()));
        }
    }
    let mut cols = Columns::required();
    for (k, name) in found.iter().enumerate().skip(n) {
        let bad = |m: String| Err(parse_err(path, 1, k + 1, format!("bad header: {m}")));
        let Some(known) = MANIFEST_OPTIONAL_COLUMNS.iter().find(|c| *c == name) else {
            let hint = MANIFEST_OPTIONAL_COLUMNS
                .iter()
                .find(|c| c.eq_ignore_ascii_case(name.trim()))
                .map(|c| format!(" (did you mean `{c}`? names are case-sensitive, no spaces)"))
                .unwrap_or_default();
            return bad(format!(
                "unknown column {} {}{hint}; after `{MANIFEST_HEADER}` a manifest may have \
                 only the optional columns `started_at` and `ambient_c`",
                k + 1,
                shown(name.as_bytes())
            ));
        };
        let slot = if *known == "started_at" {
            &mut cols.started_at
        } else {
            &mut cols.ambient_c
        };
        if let Some(first) = *slot {
            return bad(format!(
                "column `{known}` appears twice (columns {} and {})",
                first + 1,
                k + 1
            ));
        }
        *slot = Some(k);
        cols.names.push(*known);
    }
    Ok(Some(cols))
}

struct Group<'a> {
    id: &'a str,
    first: Option<Row<'a>>,
    files: [Option<(PathBuf, usize)>; 2],
    err: Option<(usize, DatasetError)>,
    line: usize,
}

/// Checks a manifest `file` value: a relative path inside the dataset folder, `/` as
/// separator; returns it joined to `dir`.
fn check_file(value: &str, line: usize, path: &Path, dir: &Path) -> Result<PathBuf, DatasetError> {
    let col = 6;
    let bad = |m: String| parse_err(path, line, col, m);
    if value.is_empty() {
        return Err(bad(
            "`file` is empty, expected the stroke CSV's path relative to the dataset folder".into(),
        ));
    }
    if value.trim() != value {
        return Err(bad(format!(
            "`file` {} has leading or trailing white space",
            shown(value.as_bytes())
        )));
    }
    if value.contains('\\') {
        return Err(bad(format!(
            "`file` {} holds a backslash: use `/` as the path separator",
            shown(value.as_bytes())
        )));
    }
    let b = value.as_bytes();
    if value.starts_with('/') || (b.len() >= 2 && b[1] == b':' && b[0].is_ascii_alphabetic()) {
        return Err(bad(format!(
            "`file` {} is absolute: it must be relative to the dataset folder",
            shown(b)
        )));
    }
    if value.split('/').any(|c| c == "..") {
        return Err(bad(format!(
            "`file` {} leaves the dataset folder (`..`): stroke files must be inside it",
            shown(b)
        )));
    }
    if value.ends_with('/') {
        return Err(bad(format!(
            "`file` {} names a folder, not a file",
            shown(b)
        )));
    }
    Ok(dir.join(value))
}

fn parse_row<'a>(
    rec: &Record<'a>,
    cols: &Columns,
    path: &Path,
    dir: &Path,
) -> Result<Row<'a>, DatasetError> {
    check_field_count(rec, &cols.names, path)?;
    let f = &rec.fields;
    let line = rec.line;
    check_name(f[0], "operation_id", line, 1, path, false)?;
    let door = check_name(f[1], "door_id", line, 2, path, false)?;
    let direction: Direction = f[2]
        .parse()
        .map_err(|m: String| parse_err(path, line, 3, format!("`direction`: {m}")))?;
    let profile_s = parse_number(f[3], "profile_s", line, 4, path)?;
    if profile_s <= 0.0 {
        return Err(parse_err(
            path,
            line,
            4,
            format!(
                "`profile_s` is {}, expected a positive number of seconds",
                f[3]
            ),
        ));
    }
    let label = check_name(f[4], "label", line, 5, path, true)?;
    let file = check_file(f[5], line, path, dir)?;
    let started_at = match cols.started_at {
        Some(k) if !f[k].is_empty() => {
            let t = parse_time(f[k]).map_err(|m| {
                parse_err(
                    path,
                    line,
                    k + 1,
                    format!("`started_at` is {}: {m}", shown(f[k].as_bytes())),
                )
            })?;
            Some((t, f[k]))
        }
        _ => None,
    };
    let ambient_c = match cols.ambient_c {
        Some(k) if !f[k].is_empty() => {
            Some((parse_number(f[k], "ambient_c", line, k + 1, path)?, f[k]))
        }
        _ => None,
    };
    Ok(Row {
        line,
        door,
        direction,
        profile_s,
        label,
        file,
        started_at,
        ambient_c,
    })
}

/// Parses and checks the bytes of `manifest.csv` (named `path` in errors) of the dataset
/// folder `dir`, and groups its rows into operations. It does not touch the file system:
/// [`super::Dataset::open`] checks afterwards that the stroke files exist.
///
/// Checked: the header (the six columns of [`MANIFEST_COLUMNS`] exactly, then optional
/// columns of [`MANIFEST_OPTIONAL_COLUMNS`] by name, in any order, each at most once;
/// any other column is an error naming it); per row one field per column, non-empty `operation_id` and `door_id`
/// without surrounding spaces, `direction` `open`/`close`, a finite positive `profile_s`,
/// a relative `file` inside the folder, a `started_at` that is empty or an RFC 3339
/// time ([`parse_time`]), an `ambient_c` that is empty or a finite number; per
/// operation exactly one `open` and one `close` row that agree on `door_id`,
/// `profile_s`, `label`, `started_at` (as an instant: `07:31:12Z` and `08:31:12+01:00`
/// agree) and `ambient_c` (as a number); no stroke file used twice.
///
/// With [`OnError::Fail`] the problem on the earliest line is returned as the error; with
/// [`OnError::Skip`] every operation with a problem is left out and listed, and only a
/// problem with the file as a whole (header, encoding) is an error.
pub fn parse_manifest(
    bytes: &[u8],
    path: &Path,
    dir: &Path,
    opts: &ReadOptions,
) -> Result<ParsedManifest, DatasetError> {
    let cols = header_columns(bytes, path)?;
    let header = cols
        .as_ref()
        .map_or(MANIFEST_HEADER.to_string(), |c| c.names.join(","));
    let cols = cols.unwrap_or_else(Columns::required);
    let recs = records(bytes, path, &header)?;
    let mut groups: Vec<Group<'_>> = Vec::new();
    let mut index: HashMap<&str, usize> = HashMap::new();
    let mut orphans: Vec<(usize, DatasetError)> = Vec::new();
    for rec in recs {
        let rec = match rec {
            Ok(r) => r,
            Err(le) => {
                orphans.push(le);
                continue;
            }
        };
        let id = rec.fields[0];
        let attributable = !id.is_empty() && id.trim() == id;
        let parsed = parse_row(&rec, &cols, path, dir);
        if !attributable {
            if let Err(e) = parsed {
                orphans.push((rec.line, e));
            }
            continue;
        }
        let g = *index.entry(id).or_insert_with(|| {
            groups.push(Group {
                id,
                first: None,
                files: [None, None],
                err: None,
                line: rec.line,
            });
            groups.len() - 1
        });
        let group = &mut groups[g];
        let row = match parsed {
            Ok(r) => r,
            Err(e) => {
                if group.err.is_none() {
                    group.err = Some((rec.line, e));
                }
                continue;
            }
        };
        if group.err.is_some() {
            continue;
        }
        let slot = row.direction as usize;
        if let Some((_, first_line)) = &group.files[slot] {
            group.err = Some((
                row.line,
                parse_err(
                    path,
                    row.line,
                    3,
                    format!(
                        "operation `{id}` has a second `{}` row (the first is on line {first_line})",
                        row.direction
                    ),
                ),
            ));
            continue;
        }
        if let Some(first) = &group.first {
            let mismatch = if first.door != row.door {
                Some((2, "door_id", first.door.to_string(), row.door.to_string()))
            } else if first.profile_s != row.profile_s {
                Some((
                    4,
                    "profile_s",
                    first.profile_s.to_string(),
                    row.profile_s.to_string(),
                ))
            } else if first.label != row.label {
                Some((5, "label", first.label.to_string(), row.label.to_string()))
            } else if first.started_at.map(|t| t.0) != row.started_at.map(|t| t.0) {
                Some((
                    cols.started_at.map_or(1, |k| k + 1),
                    "started_at",
                    optional_text(first.started_at.map(|t| t.1)),
                    optional_text(row.started_at.map(|t| t.1)),
                ))
            } else if first.ambient_c.map(|t| t.0) != row.ambient_c.map(|t| t.0) {
                Some((
                    cols.ambient_c.map_or(1, |k| k + 1),
                    "ambient_c",
                    optional_text(first.ambient_c.map(|t| t.1)),
                    optional_text(row.ambient_c.map(|t| t.1)),
                ))
            } else {
                None
            };
            if let Some((col, name, a, b)) = mismatch {
                group.err = Some((
                    row.line,
                    parse_err(
                        path,
                        row.line,
                        col,
                        format!(
                            "operation `{id}`: `{name}` is `{b}` here but `{a}` on line {} \
                             (both strokes of an operation share it)",
                            first.line
                        ),
                    ),
                ));
                continue;
            }
        }
        group.files[slot] = Some((row.file.clone(), row.line));
        if group.first.is_none() {
            group.first = Some(row);
        }
    }
    // Operations missing a stroke; stroke files used twice.
    let mut used: HashMap<PathBuf, (usize, String)> = HashMap::new();
    let mut errors: Vec<(usize, Option<String>, DatasetError)> = Vec::new();
    let mut entries = Vec::new();
    let mut all_ids = Vec::with_capacity(groups.len());
    for group in groups {
        all_ids.push(group.id.to_string());
        if let Some((line, e)) = group.err {
            errors.push((line, Some(group.id.to_string()), e));
            continue;
        }
        let Some(first) = group.first else {
            continue;
        };
        let [open, close] = group.files;
        let (open, close) = match (open, close) {
            (Some(o), Some(c)) => (o, c),
            (o, c) => {
                let (have, miss, line) = match (o, c) {
                    (Some((_, l)), None) => ("an `open`", "`close`", l),
                    (None, Some((_, l))) => ("a `close`", "`open`", l),
                    _ => ("no", "any", group.line),
                };
                errors.push((
                    line,
                    Some(group.id.to_string()),
                    parse_err(
                        path,
                        line,
                        3,
                        format!(
                            "operation `{}` has {have} stroke but no {miss} stroke: an operation \
                             is one opening and one closing stroke",
                            group.id
                        ),
                    ),
                ));
                continue;
            }
        };
        let mut dup = None;
        for (file, line) in [&open, &close] {
            if let Some((l0, id0)) = used.get(file) {
                dup = Some((
                    *line,
                    parse_err(
                        path,
                        *line,
                        6,
                        format!(
                            "`file` {} is already used by operation `{id0}` on line {l0}",
                            shown(file_text_of(file, dir).as_bytes())
                        ),
                    ),
                ));
                break;
            }
        }
        if let Some((line, e)) = dup {
            errors.push((line, Some(group.id.to_string()), e));
            continue;
        }
        used.insert(open.0.clone(), (open.1, group.id.to_string()));
        used.insert(close.0.clone(), (close.1, group.id.to_string()));
        entries.push(OperationEntry {
            operation_id: group.id.to_string(),
            door_id: first.door.to_string(),
            profile_s: first.profile_s,
            label: (!first.label.is_empty()).then(|| first.label.to_string()),
            started_at: first.started_at.map(|t| t.0),
            ambient_c: first.ambient_c.map(|t| t.0),
            open: open.0,
            close: close.0,
            line: group.line,
            lines: [open.1, close.1],
        });
    }
    errors.extend(orphans.into_iter().map(|(l, e)| (l, None, e)));
    errors.sort_by_key(|(l, _, _)| *l);
    match opts.on_error {
        OnError::Fail => {
            if let Some((_, _, e)) = errors.into_iter().next() {
                return Err(e);
            }
            Ok(ParsedManifest {
                entries,
                skipped: Vec::new(),
                all_ids,
            })
        }
        OnError::Skip => Ok(ParsedManifest {
            entries,
            skipped: errors
                .into_iter()
                .map(|(_, operation_id, error)| Skipped {
                    operation_id,
                    error,
                })
                .collect(),
            all_ids,
        }),
    }
}

/// A field's text for a message; an empty (unknown) value is shown as `(empty)`.
fn optional_text(v: Option<&str>) -> String {
    v.unwrap_or("(empty)").to_string()
}

fn file_text_of(file: &Path, dir: &Path) -> String {
    file.strip_prefix(dir).unwrap_or(file).display().to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    const H: &str = "operation_id,door_id,direction,profile_s,label,file";

    fn parse(text: &str) -> Result<ParsedManifest, DatasetError> {
        parse_manifest(
            text.as_bytes(),
            Path::new("m.csv"),
            Path::new("ds"),
            &ReadOptions::default(),
        )
    }

    fn entries(text: &str) -> Vec<OperationEntry> {
        parse(text).unwrap_or_else(|e| panic!("{e}")).entries
    }

    fn ts(s: &str) -> Timestamp {
        s.parse().unwrap_or_else(|e| panic!("{e}"))
    }

    /// The error's `line:column` and that its message contains every one of `what`.
    fn err_at(text: &str, line: usize, column: usize, what: &[&str]) {
        let e = parse(text)
            .err()
            .unwrap_or_else(|| panic!("accepted {text:?}"));
        let s = e.to_string();
        assert_eq!((e.line(), e.column()), (Some(line), Some(column)), "{s}");
        for w in what {
            assert!(s.contains(w), "{s} lacks {w:?}");
        }
    }

    fn rows(extra_header: &str, open: &str, close: &str) -> String {
        format!(
            "{H}{extra_header}\n1,D1,open,3,normal,a.csv{open}\n1,D1,close,3,normal,b.csv{close}\n"
        )
    }

    #[test]
    fn six_columns_have_no_time_or_temperature() {
        let e = entries(&rows("", "", ""));
        assert_eq!((e[0].started_at, e[0].ambient_c), (None, None));
    }

    #[test]
    fn optional_columns_in_either_order() {
        let a = entries(&rows(
            ",started_at,ambient_c",
            ",2026-01-05T07:31:12Z,4.5",
            ",2026-01-05T08:31:12+01:00,4.50",
        ));
        let b = entries(&rows(
            ",ambient_c,started_at",
            ",4.5,2026-01-05T07:31:12Z",
            ",4.5,2026-01-05T07:31:12.000Z",
        ));
        for e in [&a[0], &b[0]] {
            assert_eq!(e.started_at, Some(ts("2026-01-05T07:31:12Z")));
            assert_eq!(e.ambient_c, Some(4.5));
        }
        // Only one of them; empty is unknown.
        let c = entries(&rows(",ambient_c", ",", ","));
        assert_eq!((c[0].started_at, c[0].ambient_c), (None, None));
        let d = entries(&rows(",started_at", ",", ","));
        assert_eq!(d[0].started_at, None);
        let f = entries(&rows(
            ",started_at",
            ",2026-01-05T07:31:12.25-05:30",
            ",2026-01-05T13:01:12.25Z",
        ));
        assert_eq!(f[0].started_at, Some(ts("2026-01-05T13:01:12.25Z")));
    }

    #[test]
    fn a_bad_time_or_temperature_names_line_and_column() {
        let h = ",started_at,ambient_c";
        err_at(
            &rows(h, ",2026-01-05 7:31,1", ",2026-01-05T07:31:12Z,1"),
            2,
            7,
            &[
                "`started_at` is `2026-01-05 7:31`",
                "such as 2026-01-05T07:31:12Z",
            ],
        );
        // A time without an offset names no instant.
        err_at(
            &rows(h, ",2026-01-05T07:31:12Z,1", ",2026-01-05T07:31:12,1"),
            3,
            7,
            &["RFC 3339"],
        );
        err_at(
            &rows(h, ",2026-01-05T07:31:12Z,warm", ",2026-01-05T07:31:12Z,1"),
            2,
            8,
            &["`ambient_c` is `warm`, expected a number"],
        );
        err_at(
            &rows(h, ",2026-01-05T07:31:12Z,inf", ",2026-01-05T07:31:12Z,1"),
            2,
            8,
            &["finite"],
        );
        err_at(
            &rows(h, ",2026-01-05T07:31:12Z", ","),
            2,
            8,
            &["`ambient_c` is missing"],
        );
    }

    #[test]
    fn the_two_rows_must_agree() {
        err_at(
            &rows(
                ",started_at",
                ",2026-01-05T07:31:12Z",
                ",2026-01-05T07:31:13Z",
            ),
            3,
            7,
            &["`started_at`", "2026-01-05T07:31:13Z` here", "on line 2"],
        );
        err_at(
            &rows(",started_at", ",2026-01-05T07:31:12Z", ","),
            3,
            7,
            &["`started_at` is `(empty)` here but `2026-01-05T07:31:12Z` on line 2"],
        );
        err_at(
            &rows(",ambient_c,started_at", ",4.5,", ",4.6,"),
            3,
            7,
            &["`ambient_c` is `4.6` here but `4.5` on line 2"],
        );
    }

    #[test]
    fn other_extra_columns_are_errors_naming_them() {
        err_at(
            &rows(",temperature", ",1", ",1"),
            1,
            7,
            &["unknown column 7 `temperature`"],
        );
        err_at(
            &rows(",started_at,Ambient_c", ",,", ",,"),
            1,
            8,
            &["`Ambient_c`", "did you mean `ambient_c`"],
        );
        err_at(
            &rows(",started_at,ambient_c,started_at", ",,,", ",,,"),
            1,
            9,
            &["`started_at` appears twice (columns 7 and 9)"],
        );
        // The required part is still checked exactly.
        err_at(
            "operation_id,door_id,direction,profile_s,file,label,started_at\n",
            1,
            5,
            &["expected `label`"],
        );
    }
}
