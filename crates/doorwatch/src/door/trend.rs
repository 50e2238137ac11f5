//! Trend and prognosis of a door's health index: a broken-line ("hinge") least-squares
//! fit over the last operations, and the time to the limit with its confidence interval
//! (ISO 13381-1: a prognosis is the time to a limit and its confidence).
//!
//! # The model
//!
//! Over the window of the last `n` values `y_i` (`i = 0 … n−1`, one per operation), the
//! health index is taken to be zero (the door's own reference: a healthy door's index
//! has mean zero by construction) and then to rise linearly from an onset `k`:
//! `y_i = b·max(0, i − k) + e_i`, `e_i` with the known healthy noise `σ` of the index.
//! `k` is chosen by least squares over `0 … n−4` (at least three rising points). This is
//! the shape of wear that starts at some operation and grows — an EWMA or a straight
//! line through the whole window would mix the flat healthy part into the slope and
//! under-estimate it right when the prognosis matters, and a free intercept would cost
//! most of the precision of an early slope.
//!
//! With `g_i = max(0, i − k)`: `b = Σ g y / Σ g²`, its standard error `s_b = σ̂ / √Σ g²`,
//! `σ̂ = max(σ, residual sd)`; the level now `ŷ = b g_{n−1}` with standard error
//! `g_{n−1} s_b`.
//!
//! # Prognosis
//!
//! For a limit `L > ŷ` and `b > 0`: operations to the limit `(L − ŷ)/b`; the interval at
//! confidence `c` (two-sided, `z = Φ⁻¹((1+c)/2)`) from the slope's interval,
//! `[(L − ŷ)/(b + z s_b), (L − ŷ)/(b − z s_b)]` (no upper end when `b − z s_b ≤ 0`:
//! the index may not be rising at all). Days from operations through the door's own
//! operation rate over the window.

use serde::{Deserialize, Serialize};

/// A broken-line fit over a window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HingeFit {
    /// Index (in the window) where the rise starts.
    pub onset: usize,
    /// Level at the last point of the window.
    pub level: f64,
    /// Slope per operation after the onset.
    pub slope: f64,
    /// Standard error of the slope.
    pub slope_se: f64,
    /// Standard error of the level.
    pub level_se: f64,
}

/// Fits `y = a + b max(0, i − k)` (see the [module docs](self)); `None` with fewer than
/// 4 points or a non-finite value.
pub fn hinge_fit(y: &[f64], sigma: f64) -> Option<HingeFit> {
    let n = y.len();
    if n < 4 || y.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let syy: f64 = y.iter().map(|v| v * v).sum();
    // Suffix sums over i > k: s1 = Σ y_i, s2 = Σ i y_i, so that with m = n − 1 − k
    // rising points Σ g² = m(m+1)(2m+1)/6 and Σ g y = s2 − k s1: O(n) in all.
    let (mut s1, mut s2) = (0.0, 0.0);
    let mut best: Option<(f64, usize, f64, f64)> = None;
    for k in (0..n - 1).rev() {
        s1 += y[k + 1];
        s2 += (k + 1) as f64 * y[k + 1];
        let m = (n - 1 - k) as f64;
        if m < 3.0 {
            continue;
        }
        let sgg = m * (m + 1.0) * (2.0 * m + 1.0) / 6.0;
        let sgy = s2 - k as f64 * s1;
        let b = sgy / sgg;
        let rss = (syy - b * sgy).max(0.0);
        if best.is_none_or(|bb| rss < bb.0) {
            best = Some((rss, k, b, sgg));
        }
    }
    let (rss, k, b, sgg) = best?;
    let resid_sd = (rss / (n as f64 - 2.0)).sqrt();
    let s = sigma.max(resid_sd);
    let g_last = (n - 1 - k) as f64;
    let slope_se = s / sgg.sqrt();
    Some(HingeFit {
        onset: k,
        level: b * g_last,
        slope: b,
        slope_se,
        level_se: g_last * slope_se,
    })
}

