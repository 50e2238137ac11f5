//! Discretization of continuous condition attributes into levels `1, 2, …, k` (paper
//! section 4, step 5: "dynamic hierarchical clustering", ref. 19).
//!
//! The paper does not describe its ref. 19. doorwatch implements the reading in NOTES.md:
//!
//! - **Hierarchical (default).** The values of one attribute are sorted; every distinct
//!   value starts as a cluster (equal values are never split). The adjacent pair of
//!   clusters with the smallest Ward cost
//!   `Δ = n_L n_R / (n_L + n_R) · (μ_R − μ_L)²` (the increase of the within-cluster sum
//!   of squares) is merged, until `k` clusters remain (default 3). Ties go to the
//!   leftmost pair. Cuts lie at the midpoints between adjacent clusters (largest value
//!   of the left cluster, smallest of the right). Only adjacent merges are considered,
//!   which for one-dimensional data keeps every cluster an interval.
//! - **Equal width:** `k` intervals of equal width over `[min, max]`.
//! - **Equal frequency:** cuts between the sorted values at ranks `j·n/k`, at the
//!   midpoint of the two neighbouring values; a cut that would fall between equal values
//!   is dropped (fewer levels rather than splitting ties).
//!
//! Cuts are fitted **per attribute** (default) or **pooled** over all attributes (one set
//! of cuts for every attribute — one reading of Table 5, where A8 and A9 are constant).
//!
//! **Dynamic step** (optional, needs the decisions): if the discretized table is less
//! consistent than the continuous one (its dependency γ is lower: objects of different
//! decisions became indiscernible), one level is added to the attribute (or the pooled
//! cut set) whose extra level raises γ most (ties: lowest index), repeatedly, until γ is
//! restored, no single extra level raises it, or every attribute has `max_levels`.
//!
//! A value maps to level `1 + #{cuts c : c ≤ value}`; a value equal to a cut goes up.
//! [`Cuts`] is the fitted model: it is serialised with the rest and applied unchanged to
//! new data (never refitted at prediction). Values beyond the training range fall in the
//! first or last level.

use super::IdentifyError;
use super::roughset::DecisionTable;
use serde::{Deserialize, Serialize};

/// How cut points are chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum DiscretizeMethod {
    /// Agglomerative Ward clustering of adjacent sorted values (the paper's choice).
    #[default]
    Hierarchical,
    /// Equal-width intervals over the observed range.
    EqualWidth,
    /// Equal-frequency intervals (quantiles).
    EqualFrequency,
}

/// Settings of the discretizer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DiscretizerConfig {
    /// Method. Default `hierarchical`.
    pub method: DiscretizeMethod,
    /// Number of levels `k` per attribute (the paper: 3). Default 3; at least 1.
    pub levels: usize,
    /// One set of cuts for all attributes. Default `false` (per attribute).
    pub pooled: bool,
    /// Add levels where discretization loses consistency (needs decisions). Default
    /// `false`.
    pub dynamic: bool,
    /// Upper bound on levels per attribute in the dynamic step. Default 6.
    pub max_levels: usize,
}

impl Default for DiscretizerConfig {
    fn default() -> Self {
        Self {
            method: DiscretizeMethod::Hierarchical,
            levels: 3,
            pooled: false,
            dynamic: false,
            max_levels: 6,
        }
    }
}

/// Fitted cut points: the discretization model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cuts {
    /// Ascending cut points per attribute (with `pooled`, the same list for each).
    pub cuts: Vec<Vec<f64>>,
    /// The settings they were fitted with.
    pub config: DiscretizerConfig,
}

impl DiscretizerConfig {
    /// Validates the settings.
    pub fn check(&self) -> Result<(), IdentifyError> {
        if self.levels == 0 {
            return Err(IdentifyError::config("levels", "must be at least 1"));
        }
        if self.levels > 1000 {
            return Err(IdentifyError::config("levels", "at most 1000"));
        }
        if self.dynamic && self.max_levels < self.levels {
            return Err(IdentifyError::config(
                "max_levels",
                format!("{} is below `levels` = {}", self.max_levels, self.levels),
            ));
        }
        Ok(())
    }

    fn check_columns(columns: &[Vec<f64>]) -> Result<usize, IdentifyError> {
        let n = columns.first().map_or(0, Vec::len);
        for (a, c) in columns.iter().enumerate() {
            if c.len() != n {
                return Err(IdentifyError::Data {
                    attribute: a,
                    message: format!("{} values, expected {n} like attribute 0", c.len()),
                });
            }
            if let Some(k) = c.iter().position(|v| !v.is_finite()) {
                return Err(IdentifyError::Data {
                    attribute: a,
                    message: format!("object {k}: value {} is not finite", c[k]),
                });
            }
        }
        if n == 0 {
            return Err(IdentifyError::Data {
                attribute: 0,
                message: "no values to fit cuts on".into(),
            });
        }
        Ok(n)
    }

