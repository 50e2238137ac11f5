//! Fitting ([`PcaConfig::fit`]) and the fitted, serialisable [`PcaModel`].

use super::components::{cumulative_variance, select, vre};
use super::limits::{PhiLimitInfo, SpeLimitInfo, phi_limit, spe_limit, t2_limit};
use super::{
    AlarmRule, Components, DetectError, Limits, PcaConfig, PersistenceFilter, T2Limit, ZeroVariance,
};
use crate::dataset::write_replacing;
use nalgebra::{DMatrix, SymmetricEigen};
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::path::Path;

/// The `format` field of a model file.
pub const FORMAT: &str = "doorwatch-pca";
/// The `format_version` of model files this build writes. Version 2 added the
/// leave-one-out SPE scale (`config.spe_cv`, `limit_details.spe_cv_scale`); a version-1
/// file reads as before (without them the limits are the parametric ones).
pub const FORMAT_VERSION: u32 = 2;
/// The oldest `format_version` this build reads.
pub const OLDEST_FORMAT_VERSION: u32 = 1;

/// A zero-variance training column left out of the model ([`ZeroVariance::Drop`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Dropped {
    /// The variable.
    pub name: String,
    /// Its constant training value (the mean).
    pub value: f64,
}

/// How the limits were computed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LimitDetails {
    /// Confidence level α.
    pub alpha: f64,
    /// SPE limit details (method actually used, θ, h0, c_α, Box's g and h).
    pub spe: SpeLimitInfo,
    /// T² limit method.
    pub t2_method: T2Limit,
    /// φ limit details (g_φ, h_φ).
    pub phi: PhiLimitInfo,
    /// The leave-one-out factor on the residual eigenvalues of the SPE limit
    /// ([`PcaConfig::spe_cv`]); absent when not used.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spe_cv_scale: Option<f64>,
}

/// The serialised form (also the validated source of every derived quantity).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelFile {
    format: String,
    format_version: u32,
    config: PcaConfig,
    input_variables: Vec<String>,
    variables: Vec<String>,
    dropped: Vec<Dropped>,
    n_train: usize,
    mean: Vec<f64>,
    std: Vec<f64>,
    eigenvalues: Vec<f64>,
    cumulative_variance: Vec<f64>,
    loadings: Vec<Vec<f64>>,
    components: usize,
    vre: Vec<Option<f64>>,
    limits: Limits,
    limit_details: LimitDetails,
    warnings: Vec<String>,
}

/// A fitted PCA monitoring model. Serialises to JSON (see [`PcaModel::to_json`]);
/// deserialising validates the file and rebuilds the scoring tables.
#[derive(Debug, Clone, PartialEq)]
pub struct PcaModel {
    file: ModelFile,
    /// Input column of each kept variable.
    pub(super) kept: Vec<usize>,
    /// `P_pc`, `m × l`, row-major (`p[i * l + k]`).
    pub(super) p: Vec<f64>,
    /// `P_res`, `m × (m − l)`, row-major (`pres[i * (m − l) + j]`).
    pub(super) pres: Vec<f64>,
    /// `1/λ_k`, `k < l`.
    pub(super) inv_lambda: Vec<f64>,
    /// `(I − P Pᵀ)_ii = Σ_{j>l} p_ij²`.
    pub(super) res_diag: Vec<f64>,
    /// `(P Λ⁻¹ Pᵀ)_ii`.
    pub(super) t2_diag: Vec<f64>,
    /// `Φ_ii`.
    pub(super) phi_diag: Vec<f64>,
}

fn dim(message: String) -> DetectError {
    DetectError::Dimension { message }
}

fn model_err(message: impl Into<String>) -> DetectError {
    DetectError::Model {
        message: message.into(),
    }
}

/// Sample standard deviations at or below this fraction of `|mean|` count as zero.
const ZERO_VARIANCE_REL: f64 = 1e-12;

