//! The directional test: a one-sided matched test of the six offsets along each trained
//! fault class's direction, beside the PCA's SPE and T².
//!
//! SPE and T² test for a shift in *any* direction of the six offsets; a fault of a
//! trained class shifts them along (roughly) one known direction `u_c`, the mean offsets
//! of the class's labelled training operations. Along a known direction the most
//! powerful test of a shift `a > 0` under Gaussian healthy noise is one-dimensional:
//!
//! `t_c(z) = w_cᵀ (z − μ)`, `w_c = S⁻¹ u_c / √(u_cᵀ S⁻¹ u_c)`,
//!
//! with `μ`, `S` the mean and covariance (`n − 1` denominator) of the healthy training
//! offsets (the PCA's rows). A shift `a·u_c` moves `t_c` by `a √(u_cᵀ S⁻¹ u_c)`, the
//! whole Mahalanobis length of the shift, against a limit of one standard normal
//! quantile; the PCA's limits are quantiles of statistics with several degrees of
//! freedom (with six offsets at α = 0.999 about 1.2–1.4 times further out), so a
//! small fault along a trained direction is detected earlier. A fault in another
//! direction is left to SPE and T² as before.
//!
//! # Limit
//!
//! `t_c > τ` for any class `c`, `τ = s · Φ⁻¹(1 − α/k)` over the `k` directions (Bonferroni:
//! the family's false-alarm rate is at most `α` under the model). `μ` and `S` come from
//! about a hundred operations, so a new operation's `t_c` scatters more than the training
//! rows' own: `s` is measured on the training rows held out in turn,
//! `s = max(1, √(Σ_i Σ_c t_{c,−i}(x_i)² / (n k)))`, where `t_{c,−i}` uses the mean and
//! covariance of the other `n − 1` rows (downdated: `SS_{−i} = SS − n/(n−1) d dᵀ`,
//! `d = x_i − μ`). The golden values come from numpy refitting on every `n − 1` rows
//! (`tests/fixtures/diagnose/make_directional.py`).
//!
//! The fitted test is the static model's (the training set's healthy scatter). A door's
//! own detector in a history ([`crate::door`]) runs the same rate and directions on the
//! door's own offsets against the fleet calibration's within-door covariance `W`
//! ([`DirectionalTest::from_filters`]: `w = W⁻¹d/√(dᵀW⁻¹d)`, limit widened by
//! `√(1 + 1/n)` for a reference that is the mean of `n` commissioning operations).

use super::DiagnoseError;
use nalgebra::{Matrix6, Vector6};
use serde::{Deserialize, Serialize};

/// One trained fault class's matched filter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultDirection {
    /// The fault class.
    pub class: String,
    /// The class's mean training offsets, Table 2 order.
    pub direction: [f64; 6],
    /// The filter `w_c = S⁻¹u / √(uᵀS⁻¹u)`.
    pub weights: [f64; 6],
}

/// The fitted directional test (see the [module docs](self)).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DirectionalTest {
    /// Family-wise false-alarm rate `α` of the test.
    pub alpha: f64,
    /// Mean of the healthy training offsets.
    pub mean: [f64; 6],
    /// One filter per trained fault class.
    pub directions: Vec<FaultDirection>,
    /// The leave-one-out scale `s` (≥ 1).
    pub scale: f64,
    /// The limit `τ`.
    pub limit: f64,
    /// Healthy rows the test was fitted on.
    pub n_train: usize,
}

/// The largest statistic of one operation and its class.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DirectionalScore {
    /// Index into [`DirectionalTest::directions`].
    pub direction: usize,
    /// `max_c t_c`.
    pub t: f64,
}

fn fit_err(message: impl Into<String>) -> DiagnoseError {
    DiagnoseError::Train {
        message: format!("directional test: {}", message.into()),
    }
}

/// `S⁻¹u` and `uᵀS⁻¹u` for each direction, from a covariance matrix.
fn filters(cov: &Matrix6<f64>, dirs: &[Vector6<f64>]) -> Option<Vec<Vector6<f64>>> {
    let chol = cov.cholesky()?;
    dirs.iter()
        .map(|u| {
            let v = chol.solve(u);
            let q = u.dot(&v);
            (q.is_finite() && q > 0.0).then(|| v / q.sqrt())
        })
        .collect()
}

