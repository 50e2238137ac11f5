//! The simulator's configuration: door design, motor, EDCU, sensors, variation, faults.
//!
//! Every struct has documented defaults (the built-in rig, see `docs/simulator.md`),
//! reads from TOML with every key optional (`#[serde(default)]`, unknown keys rejected),
//! and is validated once by [`SimConfig::check`]. [`SimConfig::to_documented_toml`]
//! (in `documented.rs`) prints the whole configuration as commented TOML (`doorwatch
//! simulate --print-config`, `docs/door.toml`).

use super::SimError;
use super::fleet_config::FleetConfig;
use serde::{Deserialize, Serialize};

/// The whole simulator configuration.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Mechanical design of the door and its drive.
    pub door: DoorDesign,
    /// The DC motor and its supply.
    pub motor: MotorConfig,
    /// The electronic door control unit (speed profile and control loops).
    pub edcu: EdcuConfig,
    /// Sensors and recording.
    pub sensors: SensorConfig,
    /// Variation of healthy operations.
    pub variation: VariationConfig,
    /// Fault models.
    pub faults: FaultsConfig,
    /// Numerical integration.
    pub solver: SolverConfig,
    /// Doors in a fleet (`doorwatch simulate --fleet`; unused otherwise).
    pub fleet: FleetConfig,
}

/// Mechanical design of a bi-parting door driven by one motor through a gearbox and a
/// lead screw with left- and right-hand threads (one nut per leaf).
///
/// The parameters of the model `J θ'' = Ke i − α θ' − β d` (paper eq. 4 as corrected in
/// NOTES.md) referred to the recorded (spindle) shaft follow from it, per direction `d`:
///
/// - `Ke = N η_g k_m` (torque constant at the spindle, gear efficiency included),
/// - `J = N² η_g J_rotor + J_spindle + M r²/η_d`,
/// - `α = N² η_g α_motor + α_bearing + c_d r²/η_d`,
/// - `β = N η_g β_motor + β_bearing + F_d r/η_d`,
///
/// with `N` the gear ratio, `r = h/2π` the lead per radian, `M` the moving mass (all
/// leaves and carriages), `η_d` the screw efficiency, `c_d` and `F_d` the viscous and
/// Coulomb resistance of the leaves (guides, seals, brushes) in direction `d`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DoorDesign {
    /// Travel of each leaf from closed to open, m.
    pub stroke_m: f64,
    /// Number of leaves (2 for a bi-parting door).
    pub leaves: u32,
    /// Mass of one leaf, kg.
    pub leaf_mass_kg: f64,
    /// Mass of one leaf's carriage (hanger, rollers, nut), kg.
    pub carriage_mass_kg: f64,
    /// Lead of the screw (leaf travel per spindle revolution), m.
    pub lead_m: f64,
    /// Gear ratio motor : spindle.
    pub gear_ratio: f64,
    /// Gearbox efficiency.
    pub gear_efficiency: f64,
    /// Screw–nut efficiency while opening (load on one thread flank).
    pub screw_efficiency_open: f64,
    /// Screw–nut efficiency while closing (load on the other flank).
    pub screw_efficiency_close: f64,
    /// Motor rotor inertia (with the gearbox input stage), kg m², at the motor shaft.
    pub rotor_inertia_kgm2: f64,
    /// Spindle inertia (20 mm × 1.5 m steel spindle and coupling), kg m².
    pub spindle_inertia_kgm2: f64,
    /// Motor viscous friction at the motor shaft, N m s/rad.
    pub motor_viscous_nms: f64,
    /// Motor Coulomb (brush and bearing) friction at the motor shaft, N m.
    pub motor_coulomb_nm: f64,
    /// Spindle bearing viscous friction, N m s/rad.
    pub bearing_viscous_nms: f64,
    /// Spindle bearing and seal Coulomb friction, N m.
    pub bearing_coulomb_nm: f64,
    /// Viscous resistance of the moving leaves while opening, N s/m.
    pub leaf_viscous_open_nspm: f64,
    /// Viscous resistance of the moving leaves while closing, N s/m.
    pub leaf_viscous_close_nspm: f64,
    /// Coulomb resistance of the moving leaves while opening, N.
    pub leaf_coulomb_open_n: f64,
    /// Coulomb resistance of the moving leaves while closing, N.
    pub leaf_coulomb_close_n: f64,
    /// Static (breakaway) friction over Coulomb friction, ≥ 1.
    pub stiction_ratio: f64,
    /// Diameter of the carriage rollers, m (a flat spot repeats every π·D of travel).
    pub roller_diameter_m: f64,
    /// Stiffness of the end-stop buffers, N/m.
    pub end_stop_stiffness_npm: f64,
    /// Damping of the end-stop buffers, N s/m.
    pub end_stop_damping_nspm: f64,
}

