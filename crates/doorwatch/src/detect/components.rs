//! Choosing the number of principal components `l` ([`Components`]).

use super::{Components, DetectError};

/// Cumulative explained-variance fractions `Σ_{i≤k} λ_i / Σ λ_i`, `k = 1..=m`.
pub fn cumulative_variance(eigenvalues: &[f64]) -> Vec<f64> {
    let total: f64 = eigenvalues.iter().sum();
    let mut acc = 0.0;
    eigenvalues
        .iter()
        .map(|l| {
            acc += l;
            acc / total
        })
        .collect()
}

/// Qin & Dunia (2000) variance of the reconstruction error for each `l = 1..=m−1`
/// (entry `l − 1`), for a correlation matrix (`r_ii = 1`):
/// `VRE(l) = Σ_i u_i(l)`, `u_i(l) = Σ_{j>l} λ_j p_ij² / (Σ_{j>l} p_ij²)²`
/// (`ξ̃_iᵀ R ξ̃_i / (ξ̃_iᵀ ξ̃_i)²` written with the eigenvectors, since
/// `(I − C) R (I − C) = P_res Λ_res P_resᵀ`). `None` where a variable lies entirely in
/// the principal subspace (`Σ_{j>l} p_ij² < 1e-12`), which makes it unreconstructable.
///
/// `eigenvalues` are descending; `loadings[j]` is eigenvector `j` (length `m`).
pub fn vre(eigenvalues: &[f64], loadings: &[Vec<f64>]) -> Vec<Option<f64>> {
    let m = eigenvalues.len();
    (1..m)
        .map(|l| {
            let mut total = 0.0;
            for i in 0..m {
                let mut num = 0.0;
                let mut den = 0.0;
                for (v, lambda) in loadings[l..].iter().zip(&eigenvalues[l..]) {
                    let p2 = v[i] * v[i];
                    num += lambda * p2;
                    den += p2;
                }
                if den < 1e-12 {
                    return None;
                }
                total += num / (den * den);
            }
            Some(total)
        })
        .collect()
}

/// The number of components chosen by `rule` (before the checks `l ≤ m − 1` and
/// `N > l + 1`, which [`PcaConfig::fit`](super::PcaConfig::fit) makes).
pub fn select(
    rule: Components,
    eigenvalues: &[f64],
    loadings: &[Vec<f64>],
) -> Result<usize, DetectError> {
    let m = eigenvalues.len();
    match rule {
        Components::Fixed(l) => Ok(l),
        Components::Cpv(f) => {
            let cum = cumulative_variance(eigenvalues);
            Ok(cum.iter().position(|&c| c >= f).map_or(m, |k| k + 1))
        }
        Components::Kaiser => Ok(eigenvalues.iter().filter(|&&l| l > 1.0).count().max(1)),
        Components::Vre => {
            let v = vre(eigenvalues, loadings);
            let mut best: Option<(usize, f64)> = None;
            for (k, x) in v.iter().enumerate() {
                if let Some(x) = *x
                    && best.is_none_or(|(_, b)| x < b)
                {
                    best = Some((k + 1, x));
                }
            }
            best.map(|(l, _)| l).ok_or_else(|| DetectError::Components {
                message: "VRE is undefined for every l (each variable lies in the principal \
                          subspace); choose `fixed:L`"
                    .into(),
            })
        }
    }
}
