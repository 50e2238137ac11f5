use crate::dataset::Operation;
use crate::detect::Limits;
use crate::estimate::OperationParams;
use serde::{Deserialize, Serialize};

/// Health verdict of one operation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Verdict {
    /// No fault detected.
    Healthy,
    /// A fault is detected (its class may still be `unknown`).
    Fault,
    /// The operation could not be assessed (see `reason`), e.g. a stroke that could not
    /// be estimated. Never silently dropped.
    Undetermined,
}

impl Verdict {
    /// `"healthy"`, `"fault"` or `"undetermined"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Healthy => "healthy",
            Verdict::Fault => "fault",
            Verdict::Undetermined => "undetermined",
        }
    }
}

/// The diagnosis of one operation: what `doorwatch diagnose` prints a row of and what the
/// service answers and stores.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Diagnosis {
    /// The operation.
    pub operation_id: String,
    /// The door.
    pub door_id: String,
    /// EDCU open/close time setting, s.
    pub profile_s: f64,
    /// Healthy, fault or undetermined.
    pub verdict: Verdict,
    /// `normal`, a trained fault class (`roller`, `nut`, …), or `unknown`.
    pub class: String,
    /// Why the verdict is `undetermined` (or other remarks), if any.
    pub reason: Option<String>,
    /// Estimated parameters, if both strokes could be estimated.
    pub params: Option<OperationParams>,
    /// Relative offsets from the healthy reference, Table 2 order.
    pub offsets: Option<[f64; 6]>,
    /// Squared prediction error.
    pub spe: Option<f64>,
    /// Hotelling T².
    pub t2: Option<f64>,
    /// Combined index φ.
    pub phi: Option<f64>,
    /// The limits in force.
    pub limits: Limits,
    /// The variable contributing most to the alarm statistic.
    pub top_contributor: Option<String>,
    /// Contributions per variable (name, value), Table 2 order.
    pub contributions: Vec<(String, f64)>,
    /// The identification rules that matched (readable text), if any.
    pub rules: Vec<String>,
    /// The identification method that produced `class`.
    pub method: String,
}

impl Diagnosis {
    /// The columns of a diagnosis as a table row (the CSV of `doorwatch diagnose`, the
    /// Python package's DataFrame): ids, verdict, class, method, the six parameters, their
    /// six relative offsets (`R_…`), SPE, T², φ and their limits, the top contributor, the
    /// rules and the reason.
    pub fn csv_columns() -> Vec<String> {
        let mut h: Vec<String> = [
            "operation_id",
            "door_id",
            "profile_s",
            "verdict",
            "class",
            "method",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        h.extend(OperationParams::NAMES.iter().map(|s| s.to_string()));
        h.extend(OperationParams::NAMES.iter().map(|s| format!("R_{s}")));
        h.extend(
            [
                "spe",
                "t2",
                "phi",
                "spe_limit",
                "t2_limit",
                "phi_limit",
                "top_contributor",
                "rules",
                "reason",
            ]
            .iter()
            .map(|s| s.to_string()),
        );
        h
    }
}

/// Anything that turns an operation into a diagnosis (the trained model; fakes in tests).
pub trait Diagnoser: Send + Sync {
    /// Diagnoses one operation. Never panics on bad data: problems come back as
    /// [`Verdict::Undetermined`] with a `reason`.
    fn diagnose(&self, op: &Operation) -> Diagnosis;
}
