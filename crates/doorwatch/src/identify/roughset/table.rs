//! Building a [`DecisionTable`]: from string rows, integer levels or CSV text (value
//! dictionaries, interned codes), sub-tables, and the accessors.

use super::{AttrMask, DecisionTable};
use crate::dataset::{split_lines, split_quoted};
use crate::identify::IdentifyError;
use std::collections::{HashMap, HashSet};

/// Orders the distinct strings of a column: numerically when all parse as numbers,
/// else lexicographically. Returns the sorted dictionary.
fn dictionary<'a>(items: impl Iterator<Item = &'a str>) -> Vec<String> {
    let mut set: Vec<&str> = items.collect::<HashSet<_>>().into_iter().collect();
    let nums: Option<Vec<f64>> = set.iter().map(|s| s.trim().parse::<f64>().ok()).collect();
    match nums {
        Some(_) => set.sort_by(|a, b| {
            let (x, y) = (
                a.trim().parse::<f64>().unwrap_or(0.0),
                b.trim().parse::<f64>().unwrap_or(0.0),
            );
            x.total_cmp(&y).then_with(|| a.cmp(b))
        }),
        None => set.sort(),
    }
    set.into_iter().map(str::to_string).collect()
}

fn intern(dict: &[String], s: &str) -> u32 {
    // The dictionary is built from the same strings, so the search always succeeds;
    // a linear fallback keeps this total.
    dict.iter().position(|d| d == s).unwrap_or(0) as u32
}

impl DecisionTable {
    /// Builds a table from string rows. `rows[x][a]` is the value of condition attribute
    /// `a` for object `x`; `decisions[x]` its decision; `objects` optional object names
    /// (default `"1"`, `"2"`, … — 1-based like the paper's sample numbers).
    pub fn new(
        attributes: Vec<String>,
        decision: String,
        rows: &[Vec<String>],
        decisions: &[String],
        objects: Option<Vec<String>>,
    ) -> Result<Self, IdentifyError> {
        let n = rows.len();
        if decisions.len() != n {
            return Err(IdentifyError::table(format!(
                "{} rows but {} decisions",
                n,
                decisions.len()
            )));
        }
        let mut seen = HashSet::new();
        for a in attributes.iter().chain(std::iter::once(&decision)) {
            if a.is_empty() {
                return Err(IdentifyError::table("an attribute name is empty"));
            }
            if !seen.insert(a.as_str()) {
                return Err(IdentifyError::table(format!(
                    "attribute name `{a}` appears twice"
                )));
            }
        }
        let m = attributes.len();
        for (x, r) in rows.iter().enumerate() {
            if r.len() != m {
                return Err(IdentifyError::table(format!(
                    "object {}: {} values, expected {m} (one per condition attribute)",
                    x + 1,
                    r.len()
                )));
            }
        }
        let objects = match objects {
            Some(o) if o.len() != n => {
                return Err(IdentifyError::table(format!(
                    "{} object names for {n} objects",
                    o.len()
                )));
            }
            Some(o) => o,
            None => (1..=n).map(|k| k.to_string()).collect(),
        };
        let mut columns = Vec::with_capacity(m);
        let mut values = Vec::with_capacity(m);
        for a in 0..m {
            let dict = dictionary(rows.iter().map(|r| r[a].as_str()));
            let index: HashMap<&str, u32> = dict
                .iter()
                .enumerate()
                .map(|(k, s)| (s.as_str(), k as u32))
                .collect();
            columns.push(rows.iter().map(|r| index[r[a].as_str()]).collect());
            values.push(dict);
        }
        let decision_values = dictionary(decisions.iter().map(String::as_str));
        let decisions = decisions
            .iter()
            .map(|s| intern(&decision_values, s))
            .collect();
        Ok(Self {
            attributes,
            decision,
            objects,
            columns,
            values,
            decisions,
            decision_values,
        })
    }

