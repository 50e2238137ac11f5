//! Quantiles of sorted samples: linear interpolation (numpy's default, for summary
//! statistics) and nearest rank (for latency percentiles).

/// The `q`-quantile (`0 ≤ q ≤ 1`) of `sorted` (ascending) by linear interpolation
/// between the closest ranks, numpy's default: position `q (n − 1)`. NaN when empty.
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    let Some(last) = sorted.len().checked_sub(1) else {
        return f64::NAN;
    };
    let pos = (q.clamp(0.0, 1.0) * last as f64).clamp(0.0, last as f64);
    let lo = pos.floor() as usize;
    let hi = (pos.ceil() as usize).min(last);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}

/// The nearest-rank `q`-quantile (`0 ≤ q ≤ 1`) of `sorted` (ascending): the smallest
/// value with at least `q n` values at or below it. NaN when empty.
pub fn nearest_rank(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let n = sorted.len();
    sorted[((q * n as f64).ceil() as usize).clamp(1, n) - 1]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_interpolation_matches_numpy() {
        // numpy.quantile([1, 2, 4, 8], [0, 0.5, 0.9, 1]) = 1, 3, 6.8, 8.
        let v = [1.0, 2.0, 4.0, 8.0];
        assert_eq!(quantile(&v, 0.0), 1.0);
        assert_eq!(quantile(&v, 0.5), 3.0);
        assert!((quantile(&v, 0.9) - 6.8).abs() < 1e-12);
        assert_eq!(quantile(&v, 1.0), 8.0);
        assert_eq!(quantile(&[5.0], 0.9), 5.0);
        assert!(quantile(&[], 0.5).is_nan());
    }

    #[test]
    fn nearest_rank_percentiles() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(nearest_rank(&v, 0.5), 50.0);
        assert_eq!(nearest_rank(&v, 0.9), 90.0);
        assert_eq!(nearest_rank(&v, 0.99), 99.0);
        assert_eq!(nearest_rank(&v, 1.0), 100.0);
        assert_eq!(nearest_rank(&[7.0], 0.99), 7.0);
        assert!(nearest_rank(&[], 0.5).is_nan());
    }
}
