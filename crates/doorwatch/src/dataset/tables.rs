//! The optional files of a dataset folder: `truth.csv`, `answers.csv`, `dataset.toml`.

use super::text::{check_field_count, check_name, parse_err, parse_number, records, shown};
use super::{ANSWERS_HEADER, Answer, DatasetError, DatasetInfo, Direction, TRUTH_HEADER, Truth};
use std::collections::{HashMap, HashSet};
use std::path::Path;

/// Names of the `truth.csv` columns, in order.
pub const TRUTH_COLUMNS: [&str; 6] = ["operation_id", "direction", "J", "alpha", "beta", "Ke"];
/// Names of the `answers.csv` columns, in order.
pub const ANSWERS_COLUMNS: [&str; 3] = ["operation_id", "label", "severity"];

fn unknown_id(path: &Path, line: usize, id: &str) -> DatasetError {
    parse_err(
        path,
        line,
        1,
        format!("operation `{id}` is not in manifest.csv"),
    )
}

/// Parses `truth.csv` (header exactly [`TRUTH_HEADER`]): one row per stroke,
/// `operation_id,direction,J,alpha,beta,Ke`, finite numbers, at most one row per
/// (operation, direction). With `known`, every operation id must be in it. Fails on the
/// first problem (truth is all-or-nothing: a partial truth would bias every figure
/// computed from it).
pub fn parse_truth_csv(
    bytes: &[u8],
    path: &Path,
    known: Option<&HashSet<String>>,
) -> Result<Vec<Truth>, DatasetError> {
    let mut out = Vec::new();
    let mut seen: HashMap<(String, Direction), usize> = HashMap::new();
    for rec in records(bytes, path, TRUTH_HEADER)? {
        let rec = rec.map_err(|(_, e)| e)?;
        check_field_count(&rec, &TRUTH_COLUMNS, path)?;
        let f = &rec.fields;
        let l = rec.line;
        let id = check_name(f[0], "operation_id", l, 1, path, false)?;
        let direction: Direction = f[1]
            .parse()
            .map_err(|m: String| parse_err(path, l, 2, format!("`direction`: {m}")))?;
        let mut v = [0.0; 4];
        for (k, slot) in v.iter_mut().enumerate() {
            *slot = parse_number(f[2 + k], TRUTH_COLUMNS[2 + k], l, 3 + k, path)?;
        }
        if let Some(k) = known
            && !k.contains(id)
        {
            return Err(unknown_id(path, l, id));
        }
        if let Some(first) = seen.insert((id.to_string(), direction), l) {
            return Err(parse_err(
                path,
                l,
                2,
                format!(
                    "second row for operation `{id}` `{direction}` (the first is on line {first})"
                ),
            ));
        }
        out.push(Truth {
            operation_id: id.to_string(),
            direction,
            j: v[0],
            alpha: v[1],
            beta: v[2],
            ke: v[3],
        });
    }
    Ok(out)
}

/// Parses `answers.csv` (header exactly [`ANSWERS_HEADER`]): one row per operation,
/// `operation_id,label,severity`, a non-empty label, a severity in [0, 1], at most one row
/// per operation. With `known`, every operation id must be in it. Fails on the first
/// problem.
pub fn parse_answers_csv(
    bytes: &[u8],
    path: &Path,
    known: Option<&HashSet<String>>,
) -> Result<Vec<Answer>, DatasetError> {
    let mut out = Vec::new();
    let mut seen: HashMap<String, usize> = HashMap::new();
    for rec in records(bytes, path, ANSWERS_HEADER)? {
        let rec = rec.map_err(|(_, e)| e)?;
        check_field_count(&rec, &ANSWERS_COLUMNS, path)?;
        let f = &rec.fields;
        let l = rec.line;
        let id = check_name(f[0], "operation_id", l, 1, path, false)?;
        let label = check_name(f[1], "label", l, 2, path, false)?;
        let severity = parse_number(f[2], "severity", l, 3, path)?;
        if !(0.0..=1.0).contains(&severity) {
            return Err(parse_err(
                path,
                l,
                3,
                format!(
                    "`severity` is {}, expected a number in [0, 1]",
                    shown(f[2].as_bytes())
                ),
            ));
        }
        if let Some(k) = known
            && !k.contains(id)
        {
            return Err(unknown_id(path, l, id));
        }
        if let Some(first) = seen.insert(id.to_string(), l) {
            return Err(parse_err(
                path,
                l,
                1,
                format!("second row for operation `{id}` (the first is on line {first})"),
            ));
        }
        out.push(Answer {
            operation_id: id.to_string(),
            label: label.to_string(),
            severity,
        });
    }
    Ok(out)
}

/// Parses `dataset.toml` into a [`DatasetInfo`]: unknown keys are rejected (a misspelt
/// `torque_constant` must not be ignored), and `torque_constant`, when given, must be a
/// finite positive number.
pub fn parse_info_toml(bytes: &[u8], path: &Path) -> Result<DatasetInfo, DatasetError> {
    let body = super::text::strip_bom(bytes);
    let text = std::str::from_utf8(body).map_err(|e| {
        let off = e.valid_up_to();
        let line = 1 + memchr::memchr_iter(b'\n', &body[..off]).count();
        parse_err(path, line, 1, "invalid UTF-8: the file must be UTF-8 text")
    })?;
    let info: DatasetInfo = toml::from_str(text).map_err(|e| {
        let (line, column) = match e.span() {
            Some(span) => {
                let before = &text[..span.start.min(text.len())];
                let line = 1 + before.matches('\n').count();
                let col = 1 + before.rsplit('\n').next().map_or(0, |s| s.chars().count());
                (line, col)
            }
            None => (1, 1),
        };
        parse_err(path, line, column, e.message().trim().to_string())
    })?;
    if let Some(kt) = info.torque_constant
        && !(kt.is_finite() && kt > 0.0)
    {
        let line = 1 + text
            .lines()
            .position(|l| l.trim_start().starts_with("torque_constant"))
            .unwrap_or(0);
        return Err(parse_err(
            path,
            line,
            1,
            format!("`torque_constant` is {kt}, expected a positive number (N m/A)"),
        ));
    }
    Ok(info)
}