impl Default for DoorDesign {
    fn default() -> Self {
        Self {
            stroke_m: 0.675,
            leaves: 2,
            leaf_mass_kg: 40.0,
            carriage_mass_kg: 3.0,
            lead_m: 0.046,
            gear_ratio: 4.0,
            gear_efficiency: 0.92,
            screw_efficiency_open: 0.675,
            screw_efficiency_close: 0.85,
            rotor_inertia_kgm2: 5.5e-5,
            spindle_inertia_kgm2: 2.05e-4,
            motor_viscous_nms: 2.0e-6,
            motor_coulomb_nm: 0.01,
            bearing_viscous_nms: 1.0e-4,
            bearing_coulomb_nm: 0.05,
            leaf_viscous_open_nspm: 46.0,
            leaf_viscous_close_nspm: 87.0,
            leaf_coulomb_open_n: 110.0,
            leaf_coulomb_close_n: 138.0,
            stiction_ratio: 1.2,
            roller_diameter_m: 0.04,
            end_stop_stiffness_npm: 1.0e6,
            end_stop_damping_nspm: 2000.0,
        }
    }
}

/// The permanent-magnet DC motor and its H-bridge supply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MotorConfig {
    /// Armature resistance `Ra`, Ω.
    pub resistance_ohm: f64,
    /// Armature inductance `La`, H.
    pub inductance_h: f64,
    /// Torque constant at the motor shaft, N m/A (equal to the back-EMF constant in V s/rad).
    pub torque_constant_nm_per_a: f64,
    /// Supply voltage of the H-bridge, V.
    pub supply_v: f64,
    /// Largest PWM duty cycle; the armature voltage saturates at ±`max_duty`·`supply_v`.
    pub max_duty: f64,
    /// Current limit of the EDCU's current loop, A.
    pub current_limit_a: f64,
}

impl Default for MotorConfig {
    fn default() -> Self {
        Self {
            resistance_ohm: 0.5,
            inductance_h: 1.0e-3,
            torque_constant_nm_per_a: 0.055,
            supply_v: 24.0,
            max_duty: 0.95,
            current_limit_a: 16.0,
        }
    }
}