    fn cuts_for(&self, values: &[f64], k: usize) -> Vec<f64> {
        match self.method {
            DiscretizeMethod::Hierarchical => ward_cuts(values, k),
            DiscretizeMethod::EqualWidth => equal_width_cuts(values, k),
            DiscretizeMethod::EqualFrequency => equal_frequency_cuts(values, k),
        }
    }

    fn fit_levels(&self, columns: &[Vec<f64>], levels: &[usize]) -> Vec<Vec<f64>> {
        if self.pooled {
            let all: Vec<f64> = columns.iter().flatten().copied().collect();
            let c = self.cuts_for(&all, levels[0]);
            vec![c; columns.len()]
        } else {
            columns
                .iter()
                .zip(levels)
                .map(|(c, &k)| self.cuts_for(c, k))
                .collect()
        }
    }

    /// Fits cuts on `columns[a][x]` (attribute `a`, object `x`) without decisions. With
    /// `dynamic = true` use [`DiscretizerConfig::fit_with_decisions`].
    pub fn fit(&self, columns: &[Vec<f64>]) -> Result<Cuts, IdentifyError> {
        self.check()?;
        if self.dynamic {
            return Err(IdentifyError::config(
                "dynamic",
                "the dynamic step needs the decisions: call `fit_with_decisions`",
            ));
        }
        Self::check_columns(columns)?;
        let levels = vec![self.levels; columns.len()];
        Ok(Cuts {
            cuts: self.fit_levels(columns, &levels),
            config: self.clone(),
        })
    }

    /// Fits cuts, running the dynamic step (if enabled) against the decisions.
    pub fn fit_with_decisions(
        &self,
        columns: &[Vec<f64>],
        decisions: &[String],
    ) -> Result<Cuts, IdentifyError> {
        self.check()?;
        let n = Self::check_columns(columns)?;
        if decisions.len() != n {
            return Err(IdentifyError::Data {
                attribute: 0,
                message: format!("{} decisions for {n} objects", decisions.len()),
            });
        }
        let m = columns.len();
        let mut levels = vec![self.levels; m];
        let mut cuts = self.fit_levels(columns, &levels);
        if self.dynamic && m > 0 {
            let names: Vec<String> = (0..m).map(|a| format!("A{a}")).collect();
            let gamma_of = |cuts: &[Vec<f64>]| -> Result<f64, IdentifyError> {
                let rows: Vec<Vec<u32>> = (0..n)
                    .map(|x| (0..m).map(|a| level_of(&cuts[a], columns[a][x])).collect())
                    .collect();
                let t = DecisionTable::from_levels(names.clone(), "d".into(), &rows, decisions)?;
                t.gamma(&t.all_attrs())
            };
            // Consistency of the continuous table: values as exact categories.
            let raw_rows: Vec<Vec<String>> = (0..n)
                .map(|x| {
                    (0..m)
                        .map(|a| columns[a][x].to_bits().to_string())
                        .collect()
                })
                .collect();
            let raw = DecisionTable::new(names.clone(), "d".into(), &raw_rows, decisions, None)?;
            let target = raw.gamma(&raw.all_attrs())?;
            let mut g = gamma_of(&cuts)?;
            while g < target {
                let candidates: Vec<usize> = if self.pooled {
                    vec![0]
                } else {
                    (0..m).collect()
                };
                let mut best: Option<(f64, usize, Vec<Vec<f64>>)> = None;
                for a in candidates {
                    if levels[a] >= self.max_levels {
                        continue;
                    }
                    let mut lv = levels.clone();
                    if self.pooled {
                        lv.iter_mut().for_each(|l| *l += 1);
                    } else {
                        lv[a] += 1;
                    }
                    let trial = self.fit_levels(columns, &lv);
                    let gt = gamma_of(&trial)?;
                    if best.as_ref().is_none_or(|(bg, _, _)| gt > *bg) {
                        best = Some((gt, a, trial));
                    }
                }
                match best {
                    Some((gt, a, trial)) if gt > g => {
                        if self.pooled {
                            levels.iter_mut().for_each(|l| *l += 1);
                        } else {
                            levels[a] += 1;
                        }
                        cuts = trial;
                        g = gt;
                    }
                    _ => break,
                }
            }
        }
        Ok(Cuts {
            cuts,
            config: self.clone(),
        })
    }
}

fn level_of(cuts: &[f64], value: f64) -> u32 {
    1 + cuts.partition_point(|&c| c <= value) as u32
}

