//! The maintainer's part of the API: a door with its state, its maintenance events, and
//! alarms as records (list, acknowledge, close). Writes go through the store's writer,
//! so that they are ordered with the operations.

use crate::api::{ApiError, ApiResult, AppState, MAX_LIMIT, Params, blocking, read_json};
use crate::auth::Principal;
use crate::service::Service;
use crate::store::{
    AlarmQuery, AlarmRecord, DoorSummary, EventRecord, NewEvent, Reply, StoreError, StoredState,
};
use crate::time::parse_time_ms;
use axum::body::Body;
use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::{Extension, Json};
use doorwatch::dataset::EventKind;
use doorwatch::diagnose::OperationParams;
use doorwatch::door::alarm::{AlarmAction, AlarmState, Finding};
use doorwatch::door::{DoorReport, Phase};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::Arc;

/// Longest free text (`note`, `by`) of an event or an alarm change, bytes.
pub const MAX_TEXT_BYTES: usize = 1024;
/// Largest body of an event or an alarm change, bytes.
pub const MAX_SMALL_BODY: usize = 8 << 10;

/// A door's state as `GET /api/v1/doors/{door_id}` shows it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DoorStateView {
    /// `commissioning` or `monitoring`.
    pub phase: Phase,
    /// Operations the door's state has seen.
    pub operations: u64,
    /// Operations in the door's reference (accepted so far, while commissioning).
    pub operations_in_reference: u32,
    /// Commissionings started (1 + maintenance and replacements since).
    pub commissionings: u32,
    /// The door's healthy reference: the six parameters (Table 2 names) at
    /// `reference_profile_s` and the temperature `temperature.t0_c` (uncompensated
    /// without a temperature model); `null` while the first commissioning runs.
    pub reference: Option<BTreeMap<&'static str, f64>>,
    /// The setting the reference is shown at (the door's latest operation's), s.
    pub reference_profile_s: Option<f64>,
    /// The temperature compensation in use (`null`: none).
    pub temperature: Option<TemperatureView>,
    /// The health index, its trend and the prognosis (`null` while commissioning).
    pub trend: Option<TrendView>,
}

/// Temperature coefficients in use.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TemperatureView {
    /// Reference temperature, °C.
    pub t0_c: f64,
    /// `d ln x / dT` per parameter, 1/°C.
    pub coef: BTreeMap<&'static str, f64>,
    /// Their standard errors, 1/°C.
    pub se: BTreeMap<&'static str, f64>,
}

/// The health index and the prognosis.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrendView {
    /// The health index (1 = the mean size of the class's training faults).
    pub health_index: Option<f64>,
    /// The fault class it is measured along.
    pub health_class: Option<String>,
    /// Its slope per operation.
    pub slope: Option<f64>,
    /// Operations until the limit.
    pub ops_to_limit: Option<f64>,
    /// Days until the limit.
    pub days_to_limit: Option<f64>,
    /// Lower end of the interval, days.
    pub days_lo: Option<f64>,
    /// Upper end (`null`: unbounded).
    pub days_hi: Option<f64>,
    /// The interval's confidence.
    pub confidence: f64,
    /// Whether the latest verdict came from the trend alarm.
    pub trend_alarm: bool,
}

impl From<&DoorReport> for TrendView {
    fn from(r: &DoorReport) -> Self {
        TrendView {
            health_index: r.health_index,
            health_class: r.health_class.clone(),
            slope: r.trend,
            ops_to_limit: r.ops_to_limit,
            days_to_limit: r.days_to_limit,
            days_lo: r.days_lo,
            days_hi: r.days_hi,
            confidence: r.confidence,
            trend_alarm: r.trend_alarm,
        }
    }
}

fn named(v: [f64; 6]) -> BTreeMap<&'static str, f64> {
    OperationParams::NAMES.iter().copied().zip(v).collect()
}

/// The view of a stored state with the service's model (`profile_s`: the setting to
/// show the reference at).
pub fn state_view(s: &Service, stored: &StoredState, profile_s: Option<f64>) -> DoorStateView {
    let model = s.engine.per_door().map(|j| &j.model);
    let temperature = model
        .and_then(|m| m.calibration())
        .and_then(|c| c.temperature.as_ref());
    let reference = match (stored.state.reference, model, profile_s) {
        (Some(r), Some(m), Some(p)) => {
            let x = m.reference_params(p);
            Some(named(std::array::from_fn(|k| x[k] * r[k].exp())))
        }
        _ => None,
    };
    let st = &stored.state;
    DoorStateView {
        phase: st.phase,
        operations: st.operations,
        operations_in_reference: match st.phase {
            Phase::Monitoring => st.operations_in_reference,
            Phase::Commissioning => u32::try_from(st.accepted.len()).unwrap_or(u32::MAX),
        },
        commissionings: st.commissionings,
        reference,
        reference_profile_s: profile_s.filter(|_| st.reference.is_some()),
        temperature: temperature.map(|t| TemperatureView {
            t0_c: t.t0_c,
            coef: named(t.coef),
            se: named(t.se),
        }),
        trend: stored
            .report
            .as_ref()
            .filter(|_| st.phase == Phase::Monitoring)
            .map(TrendView::from),
    }
}