/// The EDCU: speed profile and cascaded position / speed / current control.
///
/// Each stroke is recorded from `t = 0`. The motion command comes at `t = pre_roll_s`.
/// `profile_s` (the open/close time setting) is the duration of the reference motion
/// from the command until the reference reaches the end stop: a jerk-limited trapezoid
/// (raised-cosine speed ramps) that covers `stroke − creep_distance_m` and ends at the
/// creep speed, then the creep at `creep_speed_mps` over `creep_distance_m`. The
/// reference then continues `overtravel_m` into the stop; when the encoder speed has
/// stayed below a quarter of the creep speed for `stall_time_s` within `end_window_m`
/// of the end stop, the EDCU switches the bridge off and `standstill_s` more is
/// recorded. A stall elsewhere keeps the bridge on until `timeout_s` after the profile.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EdcuConfig {
    /// Accepted open/close time settings `[min, max]`, s.
    pub profile_range_s: [f64; 2],
    /// Fraction of the trapezoid's time spent accelerating.
    pub accel_fraction: f64,
    /// Fraction of the trapezoid's time spent decelerating to the creep speed.
    pub decel_fraction: f64,
    /// Leaf travel at creep speed before the end stop, m.
    pub creep_distance_m: f64,
    /// Creep speed of the leaves, m/s.
    pub creep_speed_mps: f64,
    /// How far the reference runs into the end stop, m.
    pub overtravel_m: f64,
    /// Time at stall before the bridge is switched off, s.
    pub stall_time_s: f64,
    /// A stall counts as the end of the stroke only within this distance of the end
    /// stop, m; a stall elsewhere (an obstruction) runs into the timeout.
    pub end_window_m: f64,
    /// Recorded standstill before the motion command, s.
    pub pre_roll_s: f64,
    /// Recorded standstill after the bridge is switched off, s.
    pub standstill_s: f64,
    /// The bridge is switched off at the latest this long after the end of the profile, s.
    pub timeout_s: f64,
    /// Control period of the EDCU (all loops), s.
    pub control_period_s: f64,
    /// Window of the encoder speed measurement (count difference), s.
    pub speed_window_s: f64,
    /// Position loop gain, 1/s (speed correction per unit position error).
    pub position_gain_per_s: f64,
    /// Speed loop crossover, rad/s (PI gains follow from the nominal door).
    pub speed_bandwidth_rad_s: f64,
    /// Current loop crossover, rad/s (PI gains follow from `Ra`, `La`).
    pub current_bandwidth_rad_s: f64,
    /// Torque feed-forward from the nominal door parameters (`true`) or none.
    pub feedforward: bool,
}

impl Default for EdcuConfig {
    fn default() -> Self {
        Self {
            profile_range_s: [2.5, 4.0],
            accel_fraction: 0.25,
            decel_fraction: 0.25,
            creep_distance_m: 0.015,
            creep_speed_mps: 0.04,
            overtravel_m: 0.002,
            stall_time_s: 0.03,
            end_window_m: 0.01,
            pre_roll_s: 0.05,
            standstill_s: 0.1,
            timeout_s: 2.0,
            control_period_s: 2.0e-4,
            speed_window_s: 0.008,
            position_gain_per_s: 8.0,
            speed_bandwidth_rad_s: 20.0,
            current_bandwidth_rad_s: 1500.0,
            feedforward: true,
        }
    }
}

/// Sensors and recording.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensorConfig {
    /// Sample period of the recorded signals, s (the paper: 256 µs).
    pub sample_period_s: f64,
    /// Encoder lines per spindle revolution (quadrature: 4 counts per line).
    pub encoder_lines: u32,
    /// Standard deviation of the current sensor noise, A.
    pub current_noise_a: f64,
    /// Current ADC step, A (0: no quantization).
    pub current_lsb_a: f64,
    /// Standard deviation of the voltage measurement noise, V.
    pub voltage_noise_v: f64,
    /// Voltage ADC step, V (0: no quantization).
    pub voltage_lsb_v: f64,
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            sample_period_s: 1.0e-3,
            encoder_lines: 1024,
            current_noise_a: 0.02,
            // 12 bit over ±20 A.
            current_lsb_a: 40.0 / 4096.0,
            voltage_noise_v: 0.05,
            // 12 bit over ±50 V.
            voltage_lsb_v: 100.0 / 4096.0,
        }
    }
}

impl SensorConfig {
    /// Encoder counts per spindle revolution (`4 × lines`).
    pub fn counts_per_rev(&self) -> u64 {
        4 * u64::from(self.encoder_lines)
    }
}

/// Variation of healthy operations and of doors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VariationConfig {
    /// Relative standard deviation of J from one operation to the next (normal, cut at 3σ).
    pub j_sigma: f64,
    /// Relative standard deviation of α from one operation to the next.
    pub alpha_sigma: f64,
    /// Relative standard deviation of β from one operation to the next.
    pub beta_sigma: f64,
    /// If > 0, each operation's healthy J, α, β are drawn independently and uniformly in
    /// `[1 − spread, 1 + spread] ×` nominal instead (the sigmas are then unused).
    pub spread: f64,
    /// Relative standard deviation of J, α, β from one door to another (fixed per door id).
    pub door_sigma: f64,
    /// Amplitude of the healthy friction ripple along the stroke, per sine, as a fraction of β.
    pub ripple_fraction: f64,
    /// Wavelengths of the healthy friction ripple along the leaf travel, m.
    pub ripple_wavelengths_m: Vec<f64>,
}

