//! The `signature` identification method: fault classes as rays from the healthy state
//! with a severity-scaled scatter, and a rejection test for faults no class explains.
//!
//! # Model
//!
//! The feature vector `z` of a detected operation holds the six relative offsets of
//! Table 2 and the signed residual band excesses `sign(P_b − P̄_b) √|P_b − P̄_b|` of both
//! strokes ([`super::signature`]; `P̄_b` the healthy band power of the setting). Both
//! kinds grow in proportion to a fault's severity: a fault of severity `s` scales the
//! parameters as `p (1 + s (r − 1))` (so the offsets are `s (r − 1)`), and a friction
//! ripple of amplitude `s·a` adds `s² a²` to a band's power.
//!
//! - **Healthy** operations of setting `q`: `z ~ N(μ_q, S_q)`, `S_q = D_q R D_q` with the
//!   per-setting healthy standard deviations `D_q` (shrunk towards the pooled ones,
//!   weight `n/(n + n0)` on the log scale) and one healthy correlation matrix `R` for
//!   every setting (shrunk towards `I`).
//! - **Fault class** `f`: `z = μ_q + a m_f + e`, `e ~ N(0, S_q + a² C_f)`, `a > 0`.
//!   `m_f` is the class's mean direction, scaled so that its training operations have
//!   mean magnitude 1; `C_f` the scatter of the class per unit magnitude (deviations of
//!   `(z − μ_q)/a` from `m_f`, covariance shrunk towards its diagonal, times a margin
//!   for what few labelled operations do not show: `offset_inflation` on the block of
//!   the six offsets, `class_inflation` on the bands' block, `√(k_i k_j)` between).
//!   Because the
//!   scatter scales with `a`, an incipient fault (small `a`) must lie close to the ray,
//!   a severe one may scatter more — a class trained at 50–100 % severity recognises
//!   faults at 15 %.
//! - **Leave-one-out factor** (`loo_inflation`, off by default): instead of one
//!   `class_inflation` for every class, each class's factor `k_f` is the smallest in
//!   `[1, class_inflation]` at which each of its labelled operations, held out of the
//!   class's fit (`m_f`, `C_f` refitted on the others), passes the rejection test below;
//!   the largest over the held-out operations, times `loo_margin`, capped at
//!   `class_inflation`. A class whose operations predict each other gets a tighter region
//!   (fewer untrained faults taken in); docs/generalise.md measures what it trades.
//!
//! # Decision
//!
//! For each class, the magnitude `â` maximising the class likelihood is found by the
//! fixed point `a ← mᵀΣ(a)⁻¹x / mᵀΣ(a)⁻¹m` (`x = z − μ_q`, `Σ(a) = S_q + a²C_f`); its
//! squared Mahalanobis distance `d²_f = (x − â m)ᵀ Σ(â)⁻¹ (x − â m)` and score
//! `d²_f + ln det Σ(â)` (minus twice the log-likelihood up to a constant) follow. The
//! class with the lowest score wins; if its `d²` exceeds the χ²(p) quantile at
//! `reject_confidence` (p = number of features), no known class explains the fault and
//! the answer is **`unknown`** — never the nearest class by default.
//!
//! All of it is cheap: `S_q` and `C_f` are diagonalised together once per trained
//! setting and class (`L_q⁻¹ C_f L_q⁻ᵀ = U Λ Uᵀ`, `S_q = L_q L_qᵀ`), so that with
//! `y = Uᵀ L_q⁻¹ x`, `μ = Uᵀ L_q⁻¹ m`: `d²(a) = Σ_j (y_j − a μ_j)²/(1 + a² λ_j)` and
//! `ln det Σ(a) = ln det S_q + Σ_j ln(1 + a² λ_j)` — one `p × p` product per class and
//! a few `O(p)` iterations.

use super::DiagnoseError;
use super::config::ClassifierConfig;
use crate::detect::limits::chi2_quantile;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// One training row of the classifier.
#[derive(Debug, Clone, Copy)]
pub struct Row<'a> {
    /// Index of the trained setting whose spread applies (`None`: pooled).
    pub setting: Option<usize>,
    /// The feature vector.
    pub z: &'a [f64],
}

