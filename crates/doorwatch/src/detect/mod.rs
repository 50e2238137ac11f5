//! Stage 2: PCA fault detection (SPE, T², combined index, contributions).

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
}
