//! Fault kinds and severities.

use super::SimError;
use super::config::FaultsConfig;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// A kind of fault the rig can simulate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FaultKind {
    /// Roller failure (the paper's F(1)): a worn roller with a flat spot.
    Roller,
    /// Drive-nut fault (the paper's F(2)): a worn nut.
    Nut,
    /// Loss of lubrication.
    Lubrication,
    /// A local obstruction on the guide.
    Obstruction,
    /// Motor wear (torque-constant loss).
    Motor,
}

impl FaultKind {
    /// Every kind, in a fixed order.
    pub const ALL: [FaultKind; 5] = [
        FaultKind::Roller,
        FaultKind::Nut,
        FaultKind::Lubrication,
        FaultKind::Obstruction,
        FaultKind::Motor,
    ];

    /// The label written to `manifest.csv` and `answers.csv`.
    pub fn label(self) -> &'static str {
        match self {
            FaultKind::Roller => "roller",
            FaultKind::Nut => "nut",
            FaultKind::Lubrication => "lubrication",
            FaultKind::Obstruction => "obstruction",
            FaultKind::Motor => "motor",
        }
    }

    /// The severity-1 ratios fault/normal in Table 2 order `J_c, α_c, β_c, J_o, α_o, β_o`.
    pub fn ratios(self, f: &FaultsConfig) -> [f64; 6] {
        match self {
            FaultKind::Roller => f.roller.ratios,
            FaultKind::Nut => f.nut.ratios,
            FaultKind::Lubrication => f.lubrication.ratios,
            FaultKind::Obstruction => f.obstruction.ratios,
            FaultKind::Motor => f.motor.ratios,
        }
    }
}

impl fmt::Display for FaultKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.label())
    }
}

impl FromStr for FaultKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        FaultKind::ALL
            .into_iter()
            .find(|k| k.label() == s)
            .ok_or_else(|| {
                format!(
                    "unknown fault `{s}`; expected one of {}",
                    FaultKind::ALL.map(|k| k.label()).join(", ")
                )
            })
    }
}

/// A fault of some kind and severity in `[0, 1]` (0: no effect, 1: the full shift).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Fault {
    /// The kind.
    pub kind: FaultKind,
    /// Severity in `[0, 1]`.
    pub severity: f64,
}

impl Fault {
    /// A fault; the severity must be in `[0, 1]`.
    pub fn new(kind: FaultKind, severity: f64) -> Result<Self, SimError> {
        if !(severity.is_finite() && (0.0..=1.0).contains(&severity)) {
            return Err(SimError::Spec {
                message: format!("fault severity {severity} is outside [0, 1]"),
            });
        }
        Ok(Self { kind, severity })
    }

    /// The scale factors `1 + s (r − 1)` of the six parameters, Table 2 order.
    pub fn factors(&self, f: &FaultsConfig) -> [f64; 6] {
        self.kind.ratios(f).map(|r| 1.0 + self.severity * (r - 1.0))
    }
}

/// The class of an operation: `normal` or a fault kind (labels of `answers.csv`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Class {
    /// A healthy door.
    Normal,
    /// A faulty door.
    Fault(FaultKind),
}

impl Class {
    /// `normal` or the fault's label.
    pub fn label(self) -> &'static str {
        match self {
            Class::Normal => "normal",
            Class::Fault(k) => k.label(),
        }
    }
}

impl fmt::Display for Class {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.label())
    }
}

impl FromStr for Class {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s == "normal" {
            return Ok(Class::Normal);
        }
        s.parse::<FaultKind>().map(Class::Fault).map_err(|_| {
            format!(
                "unknown class `{s}`; expected normal, {}",
                FaultKind::ALL.map(|k| k.label()).join(", ")
            )
        })
    }
}
