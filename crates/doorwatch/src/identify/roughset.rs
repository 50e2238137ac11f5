//! A rough-set engine over categorical decision tables (Pawlak; paper section 4.A).
//!
//! A [`DecisionTable`] `S = (U, C ∪ {d})` holds objects `U` described by condition
//! attributes `C` and one decision `d`, every value a string (interned per attribute).
//! For a subset `B ⊆ C`:
//!
//! - the *indiscernibility classes* `U/IND(B)` group objects with equal values on `B`;
//! - the *lower approximation* of a decision class `X` is the union of the classes
//!   contained in `X`, the *upper approximation* the union of the classes meeting `X`;
//! - the *positive region* `POS_B(d)` is the union of the lower approximations of all
//!   decision classes, and the *dependency degree* `γ_B = |POS_B(d)| / |U|`;
//! - the table is *consistent* when `γ_C = 1`.
//!
//! **Reducts preserve the positive region**: `B` is a reduct when `POS_B(d) = POS_C(d)`
//! and no proper subset of `B` does so. This is the usual definition and works for
//! inconsistent tables too. The *core* is the intersection of all reducts.
//!
//! **All reducts, exactly.** The discernibility matrix has, for every pair of objects
//! `x, y` with `d(x) ≠ d(y)` of which at least one lies in `POS_C(d)`, the entry
//! `M(x, y) = {a ∈ C : a(x) ≠ a(y)}`. `B` preserves the positive region iff it meets every
//! entry, so the reducts are the prime implicants of the discernibility function
//! `f = ∧ ∨M(x, y)` — the minimal hitting sets of the entries. They are computed by
//! Berge's incremental transversal algorithm over 64-bit attribute masks, after removing
//! duplicate and absorbed (superset) entries; the core is the union of the singleton
//! entries. A size guard ([`ReductLimits`]) stops with a clear error instead of running
//! out of memory. Objects with identical condition rows are merged first, so the matrix
//! is over distinct rows.
//!
//! **Johnson's greedy reduct** ([`DecisionTable::greedy_reduct`]) repeatedly adds the
//! attribute that occurs in the most distinct, not yet hit matrix entries (ties: the
//! lowest attribute index), then prunes: attributes are tried for removal from the last
//! added to the first, and removed when the rest still hits every entry. After that one
//! pass the set is minimal, so the result is always a true reduct.
//!
//! **Rules.** [`DecisionTable::reduct_rules`] projects the table on a reduct (the paper's
//! rules, Table 6): one rule per distinct value combination and decision, in the order
//! the combinations first occur. [`DecisionTable::minimal_rules`] gives the value-reduced
//! minimal rules: for every object of the positive region, every minimal set of its
//! attribute values that discerns it from all objects of other decisions (the minimal
//! hitting sets of its row of the discernibility matrix); objects outside the positive
//! region give their full condition row, one rule per decision present (accuracy < 1).
//! Every rule carries its *support* (objects matching conditions and decision), its
//! *accuracy* (support / objects matching the conditions) and its *coverage* (support /
//! objects of the decision class).
//!
//! **Classifier.** [`RuleClassifier`] sums the supports of the matching rules per class
//! (support-weighted voting); ties go to the class with more training objects, then to
//! the lowest label. When no rule matches the answer is `unknown`, never a guess.

use super::IdentifyError;
use crate::dataset::{split_lines, split_quoted};
use serde::{Deserialize, Serialize};
use std::collections::{HashMap, HashSet};

/// An attribute subset as a bit mask (bit `a` = condition attribute `a`).
pub type AttrMask = u64;

/// The most condition attributes the matrix-based algorithms (core, reducts, greedy
/// reduct, minimal rules) accept: one 64-bit mask.
pub const MAX_MASK_ATTRIBUTES: usize = 64;

/// Size guards of the exact reduct computation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReductLimits {
    /// The most (intermediate) minimal transversals Berge's algorithm may hold. Default
    /// 200 000.
    pub max_reducts: usize,
    /// The most pairs of distinct condition rows the discernibility matrix may compare.
    /// Default 50 000 000 (about 10 000 distinct rows).
    pub max_pairs: usize,
}

impl Default for ReductLimits {
    fn default() -> Self {
        Self {
            max_reducts: 200_000,
            max_pairs: 50_000_000,
        }
    }
}

/// Which rules to derive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum RuleKind {
    /// The projection of the table on each reduct (the paper's Table 6).
    #[default]
    Reduct,
    /// Value-reduced minimal rules (object-wise minimal hitting sets).
    Minimal,
}

/// Distinct condition rows: values, member objects, and the decision when pure.
type RowGroups = (Vec<Vec<u32>>, Vec<Vec<usize>>, Vec<Option<u32>>);