impl Cuts {
    /// Number of attributes.
    pub fn len(&self) -> usize {
        self.cuts.len()
    }
    /// True without attributes.
    pub fn is_empty(&self) -> bool {
        self.cuts.is_empty()
    }
    /// Number of levels of attribute `a` (cuts + 1).
    pub fn levels(&self, a: usize) -> usize {
        self.cuts.get(a).map_or(0, |c| c.len() + 1)
    }

    /// The level (1-based, like the paper's Table 5) of `value` for attribute `a`.
    pub fn apply(&self, a: usize, value: f64) -> Result<u32, IdentifyError> {
        let cuts = self.cuts.get(a).ok_or_else(|| IdentifyError::Data {
            attribute: a,
            message: format!("no such attribute (the cuts have {})", self.cuts.len()),
        })?;
        if !value.is_finite() {
            return Err(IdentifyError::Data {
                attribute: a,
                message: format!("value {value} is not finite"),
            });
        }
        Ok(level_of(cuts, value))
    }

    /// Levels of one object's values (one per attribute) into `out`.
    pub fn apply_row(&self, row: &[f64], out: &mut [u32]) -> Result<(), IdentifyError> {
        if row.len() != self.cuts.len() || out.len() != self.cuts.len() {
            return Err(IdentifyError::Data {
                attribute: 0,
                message: format!(
                    "{} values and {} outputs for {} attributes",
                    row.len(),
                    out.len(),
                    self.cuts.len()
                ),
            });
        }
        for (a, (&v, o)) in row.iter().zip(out.iter_mut()).enumerate() {
            *o = self.apply(a, v)?;
        }
        Ok(())
    }
}

/// Distinct sorted values with their multiplicities.
fn distinct(values: &[f64]) -> (Vec<f64>, Vec<usize>) {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let mut xs: Vec<f64> = Vec::new();
    let mut ns: Vec<usize> = Vec::new();
    for x in v {
        if xs.last() == Some(&x) {
            if let Some(n) = ns.last_mut() {
                *n += 1;
            }
        } else {
            xs.push(x);
            ns.push(1);
        }
    }
    (xs, ns)
}

/// Ward cost of merging two clusters (count, mean).
fn ward(nl: f64, ml: f64, nr: f64, mr: f64) -> f64 {
    nl * nr / (nl + nr) * (mr - ml) * (mr - ml)
}

/// Cuts of the agglomerative Ward clustering of sorted 1-D values into `k` clusters.
pub fn ward_cuts(values: &[f64], k: usize) -> Vec<f64> {
    let (xs, ns) = distinct(values);
    // Clusters as (count, mean, min, max) in order.
    let mut cl: Vec<(f64, f64, f64, f64)> = xs
        .iter()
        .zip(&ns)
        .map(|(&x, &n)| (n as f64, x, x, x))
        .collect();
    let k = k.max(1);
    // O(m²) in the number of distinct values with a linear scan per merge; costs of
    // untouched neighbours are cached so a merge updates two entries.
    let mut cost: Vec<f64> = cl
        .windows(2)
        .map(|w| ward(w[0].0, w[0].1, w[1].0, w[1].1))
        .collect();
    while cl.len() > k {
        let mut best = 0;
        for j in 1..cost.len() {
            if cost[j] < cost[best] {
                best = j;
            }
        }
        let (l, r) = (cl[best], cl[best + 1]);
        let n = l.0 + r.0;
        let merged = (n, (l.0 * l.1 + r.0 * r.1) / n, l.2, r.3);
        cl[best] = merged;
        cl.remove(best + 1);
        cost.remove(best);
        if best > 0 {
            let p = cl[best - 1];
            cost[best - 1] = ward(p.0, p.1, merged.0, merged.1);
        }
        if best < cost.len() {
            let q = cl[best + 1];
            cost[best] = ward(merged.0, merged.1, q.0, q.1);
        }
    }
    cl.windows(2).map(|w| 0.5 * (w[0].3 + w[1].2)).collect()
}

/// Cuts of `k` equal-width intervals over `[min, max]` (none when the values are equal).
pub fn equal_width_cuts(values: &[f64], k: usize) -> Vec<f64> {
    let lo = values.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if hi <= lo || hi.is_nan() || lo.is_nan() {
        return Vec::new();
    }
    (1..k.max(1))
        .map(|j| lo + (hi - lo) * j as f64 / k as f64)
        .collect()
}

