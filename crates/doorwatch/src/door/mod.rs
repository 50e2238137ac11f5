//! Per-door state: each door of a fleet judged against its own healthy reference,
//! temperature compensated, with its wear trend and a prognosis.
//!
//! The stateless [`DoorModel`](crate::diagnose::DoorModel) judges every operation
//! against one healthy reference — right on a rig, wrong on a fleet, where healthy doors
//! differ from each other by more than one door varies, and friction rises in the cold.
//! This module carries a [`DoorState`] per door from one operation to the next, in time
//! order. It is pure and synchronous: the batch tools (`doorwatch diagnose` on a
//! history) and the service drive the same [`Fleet::step`], so they give the same
//! verdicts. A door's state depends only on its own operations, its maintenance
//! events and the model: no state is shared between doors, so a fleet can be split by
//! door across threads or machines and give exactly the same result.
//!
//! All arithmetic is on **log ratios** `z = ln(x / x_ref) − c (T − T0)` of the six
//! parameters `x` (Table 2 order) to the fleet reference at the operation's setting,
//! compensated for the ambient temperature `T` with the model's fleet calibration
//! ([`crate::diagnose::calibration`]; no compensation without one or without
//! `ambient_c`).
//!
//! # Commissioning
//!
//! A door's first [`HistoryConfig::commissioning_ops`] (default 20) accepted operations —
//! and again after a `maintenance` or `replacement` event — make its reference (its
//! "golden run"): the mean of `z`, after dropping operations unlike the median. An
//! operation is accepted when
//! - it lies within the fleet's healthy spread **between doors**: in every parameter,
//!   `|z_k − m_B,k| ≤ q · √(σ²_B,k (1 + 1/n) + σ²_W,k)`, with the door mean `m_B`, the
//!   between-door variances `σ²_B` of `n` calibration doors, the within-door variances
//!   `σ²_W`, and `q` Student's t with `n − 1` degrees of freedom at 0.999 two-sided,
//!   Bonferroni over the six ([`crate::diagnose::calibration::between_quantile`]); without
//!   a calibration `m_B = 0`, `σ_B` = [`DEFAULT_BETWEEN_SD`] and `q` normal. Testing
//!   against the within-door spread would never let a healthy door far from the fleet
//!   mean finish commissioning, and with few calibration doors the spread is itself
//!   uncertain, hence Student's t;
//! - and, from the 6th accepted operation on, it agrees with the door's own earlier
//!   ones: `(z − median)ᵀ Σ_W⁻¹ (z − median) ≤ χ²₆(0.9999)`.
//!
//! While commissioning, the verdict is the fleet's: `fault` exactly when the operation
//! is refused, `healthy` otherwise, and `door_state = commissioning`. A door that is
//! **already faulty** when commissioned: a fault larger than the between-door spread is
//! refused operation after operation, so the door stays in commissioning with `fault`
//! verdicts (after `2 × commissioning_ops` refusals the reason says to inspect it); a
//! fault within the between-door spread becomes part of the door's reference — its
//! growth is still seen, its level is not (the fleet-level model is the only judge of
//! levels).
//!
//! # Monitoring
//!
//! After commissioning, an operation's offsets are taken from the door's reference,
//! `u = exp(z − r) − 1`, and scored by the calibration's within-door PCA (the model's
//! PCA without a calibration) and, when the model has one, by the directional test
//! along its fault directions against the within-door covariance
//! ([`crate::diagnose::directional`]); identification runs on `u`.
//!
//! **Drift versus wear.** Healthy doors change slowly (seals, seasons when `ambient_c` is
//! unknown). Only a `healthy` verdict moves the reference: `r ← r + clip(g (z − r),
//! ±ρ Δt)`, gain `g` = [`HistoryConfig::drift_gain`], at most `ρ` =
//! [`HistoryConfig::drift_per_day`] (0.5 %) per day since the last move. A fault that
//! grows faster than `ρ` outruns the reference and is detected; once detected, nothing
//! is absorbed. Without `ambient_c` this bounded drift is the (slow) re-baselining that
//! follows the seasons; daily swings are then part of the within-door spread the
//! calibration learns.
//!
//! # Health index, trend and prognosis
//!
//! Per trained fault class `c`, with `d_c` its mean training offsets and `W` the
//! within-door covariance, the estimated magnitude along `c`:
//! `h_c = d_cᵀ W⁻¹ u / (d_cᵀ W⁻¹ d_c)` (1 = the mean size of the training faults of
//! that class; it grows linearly with a fault's severity; healthy sd
//! `1/√(d_cᵀ W⁻¹ d_c)`). The last [`HistoryConfig::trend_window`] values of every class
//! are fitted with a broken line ([`trend`]); the class with the highest level is the
//! door's `health_index`, its slope the `trend`, and the time to
//! [`HistoryConfig::limit`] with its interval the prognosis (`ops_to_limit`,
//! `days_to_limit`, `days_lo`, `days_hi`). A **trend alarm** (`verdict = fault`,
//! `reason` says trend) is raised before the point alarm when both the level's and the
//! slope's lower 99.9 % bounds are above [`HistoryConfig::trend_alarm_level`] and zero.

pub mod alarm;
mod config;
mod evaluate;
mod fleet;
mod history;
mod job;
mod state;
mod step;
pub mod trend;

pub use config::HistoryConfig;
pub use evaluate::{FaultyDoor, FleetFigures, FleetRow, fleet_figures};
pub use fleet::{DEFAULT_BETWEEN_SD, Fleet};
pub use history::{DoorEvent, DoorHistory, calibrate, calibration_row, order_by_door};
pub use job::{
    CalibrateError, Calibrated, HISTORY_COLUMNS, HistoryJob, HistoryOutput, HistoryScratch,
    calibrate_source, door_events, observation, unix_seconds,
};
pub use state::{DoorReport, DoorState, Phase, STATE_VERSION};
pub use step::{Estimated, Judged, Observation};

/// Errors of per-door state.
#[derive(Debug, thiserror::Error)]
pub enum DoorError {
    /// A setting is out of range.
    #[error("invalid history setting `{field}`: {message}")]
    Config {
        /// The setting.
        field: String,
        /// Why it is invalid.
        message: String,
    },
    /// The model cannot be used for per-door state.
    #[error("door model: {0}")]
    Model(String),
    /// A serialised door state that cannot be used.
    #[error("{0}")]
    State(String),
    /// A statistical limit could not be computed.
    #[error(transparent)]
    Detect(#[from] crate::detect::DetectError),
}