/// A door with its state.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DoorDetail {
    /// The summary fields.
    #[serde(flatten)]
    pub summary: DoorSummary,
    /// Its per-door state (`null`: the door has none — no operation was judged with
    /// door state).
    pub state: Option<DoorStateView>,
}

/// Reads a door with its state (shared by the API and the dashboard).
pub fn door_detail(s: &Arc<Service>, door_id: &str) -> Result<Option<DoorDetail>, StoreError> {
    let Some(summary) = s.store.door(door_id)? else {
        return Ok(None);
    };
    let stored = s.store.door_state(door_id)?;
    let profile = s.store.latest_profile(door_id)?;
    let state = stored.map(|st| state_view(s, &st, profile));
    Ok(Some(DoorDetail { summary, state }))
}

/// `GET /api/v1/doors/{door_id}`.
pub async fn door(
    State(s): AppState,
    Path(door_id): Path<String>,
    Query(q): Query<Vec<(String, String)>>,
) -> ApiResult<Response> {
    Params::new(q, &[])?;
    let id = door_id.clone();
    match blocking(move || door_detail(&s, &id)).await? {
        Some(d) => Ok(Json(d).into_response()),
        None => Err(ApiError::not_found(format!(
            "door `{door_id}` has no stored operations"
        ))),
    }
}

/// Checks a free-text field.
fn text(field: &str, v: Option<String>) -> ApiResult<Option<String>> {
    match v {
        Some(t) if t.len() > MAX_TEXT_BYTES => Err(ApiError::invalid(format!(
            "`{field}` has {} bytes, more than {MAX_TEXT_BYTES}",
            t.len()
        ))),
        Some(t) if t.chars().any(|c| c.is_control() && c != '\n' && c != '\t') => Err(
            ApiError::invalid(format!("`{field}` holds control characters")),
        ),
        other => Ok(other),
    }
}

/// The body of `POST /api/v1/doors/{door_id}/events`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct EventBody {
    kind: String,
    at: String,
    note: Option<String>,
    by: Option<String>,
}

/// Awaits a write queued on the store's writer.
async fn written(rx: crate::store::Answer) -> ApiResult<Reply> {
    match rx.await {
        Ok(r) => r.map_err(ApiError::from),
        Err(_) => Err(StoreError::WriterGone.into()),
    }
}

/// `POST /api/v1/doors/{door_id}/events`.
pub async fn post_event(
    State(s): AppState,
    Path(door_id): Path<String>,
    Extension(caller): Extension<Principal>,
    headers: HeaderMap,
    body: Body,
) -> ApiResult<Response> {
    if !caller.may_write(&door_id) {
        return Err(ApiError::new(
            StatusCode::FORBIDDEN,
            "forbidden",
            format!(
                "token `{}` may not write door `{}` (see its --doors pattern)",
                caller.name,
                door_id.escape_debug()
            ),
        ));
    }
    let b: EventBody = read_json(&headers, body, MAX_SMALL_BODY).await?;
    let kind = EventKind::ALL
        .into_iter()
        .find(|k| k.as_str() == b.kind)
        .ok_or_else(|| {
            ApiError::invalid(format!(
                "`kind` is `{}`; expected maintenance, replacement or inspection",
                b.kind.escape_debug()
            ))
        })?;
    let at_ms = parse_time_ms(&b.at).map_err(|m| ApiError::invalid(format!("`at`: {m}")))?;
    let ev = NewEvent {
        door_id,
        kind,
        at_ms,
        note: text("note", b.note)?,
        by: text("by", b.by)?,
    };
    match written(s.store.submit_event(ev)).await? {
        Reply::Event(e) => Ok((StatusCode::CREATED, Json(e)).into_response()),
        other => Err(ApiError::internal(format!("unexpected answer {other:?}"))),
    }
}

/// `GET /api/v1/doors/{door_id}/events`.
pub async fn door_events(
    State(s): AppState,
    Path(door_id): Path<String>,
    Query(q): Query<Vec<(String, String)>>,
) -> ApiResult<Json<Vec<EventRecord>>> {
    Params::new(q, &[])?;
    Ok(Json(blocking(move || s.store.events(&door_id)).await?))
}

