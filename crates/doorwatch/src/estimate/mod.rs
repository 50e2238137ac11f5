//! Stage 1: parameter estimation with a linear integral filter and least squares
//! (paper eqs. 4–7, section 3.1, with the corrections of `NOTES.md`).
//!
//! From one stroke's motor current `i` and encoder angle `θ`, estimate the door's inertia
//! `J`, viscous friction `α` and Coulomb friction `β` of
//!
//! ```text
//! J θ̃'' = Kt ĩ − α θ̃' − β          (eq. 4, oriented: θ̃ = sθ, ĩ = s i, s = sign(θ_end − θ_start))
//! ```
//!
//! # Method
//!
//! 1. **Orientation** (DEVELOPERS.md): `s = sign(θ_end − θ_start)`; in the oriented frame
//!    the door always moves forward and `d = +1`, so opening and closing strokes, and any
//!    sign convention of the recorder, give positive `β`. (The LIF is linear, so only the
//!    outputs are multiplied by `s`.)
//! 2. **Sampling**: uniform within `max_jitter` sample periods
//!    ([`crate::signal::lif::uniform_period`]); otherwise a typed error.
//! 3. **Window** ([`Window`]): `whole` (default) keeps the runs where the centred-difference
//!    speed over `speed_span_s` exceeds `motion_threshold` × peak speed and the angle lies
//!    `end_zone` × travel away from both ends of the travel, shrunk by half the speed span
//!    (breakaway, standstill, end stops, locks and seals, rebound left out); `paper` is
//!    0.8–2.2 s; `A..B` any interval. A row is used only if its whole LIF support
//!    (`2L + 1` samples) lies inside one run.
//! 4. **LIF** ([`crate::signal::lif`], eq. 6): `Γ2 θ̃ = b1 Γ0 ĩ − a1 Γ1 θ̃ + b2 T²`, `T = L Ts`,
//!    O(1) per sample, rows written to the caller's [`Scratch`] (`iv`, `rls`).
//! 5. **Solve** ([`Solver`]) on the column-scaled regressors `D φ` (`D = diag(1/‖φ_j‖)`),
//!    normal equations summed block by block in one pass (for `ls` fused with the LIF:
//!    the rows are never stored, [`crate::signal::lif::Lif::fold_row_sums`]):
//!    `ls` — Cholesky of the unit-diagonal 3×3 normal matrix; `rls` — covariance-form
//!    recursive least squares with forgetting `λ` ([`Rls`]; `λ = 1` reproduces `ls` to
//!    1e-7 relative, tested); `iv` — instrumental variables `x = (ZᵀΦ)⁻¹ Zᵀy` with
//!    `z = (Γ2 θ̃s, −Γ1 θ̃s, 1)` from the angle smoothed over `iv_smoothing · L` samples.
//! 6. **Parameters** (eq. 7 and NOTES' sign correction): `J = Kt/b1`, `α = a1 J`,
//!    `β = −b2 J`. `α` is the mechanical viscous term: the regression is on current, not
//!    voltage, so no `Ke²/Ra` enters.
//!
//! # Diagnostics ([`Diagnostics`])
//!
//! Rows, residual RMS (units of `Γ2 θ`, rad), `R²`, the condition number of the
//! column-scaled normal matrix, and standard errors of `J`, `α`, `β`: a block (cluster)
//! sandwich `A⁻¹ (Σ_b g_b g_bᵀ) A⁻ᵀ · G/(G−1)` over blocks of `4L` rows (`g_b` the block's
//! score `Σ z e`), because overlapping LIF windows make residuals correlated over `2L`
//! rows — the textbook `σ²(ΦᵀΦ)⁻¹` would understate the errors by about `√(2L)`; the delta
//! method carries them to `J, α, β`. On closed-loop strokes with pure noise the spread of
//! α over seeds is 0.8× the reported SE (tested). Model errors (friction ripple) are
//! bias, which no SE covers. `identifiable = condition ≤ max_condition` (default 1e4):
//! whole-stroke windows of both simulators stay below 2.1e3; constant-speed windows (the
//! paper's, at 3–4 s profiles) lie at 6e4–7e6 (rig) and 2.7e3–2e6 (indsim), where
//! `Kt i = α θ' + β` is all that is observed (windows that keep part of a ramp fall in
//! between; see `docs/estimation.md`).
//!
//! A stroke that cannot be estimated (no motion, too short, singular, `J ≤ 0`,
//! non-uniform sampling, non-finite samples) gets an [`EstimateError`] naming the reason,
//! never a NaN.
//!
//! # Defaults, from measurement
//!
//! `L = round(0.03 s / Ts)` (30 samples at 1 ms, 117 at 256 µs), `whole` window with
//! `motion_threshold = 0.1`, `end_zone = 0.01`, `ls`. The measurements (two independent
//! simulators, `bench/estimate/accuracy.sh`, tables in `docs/estimation.md`):
//!
//! Median |relative error| J / α / β (%), 200 strokes of the rig (`--spread 0.5`, 50
//! doors, friction ripple on; `bench/estimate/accuracy.sh`):
//!
//! | Ts, encoder lines | L·Ts = 0.01 s | 0.02 s | **0.03 s** | 0.05 s | 0.1 s |
//! |---|---|---|---|---|---|
//! | 256 µs, 64   | 0.31/2.4/0.37 | 0.23/2.5/0.31 | 0.19/2.7/0.35 | 0.18/2.8/0.37 | 0.17/3.9/0.52 |
//! | 256 µs, 1024 | 0.25/2.4/0.33 | 0.21/2.4/0.31 | 0.19/2.5/0.34 | 0.17/3.0/0.39 | 0.20/3.7/0.54 |
//! | 1 ms, 64     | 1.12/3.2/0.41 | 0.28/2.7/0.35 | 0.24/2.6/0.36 | 0.19/3.0/0.38 | 0.19/3.8/0.55 |
//! | 1 ms, 1024   | 0.24/2.5/0.31 | 0.22/2.5/0.33 | 0.20/2.6/0.35 | 0.17/3.0/0.40 | 0.19/3.9/0.53 |
//! | 1 ms, 64, no ripple | 1.11/1.9/0.25 | 0.13/0.6/0.09 | 0.08/0.3/0.05 | 0.05/0.2/0.03 | 0.04/0.2/0.02 |
//!
//! - Without unmodelled friction, the error falls with `L` until the window nears the
//!   length of the acceleration phases: quantization noise in `Γ2 θ` does not shrink with
//!   `L` while the signal grows as `L²`, so coarse encoders need longer windows (64 lines:
//!   ≥ 0.02 s); beyond ~0.1 s too few independent rows remain.
//! - With the simulators' friction ripple (≈1 % of β per sine, a real effect) the error is
//!   set by the ripple, flat over 0.01–0.05 s, and 0.03 s is best or within noise of it
//!   on both simulators at both sample periods.
//! - `iv` is not better than `ls` at this `L` on either simulator (the closed-loop bias of
//!   `ls` falls as `L⁻²`); at short windows with fine encoders it removes a bias, with
//!   coarse encoders its smoothed-angle instruments are too noisy (weak instruments).
//! - `end_zone = 0.01` keeps the creep phase (a second speed level, which separates `α`
//!   from `β`) while leaving out locks and seals near the closed end.

