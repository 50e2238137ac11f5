//! Diagnosis of a whole source straight from disk, on the library's batch driver (the
//! path of `doorwatch diagnose`): bounded reading, all cores, results in input order.

use doorwatch::Operation;
use doorwatch::batch::{self, BatchError, Event, Job, Sink, SourceUnits};
use doorwatch::dataset::{Cursor, DatasetError, ReadOptions, Source, Work};
use doorwatch::diagnose::{Diagnosis, DoorModel, Scratch};
use std::convert::Infallible;
use std::path::Path;

struct DiagnoseJob<'a>(&'a DoorModel);

impl Job for DiagnoseJob<'_> {
    type Scratch = Scratch;
    type Output = Diagnosis;

    fn scratch(&self) -> Scratch {
        Scratch::new()
    }

    fn process(&self, op: &Operation, scratch: &mut Scratch) -> Diagnosis {
        self.0.diagnose_with(op, scratch)
    }
}

/// Collects the diagnoses in order (with `OnError::Fail` nothing is skipped).
struct Collect(Vec<Diagnosis>);

impl Sink<Work, Diagnosis> for Collect {
    type Error = Infallible;

    fn unit(&mut self, _: &Work, events: Vec<Event<Diagnosis>>) -> Result<(), Infallible> {
        self.0.extend(events.into_iter().filter_map(|e| match e {
            Event::Output(d) => Some(d),
            Event::Skipped(_) => None,
        }));
        Ok(())
    }
}

/// The diagnoses of every operation of `path` (a dataset folder, a JSON Lines file or a
/// fleet archive), in its order; the first operation that cannot be read stops it.
pub fn diagnose_source(model: &DoorModel, path: &Path) -> Result<Vec<Diagnosis>, DatasetError> {
    let opts = ReadOptions::default();
    let source = Source::open(path, &opts)?;
    let mut units = SourceUnits::new(&source, &opts, Cursor::default())?;
    let mut sink = Collect(Vec::new());
    batch::run(
        &mut units,
        &DiagnoseJob(model),
        &mut sink,
        &batch::Options::default(),
    )
    .map_err(|e| match e {
        BatchError::Operation(e) | BatchError::Input(e) | BatchError::Options(e) => e,
        BatchError::Sink(never) => match never {},
    })?;
    Ok(sink.0)
}
