//! The fleet runner: streams any [`Source`] (a dataset folder, JSON Lines, a folder of
//! datasets, a Parquet archive) through a per-operation [`Job`] with the library's
//! batch driver ([`doorwatch::batch`]: all cores, bounded memory, results in input
//! order), formats each structured result as rows ([`Rows`]), shows a progress bar with
//! rate and ETA, and — with an output file — keeps a journal that lets an interrupted
//! run be resumed without redoing finished work. [`run_plain`] is the same driver for
//! the commands' in-memory outputs (a sink of their own, a progress bar, no journal).
//!
//! # Memory
//!
//! See [`doorwatch::batch`]: rounds of a few operations per worker thread; the round's
//! output rows (a few hundred bytes per operation) are written in source order before
//! the round after next is read, so memory is bounded by the largest operation (or
//! Parquet row group) times the number of threads, whatever the size of the input.
//!
//! # Output, journal and resuming
//!
//! With `--out FILE`, rows go to `FILE.partial` and a journal `FILE.journal` records
//! checkpoints: the position in the input ([`Cursor`]: dataset, operation / row group /
//! byte offset), the length of the output at that point and the counts so far, plus
//! every operation left out (with its error). A checkpoint is written every
//! `--checkpoint` seconds (and at the end), after the output has been flushed to disk
//! (`fdatasync`), so the journal never points past data that is not on disk. When the
//! run completes, `FILE.partial` is renamed to `FILE`, the operations left out are
//! listed again, and the journal is removed.
//!
//! `--resume` reads the journal, checks that the input and the settings are the same
//! (a fingerprint of both), truncates `FILE.partial` to the last checkpoint's length —
//! dropping rows written after it, which are then computed again — and goes on from the
//! checkpoint's position: nothing is lost and nothing is doubled. A torn last journal
//! line (the process killed while writing it) is ignored.
//!
//! Without `--out`, rows stream to standard output (no journal).
//!
//! The environment variable `DOORWATCH_FLEET_DELAY_MS` makes the runner sleep that long
//! after every round; it exists for the interruption tests.

use crate::cmd::common::{describe_skip, progress};
use anyhow::{Context, Result, bail};
use doorwatch::batch::{self, BatchError, Event, Job, SourceUnits};
use doorwatch::dataset::{
    Cursor, DatasetError, OnError, Part, ReadOptions, SizeHint, Source, Work,
};
use indicatif::{ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};
use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// `format` of the journal's first line.
const JOURNAL_FORMAT: &str = "doorwatch-fleet-journal";
/// Version of the journal layout.
const JOURNAL_VERSION: u32 = 1;

/// Counts of a run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Tally {
    /// Operations processed.
    pub operations: u64,
    /// Output rows written.
    pub rows: u64,
    /// Rows that report a failure (e.g. a stroke that cannot be estimated): written, with
    /// their reason.
    pub failed: u64,
    /// Operations left out because they could not be read (skip mode).
    pub skipped: u64,
}

impl Tally {
    fn add(&mut self, o: Tally) {
        self.operations += o.operations;
        self.rows += o.rows;
        self.failed += o.failed;
        self.skipped += o.skipped;
    }
}

/// How a fleet run writes the structured result of one operation (`O`, a job's
/// [`Job::Output`]) as rows.
pub trait Rows<O> {
    /// The first line(s) of the output (e.g. a CSV header, with its line end), or empty.
    /// `with_dataset`: the rows carry a leading `dataset` field (archives).
    fn header(&self, with_dataset: bool) -> String;
    /// Appends the rows of `result` to `out`; `dataset` is the archive member's name (for
    /// a leading `dataset` field) when the input is an archive. Returns the counts of the
    /// rows written (`operations` is counted by the runner).
    fn write(&self, result: &O, dataset: Option<&str>, out: &mut Vec<u8>) -> Tally;
    /// Everything that determines the output besides the input (settings, format,
    /// version), compared on `--resume`.
    fn fingerprint(&self) -> String;
}

/// Where the rows go and how.
#[derive(Debug, Clone)]
pub struct Output {
    /// `--out FILE`, or `None` for standard output.
    pub path: Option<PathBuf>,
    /// `--resume`: go on with an interrupted run of `path`.
    pub resume: bool,
    /// `--force`: replace an existing output (and discard an interrupted run).
    pub force: bool,
    /// Seconds between checkpoints.
    pub checkpoint: Duration,
}