pub mod accuracy;
mod config;
mod estimator;
mod params;
mod rls;
mod window;

pub use config::{EstimateConfig, Solver, Window};
pub use estimator::{Diagnostics, Estimator, OperationEstimate, Scratch, StrokeEstimate};
pub use params::{OperationParams, StrokeParams};
pub use rls::Rls;

use crate::dataset::Direction;
use crate::signal::lif::LifError;

/// Errors of parameter estimation. A stroke that cannot be estimated gets one of these,
/// with the reason — never a NaN.
#[derive(Debug, thiserror::Error)]
pub enum EstimateError {
    /// A configuration value is out of range.
    #[error("invalid estimation setting `{field}`: {message}")]
    Config {
        /// The setting.
        field: String,
        /// Why it is invalid.
        message: String,
    },
    /// The stroke's columns are unusable (unequal lengths, non-finite values).
    #[error("{message}")]
    Input {
        /// What is wrong, naming the sample and column.
        message: String,
    },
    /// The sample times (too few samples, not uniform, not finite).
    #[error(transparent)]
    Sampling(#[from] LifError),
    /// A span of the settings (the LIF window, the speed span) covers more sample periods
    /// than the stroke has samples: the sample period is implausible (a crafted period
    /// would also overflow the sample counts).
    #[error(
        "the {what} of {span_s} s is {periods:e} sample periods of {sample_period_s:e} s, \
         more than the stroke's {samples} samples: implausible sample period"
    )]
    SpanTooLong {
        /// Which span (`LIF window`, `speed span`).
        what: &'static str,
        /// The span, s.
        span_s: f64,
        /// The stroke's sample period, s.
        sample_period_s: f64,
        /// `span_s / sample_period_s`.
        periods: f64,
        /// Samples in the stroke.
        samples: usize,
    },
    /// The door does not move.
    #[error(
        "the door does not move (net motion {net_motion} rad, peak speed {peak_speed} rad/s): \
         nothing to estimate"
    )]
    NoMotion {
        /// `θ_end − θ_start`, rad.
        net_motion: f64,
        /// Peak speed in the net direction, rad/s.
        peak_speed: f64,
    },
    /// The window holds too few samples for the LIF and the regression.
    #[error(
        "window `{window}` is too short: its longest usable run has {samples} samples, \
         {needed} are needed (2·L + min_rows, L = {lif_window}); use a shorter LIF window \
         or a longer estimation window"
    )]
    TooShort {
        /// The window setting.
        window: config::Window,
        /// Samples in the longest run of the window.
        samples: usize,
        /// Samples needed.
        needed: usize,
        /// The LIF window `L`.
        lif_window: usize,
    },
    /// The regression has no unique solution.
    #[error("the regression is singular: {reason}")]
    Singular {
        /// Why.
        reason: String,
    },
    /// The fit gives a non-positive `b1 = Kt/J` (no finite positive inertia).
    #[error(
        "the fit is not physical: b1 = Kt/J = {b1:.4e} ≤ 0 (condition number {condition:.3e}); \
         the window does not excite the inertia"
    )]
    NotPhysical {
        /// The fitted `b1`.
        b1: f64,
        /// Condition number of the scaled normal matrix.
        condition: f64,
    },
    /// An error in one stroke of an operation.
    #[error("{direction} stroke: {source}")]
    InStroke {
        /// Which stroke.
        direction: Direction,
        /// The error.
        source: Box<EstimateError>,
    },
}
