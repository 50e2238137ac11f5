//! Control limits of SPE, T² and φ at confidence α (paper eqs. 15–16, corrected by
//! NOTES.md; Yue & Qin 2001 for φ). Pure functions of the eigenvalues, the sample size
//! and α, usable on their own.

use super::{DetectError, SpeLimit, T2Limit};
use serde::{Deserialize, Serialize};
use statrs::distribution::{ChiSquared, Continuous, ContinuousCDF, FisherSnedecor, Normal};

/// Below this `h0` the Jackson–Mudholkar limit is not used: its exponent `1/h0` blows
/// up (and for `h0 ≤ 0` the formula is undefined), so Box's `g χ²_h` is used instead.
/// `h0` is 1/3 when the residual eigenvalues are equal and falls towards (and below) 0
/// when one residual eigenvalue dominates many small ones.
pub const JM_H0_MIN: f64 = 0.01;

/// The statistical limits the statistics are compared with.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Limits {
    /// SPE (Q) limit.
    pub spe: f64,
    /// Hotelling T² limit.
    pub t2: f64,
    /// Combined-index φ limit.
    pub phi: f64,
}

fn dist_err(what: &str, e: impl std::fmt::Display) -> DetectError {
    DetectError::Distribution {
        message: format!("{what}: {e}"),
    }
}

fn check_alpha(alpha: f64) -> Result<(), DetectError> {
    if alpha.is_finite() && alpha > 0.5 && alpha < 1.0 {
        Ok(())
    } else {
        Err(DetectError::Config {
            field: "alpha".into(),
            message: format!("the confidence level must satisfy 0.5 < α < 1, found {alpha}"),
        })
    }
}

/// `θ_i = Σ_j λ_j^i`, `i = 1, 2, 3`, over the given (residual) eigenvalues (eq. 15).
pub fn thetas(residual: &[f64]) -> [f64; 3] {
    let mut t = [0.0; 3];
    for &l in residual {
        t[0] += l;
        t[1] += l * l;
        t[2] += l * l * l;
    }
    t
}

/// `h0 = 1 − 2 θ1 θ3 / (3 θ2²)` (eq. 15 as completed by NOTES.md).
pub fn h0(theta: [f64; 3]) -> f64 {
    1.0 - 2.0 * theta[0] * theta[2] / (3.0 * theta[1] * theta[1])
}

/// `c_α`: the one-sided standard normal quantile `Φ⁻¹(α)` (2.3263 at α = 0.99).
pub fn c_alpha(alpha: f64) -> Result<f64, DetectError> {
    check_alpha(alpha)?;
    Ok(Normal::standard().inverse_cdf(alpha))
}

/// `χ²_k(α)`, the α-quantile of the χ² distribution with `k` (real, > 0) degrees of
/// freedom.
///
/// statrs' iterative `inverse_cdf` agrees with scipy only to ~1e-10; its result is
/// polished here by Newton steps on the upper tail, `x ← x + (Q(x) − (1 − α)) / f(x)`,
/// which brings it to ~1e-15.
pub fn chi2_quantile(k: f64, alpha: f64) -> Result<f64, DetectError> {
    check_alpha(alpha)?;
    let d =
        ChiSquared::new(k).map_err(|e| dist_err(&format!("χ² with {k} degrees of freedom"), e))?;
    let mut x = d.inverse_cdf(alpha);
    for _ in 0..4 {
        let pdf = d.pdf(x);
        let step = (d.sf(x) - (1.0 - alpha)) / pdf;
        if !(pdf > 0.0 && step.is_finite()) || x + step <= 0.0 {
            break;
        }
        x += step;
        if step.abs() <= 1e-16 * x {
            break;
        }
    }
    Ok(x)
}

/// `F_α(d1, d2)`, the α-quantile of Fisher–Snedecor's F distribution.
pub fn f_quantile(d1: f64, d2: f64, alpha: f64) -> Result<f64, DetectError> {
    check_alpha(alpha)?;
    let d = FisherSnedecor::new(d1, d2).map_err(|e| dist_err(&format!("F({d1}, {d2})"), e))?;
    Ok(d.inverse_cdf(alpha))
}

