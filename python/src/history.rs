//! A history diagnosed with per-door state (the path of `doorwatch diagnose` on a
//! dataset whose operations carry `started_at`): each door's operations in time order,
//! each door judged against its own healthy reference, the maintenance events of the
//! dataset's `events.csv` applied; a model without a fleet calibration is calibrated
//! first from the history's commissioning operations, as the CLI's `--calibrate auto`.

use crate::errors::lib_err;
use crate::frame;
use doorwatch::batch::{self, BatchError, DoorUnit, DoorUnits, Event, Sink};
use doorwatch::dataset::{self, ReadOptions, Source};
use doorwatch::diagnose::DoorModel;
use doorwatch::door::{
    Fleet, HISTORY_COLUMNS, HistoryConfig, HistoryJob, HistoryOutput, calibrate_source, door_events,
};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::convert::Infallible;
use std::path::Path;

/// Collects the rows door by door (with `OnError::Fail` nothing is skipped).
#[derive(Default)]
struct Collect(Vec<HistoryOutput>);

impl Sink<DoorUnit, HistoryOutput> for Collect {
    type Error = Infallible;

    fn unit(&mut self, _: &DoorUnit, events: Vec<Event<HistoryOutput>>) -> Result<(), Infallible> {
        self.0.extend(events.into_iter().filter_map(|e| match e {
            Event::Output(o) => Some(o),
            Event::Skipped(_) => None,
        }));
        Ok(())
    }
}

/// Runs the history of the dataset folder `path`; returns its rows (door by door, each
/// door in time order) and whether the model was calibrated first.
pub fn run(
    model: &DoorModel,
    path: &Path,
    commissioning_ops: usize,
    calibrate: bool,
) -> PyResult<(Vec<HistoryOutput>, bool)> {
    let opts = ReadOptions::default();
    let source = Source::open(path, &opts).map_err(lib_err)?;
    let events_csv = source.path().join("events.csv");
    let events = if events_csv.is_file() {
        door_events(&dataset::read_events(&events_csv).map_err(lib_err)?)
    } else {
        Default::default()
    };
    let calibrated = if model.calibration().is_none() && calibrate {
        Some(
            calibrate_source(model, &source, &opts, commissioning_ops)
                .map_err(lib_err)?
                .model,
        )
    } else {
        None
    };
    let model = calibrated.as_ref().unwrap_or(model);
    let cfg = HistoryConfig {
        commissioning_ops,
        ..HistoryConfig::default()
    };
    let fleet = Fleet::new(model, cfg).map_err(lib_err)?;
    let job = HistoryJob::new(fleet, events);
    let mut units = DoorUnits::by_time(&source, &opts).map_err(lib_err)?;
    let mut sink = Collect::default();
    batch::run(
        &mut units,
        &job,
        &mut sink,
        &batch::Options { per_thread: 256 },
    )
    .map_err(|e| match e {
        BatchError::Operation(e) | BatchError::Input(e) | BatchError::Options(e) => lib_err(e),
        BatchError::Sink(never) => match never {},
    })?;
    Ok((sink.0, calibrated.is_some()))
}

/// The rows of a history diagnosed with per-door state.
#[pyclass(module = "doorwatch", frozen)]
pub struct History {
    pub(crate) rows: Vec<HistoryOutput>,
    /// Whether the model was calibrated from the history first.
    #[pyo3(get)]
    calibrated: bool,
}

impl History {
    pub(crate) fn new(rows: Vec<HistoryOutput>, calibrated: bool) -> Self {
        History { rows, calibrated }
    }

    fn dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let ds: Vec<_> = self.rows.iter().map(|o| o.diagnosis.clone()).collect();
        let out = frame::columns(py, &ds)?;
        let text =
            |f: &dyn Fn(&HistoryOutput) -> String| self.rows.iter().map(f).collect::<Vec<String>>();
        let num = |f: &dyn Fn(&HistoryOutput) -> Option<f64>| {
            PyArray1::from_vec(
                py,
                self.rows.iter().map(|o| f(o).unwrap_or(f64::NAN)).collect(),
            )
        };
        out.set_item(
            "started_at",
            text(&|o| o.started_at.map(dataset::format_time).unwrap_or_default()),
        )?;
        out.set_item(
            "door_state",
            text(&|o| o.report.door_state.as_str().to_string()),
        )?;
        out.set_item(
            "operations_in_reference",
            num(&|o| Some(f64::from(o.report.operations_in_reference))),
        )?;
        out.set_item("health_index", num(&|o| o.report.health_index))?;
        out.set_item("trend", num(&|o| o.report.trend))?;
        out.set_item("ops_to_limit", num(&|o| o.report.ops_to_limit))?;
        out.set_item("days_to_limit", num(&|o| o.report.days_to_limit))?;
        out.set_item("days_lo", num(&|o| o.report.days_lo))?;
        out.set_item("days_hi", num(&|o| o.report.days_hi))?;
        Ok(out)
    }
}

#[pymethods]
impl History {
    fn __len__(&self) -> usize {
        self.rows.len()
    }

    /// The CSV column names of `doorwatch diagnose` on a history.
    #[staticmethod]
    fn columns() -> Vec<String> {
        let mut c = frame::column_names();
        c.extend(HISTORY_COLUMNS.iter().map(|s| s.to_string()));
        c
    }

    /// The columns as a dict (numpy float64 arrays, NaN for empty; lists of str).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.dict(py)
    }

    /// A pandas DataFrame with the columns of `doorwatch diagnose --format csv` on a
    /// history.
    fn to_pandas<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let pd = py.import("pandas")?;
        pd.getattr("DataFrame")?.call1((self.dict(py)?,))
    }

    /// A pyarrow Table with the same columns.
    fn to_arrow<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let pa = py.import("pyarrow")?;
        pa.getattr("table")?.call1((self.dict(py)?,))
    }

    fn __repr__(&self) -> String {
        format!(
            "History({} rows{})",
            self.rows.len(),
            if self.calibrated {
                ", calibrated first"
            } else {
                ""
            }
        )
    }
}