/// A fault class of the `signature` classifier.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassModel {
    /// Class label (`roller`, `nut`, …).
    pub name: String,
    /// Training operations.
    pub operations: usize,
    /// Mean direction `m_f` (feature units, magnitude 1 = the training mean).
    pub direction: Vec<f64>,
    /// Scatter per unit magnitude `C_f`, `p × p` row-major (shrunk, inflated).
    pub scatter: Vec<f64>,
    /// Magnitudes of the training operations: min, median, max.
    pub training_magnitude: [f64; 3],
    /// The factor on the scatter (`class_inflation`, or the leave-one-out one); absent
    /// in files written before it was recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inflation: Option<f64>,
}

/// The healthy spread of one trained setting (or pooled).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HealthySpread {
    /// The setting, s (`None`: pooled).
    pub profile_s: Option<f64>,
    /// Healthy operations of the setting.
    pub operations: usize,
    /// Healthy mean `μ_q` of each feature.
    pub mean: Vec<f64>,
    /// Healthy standard deviation `D_q` of each feature (shrunk towards the pooled one).
    pub sd: Vec<f64>,
}

/// Precomputed per (setting, class): `W = Uᵀ L⁻¹`, `μ = W m`, `λ`, `ln det S`.
#[derive(Debug, Clone, PartialEq)]
struct Table {
    w: Vec<f64>,
    mu: Vec<f64>,
    lambda: Vec<f64>,
    logdet_s: f64,
}

/// The fitted `signature` classifier.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "ClassifierFile", into = "ClassifierFile")]
pub struct SignatureClassifier {
    file: ClassifierFile,
    /// `tables[q][f]`: `q` over `spreads` (the pooled spread last), `f` over classes.
    tables: Vec<Vec<Table>>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ClassifierFile {
    features: Vec<String>,
    spreads: Vec<HealthySpread>,
    pooled: HealthySpread,
    correlation: Vec<f64>,
    classes: Vec<ClassModel>,
    threshold: f64,
    reject_confidence: f64,
}

/// What the classifier says about one operation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassDecision {
    /// The best class (index into [`SignatureClassifier::classes`]).
    pub best: usize,
    /// `true` when the best class does not explain the features (`d² > threshold`):
    /// the answer is `unknown`.
    pub unknown: bool,
    /// Squared Mahalanobis distance to the best class.
    pub d2: f64,
    /// The fitted magnitude `â` of the best class (1 = its training mean).
    pub magnitude: f64,
    /// `(d², score)` of every class.
    pub per_class: Vec<(f64, f64)>,
}

/// Caller-owned buffers of [`SignatureClassifier::classify_into`].
#[derive(Debug, Clone, Default)]
pub struct ClassifierScratch {
    x: Vec<f64>,
    y: Vec<f64>,
}

pub(super) fn err(message: impl Into<String>) -> DiagnoseError {
    DiagnoseError::Train {
        message: message.into(),
    }
}

fn model_err(message: impl Into<String>) -> String {
    message.into()
}

impl TryFrom<ClassifierFile> for SignatureClassifier {
    type Error = String;
    fn try_from(file: ClassifierFile) -> Result<Self, String> {
        let p = file.features.len();
        if p == 0 {
            return Err(model_err("the classifier has no features"));
        }
        if file.correlation.len() != p * p {
            return Err(model_err(format!(
                "correlation has {} values, expected {p}×{p}",
                file.correlation.len()
            )));
        }
        for s in file.spreads.iter().chain(std::iter::once(&file.pooled)) {
            if s.mean.len() != p
                || s.sd.len() != p
                || s.sd.iter().any(|v| !(v.is_finite() && *v > 0.0))
            {
                return Err(model_err(
                    "a healthy spread has the wrong length or a zero sd",
                ));
            }
        }
        for c in &file.classes {
            if c.direction.len() != p || c.scatter.len() != p * p {
                return Err(model_err(format!("class `{}` has the wrong size", c.name)));
            }
        }
        if !(file.threshold.is_finite() && file.threshold > 0.0) {
            return Err(model_err("the rejection threshold must be positive"));
        }
        let r = DMatrix::from_row_slice(p, p, &file.correlation);
        let lr = r
            .clone()
            .cholesky()
            .ok_or_else(|| model_err("the healthy correlation matrix is not positive definite"))?
            .l();
        let mut tables = Vec::new();
        for s in file.spreads.iter().chain(std::iter::once(&file.pooled)) {
            let mut row = Vec::new();
            for c in &file.classes {
                row.push(table(&lr, &s.sd, &c.direction, &c.scatter, &c.name)?);
            }
            tables.push(row);
        }
        Ok(Self { file, tables })
    }
}

