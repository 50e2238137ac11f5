//! Stage 2: PCA fault detection (SPE, T², combined index, contributions) — the paper's
//! section 3.2, eqs. (8)–(17), with the corrections of `shared/paper/NOTES.md`.
//!
//! # Method
//!
//! Fit ([`PcaConfig::fit`]) on `N` healthy observations of `m` variables:
//!
//! 1. standardize with the training mean and the **sample** standard deviation
//!    (eq. 8: `z = (x − x̄) / s`, `s² = Σ (x − x̄)² / (N − 1)`);
//! 2. correlation matrix `R = ZᵀZ / (N − 1)` (eq. 10 with divisor `N − 1`);
//! 3. symmetric eigendecomposition `R = P Λ Pᵀ` (eq. 11), eigenvalues descending (the
//!    paper's "singular values" `σ_i²`), each eigenvector signed so that its entry of
//!    largest magnitude is positive (the first such entry on ties); each eigenvalue is
//!    evaluated as the Rayleigh quotient `‖Z p_j‖² / (N − 1)` on the standardized data
//!    (non-negative, and as accurate for small eigenvalues as an SVD of `Z`);
//! 4. keep `l` components ([`Components`]), `1 ≤ l ≤ m − 1` (SPE needs a residual
//!    subspace) and `N > l + 1`;
//! 5. limits at confidence α ([`limits`]): SPE (eq. 15, Jackson–Mudholkar or Box), T²
//!    (eq. 16 corrected), φ (Yue & Qin 2001).
//!
//! Score ([`PcaModel::score_into`]) a new observation `x`, `z` standardized with the
//! *training* mean and std, `t = P_pcᵀ z`, `e = (I − P_pc P_pcᵀ) z`:
//!
//! - `T² = zᵀ P_pc Λ_pc⁻¹ P_pcᵀ z = Σ_k t_k² / λ_k` (eq. 14 with the missing Λ⁻¹);
//! - `SPE = ‖(I − P_pc P_pcᵀ) z‖² = ‖e‖²` (eq. 13);
//! - `φ = SPE/δ² + T²/τ²` (Yue & Qin 2001), `δ²`, `τ²` the SPE and T² limits in force;
//! - fault by the [`AlarmRule`]: `spe` (the paper's choice), `spe-or-t2` (eq. 17, the
//!   default) or `phi`; a statistic *exceeds* its limit when strictly greater.
//!
//! Contributions ([`Contributions`]) of variable `i` for an index `zᵀ M z`: the
//! reconstruction-based contribution (Alcala & Qin 2009) `RBC_i = (ξ_iᵀ M z)² / m_ii`
//! with `M = I − P P ᵀ` (SPE), `P Λ⁻¹ Pᵀ` (T²) and `Φ = P Λ⁻¹ Pᵀ/τ² + (I − PPᵀ)/δ²` (φ);
//! and the plain SPE contributions `e_i²`. A variable with `m_ii < 1e-12` (it cannot
//! move that index) gets contribution 0.
//!
//! A model never re-estimates its limits on the data it scores; it is serialisable
//! (JSON with `format = "doorwatch-pca"` and [`FORMAT_VERSION`]; files from
//! [`OLDEST_FORMAT_VERSION`] on are read) and validated on load.
//!
//! # Edge cases
//!
//! Errors, never NaN: `N ≤ l + 1` ([`DetectError::TooFewRows`]); a zero-variance training
//! column (error by default, or dropped with a warning — [`ZeroVariance`]); `l = m`, or an
//! empty residual subspace ([`DetectError::Components`], [`DetectError::Degenerate`]);
//! non-finite inputs ([`DetectError::NonFinite`]); the wrong number of columns
//! ([`DetectError::Dimension`]).

mod components;
mod config;
mod cv;
pub mod limits;
mod model;
mod persistence;
mod score;

pub use components::{cumulative_variance, select as select_components, vre};
pub use config::{AlarmRule, Components, PcaConfig, Persistence, SpeLimit, T2Limit, ZeroVariance};
pub use limits::{JM_H0_MIN, Limits, PhiLimitInfo, SpeLimitInfo};
pub use model::{Dropped, FORMAT, FORMAT_VERSION, LimitDetails, OLDEST_FORMAT_VERSION, PcaModel};
pub use persistence::PersistenceFilter;
pub use score::{Contributions, Score, Scratch, Statistic, Stats};

/// Errors of PCA fault detection.
#[derive(Debug, thiserror::Error)]
pub enum DetectError {
    /// A configuration value is out of range.
    #[error("invalid PCA setting `{field}`: {message}")]
    Config {
        /// The setting.
        field: String,
        /// Why it is invalid.
        message: String,
    },
    /// Data of the wrong shape (number of columns, names).
    #[error("{message}")]
    Dimension {
        /// What was expected and what was found.
        message: String,
    },
    /// A NaN or infinite input value.
    #[error("non-finite value {value} in variable `{variable}`{}", row.map(|r| format!(" at row {r}")).unwrap_or_default())]
    NonFinite {
        /// 1-based row number in the data given, if scoring several rows.
        row: Option<usize>,
        /// The variable.
        variable: String,
        /// The value.
        value: f64,
    },
    /// Too few training rows for the number of components.
    #[error(
        "too few training rows: {rows} rows for {components} components (PCA limits need N > l + 1, i.e. at least {} rows)",
        components + 2
    )]
    TooFewRows {
        /// Rows given.
        rows: usize,
        /// Components `l`.
        components: usize,
    },
    /// Training columns with zero variance (and `zero_variance = "error"`).
    #[error(
        "training column(s) with zero variance cannot be standardized: {}; remove them or set zero_variance = \"drop\" (--zero-variance drop)",
        variables.join(", ")
    )]
    ZeroVariance {
        /// The constant columns.
        variables: Vec<String>,
    },
    /// The components rule gives an unusable `l`.
    #[error("number of components: {message}")]
    Components {
        /// Why.
        message: String,
    },
    /// Degenerate data (no residual variance, a zero-variance component) or overflow.
    #[error("{message}")]
    Degenerate {
        /// Why.
        message: String,
    },
    /// A distribution quantile could not be computed.
    #[error("distribution: {message}")]
    Distribution {
        /// Why.
        message: String,
    },
    /// A model file that is not a valid doorwatch PCA model.
    #[error("invalid PCA model: {message}")]
    Model {
        /// Why.
        message: String,
    },
    /// A model file that cannot be read ([`PcaModel::load`]).
    #[error("cannot read {}: {error}", path.display())]
    Read {
        /// The file.
        path: std::path::PathBuf,
        /// The error (in the message, not chained, so that it is printed once).
        error: std::io::Error,
    },
    /// A model file that cannot be written ([`PcaModel::save`]).
    #[error("cannot write {}: {error}", path.display())]
    Write {
        /// The file.
        path: std::path::PathBuf,
        /// The error (in the message, not chained, so that it is printed once).
        error: std::io::Error,
    },
    /// A file read by [`PcaModel::load`] that is not a valid doorwatch PCA model.
    #[error("{}: not a doorwatch PCA model: {error}", path.display())]
    File {
        /// The file.
        path: std::path::PathBuf,
        /// What is wrong with it (a [`DetectError::Model`]).
        error: Box<DetectError>,
    },
}
