//! What the store hands out: the rows of the API and the dashboard as serde types, and
//! the answers of a write; and turning stored values into them, for either backend.
//! Nothing here runs SQL.

use super::codec::StoredSamples;
use doorwatch::Strokes;
use doorwatch::dataset::EventKind;
use doorwatch::diagnose::{Diagnosis, OperationParams, Verdict};
use doorwatch::door::alarm::AlarmState;
use doorwatch::door::{DoorReport, DoorState};
use serde::{Deserialize, Serialize};

/// Where an operation came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Origin {
    /// `POST /api/v1/operations`.
    Http,
    /// An MQTT message.
    Mqtt,
    /// A NATS JetStream message.
    Nats,
}

impl Origin {
    /// The value of the `source` column.
    pub(crate) fn as_str(self) -> &'static str {
        match self {
            Origin::Http => "http",
            Origin::Mqtt => "mqtt",
            Origin::Nats => "nats",
        }
    }
}

/// The train of a door id: the part before the first `-` (`T01-D3` → `T01`), or the
/// whole id when it has no `-`.
pub fn train_of(door_id: &str) -> &str {
    door_id.split_once('-').map_or(door_id, |(t, _)| t)
}

/// The six parameters by their Table 2 names.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[allow(non_snake_case)]
pub struct SixParams {
    /// Closing stroke inertia.
    pub J_c: f64,
    /// Closing stroke viscous friction.
    pub alpha_c: f64,
    /// Closing stroke Coulomb friction.
    pub beta_c: f64,
    /// Opening stroke inertia.
    pub J_o: f64,
    /// Opening stroke viscous friction.
    pub alpha_o: f64,
    /// Opening stroke Coulomb friction.
    pub beta_o: f64,
}

impl From<OperationParams> for SixParams {
    fn from(p: OperationParams) -> Self {
        SixParams::from_array(p.to_array())
    }
}

impl SixParams {
    /// From the values in Table 2 order.
    pub fn from_array([a, b, c, d, e, f]: [f64; 6]) -> Self {
        SixParams {
            J_c: a,
            alpha_c: b,
            beta_c: c,
            J_o: d,
            alpha_o: e,
            beta_o: f,
        }
    }

    /// From the six stored columns in Table 2 order: `None` unless all six are stored
    /// (either backend).
    pub(crate) fn from_stored(p: [Option<f64>; 6]) -> Option<Self> {
        match p {
            [Some(a), Some(b), Some(c), Some(d), Some(e), Some(f)] => {
                Some(SixParams::from_array([a, b, c, d, e, f]))
            }
            _ => None,
        }
    }

    /// The values in Table 2 order.
    pub fn to_array(&self) -> [f64; 6] {
        [
            self.J_c,
            self.alpha_c,
            self.beta_c,
            self.J_o,
            self.alpha_o,
            self.beta_o,
        ]
    }
}

/// The stored limits (`null` where the model gave a non-finite value).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StoredLimits {
    /// SPE limit.
    pub spe: Option<f64>,
    /// T² limit.
    pub t2: Option<f64>,
    /// φ limit.
    pub phi: Option<f64>,
}

/// One stored diagnosis, as listed by `GET /api/v1/doors/{door_id}/operations` and
/// `GET /api/v1/alarms`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OperationSummary {
    /// Insertion number, increasing over the whole database (a paging cursor).
    pub seq: i64,
    /// The door.
    pub door_id: String,
    /// The operation.
    pub operation_id: String,
    /// When the service accepted it, RFC 3339 UTC.
    pub received_at: String,
    /// `http` or `mqtt`.
    pub source: String,
    /// EDCU open/close time setting, s.
    pub profile_s: f64,
    /// The label the sender gave, if any (known condition, for evaluation).
    pub label: Option<String>,
    /// `healthy`, `fault` or `undetermined`.
    pub verdict: Verdict,
    /// `normal`, a fault class, or `unknown`.
    pub class: String,
    /// Remarks (why undetermined).
    pub reason: Option<String>,
    /// SPE (Q) statistic.
    pub spe: Option<f64>,
    /// Hotelling T².
    pub t2: Option<f64>,
    /// Combined index φ.
    pub phi: Option<f64>,
    /// The limits in force.
    pub limits: StoredLimits,
    /// The six estimated parameters (Table 2 names), if estimated.
    pub params: Option<SixParams>,
    /// The variable contributing most.
    pub top_contributor: Option<String>,
    /// When the operation started, RFC 3339 UTC (`None`: not sent).
    pub started_at: Option<String>,
    /// Judged as a late arrival (the door's state was not changed).
    pub late: bool,
    /// The alarm a fault verdict opened or was counted on.
    pub alarm_id: Option<i64>,
    /// What the door's state said (per-door diagnosis only).
    pub door: Option<DoorReport>,
}

