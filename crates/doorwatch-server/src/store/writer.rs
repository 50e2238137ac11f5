//! The writer thread and its group commit. Requests queue on a channel; the thread takes
//! every request waiting at that moment (at most `max_batch`) into one transaction — one
//! fsync for the whole batch — and answers each request only after that transaction has
//! committed. A failed transaction is rolled back whole (nothing acknowledged, nothing
//! half-written); its requests are then written one by one, so that one bad request
//! does not fail the others — it alone is answered with its [`BatchError`].
//!
//! The thread knows nothing of SQL: it is handed the function that writes one batch
//! ([`super::write::write_batch`] for SQLite), which runs the batch's jobs in order
//! with [`write_jobs`].

use super::codec::StoredSamples;
use super::error::{BatchError, StoreError};
use super::rejected::NewRejected;
use super::views::{AlarmRecord, EventRecord, NewEvent, Origin, Written};
use doorwatch::Operation;
use doorwatch::diagnose::Diagnosis;
use doorwatch::door::Estimated;
use doorwatch::door::alarm::AlarmAction;
use std::path::Path;
use std::sync::atomic::{AtomicI64, Ordering};
use std::sync::{Arc, Mutex, mpsc};
use std::thread::JoinHandle;

/// How an operation is judged: already diagnosed (stateless), or estimated and to be
/// judged with its door's state in the transaction that stores it.
#[derive(Clone)]
pub enum Judgement {
    /// The diagnosis, made without door state.
    Done(Diagnosis),
    /// The estimation, to be finished with the door's state
    /// ([`doorwatch::door::Fleet::judge`]).
    Estimated(Estimated),
}

/// What one queued write does.
pub(crate) enum Work {
    /// Store an operation (and advance its door's state).
    Operation(OperationWork),
    /// Store a maintenance event (and re-commission the door).
    Event(NewEvent),
    /// Acknowledge or close an alarm.
    Alarm(AlarmWork),
    /// Delete old rows (retention).
    Prune(super::prune::Prune),
    /// Store a dead letter.
    Rejected(NewRejected),
}

/// An operation to store, as queued ([`Work::Operation`]).
pub(crate) struct OperationWork {
    /// The operation.
    pub(crate) op: Arc<Operation>,
    /// Cloned by the writer for each try (a failed group commit is retried job by job);
    /// boxed, an estimate is large.
    pub(crate) judgement: Option<Box<Judgement>>,
    /// Where it came from.
    pub(crate) origin: Origin,
    /// Its samples, encoded by the submitter (`--keep-samples`), else `None`.
    pub(crate) samples: Option<StoredSamples>,
}

/// A maintainer's action on an alarm, as queued ([`Work::Alarm`]).
pub(crate) struct AlarmWork {
    /// The alarm.
    pub(crate) alarm_id: i64,
    /// Acknowledge, or close with a finding.
    pub(crate) action: AlarmAction,
    /// The maintainer's note (stored at closing).
    pub(crate) note: Option<String>,
    /// Who acts.
    pub(crate) by: Option<String>,
}

/// The answer to one write.
#[derive(Debug)]
pub enum Reply {
    /// An operation stored (or found stored).
    Operation(Box<Written>),
    /// An event stored.
    Event(EventRecord),
    /// An alarm after the change.
    Alarm(Box<AlarmRecord>),
    /// What a retention step deleted.
    Pruned(super::prune::Pruned),
    /// A dead letter stored, with its `rejected_id`.
    Rejected(i64),
}

/// One queued write and where to send the answer.
pub(crate) struct WriteJob {
    pub(crate) work: Work,
    reply: tokio::sync::oneshot::Sender<Result<Reply, StoreError>>,
}

/// The answer for each job of a batch (in order), and the newest `seq` written.
pub(crate) type BatchResult = (Vec<Result<Reply, StoreError>>, Option<i64>);

/// What writing one job gives: its answer, or the error that fails the whole batch.
pub(crate) type JobResult = Result<Result<Reply, StoreError>, BatchError>;

/// Writes every job of `batch` in order with `write` (the backend's write of one job,
/// in its open transaction): the answer of each, and the `seq` of the newest operation
/// written (not found stored). The first [`BatchError`] fails the whole batch.
pub(crate) fn write_jobs(
    batch: &[WriteJob],
    mut write: impl FnMut(&Work) -> JobResult,
) -> Result<BatchResult, BatchError> {
    let mut results = Vec::with_capacity(batch.len());
    let mut newest = None;
    for job in batch {
        let r = write(&job.work)?;
        if let Ok(Reply::Operation(w)) = &r
            && !w.duplicate
        {
            newest = Some(w.seq);
        }
        results.push(r);
    }
    Ok((results, newest))
}

