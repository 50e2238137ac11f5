//! Stage 3: fault identification with power-change-rate features and rough sets
//! (paper section 4).
//!
//! Once PCA has flagged a fault, this stage says which one. It has three parts, each
//! usable on its own:
//!
//! - [`features`] — per stroke, the motor output power `P'(t)` of eq. (3) and its rate
//!   of change (eq. 18), normalised, turned into angles `arctan|rate|` and histogrammed
//!   into `D` equal bins: the condition attributes `A0 … A(D−1)`.
//! - [`discretize`] — continuous attributes to levels `1, 2, 3, …`: the paper's
//!   "dynamic hierarchical clustering" (Ward merges of adjacent sorted values), equal
//!   width, equal frequency. The cuts are part of the model and are never refitted at
//!   prediction.
//! - [`roughset`] — a general rough-set engine over categorical decision tables:
//!   indiscernibility, approximations, positive region, dependency γ, core, **all**
//!   reducts (discernibility function, minimal hitting sets), Johnson's greedy reduct,
//!   reduct-projection and value-reduced minimal rules, and a rule classifier that says
//!   `unknown` rather than guess.
//! - [`model`] — the trained stage: [`IdentifierConfig::fit`] (cuts + rules from labelled
//!   numeric attributes) → [`Identifier::predict`].
//!
//! As NOTES.md explains, the paper's reducts and its 18 rules (Tables 5–6) are those of
//! the **fault-only** objects 4–9 of Table 5: PCA decides whether there is a fault, rough
//! sets decide which. The test fixture `tests/fixtures/roughset/` reproduces them.

pub mod discretize;
pub mod features;
pub mod model;
pub mod roughset;

pub use discretize::{Cuts, DiscretizeMethod, DiscretizerConfig};
pub use features::{FeatureScratch, PowerRate, PowerRateConfig, StrokeFeatures};
pub use model::{Identifier, IdentifierConfig, ReductChoice, RoughSetConfig};
pub use roughset::{DecisionTable, Prediction, Rule, RuleClassifier, RuleKind};

/// Errors of fault identification (features, discretization, rough sets).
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
    /// A decision table (or the text it was read from) is malformed.
    #[error("{message}")]
    Table {
        /// What is wrong, with the row and column when known.
        message: String,
    },
    /// A decision-table text does not parse: 1-based line and column.
    #[error("line {line}, column {column}: {message}")]
    Parse {
        /// 1-based line.
        line: usize,
        /// 1-based column (field).
        column: usize,
        /// What was found and what was expected.
        message: String,
    },
    /// An exact computation would exceed its size guard.
    #[error("{what}: {found} exceeds the limit of {limit}; {hint}")]
    TooLarge {
        /// What grew too large.
        what: String,
        /// The size reached.
        found: usize,
        /// The guard.
        limit: usize,
        /// What to do instead.
        hint: String,
    },
    /// A stroke from which features cannot be computed.
    #[error("stroke: {message}")]
    Stroke {
        /// Why.
        message: String,
    },
    /// Numeric data that cannot be discretized (non-finite value, ragged columns, …).
    #[error("attribute {attribute}: {message}")]
    Data {
        /// 0-based attribute (column) index.
        attribute: usize,
        /// What is wrong.
        message: String,
    },
}

impl IdentifyError {
    pub(crate) fn config(field: &str, message: impl Into<String>) -> Self {
        IdentifyError::Config {
            field: field.to_string(),
            message: message.into(),
        }
    }
    pub(crate) fn table(message: impl Into<String>) -> Self {
        IdentifyError::Table {
            message: message.into(),
        }
    }
}
