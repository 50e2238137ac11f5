//! The batch driver: runs a per-operation [`Job`] over a stream of [`Units`] on all
//! cores, and hands the structured results to a sequential [`Sink`] in input order.
//!
//! The split follows ripgrep's parallel walker and `Sink`: the expensive part (reading
//! and processing operations) runs in parallel, the part that must see results in order
//! (printing, journals, accumulating statistics, any state carried from one result to
//! the next) runs on one thread, behind `&mut self`.
//!
//! - A [`Units`] stream hands out *units* of parallel work in order: [`SourceUnits`]
//!   gives the units of a [`Source`] (a folder entry, a JSON Lines line, a Parquet row
//!   group, the operations a folder left out when opened), resumable from a
//!   [`Cursor`]; [`DoorUnits`] gives one unit per door of a dataset folder (the door's
//!   operations in manifest order, doors in order of first appearance). A unit's
//!   operations are read and processed in order by one worker; different units run in
//!   parallel.
//! - The [`Job`] turns one operation into a structured value ([`Job::Output`]) with the
//!   worker's own scratch. Jobs are defined by their callers (diagnosis, estimation):
//!   the driver knows nothing of them.
//! - The [`Sink`] receives, unit by unit in input order, the outputs and the operations
//!   left out ([`Event`]); after each round, [`Sink::round`] (progress, checkpoints).
//!
//! # Memory
//!
//! Work is read and processed in rounds of a few operations per worker thread
//! ([`Options::per_thread`], weighted by [`Units::weight`]): each worker reads a unit
//! into its own reusable buffers and processes it at once; the round's results are
//! handed to the sink in order before the round after next is read. Memory is therefore
//! bounded by the largest unit (an operation, a Parquet row group) times the number of
//! threads plus the results of two rounds, whatever the size of the input. The next
//! round is read while the current one is processed.
//!
//! # Errors
//!
//! With [`OnError::Fail`](crate::dataset::OnError::Fail), the first operation that
//! cannot be read stops the run with [`BatchError::Operation`]: the sink has then seen
//! every unit before the one that holds it, and nothing after. A stream that cannot
//! hand out its next unit (an I/O error) gives [`BatchError::Input`] after the units
//! read before it are delivered. With `Skip`, bad operations reach the sink as
//! [`Event::Skipped`] and are counted in [`Stats::skipped`].

mod doors;
mod units;

pub use doors::{DoorUnit, DoorUnits};
pub use units::{SourceReader, SourceUnits};

use crate::Operation;
use crate::dataset::{DatasetError, Skipped};
use rayon::prelude::*;
use std::sync::Mutex;

/// A stream of units of parallel work, handed out in order.
pub trait Units: Send {
    /// One unit: read and processed by one worker, its operations in order.
    type Unit: Send + Sync;
    /// What reads a unit's operations (shared by the workers).
    type Reader: UnitReader<Self::Unit>;
    /// The reader of this stream's units.
    fn reader(&self) -> Self::Reader;
    /// The next unit, `None` at the end, or an error of the stream itself.
    fn next_unit(&mut self) -> Option<Result<Self::Unit, DatasetError>>;
    /// The unit's cost, to size the rounds: 1 per operation of a dataset folder (the
    /// default); a unit that costs more to read counts more.
    fn weight(&self, unit: &Self::Unit) -> u64 {
        let _ = unit;
        1
    }
    /// Gives a unit back once its results are delivered (buffers for reuse).
    fn recycle(&mut self, unit: Self::Unit) {
        drop(unit);
    }
}

/// Reads the operations of a unit.
pub trait UnitReader<U>: Sync {
    /// Per-worker reading buffers (the steady state does not allocate).
    type Scratch: Send + Default;
    /// Reads `unit`, handing each of its operations to `each` in order: `Ok` with the
    /// operation, or `Err` with one left out (skip mode). An error stops the run.
    fn read(
        &self,
        unit: &U,
        scratch: &mut Self::Scratch,
        each: &mut dyn FnMut(Result<&Operation, Skipped>),
    ) -> Result<(), DatasetError>;
}

/// What a run does with each operation.
pub trait Job: Sync {
    /// Per-worker working memory (one per thread, reused).
    type Scratch: Send;
    /// The structured result of one operation.
    type Output: Send;
    /// A fresh scratch.
    fn scratch(&self) -> Self::Scratch;
    /// The result of one operation.
    fn process(&self, op: &Operation, scratch: &mut Self::Scratch) -> Self::Output;
}

/// One result of a unit, in the unit's order.
#[derive(Debug)]
pub enum Event<O> {
    /// The job's output for one operation.
    Output(O),
    /// An operation left out (skip mode), with its error.
    Skipped(Skipped),
}

/// Receives the results, unit by unit, in input order, on one thread.
pub trait Sink<U, O> {
    /// The sink's own error (stops the run).
    type Error;
    /// The results of `unit`, in order.
    fn unit(&mut self, unit: &U, events: Vec<Event<O>>) -> Result<(), Self::Error>;
    /// Called after every round (every unit of it delivered): progress, checkpoints.
    fn round(&mut self) -> Result<(), Self::Error> {
        Ok(())
    }
}