fn residual_theta(residual: &[f64]) -> Result<[f64; 3], DetectError> {
    if residual.iter().any(|l| !l.is_finite() || *l < 0.0) {
        return Err(DetectError::Degenerate {
            message: "residual eigenvalues must be finite and non-negative".into(),
        });
    }
    let t = thetas(residual);
    if residual.is_empty() || t[0] <= 0.0 || t[1] <= 0.0 {
        return Err(DetectError::Degenerate {
            message: "the residual subspace has no variance, so the SPE limit is undefined \
                      (keep fewer components, or remove exactly collinear variables)"
                .into(),
        });
    }
    Ok(t)
}

/// Jackson & Mudholkar's SPE limit (eq. 15, corrected):
/// `δ² = θ1 [c_α √(2 θ2 h0²) / θ1 + 1 + θ2 h0 (h0 − 1) / θ1²]^(1/h0)`.
///
/// Errors when `h0 <` [`JM_H0_MIN`] (use [`spe_limit`] for the automatic fallback).
pub fn spe_limit_jm(residual: &[f64], alpha: f64) -> Result<f64, DetectError> {
    let t = residual_theta(residual)?;
    let c = c_alpha(alpha)?;
    let h = h0(t);
    if h.is_nan() || h < JM_H0_MIN {
        return Err(DetectError::Degenerate {
            message: format!(
                "Jackson–Mudholkar SPE limit undefined: h0 = {h:.6} < {JM_H0_MIN} (use Box's limit)"
            ),
        });
    }
    let bracket =
        c * (2.0 * t[1] * h * h).sqrt() / t[0] + 1.0 + t[1] * h * (h - 1.0) / (t[0] * t[0]);
    if bracket.is_nan() || bracket <= 0.0 {
        return Err(DetectError::Degenerate {
            message: format!("Jackson–Mudholkar SPE limit undefined: bracket = {bracket} ≤ 0"),
        });
    }
    Ok(t[0] * bracket.powf(1.0 / h))
}

/// Box's SPE limit `δ² = g χ²_h(α)`, `g = θ2/θ1`, `h = θ1²/θ2`.
pub fn spe_limit_box(residual: &[f64], alpha: f64) -> Result<f64, DetectError> {
    let t = residual_theta(residual)?;
    let g = t[1] / t[0];
    let h = t[0] * t[0] / t[1];
    Ok(g * chi2_quantile(h, alpha)?)
}

/// The SPE limit actually computed, with what went into it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SpeLimitInfo {
    /// `δ²`.
    pub limit: f64,
    /// The method used (Box when Jackson–Mudholkar was asked for but `h0 <` [`JM_H0_MIN`]).
    pub method: SpeLimit,
    /// True when Jackson–Mudholkar was asked for and Box was used instead.
    pub fallback: bool,
    /// `θ1, θ2, θ3` of the residual eigenvalues.
    pub theta: [f64; 3],
    /// `h0` of Jackson–Mudholkar.
    pub h0: f64,
    /// `c_α`.
    pub c_alpha: f64,
    /// Box's `g = θ2/θ1`.
    pub box_g: f64,
    /// Box's `h = θ1²/θ2`.
    pub box_h: f64,
}

