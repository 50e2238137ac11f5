//! The door design referred to the recorded (spindle) shaft.

use super::config::{DoorDesign, MotorConfig};
use crate::dataset::Direction;
use serde::{Deserialize, Serialize};

/// The model parameters of one direction: `Ke i = J θ'' + α θ' + β d` (paper eq. 4,
/// corrected as in NOTES.md), referred to the spindle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MechParams {
    /// Inertia `J`, kg m².
    pub j: f64,
    /// Viscous friction `α`, N m s/rad.
    pub alpha: f64,
    /// Coulomb friction `β`, N m.
    pub beta: f64,
}

/// The design referred to the spindle (whose angle the encoder records).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Referred {
    /// Torque constant at the spindle, gear efficiency included, `N η_g k_m`, N m/A: the
    /// `Ke` of `truth.csv` and the `torque_constant` of `dataset.toml`.
    pub ke: f64,
    /// Back-EMF constant at the spindle, `N k_m`, V s/rad (no efficiency in it).
    pub ke_emf: f64,
    /// Leaf travel per spindle radian, `r = h / 2π`, m/rad.
    pub lead_per_rad: f64,
    /// Moving mass `M` (leaves and carriages), kg.
    pub moving_mass_kg: f64,
    /// Opening-stroke parameters.
    pub open: MechParams,
    /// Closing-stroke parameters.
    pub close: MechParams,
}

impl Referred {
    /// The parameters of one direction.
    pub fn get(&self, d: Direction) -> MechParams {
        match d {
            Direction::Open => self.open,
            Direction::Close => self.close,
        }
    }

    /// The six healthy values in Table 2 order `J_c, α_c, β_c, J_o, α_o, β_o`.
    pub fn to_table2(&self) -> [f64; 6] {
        [
            self.close.j,
            self.close.alpha,
            self.close.beta,
            self.open.j,
            self.open.alpha,
            self.open.beta,
        ]
    }
}

impl DoorDesign {
    /// Refers the design to the spindle (see [`DoorDesign`] for the equations).
    pub fn referred(&self, motor: &MotorConfig) -> Referred {
        let n = self.gear_ratio;
        let eg = self.gear_efficiency;
        let r = self.lead_m / std::f64::consts::TAU;
        let mass = f64::from(self.leaves) * (self.leaf_mass_kg + self.carriage_mass_kg);
        let j0 = n * n * eg * self.rotor_inertia_kgm2 + self.spindle_inertia_kgm2;
        let a0 = n * n * eg * self.motor_viscous_nms + self.bearing_viscous_nms;
        let b0 = n * eg * self.motor_coulomb_nm + self.bearing_coulomb_nm;
        let dir = |eta: f64, c: f64, f: f64| MechParams {
            j: j0 + mass * r * r / eta,
            alpha: a0 + c * r * r / eta,
            beta: b0 + f * r / eta,
        };
        Referred {
            ke: n * eg * motor.torque_constant_nm_per_a,
            ke_emf: n * motor.torque_constant_nm_per_a,
            lead_per_rad: r,
            moving_mass_kg: mass,
            open: dir(
                self.screw_efficiency_open,
                self.leaf_viscous_open_nspm,
                self.leaf_coulomb_open_n,
            ),
            close: dir(
                self.screw_efficiency_close,
                self.leaf_viscous_close_nspm,
                self.leaf_coulomb_close_n,
            ),
        }
    }
}
