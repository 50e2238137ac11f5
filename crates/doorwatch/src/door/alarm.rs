//! Alarms as records a maintainer acts on: when one opens, the states it goes through
//! (`open` → `acknowledged` → `closed`) and the finding it is closed with. Pure rules;
//! the service stores the records.
//!
//! An alarm **opens** when a door's verdict is `fault` (a point or a trend alarm) and the
//! door has no active (open or acknowledged) alarm; while one is active, further fault
//! verdicts of the door are counted on it instead of opening another — one record per
//! episode, not one per operation. A healthy verdict does not close it: only a
//! maintainer does, with a [`Finding`]. After that, the door's next fault opens a new
//! alarm.
//!
//! The finding is what the maintainer found: the fault class confirmed (one the model
//! knows, or a new one: that is how the model learns classes it was never trained on),
//! `false_alarm` (the door was healthy: its operations are healthy examples), or
//! `no_fault_found` (nothing could be confirmed either way: not used for training).

use serde::{Deserialize, Serialize};
use std::fmt;

/// Where an alarm is in its handling.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AlarmState {
    /// Raised, nobody has answered yet.
    Open,
    /// A maintainer has seen it and is on it.
    Acknowledged,
    /// Handled, with a finding.
    Closed,
}

impl AlarmState {
    /// Every state, in order.
    pub const ALL: [AlarmState; 3] = [
        AlarmState::Open,
        AlarmState::Acknowledged,
        AlarmState::Closed,
    ];

    /// `"open"`, `"acknowledged"` or `"closed"`.
    pub fn as_str(self) -> &'static str {
        match self {
            AlarmState::Open => "open",
            AlarmState::Acknowledged => "acknowledged",
            AlarmState::Closed => "closed",
        }
    }

    /// Parses [`as_str`](Self::as_str)'s spelling.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|a| a.as_str() == s)
    }

    /// Whether the alarm still stands for its door (open or acknowledged).
    pub fn is_active(self) -> bool {
        self != AlarmState::Closed
    }
}

impl fmt::Display for AlarmState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// What the maintainer found, given when closing an alarm.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Finding {
    /// A fault of this class was there (a trained class or a new one).
    Confirmed(String),
    /// The door was healthy.
    FalseAlarm,
    /// Nothing could be confirmed.
    NoFaultFound,
}

/// Longest fault-class name a finding may carry, bytes.
pub const MAX_CLASS_BYTES: usize = 64;

impl Finding {
    /// The finding as stored and sent: the class name, `false_alarm` or
    /// `no_fault_found`.
    pub fn as_str(&self) -> &str {
        match self {
            Finding::Confirmed(c) => c,
            Finding::FalseAlarm => "false_alarm",
            Finding::NoFaultFound => "no_fault_found",
        }
    }

    /// Parses a finding: `false_alarm`, `no_fault_found`, or a fault class of 1–64
    /// ASCII letters, digits, `-` or `_` (not `normal`: a healthy door is a
    /// `false_alarm`; not `unknown`: that is `no_fault_found`).
    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "false_alarm" => return Ok(Finding::FalseAlarm),
            "no_fault_found" => return Ok(Finding::NoFaultFound),
            "normal" | "healthy" => {
                return Err(format!(
                    "`{s}` is not a fault class: a door found healthy is `false_alarm`"
                ));
            }
            "unknown" => {
                return Err(
                    "`unknown` is not a finding: say `no_fault_found` when nothing was confirmed"
                        .into(),
                );
            }
            _ => {}
        }
        let ok = !s.is_empty()
            && s.len() <= MAX_CLASS_BYTES
            && s.bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_');
        if ok {
            Ok(Finding::Confirmed(s.to_string()))
        } else {
            Err(format!(
                "finding `{}`: expected `false_alarm`, `no_fault_found` or a fault class of 1 to \
                 {MAX_CLASS_BYTES} ASCII letters, digits, `-` or `_`",
                s.escape_debug()
            ))
        }
    }

    /// The label the alarm's operations get in a training set (`None`: not used).
    pub fn training_label(&self) -> Option<&str> {
        match self {
            Finding::Confirmed(c) => Some(c),
            Finding::FalseAlarm => Some(crate::diagnose::NORMAL),
            Finding::NoFaultFound => None,
        }
    }
}

