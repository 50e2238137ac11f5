//! The test rig: a physical simulator of an electric metro passenger door.
//!
//! doorwatch has no real rig, so this simulator *is* the rig. It simulates a bi-parting
//! door (two ~40 kg leaves, 0.675 m stroke each) driven by a permanent-magnet DC motor
//! through a 4:1 gearbox and a 46 mm-lead screw, with the encoder on the spindle:
//!
//! - **Motor** (paper eq. 3): `La di/dt = v − Ra i − Ke_emf ω`.
//! - **Mechanics** referred to the spindle (paper eq. 4, corrected as in NOTES.md):
//!   `J ω' = Ke i − α ω − β sgn(ω) − τ_extra(θ)`, with a stick/slip switch for the
//!   Coulomb friction (static friction `stiction_ratio·β`, no chattering), end-stop
//!   buffers and position-dependent friction (healthy ripple, fault signatures).
//!   The design's `J, α, β` ([`DoorDesign::referred`]) are those of the paper's Table 4.
//! - **EDCU**: position P → speed PI (encoder speed) → current PI with torque
//!   feed-forward, following a jerk-limited trapezoid whose duration (with the final
//!   creep) is the open/close setting `profile_s`; stall at the end stop switches the
//!   bridge off. Voltage saturation at `max_duty·supply`, a current limit.
//! - **Sensors**: current noise and ADC step, encoder quantization (lines × 4 per
//!   revolution), voltage noise and ADC step, any sample period.
//! - **Integration**: fixed-step RK4 well below the sample period (default ≤ 100 µs),
//!   samples interpolated by cubic Hermite, so the recorded signals satisfy
//!   `Ke·i = J θ'' + α θ' + β d` (with `truth.csv`'s values) up to the deliberately
//!   unmodelled effects: friction ripple and fault signatures, stiction, the end stops.
//! - **Variation and faults**: per-operation variation of `J, α, β` (a few percent, or
//!   uniform `±spread`), faults with severity `s ∈ [0, 1]` scaling each parameter as
//!   `p_healthy·(1 + s (r − 1))` with Table 4's ratios `r`, plus their signatures.
//!
//! Use: [`Simulator::new`]`(config)?.`[`simulate_operation`](Simulator::simulate_operation)
//! for one operation, [`PlanOptions::build`] and [`write_dataset`] for a dataset,
//! [`FleetPlan::build`] and [`write_fleet_dataset`] for a fleet history (doors with their
//! own factors, ambient temperature, growing faults, maintenance events). The same seed
//! gives the same bytes, serial or parallel. See `docs/simulator.md`.

mod ambient;
mod config;
mod design;
mod documented;
mod fault;
mod fleet;
mod fleet_config;
mod plan;
mod profile;
mod simulator;
mod stroke;

pub use ambient::{Ambient, friction_factors};
pub use config::{
    DoorDesign, EdcuConfig, FaultsConfig, LubricationFault, MotorConfig, MotorFault, NutFault,
    ObstructionFault, RollerFault, SensorConfig, SimConfig, SolverConfig, TABLE4_NORMAL,
    TABLE4_NUT, TABLE4_ROLLER, VariationConfig,
};
pub use design::{MechParams, Referred};
pub use fault::{Class, Fault, FaultKind};
pub use fleet::{
    DoorFault, FleetDoor, FleetEvent, FleetEventKind, FleetOperation, FleetPlan, fleet_door_ids,
    write_fleet_dataset,
};
pub use fleet_config::{AmbientConfig, FleetConfig};
pub use plan::{
    DatasetSummary, PlanOptions, door_ids, parse_duration, parse_mix, parse_severity, write_dataset,
};
pub use profile::Profile;
pub use simulator::{OperationSpec, Simulator, mix64, operation_seed};
pub use stroke::StrokeDetail;

/// Errors of the simulator.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A configuration value is out of range.
    #[error("invalid simulator setting `{field}`: {message}")]
    Config {
        /// The setting.
        field: String,
        /// Why it is invalid.
        message: String,
    },
    /// A configuration file that is not valid TOML or has unknown keys.
    #[error("simulator configuration: {message}")]
    Toml {
        /// The parser's message (with line and column).
        message: String,
    },
    /// An operation spec or plan that cannot be simulated.
    #[error("{message}")]
    Spec {
        /// What is wrong.
        message: String,
    },
    /// Writing the dataset failed.
    #[error(transparent)]
    Dataset(#[from] crate::dataset::DatasetError),
}

#[cfg(test)]
mod fleet_tests;
#[cfg(test)]
mod tests;