/// `GET /api/v1/alarms?state=&door=&since=&limit=`.
pub async fn alarms(
    State(s): AppState,
    Query(q): Query<Vec<(String, String)>>,
) -> ApiResult<Json<Vec<AlarmRecord>>> {
    let p = Params::new(q, &["state", "door", "since", "limit"])?;
    let state = p
        .get("state")
        .map(|v| {
            AlarmState::parse(v).ok_or_else(|| {
                ApiError::bad_query(format!(
                    "`state={}`: expected open, acknowledged or closed",
                    v.escape_debug()
                ))
            })
        })
        .transpose()?;
    let q = AlarmQuery {
        state,
        door_id: p.get("door").map(str::to_string),
        since_ms: p.time("since")?,
        limit: p.int("limit", 1, MAX_LIMIT)?.unwrap_or(100) as usize,
    };
    Ok(Json(blocking(move || s.store.alarms(&q)).await?))
}

/// The body of an alarm change.
#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct AlarmBody {
    finding: Option<String>,
    note: Option<String>,
    by: Option<String>,
}

async fn act(
    s: Arc<Service>,
    caller: Principal,
    alarm_id: String,
    headers: HeaderMap,
    body: Body,
    close: bool,
) -> ApiResult<Response> {
    let alarm_id: i64 = alarm_id
        .parse()
        .map_err(|_| ApiError::not_found(format!("no alarm `{}`", alarm_id.escape_debug())))?;
    let b: AlarmBody = read_json(&headers, body, MAX_SMALL_BODY).await?;
    let action = if close {
        let f = b.finding.ok_or_else(|| {
            ApiError::invalid(
                "closing needs a `finding`: a fault class, `false_alarm` or `no_fault_found`",
            )
        })?;
        AlarmAction::Close(Finding::parse(&f).map_err(ApiError::invalid)?)
    } else {
        if b.finding.is_some() {
            return Err(ApiError::invalid(
                "`finding` is given when closing (POST …/close), not when acknowledging",
            ));
        }
        AlarmAction::Acknowledge
    };
    let note = text("note", b.note)?;
    // Who acted: as given, else the token's name (authentication on).
    let by = text("by", b.by)?.or_else(|| s.access.enabled.then(|| caller.name.clone()));
    match written(s.store.submit_alarm(alarm_id, action, note, by)).await? {
        Reply::Alarm(a) => Ok(Json(*a).into_response()),
        other => Err(ApiError::internal(format!("unexpected answer {other:?}"))),
    }
}

/// `POST /api/v1/alarms/{alarm_id}/acknowledge`.
pub async fn acknowledge(
    State(s): AppState,
    Path(alarm_id): Path<String>,
    Extension(caller): Extension<Principal>,
    headers: HeaderMap,
    body: Body,
) -> ApiResult<Response> {
    act(s, caller, alarm_id, headers, body, false).await
}

/// `POST /api/v1/alarms/{alarm_id}/close`.
pub async fn close(
    State(s): AppState,
    Path(alarm_id): Path<String>,
    Extension(caller): Extension<Principal>,
    headers: HeaderMap,
    body: Body,
) -> ApiResult<Response> {
    act(s, caller, alarm_id, headers, body, true).await
}

/// Most operations one export answers.
pub const MAX_EXPORT: i64 = 100_000;

/// `GET /api/v1/export/labelled?since=&healthy=&limit=`: the operations of closed
/// alarms labelled with their finding, and healthy operations of the same doors, as
/// JSON Lines (one operation per line: the dataset format `doorwatch train` reads).
/// Headers `X-Doorwatch-Alarms`, `X-Doorwatch-Without-Samples` (left out: stored without
/// samples) and `X-Doorwatch-Truncated` say what the set holds.
pub async fn export_labelled(
    State(s): AppState,
    Query(q): Query<Vec<(String, String)>>,
) -> ApiResult<Response> {
    let p = Params::new(q, &["since", "healthy", "limit"])?;
    let q = crate::store::export::LabelledQuery {
        since_ms: p.time("since")?,
        healthy_per_alarm: p.int("healthy", 0, 10_000)?.unwrap_or(20) as usize,
        limit: p.int("limit", 1, MAX_EXPORT)?.unwrap_or(10_000) as usize,
    };
    let set = blocking(move || s.store.labelled(&q)).await?;
    let mut body = String::new();
    for op in &set.operations {
        body.push_str(&doorwatch::dataset::operation_to_json(op));
        body.push('\n');
    }
    Ok((
        [
            (
                axum::http::header::CONTENT_TYPE,
                "application/x-ndjson".to_string(),
            ),
            (
                axum::http::HeaderName::from_static("x-doorwatch-alarms"),
                set.alarms.to_string(),
            ),
            (
                axum::http::HeaderName::from_static("x-doorwatch-without-samples"),
                set.without_samples.to_string(),
            ),
            (
                axum::http::HeaderName::from_static("x-doorwatch-truncated"),
                set.truncated.to_string(),
            ),
        ],
        body,
    )
        .into_response())
}