impl PcaConfig {
    /// Fits a monitoring model on `data`, `N` healthy rows of `m = names.len()`
    /// variables, row-major (`data[r * m + c]`; `rows.as_flattened()` for `&[[f64; M]]`).
    ///
    /// See the [module docs](super) for the method. Errors on invalid settings, on
    /// shapes that do not match, non-finite values, zero-variance columns (unless
    /// `zero_variance = "drop"`), too few rows (`N ≤ l + 1`), `l ≥ m`, and degenerate
    /// data (a retained component or the residual subspace without variance).
    pub fn fit<S: AsRef<str>>(&self, data: &[f64], names: &[S]) -> Result<PcaModel, DetectError> {
        self.check()?;
        let m0 = names.len();
        let names: Vec<String> = names.iter().map(|s| s.as_ref().to_string()).collect();
        check_names(&names)?;
        if !data.len().is_multiple_of(m0) {
            return Err(dim(format!(
                "training data has {} values, not a whole number of rows of {m0} variables",
                data.len()
            )));
        }
        let n = data.len() / m0;
        if n < 2 {
            return Err(DetectError::TooFewRows {
                rows: n,
                components: 0,
            });
        }
        for (idx, &v) in data.iter().enumerate() {
            if !v.is_finite() {
                return Err(DetectError::NonFinite {
                    row: Some(idx / m0 + 1),
                    variable: names[idx % m0].clone(),
                    value: v,
                });
            }
        }
        let nf = n as f64;

        // Eq. (8): mean and sample standard deviation (two passes).
        let mut mean0 = vec![0.0; m0];
        for row in data.chunks_exact(m0) {
            for (a, &v) in mean0.iter_mut().zip(row) {
                *a += v;
            }
        }
        mean0.iter_mut().for_each(|a| *a /= nf);
        let mut std0 = vec![0.0; m0];
        for row in data.chunks_exact(m0) {
            for ((a, &v), &mu) in std0.iter_mut().zip(row).zip(&mean0) {
                *a += (v - mu) * (v - mu);
            }
        }
        std0.iter_mut().for_each(|a| *a = (*a / (nf - 1.0)).sqrt());

        let constant: Vec<usize> = (0..m0)
            .filter(|&c| std0[c] <= ZERO_VARIANCE_REL * mean0[c].abs())
            .collect();
        let mut warnings = Vec::new();
        let mut dropped = Vec::new();
        if !constant.is_empty() {
            let list: Vec<String> = constant.iter().map(|&c| names[c].clone()).collect();
            match self.zero_variance {
                ZeroVariance::Error => return Err(DetectError::ZeroVariance { variables: list }),
                ZeroVariance::Drop => {
                    for &c in &constant {
                        dropped.push(Dropped {
                            name: names[c].clone(),
                            value: mean0[c],
                        });
                    }
                    warnings.push(format!(
                        "dropped zero-variance column(s): {} (ignored when scoring)",
                        list.join(", ")
                    ));
                }
            }
        }
        let kept: Vec<usize> = (0..m0).filter(|c| !constant.contains(c)).collect();
        let m = kept.len();
        if m < 2 {
            return Err(dim(format!(
                "PCA monitoring needs at least 2 variables with variance, found {m}"
            )));
        }
        let mean: Vec<f64> = kept.iter().map(|&c| mean0[c]).collect();
        let std: Vec<f64> = kept.iter().map(|&c| std0[c]).collect();

        // Eq. (10): R = ZᵀZ / (N − 1).
        let mut r = DMatrix::<f64>::zeros(m, m);
        let mut z = vec![0.0; m];
        for row in data.chunks_exact(m0) {
            for (i, &c) in kept.iter().enumerate() {
                z[i] = (row[c] - mean[i]) / std[i];
            }
            for i in 0..m {
                for j in i..m {
                    r[(i, j)] += z[i] * z[j];
                }
            }
        }
        for i in 0..m {
            for j in i..m {
                let v = r[(i, j)] / (nf - 1.0);
                r[(i, j)] = v;
                r[(j, i)] = v;
            }
        }

        // Eq. (11): eigenvectors of R; each eigenvalue then recomputed from the data as
        // the Rayleigh quotient λ_j = ‖Z v_j‖² / (N − 1). That equals the eigenvalue of R
        // but avoids the rounding of R's entries, which limits a small eigenvalue of R to
        // an absolute accuracy of ~ε‖R‖ (relative 1e-11 at λ = 1e-5); the quotient is
        // accurate to ~1e-13 there, like an SVD of Z. Sorted descending, signed.
        let eig = SymmetricEigen::new(r);
        let mut quotient = vec![0.0; m];
        for row in data.chunks_exact(m0) {
            for (i, &c) in kept.iter().enumerate() {
                z[i] = (row[c] - mean[i]) / std[i];
            }
            for (j, q) in quotient.iter_mut().enumerate() {
                let v = eig.eigenvectors.column(j);
                let s: f64 = z.iter().zip(v.iter()).map(|(a, b)| a * b).sum();
                *q += s * s;
            }
        }
        quotient.iter_mut().for_each(|q| *q /= nf - 1.0);
        let mut order: Vec<usize> = (0..m).collect();
        order.sort_by(|&a, &b| quotient[b].total_cmp(&quotient[a]));
        let eigenvalues: Vec<f64> = order.iter().map(|&k| quotient[k]).collect();
        let loadings: Vec<Vec<f64>> = order
            .iter()
            .map(|&k| {
                let mut v: Vec<f64> = eig.eigenvectors.column(k).iter().copied().collect();
                let mut big = 0;
                for i in 1..m {
                    if v[i].abs() > v[big].abs() {
                        big = i;
                    }
                }
                if v[big] < 0.0 {
                    v.iter_mut().for_each(|x| *x = -*x);
                }
                v
            })
            .collect();

        let l = select(self.components, &eigenvalues, &loadings)?;
        if l >= m {
            return Err(DetectError::Components {
                message: match self.components {
                    Components::Fixed(_) => format!(
                        "`fixed:{l}` keeps all {m} variables' components; SPE needs l ≤ m − 1 = {}",
                        m - 1
                    ),
                    rule => format!(
                        "`{rule}` needs all {m} components (the variables are nearly uncorrelated: \
                         eigenvalues {}), but SPE needs l ≤ m − 1; choose a smaller fraction or `fixed:L`",
                        eigenvalues
                            .iter()
                            .map(|x| format!("{x:.4}"))
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                },
            });
        }
        if n <= l + 1 {
            return Err(DetectError::TooFewRows {
                rows: n,
                components: l,
            });
        }
        if eigenvalues[l - 1] <= 1e-12 * eigenvalues[0] {
            return Err(DetectError::Degenerate {
                message: format!(
                    "principal component {l} has (numerically) zero variance ({:e}): the data span fewer \
                     than {l} dimensions; keep fewer components",
                    eigenvalues[l - 1]
                ),
            });
        }
        let residual = &eigenvalues[l..];
        let trace: f64 = eigenvalues.iter().sum();
        if residual.iter().sum::<f64>() <= 1e-12 * trace {
            return Err(DetectError::Degenerate {
                message: format!(
                    "the residual subspace of {} component(s) has (numerically) no variance: some \
                     variables are exact linear combinations of others; remove them or keep fewer components",
                    m - l
                ),
            });
        }

        let spe_cv_scale = self
            .spe_cv
            .then(|| super::cv::spe_scale(data, m0, &kept, &mean, &std, &loadings, l));
        let scaled: Vec<f64> = residual
            .iter()
            .map(|v| v * spe_cv_scale.unwrap_or(1.0))
            .collect();
        let spe = spe_limit(&scaled, self.alpha, self.spe_limit)?;
        if spe.fallback {
            warnings.push(format!(
                "Jackson–Mudholkar SPE limit not usable (h0 = {:.4} < {}); used Box's g·χ²_h",
                spe.h0,
                super::JM_H0_MIN
            ));
        }
        let t2 = t2_limit(l, n, self.alpha, self.t2_limit)?;
        let phi = phi_limit(l, spe.theta, spe.limit, t2, self.alpha)?;
        let vre_values = vre(&eigenvalues, &loadings);
        let file = ModelFile {
            format: FORMAT.into(),
            format_version: FORMAT_VERSION,
            config: self.clone(),
            input_variables: names.clone(),
            variables: kept.iter().map(|&c| names[c].clone()).collect(),
            dropped,
            n_train: n,
            mean,
            std,
            cumulative_variance: cumulative_variance(&eigenvalues),
            eigenvalues,
            loadings,
            components: l,
            vre: vre_values,
            limits: Limits {
                spe: spe.limit,
                t2,
                phi: phi.limit,
            },
            limit_details: LimitDetails {
                alpha: self.alpha,
                spe,
                t2_method: self.t2_limit,
                phi,
                spe_cv_scale,
            },
            warnings,
        };
        PcaModel::from_file(file)
    }
}

fn check_names(names: &[String]) -> Result<(), DetectError> {
    if names.is_empty() {
        return Err(dim(
            "no variables: at least 2 variable names are needed".into()
        ));
    }
    for (i, a) in names.iter().enumerate() {
        if a.trim().is_empty() {
            return Err(dim(format!("variable {} has an empty name", i + 1)));
        }
        if names[..i].contains(a) {
            return Err(dim(format!("variable name `{a}` appears twice")));
        }
    }
    Ok(())
}

fn all_finite(what: &str, v: &[f64]) -> Result<(), DetectError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(model_err(format!("`{what}` has non-finite values")))
    }
}