impl Default for VariationConfig {
    fn default() -> Self {
        Self {
            j_sigma: 0.01,
            alpha_sigma: 0.03,
            beta_sigma: 0.02,
            spread: 0.0,
            door_sigma: 0.0,
            ripple_fraction: 0.01,
            ripple_wavelengths_m: vec![0.085, 0.033],
        }
    }
}

/// The paper's Table 4: healthy parameters, Table 2 order `J_c, α_c, β_c, J_o, α_o, β_o`.
pub const TABLE4_NORMAL: [f64; 6] = [0.00643, 0.0056, 1.272, 0.00785, 0.0038, 1.28];
/// The paper's Table 4: roller failure, Table 2 order.
pub const TABLE4_ROLLER: [f64; 6] = [0.00741, 0.0080, 1.681, 0.00771, 0.0067, 1.63];
/// The paper's Table 4: drive-nut fault, Table 2 order.
pub const TABLE4_NUT: [f64; 6] = [0.00844, 0.0041, 1.370, 0.00443, 0.0039, 1.31];

fn table4_ratios(fault: &[f64; 6]) -> [f64; 6] {
    let mut r = [0.0; 6];
    for k in 0..6 {
        r[k] = fault[k] / TABLE4_NORMAL[k];
    }
    r
}

/// All fault models. A fault of severity `s ∈ [0, 1]` scales each parameter `p` of the
/// model as `p = p_healthy · (1 + s (r − 1))` with `r` the fault's ratio for that
/// parameter and direction (Table 2 order `J_c, α_c, β_c, J_o, α_o, β_o`), and adds its
/// physical signature with amplitude proportional to `s`. Signatures that are not part
/// of the model (bumps, ripple) have zero mean over their period, so that `truth.csv`
/// holds the best constant parameters.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FaultsConfig {
    /// A worn roller with a flat spot.
    pub roller: RollerFault,
    /// A worn drive nut.
    pub nut: NutFault,
    /// Loss of lubrication (friction up in both directions).
    pub lubrication: LubricationFault,
    /// A local obstruction on the guide (a resisting force at one position).
    pub obstruction: ObstructionFault,
    /// Motor wear (loss of torque constant, e.g. partial demagnetisation).
    pub motor: MotorFault,
}

/// A worn roller: Table 4 shifts and a flat spot that bumps once per roller revolution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RollerFault {
    /// Ratios fault/normal at severity 1, Table 2 order (default: the paper's Table 4).
    pub ratios: [f64; 6],
    /// Peak of the flat-spot bump at severity 1, N m at the spindle.
    pub bump_torque_nm: f64,
    /// Width of a bump as a fraction of the roller circumference.
    pub bump_width: f64,
}

impl Default for RollerFault {
    fn default() -> Self {
        Self {
            ratios: table4_ratios(&TABLE4_ROLLER),
            bump_torque_nm: 0.3,
            bump_width: 0.15,
        }
    }
}

/// A worn drive nut: Table 4 shifts and a once-per-spindle-revolution torque ripple.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NutFault {
    /// Ratios fault/normal at severity 1, Table 2 order (default: the paper's Table 4).
    pub ratios: [f64; 6],
    /// Amplitude of the once-per-revolution friction ripple at severity 1, N m.
    pub ripple_torque_nm: f64,
}

impl Default for NutFault {
    fn default() -> Self {
        Self {
            ratios: table4_ratios(&TABLE4_NUT),
            ripple_torque_nm: 0.1,
        }
    }
}

