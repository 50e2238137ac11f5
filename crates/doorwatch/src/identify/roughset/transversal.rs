//! Minimal hitting sets of attribute masks: absorption and Berge's transversal algorithm
//! (the reducts are the minimal transversals of the discernibility entries).

use super::{AttrMask, DecisionTable};
use crate::identify::IdentifyError;

/// `a ⊆ b` for attribute masks.
fn is_subset(a: AttrMask, b: AttrMask) -> bool {
    a & !b == 0
}

/// Removes duplicate entries and entries that contain another entry; sorts by size then
/// value.
pub fn absorb(mut entries: Vec<AttrMask>) -> Vec<AttrMask> {
    entries.sort_unstable_by_key(|&e| (e.count_ones(), e));
    entries.dedup();
    let mut kept: Vec<AttrMask> = Vec::with_capacity(entries.len());
    for e in entries {
        if !kept.iter().any(|&k| is_subset(k, e)) {
            kept.push(e);
        }
    }
    kept
}

/// All minimal hitting sets (minimal transversals) of a family of non-empty attribute
/// sets, by Berge's algorithm; `limit` guards the number of intermediate transversals.
/// The family `{}` has the single transversal `∅`. An empty member makes the family
/// unhittable: no transversal.
pub fn minimal_transversals(
    family: &[AttrMask],
    limit: usize,
) -> Result<Vec<AttrMask>, IdentifyError> {
    if family.contains(&0) {
        return Ok(Vec::new());
    }
    let mut tr: Vec<AttrMask> = vec![0];
    for &e in family {
        let (hit, miss): (Vec<AttrMask>, Vec<AttrMask>) = tr.iter().partition(|&&t| t & e != 0);
        if miss.is_empty() {
            continue;
        }
        let mut cand: Vec<AttrMask> = Vec::new();
        for &t in &miss {
            let mut bits = e;
            while bits != 0 {
                let b = bits & bits.wrapping_neg();
                bits &= bits - 1;
                let c = t | b;
                if !hit.iter().any(|&h| is_subset(h, c)) {
                    cand.push(c);
                }
            }
        }
        cand.sort_unstable_by_key(|&c| (c.count_ones(), c));
        cand.dedup();
        let mut next = hit;
        let base = next.len();
        for c in cand {
            if !next[base..].iter().any(|&k| is_subset(k, c)) {
                next.push(c);
            }
        }
        if next.len() > limit {
            return Err(IdentifyError::TooLarge {
                what: "minimal transversals (candidate reducts)".into(),
                found: next.len(),
                limit,
                hint: "use the greedy reduct, or raise `max_reducts`".into(),
            });
        }
        tr = next;
    }
    Ok(tr)
}

/// The masks as attribute lists, shortest first, then in lexicographic order.
pub(super) fn sort_masks(masks: Vec<AttrMask>) -> Vec<Vec<usize>> {
    let mut v: Vec<Vec<usize>> = masks
        .into_iter()
        .map(DecisionTable::mask_to_attrs)
        .collect();
    v.sort_by(|a, b| a.len().cmp(&b.len()).then_with(|| a.cmp(b)));
    v
}
