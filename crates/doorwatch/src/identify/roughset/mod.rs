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

mod approximation;
mod classifier;
mod reducts;
mod render;
mod rules;
mod table;
mod transversal;

pub use classifier::{Prediction, RuleClassifier};
pub use rules::Rule;
pub use transversal::{absorb, minimal_transversals};

use serde::{Deserialize, Serialize};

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

/// A small table of integer levels for the tests: attributes `A0, A1, …`, decision `d`.
#[cfg(test)]
fn levels(rows: &[&[u32]], d: &[&str]) -> DecisionTable {
    let m = rows[0].len();
    DecisionTable::from_levels(
        (0..m).map(|a| format!("A{a}")).collect(),
        "d".into(),
        &rows.iter().map(|r| r.to_vec()).collect::<Vec<_>>(),
        &d.iter().map(|s| s.to_string()).collect::<Vec<_>>(),
    )
    .unwrap()
}