impl From<SignatureClassifier> for ClassifierFile {
    fn from(c: SignatureClassifier) -> Self {
        c.file
    }
}

/// `W = Uᵀ L⁻¹` etc. for `S = D R D`, `L = D L_R`, of the class `name` with mean
/// direction `direction` and scatter `scatter` (`p × p` row-major).
fn table(
    lr: &DMatrix<f64>,
    sd: &[f64],
    direction: &[f64],
    scatter: &[f64],
    name: &str,
) -> Result<Table, String> {
    let p = sd.len();
    let d = DMatrix::from_diagonal(&DVector::from_column_slice(sd));
    let l = &d * lr;
    let linv = l
        .clone()
        .try_inverse()
        .ok_or_else(|| model_err("the healthy covariance is singular"))?;
    let cm = DMatrix::from_row_slice(p, p, scatter);
    let ct = &linv * cm * linv.transpose();
    let ct = (&ct + ct.transpose()) * 0.5;
    let eig = ct.symmetric_eigen();
    let w = eig.eigenvectors.transpose() * &linv;
    let mu = &w * DVector::from_column_slice(direction);
    let logdet_s = 2.0 * (0..p).map(|i| l[(i, i)].abs().ln()).sum::<f64>();
    let lambda: Vec<f64> = eig.eigenvalues.iter().map(|v| v.max(0.0)).collect();
    let mut wv = Vec::with_capacity(p * p);
    for i in 0..p {
        for j in 0..p {
            wv.push(w[(i, j)]);
        }
    }
    if wv.iter().chain(mu.iter()).any(|v| !v.is_finite()) || !logdet_s.is_finite() {
        return Err(model_err(format!("class `{name}`: non-finite tables")));
    }
    Ok(Table {
        w: wv,
        mu: mu.iter().copied().collect(),
        lambda,
        logdet_s,
    })
}

pub(super) fn mean_sd(rows: &[&[f64]], p: usize) -> (Vec<f64>, Vec<f64>) {
    let n = rows.len() as f64;
    let mut mean = vec![0.0; p];
    for r in rows {
        for (m, v) in mean.iter_mut().zip(r.iter()) {
            *m += v / n;
        }
    }
    let mut var = vec![0.0; p];
    for r in rows {
        for ((s, v), m) in var.iter_mut().zip(r.iter()).zip(&mean) {
            *s += (v - m) * (v - m);
        }
    }
    let sd = var
        .into_iter()
        .map(|s| (s / (n - 1.0).max(1.0)).sqrt())
        .collect();
    (mean, sd)
}

/// One class's deviations from the healthy mean, with the setting of each.
type ClassRows = [(Option<usize>, DVector<f64>)];

/// Fits one class on `rows`: the mean direction `m` (scaled so that the magnitudes
/// average 1, by five fixed-point rounds), the scatter per unit magnitude shrunk towards
/// its diagonal by `shrinkage` (`p × p` row-major, not inflated), and the magnitudes.
fn fit_class(
    rows: &ClassRows,
    s_solve: &impl Fn(Option<usize>, &DVector<f64>) -> DVector<f64>,
    shrinkage: f64,
) -> (DVector<f64>, Vec<f64>, Vec<f64>) {
    let p = rows.first().map_or(0, |(_, x)| x.len());
    let n = rows.len() as f64;
    let mut m = rows.iter().fold(DVector::zeros(p), |acc, (_, x)| acc + x) / n;
    let magnitudes = |m: &DVector<f64>| -> Vec<f64> {
        rows.iter()
            .map(|(q, x)| {
                let sm = s_solve(*q, m);
                (x.dot(&sm) / m.dot(&sm)).max(0.05)
            })
            .collect()
    };
    for _ in 0..5 {
        let a = magnitudes(&m);
        m = rows
            .iter()
            .zip(&a)
            .fold(DVector::zeros(p), |acc, ((_, x), ai)| acc + x / *ai)
            / n;
    }
    let a = magnitudes(&m);
    let mut c = DMatrix::<f64>::zeros(p, p);
    for ((_, x), ai) in rows.iter().zip(&a) {
        let r = (x - &m * *ai) / *ai;
        c += &r * r.transpose();
    }
    c /= (n - 1.0).max(1.0);
    let mut scatter = vec![0.0; p * p];
    for i in 0..p {
        for j in 0..p {
            let v = c[(i, j)];
            scatter[i * p + j] = if i == j { v } else { (1.0 - shrinkage) * v };
        }
    }
    (m, scatter, a)
}

