//! Decision rules of a [`DecisionTable`]: the projection on a reduct (the paper's
//! Table 6) and the value-reduced minimal rules, each with support, accuracy and
//! coverage.

use super::transversal::sort_masks;
use super::{DecisionTable, ReductLimits, absorb, minimal_transversals};
use crate::identify::IdentifyError;
use serde::{Deserialize, Serialize};
use std::collections::HashSet;

impl DecisionTable {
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
