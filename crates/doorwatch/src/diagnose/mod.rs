//! The diagnosis pipeline: estimation → PCA detection → identification (paper section
//! 4.B), trained into one [`DoorModel`].
//!
//! (Method, choices and measured figures: see `docs/pipeline.md`; the summary is below.)
//!
//! # Training ([`TrainConfig::fit`])
//!
//! From a labelled dataset (`normal`, `roller`, `nut`, other fault names):
//!
//! 1. **Estimate** `J, α, β` of both strokes of every operation ([`crate::estimate`],
//!    whole-stroke LIF + least squares). An operation that cannot be estimated, or whose
//!    window does not identify the parameters, is left out of training and listed in
//!    [`TrainingSummary::skipped`] with its reason.
//! 2. **Healthy reference** ([`Reference`]): the mean healthy parameters per open/close
//!    time setting (the estimates of a healthy door move with the speed profile: α by up
//!    to 8 % between 2.5 s and 4 s on the independent simulator). A setting not seen in
//!    training is interpolated between its trained neighbours (the nearest outside their
//!    range) and the diagnosis says so in `reason`.
//! 3. **Relative offsets** (Table 2): `x/x_ref − 1` in the order
//!    `J_c, α_c, β_c, J_o, α_o, β_o`.
//! 4. **PCA detection** ([`crate::detect`], eqs. 8–17 corrected) on the healthy offsets;
//!    default α = 0.999 and the eq. (17) rule `spe-or-t2`: at α = 0.99 the two limits
//!    together gave 1.5–7 % false alarms on healthy test data of both simulators, at 0.999
//!    0–1 %, with every fault of the test sets still detected.
//!    The limits are fitted for new operations, not for the training ones: the PCA's rows
//!    are each healthy operation's offsets from its setting's reference without itself
//!    ([`Reference::held_out_offsets`], `held_out_reference`), and the SPE limit is
//!    scaled by the rows' leave-one-out SPE (`[pca] spe_cv`). On 20 physics variants of
//!    the independent simulator they took the worst false-alarm rate from 1.5 to 1.0 %
//!    (docs/generalise.md).
//! 5. **Identification**, every method trained (see [`Method`]); the labelled fault
//!    operations only, as NOTES.md explains (PCA decides whether, identification which):
//!    - `signature` (default, [`classifier`]): offsets + residual order spectrum
//!      ([`signature`]) with fault rays, severity-scaled scatter and an `unknown`
//!      rejection test;
//!    - `paper`: power-change-rate angle features (eq. 18) → dynamic hierarchical
//!      clustering → rough-set reduct rules ([`crate::identify`]); `unknown` when no
//!      rule matches;
//!    - `centroid`: nearest class centroid of the standardized offsets (baseline).
//!
//! # Diagnosis ([`DoorModel::diagnose_with`])
//!
//! Estimate → offsets against the setting's reference → SPE, T², φ and contributions →
//! `healthy` (class `normal`) when no alarm, else `fault` with the class of the chosen
//! method (`unknown` when it cannot tell). A stroke that cannot be estimated gives
//! `undetermined` with the reason — unless it is stalled (no motion while the motor
//! draws at least [`STALL_CURRENT`] × the healthy friction current): then `fault`,
//! its class from the other stroke when that one moved and is off the healthy spread
//! (the `signature` model marginalised to that stroke's features,
//! [`SignatureClassifier::classify_marginal`]), else `unknown`; nothing is dropped.
//! Healthy operations cost only the estimation and the PCA score; the identification
//! features are computed only after an alarm. The caller's [`Scratch`] makes the hot
//! path allocation-free.
//!
//! # Model file
//!
//! JSON with `format = "doorwatch-door-model"` and [`FORMAT_VERSION`]; it holds
//! everything needed to diagnose (settings, torque constant, references, PCA model,
//! cuts, rules, class models). [`DoorModel::load`] refuses a file of another format or
//! version with a message that says what to do.

pub mod calibration;
mod centroid;
pub mod classifier;
mod config;
pub mod directional;
pub mod evaluate;
mod model;
mod model_file;
mod reference;
mod result;
pub mod signature;
mod train;

pub use crate::detect::Limits;
pub use crate::estimate::{OperationParams, StrokeParams};
pub use calibration::{
    DoorSeries, FleetCalibration, TemperatureModel, fit_calibration, fit_temperature,
};
pub use centroid::CentroidModel;
pub use classifier::{ClassDecision, ClassModel, SignatureClassifier};
pub use config::{
    ClassifierConfig, Method, PaperConfig, PaperStrokes, ReferenceMode, SignatureConfig,
    TrainConfig,
};
pub use directional::{DirectionalScore, DirectionalTest, FaultDirection};
pub(crate) use model::{Detector, OffsetsFn, Prepared};
pub use model::{
    DoorModel, MethodOutcome, NORMAL, PaperModel, STALL_CURRENT, Scratch, SkippedOperation,
    TrainingSummary,
};
pub use model_file::{FORMAT, FORMAT_VERSION, OLDEST_FORMAT_VERSION};
pub use reference::{Lookup, Reference, SettingReference};
pub use result::{Diagnoser, Diagnosis, Verdict};

/// Errors of the diagnosis pipeline.
#[derive(Debug, thiserror::Error)]
pub enum DiagnoseError {
    /// A configuration value is out of range.
    #[error("invalid diagnosis setting `{field}`: {message}")]
    Config {
        /// The setting.
        field: String,
        /// Why it is invalid.
        message: String,
    },
    /// The training data cannot give a model.
    #[error("training: {message}")]
    Train {
        /// Why.
        message: String,
    },
    /// The signature features of a stroke cannot be computed.
    #[error("signature features: {message}")]
    Signature {
        /// Why.
        message: String,
    },
    /// A model file that is not a usable doorwatch door model.
    #[error("{}: {message}", path.as_ref().map_or_else(|| "model".to_string(), |p| p.display().to_string()))]
    Model {
        /// The file, when the model came from one.
        path: Option<std::path::PathBuf>,
        /// What is wrong and what to do.
        message: String,
    },
    /// An I/O error on a model file.
    #[error("{}: {error}", path.display())]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// The error (in the message, not chained, so that it is printed once).
        error: std::io::Error,
    },
    /// Stage 1 failed where it must not (e.g. invalid estimation settings).
    #[error(transparent)]
    Estimate(#[from] crate::estimate::EstimateError),
    /// Stage 2 failed (e.g. too few healthy operations for the PCA limits).
    #[error(transparent)]
    Detect(#[from] crate::detect::DetectError),
    /// Stage 3 failed.
    #[error(transparent)]
    Identify(#[from] crate::identify::IdentifyError),
}