/// SPE limit by `method`, falling back from Jackson–Mudholkar to Box when `h0 <`
/// [`JM_H0_MIN`] (or the bracket of eq. 15 is not positive).
pub fn spe_limit(
    residual: &[f64],
    alpha: f64,
    method: SpeLimit,
) -> Result<SpeLimitInfo, DetectError> {
    let theta = residual_theta(residual)?;
    let c = c_alpha(alpha)?;
    let mut info = SpeLimitInfo {
        limit: f64::NAN,
        method,
        fallback: false,
        theta,
        h0: h0(theta),
        c_alpha: c,
        box_g: theta[1] / theta[0],
        box_h: theta[0] * theta[0] / theta[1],
    };
    match method {
        SpeLimit::Jm => match spe_limit_jm(residual, alpha) {
            Ok(v) => info.limit = v,
            Err(DetectError::Degenerate { .. }) => {
                info.limit = spe_limit_box(residual, alpha)?;
                info.method = SpeLimit::Box;
                info.fallback = true;
            }
            Err(e) => return Err(e),
        },
        SpeLimit::Box => info.limit = spe_limit_box(residual, alpha)?,
    }
    finite_positive("SPE limit", info.limit)?;
    Ok(info)
}

fn finite_positive(what: &str, v: f64) -> Result<f64, DetectError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(DetectError::Degenerate {
            message: format!("{what} is not a positive finite number ({v})"),
        })
    }
}

/// The T² limit `τ²` for `l` components fitted on `n` rows (eq. 16, corrected):
///
/// - [`T2Limit::F`] — `l (N² − 1) / (N (N − l)) · F_α(l, N − l)`;
/// - [`T2Limit::Beta`] — `(N − 1)² / N · Beta_α(l/2, (N − l − 1)/2)`, computed exactly
///   from `F_α(l, N − l − 1)` through `B = (l/(N−l−1)) F / (1 + (l/(N−l−1)) F)`;
/// - [`T2Limit::Chi2`] — `χ²_l(α)`.
///
/// Needs `1 ≤ l` and `N > l + 1`.
pub fn t2_limit(l: usize, n: usize, alpha: f64, method: T2Limit) -> Result<f64, DetectError> {
    check_alpha(alpha)?;
    if l == 0 || n <= l + 1 {
        return Err(DetectError::TooFewRows {
            rows: n,
            components: l,
        });
    }
    let (lf, nf) = (l as f64, n as f64);
    let v = match method {
        T2Limit::F => lf * (nf * nf - 1.0) / (nf * (nf - lf)) * f_quantile(lf, nf - lf, alpha)?,
        T2Limit::Beta => {
            let d2 = nf - lf - 1.0;
            let r = lf / d2 * f_quantile(lf, d2, alpha)?;
            (nf - 1.0) * (nf - 1.0) / nf * (r / (1.0 + r))
        }
        T2Limit::Chi2 => chi2_quantile(lf, alpha)?,
    };
    finite_positive("T² limit", v)
}

/// The φ limit with what went into it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PhiLimitInfo {
    /// `ζ² = g_φ χ²_{h_φ}(α)`.
    pub limit: f64,
    /// `g_φ = tr((RΦ)²) / tr(RΦ)`.
    pub g: f64,
    /// `h_φ = tr(RΦ)² / tr((RΦ)²)`.
    pub h: f64,
}

/// Limit of the combined index `φ = SPE/δ² + T²/τ²` (Yue & Qin 2001):
/// `ζ² = g_φ χ²_{h_φ}(α)` with `Φ = P Λ⁻¹ Pᵀ / τ² + (I − P Pᵀ) / δ²` and `R` the
/// training correlation matrix, so that `tr(RΦ) = l/τ² + θ1/δ²` and
/// `tr((RΦ)²) = l/τ⁴ + θ2/δ⁴`.
pub fn phi_limit(
    l: usize,
    theta: [f64; 3],
    delta2: f64,
    tau2: f64,
    alpha: f64,
) -> Result<PhiLimitInfo, DetectError> {
    finite_positive("SPE limit", delta2)?;
    finite_positive("T² limit", tau2)?;
    let lf = l as f64;
    let tr1 = lf / tau2 + theta[0] / delta2;
    let tr2 = lf / (tau2 * tau2) + theta[1] / (delta2 * delta2);
    let g = tr2 / tr1;
    let h = tr1 * tr1 / tr2;
    let limit = finite_positive("φ limit", g * chi2_quantile(h, alpha)?)?;
    Ok(PhiLimitInfo { limit, g, h })
}