    /// Builds a table of integer levels (e.g. discretized features): attribute values
    /// and decisions are written as decimal strings.
    pub fn from_levels(
        attributes: Vec<String>,
        decision: String,
        rows: &[Vec<u32>],
        decisions: &[String],
    ) -> Result<Self, IdentifyError> {
        let rows: Vec<Vec<String>> = rows
            .iter()
            .map(|r| r.iter().map(u32::to_string).collect())
            .collect();
        Self::new(attributes, decision, &rows, decisions, None)
    }

    /// Parses a CSV text with a header row. `decision` names the decision column; `id`
    /// optionally names a column of object names (not an attribute); every other column is
    /// a condition attribute. Fields may be quoted (`"…"`, `""` for a quote); surrounding
    /// spaces are trimmed. Empty lines are an error (nothing is silently skipped).
    pub fn from_csv(text: &str, decision: &str, id: Option<&str>) -> Result<Self, IdentifyError> {
        let mut lines = split_lines(text);
        let (_, header_line) = lines.next().ok_or_else(|| IdentifyError::Parse {
            line: 1,
            column: 1,
            message: "empty file, expected a header row".into(),
        })?;
        let header = split_csv(header_line, 1)?;
        let find = |name: &str| header.iter().position(|h| h == name);
        let dcol = find(decision).ok_or_else(|| IdentifyError::Parse {
            line: 1,
            column: 1,
            message: format!(
                "no decision column `{decision}` in the header (columns: {})",
                header.join(", ")
            ),
        })?;
        let icol = match id {
            Some(name) => Some(find(name).ok_or_else(|| IdentifyError::Parse {
                line: 1,
                column: 1,
                message: format!(
                    "no id column `{name}` in the header (columns: {})",
                    header.join(", ")
                ),
            })?),
            None => None,
        };
        if icol == Some(dcol) {
            return Err(IdentifyError::Parse {
                line: 1,
                column: dcol + 1,
                message: "the id column and the decision column are the same".into(),
            });
        }
        let attr_cols: Vec<usize> = (0..header.len())
            .filter(|&c| c != dcol && Some(c) != icol)
            .collect();
        for &c in &attr_cols {
            if header[c].is_empty() {
                return Err(IdentifyError::Parse {
                    line: 1,
                    column: c + 1,
                    message: "empty column name".into(),
                });
            }
        }
        let mut rows = Vec::new();
        let mut decisions = Vec::new();
        let mut names = Vec::new();
        for (lineno, line) in lines {
            if line.trim().is_empty() {
                return Err(IdentifyError::Parse {
                    line: lineno,
                    column: 1,
                    message: "empty line, expected a row of values".into(),
                });
            }
            let fields = split_csv(line, lineno)?;
            if fields.len() != header.len() {
                return Err(IdentifyError::Parse {
                    line: lineno,
                    column: fields.len().min(header.len()) + 1,
                    message: format!(
                        "{} fields, expected {} (as in the header)",
                        fields.len(),
                        header.len()
                    ),
                });
            }
            for (c, f) in fields.iter().enumerate() {
                if f.is_empty() {
                    return Err(IdentifyError::Parse {
                        line: lineno,
                        column: c + 1,
                        message: format!("empty value of `{}`", header[c]),
                    });
                }
            }
            rows.push(attr_cols.iter().map(|&c| fields[c].clone()).collect());
            decisions.push(fields[dcol].clone());
            names.push(match icol {
                Some(c) => fields[c].clone(),
                None => rows.len().to_string(),
            });
        }
        let attributes = attr_cols.iter().map(|&c| header[c].clone()).collect();
        Self::new(
            attributes,
            decision.to_string(),
            &rows,
            &decisions,
            Some(names),
        )
    }