/// The receiving end of one write: resolves after its transaction committed or failed.
pub type Answer = tokio::sync::oneshot::Receiver<Result<Reply, StoreError>>;

/// The writer thread, its queue and its counters.
pub(crate) struct Writer {
    jobs: Mutex<Option<mpsc::SyncSender<WriteJob>>>,
    queue: usize,
    thread: Mutex<Option<JoinHandle<()>>>,
    last_seq: Arc<AtomicI64>,
    commits: Arc<AtomicI64>,
}

impl Writer {
    /// Starts the thread. `last_seq`: the newest stored `seq` (0 when empty); `queue`:
    /// the most jobs waiting (more are answered [`StoreError::Busy`]); `write`: writes
    /// and commits one batch.
    pub(crate) fn spawn<F>(
        path: &Path,
        last_seq: i64,
        max_batch: usize,
        queue: usize,
        write: F,
    ) -> Result<Writer, StoreError>
    where
        F: FnMut(&mut [WriteJob]) -> Result<BatchResult, BatchError> + Send + 'static,
    {
        let last_seq = Arc::new(AtomicI64::new(last_seq));
        let commits = Arc::new(AtomicI64::new(0));
        let queue = queue.max(1);
        let (tx, rx) = mpsc::sync_channel::<WriteJob>(queue);
        let thread = {
            let last_seq = last_seq.clone();
            let commits = commits.clone();
            std::thread::Builder::new()
                .name("doorwatch-db-writer".into())
                .spawn(move || group_commit(rx, max_batch.max(1), write, &last_seq, &commits))
                .map_err(|source| StoreError::Spawn {
                    path: path.to_path_buf(),
                    source,
                })?
        };
        Ok(Writer {
            jobs: Mutex::new(Some(tx)),
            queue,
            thread: Mutex::new(Some(thread)),
            last_seq,
            commits,
        })
    }

    /// The `seq` of the newest committed operation.
    pub(crate) fn last_seq(&self) -> i64 {
        self.last_seq.load(Ordering::Acquire)
    }

    /// The number of group commits so far.
    pub(crate) fn commits(&self) -> i64 {
        self.commits.load(Ordering::Relaxed)
    }

    /// Queues one write; answered [`StoreError::Busy`] at once if the queue is full.
    pub(crate) fn submit(&self, work: Work) -> Answer {
        let (reply, rx) = tokio::sync::oneshot::channel();
        let job = WriteJob { work, reply };
        let guard = self.jobs.lock().unwrap_or_else(|p| p.into_inner());
        match guard.as_ref() {
            Some(tx) => match tx.try_send(job) {
                Ok(()) => {}
                Err(mpsc::TrySendError::Full(job)) => {
                    let _ = job.reply.send(Err(StoreError::Busy { queue: self.queue }));
                }
                Err(mpsc::TrySendError::Disconnected(job)) => {
                    let _ = job.reply.send(Err(StoreError::WriterGone));
                }
            },
            None => {
                let _ = job.reply.send(Err(StoreError::WriterGone));
            }
        }
        rx
    }

    /// Stops accepting writes, lets the thread finish what is queued, and waits for it.
    pub(crate) fn close(&self) {
        self.jobs.lock().unwrap_or_else(|p| p.into_inner()).take();
        if let Some(h) = self.thread.lock().unwrap_or_else(|p| p.into_inner()).take() {
            let _ = h.join();
        }
    }
}

/// The thread's loop: take every job waiting, write them in one transaction, then answer
/// each.
fn group_commit<F>(
    rx: mpsc::Receiver<WriteJob>,
    max_batch: usize,
    mut write: F,
    last_seq: &AtomicI64,
    commits: &AtomicI64,
) where
    F: FnMut(&mut [WriteJob]) -> Result<BatchResult, BatchError>,
{
    // A committed transaction: count it and publish its newest seq.
    let committed = |newest: Option<i64>| {
        commits.fetch_add(1, Ordering::Relaxed);
        if let Some(seq) = newest {
            last_seq.fetch_max(seq, Ordering::AcqRel);
        }
    };
    while let Ok(first) = rx.recv() {
        let mut batch = vec![first];
        while batch.len() < max_batch {
            match rx.try_recv() {
                Ok(j) => batch.push(j),
                Err(_) => break,
            }
        }
        match write(&mut batch) {
            Ok((results, newest)) => {
                committed(newest);
                tracing::debug!(batch = batch.len(), "group commit");
                for (job, res) in batch.into_iter().zip(results) {
                    let _ = job.reply.send(res);
                }
            }
            Err(e) if batch.len() > 1 => {
                // One bad job must not fail the others: write each alone.
                tracing::warn!(error = %e, batch = batch.len(), "group commit failed; writing its jobs one by one");
                for mut job in batch {
                    let res = match write(std::slice::from_mut(&mut job)) {
                        Ok((mut results, newest)) => {
                            committed(newest);
                            results.pop().unwrap_or(Err(StoreError::WriterGone))
                        }
                        Err(e) => failed(e, 1),
                    };
                    let _ = job.reply.send(res);
                }
            }
            Err(e) => {
                if let Some(job) = batch.pop() {
                    let _ = job.reply.send(failed(e, 1));
                }
            }
        }
    }
}