impl PcaModel {
    /// Validates a model file and builds the scoring tables.
    fn from_file(f: ModelFile) -> Result<Self, DetectError> {
        if f.format != FORMAT {
            return Err(model_err(format!(
                "`format` is `{}`, expected `{FORMAT}`",
                f.format
            )));
        }
        if !(OLDEST_FORMAT_VERSION..=FORMAT_VERSION).contains(&f.format_version) {
            return Err(model_err(format!(
                "`format_version` {} is not supported (this build reads versions \
                 {OLDEST_FORMAT_VERSION} to {FORMAT_VERSION}; a newer file needs a newer doorwatch)",
                f.format_version
            )));
        }
        f.config.check()?;
        check_names(&f.input_variables)?;
        let m = f.variables.len();
        let l = f.components;
        let mut kept = Vec::with_capacity(m);
        for v in &f.variables {
            let c = f
                .input_variables
                .iter()
                .position(|x| x == v)
                .ok_or_else(|| {
                    model_err(format!("variable `{v}` is not among `input_variables`"))
                })?;
            if kept.contains(&c) {
                return Err(model_err(format!("variable `{v}` is listed twice")));
            }
            kept.push(c);
        }
        if !kept.windows(2).all(|w| w[0] < w[1]) {
            return Err(model_err("`variables` are not in input order"));
        }
        if m + f.dropped.len() != f.input_variables.len() {
            return Err(model_err(
                "`variables` and `dropped` do not add up to `input_variables`",
            ));
        }
        if m < 2 || l == 0 || l >= m {
            return Err(model_err(format!(
                "needs 1 ≤ components ≤ m − 1, found {l} of {m}"
            )));
        }
        if f.n_train <= l + 1 {
            return Err(model_err(format!(
                "n_train = {} ≤ components + 1",
                f.n_train
            )));
        }
        for (what, len) in [
            ("mean", f.mean.len()),
            ("std", f.std.len()),
            ("eigenvalues", f.eigenvalues.len()),
            ("cumulative_variance", f.cumulative_variance.len()),
            ("loadings", f.loadings.len()),
        ] {
            if len != m {
                return Err(model_err(format!(
                    "`{what}` has {len} entries, expected {m}"
                )));
            }
        }
        all_finite("mean", &f.mean)?;
        all_finite("std", &f.std)?;
        all_finite("eigenvalues", &f.eigenvalues)?;
        if f.std.iter().any(|&s| s <= 0.0) {
            return Err(model_err("`std` has non-positive values"));
        }
        if f.eigenvalues.iter().any(|&x| x < 0.0) || !f.eigenvalues.windows(2).all(|w| w[0] >= w[1])
        {
            return Err(model_err(
                "`eigenvalues` must be non-negative and descending",
            ));
        }
        if f.eigenvalues[l - 1] <= 0.0 {
            return Err(model_err("a retained eigenvalue is zero"));
        }
        for (k, v) in f.loadings.iter().enumerate() {
            if v.len() != m {
                return Err(model_err(format!(
                    "loading vector {} has {} entries, expected {m}",
                    k + 1,
                    v.len()
                )));
            }
            all_finite("loadings", v)?;
        }
        for a in 0..m {
            for b in a..m {
                let d: f64 = (0..m).map(|i| f.loadings[a][i] * f.loadings[b][i]).sum();
                let want = if a == b { 1.0 } else { 0.0 };
                if (d - want).abs() > 1e-8 {
                    return Err(model_err("`loadings` are not orthonormal"));
                }
            }
        }
        let lim = f.limits;
        if ![lim.spe, lim.t2, lim.phi]
            .iter()
            .all(|x| x.is_finite() && *x > 0.0)
        {
            return Err(model_err("`limits` must be positive and finite"));
        }

        let mut p = vec![0.0; m * l];
        for i in 0..m {
            for k in 0..l {
                p[i * l + k] = f.loadings[k][i];
            }
        }
        let r = m - l;
        let mut pres = vec![0.0; m * r];
        for i in 0..m {
            for j in 0..r {
                pres[i * r + j] = f.loadings[l + j][i];
            }
        }
        let inv_lambda: Vec<f64> = f.eigenvalues[..l].iter().map(|x| 1.0 / x).collect();
        let res_diag: Vec<f64> = (0..m)
            .map(|i| (l..m).map(|j| f.loadings[j][i] * f.loadings[j][i]).sum())
            .collect();
        let t2_diag: Vec<f64> = (0..m)
            .map(|i| {
                (0..l)
                    .map(|k| p[i * l + k] * p[i * l + k] * inv_lambda[k])
                    .sum()
            })
            .collect();
        let phi_diag: Vec<f64> = (0..m)
            .map(|i| t2_diag[i] / lim.t2 + res_diag[i] / lim.spe)
            .collect();
        Ok(PcaModel {
            file: f,
            kept,
            p,
            pres,
            inv_lambda,
            res_diag,
            t2_diag,
            phi_diag,
        })
    }

