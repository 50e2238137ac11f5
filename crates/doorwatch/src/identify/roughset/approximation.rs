//! Indiscernibility classes, lower and upper approximations, the positive region, the
//! dependency degree γ and the reduct test of a [`DecisionTable`] (paper section 4.A).

use super::DecisionTable;
use crate::identify::IdentifyError;
use std::collections::HashMap;

impl DecisionTable {
    pub(super) fn check_attrs(&self, attrs: &[usize]) -> Result<(), IdentifyError> {
        match attrs.iter().find(|&&a| a >= self.attributes.len()) {
            Some(a) => Err(IdentifyError::table(format!(
                "attribute index {a} out of range ({} attributes)",
                self.attributes.len()
            ))),
            None => Ok(()),
        }
    }

    /// Class id per object for `U/IND(B)`; ids numbered by first occurrence.
    pub(super) fn class_ids(&self, attrs: &[usize]) -> (Vec<u32>, usize) {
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
    pub(super) fn pure(&self, attrs: &[usize]) -> Vec<bool> {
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
        self.union_of_classes(attrs, |c| c.iter().all(|&x| self.decisions[x] == class))
    }

    /// The upper approximation `B^*(X)` of the decision class `class`: objects whose
    /// `B`-class meets it.
    pub fn upper_approximation(
        &self,
        attrs: &[usize],
        class: u32,
    ) -> Result<Vec<usize>, IdentifyError> {
        self.union_of_classes(attrs, |c| c.iter().any(|&x| self.decisions[x] == class))
    }

    /// The objects of the `B`-classes that `keep` accepts, ascending.
    fn union_of_classes(
        &self,
        attrs: &[usize],
        keep: impl Fn(&[usize]) -> bool,
    ) -> Result<Vec<usize>, IdentifyError> {
        let mut out: Vec<usize> = self
            .classes(attrs)?
            .into_iter()
            .filter(|c| keep(c))
            .flatten()
            .collect();
        out.sort_unstable();
        Ok(out)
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
}