/// Loss of lubrication: viscous and Coulomb friction up in both directions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LubricationFault {
    /// Ratios fault/normal at severity 1, Table 2 order.
    pub ratios: [f64; 6],
}

impl Default for LubricationFault {
    fn default() -> Self {
        Self {
            ratios: [1.0, 1.6, 1.25, 1.0, 1.6, 1.25],
        }
    }
}

/// A local obstruction: a resisting force (opposing the motion) over a short length of
/// the guide. It is not part of the model, so `truth.csv` keeps the healthy parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObstructionFault {
    /// Ratios fault/normal at severity 1, Table 2 order (default: none).
    pub ratios: [f64; 6],
    /// Peak resisting force at severity 1, N (raised-cosine shape).
    pub force_n: f64,
    /// Length of the obstructed part of the guide, m.
    pub width_m: f64,
    /// Range of the obstruction's centre along the leaf travel (drawn per operation), m.
    pub position_range_m: [f64; 2],
}

impl Default for ObstructionFault {
    fn default() -> Self {
        Self {
            ratios: [1.0; 6],
            force_n: 60.0,
            width_m: 0.06,
            position_range_m: [0.15, 0.5],
        }
    }
}

/// Motor wear: the torque (and back-EMF) constant drops. `truth.csv` gives the reduced
/// `Ke`; `dataset.toml` keeps the nominal one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MotorFault {
    /// Ratios fault/normal at severity 1, Table 2 order (default: none).
    pub ratios: [f64; 6],
    /// Relative loss of the torque constant at severity 1.
    pub torque_loss: f64,
}

impl Default for MotorFault {
    fn default() -> Self {
        Self {
            ratios: [1.0; 6],
            torque_loss: 0.15,
        }
    }
}

/// Numerical integration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SolverConfig {
    /// Largest internal step (RK4), s. The step is the control period divided by the
    /// smallest integer that brings it to at most this value; recorded samples are
    /// interpolated (cubic Hermite) between steps.
    pub max_step_s: f64,
}

impl Default for SolverConfig {
    fn default() -> Self {
        Self { max_step_s: 1.0e-4 }
    }
}

pub(super) fn bad(field: &str, message: impl Into<String>) -> SimError {
    SimError::Config {
        field: field.to_string(),
        message: message.into(),
    }
}

/// `v` must be finite and in `[lo, hi]`.
pub(super) fn range(field: &str, v: f64, lo: f64, hi: f64) -> Result<(), SimError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(bad(field, format!("{v} is outside [{lo}, {hi}]")))
    }
}

/// `v` must be finite and > 0 (and ≤ `hi`).
pub(super) fn positive(field: &str, v: f64, hi: f64) -> Result<(), SimError> {
    if v.is_finite() && v > 0.0 && v <= hi {
        Ok(())
    } else {
        Err(bad(field, format!("{v} must be > 0 and ≤ {hi}")))
    }
}

fn ratios(field: &str, r: &[f64; 6]) -> Result<(), SimError> {
    for (k, v) in r.iter().enumerate() {
        if !(v.is_finite() && *v > 0.0 && *v <= 10.0) {
            return Err(bad(
                field,
                format!("entry {} ({v}) must be a ratio in (0, 10]", k + 1),
            ));
        }
    }
    Ok(())
}

impl SimConfig {
    /// Reads a configuration from TOML text (every key optional; unknown keys rejected).
    pub fn from_toml(text: &str) -> Result<Self, SimError> {
        let cfg: SimConfig = toml::from_str(text).map_err(|e| SimError::Toml {
            message: e.to_string(),
        })?;
        Ok(cfg)
    }