/// A decision table of categorical values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DecisionTable {
    attributes: Vec<String>,
    decision: String,
    objects: Vec<String>,
    /// `columns[a][x]`: code of attribute `a` for object `x`.
    columns: Vec<Vec<u32>>,
    /// `values[a][code]`: the string of a code.
    values: Vec<Vec<String>>,
    decisions: Vec<u32>,
    decision_values: Vec<String>,
}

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

    fn check_attrs(&self, attrs: &[usize]) -> Result<(), IdentifyError> {
        match attrs.iter().find(|&&a| a >= self.attributes.len()) {
            Some(a) => Err(IdentifyError::table(format!(
                "attribute index {a} out of range ({} attributes)",
                self.attributes.len()
            ))),
            None => Ok(()),
        }
    }

    /// Class id per object for `U/IND(B)`; ids numbered by first occurrence.
    fn class_ids(&self, attrs: &[usize]) -> (Vec<u32>, usize) {
        let n = self.len();
        let mut ids = vec![0u32; n];
        let mut count = usize::from(n > 0);
        let mut map: HashMap<(u32, u32), u32> = HashMap::new();
        for &a in attrs {
            map.clear();
            let col = &self.columns[a];
            for x in 0..n {
                let next = map.len() as u32;
                ids[x] = *map.entry((ids[x], col[x])).or_insert(next);
            }
            count = map.len();
        }
        (ids, count)
    }

    /// The indiscernibility classes `U/IND(B)` of the attribute indices `attrs` (each
    /// class ascending; classes in order of their first object).
    pub fn classes(&self, attrs: &[usize]) -> Result<Vec<Vec<usize>>, IdentifyError> {
        self.check_attrs(attrs)?;
        let (ids, count) = self.class_ids(attrs);
        let mut out = vec![Vec::new(); count];
        for (x, &c) in ids.iter().enumerate() {
            out[c as usize].push(x);
        }
        Ok(out)
    }

    /// Per object: does its `B`-class lie inside one decision class?
    fn pure(&self, attrs: &[usize]) -> Vec<bool> {
        let (ids, count) = self.class_ids(attrs);
        let mut first = vec![u32::MAX; count];
        let mut ok = vec![true; count];
        for (x, &c) in ids.iter().enumerate() {
            let c = c as usize;
            if first[c] == u32::MAX {
                first[c] = self.decisions[x];
            } else if first[c] != self.decisions[x] {
                ok[c] = false;
            }
        }
        ids.iter().map(|&c| ok[c as usize]).collect()
    }

    /// The lower approximation `B_*(X)` of the decision class with code `class`:
    /// objects whose `B`-class lies inside it.
    pub fn lower_approximation(
        &self,
        attrs: &[usize],
        class: u32,
    ) -> Result<Vec<usize>, IdentifyError> {
        Ok(self
            .classes(attrs)?
            .into_iter()
            .filter(|c| c.iter().all(|&x| self.decisions[x] == class))
            .flatten()
            .collect::<std::collections::BTreeSet<_>>()
            .into_iter()
            .collect())
    }

    /// The upper approximation `B^*(X)` of the decision class `class`: objects whose
    /// `B`-class meets it.
    pub fn upper_approximation(
        &self,
        attrs: &[usize],
        class: u32,
    ) -> Result<Vec<usize>, IdentifyError> {
        Ok(self
            .classes(attrs)?
            .into_iter()
            .filter(|c| c.iter().any(|&x| self.decisions[x] == class))
            .flatten()
            .collect::<std::collections::BTreeSet<_>>()
            .into_iter()
            .collect())
    }

    /// The positive region `POS_B(d)` (ascending object indices).
    pub fn positive_region(&self, attrs: &[usize]) -> Result<Vec<usize>, IdentifyError> {
        self.check_attrs(attrs)?;
        Ok(self
            .pure(attrs)
            .iter()
            .enumerate()
            .filter(|(_, p)| **p)
            .map(|(x, _)| x)
            .collect())
    }

    /// The dependency degree `γ_B(d) = |POS_B(d)| / |U|` (1 for an empty table).
    pub fn gamma(&self, attrs: &[usize]) -> Result<f64, IdentifyError> {
        if self.is_empty() {
            return Ok(1.0);
        }
        Ok(self.positive_region(attrs)?.len() as f64 / self.len() as f64)
    }

    /// All condition attribute indices.
    pub fn all_attrs(&self) -> Vec<usize> {
        (0..self.attributes.len()).collect()
    }

    /// True when objects equal on every condition attribute have equal decisions
    /// (`γ_C = 1`).
    pub fn is_consistent(&self) -> bool {
        self.pure(&self.all_attrs()).iter().all(|&p| p)
    }

    /// True when `attrs` preserves the positive region of all condition attributes.
    pub fn preserves_positive_region(&self, attrs: &[usize]) -> Result<bool, IdentifyError> {
        self.check_attrs(attrs)?;
        let full = self.pure(&self.all_attrs());
        let sub = self.pure(attrs);
        Ok(full.iter().zip(&sub).all(|(f, s)| !f || *s))
    }

    /// True when `attrs` is a reduct: it preserves the positive region and no attribute
    /// can be dropped from it.
    pub fn is_reduct(&self, attrs: &[usize]) -> Result<bool, IdentifyError> {
        if !self.preserves_positive_region(attrs)? {
            return Ok(false);
        }
        for k in 0..attrs.len() {
            let rest: Vec<usize> = attrs
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != k)
                .map(|(_, &a)| a)
                .collect();
            if self.preserves_positive_region(&rest)? {
                return Ok(false);
            }
        }
        Ok(true)
    }

    fn check_mask_width(&self) -> Result<(), IdentifyError> {
        if self.attributes.len() > MAX_MASK_ATTRIBUTES {
            return Err(IdentifyError::TooLarge {
                what: "condition attributes".into(),
                found: self.attributes.len(),
                limit: MAX_MASK_ATTRIBUTES,
                hint: "select fewer attributes (reducts, core and rules use 64-bit attribute sets)"
                    .into(),
            });
        }
        Ok(())
    }

    /// Distinct condition rows: (row values, decision codes of its objects, pure?).
    fn distinct_rows(&self) -> RowGroups {
        let all = self.all_attrs();
        let (ids, count) = self.class_ids(&all);
        let mut members = vec![Vec::new(); count];
        for (x, &c) in ids.iter().enumerate() {
            members[c as usize].push(x);
        }
        let rows: Vec<Vec<u32>> = members
            .iter()
            .map(|m| self.columns.iter().map(|col| col[m[0]]).collect())
            .collect();
        let pure: Vec<Option<u32>> = members
            .iter()
            .map(|m| {
                let d = self.decisions[m[0]];
                m.iter().all(|&x| self.decisions[x] == d).then_some(d)
            })
            .collect();
        (rows, members, pure)
    }

    fn diff_mask(r: &[u32], s: &[u32]) -> AttrMask {
        let mut m = 0u64;
        for (a, (u, v)) in r.iter().zip(s).enumerate() {
            if u != v {
                m |= 1 << a;
            }
        }
        m
    }

    /// The distinct non-empty entries of the (positive-region) discernibility matrix,
    /// in order of first occurrence.
    pub fn discernibility_entries(
        &self,
        limits: &ReductLimits,
    ) -> Result<Vec<AttrMask>, IdentifyError> {
        self.check_mask_width()?;
        let (rows, _, pure) = self.distinct_rows();
        let r = rows.len();
        let pairs = r.saturating_mul(r.saturating_sub(1)) / 2;
        if pairs > limits.max_pairs {
            return Err(IdentifyError::TooLarge {
                what: "pairs of distinct rows in the discernibility matrix".into(),
                found: pairs,
                limit: limits.max_pairs,
                hint: "raise `max_pairs` or sample the table".into(),
            });
        }
        let mut seen = HashSet::new();
        let mut out = Vec::new();
        for i in 0..r {
            for j in (i + 1)..r {
                let needed = match (pure[i], pure[j]) {
                    (Some(a), Some(b)) => a != b,
                    (None, None) => false,
                    _ => true,
                };
                if needed {
                    let m = Self::diff_mask(&rows[i], &rows[j]);
                    if seen.insert(m) {
                        out.push(m);
                    }
                }
            }
        }
        Ok(out)
    }

    /// The discernibility function in minimal conjunctive form: the entries left after
    /// removing duplicates and supersets, sorted by size then value.
    pub fn discernibility_function(
        &self,
        limits: &ReductLimits,
    ) -> Result<Vec<AttrMask>, IdentifyError> {
        Ok(absorb(self.discernibility_entries(limits)?))
    }

    /// The core: attributes that are the only difference between some pair that must be
    /// discerned (the intersection of all reducts). Ascending attribute indices.
    pub fn core(&self) -> Result<Vec<usize>, IdentifyError> {
        let f = self.discernibility_function(&ReductLimits::default())?;
        let m = f
            .iter()
            .filter(|c| c.count_ones() == 1)
            .fold(0, |acc, c| acc | c);
        Ok(Self::mask_to_attrs(m))
    }

    /// All reducts, exactly, as ascending attribute-index lists sorted by size and then
    /// lexicographically. A table whose positive region is empty (or that has one
    /// decision) has exactly one reduct, the empty set.
    pub fn reducts(&self, limits: &ReductLimits) -> Result<Vec<Vec<usize>>, IdentifyError> {
        let f = self.discernibility_function(limits)?;
        let tr = minimal_transversals(&f, limits.max_reducts)?;
        Ok(sort_masks(tr))
    }

    /// Johnson's greedy reduct with final pruning (see the module docs). Always a reduct.
    pub fn greedy_reduct(&self, limits: &ReductLimits) -> Result<Vec<usize>, IdentifyError> {
        let entries = self.discernibility_entries(limits)?;
        let m = self.attributes.len();
        let mut uncovered: Vec<AttrMask> = entries.clone();
        let mut chosen: Vec<usize> = Vec::new();
        let mut mask: AttrMask = 0;
        while !uncovered.is_empty() {
            let mut count = vec![0usize; m];
            for e in &uncovered {
                for (a, c) in count.iter_mut().enumerate() {
                    *c += (e >> a & 1) as usize;
                }
            }
            // Max count, ties to the lowest index.
            let mut best = 0;
            for a in 1..m {
                if count[a] > count[best] {
                    best = a;
                }
            }
            chosen.push(best);
            mask |= 1 << best;
            uncovered.retain(|e| e & (1 << best) == 0);
        }
        for &a in chosen.iter().rev() {
            let without = mask & !(1 << a);
            if entries.iter().all(|e| e & without != 0) {
                mask = without;
            }
        }
        Ok(Self::mask_to_attrs(mask))
    }

    fn make_rule(&self, conditions: Vec<(usize, u32)>, decision: u32, sizes: &[usize]) -> Rule {
        let mut matches = 0;
        let mut support = 0;
        for x in 0..self.len() {
            if conditions.iter().all(|&(a, v)| self.columns[a][x] == v) {
                matches += 1;
                if self.decisions[x] == decision {
                    support += 1;
                }
            }
        }
        let class_size = sizes[decision as usize];
        Rule {
            conditions,
            decision,
            support,
            matches,
            class_size,
            accuracy: if matches > 0 {
                support as f64 / matches as f64
            } else {
                0.0
            },
            coverage: if class_size > 0 {
                support as f64 / class_size as f64
            } else {
                0.0
            },
        }
    }

    /// The rules of one reduct (or any attribute set): the table projected on `attrs`,
    /// one rule per distinct value combination and decision, in the order the
    /// combinations first occur (the paper's Table 6 for each reduct).
    pub fn reduct_rules(&self, attrs: &[usize]) -> Result<Vec<Rule>, IdentifyError> {
        let mut attrs = attrs.to_vec();
        attrs.sort_unstable();
        attrs.dedup();
        let classes = self.classes(&attrs)?;
        let sizes = self.class_sizes();
        let mut out = Vec::new();
        for class in classes {
            let mut ds: Vec<u32> = Vec::new();
            for &x in &class {
                if !ds.contains(&self.decisions[x]) {
                    ds.push(self.decisions[x]);
                }
            }
            let x0 = class[0];
            for d in ds {
                let cond = attrs.iter().map(|&a| (a, self.columns[a][x0])).collect();
                out.push(self.make_rule(cond, d, &sizes));
            }
        }
        Ok(out)
    }

    /// The value-reduced minimal rules (see the module docs), in order of the first
    /// object that yields them; duplicates removed.
    pub fn minimal_rules(&self, limits: &ReductLimits) -> Result<Vec<Rule>, IdentifyError> {
        self.check_mask_width()?;
        let (rows, members, pure) = self.distinct_rows();
        let sizes = self.class_sizes();
        let mut seen: HashSet<(Vec<(usize, u32)>, u32)> = HashSet::new();
        let mut out = Vec::new();
        let mut order: Vec<usize> = (0..rows.len()).collect();
        order.sort_by_key(|&i| members[i][0]);
        for i in order {
            match pure[i] {
                Some(d) => {
                    let mut clauses = Vec::new();
                    for j in 0..rows.len() {
                        // Every object of another decision must be told apart.
                        let differs = match pure[j] {
                            Some(e) => e != d,
                            None => true,
                        };
                        if j != i && differs {
                            clauses.push(Self::diff_mask(&rows[i], &rows[j]));
                        }
                    }
                    let tr = minimal_transversals(&absorb(clauses), limits.max_reducts)?;
                    for t in sort_masks(tr) {
                        let cond: Vec<(usize, u32)> = t.iter().map(|&a| (a, rows[i][a])).collect();
                        if seen.insert((cond.clone(), d)) {
                            out.push(self.make_rule(cond, d, &sizes));
                        }
                    }
                }
                None => {
                    let mut ds: Vec<u32> = Vec::new();
                    for &x in &members[i] {
                        if !ds.contains(&self.decisions[x]) {
                            ds.push(self.decisions[x]);
                        }
                    }
                    for d in ds {
                        let cond: Vec<(usize, u32)> = rows[i].iter().copied().enumerate().collect();
                        if seen.insert((cond.clone(), d)) {
                            out.push(self.make_rule(cond, d, &sizes));
                        }
                    }
                }
            }
        }
        Ok(out)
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

/// A decision rule `IF a1 = v1 AND … THEN d = class`, with its quality on the table it
/// was derived from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Rule {
    /// `(attribute index, value code)`, ascending attribute index.
    pub conditions: Vec<(usize, u32)>,
    /// Decision code.
    pub decision: u32,
    /// Objects matching the conditions and the decision.
    pub support: usize,
    /// Objects matching the conditions.
    pub matches: usize,
    /// Objects of the decision class.
    pub class_size: usize,
    /// `support / matches` (confidence).
    pub accuracy: f64,
    /// `support / class_size`.
    pub coverage: f64,
}