    /// The sub-table of the given objects (0-based indices, in the given order). Value
    /// dictionaries are kept, so codes stay comparable with the full table.
    pub fn select(&self, objects: &[usize]) -> Result<Self, IdentifyError> {
        if let Some(&bad) = objects.iter().find(|&&x| x >= self.len()) {
            return Err(IdentifyError::table(format!(
                "object {} does not exist (the table has {})",
                bad + 1,
                self.len()
            )));
        }
        Ok(Self {
            attributes: self.attributes.clone(),
            decision: self.decision.clone(),
            objects: objects.iter().map(|&x| self.objects[x].clone()).collect(),
            columns: self
                .columns
                .iter()
                .map(|c| objects.iter().map(|&x| c[x]).collect())
                .collect(),
            values: self.values.clone(),
            decisions: objects.iter().map(|&x| self.decisions[x]).collect(),
            decision_values: self.decision_values.clone(),
        })
    }

    /// Number of objects.
    pub fn len(&self) -> usize {
        self.decisions.len()
    }
    /// True without objects.
    pub fn is_empty(&self) -> bool {
        self.decisions.is_empty()
    }
    /// Condition attribute names.
    pub fn attributes(&self) -> &[String] {
        &self.attributes
    }
    /// Decision attribute name.
    pub fn decision_name(&self) -> &str {
        &self.decision
    }
    /// Object names.
    pub fn objects(&self) -> &[String] {
        &self.objects
    }
    /// The distinct decision values (sorted; a decision code indexes this).
    pub fn decision_values(&self) -> &[String] {
        &self.decision_values
    }
    /// The value dictionary of attribute `a` (a value code indexes this).
    pub fn attribute_values(&self, a: usize) -> &[String] {
        &self.values[a]
    }
    /// Value code of attribute `a` for object `x`.
    pub fn code(&self, x: usize, a: usize) -> u32 {
        self.columns[a][x]
    }
    /// Decision code of object `x`.
    pub fn decision_code(&self, x: usize) -> u32 {
        self.decisions[x]
    }
    /// Index of a condition attribute by name.
    pub fn attribute_index(&self, name: &str) -> Option<usize> {
        self.attributes.iter().position(|a| a == name)
    }
    /// Names of a set of attribute indices.
    pub fn names(&self, attrs: &[usize]) -> Vec<String> {
        attrs.iter().map(|&a| self.attributes[a].clone()).collect()
    }
    /// Attribute indices of a mask, ascending.
    pub fn mask_to_attrs(mask: AttrMask) -> Vec<usize> {
        (0..64).filter(|a| mask >> a & 1 == 1).collect()
    }
    /// Objects per decision code.
    pub fn class_sizes(&self) -> Vec<usize> {
        let mut n = vec![0; self.decision_values.len()];
        for &d in &self.decisions {
            n[d as usize] += 1;
        }
        n
    }
}

/// Splits one CSV line with the table reader's quoted-record rules, as an
/// [`IdentifyError::Parse`] on `lineno` when it is malformed.
fn split_csv(line: &str, lineno: usize) -> Result<Vec<String>, IdentifyError> {
    split_quoted(line).map_err(|e| IdentifyError::Parse {
        line: lineno,
        column: e.column,
        message: e.message,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_errors_name_line_and_column() {
        let e = DecisionTable::from_csv("a,b,d\n1,2,x\n1,2\n", "d", None).unwrap_err();
        assert!(matches!(e, IdentifyError::Parse { line: 3, .. }), "{e}");
        let e = DecisionTable::from_csv("a,b,d\n1,,x\n", "d", None).unwrap_err();
        assert!(
            matches!(
                e,
                IdentifyError::Parse {
                    line: 2,
                    column: 2,
                    ..
                }
            ),
            "{e}"
        );
        let e = DecisionTable::from_csv("a,b\n1,2\n", "d", None).unwrap_err();
        assert!(e.to_string().contains("no decision column"), "{e}");
        let t = DecisionTable::from_csv("id,\"a\",d\n7,\"x, y\",1\n", "d", Some("id")).unwrap();
        assert_eq!(t.attributes(), &["a".to_string()]);
        assert_eq!(t.attribute_values(0), &["x, y".to_string()]);
        assert_eq!(t.objects(), &["7".to_string()]);
    }
}