    /// Checks every setting; the first bad one is named in the error.
    pub fn check(&self) -> Result<(), SimError> {
        let d = &self.door;
        positive("door.stroke_m", d.stroke_m, 5.0)?;
        if d.leaves == 0 || d.leaves > 4 {
            return Err(bad("door.leaves", format!("{} must be 1 to 4", d.leaves)));
        }
        positive("door.leaf_mass_kg", d.leaf_mass_kg, 1000.0)?;
        range("door.carriage_mass_kg", d.carriage_mass_kg, 0.0, 1000.0)?;
        positive("door.lead_m", d.lead_m, 1.0)?;
        positive("door.gear_ratio", d.gear_ratio, 1000.0)?;
        positive("door.gear_efficiency", d.gear_efficiency, 1.0)?;
        positive("door.screw_efficiency_open", d.screw_efficiency_open, 1.0)?;
        positive("door.screw_efficiency_close", d.screw_efficiency_close, 1.0)?;
        range("door.rotor_inertia_kgm2", d.rotor_inertia_kgm2, 0.0, 1.0)?;
        range(
            "door.spindle_inertia_kgm2",
            d.spindle_inertia_kgm2,
            0.0,
            1.0,
        )?;
        range("door.motor_viscous_nms", d.motor_viscous_nms, 0.0, 10.0)?;
        range("door.motor_coulomb_nm", d.motor_coulomb_nm, 0.0, 100.0)?;
        range("door.bearing_viscous_nms", d.bearing_viscous_nms, 0.0, 10.0)?;
        range("door.bearing_coulomb_nm", d.bearing_coulomb_nm, 0.0, 100.0)?;
        range(
            "door.leaf_viscous_open_nspm",
            d.leaf_viscous_open_nspm,
            0.0,
            1e5,
        )?;
        range(
            "door.leaf_viscous_close_nspm",
            d.leaf_viscous_close_nspm,
            0.0,
            1e5,
        )?;
        range("door.leaf_coulomb_open_n", d.leaf_coulomb_open_n, 0.0, 1e5)?;
        range(
            "door.leaf_coulomb_close_n",
            d.leaf_coulomb_close_n,
            0.0,
            1e5,
        )?;
        range("door.stiction_ratio", d.stiction_ratio, 1.0, 5.0)?;
        positive("door.roller_diameter_m", d.roller_diameter_m, 1.0)?;
        positive("door.end_stop_stiffness_npm", d.end_stop_stiffness_npm, 1e9)?;
        range(
            "door.end_stop_damping_nspm",
            d.end_stop_damping_nspm,
            0.0,
            1e7,
        )?;

        let m = &self.motor;
        positive("motor.resistance_ohm", m.resistance_ohm, 1e3)?;
        positive("motor.inductance_h", m.inductance_h, 10.0)?;
        positive(
            "motor.torque_constant_nm_per_a",
            m.torque_constant_nm_per_a,
            100.0,
        )?;
        positive("motor.supply_v", m.supply_v, 1e4)?;
        positive("motor.max_duty", m.max_duty, 1.0)?;
        positive("motor.current_limit_a", m.current_limit_a, 1e4)?;

        let e = &self.edcu;
        let [lo, hi] = e.profile_range_s;
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi && hi <= 600.0) {
            return Err(bad(
                "edcu.profile_range_s",
                format!("[{lo}, {hi}] must satisfy 0 < min ≤ max ≤ 600"),
            ));
        }
        positive("edcu.accel_fraction", e.accel_fraction, 1.0)?;
        positive("edcu.decel_fraction", e.decel_fraction, 1.0)?;
        if e.accel_fraction + e.decel_fraction > 1.0 {
            return Err(bad(
                "edcu.accel_fraction",
                format!(
                    "accel_fraction + decel_fraction = {} exceeds 1",
                    e.accel_fraction + e.decel_fraction
                ),
            ));
        }
        positive(
            "edcu.creep_distance_m",
            e.creep_distance_m,
            d.stroke_m * 0.5,
        )?;
        positive("edcu.creep_speed_mps", e.creep_speed_mps, 10.0)?;
        range("edcu.overtravel_m", e.overtravel_m, 0.0, 0.05)?;
        positive("edcu.stall_time_s", e.stall_time_s, 10.0)?;
        positive("edcu.end_window_m", e.end_window_m, d.stroke_m)?;
        range("edcu.pre_roll_s", e.pre_roll_s, 0.0, 10.0)?;
        range("edcu.standstill_s", e.standstill_s, 0.0, 10.0)?;
        positive("edcu.timeout_s", e.timeout_s, 600.0)?;
        positive("edcu.control_period_s", e.control_period_s, 0.01)?;
        positive("edcu.speed_window_s", e.speed_window_s, 1.0)?;
        if e.speed_window_s < e.control_period_s {
            return Err(bad(
                "edcu.speed_window_s",
                "must be at least one control period",
            ));
        }
        range("edcu.position_gain_per_s", e.position_gain_per_s, 0.0, 1e3)?;
        positive("edcu.speed_bandwidth_rad_s", e.speed_bandwidth_rad_s, 1e3)?;
        positive(
            "edcu.current_bandwidth_rad_s",
            e.current_bandwidth_rad_s,
            1e5,
        )?;