/// Settings of [`run`].
#[derive(Debug, Clone, Copy)]
pub struct Options {
    /// Operations per worker thread in a round (by [`Units::weight`]): more gives the
    /// workers more to balance, fewer bounds memory tighter.
    pub per_thread: u64,
}

impl Default for Options {
    fn default() -> Self {
        Self { per_thread: 8 }
    }
}

impl Options {
    /// Checks the settings.
    pub fn check(&self) -> Result<(), DatasetError> {
        if self.per_thread == 0 {
            return Err(DatasetError::Invalid {
                context: "batch options".into(),
                message: "per_thread must be at least 1".into(),
            });
        }
        Ok(())
    }
}

/// Counts of a run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Stats {
    /// Units delivered to the sink.
    pub units: u64,
    /// Operations processed (outputs delivered).
    pub operations: u64,
    /// Operations left out (skip mode).
    pub skipped: u64,
    /// Rounds.
    pub rounds: u64,
    /// The most units in one round.
    pub max_round: usize,
}

/// Errors of [`run`].
#[derive(Debug, thiserror::Error)]
pub enum BatchError<E> {
    /// An operation could not be read (fail mode): the run stopped before its unit.
    #[error(transparent)]
    Operation(DatasetError),
    /// The stream could not hand out its next unit.
    #[error(transparent)]
    Input(DatasetError),
    /// The settings are not valid.
    #[error(transparent)]
    Options(DatasetError),
    /// The sink failed.
    #[error("{0}")]
    Sink(E),
}

/// The results of one unit.
struct Done<O> {
    events: Vec<Event<O>>,
    error: Option<DatasetError>,
}

/// Reads up to `target` weight of units.
fn read_round<S: Units>(units: &mut S, target: u64) -> Result<Vec<S::Unit>, DatasetError> {
    let mut round = Vec::new();
    let mut weight = 0u64;
    while weight < target {
        match units.next_unit() {
            None => break,
            Some(u) => {
                let u = u?;
                weight = weight.saturating_add(units.weight(&u).max(1));
                round.push(u);
            }
        }
    }
    Ok(round)
}

/// Runs `job` over every unit of `units` on the current rayon pool, handing the results
/// to `sink` in input order (see the [module docs](self)).
pub fn run<S, J, K>(
    units: &mut S,
    job: &J,
    sink: &mut K,
    opts: &Options,
) -> Result<Stats, BatchError<K::Error>>
where
    S: Units,
    J: Job,
    K: Sink<S::Unit, J::Output>,
{
    opts.check().map_err(BatchError::Options)?;
    let threads = rayon::current_num_threads().max(1);
    let target = opts.per_thread.saturating_mul(threads as u64);
    let reader = units.reader();
    type ReadScratch<S> = <<S as Units>::Reader as UnitReader<<S as Units>::Unit>>::Scratch;
    let scratches: Vec<Mutex<(ReadScratch<S>, J::Scratch)>> = (0..threads + 1)
        .map(|_| Mutex::new((Default::default(), job.scratch())))
        .collect();
    let process = |round: &[S::Unit]| -> Vec<Done<J::Output>> {
        round
            .par_iter()
            .map(|u| {
                let k = rayon::current_thread_index().map_or(threads, |i| i.min(threads));
                let mut guard = scratches[k]
                    .lock()
                    .unwrap_or_else(|poison| poison.into_inner());
                let (rs, js) = &mut *guard;
                let mut events = Vec::new();
                let r = reader.read(u, rs, &mut |r| match r {
                    Ok(op) => events.push(Event::Output(job.process(op, js))),
                    Err(s) => events.push(Event::Skipped(s)),
                });
                Done {
                    events,
                    error: r.err(),
                }
            })
            .collect()
    };

    let mut stats = Stats::default();
    let mut next = read_round(units, target).map_err(BatchError::Input)?;
    let mut next_err = None;
    while !next.is_empty() {
        let round = std::mem::take(&mut next);
        let (done, upcoming) = rayon::join(
            || process(&round),
            || {
                if next_err.is_some() {
                    return Ok(Vec::new());
                }
                read_round(units, target)
            },
        );
        match upcoming {
            Ok(v) => next = v,
            Err(e) => next_err = Some(e),
        }
        stats.rounds += 1;
        stats.max_round = stats.max_round.max(round.len());
        for (u, d) in round.iter().zip(done) {
            if let Some(e) = d.error {
                return Err(BatchError::Operation(e));
            }
            for e in &d.events {
                match e {
                    Event::Output(_) => stats.operations += 1,
                    Event::Skipped(_) => stats.skipped += 1,
                }
            }
            stats.units += 1;
            sink.unit(u, d.events).map_err(BatchError::Sink)?;
        }
        for u in round {
            units.recycle(u);
        }
        sink.round().map_err(BatchError::Sink)?;
        if next.is_empty()
            && let Some(e) = next_err.take()
        {
            return Err(BatchError::Input(e));
        }
    }
    Ok(stats)
}

#[cfg(test)]
mod tests;
