//! One door's state ([`DoorState`]) and what a diagnosis says about it ([`DoorReport`]).

use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// The version of the serialised [`DoorState`]; a state of another version is refused
/// (and rebuilt by replaying the door's history).
pub const STATE_VERSION: u32 = 1;

/// Where a door is in its life with doorwatch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Phase {
    /// Building its own healthy reference; verdicts come from the fleet model.
    Commissioning,
    /// Judged against its own reference.
    Monitoring,
}

impl Phase {
    /// `"commissioning"` or `"monitoring"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Phase::Commissioning => "commissioning",
            Phase::Monitoring => "monitoring",
        }
    }
}

/// The state a door carries from one operation to the next. Serialisable and
/// versioned ([`STATE_VERSION`]); it depends only on the door's own operations (in
/// time order), its events and the model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DoorState {
    /// [`STATE_VERSION`].
    pub version: u32,
    /// The door.
    pub door_id: String,
    /// Commissioning or monitoring.
    pub phase: Phase,
    /// Operations seen (all, undetermined ones included).
    pub operations: u64,
    /// Accepted commissioning operations (compensated log ratios to the fleet
    /// reference) of the current commissioning.
    pub accepted: Vec<[f64; 6]>,
    /// Commissioning operations refused in the current commissioning.
    pub refused: u32,
    /// The door's reference: its healthy level as compensated log ratios to the fleet
    /// reference (`None` before the first commissioning completes).
    pub reference: Option<[f64; 6]>,
    /// Operations the reference was built from.
    pub operations_in_reference: u32,
    /// When the reference last moved (Unix seconds).
    pub reference_t: Option<f64>,
    /// Start of the latest operation applied (Unix seconds).
    pub last_t: Option<f64>,
    /// Start times of the trend window's operations (Unix seconds, NaN when unknown).
    pub window_t: VecDeque<f64>,
    /// Per fault class (in the model's order), the health-index values of the window.
    pub window: Vec<VecDeque<f64>>,
    /// Consecutive fault verdicts up to now.
    pub alarm_run: u32,
    /// Commissionings started (1 + maintenance/replacement events).
    pub commissionings: u32,
}

impl DoorState {
    /// A door seen for the first time: commissioning.
    pub fn new(door_id: &str) -> Self {
        DoorState {
            version: STATE_VERSION,
            door_id: door_id.to_string(),
            phase: Phase::Commissioning,
            operations: 0,
            accepted: Vec::new(),
            refused: 0,
            reference: None,
            operations_in_reference: 0,
            reference_t: None,
            last_t: None,
            window_t: VecDeque::new(),
            window: Vec::new(),
            alarm_run: 0,
            commissionings: 1,
        }
    }

    /// Starts a new commissioning (after maintenance or a replacement): the old
    /// reference and trend no longer describe the door.
    pub fn recommission(&mut self) {
        self.phase = Phase::Commissioning;
        self.accepted.clear();
        self.refused = 0;
        self.reference = None;
        self.operations_in_reference = 0;
        self.reference_t = None;
        self.window_t.clear();
        self.window.clear();
        self.alarm_run = 0;
        self.commissionings = self.commissionings.saturating_add(1);
    }

    /// Records that an operation started at `t` was applied (the latest start wins).
    pub(crate) fn saw(&mut self, t: Option<f64>) {
        if let Some(t) = t {
            self.last_t = Some(self.last_t.map_or(t, |l| l.max(t)));
        }
    }

    /// Reads a state from JSON, refusing another [`STATE_VERSION`].
    pub fn from_json(text: &str) -> Result<Self, super::DoorError> {
        let s: DoorState = serde_json::from_str(text)
            .map_err(|e| super::DoorError::State(format!("not a door state: {e}")))?;
        if s.version != STATE_VERSION {
            return Err(super::DoorError::State(format!(
                "door state version {}, this doorwatch reads version {STATE_VERSION}: rebuild it \
                 by replaying the door's history",
                s.version
            )));
        }
        Ok(s)
    }

    /// The state as compact JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }
}

/// What the door's state says with one diagnosis (the history columns of
/// `doorwatch diagnose`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DoorReport {
    /// The door's phase when the operation was judged.
    pub door_state: Phase,
    /// Operations in the door's reference (or accepted so far, while commissioning).
    pub operations_in_reference: u32,
    /// The health index: the estimated fault magnitude along the fault class that is
    /// highest (1 = the mean size of that class's training faults), smoothed by the
    /// trend fit. `None` while commissioning.
    pub health_index: Option<f64>,
    /// The class the health index is measured along.
    pub health_class: Option<String>,
    /// Slope of the health index, per operation.
    pub trend: Option<f64>,
    /// Operations until the health index reaches the limit: the median over the onset
    /// of the rise (`door::trend`); `None` unless the index is rising at `confidence`.
    pub ops_to_limit: Option<f64>,
    /// Days until then (from the door's operation rate).
    pub days_to_limit: Option<f64>,
    /// Lower end of the interval, days.
    pub days_lo: Option<f64>,
    /// Upper end of the interval, days (`None`: unbounded).
    pub days_hi: Option<f64>,
    /// The confidence of the interval.
    pub confidence: f64,
    /// Whether the verdict comes from the trend alarm.
    pub trend_alarm: bool,
}