        let s = &self.sensors;
        range("sensors.sample_period_s", s.sample_period_s, 1e-5, 0.1)?;
        if s.encoder_lines == 0 || s.encoder_lines > 1_000_000 {
            return Err(bad(
                "sensors.encoder_lines",
                format!("{} must be 1 to 1000000", s.encoder_lines),
            ));
        }
        range("sensors.current_noise_a", s.current_noise_a, 0.0, 100.0)?;
        range("sensors.current_lsb_a", s.current_lsb_a, 0.0, 10.0)?;
        range("sensors.voltage_noise_v", s.voltage_noise_v, 0.0, 100.0)?;
        range("sensors.voltage_lsb_v", s.voltage_lsb_v, 0.0, 10.0)?;

        let v = &self.variation;
        range("variation.j_sigma", v.j_sigma, 0.0, 0.3)?;
        range("variation.alpha_sigma", v.alpha_sigma, 0.0, 0.3)?;
        range("variation.beta_sigma", v.beta_sigma, 0.0, 0.3)?;
        range("variation.spread", v.spread, 0.0, 0.9)?;
        range("variation.door_sigma", v.door_sigma, 0.0, 0.3)?;
        range("variation.ripple_fraction", v.ripple_fraction, 0.0, 0.5)?;
        if v.ripple_wavelengths_m.len() > 16 {
            return Err(bad(
                "variation.ripple_wavelengths_m",
                "at most 16 wavelengths",
            ));
        }
        for w in &v.ripple_wavelengths_m {
            positive("variation.ripple_wavelengths_m", *w, 100.0)?;
        }

        let f = &self.faults;
        ratios("faults.roller.ratios", &f.roller.ratios)?;
        range(
            "faults.roller.bump_torque_nm",
            f.roller.bump_torque_nm,
            0.0,
            100.0,
        )?;
        positive("faults.roller.bump_width", f.roller.bump_width, 1.0)?;
        ratios("faults.nut.ratios", &f.nut.ratios)?;
        range(
            "faults.nut.ripple_torque_nm",
            f.nut.ripple_torque_nm,
            0.0,
            100.0,
        )?;
        ratios("faults.lubrication.ratios", &f.lubrication.ratios)?;
        ratios("faults.obstruction.ratios", &f.obstruction.ratios)?;
        range(
            "faults.obstruction.force_n",
            f.obstruction.force_n,
            0.0,
            1e5,
        )?;
        positive(
            "faults.obstruction.width_m",
            f.obstruction.width_m,
            d.stroke_m,
        )?;
        let [plo, phi] = f.obstruction.position_range_m;
        if !(plo.is_finite() && phi.is_finite() && 0.0 <= plo && plo <= phi && phi <= d.stroke_m) {
            return Err(bad(
                "faults.obstruction.position_range_m",
                format!(
                    "[{plo}, {phi}] must lie within the stroke [0, {}]",
                    d.stroke_m
                ),
            ));
        }
        ratios("faults.motor.ratios", &f.motor.ratios)?;
        range("faults.motor.torque_loss", f.motor.torque_loss, 0.0, 0.9)?;

        range("solver.max_step_s", self.solver.max_step_s, 1e-6, 1e-3)?;
        self.fleet.check(e.profile_range_s)
    }
}
