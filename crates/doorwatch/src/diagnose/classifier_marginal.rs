//! The signature classifier on a subset of its features: the Gaussian class model
//! marginalised to them (the rows and columns of `S_q`, `C_f` and `m_f` that are kept),
//! for an operation one of whose strokes cannot give features — a stalled stroke, whose
//! door did not move, beside a stroke that did.
//!
//! Same decision as [`super::classifier`]: per class the magnitude `â` by the fixed
//! point `a ← mᵀΣ(a)⁻¹x / mᵀΣ(a)⁻¹m`, `d²` and the score `d² + ln det Σ(â)`, the lowest
//! score wins, `unknown` when its `d²` is over the χ²(k) quantile at the model's
//! `reject_confidence` (k = the number of features kept). Beside it the healthy
//! distance `d²_h = xᵀ S_q⁻¹ x` of the kept features, so that a caller can tell a stroke
//! that shows a fault from one that looks healthy (whose nearest class at a tiny
//! magnitude means nothing). Dense `k × k` Cholesky solves: this path is rare (a stalled
//! door), so nothing is precomputed for it.

use super::{ClassDecision, SignatureClassifier};
use crate::detect::limits::chi2_quantile;
use nalgebra::{DMatrix, DVector};

impl SignatureClassifier {
    /// Classifies the features `z` of the feature indices `keep` (`z[j]` is feature
    /// `keep[j]`) with the model marginalised to them. `None` when there is no class,
    /// `keep` is empty, out of range or not matched by `z`, or a covariance is not
    /// positive definite. The decision's `d2`/`per_class` are over the kept features;
    /// the second value is the healthy distance `d²_h`.
    pub fn classify_marginal(
        &self,
        z: &[f64],
        keep: &[usize],
        setting: Option<usize>,
    ) -> Option<(ClassDecision, f64)> {
        let p = self.file.features.len();
        let k = keep.len();
        if k == 0 || z.len() != k || keep.iter().any(|&j| j >= p) || self.file.classes.is_empty() {
            return None;
        }
        let sp = setting
            .and_then(|q| self.file.spreads.get(q))
            .unwrap_or(&self.file.pooled);
        let r = &self.file.correlation;
        let s = DMatrix::from_fn(k, k, |i, j| {
            let (a, b) = (keep[i], keep[j]);
            sp.sd[a] * sp.sd[b] * r[a * p + b]
        });
        let x = DVector::from_fn(k, |i, _| z[i] - sp.mean[keep[i]]);
        let d2_healthy = x.dot(&s.clone().cholesky()?.solve(&x));
        let mut per_class = Vec::with_capacity(self.file.classes.len());
        let mut best: Option<(usize, f64, f64, f64)> = None;
        for (f, c) in self.file.classes.iter().enumerate() {
            let m = DVector::from_fn(k, |i, _| c.direction[keep[i]]);
            let cf = DMatrix::from_fn(k, k, |i, j| c.scatter[keep[i] * p + keep[j]]);
            // a ← mᵀΣ(a)⁻¹x / mᵀΣ(a)⁻¹m from a = mᵀS⁻¹x / mᵀS⁻¹m, as the full model.
            let ratio = |a: f64| -> Option<f64> {
                let ch = (&s + &cf * (a * a)).cholesky()?;
                let w = ch.solve(&m);
                Some((w.dot(&x) / w.dot(&m)).max(1e-3))
            };
            let mut a = ratio(0.0)?;
            for _ in 0..12 {
                let next = ratio(a)?;
                let done = (next - a).abs() <= 1e-9 * a;
                a = next;
                if done {
                    break;
                }
            }
            let ch = (&s + &cf * (a * a)).cholesky()?;
            let res = &x - &m * a;
            let d2 = res.dot(&ch.solve(&res));
            let logdet = 2.0 * ch.l().diagonal().iter().map(|v| v.ln()).sum::<f64>();
            let score = d2 + logdet;
            per_class.push((d2, score));
            if best.is_none_or(|(_, sc, _, _)| score < sc) {
                best = Some((f, score, d2, a));
            }
        }
        let (f, _, d2, a) = best?;
        let threshold = chi2_quantile(k as f64, self.file.reject_confidence).ok()?;
        let decision = ClassDecision {
            best: f,
            unknown: d2.is_nan() || d2 > threshold,
            d2,
            magnitude: a,
            per_class,
        };
        Some((decision, d2_healthy))
    }

    /// The rejection threshold of [`classify_marginal`](Self::classify_marginal) on
    /// `k` features (the χ²(k) quantile at the model's `reject_confidence`).
    pub fn marginal_threshold(&self, k: usize) -> Option<f64> {
        chi2_quantile(k as f64, self.file.reject_confidence).ok()
    }
}
