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
//! The onset `k` is not known, and with the few rising points of an early alarm its
//! choice moves the slope a lot: an interval from the best `k`'s slope alone covered the
//! crossing that followed in only 48–64 % of simulated linear degradations at the first
//! alarm (90 % asked). [`prognosis_over_onsets`] therefore averages over the onset:
//! every `k` with at least three rising points gets the weight `w_k ∝ exp(−RSS_k / 2σ̂²)`
//! (a flat prior over `k`, `σ̂ = max(σ, residual sd of the best k)`; the profile
//! likelihood of `k`), and given `k` the slope is normal, `b ~ N(b_k, s_k²)`,
//! `s_k = σ̂ / √Σ g²`. With the window's last point `g = g_k` past the onset, the index
//! reaches the limit `L` after `x = L/b − g` more operations, so
//!
//! `P(ops ≤ x) = Σ_k w_k Φ((b_k − L/(x + g_k)) / s_k)`,
//!
//! increasing in `x`, solved for its median (`ops_to_limit`) and the two-sided interval
//! at confidence `c` (`ops_lo`, `ops_hi`) by regula falsi. There is a prognosis only when
//! the index is rising at that confidence: the probability of a positive slope,
//! `Σ w_k Φ(b_k/s_k)`, at least `(1+c)/2` (a healthy door's noise gives none, rather
//! than a time to the limit read from a slope that is not there; and the upper end then
//! always exists). A window whose index is already over the limit gives 0. Measured on 300 simulated linear
//! degradations each (index noise 0.035, detection at 0.15, limit 1; `tools/prognosis/`
//! holds the scripts): the averaged 90 % interval covered the crossing in 91 %, 92 % and
//! 81 % of cases for slopes 0.016, 0.032 and 0.064 per operation (the best-onset interval:
//! 48 %, 54 %, 64 %). The median's error at the first alarm is another matter: within
//! ±25 % of the crossing in 50–63 % of the cases for either method — a few noisy rising
//! points do not hold more — and in 97–98 % ten operations later.
//!
//! Days from operations through the door's own operation rate over the window.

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

/// One onset's least-squares fit of `y = b·max(0, i − k)`.
#[derive(Debug, Clone, Copy)]
struct OnsetFit {
    /// The onset.
    k: usize,
    /// Residual sum of squares.
    rss: f64,
    /// Slope.
    b: f64,
    /// `Σ g²`.
    sgg: f64,
    /// Rising points, `n − 1 − k` (= `g` at the last point).
    m: f64,
}

/// The fit at every onset with at least three rising points, latest onset first. Suffix
/// sums over `i > k`: `s1 = Σ y_i`, `s2 = Σ i y_i`, so that with `m = n − 1 − k` rising
/// points `Σ g² = m(m+1)(2m+1)/6` and `Σ g y = s2 − k s1`: O(n) in all.
fn onset_fits(y: &[f64]) -> impl Iterator<Item = OnsetFit> + '_ {
    let n = y.len();
    let syy: f64 = y.iter().map(|v| v * v).sum();
    let (mut s1, mut s2) = (0.0, 0.0);
    (0..n.saturating_sub(1)).rev().filter_map(move |k| {
        s1 += y[k + 1];
        s2 += (k + 1) as f64 * y[k + 1];
        let m = (n - 1 - k) as f64;
        if m < 3.0 {
            return None;
        }
        let sgg = m * (m + 1.0) * (2.0 * m + 1.0) / 6.0;
        let sgy = s2 - k as f64 * s1;
        let b = sgy / sgg;
        Some(OnsetFit {
            k,
            rss: (syy - b * sgy).max(0.0),
            b,
            sgg,
            m,
        })
    })
}