impl Rule {
    /// True when an encoded object (value codes, `None` = unseen value) satisfies every
    /// condition.
    pub fn matches_codes(&self, object: &[Option<u32>]) -> bool {
        self.conditions
            .iter()
            .all(|&(a, v)| object.get(a).copied().flatten() == Some(v))
    }
}

mod classifier;
mod render;
mod transversal;

pub use classifier::{Prediction, RuleClassifier};
use transversal::sort_masks;
pub use transversal::{absorb, minimal_transversals};

#[cfg(test)]
mod tests {
    use super::*;

    fn table(rows: &[&[u32]], d: &[&str]) -> DecisionTable {
        let m = rows[0].len();
        DecisionTable::from_levels(
            (0..m).map(|a| format!("A{a}")).collect(),
            "d".into(),
            &rows.iter().map(|r| r.to_vec()).collect::<Vec<_>>(),
            &d.iter().map(|s| s.to_string()).collect::<Vec<_>>(),
        )
        .unwrap()
    }

    #[test]
    fn transversals_of_small_families() {
        // (a ∨ b) ∧ (b ∨ c) → {b}, {a, c}
        let t = sort_masks(minimal_transversals(&absorb(vec![0b011, 0b110]), 100).unwrap());
        assert_eq!(t, vec![vec![1], vec![0, 2]]);
        assert_eq!(minimal_transversals(&[], 10).unwrap(), vec![0]);
        assert!(minimal_transversals(&[0], 10).unwrap().is_empty());
        assert!(matches!(
            minimal_transversals(&[0b11, 0b1100, 0b110000], 4),
            Err(IdentifyError::TooLarge { .. })
        ));
    }

