//! Stage 1: parameter estimation with a linear integral filter and least squares.

/// Errors of parameter estimation.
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
}
