//! The discernibility matrix of a [`DecisionTable`] and what comes of it: the
//! discernibility function, the core, all reducts (Berge's transversals) and Johnson's
//! greedy reduct.

use super::transversal::sort_masks;
use super::{
    AttrMask, DecisionTable, MAX_MASK_ATTRIBUTES, ReductLimits, RowGroups, absorb,
    minimal_transversals,
};
use crate::identify::IdentifyError;
use std::collections::HashSet;

impl DecisionTable {
    pub(super) fn check_mask_width(&self) -> Result<(), IdentifyError> {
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
    pub(super) fn distinct_rows(&self) -> RowGroups {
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

    pub(super) fn diff_mask(r: &[u32], s: &[u32]) -> AttrMask {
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
}

#[cfg(test)]
mod tests {
    use super::super::levels as table;
    use super::*;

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
}