impl DirectionalTest {
    /// Fits the test on healthy offsets `rows` and per-class mean fault offsets
    /// `directions` at family-wise rate `alpha` in (0, 0.5). Needs at least 9 rows, a
    /// positive-definite covariance and a non-zero direction per class; a class whose
    /// direction is zero is left out, and no class left is an error.
    pub fn fit(
        rows: &[[f64; 6]],
        directions: &[(String, [f64; 6])],
        alpha: f64,
    ) -> Result<Self, DiagnoseError> {
        if !(alpha > 0.0 && alpha < 0.5) {
            return Err(fit_err(format!("α = {alpha} is not in (0, 0.5)")));
        }
        let n = rows.len();
        if n < 9 {
            return Err(fit_err(format!(
                "{n} healthy operations; at least 9 are needed"
            )));
        }
        if rows.iter().flatten().any(|v| !v.is_finite()) {
            return Err(fit_err("the healthy offsets are not all finite"));
        }
        let kept: Vec<(&String, Vector6<f64>)> = directions
            .iter()
            .filter_map(|(c, d)| {
                let u = Vector6::from_column_slice(d);
                let norm = u.norm();
                (norm.is_finite() && norm > 0.0).then(|| (c, u / norm))
            })
            .collect();
        if kept.is_empty() {
            return Err(fit_err("no fault class with a non-zero direction"));
        }
        let xs: Vec<Vector6<f64>> = rows.iter().map(|r| Vector6::from_column_slice(r)).collect();
        let nf = n as f64;
        let mean = xs.iter().sum::<Vector6<f64>>() / nf;
        let mut ss = Matrix6::<f64>::zeros();
        for x in &xs {
            let d = x - mean;
            ss += d * d.transpose();
        }
        let dirs: Vec<Vector6<f64>> = kept.iter().map(|(_, u)| *u).collect();
        let w = filters(&(ss / (nf - 1.0)), &dirs)
            .ok_or_else(|| fit_err("the healthy offsets' covariance is singular"))?;
        // Leave-one-out: each row against the mean and covariance of the others.
        let mut sum_t2 = 0.0;
        for x in &xs {
            let d = x - mean;
            let ss_i = ss - d * d.transpose() * (nf / (nf - 1.0));
            let mean_i = (mean * nf - x) / (nf - 1.0);
            let w_i = filters(&(ss_i / (nf - 2.0)), &dirs).ok_or_else(|| {
                fit_err("the healthy offsets' covariance without one operation is singular")
            })?;
            let e = x - mean_i;
            sum_t2 += w_i.iter().map(|wc| wc.dot(&e).powi(2)).sum::<f64>();
        }
        let k = dirs.len() as f64;
        let scale = (sum_t2 / (nf * k)).sqrt().max(1.0);
        let z = normal_upper_quantile(alpha / k)?;
        Ok(Self {
            alpha,
            mean: std::array::from_fn(|j| mean[j]),
            directions: kept
                .iter()
                .zip(&w)
                .map(|((c, u), wc)| FaultDirection {
                    class: (*c).clone(),
                    direction: std::array::from_fn(|j| u[j]),
                    weights: std::array::from_fn(|j| wc[j]),
                })
                .collect(),
            scale,
            limit: scale * z,
            n_train: n,
        })
    }

    /// A test from given filters (`w_c` per class, against `mean`), at family-wise rate
    /// `alpha`, its limit `scale · Φ⁻¹(1 − α/k)`: for a covariance known from elsewhere
    /// (a fleet calibration's within-door one, [`crate::door`]).
    pub fn from_filters(
        alpha: f64,
        mean: [f64; 6],
        directions: Vec<FaultDirection>,
        scale: f64,
        n_train: usize,
    ) -> Result<Self, DiagnoseError> {
        if !(alpha > 0.0 && alpha < 0.5) {
            return Err(fit_err(format!("α = {alpha} is not in (0, 0.5)")));
        }
        if directions.is_empty() || !(scale.is_finite() && scale >= 1.0) {
            return Err(fit_err("no direction, or a scale below 1"));
        }
        let z = normal_upper_quantile(alpha / directions.len() as f64)?;
        let t = Self {
            alpha,
            mean,
            directions,
            scale,
            limit: scale * z,
            n_train,
        };
        t.check().map_err(fit_err)?;
        Ok(t)
    }