/// The magnitude `â` of a class that maximises its likelihood for `y = W x` (the fixed
/// point of the module's documentation), with the class scatter scaled by `k`; returns
/// `(â, d²(â), Σ_j ln(1 + â² k λ_j))`.
fn best_magnitude(y: &[f64], mu: &[f64], lam: &[f64], k: f64) -> (f64, f64, f64) {
    let (num, den) = y
        .iter()
        .zip(mu)
        .fold((0.0, 0.0), |(n, d), (y, m)| (n + y * m, d + m * m));
    let mut a = (num / den).max(1e-3);
    for _ in 0..12 {
        let (mut num, mut den) = (0.0, 0.0);
        for ((y, m), l) in y.iter().zip(mu).zip(lam) {
            let w = 1.0 / (1.0 + a * a * k * l);
            num += w * y * m;
            den += w * m * m;
        }
        let next = (num / den).max(1e-3);
        let done = (next - a).abs() <= 1e-9 * a;
        a = next;
        if done {
            break;
        }
    }
    let (mut d2, mut ld) = (0.0, 0.0);
    for ((y, m), l) in y.iter().zip(mu).zip(lam) {
        let v = 1.0 + a * a * k * l;
        let r = y - a * m;
        d2 += r * r / v;
        ld += v.ln();
    }
    (a, d2, ld)
}

