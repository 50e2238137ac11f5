//! The diagnosis pipeline: estimation → PCA detection → rough-set identification.

/// Errors of the diagnosis pipeline.
#[derive(Debug, thiserror::Error)]
pub enum DiagnoseError {
    /// A configuration value is out of range.
    #[error("invalid diagnosis setting `{field}`: {message}")]
    Config {
        /// The setting.
        field: String,
        /// Why it is invalid.
        message: String,
    },
}