/// Time to the limit and its interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Prognosis {
    /// Operations until the index reaches the limit (0 when already there).
    pub ops_to_limit: f64,
    /// Lower end of the interval, operations.
    pub ops_lo: f64,
    /// Upper end, operations (`None`: unbounded — the rise is not significant).
    pub ops_hi: Option<f64>,
}

/// The two-sided standard normal quantile for confidence `c` (e.g. 1.645 for 0.9).
pub fn z_two_sided(c: f64) -> f64 {
    use statrs::distribution::{ContinuousCDF, Normal};
    match Normal::new(0.0, 1.0) {
        Ok(n) => n.inverse_cdf(0.5 + c / 2.0),
        Err(_) => f64::NAN,
    }
}

/// The prognosis of a fit against `limit` at confidence `c` (`None` when the index is not
/// rising: `b ≤ 0`).
pub fn prognosis(fit: &HingeFit, limit: f64, z: f64) -> Option<Prognosis> {
    if fit.slope.is_nan() || fit.slope <= 0.0 {
        return None;
    }
    let gap = limit - fit.level;
    if gap <= 0.0 {
        return Some(Prognosis {
            ops_to_limit: 0.0,
            ops_lo: 0.0,
            ops_hi: Some(0.0),
        });
    }
    let lo_slope = fit.slope - z * fit.slope_se;
    Some(Prognosis {
        ops_to_limit: gap / fit.slope,
        ops_lo: gap / (fit.slope + z * fit.slope_se),
        ops_hi: (lo_slope > 0.0).then(|| gap / lo_slope),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    #[test]
    fn hinge_finds_onset_and_slope() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let e = Normal::new(0.0, 0.02).unwrap_or_else(|_| unreachable!());
        let y: Vec<f64> = (0..60)
            .map(|i| 0.03 * (i as f64 - 35.0).max(0.0) + e.sample(&mut rng))
            .collect();
        let f = hinge_fit(&y, 0.02).expect("fit");
        assert!((f.onset as i64 - 35).abs() <= 3, "{f:?}");
        assert!((f.slope - 0.03).abs() < 4.0 * f.slope_se, "{f:?}");
        assert!((f.level - 0.03 * 24.0).abs() < 4.0 * f.level_se, "{f:?}");
        // Against a direct least-squares fit at every onset (no suffix sums).
        let direct = (0..=56)
            .map(|k| {
                let g: Vec<f64> = (0..60).map(|i| (i as f64 - k as f64).max(0.0)).collect();
                let b = g.iter().zip(&y).map(|(g, y)| g * y).sum::<f64>()
                    / g.iter().map(|g| g * g).sum::<f64>();
                let rss: f64 = g.iter().zip(&y).map(|(g, y)| (y - b * g).powi(2)).sum();
                (rss, k, b)
            })
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .expect("fits");
        assert_eq!(direct.1, f.onset);
        assert!((direct.2 - f.slope).abs() < 1e-12);
        let p = prognosis(&f, 1.5, z_two_sided(0.9)).expect("rising");
        let want = (1.5 - f.level) / f.slope;
        assert!((p.ops_to_limit - want).abs() < 1e-12);
        assert!(p.ops_lo < p.ops_to_limit && p.ops_hi.is_some_and(|h| h > p.ops_to_limit));
    }

    #[test]
    fn flat_noise_gives_no_significant_rise_and_bad_input_no_fit() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let e = Normal::new(0.0, 0.05).unwrap_or_else(|_| unreachable!());
        let y: Vec<f64> = (0..60).map(|_| e.sample(&mut rng)).collect();
        let f = hinge_fit(&y, 0.05).expect("fit");
        assert!(f.level.abs() < 0.5);
        assert!(hinge_fit(&y[..3], 0.05).is_none());
        assert!(hinge_fit(&[0.0, 1.0, f64::NAN, 2.0], 0.05).is_none());
        let down = HingeFit {
            onset: 0,
            level: 0.0,
            slope: -0.1,
            slope_se: 0.01,
            level_se: 0.01,
        };
        assert!(prognosis(&down, 1.0, 1.645).is_none());
        assert!((z_two_sided(0.9) - 1.6448536269514722).abs() < 1e-9);
    }
}
