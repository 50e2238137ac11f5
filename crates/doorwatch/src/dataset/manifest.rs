//! `manifest.csv`: parsing, checking and grouping its rows into operations.

use super::text::{Record, check_field_count, check_name, parse_err, parse_number, records, shown};
use super::{DatasetError, Direction, MANIFEST_HEADER, OnError, ReadOptions, Skipped};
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

fn parse_row<'a>(rec: &Record<'a>, path: &Path, dir: &Path) -> Result<Row<'a>, DatasetError> {
    check_field_count(rec, &MANIFEST_COLUMNS, path)?;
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
    Ok(Row {
        line,
        door,
        direction,
        profile_s,
        label,
        file,
    })
}

/// Parses and checks the bytes of `manifest.csv` (named `path` in errors) of the dataset
/// folder `dir`, and groups its rows into operations. It does not touch the file system:
/// [`super::Dataset::open`] checks afterwards that the stroke files exist.
///
/// Checked: the exact header; per row six fields, non-empty `operation_id` and `door_id`
/// without surrounding spaces, `direction` `open`/`close`, a finite positive `profile_s`,
/// a relative `file` inside the folder; per operation exactly one `open` and one `close`
/// row that agree on `door_id`, `profile_s` and `label`; no stroke file used twice.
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
    let recs = records(bytes, path, MANIFEST_HEADER)?;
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
        let parsed = parse_row(&rec, path, dir);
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

fn file_text_of(file: &Path, dir: &Path) -> String {
    file.strip_prefix(dir).unwrap_or(file).display().to_string()
}
