//! What the store hands out: the rows of the API and the dashboard as serde types, and
//! the answers of a write. Nothing here knows SQL.

use doorwatch::Strokes;
use doorwatch::diagnose::{Diagnosis, OperationParams, Verdict};
use serde::{Deserialize, Serialize};

/// Where an operation came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Origin {
    /// `POST /api/v1/operations`.
    Http,
    /// An MQTT message.
    Mqtt,
}

impl Origin {
    /// The value of the `source` column.
    pub(crate) fn as_str(self) -> &'static str {
        match self {
            Origin::Http => "http",
            Origin::Mqtt => "mqtt",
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