/// A stored verdict (`healthy`, `fault` or `undetermined`; either backend).
pub(crate) fn verdict_of(s: &str) -> Result<Verdict, String> {
    match s {
        "healthy" => Ok(Verdict::Healthy),
        "fault" => Ok(Verdict::Fault),
        "undetermined" => Ok(Verdict::Undetermined),
        other => Err(format!("unknown verdict `{other}`")),
    }
}

/// A door with its latest verdict and counts (`GET /api/v1/doors`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DoorSummary {
    /// The door, e.g. `T01-D3`.
    pub door_id: String,
    /// Its train, e.g. `T01`.
    pub train: String,
    /// The latest operation received.
    pub latest: LatestOperation,
    /// Counts of stored operations by verdict.
    pub counts: Counts,
}

/// The latest operation of a door.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LatestOperation {
    /// Insertion number.
    pub seq: i64,
    /// The operation.
    pub operation_id: String,
    /// When it was received, RFC 3339 UTC.
    pub received_at: String,
    /// Its verdict.
    pub verdict: Verdict,
    /// Its class.
    pub class: String,
}

/// Counts of operations by verdict.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Counts {
    /// All stored operations.
    pub operations: i64,
    /// Healthy ones.
    pub healthy: i64,
    /// Faults.
    pub fault: i64,
    /// Undetermined ones.
    pub undetermined: i64,
}

/// A stored operation in full (`GET /api/v1/operations/{door_id}/{operation_id}`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OperationDetail {
    /// The summary fields.
    #[serde(flatten)]
    pub summary: OperationSummary,
    /// The whole diagnosis as the model produced it.
    pub diagnosis: Diagnosis,
    /// The raw samples, if the service keeps them (`--keep-samples`).
    pub samples: Option<Strokes>,
}

impl OperationDetail {
    /// The detail of the operation `summary` from its stored diagnosis JSON and samples
    /// (either backend); the error says what is corrupt.
    pub(crate) fn from_stored(
        summary: OperationSummary,
        diagnosis: &str,
        samples: Option<StoredSamples>,
    ) -> Result<OperationDetail, String> {
        let diagnosis: Diagnosis =
            serde_json::from_str(diagnosis).map_err(|e| format!("diagnosis: {e}"))?;
        let samples = samples.map(|s| s.strokes()).transpose()?;
        Ok(OperationDetail {
            summary,
            diagnosis,
            samples,
        })
    }
}

/// The result of writing one operation.
#[derive(Debug, Clone, PartialEq)]
pub struct Written {
    /// Insertion number (of the earlier copy, for a duplicate).
    pub seq: i64,
    /// When it was (first) received, ms since the epoch.
    pub received_ms: i64,
    /// True when this exact operation was already stored: nothing was written.
    pub duplicate: bool,
    /// The stored diagnosis (for a duplicate: the first one).
    pub diagnosis: Diagnosis,
    /// What the door's state said (per-door diagnosis only).
    pub door: Option<DoorReport>,
    /// The alarm a fault verdict was counted on.
    pub alarm_id: Option<i64>,
    /// Judged as a late arrival (started before the door's latest operation).
    pub late: bool,
}

/// Totals for `/health`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Totals {
    /// Stored operations.
    pub operations: i64,
    /// Doors seen.
    pub doors: i64,
    /// Operations stored with raw samples.
    pub with_samples: i64,
}

/// Which of a door's operations to list.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OpsQuery {
    /// Only operations received at or after this time, ms since the epoch.
    pub since_ms: Option<i64>,
    /// Only operations with `seq` greater than this (paging cursor).
    pub after_seq: Option<i64>,
    /// At most this many rows.
    pub limit: usize,
    /// True: the most recent `limit` rows (still listed oldest first); false: the first
    /// `limit` rows after the cursor.
    pub latest: bool,
}

impl OpsQuery {
    /// The order of `seq` the rows are read in: `"DESC"` for the latest `limit` rows,
    /// else `"ASC"` (then listed by [`OpsQuery::oldest_first`]).
    pub(crate) fn seq_order(&self) -> &'static str {
        if self.latest { "DESC" } else { "ASC" }
    }

    /// `rows` read in [`OpsQuery::seq_order`], oldest first.
    pub(crate) fn oldest_first(&self, mut rows: Vec<OperationSummary>) -> Vec<OperationSummary> {
        if self.latest {
            rows.reverse();
        }
        rows
    }
}

