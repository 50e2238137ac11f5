//! The leave-one-out scale of the SPE limit ([`PcaConfig::spe_cv`](super::PcaConfig)).
//!
//! The SPE limit is computed from the residual eigenvalues of the training data, and the
//! residual subspace is, by construction, where the sample has least variance: with few
//! rows its eigenvalues underestimate the variance a new healthy row shows there, and
//! new rows exceed the limit more often than `1 − α`. The scale is measured on the
//! training rows themselves: each row `i` is held out, the standardisation and the
//! eigenvectors refitted on the other `N − 1` rows, the row's SPE computed on that fit,
//! and
//!
//! `c = max(1, Σ_i SPE_i(held out) / Σ_i SPE_i(in sample))`.
//!
//! Multiplying every residual eigenvalue by `c` multiplies the Jackson–Mudholkar and
//! Box limits by `c` (θ₁, θ₂, θ₃ scale as `c`, `c²`, `c³`; `h0` does not change).

use nalgebra::{DMatrix, SymmetricEigen};

/// The factor `c` for training rows `data` (row-major, `m0` columns, of which `kept`
/// enter the model) with `l` retained components. `mean`, `std`, `loadings`: the
/// in-sample fit. Needs `N ≥ 3`; returns 1 when the in-sample SPE is all zero.
pub(super) fn spe_scale(
    data: &[f64],
    m0: usize,
    kept: &[usize],
    mean: &[f64],
    std: &[f64],
    loadings: &[Vec<f64>],
    l: usize,
) -> f64 {
    let m = kept.len();
    let n = data.len() / m0.max(1);
    if n < 3 || m == 0 {
        return 1.0;
    }
    // Centred on the in-sample mean, so the sums of squares below do not cancel.
    let row = |r: usize, c: usize| data[r * m0 + kept[c]] - mean[c];
    let spe_of = |z: &[f64], vectors: &[&[f64]]| -> f64 {
        let mut e = z.to_vec();
        for v in vectors {
            let t: f64 = z.iter().zip(v.iter()).map(|(a, b)| a * b).sum();
            e.iter_mut().zip(v.iter()).for_each(|(x, b)| *x -= t * b);
        }
        e.iter().map(|x| x * x).sum()
    };
    let full: Vec<&[f64]> = loadings.iter().take(l).map(Vec::as_slice).collect();
    // Column sums and cross products, downdated by one row at a time.
    let mut sum = vec![0.0; m];
    let mut cross = DMatrix::<f64>::zeros(m, m);
    for r in 0..n {
        for i in 0..m {
            sum[i] += row(r, i);
            for j in 0..m {
                cross[(i, j)] += row(r, i) * row(r, j);
            }
        }
    }
    let k = (n - 1) as f64;
    let (mut inside, mut held) = (0.0, 0.0);
    let mut z = vec![0.0; m];
    for r in 0..n {
        for (i, zi) in z.iter_mut().enumerate() {
            *zi = row(r, i) / std[i];
        }
        inside += spe_of(&z, &full);
        // Mean, standard deviation and correlation of the other rows.
        let mu: Vec<f64> = (0..m).map(|i| (sum[i] - row(r, i)) / k).collect();
        let cov = |i: usize, j: usize| {
            (cross[(i, j)] - row(r, i) * row(r, j) - k * mu[i] * mu[j]) / (k - 1.0)
        };
        let sd: Vec<f64> = (0..m).map(|i| cov(i, i).max(0.0).sqrt()).collect();
        if sd.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return 1.0;
        }
        let corr = DMatrix::from_fn(m, m, |i, j| cov(i, j) / (sd[i] * sd[j]));
        let eig = SymmetricEigen::new(corr);
        let mut order: Vec<usize> = (0..m).collect();
        order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
        let cols: Vec<Vec<f64>> = order
            .iter()
            .take(l)
            .map(|&c| eig.eigenvectors.column(c).iter().copied().collect())
            .collect();
        let vectors: Vec<&[f64]> = cols.iter().map(Vec::as_slice).collect();
        for (i, zi) in z.iter_mut().enumerate() {
            *zi = (row(r, i) - mu[i]) / sd[i];
        }
        held += spe_of(&z, &vectors);
    }
    if inside > 0.0 && held.is_finite() {
        (held / inside).max(1.0)
    } else {
        1.0
    }
}

#[cfg(test)]
mod tests {
    use crate::detect::PcaConfig;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    /// Gaussian rows with two strong factors in 6 variables: the held-out SPE exceeds the
    /// in-sample SPE, by more with fewer rows (the expected bias of the minor
    /// eigenvalues), and tends to 1 with many.
    #[test]
    fn scale_exceeds_one_and_shrinks_with_more_rows() {
        let scale = |n: usize, seed: u64| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let mut g = || -> f64 { StandardNormal.sample(&mut rng) };
            let mut data = Vec::with_capacity(n * 6);
            for _ in 0..n {
                let (a, b) = (g(), g());
                for j in 0..6 {
                    let w = [1.0, 0.8, 0.5, -0.3, 0.2, -0.7][j];
                    let u = [0.1, -0.4, 0.9, 0.6, -0.2, 0.3][j];
                    data.push(3.0 * w * a + 2.0 * u * b + 0.3 * g());
                }
            }
            let names: Vec<String> = (0..6).map(|k| format!("x{k}")).collect();
            let cfg = PcaConfig {
                spe_cv: true,
                ..PcaConfig::default()
            };
            let m = cfg.fit(&data, &names).unwrap();
            m.limit_details().spe_cv_scale.unwrap()
        };
        let small: f64 = (0..5).map(|s| scale(25, s)).sum::<f64>() / 5.0;
        let large: f64 = (0..5).map(|s| scale(1000, s)).sum::<f64>() / 5.0;
        assert!(small > 1.15, "{small}");
        assert!((1.0..1.02).contains(&large), "{large}");
        assert!(small > large);
    }
}