/// The result of a run.
#[derive(Debug)]
pub struct Summary {
    /// Counts, earlier runs included.
    pub tally: Tally,
    /// Counts of earlier runs (resumed).
    pub earlier: Option<Tally>,
    /// The operations left out, with their errors (earlier runs included).
    pub skipped: Vec<String>,
    /// Wall-clock time of this run.
    pub elapsed: Duration,
}

/// The first line of a journal.
#[derive(Debug, Serialize, Deserialize, PartialEq)]
struct JournalHeader {
    format: String,
    version: u32,
    input: String,
    fingerprint: String,
    output_header_len: u64,
}

/// One journal line after the header.
#[derive(Debug, Serialize, Deserialize)]
#[serde(untagged)]
enum JournalLine {
    Checkpoint {
        seq: u64,
        cursor: Cursor,
        out_len: u64,
        tally: Tally,
    },
    Skip {
        seq: u64,
        skip: String,
    },
}

/// `FILE.partial` and `FILE.journal`.
fn side_paths(out: &Path) -> (PathBuf, PathBuf) {
    let name = out
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    (
        out.with_file_name(format!("{name}.partial")),
        out.with_file_name(format!("{name}.journal")),
    )
}

/// The state recovered from a journal.
struct Recovered {
    seq: u64,
    cursor: Cursor,
    out_len: u64,
    tally: Tally,
    skipped: Vec<String>,
    /// Bytes of the journal up to the end of its last complete line.
    journal_len: u64,
}

fn read_journal(path: &Path, want: &JournalHeader) -> Result<Recovered> {
    let mut text = Vec::new();
    File::open(path)
        .and_then(|mut f| f.read_to_end(&mut text))
        .with_context(|| format!("cannot read {}", path.display()))?;
    // Only complete lines count: a torn last line is ignored (and cut off).
    let complete = text.iter().rposition(|&c| c == b'\n').map_or(0, |p| p + 1);
    let mut lines = text[..complete]
        .split(|&c| c == b'\n')
        .filter(|l| !l.is_empty());
    let head: JournalHeader = lines
        .next()
        .and_then(|l| serde_json::from_slice(l).ok())
        .with_context(|| format!("{}: not a doorwatch fleet journal", path.display()))?;
    if head.format != JOURNAL_FORMAT || head.version != JOURNAL_VERSION {
        bail!(
            "{}: journal format {} version {}, this doorwatch writes {JOURNAL_FORMAT} version \
             {JOURNAL_VERSION}",
            path.display(),
            head.format,
            head.version
        );
    }
    if head.input != want.input {
        bail!(
            "{}: the interrupted run read {}, not {}: resume with the same input (or use \
             --force to start over)",
            path.display(),
            head.input,
            want.input
        );
    }
    if head.fingerprint != want.fingerprint {
        bail!(
            "{}: the interrupted run used other settings:\n  then: {}\n  now:  {}\nresume \
             with the same options (or use --force to start over)",
            path.display(),
            head.fingerprint,
            want.fingerprint
        );
    }
    let mut rec = Recovered {
        seq: 0,
        cursor: Cursor::default(),
        out_len: head.output_header_len,
        tally: Tally::default(),
        skipped: Vec::new(),
        journal_len: complete as u64,
    };
    let mut pending: Vec<(u64, String)> = Vec::new();
    for (k, l) in lines.enumerate() {
        let line: JournalLine = serde_json::from_slice(l).with_context(|| {
            format!("{}: line {} is not a journal record", path.display(), k + 2)
        })?;
        match line {
            JournalLine::Checkpoint {
                seq,
                cursor,
                out_len,
                tally,
            } => {
                rec.seq = seq;
                rec.cursor = cursor;
                rec.out_len = out_len;
                rec.tally = tally;
                rec.skipped
                    .extend(pending.drain(..).filter(|(s, _)| *s <= seq).map(|(_, m)| m));
            }
            JournalLine::Skip { seq, skip } => pending.push((seq, skip)),
        }
    }
    Ok(rec)
}

/// The output file, its journal, and their state.
struct Files {
    out: Box<dyn Write>,
    /// The file behind `out` (to flush to disk), when writing to a file.
    file: Option<File>,
    journal: Option<File>,
    out_len: u64,
    seq: u64,
    partial: Option<PathBuf>,
    journal_path: Option<PathBuf>,
}

impl Files {
    fn write(&mut self, bytes: &[u8]) -> Result<()> {
        self.out
            .write_all(bytes)
            .context("cannot write the output")?;
        self.out_len += bytes.len() as u64;
        Ok(())
    }

    fn journal_line(&mut self, line: &JournalLine) -> Result<()> {
        if let Some(j) = self.journal.as_mut() {
            let mut s = serde_json::to_string(line)?;
            s.push('\n');
            j.write_all(s.as_bytes())
                .context("cannot write the journal")?;
        }
        Ok(())
    }

