//! A history through the batch driver: [`HistoryJob`] runs each door's operations in
//! time order on one worker with the door's state ([`crate::batch::DoorUnits::by_time`]
//! hands out one unit per door), and [`calibrate_source`] is the first pass that fits
//! the fleet calibration from every door's commissioning operations.

use super::history::{DoorEvent, DoorHistory, calibrate, calibration_row};
use super::state::DoorReport;
use super::{Fleet, Observation};
use crate::Operation;
use crate::batch::{self, DoorUnit, DoorUnits, Event, Job, Sink};
use crate::dataset::{self, DatasetError, EventKind, ReadOptions, Source};
use crate::diagnose::{DiagnoseError, Diagnosis, DoorModel, DoorSeries, Scratch};
use std::collections::HashMap;

/// Unix seconds of a timestamp.
pub fn unix_seconds(t: jiff::Timestamp) -> f64 {
    t.as_millisecond() as f64 / 1000.0 + f64::from(t.subsec_nanosecond() % 1_000_000) * 1e-9
}

/// When and in what conditions `op` happened, from its own fields.
pub fn observation(op: &Operation) -> Observation {
    Observation {
        t: op.started_at.map(unix_seconds),
        ambient_c: op.ambient_c.filter(|v| v.is_finite()),
    }
}

/// The maintenance events of a file, per door, as the door histories use them.
pub fn door_events(events: &[dataset::Event]) -> HashMap<String, Vec<DoorEvent>> {
    let mut m: HashMap<String, Vec<DoorEvent>> = HashMap::new();
    for e in events {
        m.entry(e.door_id.clone()).or_default().push(DoorEvent {
            t: unix_seconds(e.at),
            recommission: matches!(e.kind, EventKind::Maintenance | EventKind::Replacement),
            kind: e.kind.as_str().to_string(),
        });
    }
    m
}

/// One diagnosed operation of a history.
#[derive(Debug, Clone, PartialEq)]
pub struct HistoryOutput {
    /// The diagnosis.
    pub diagnosis: Diagnosis,
    /// What the door's state says.
    pub report: DoorReport,
    /// The operation's start.
    pub started_at: Option<jiff::Timestamp>,
    /// Events applied just before the operation.
    pub events: Vec<String>,
}

/// The columns a history's row adds after [`Diagnosis::csv_columns`] (the CSV of
/// `doorwatch diagnose` on a history; the Python package's history DataFrame).
pub const HISTORY_COLUMNS: [&str; 9] = [
    "started_at",
    "door_state",
    "operations_in_reference",
    "health_index",
    "trend",
    "ops_to_limit",
    "days_to_limit",
    "days_lo",
    "days_hi",
];

/// The per-door diagnosis of a history, as a batch [`Job`]. Its scratch keeps the
/// state of every door its worker has seen: give it one unit per door
/// ([`DoorUnits::by_time`]), so that a door's operations meet one state in order.
pub struct HistoryJob<'m> {
    fleet: Fleet<'m>,
    events: HashMap<String, Vec<DoorEvent>>,
}

impl<'m> HistoryJob<'m> {
    /// A job over `fleet` with the doors' events.
    pub fn new(fleet: Fleet<'m>, events: HashMap<String, Vec<DoorEvent>>) -> Self {
        Self { fleet, events }
    }

    /// The prepared model.
    pub fn fleet(&self) -> &Fleet<'m> {
        &self.fleet
    }
}

/// Per-worker memory of [`HistoryJob`]: diagnosis buffers and the doors' histories.
#[derive(Debug, Default)]
pub struct HistoryScratch {
    diag: Scratch,
    doors: HashMap<String, DoorHistory>,
}

impl Job for HistoryJob<'_> {
    type Scratch = HistoryScratch;
    type Output = HistoryOutput;

    fn scratch(&self) -> HistoryScratch {
        HistoryScratch::default()
    }

    fn process(&self, op: &Operation, s: &mut HistoryScratch) -> HistoryOutput {
        let h = s.doors.entry(op.door_id.clone()).or_insert_with(|| {
            DoorHistory::new(
                &op.door_id,
                self.events.get(&op.door_id).cloned().unwrap_or_default(),
            )
        });
        let (diagnosis, report, events) = h.step(&self.fleet, op, observation(op), &mut s.diag);
        HistoryOutput {
            diagnosis,
            report,
            started_at: op.started_at,
            events,
        }
    }
}

/// Errors of [`calibrate_source`].
#[derive(Debug, thiserror::Error)]
pub enum CalibrateError {
    /// Reading the history failed.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// The calibration cannot be fitted.
    #[error(transparent)]
    Diagnose(#[from] DiagnoseError),
}

struct CalibrationJob<'m> {
    model: &'m DoorModel,
}

impl Job for CalibrationJob<'_> {
    type Scratch = Scratch;
    type Output = (Option<f64>, Result<[f64; 6], String>);
    fn scratch(&self) -> Scratch {
        Scratch::new()
    }
    fn process(&self, op: &Operation, s: &mut Scratch) -> Self::Output {
        (
            op.ambient_c.filter(|v| v.is_finite()),
            calibration_row(self.model, op, s),
        )
    }
}

#[derive(Default)]
struct Collect {
    series: Vec<DoorSeries>,
    failed: usize,
}

impl Sink<DoorUnit, (Option<f64>, Result<[f64; 6], String>)> for Collect {
    type Error = std::convert::Infallible;
    fn unit(
        &mut self,
        unit: &DoorUnit,
        events: Vec<Event<(Option<f64>, Result<[f64; 6], String>)>>,
    ) -> Result<(), Self::Error> {
        let DoorUnit::Door { door_id, .. } = unit else {
            return Ok(());
        };
        let mut rows = Vec::new();
        for e in events {
            match e {
                Event::Output((t, Ok(z))) => rows.push((t, z)),
                _ => self.failed += 1,
            }
        }
        self.series.push(DoorSeries {
            door_id: door_id.clone(),
            rows,
        });
        Ok(())
    }
}

/// What the first pass did.
#[derive(Debug)]
pub struct Calibrated {
    /// The model with its calibration.
    pub model: DoorModel,
    /// Operations that could not be used (unreadable or not estimable).
    pub failed: usize,
}

/// Fits the fleet calibration of `model` from the first `per_door` operations (in time
/// order) of every door of the history `src` (a dataset folder).
pub fn calibrate_source(
    model: &DoorModel,
    src: &Source,
    opts: &ReadOptions,
    per_door: usize,
) -> Result<Calibrated, CalibrateError> {
    let mut units = DoorUnits::by_time(src, opts)?.first(per_door);
    let mut sink = Collect::default();
    let job = CalibrationJob { model };
    let run = batch::run(
        &mut units,
        &job,
        &mut sink,
        &batch::Options {
            per_thread: (per_door as u64).max(8),
        },
    );
    match run {
        Ok(_) => {}
        Err(batch::BatchError::Operation(e) | batch::BatchError::Input(e)) => return Err(e.into()),
        Err(batch::BatchError::Options(e)) => return Err(e.into()),
        Err(batch::BatchError::Sink(e)) => match e {},
    }
    let name = src.path().display().to_string();
    let model = calibrate(model, &sink.series, &name)?;
    Ok(Calibrated {
        model,
        failed: sink.failed,
    })
}