    /// Reads a model from its JSON form, validating it.
    pub fn from_json(s: &str) -> Result<Self, DetectError> {
        serde_json::from_str(s).map_err(|e| model_err(e.to_string()))
    }

    /// The model as pretty-printed JSON.
    pub fn to_json(&self) -> String {
        // A `ModelFile` of plain numbers, strings and vectors always serialises.
        serde_json::to_string_pretty(&self.file).unwrap_or_default()
    }

    /// Reads a model file written by [`save`](Self::save), refusing another `format` or
    /// `format_version` ([`from_json`](Self::from_json)); errors name the file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, DetectError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|error| DetectError::Read {
            path: path.to_path_buf(),
            error,
        })?;
        Self::from_json(&text).map_err(|e| DetectError::File {
            path: path.to_path_buf(),
            error: Box::new(e),
        })
    }

    /// Writes the model to `path` as pretty-printed JSON (through a temporary file
    /// renamed into place).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), DetectError> {
        let path = path.as_ref();
        write_replacing(path, (self.to_json() + "\n").as_bytes()).map_err(|error| {
            DetectError::Write {
                path: path.to_path_buf(),
                error,
            }
        })
    }

    /// The settings the model was fitted with.
    pub fn config(&self) -> &PcaConfig {
        &self.file.config
    }
    /// The names of the input columns, in order (the width [`score_into`](Self::score_into) expects).
    pub fn input_variables(&self) -> &[String] {
        &self.file.input_variables
    }
    /// The variables in the model (input columns minus [`dropped`](Self::dropped)); the
    /// order of every per-variable vector.
    pub fn variables(&self) -> &[String] {
        &self.file.variables
    }
    /// Zero-variance training columns left out.
    pub fn dropped(&self) -> &[Dropped] {
        &self.file.dropped
    }
    /// Number of training rows `N`.
    pub fn n_train(&self) -> usize {
        self.file.n_train
    }
    /// Training means.
    pub fn mean(&self) -> &[f64] {
        &self.file.mean
    }
    /// Training sample standard deviations (divisor `N − 1`).
    pub fn std(&self) -> &[f64] {
        &self.file.std
    }
    /// All eigenvalues of the training correlation matrix, descending.
    pub fn eigenvalues(&self) -> &[f64] {
        &self.file.eigenvalues
    }
    /// Cumulative explained-variance fractions, `k = 1..=m`.
    pub fn cumulative_variance(&self) -> &[f64] {
        &self.file.cumulative_variance
    }
    /// All eigenvectors (`loadings()[k]` belongs to `eigenvalues()[k]`), signed so that
    /// the entry of largest magnitude is positive.
    pub fn loadings(&self) -> &[Vec<f64>] {
        &self.file.loadings
    }
    /// Retained components `l`.
    pub fn components(&self) -> usize {
        self.file.components
    }
    /// `VRE(l)` for `l = 1..=m−1` (Qin & Dunia 2000), whatever the components rule.
    pub fn vre(&self) -> &[Option<f64>] {
        &self.file.vre
    }
    /// The limits `δ²` (SPE), `τ²` (T²), `ζ²` (φ).
    pub fn limits(&self) -> Limits {
        self.file.limits
    }
    /// How the limits were computed.
    pub fn limit_details(&self) -> &LimitDetails {
        &self.file.limit_details
    }
    /// The alarm rule.
    pub fn rule(&self) -> AlarmRule {
        self.file.config.rule
    }
    /// Warnings raised while fitting (dropped columns, SPE limit fallback).
    pub fn warnings(&self) -> &[String] {
        &self.file.warnings
    }
    /// A fresh persistence filter with the model's `k/n` (one per door).
    pub fn persistence_filter(&self) -> PersistenceFilter {
        PersistenceFilter::new(self.file.config.persistence)
    }
}

impl Serialize for PcaModel {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.file.serialize(s)
    }
}

impl<'de> Deserialize<'de> for PcaModel {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let f = ModelFile::deserialize(d)?;
        PcaModel::from_file(f).map_err(serde::de::Error::custom)
    }
}