    /// Flushes the output to disk, then records the checkpoint.
    fn checkpoint(&mut self, cursor: Cursor, tally: Tally) -> Result<()> {
        self.out.flush().context("cannot write the output")?;
        if let Some(f) = &self.file {
            f.sync_data().context("cannot flush the output to disk")?;
        }
        if self.journal.is_some() {
            self.seq += 1;
            let line = JournalLine::Checkpoint {
                seq: self.seq,
                cursor,
                out_len: self.out_len,
                tally,
            };
            self.journal_line(&line)?;
            if let Some(j) = &self.journal {
                j.sync_data().context("cannot flush the journal to disk")?;
            }
        }
        Ok(())
    }
}

/// Opens the output for a new or resumed run.
fn open_sink(
    out: &Output,
    header: &JournalHeader,
    csv_header: &str,
) -> Result<(Files, Option<Recovered>)> {
    let Some(path) = &out.path else {
        let mut s = Files {
            out: Box::new(std::io::BufWriter::with_capacity(
                1 << 16,
                std::io::stdout(),
            )),
            file: None,
            journal: None,
            out_len: 0,
            seq: 0,
            partial: None,
            journal_path: None,
        };
        s.write(csv_header.as_bytes())?;
        return Ok((s, None));
    };
    let (partial, jpath) = side_paths(path);
    if path.is_dir() {
        bail!(
            "{}: is a folder, expected an output file name",
            path.display()
        );
    }
    if out.resume {
        if !jpath.exists() {
            if path.exists() {
                bail!(
                    "{}: is complete (there is no journal {}): nothing to resume",
                    path.display(),
                    jpath.display()
                );
            }
            bail!(
                "--resume: no interrupted run of {} (no {})",
                path.display(),
                jpath.display()
            );
        }
        let rec = read_journal(&jpath, header)?;
        let f = OpenOptions::new()
            .read(true)
            .write(true)
            .open(&partial)
            .with_context(|| {
                format!(
                    "--resume: cannot open {} (the rows of the interrupted run)",
                    partial.display()
                )
            })?;
        let have = f.metadata()?.len();
        if have < rec.out_len {
            bail!(
                "{}: has {have} bytes but the journal recorded {}: the output was changed \
                 outside doorwatch; use --force to start over",
                partial.display(),
                rec.out_len
            );
        }
        // Rows written after the last checkpoint are dropped and computed again.
        f.set_len(rec.out_len)?;
        let mut f2 = f.try_clone()?;
        f2.seek(SeekFrom::End(0))?;
        let j = OpenOptions::new().write(true).open(&jpath)?;
        j.set_len(rec.journal_len)?;
        let mut j2 = j.try_clone()?;
        j2.seek(SeekFrom::End(0))?;
        let s = Files {
            out: Box::new(std::io::BufWriter::with_capacity(1 << 16, f2)),
            file: Some(f),
            journal: Some(j2),
            out_len: rec.out_len,
            seq: rec.seq,
            partial: Some(partial),
            journal_path: Some(jpath),
        };
        return Ok((s, Some(rec)));
    }
    if jpath.exists() && !out.force {
        bail!(
            "{}: an interrupted run of {} left this journal: add --resume to go on with it, \
             or --force to start over",
            jpath.display(),
            path.display()
        );
    }
    if path.exists() && !out.force {
        bail!(
            "{}: already exists (use --force to replace it)",
            path.display()
        );
    }
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("cannot create {}", parent.display()))?;
    }
    let f =
        File::create(&partial).with_context(|| format!("cannot create {}", partial.display()))?;
    let mut j =
        File::create(&jpath).with_context(|| format!("cannot create {}", jpath.display()))?;
    let mut head = serde_json::to_string(header)?;
    head.push('\n');
    j.write_all(head.as_bytes())?;
    j.sync_data()?;
    let mut s = Files {
        out: Box::new(std::io::BufWriter::with_capacity(1 << 16, f.try_clone()?)),
        file: Some(f),
        journal: Some(j),
        out_len: 0,
        seq: 0,
        partial: Some(partial),
        journal_path: Some(jpath),
    };
    s.write(csv_header.as_bytes())?;
    Ok((s, None))
}

fn bar(src: &Source, what: &str) -> ProgressBar {
    match src.size_hint() {
        SizeHint::Operations(n) => progress(n, what),
        SizeHint::Bytes(n) => {
            let pb = progress(n, what);
            pb.set_style(
                ProgressStyle::with_template(
                    "{msg:>12} [{bar:30}] {bytes}/{total_bytes} {bytes_per_sec} eta {eta}",
                )
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
            );
            pb
        }
    }
}