/// The leave-one-out factor on a class's scatter: each row is held out, the class
/// refitted on the others, and the smallest factor `k ∈ [1, class_inflation]` found
/// (bisection on `ln k`) at which the held-out row's `d²` is within `threshold`; the
/// largest over the rows, times `loo_margin`, capped at `class_inflation`. A class too
/// small to hold a row out (fewer than 3) gets `class_inflation`.
fn loo_inflation<'s>(
    rows: &ClassRows,
    s_solve: &impl Fn(Option<usize>, &DVector<f64>) -> DVector<f64>,
    lr: &DMatrix<f64>,
    spread_of: &impl Fn(Option<usize>) -> &'s HealthySpread,
    config: &ClassifierConfig,
    threshold: f64,
) -> Result<f64, DiagnoseError> {
    let kmax = config.class_inflation.max(1.0);
    if rows.len() < 3 {
        return Ok(kmax);
    }
    let mut need: f64 = 1.0;
    let mut rest = Vec::with_capacity(rows.len() - 1);
    for (i, (q, x)) in rows.iter().enumerate() {
        rest.clear();
        rest.extend(
            rows.iter()
                .enumerate()
                .filter(|(j, _)| *j != i)
                .map(|(_, r)| r.clone()),
        );
        let (m, c, _) = fit_class(&rest, s_solve, config.class_shrinkage);
        let t = table(lr, &spread_of(*q).sd, m.as_slice(), &c, "held out").map_err(err)?;
        let p = x.len();
        let y: Vec<f64> = (0..p)
            .map(|r| {
                t.w[r * p..(r + 1) * p]
                    .iter()
                    .zip(x.iter())
                    .map(|(a, b)| a * b)
                    .sum()
            })
            .collect();
        let d2 = |k: f64| best_magnitude(&y, &t.mu, &t.lambda, k).1;
        if d2(1.0) <= threshold {
            continue;
        }
        if d2(kmax) > threshold {
            need = kmax;
            break;
        }
        let (mut lo, mut hi) = (0.0_f64, kmax.ln());
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            if d2(mid.exp()) > threshold {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        need = need.max(hi.exp());
    }
    Ok((need * config.loo_margin).min(kmax))
}

impl SignatureClassifier {
    /// Fits the classifier. `healthy`: healthy training rows; `faults`: labelled fault
    /// rows; `settings`: the trained settings (spread index `i` is `settings[i]`).
    /// Classes with fewer than `min_class_size` rows are left out.
    pub fn fit(
        config: &ClassifierConfig,
        features: Vec<String>,
        settings: &[f64],
        healthy: &[Row<'_>],
        faults: &[(&str, Row<'_>)],
    ) -> Result<Self, DiagnoseError> {
        config.check()?;
        let p = features.len();
        if healthy.len() < 3 {
            return Err(err(format!(
                "{} healthy operations with features; at least 3 are needed",
                healthy.len()
            )));
        }
        let all: Vec<&[f64]> = healthy.iter().map(|r| r.z).collect();
        let (mean0, sd0) = mean_sd(&all, p);
        if let Some(j) = sd0.iter().position(|s| !(*s > 0.0 && s.is_finite())) {
            return Err(err(format!(
                "feature `{}` does not vary over the healthy training operations",
                features[j]
            )));
        }
        let pooled = HealthySpread {
            profile_s: None,
            operations: healthy.len(),
            mean: mean0.clone(),
            sd: sd0.clone(),
        };
        let mut spreads = Vec::new();
        for (q, &ps) in settings.iter().enumerate() {
            let rows: Vec<&[f64]> = healthy
                .iter()
                .filter(|r| r.setting == Some(q))
                .map(|r| r.z)
                .collect();
            let n = rows.len();
            let w = n as f64 / (n as f64 + config.setting_pseudo_count);
            let (mut mean, mut sd) = if n >= 2 {
                mean_sd(&rows, p)
            } else {
                (mean0.clone(), sd0.clone())
            };
            for j in 0..p {
                mean[j] = w * mean[j] + (1.0 - w) * mean0[j];
                let sj = if sd[j] > 0.0 { sd[j] } else { sd0[j] };
                sd[j] = (w * sj.ln() + (1.0 - w) * sd0[j].ln()).exp();
            }
            spreads.push(HealthySpread {
                profile_s: Some(ps),
                operations: n,
                mean,
                sd,
            });
        }
        let spread_of = |s: Option<usize>| s.map_or(&pooled, |q| &spreads[q]);
        // Healthy correlation of the standardized features.
        let mut cov = DMatrix::<f64>::zeros(p, p);
        for r in healthy {
            let sp = spread_of(r.setting);
            let u = DVector::from_iterator(p, (0..p).map(|j| (r.z[j] - sp.mean[j]) / sp.sd[j]));
            cov += &u * u.transpose();
        }
        cov /= (healthy.len() as f64 - 1.0).max(1.0);
        let dg: Vec<f64> = (0..p).map(|j| cov[(j, j)].max(1e-12).sqrt()).collect();
        let g = config.healthy_shrinkage;
        let mut corr = vec![0.0; p * p];
        for i in 0..p {
            for j in 0..p {
                let c = cov[(i, j)] / (dg[i] * dg[j]);
                corr[i * p + j] = if i == j { 1.0 } else { (1.0 - g) * c };
            }
        }
        let lr = DMatrix::from_row_slice(p, p, &corr)
            .cholesky()
            .ok_or_else(|| err("the healthy correlation matrix is not positive definite"))?;
        // S_q⁻¹ applied to a vector, for the class fits.
        let s_solve = |q: Option<usize>, v: &DVector<f64>| -> DVector<f64> {
            let sd = &spread_of(q).sd;
            let scaled = DVector::from_iterator(p, (0..p).map(|j| v[j] / sd[j]));
            let sol = lr.solve(&scaled);
            DVector::from_iterator(p, (0..p).map(|j| sol[j] / sd[j]))
        };
        let threshold = chi2_quantile(p as f64, config.reject_confidence)
            .map_err(|e| err(format!("rejection threshold: {e}")))?;
        let mut names: Vec<&str> = faults.iter().map(|(l, _)| *l).collect();
        names.sort_unstable();
        names.dedup();
        let mut classes = Vec::new();
        for name in names {
            let rows: Vec<(Option<usize>, DVector<f64>)> = faults
                .iter()
                .filter(|(l, _)| *l == name)
                .map(|(_, r)| {
                    let sp = spread_of(r.setting);
                    (
                        r.setting,
                        DVector::from_iterator(p, (0..p).map(|j| r.z[j] - sp.mean[j])),
                    )
                })
                .collect();
            if rows.len() < config.min_class_size {
                continue;
            }
            let (m, c, a) = fit_class(&rows, &s_solve, config.class_shrinkage);
            let inflation = if config.loo_inflation {
                loo_inflation(&rows, &s_solve, &lr.l(), &spread_of, config, threshold)?
            } else {
                config.class_inflation
            };
            // Per-feature factors: the offsets' block may have its own.
            let factor: Vec<f64> = (0..p)
                .map(|j| {
                    if config.offsets && j < 6 {
                        config.offset_inflation
                    } else {
                        inflation
                    }
                })
                .collect();
            let scatter: Vec<f64> = c
                .iter()
                .enumerate()
                .map(|(ij, v)| (factor[ij / p] * factor[ij % p]).sqrt() * v)
                .collect();
            let mut sorted = a.clone();
            sorted.sort_by(f64::total_cmp);
            classes.push(ClassModel {
                name: name.to_string(),
                operations: rows.len(),
                direction: m.iter().copied().collect(),
                scatter,
                training_magnitude: [
                    sorted[0],
                    sorted[sorted.len() / 2],
                    sorted[sorted.len() - 1],
                ],
                inflation: Some(inflation),
            });
        }
        let file = ClassifierFile {
            features,
            spreads,
            pooled,
            correlation: corr,
            classes,
            threshold,
            reject_confidence: config.reject_confidence,
        };
        SignatureClassifier::try_from(file).map_err(err)
    }

    /// Feature names.
    pub fn features(&self) -> &[String] {
        &self.file.features
    }

    /// The fault classes.
    pub fn classes(&self) -> &[ClassModel] {
        &self.file.classes
    }

    /// The rejection threshold on `d²` (χ²(p) quantile).
    pub fn threshold(&self) -> f64 {
        self.file.threshold
    }

    /// Healthy spreads per trained setting.
    pub fn spreads(&self) -> &[HealthySpread] {
        &self.file.spreads
    }

    /// Classifies the features `z` of a detected operation whose setting has spread
    /// index `setting` (see [`super::Reference::spread_index`]). Does not allocate once
    /// `scratch` has grown. `None` when the model has no fault class.
    pub fn classify_into(
        &self,
        z: &[f64],
        setting: Option<usize>,
        scratch: &mut ClassifierScratch,
        per_class: &mut Vec<(f64, f64)>,
    ) -> Option<(usize, f64, f64)> {
        let p = self.file.features.len();
        let q = setting
            .filter(|&q| q < self.file.spreads.len())
            .unwrap_or(self.file.spreads.len());
        let sp = self.file.spreads.get(q).unwrap_or(&self.file.pooled);
        scratch.x.clear();
        scratch.x.extend(z.iter().zip(&sp.mean).map(|(v, m)| v - m));
        scratch.y.resize(p, 0.0);
        per_class.clear();
        let mut best: Option<(usize, f64, f64, f64)> = None;
        for (f, t) in self.tables[q].iter().enumerate() {
            for i in 0..p {
                let row = &t.w[i * p..(i + 1) * p];
                scratch.y[i] = row.iter().zip(&scratch.x).map(|(a, b)| a * b).sum();
            }
            let (a, d2, ld) = best_magnitude(&scratch.y, &t.mu, &t.lambda, 1.0);
            let ld = ld + t.logdet_s;
            let score = d2 + ld;
            per_class.push((d2, score));
            if best.is_none_or(|(_, s, _, _)| score < s) {
                best = Some((f, score, d2, a));
            }
        }
        best.map(|(f, _, d2, a)| (f, d2, a))
    }

    /// Allocating convenience form of [`classify_into`](Self::classify_into).
    pub fn classify(&self, z: &[f64], setting: Option<usize>) -> Option<ClassDecision> {
        let mut s = ClassifierScratch::default();
        let mut per = Vec::new();
        let (best, d2, a) = self.classify_into(z, setting, &mut s, &mut per)?;
        Some(ClassDecision {
            best,
            unknown: d2.is_nan() || d2 > self.file.threshold,
            d2,
            magnitude: a,
            per_class: per,
        })
    }
}

#[path = "classifier_marginal.rs"]
mod marginal;

#[cfg(test)]
#[path = "classifier_tests.rs"]
pub(super) mod tests;