/// Who changed an alarm, and when.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Change {
    /// Free text (a name or a token's name).
    pub by: Option<String>,
    /// When, RFC 3339 UTC.
    pub at: String,
}

/// An alarm record (`GET /api/v1/alarms`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AlarmRecord {
    /// The alarm's number.
    pub alarm_id: i64,
    /// The door.
    pub door_id: String,
    /// `open`, `acknowledged` or `closed`.
    pub state: AlarmState,
    /// Start (receive time when unknown) of the operation that opened it, RFC 3339 UTC.
    pub opened_at: String,
    /// `seq` of that operation.
    pub opened_seq: i64,
    /// The class diagnosed at opening.
    pub class: String,
    /// SPE, T² and φ at opening.
    pub severity: AlarmSeverity,
    /// The health index at opening (per-door state only).
    pub health_index: Option<f64>,
    /// Its slope per operation at opening.
    pub trend: Option<f64>,
    /// Whether the trend alarm opened it (before any point alarm).
    pub trend_alarm: bool,
    /// Fault verdicts counted on it so far.
    pub faults: i64,
    /// `seq` of its latest fault operation.
    pub last_seq: i64,
    /// Start of its latest fault operation, RFC 3339 UTC.
    pub last_fault_at: String,
    /// Acknowledgement, if any.
    pub acknowledged: Option<Change>,
    /// Closing, if closed.
    pub closed: Option<Change>,
    /// At closing: the fault class confirmed, `false_alarm` or `no_fault_found`.
    pub finding: Option<String>,
    /// The maintainer's note at closing.
    pub note: Option<String>,
}

/// The detection statistics an alarm opened with.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AlarmSeverity {
    /// SPE (Q).
    pub spe: Option<f64>,
    /// Hotelling T².
    pub t2: Option<f64>,
    /// φ.
    pub phi: Option<f64>,
}

/// Which alarms to list.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct AlarmQuery {
    /// Only alarms in this state.
    pub state: Option<AlarmState>,
    /// Only this door's.
    pub door_id: Option<String>,
    /// Only alarms whose latest fault started at or after this, ms since the epoch.
    pub since_ms: Option<i64>,
    /// At most this many (newest first).
    pub limit: usize,
}

/// A maintenance event as stored (`GET /api/v1/doors/{door_id}/events`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct EventRecord {
    /// The event's number.
    pub event_id: i64,
    /// The door.
    pub door_id: String,
    /// `maintenance`, `replacement` or `inspection`.
    pub kind: EventKind,
    /// When it was done, RFC 3339 UTC.
    pub at: String,
    /// Free text.
    pub note: Option<String>,
    /// Who recorded it.
    pub by: Option<String>,
    /// When the service stored it, RFC 3339 UTC.
    pub received_at: String,
    /// Whether it started a new commissioning of the door.
    pub recommissioned: bool,
}

/// A new maintenance event.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NewEvent {
    /// The door.
    pub door_id: String,
    /// What was done.
    pub kind: EventKind,
    /// When, ms since the epoch.
    pub at_ms: i64,
    /// Free text.
    pub note: Option<String>,
    /// Who.
    pub by: Option<String>,
}

/// A door's stored state and the report of its latest applied operation.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredState {
    /// The state.
    pub state: DoorState,
    /// The latest report, if an operation was applied.
    pub report: Option<DoorReport>,
}

impl StoredState {
    /// A state and its report from their stored JSON (either backend).
    pub(crate) fn from_stored(state: &str, report: Option<&str>) -> Result<StoredState, String> {
        let state = DoorState::from_json(state).map_err(|e| e.to_string())?;
        let report = report
            .map(serde_json::from_str::<DoorReport>)
            .transpose()
            .map_err(|e| e.to_string())?;
        Ok(StoredState { state, report })
    }
}

impl EventRecord {
    /// The record of `ev` stored as `event_id` at `received_ms` (either backend).
    pub(crate) fn stored(
        ev: &NewEvent,
        event_id: i64,
        received_ms: i64,
        recommissioned: bool,
    ) -> EventRecord {
        EventRecord {
            event_id,
            door_id: ev.door_id.clone(),
            kind: ev.kind,
            at: crate::time::format_rfc3339_ms(ev.at_ms),
            note: ev.note.clone(),
            by: ev.by.clone(),
            received_at: crate::time::format_rfc3339_ms(received_ms),
            recommissioned,
        }
    }
}