/// The sink of a fleet run: formats every result as rows, writes them and the journal,
/// shows the progress.
struct FleetSink<'a, R> {
    rows: &'a R,
    files: Files,
    parts: Vec<Part<'a>>,
    src: &'a Source,
    pb: ProgressBar,
    tally: Tally,
    skipped: Vec<String>,
    cursor: Cursor,
    buf: Vec<u8>,
    checkpoint: Duration,
    last_checkpoint: Instant,
    delay: Option<Duration>,
}

impl<R> FleetSink<'_, R> {
    /// Keeps what came before `e` (a checkpoint), then stops with `e`.
    fn stop(&mut self, e: DatasetError, context: String) -> anyhow::Error {
        if let Err(c) = self.files.checkpoint(self.cursor, self.tally) {
            return c;
        }
        self.pb.finish_and_clear();
        anyhow::Error::new(e).context(context)
    }
}

impl<O, R: Rows<O>> batch::Sink<Work, O> for FleetSink<'_, R> {
    type Error = anyhow::Error;

    fn unit(&mut self, unit: &Work, events: Vec<Event<O>>) -> Result<()> {
        let name = self.parts.get(unit.part).and_then(|p| p.name);
        for e in events {
            match e {
                Event::Output(o) => {
                    self.buf.clear();
                    let mut t = self.rows.write(&o, name, &mut self.buf);
                    t.operations = 1;
                    self.files.write(&self.buf)?;
                    self.tally.add(t);
                }
                Event::Skipped(s) => {
                    let s = describe_skip(name, &s);
                    self.pb.suspend(|| eprintln!("warning: skipped: {s}"));
                    let seq = self.files.seq + 1;
                    self.files.journal_line(&JournalLine::Skip {
                        seq,
                        skip: s.clone(),
                    })?;
                    self.skipped.push(s);
                    self.tally.skipped += 1;
                }
            }
        }
        self.cursor = unit.end;
        Ok(())
    }

    fn round(&mut self) -> Result<()> {
        self.pb.set_position(self.src.progress_at(&self.cursor));
        if self.last_checkpoint.elapsed() >= self.checkpoint {
            self.files.checkpoint(self.cursor, self.tally)?;
            self.last_checkpoint = Instant::now();
        }
        if let Some(d) = self.delay {
            std::thread::sleep(d);
        }
        Ok(())
    }
}

/// Runs `job` over every operation of `src`, writing its results as `rows` (see the
/// [module docs](self)).
pub fn run<J: Job, R: Rows<J::Output>>(
    src: &Source,
    opts: &ReadOptions,
    job: &J,
    rows: &R,
    output: &Output,
    what: &str,
) -> Result<Summary> {
    let started = Instant::now();
    let with_dataset = src.as_archive().is_some();
    let csv_header = rows.header(with_dataset);
    let input = std::fs::canonicalize(src.path())
        .unwrap_or_else(|_| src.path().to_path_buf())
        .display()
        .to_string();
    let head = JournalHeader {
        format: JOURNAL_FORMAT.into(),
        version: JOURNAL_VERSION,
        input,
        fingerprint: format!(
            "{}; on_error {}",
            rows.fingerprint(),
            match opts.on_error {
                OnError::Fail => "fail",
                OnError::Skip => "skip",
            }
        ),
        output_header_len: csv_header.len() as u64,
    };
    let (files, recovered) = open_sink(output, &head, &csv_header)?;
    let start = recovered.as_ref().map(|r| r.cursor).unwrap_or_default();
    let earlier = recovered.as_ref().map(|r| r.tally);
    let mut units = SourceUnits::new(src, opts, start)?;

    let pb = bar(src, what);
    if let Some(e) = &earlier {
        pb.set_position(src.progress_at(&start));
        pb.reset_eta();
        pb.suspend(|| {
            eprintln!(
                "resuming: {} operation(s) done by the interrupted run are kept",
                e.operations
            )
        });
    }
    let mut sink = FleetSink {
        rows,
        files,
        parts: units.parts().to_vec(),
        src,
        pb,
        tally: earlier.unwrap_or_default(),
        skipped: recovered.map(|r| r.skipped).unwrap_or_default(),
        cursor: start,
        buf: Vec::new(),
        checkpoint: output.checkpoint,
        last_checkpoint: Instant::now(),
        delay: std::env::var("DOORWATCH_FLEET_DELAY_MS")
            .ok()
            .and_then(|v| v.parse::<u64>().ok())
            .map(Duration::from_millis),
    };
    let r = batch::run(&mut units, job, &mut sink, &batch::Options::default());
    drop(units);
    match r {
        Ok(_) => {}
        Err(BatchError::Sink(e)) => return Err(e),
        Err(BatchError::Operation(e)) | Err(BatchError::Options(e)) => {
            // Keep what came before the bad operation, then stop.
            let hint = if output.path.is_some() {
                format!(
                    "\n{} operation(s) are done and kept; fix the input (or use \
                     --skip-bad) and add --resume to go on from here",
                    sink.tally.operations
                )
            } else {
                String::new()
            };
            return Err(sink.stop(e, format!("stopped{hint}")));
        }
        Err(BatchError::Input(e)) => {
            return Err(sink.stop(e, "stopped: cannot read the input".into()));
        }
    }
    sink.files.checkpoint(sink.cursor, sink.tally)?;
    sink.pb.finish_and_clear();
    if let (Some(path), Some(partial)) = (&output.path, &sink.files.partial) {
        if path.exists() {
            std::fs::remove_file(path)
                .with_context(|| format!("cannot replace {}", path.display()))?;
        }
        std::fs::rename(partial, path)
            .with_context(|| format!("cannot move {} to {}", partial.display(), path.display()))?;
        if let Some(j) = &sink.files.journal_path {
            let _ = std::fs::remove_file(j);
        }
    }
    Ok(Summary {
        tally: sink.tally,
        earlier,
        skipped: sink.skipped,
        elapsed: started.elapsed(),
    })
}