/// The answer of a job whose transaction (of `operations` jobs) failed.
fn failed(e: BatchError, operations: usize) -> Result<Reply, StoreError> {
    tracing::error!(error = %e, operations, "transaction failed; rolled back");
    Err(StoreError::Batch {
        operations,
        cause: Arc::new(e),
    })
}

#[cfg(test)]
impl Work {
    /// A stateless operation write from HTTP (tests).
    pub(crate) fn operation(op: Operation, d: Diagnosis) -> Work {
        Work::Operation(OperationWork {
            op: Arc::new(op),
            judgement: Some(Box::new(Judgement::Done(d))),
            origin: Origin::Http,
            samples: None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fake::FakeDiagnoser;
    use crate::store::testutil::op;
    use doorwatch::diagnose::Diagnoser;

    #[test]
    fn a_failed_batch_answers_every_job_with_one_shared_cause() {
        let writer = Writer::spawn(
            Path::new("x.sqlite"),
            0,
            64,
            64,
            |batch: &mut [WriteJob]| {
                Err(BatchError::Corrupt {
                    path: "x.sqlite".into(),
                    what: format!("{} jobs", batch.len()),
                    message: "refused by the test".into(),
                })
            },
        )
        .expect("spawn");
        let f = FakeDiagnoser::default();
        let answers: Vec<_> = (0..5)
            .map(|k| {
                let o = op(&k.to_string());
                let d = f.diagnose(&o);
                writer.submit(Work::operation(o, d))
            })
            .collect();
        let mut causes = Vec::new();
        for a in answers {
            match a.blocking_recv().expect("answered") {
                Err(StoreError::Batch { operations, cause }) => {
                    assert!((1..=5).contains(&operations));
                    assert!(matches!(*cause, BatchError::Corrupt { .. }));
                    causes.push(cause);
                }
                other => panic!("expected a batch error, got {other:?}"),
            }
        }
        let e = StoreError::Batch {
            operations: 2,
            cause: causes[0].clone(),
        };
        assert!(
            e.to_string().starts_with(
                "group commit of 2 operation(s) rolled back: database x.sqlite: stored row"
            ),
            "{e}"
        );
        assert_eq!(writer.commits(), 0);
        assert_eq!(writer.last_seq(), 0);
        writer.close();
        let late = op("late");
        let d = f.diagnose(&late);
        let gone = writer.submit(Work::operation(late, d)).blocking_recv();
        assert!(matches!(gone, Ok(Err(StoreError::WriterGone))));
    }

    #[test]
    fn write_jobs_answers_each_job_in_order_and_keeps_the_newest_new_seq() {
        let f = FakeDiagnoser::default();
        let batch: Vec<WriteJob> = (0..4)
            .map(|k| {
                let o = op(&k.to_string());
                let d = f.diagnose(&o);
                let (reply, _rx) = tokio::sync::oneshot::channel();
                WriteJob {
                    work: Work::operation(o, d),
                    reply,
                }
            })
            .collect();
        // Jobs 0 and 1 are written (seq 10, 11), job 2 is found stored (seq 3), job 3
        // is refused: the newest written is 11, not the duplicate's 3.
        let mut seen = Vec::new();
        let (results, newest) = write_jobs(&batch, |work| {
            let Work::Operation(w) = work else {
                panic!("only operations are queued")
            };
            let id = w.op.operation_id.clone();
            seen.push(id.clone());
            let (seq, duplicate) = match id.as_str() {
                "0" => (10, false),
                "1" => (11, false),
                "2" => (3, true),
                _ => return Ok(Err(StoreError::NotFound { what: id })),
            };
            Ok(Ok(Reply::Operation(Box::new(Written {
                seq,
                received_ms: 0,
                duplicate,
                diagnosis: f.diagnose(&w.op),
                door: None,
                alarm_id: None,
                late: false,
            }))))
        })
        .expect("no batch error");
        assert_eq!(seen, ["0", "1", "2", "3"]);
        assert_eq!(results.len(), 4);
        assert!(matches!(&results[3], Err(StoreError::NotFound { what }) if what == "3"));
        assert_eq!(newest, Some(11));
        // A batch error stops at the job that raised it.
        let mut tried = 0;
        let failed = write_jobs(&batch, |_| {
            tried += 1;
            Err(BatchError::Corrupt {
                path: "x.sqlite".into(),
                what: "job".into(),
                message: "refused by the test".into(),
            })
        });
        assert!(matches!(failed, Err(BatchError::Corrupt { .. })));
        assert_eq!(tried, 1);
    }

    fn id_of(job: &WriteJob) -> String {
        match &job.work {
            Work::Operation(w) => w.op.operation_id.clone(),
            _ => String::new(),
        }
    }

    #[test]
    fn one_bad_job_does_not_fail_the_others_of_its_batch() {
        // A batch holding job "3" fails; the others succeed, alone or together. The
        // answers are markers (`NotFound { what: id }`) routed back to each job.
        let writer = Writer::spawn(
            Path::new("x.sqlite"),
            0,
            64,
            64,
            |batch: &mut [WriteJob]| {
                if batch.iter().any(|j| id_of(j) == "3") {
                    return Err(BatchError::Corrupt {
                        path: "x.sqlite".into(),
                        what: "job 3".into(),
                        message: "refused by the test".into(),
                    });
                }
                let results = batch
                    .iter()
                    .map(|j| Err(StoreError::NotFound { what: id_of(j) }))
                    .collect();
                Ok((results, None))
            },
        )
        .expect("spawn");
        let f = FakeDiagnoser::default();
        let answers: Vec<_> = (0..8)
            .map(|k| {
                let o = op(&k.to_string());
                let d = f.diagnose(&o);
                writer.submit(Work::operation(o, d))
            })
            .collect();
        for (k, a) in answers.into_iter().enumerate() {
            match a.blocking_recv().expect("answered") {
                Err(StoreError::NotFound { what }) => {
                    assert_ne!(k, 3);
                    assert_eq!(what, k.to_string(), "each job gets its own answer");
                }
                Err(StoreError::Batch { operations, .. }) => {
                    assert_eq!((k, operations), (3, 1), "only the bad job fails, alone");
                }
                other => panic!("job {k}: {other:?}"),
            }
        }
        writer.close();
    }

    #[test]
    fn a_full_queue_answers_busy_at_once_and_the_queued_jobs_are_still_written() {
        let (entered_tx, entered_rx) = mpsc::channel::<()>();
        let (go_tx, go_rx) = mpsc::channel::<()>();
        let go_rx = Mutex::new(go_rx);
        // The writer takes one job, signals, and blocks until told to go on; the queue
        // (capacity 2) then fills.
        let writer = Writer::spawn(Path::new("x.sqlite"), 0, 1, 2, move |batch| {
            let _ = entered_tx.send(());
            let _ = go_rx.lock().expect("lock").recv();
            let results = batch
                .iter()
                .map(|_| {
                    Err(StoreError::NotFound {
                        what: "written".into(),
                    })
                })
                .collect();
            Ok((results, None))
        })
        .expect("spawn");
        let f = FakeDiagnoser::default();
        let mut submit = |k: usize| {
            let o = op(&k.to_string());
            let d = f.diagnose(&o);
            writer.submit(Work::operation(o, d))
        };
        let first = submit(0);
        entered_rx
            .recv_timeout(std::time::Duration::from_secs(10))
            .expect("the writer took the first job");
        let queued: Vec<_> = (1..=2).map(&mut submit).collect();
        let mut refused = submit(3);
        match refused.try_recv() {
            Ok(Err(StoreError::Busy { queue })) => assert_eq!(queue, 2),
            other => panic!("expected Busy at once, got {other:?}"),
        }
        assert_eq!(
            StoreError::Busy { queue: 2 }.to_string(),
            "the database writer has 2 writes waiting (its queue is full); retry later"
        );
        for _ in 0..3 {
            go_tx.send(()).expect("go");
        }
        for a in std::iter::once(first).chain(queued) {
            // Answered by the (test) batch writer, not refused.
            assert!(matches!(
                a.blocking_recv(),
                Ok(Err(StoreError::NotFound { what })) if what == "written"
            ));
        }
        drop(go_tx);
        writer.close();
    }
}