/// Fits `y = a + b max(0, i − k)` (see the [module docs](self)); `None` with fewer than
/// 4 points or a non-finite value.
pub fn hinge_fit(y: &[f64], sigma: f64) -> Option<HingeFit> {
    let n = y.len();
    if n < 4 || y.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let best = onset_fits(y).fold(None, |best: Option<OnsetFit>, f| {
        if best.is_none_or(|b| f.rss < b.rss) {
            Some(f)
        } else {
            best
        }
    })?;
    let (rss, k, b, sgg) = (best.rss, best.k, best.b, best.sgg);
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

/// The prognosis of the window `y` against `limit` at confidence `c`, averaged over the
/// onset (see the [module docs](self)). `None` with fewer than 4 points, a non-finite
/// value, or when the index is not rising at confidence `c` (probability of a positive
/// slope below `(1+c)/2`).
pub fn prognosis_over_onsets(y: &[f64], sigma: f64, limit: f64, c: f64) -> Option<Prognosis> {
    let n = y.len();
    if n < 4 || y.iter().any(|v| !v.is_finite()) || !limit.is_finite() || !(0.0..1.0).contains(&c) {
        return None;
    }
    let fits: Vec<OnsetFit> = onset_fits(y).collect();
    let rss_min = fits.iter().map(|f| f.rss).fold(f64::INFINITY, f64::min);
    let s = sigma.max((rss_min / (n as f64 - 2.0)).sqrt());
    if !(s.is_finite() && s > 0.0) {
        return None;
    }
    // Φ(u); 0 and 1 beyond ±9 (below 10⁻¹⁸ from them), which also keeps `exp` out of
    // its slow underflow path.
    let phi = |u: f64| {
        if u < -9.0 {
            0.0
        } else if u > 9.0 {
            1.0
        } else {
            0.5 * erfc(-u / std::f64::consts::SQRT_2)
        }
    };
    // Σ w_k Φ(b_k/s_k) ≤ Φ(max_k b_k/s_k): a window none of whose onsets rises at the
    // confidence gives no prognosis, without the weights (most healthy windows).
    let t_max = fits
        .iter()
        .map(|f| f.b * f.sgg.sqrt() / s)
        .fold(f64::NEG_INFINITY, f64::max);
    if phi(t_max) < 0.5 + c / 2.0 {
        return None;
    }
    // Weights, without the negligible onsets; then each onset's (w, b, se, g).
    let mut terms: Vec<(f64, f64, f64, f64)> = fits
        .iter()
        .map(|f| {
            let w = (-(f.rss - rss_min) / (2.0 * s * s)).exp();
            (w, f.b, s / f.sgg.sqrt(), f.m)
        })
        .filter(|t| t.0 > 1e-9)
        .collect();
    let total: f64 = terms.iter().map(|t| t.0).sum();
    terms.iter_mut().for_each(|t| t.0 /= total);
    // P(ops ≤ x).
    let cdf = |x: f64| -> f64 {
        terms
            .iter()
            .map(|&(w, b, se, g)| w * phi((b - limit / (x + g)) / se))
            .sum()
    };
    let rising: f64 = terms.iter().map(|&(w, b, se, _)| w * phi(b / se)).sum();
    if rising < 0.5 + c / 2.0 {
        return None;
    }
    let quantile = |p: f64| -> Option<f64> {
        if rising < p {
            return None;
        }
        if cdf(0.0) >= p {
            return Some(0.0);
        }
        // Regula falsi (Illinois) on t = ln(1 + x), x up to 10⁹ operations: F is smooth
        // and increasing in t, so this takes about ten evaluations.
        let f = |t: f64| cdf(t.exp_m1()) - p;
        let (mut a, mut b) = (0.0_f64, (1e9_f64).ln_1p());
        let (mut fa, mut fb) = (f(a), f(b));
        if fb < 0.0 {
            return None;
        }
        let mut side = 0;
        for _ in 0..100 {
            let t = (a * fb - b * fa) / (fb - fa);
            let ft = f(t);
            if ft.abs() < 1e-9 || (b - a) < 1e-7 {
                return Some(t.exp_m1());
            }
            if ft > 0.0 {
                b = t;
                fb = ft;
                if side == 1 {
                    fa /= 2.0;
                }
                side = 1;
            } else {
                a = t;
                fa = ft;
                if side == -1 {
                    fb /= 2.0;
                }
                side = -1;
            }
        }
        Some((0.5 * (a + b)).exp_m1())
    };
    let median = quantile(0.5)?;
    Some(Prognosis {
        ops_to_limit: median,
        ops_lo: quantile(0.5 - c / 2.0).unwrap_or(median),
        ops_hi: quantile(0.5 + c / 2.0),
    })
}

/// The complementary error function, fractional error below 1.2·10⁻⁷ (the Chebyshev
/// fit of Numerical Recipes' `erfcc`): a fifth of the cost of a full-precision one, and
/// the prognosis evaluates it a few hundred times per operation.
fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_203_98
                                + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    let r = t * (-z * z + poly).exp();
    if x >= 0.0 { r } else { 2.0 - r }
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
        let p = prognosis_over_onsets(&y, 0.02, 1.5, 0.9).expect("rising");
        // Near the best onset's straight extrapolation, inside its interval.
        let want = (1.5 - f.level) / f.slope;
        assert!(
            (p.ops_to_limit - want).abs() < 0.1 * want,
            "{p:?} against {want}"
        );
        assert!(p.ops_lo < p.ops_to_limit && p.ops_hi.is_some_and(|h| h > p.ops_to_limit));
        // Already over the limit: zero.
        let over = prognosis_over_onsets(&y, 0.02, 0.1, 0.9).expect("over");
        assert_eq!(over.ops_to_limit, 0.0);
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
        let down: Vec<f64> = (0..60).map(|i| -0.01 * i as f64).collect();
        assert!(prognosis_over_onsets(&down, 0.05, 1.0, 0.9).is_none());
        assert!(prognosis_over_onsets(&y[..3], 0.05, 1.0, 0.9).is_none());
        assert!(prognosis_over_onsets(&y, 0.05, 1.0, 1.0).is_none());
    }

    #[test]
    fn fast_erfc_is_within_its_stated_error() {
        for k in -600..=600 {
            let x = k as f64 / 100.0;
            let want = statrs::function::erf::erfc(x);
            assert!(
                (erfc(x) - want).abs() <= 1.3e-7 * want,
                "{x}: {} {want}",
                erfc(x)
            );
        }
    }

    /// The golden values of `tools/prognosis/golden.py` (scipy: the same mixture, its
    /// quantiles by `scipy.optimize.brentq`) on a deterministic window.
    #[test]
    fn averaged_prognosis_matches_scipy() {
        let y: Vec<f64> = (0..40)
            .map(|i| {
                let i = i as f64;
                0.03 * (i - 30.0).max(0.0) + 0.03 * (1.7 * i).sin()
            })
            .collect();
        let p = prognosis_over_onsets(&y, 0.03, 1.0, 0.9).expect("rising");
        let golden = include_str!("../../tests/fixtures/prognosis/golden.txt");
        let want: Vec<f64> = golden
            .split_whitespace()
            .filter_map(|v| v.parse().ok())
            .collect();
        assert_eq!(want.len(), 3, "{golden}");
        let got = [p.ops_to_limit, p.ops_lo, p.ops_hi.unwrap_or(f64::INFINITY)];
        for (g, w) in got.iter().zip(&want) {
            assert!(
                (g - w).abs() <= 1e-5 * w.abs().max(1.0),
                "{got:?} against {want:?}"
            );
        }
    }

    /// Simulated linear degradations, prognosis at the first point over a detection
    /// threshold: the 90 % interval must cover the crossing that follows in most cases
    /// (measured 92 % in `tools/prognosis/coverage.py`; the best-onset interval: 54 %).
    #[test]
    fn the_interval_at_the_first_alarm_covers_the_crossing() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let e = Normal::new(0.0, 0.035).unwrap_or_else(|_| unreachable!());
        let (b, onset, trials) = (0.032, 30.0, 200);
        let mut covered = 0;
        for _ in 0..trials {
            let y: Vec<f64> = (0..200)
                .map(|i| b * (i as f64 - onset).max(0.0) + e.sample(&mut rng))
                .collect();
            let Some(first) = (20..200).find(|&j| y[j] > 0.15) else {
                continue;
            };
            let actual = onset + 1.0 / b - first as f64;
            let w = &y[(first + 1).saturating_sub(60)..=first];
            if let Some(p) = prognosis_over_onsets(w, 0.035, 1.0, 0.9) {
                covered += usize::from(p.ops_lo <= actual && p.ops_hi.is_none_or(|h| actual <= h));
            }
        }
        assert!(covered >= 170, "{covered} of {trials} covered");
    }
}
