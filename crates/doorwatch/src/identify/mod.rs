//! Stage 3: fault identification with power-change-rate features and rough sets.

/// Errors of fault identification.
#[derive(Debug, thiserror::Error)]
pub enum IdentifyError {
    /// A configuration value is out of range.
    #[error("invalid identification setting `{field}`: {message}")]
    Config {
        /// The setting.
        field: String,
        /// Why it is invalid.
        message: String,
    },
}