/// What a maintainer does to an alarm.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum AlarmAction {
    /// "I have seen it."
    Acknowledge,
    /// "Done, and this is what I found."
    Close(Finding),
}

/// An action the alarm's state does not allow.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("alarm is {from}: it cannot be {action}")]
pub struct IllegalTransition {
    /// The alarm's state.
    pub from: AlarmState,
    /// `acknowledged` or `closed`.
    pub action: &'static str,
}

impl AlarmAction {
    /// The state after this action on an alarm in state `from`: acknowledge an open
    /// alarm; close an open or acknowledged one. Anything else is illegal (a closed
    /// alarm stays closed; acknowledging twice is a mistake worth telling).
    pub fn apply(&self, from: AlarmState) -> Result<AlarmState, IllegalTransition> {
        match (self, from) {
            (AlarmAction::Acknowledge, AlarmState::Open) => Ok(AlarmState::Acknowledged),
            (AlarmAction::Close(_), AlarmState::Open | AlarmState::Acknowledged) => {
                Ok(AlarmState::Closed)
            }
            (AlarmAction::Acknowledge, _) => Err(IllegalTransition {
                from,
                action: "acknowledged",
            }),
            (AlarmAction::Close(_), _) => Err(IllegalTransition {
                from,
                action: "closed",
            }),
        }
    }
}

/// Whether a verdict opens a new alarm: a fault while the door has no active one.
pub fn opens_alarm(verdict: crate::diagnose::Verdict, active: bool) -> bool {
    verdict == crate::diagnose::Verdict::Fault && !active
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::diagnose::Verdict;

    #[test]
    fn transitions_follow_open_acknowledged_closed_and_refuse_the_rest() {
        let ack = AlarmAction::Acknowledge;
        let close = AlarmAction::Close(Finding::FalseAlarm);
        assert_eq!(ack.apply(AlarmState::Open), Ok(AlarmState::Acknowledged));
        assert_eq!(close.apply(AlarmState::Open), Ok(AlarmState::Closed));
        assert_eq!(
            close.apply(AlarmState::Acknowledged),
            Ok(AlarmState::Closed)
        );
        let e = ack.apply(AlarmState::Acknowledged).unwrap_err();
        assert_eq!(
            e.to_string(),
            "alarm is acknowledged: it cannot be acknowledged"
        );
        assert!(ack.apply(AlarmState::Closed).is_err());
        assert!(close.apply(AlarmState::Closed).is_err());
    }

    #[test]
    fn findings_parse_and_map_to_training_labels() {
        assert_eq!(Finding::parse("false_alarm"), Ok(Finding::FalseAlarm));
        assert_eq!(
            Finding::parse("roller").map(|f| f.training_label().map(str::to_string)),
            Ok(Some("roller".into()))
        );
        assert_eq!(Finding::FalseAlarm.training_label(), Some("normal"));
        assert_eq!(Finding::NoFaultFound.training_label(), None);
        for bad in ["", "normal", "unknown", "a b", "x\n", &"k".repeat(65)] {
            assert!(Finding::parse(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn only_a_fault_without_an_active_alarm_opens_one() {
        assert!(opens_alarm(Verdict::Fault, false));
        assert!(!opens_alarm(Verdict::Fault, true));
        assert!(!opens_alarm(Verdict::Healthy, false));
        assert!(!opens_alarm(Verdict::Undetermined, false));
        assert!(AlarmState::Acknowledged.is_active() && !AlarmState::Closed.is_active());
    }
}