    #[test]
    fn inconsistent_table_keeps_positive_region() {
        // Objects 0 and 1 are identical with different decisions (boundary).
        let t = table(&[&[1, 1], &[1, 1], &[2, 1], &[2, 2]], &["a", "b", "a", "b"]);
        assert!(!t.is_consistent());
        assert_eq!(t.positive_region(&[0, 1]).unwrap(), vec![2, 3]);
        assert_eq!(t.gamma(&[0, 1]).unwrap(), 0.5);
        // Only A1 tells 2 from 3, and {A1} alone keeps objects 2, 3 apart from 0, 1? No:
        // object 2 (2,1) and object 0 (1,1, boundary) differ only in A0.
        let r = t.reducts(&ReductLimits::default()).unwrap();
        assert_eq!(r, vec![vec![0, 1]]);
        assert!(t.is_reduct(&r[0]).unwrap());
        assert_eq!(
            t.greedy_reduct(&ReductLimits::default()).unwrap(),
            vec![0, 1]
        );
    }

    #[test]
    fn classifier_votes_and_unknown() {
        let t = table(&[&[1, 1], &[1, 2], &[2, 1], &[2, 2]], &["x", "x", "y", "y"]);
        let rules = t.reduct_rules(&[0]).unwrap();
        assert_eq!(rules.len(), 2);
        let c = RuleClassifier::new(&t, rules);
        assert_eq!(c.predict(&["2", "9"]).unwrap().label, "y");
        let u = c.predict(&["7", "1"]).unwrap();
        assert_eq!(u.class, None);
        assert_eq!(u.label, "unknown");
        assert!(c.predict(&["1"]).is_err());
    }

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