    /// Checks a test read from a model file.
    pub fn check(&self) -> Result<(), String> {
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if self.directions.is_empty() {
            return Err("the directional test has no directions".into());
        }
        if !(self.limit.is_finite() && self.limit > 0.0 && self.scale >= 1.0) {
            return Err(format!(
                "the directional test's limit {} or scale {} is out of range",
                self.limit, self.scale
            ));
        }
        if !finite(&self.mean) || self.directions.iter().any(|d| !finite(&d.weights)) {
            return Err("the directional test has non-finite values".into());
        }
        Ok(())
    }

    /// The largest `t_c` of offsets `z` and its direction.
    pub fn score(&self, z: &[f64; 6]) -> DirectionalScore {
        let mut best = DirectionalScore {
            direction: 0,
            t: f64::NEG_INFINITY,
        };
        for (i, d) in self.directions.iter().enumerate() {
            let t: f64 = (0..6).map(|j| d.weights[j] * (z[j] - self.mean[j])).sum();
            if t > best.t {
                best = DirectionalScore { direction: i, t };
            }
        }
        best
    }

    /// The explanation of an alarm by this test alone, for a diagnosis' `reason`.
    pub fn remark(&self, s: DirectionalScore) -> String {
        let class = self
            .directions
            .get(s.direction)
            .map_or("?", |d| d.class.as_str());
        format!(
            "directional test along `{class}`: {:.2} > {:.2} (SPE and T² within their limits)",
            s.t, self.limit
        )
    }
}

/// `Φ⁻¹(1 − p)`.
fn normal_upper_quantile(p: f64) -> Result<f64, DiagnoseError> {
    use statrs::distribution::{ContinuousCDF, Normal};
    let n = Normal::new(0.0, 1.0).map_err(|e| fit_err(e.to_string()))?;
    Ok(-n.inverse_cdf(p))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rows(n: usize) -> Vec<[f64; 6]> {
        // A deterministic, full-rank cloud (no RNG needed).
        (0..n)
            .map(|i| {
                let a = i as f64;
                std::array::from_fn(|j| {
                    let b = j as f64 + 1.0;
                    0.02 * (a * 0.37 * b).sin() + 0.01 * (a * 1.13 + b * b).cos()
                })
            })
            .collect()
    }

    #[test]
    fn a_shift_along_a_direction_raises_its_statistic_and_bad_input_is_an_error() {
        let h = rows(60);
        let u = [0.1, 0.3, 0.2, 0.0, 0.5, 0.2];
        let t = DirectionalTest::fit(&h, &[("roller".into(), u)], 1e-4).expect("fit");
        assert!(t.scale >= 1.0 && t.limit > 3.7, "{t:?}");
        t.check().expect("valid");
        let base = t.score(&t.mean);
        assert!(base.t.abs() < 1e-12);
        let shifted: [f64; 6] = std::array::from_fn(|j| t.mean[j] + 0.5 * u[j]);
        let against: [f64; 6] = std::array::from_fn(|j| t.mean[j] - 0.5 * u[j]);
        assert!(t.score(&shifted).t > 0.0 && t.score(&against).t < 0.0);
        assert!(t.remark(t.score(&shifted)).contains("`roller`"));
        for (what, r) in [
            (
                "few rows",
                DirectionalTest::fit(&h[..8], &[("r".into(), u)], 1e-4),
            ),
            (
                "zero direction",
                DirectionalTest::fit(&h, &[("r".into(), [0.0; 6])], 1e-4),
            ),
            ("α", DirectionalTest::fit(&h, &[("r".into(), u)], 0.0)),
            (
                "singular",
                DirectionalTest::fit(&vec![[0.01; 6]; 20], &[("r".into(), u)], 1e-4),
            ),
        ] {
            assert!(r.is_err(), "{what}");
        }
        let mut nan = h.clone();
        nan[3][2] = f64::NAN;
        assert!(DirectionalTest::fit(&nan, &[("r".into(), u)], 1e-4).is_err());
    }
}
