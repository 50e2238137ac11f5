//! The test rig: a physical simulator of an electric metro passenger door.
//!
//! (Being built: DC motor, lead screw, EDCU closed-loop speed control, sensors, faults.)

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
}
