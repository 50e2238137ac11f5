//! What estimation produces: the mechanical parameters of a stroke and of an operation.

use serde::{Deserialize, Serialize};

/// Estimated mechanical parameters of one stroke.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StrokeParams {
    /// Inertia, kg m² (per unit torque constant if Kt is unknown).
    #[serde(rename = "J")]
    pub j: f64,
    /// Viscous friction, N m s/rad.
    pub alpha: f64,
    /// Coulomb friction, N m.
    pub beta: f64,
}

/// The six parameters of an operation, closing and opening (the paper's Table 2 order
/// is `J_c, α_c, β_c, J_o, α_o, β_o`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OperationParams {
    /// Closing stroke.
    pub close: StrokeParams,
    /// Opening stroke.
    pub open: StrokeParams,
}

impl OperationParams {
    /// Names of the six variables in Table 2 order.
    pub const NAMES: [&'static str; 6] = ["J_c", "alpha_c", "beta_c", "J_o", "alpha_o", "beta_o"];

    /// The six values in Table 2 order.
    pub fn to_array(&self) -> [f64; 6] {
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