/// Cuts of `k` equal-frequency intervals; a cut between equal values is dropped.
pub fn equal_frequency_cuts(values: &[f64], k: usize) -> Vec<f64> {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    let mut cuts: Vec<f64> = Vec::new();
    for j in 1..k.max(1) {
        let p = j * n / k;
        if p == 0 || p >= n || v[p - 1] == v[p] {
            continue;
        }
        let c = 0.5 * (v[p - 1] + v[p]);
        if cuts.last().is_none_or(|&l| c > l) {
            cuts.push(c);
        }
    }
    cuts
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Exhaustive check: the greedy adjacent Ward merge equals a brute-force replay that
    /// recomputes every adjacent cost from scratch at each step.
    fn ward_reference(values: &[f64], k: usize) -> Vec<f64> {
        let (xs, ns) = distinct(values);
        let mut groups: Vec<Vec<f64>> = xs.iter().zip(&ns).map(|(&x, &n)| vec![x; n]).collect();
        let stat = |g: &Vec<f64>| (g.len() as f64, g.iter().sum::<f64>() / g.len() as f64);
        while groups.len() > k.max(1) {
            let mut best = (f64::INFINITY, 0);
            for j in 0..groups.len() - 1 {
                let (a, b) = (stat(&groups[j]), stat(&groups[j + 1]));
                let c = ward(a.0, a.1, b.0, b.1);
                if c < best.0 {
                    best = (c, j);
                }
            }
            let r = groups.remove(best.1 + 1);
            groups[best.1].extend(r);
        }
        groups
            .windows(2)
            .map(|w| {
                let lmax = w[0].iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let rmin = w[1].iter().copied().fold(f64::INFINITY, f64::min);
                0.5 * (lmax + rmin)
            })
            .collect()
    }

    #[test]
    fn ward_matches_reference_and_separates_groups() {
        let v = [0.10, 0.12, 0.11, 0.50, 0.52, 0.90, 0.91, 0.92, 0.12];
        let c = ward_cuts(&v, 3);
        assert_eq!(c.len(), 2);
        assert!(
            c[0] > 0.12 && c[0] < 0.50 && c[1] > 0.52 && c[1] < 0.90,
            "{c:?}"
        );
        let mut s: u64 = 7;
        for _ in 0..200 {
            let n = 1 + (s % 30) as usize;
            let vals: Vec<f64> = (0..n)
                .map(|_| {
                    s = s
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    ((s >> 33) % 17) as f64 / 4.0
                })
                .collect();
            for k in 1..5 {
                assert_eq!(
                    ward_cuts(&vals, k),
                    ward_reference(&vals, k),
                    "{vals:?} k={k}"
                );
            }
        }
    }

    #[test]
    fn levels_are_one_based_and_cuts_go_up() {
        let cfg = DiscretizerConfig {
            method: DiscretizeMethod::EqualWidth,
            ..Default::default()
        };
        let cuts = cfg.fit(&[vec![0.0, 3.0, 1.0, 2.0]]).unwrap();
        assert_eq!(cuts.cuts[0], vec![1.0, 2.0]);
        assert_eq!(cuts.apply(0, -5.0).unwrap(), 1);
        assert_eq!(cuts.apply(0, 1.0).unwrap(), 2);
        assert_eq!(cuts.apply(0, 2.5).unwrap(), 3);
        assert_eq!(cuts.apply(0, 99.0).unwrap(), 3);
        assert!(cuts.apply(0, f64::NAN).is_err());
        assert!(cuts.apply(1, 0.0).is_err());
    }

    #[test]
    fn equal_frequency_keeps_ties_together() {
        // Ranks 2 and 4: the first falls between equal values and is dropped.
        let c = equal_frequency_cuts(&[1.0, 1.0, 1.0, 1.0, 2.0, 3.0], 3);
        assert_eq!(c, vec![1.5]);
        let c = equal_frequency_cuts(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0], 3);
        assert_eq!(c, vec![2.5, 4.5]);
    }

    #[test]
    fn dynamic_step_restores_consistency() {
        // Two groups per attribute on A0 hide a decision boundary that a third level
        // separates.
        let a0 = vec![0.0, 0.1, 0.2, 5.0, 5.1, 10.0, 10.1];
        let a1 = vec![1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0];
        let d: Vec<String> = ["a", "a", "b", "b", "b", "c", "c"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let cfg = DiscretizerConfig {
            levels: 3,
            dynamic: true,
            ..Default::default()
        };
        let cols = vec![a0, a1];
        let plain = DiscretizerConfig {
            dynamic: false,
            ..cfg.clone()
        }
        .fit(&cols)
        .unwrap();
        let dynamic = cfg.fit_with_decisions(&cols, &d).unwrap();
        assert!(dynamic.levels(0) > plain.levels(0), "{dynamic:?}");
        let lv: Vec<u32> = cols[0]
            .iter()
            .map(|&v| dynamic.apply(0, v).unwrap())
            .collect();
        // Objects 1 (a) and 2 (b) must now differ.
        assert_ne!(lv[1], lv[2], "{lv:?}");
        assert!(cfg.fit(&cols).is_err());
    }
}