/// A command's own sink with the progress bar of its source.
struct Shown<'a, K> {
    inner: &'a mut K,
    src: &'a Source,
    pb: ProgressBar,
    at: Cursor,
}

impl<O, K: batch::Sink<Work, O, Error = anyhow::Error>> batch::Sink<Work, O> for Shown<'_, K> {
    type Error = anyhow::Error;

    fn unit(&mut self, unit: &Work, events: Vec<Event<O>>) -> Result<()> {
        self.at = unit.end;
        self.inner.unit(unit, events)
    }

    fn round(&mut self) -> Result<()> {
        self.pb.set_position(self.src.progress_at(&self.at));
        self.inner.round()
    }
}

/// Runs `job` over every operation of `src` into the command's own `sink` (results in
/// input order), with a progress bar and no journal: the in-memory and standard-output
/// forms of the commands. An operation that cannot be read (without `--skip-bad`) is
/// the error.
pub fn run_plain<J, K>(
    src: &Source,
    opts: &ReadOptions,
    job: &J,
    sink: &mut K,
    what: &str,
) -> Result<batch::Stats>
where
    J: Job,
    K: batch::Sink<Work, J::Output, Error = anyhow::Error>,
{
    let mut units = SourceUnits::new(src, opts, Cursor::default())?;
    let mut shown = Shown {
        inner: sink,
        src,
        pb: bar(src, what),
        at: Cursor::default(),
    };
    let r = batch::run(&mut units, job, &mut shown, &batch::Options::default());
    shown.pb.finish_and_clear();
    r.map_err(|e| match e {
        BatchError::Operation(e) | BatchError::Input(e) | BatchError::Options(e) => {
            anyhow::Error::new(e)
        }
        BatchError::Sink(e) => e,
    })
}

/// Prints the summary of a run on stderr: counts, rate, and every operation left out.
pub fn report(summary: &Summary, output: &Output, what: &str) {
    let t = summary.tally;
    let this_run = t.operations - summary.earlier.map_or(0, |e| e.operations);
    let secs = summary.elapsed.as_secs_f64();
    let rate = if secs > 0.0 {
        format!(", {:.0} operations/s", this_run as f64 / secs)
    } else {
        String::new()
    };
    let dest = output
        .path
        .as_ref()
        .map(|p| format!(" -> {}", p.display()))
        .unwrap_or_default();
    eprintln!(
        "{what}: {} operation(s), {} row(s){dest}; {} row(s) report a failure; {} operation(s) \
         skipped; this run {this_run} in {secs:.1} s{rate}{}",
        t.operations,
        t.rows,
        t.failed,
        t.skipped,
        summary
            .earlier
            .map(|e| format!(" (resumed after {})", e.operations))
            .unwrap_or_default()
    );
    if !summary.skipped.is_empty() {
        eprintln!("skipped {} operation(s):", summary.skipped.len());
        for s in &summary.skipped {
            eprintln!("  {s}");
        }
    }
}
