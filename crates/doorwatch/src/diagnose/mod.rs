//! The diagnosis pipeline: estimation → PCA detection → rough-set identification
//! (paper section 4.B).
//!
//! (The trained model is being built; the result types below are the contract the
//! CLI and the service code against.)

mod result;

pub use result::*;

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
