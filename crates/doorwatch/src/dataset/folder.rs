//! Reading a dataset folder: [`Dataset`].

use super::stroke_csv::read_stroke_csv;
use super::tables::{parse_answers_csv, parse_info_toml, parse_truth_csv};
use super::{
    Answer, DatasetError, DatasetInfo, Direction, Operation, OperationEntry, Stroke, Truth,
    parse_manifest, read_file_into,
};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::HashSet;
use std::path::{Path, PathBuf};

/// What a reader does with an operation that breaks a rule of the format.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OnError {
    /// Stop at the first bad operation with its error (the default).
    #[default]
    Fail,
    /// Leave the bad operation out, report it in [`Loaded::skipped`] with its error, and go
    /// on. Problems with a file as a whole (a bad header, an unreadable manifest) still
    /// stop the reading.
    Skip,
}

/// Options of the readers.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReadOptions {
    /// What to do with a bad operation; default [`OnError::Fail`].
    #[serde(default)]
    pub on_error: OnError,
}

impl ReadOptions {
    /// Options that skip bad operations (and report them).
    pub fn skip() -> Self {
        Self {
            on_error: OnError::Skip,
        }
    }

    /// Checks the options (every combination is valid today; kept for the shape every
    /// config struct of doorwatch has).
    pub fn check(&self) -> Result<(), DatasetError> {
        Ok(())
    }
}

/// An operation (or a manifest row that names no operation) left out by
/// [`OnError::Skip`], with the reason.
#[derive(Debug)]
pub struct Skipped {
    /// The operation, when known.
    pub operation_id: Option<String>,
    /// The first problem found.
    pub error: DatasetError,
}

/// Operations read, and the ones skipped.
#[derive(Debug, Default)]
pub struct Loaded {
    /// The operations, in the order of the source.
    pub operations: Vec<Operation>,
    /// The operations left out with [`OnError::Skip`] (always empty with
    /// [`OnError::Fail`]).
    pub skipped: Vec<Skipped>,
}

/// Reusable buffers for reading operations: pass the same one to every
/// [`Dataset::load_into`] call of a thread and the steady state does not allocate.
#[derive(Debug, Default)]
pub struct ReadScratch {
    /// The bytes of the last file read.
    pub bytes: Vec<u8>,
}

/// A dataset folder whose `manifest.csv` has been parsed and checked.
///
/// Opening reads only the manifest (and checks that every stroke file exists); the
/// strokes are read by [`Dataset::load`], [`Dataset::read_all`] or [`Dataset::batches`].
#[derive(Debug)]
pub struct Dataset {
    dir: PathBuf,
    entries: Vec<OperationEntry>,
    skipped: Vec<Skipped>,
    all_ids: HashSet<String>,
}

impl Dataset {
    /// Opens the dataset folder `dir` with the default options (fail on the first
    /// problem).
    pub fn open(dir: impl AsRef<Path>) -> Result<Self, DatasetError> {
        Self::open_with(dir, &ReadOptions::default())
    }

    /// Opens the dataset folder `dir`: reads and checks `manifest.csv` (see
    /// [`parse_manifest`]) and checks that every stroke file exists. With
    /// [`OnError::Skip`] the operations with a problem are listed in
    /// [`Dataset::skipped`] and left out of [`Dataset::entries`].
    pub fn open_with(dir: impl AsRef<Path>, opts: &ReadOptions) -> Result<Self, DatasetError> {
        opts.check()?;
        let dir = dir.as_ref().to_path_buf();
        let mpath = dir.join("manifest.csv");
        if !mpath.is_file() {
            let why = if dir.is_dir() {
                let inner = std::fs::read_dir(&dir)
                    .map(|d| {
                        d.flatten()
                            .filter(|e| e.path().join("manifest.csv").is_file())
                            .count()
                    })
                    .unwrap_or(0);
                if inner > 0 {
                    format!(
                        "no `manifest.csv` in this folder, but {inner} of its sub-folders are \
                         datasets: pass one of them"
                    )
                } else {
                    "no `manifest.csv` in this folder: not a dataset folder".into()
                }
            } else if dir.exists() {
                "not a folder: a dataset is a folder holding `manifest.csv`".into()
            } else {
                "no such folder".into()
            };
            return Err(DatasetError::Invalid {
                context: dir.display().to_string(),
                message: why,
            });
        }
        let mut bytes = Vec::new();
        read_file_into(&mpath, &mut bytes)?;
        let parsed = parse_manifest(&bytes, &mpath, &dir, opts)?;
        let mut skipped = parsed.skipped;
        let mut entries = Vec::with_capacity(parsed.entries.len());
        let mut missing: Vec<(usize, Skipped)> = Vec::new();
        for e in parsed.entries {
            let mut problem = None;
            for d in Direction::BOTH {
                let f = e.file(d);
                if !f.is_file() {
                    let what = if f.exists() {
                        "is not a regular file"
                    } else {
                        "does not exist"
                    };
                    problem = Some(DatasetError::Parse {
                        path: mpath.clone(),
                        line: e.lines[d as usize],
                        column: 6,
                        message: format!(
                            "operation `{}`: the {d} stroke file {} {what}",
                            e.operation_id,
                            f.display()
                        ),
                    });
                    break;
                }
            }
            match problem {
                None => entries.push(e),
                Some(error) => match opts.on_error {
                    super::OnError::Fail => return Err(error),
                    super::OnError::Skip => missing.push((
                        e.line,
                        Skipped {
                            operation_id: Some(e.operation_id),
                            error,
                        },
                    )),
                },
            }
        }
        if !missing.is_empty() {
            let mut all: Vec<(usize, Skipped)> = skipped
                .drain(..)
                .map(|s| (s.error.line().unwrap_or(0), s))
                .chain(missing)
                .collect();
            all.sort_by_key(|(l, _)| *l);
            skipped = all.into_iter().map(|(_, s)| s).collect();
        }
        Ok(Self {
            dir,
            entries,
            skipped,
            all_ids: parsed.all_ids.into_iter().collect(),
        })
    }

    /// The dataset folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The operations of the manifest, in manifest order (without those skipped).
    pub fn entries(&self) -> &[OperationEntry] {
        &self.entries
    }

    /// Operations left out when opening with [`OnError::Skip`] (problems in the manifest
    /// or missing stroke files).
    pub fn skipped(&self) -> &[Skipped] {
        &self.skipped
    }

    /// Number of operations the manifest names (good or bad).
    pub fn operations_named(&self) -> usize {
        self.all_ids.len()
    }

    /// Reads one operation into `op`, reusing its buffers (and those of `scratch`): the
    /// steady state does not allocate.
    pub fn load_into(
        &self,
        entry: &OperationEntry,
        scratch: &mut ReadScratch,
        op: &mut Operation,
    ) -> Result<(), DatasetError> {
        op.operation_id.clear();
        op.operation_id.push_str(&entry.operation_id);
        op.door_id.clear();
        op.door_id.push_str(&entry.door_id);
        op.profile_s = entry.profile_s;
        match (&mut op.label, &entry.label) {
            (Some(l), Some(e)) => {
                l.clear();
                l.push_str(e);
            }
            (l, e) => *l = e.clone(),
        }
        op.started_at = entry.started_at;
        op.ambient_c = entry.ambient_c;
        read_stroke_csv(&entry.open, &mut scratch.bytes, &mut op.strokes.open)?;
        read_stroke_csv(&entry.close, &mut scratch.bytes, &mut op.strokes.close)?;
        Ok(())
    }

    /// Reads one operation.
    pub fn load(
        &self,
        entry: &OperationEntry,
        scratch: &mut ReadScratch,
    ) -> Result<Operation, DatasetError> {
        let mut op = Operation::default();
        self.load_into(entry, scratch, &mut op)?;
        Ok(op)
    }

    /// Reads one stroke file of an entry into `out`.
    pub fn load_stroke(
        &self,
        entry: &OperationEntry,
        d: Direction,
        scratch: &mut ReadScratch,
        out: &mut Stroke,
    ) -> Result<(), DatasetError> {
        read_stroke_csv(entry.file(d), &mut scratch.bytes, out)
    }

    /// Reads every operation, in parallel across operations (rayon), in manifest order.
    ///
    /// With [`OnError::Fail`] the error of the first bad operation in manifest order is
    /// returned (including one left out when the dataset was opened with
    /// [`OnError::Skip`]). With [`OnError::Skip`] the bad ones (and those skipped at
    /// opening) are in [`Loaded::skipped`].
    pub fn read_all(&self, opts: &ReadOptions) -> Result<Loaded, DatasetError> {
        let mut out = Loaded::default();
        for b in self.batches(opts, usize::MAX) {
            let b = b?;
            out.operations.extend(b.operations);
            out.skipped.extend(b.skipped);
        }
        Ok(out)
    }

    /// Streams the operations in batches of at most `size` operations, each read in
    /// parallel (rayon), in manifest order: memory is bounded by `size` operations. The
    /// first batch also carries the operations skipped at opening. See
    /// [`Dataset::read_all`] for `opts`.
    pub fn batches<'a>(&'a self, opts: &ReadOptions, size: usize) -> FolderBatches<'a> {
        FolderBatches {
            ds: self,
            next: 0,
            size: size.max(1),
            opts: *opts,
            first: true,
            done: false,
        }
    }

    /// True when the folder has a `truth.csv`.
    pub fn has_truth(&self) -> bool {
        self.dir.join("truth.csv").is_file()
    }

    /// True when the folder has an `answers.csv`.
    pub fn has_answers(&self) -> bool {
        self.dir.join("answers.csv").is_file()
    }

    /// Reads `truth.csv` (`None` if the folder has none); see [`parse_truth_csv`]. Every
    /// row must name an operation of the manifest.
    pub fn read_truth(&self) -> Result<Option<Vec<Truth>>, DatasetError> {
        let path = self.dir.join("truth.csv");
        if !path.exists() {
            return Ok(None);
        }
        let mut bytes = Vec::new();
        read_file_into(&path, &mut bytes)?;
        parse_truth_csv(&bytes, &path, Some(&self.all_ids)).map(Some)
    }

    /// Reads `answers.csv` (`None` if the folder has none); see [`parse_answers_csv`].
    /// Every row must name an operation of the manifest.
    pub fn read_answers(&self) -> Result<Option<Vec<Answer>>, DatasetError> {
        let path = self.dir.join("answers.csv");
        if !path.exists() {
            return Ok(None);
        }
        let mut bytes = Vec::new();
        read_file_into(&path, &mut bytes)?;
        parse_answers_csv(&bytes, &path, Some(&self.all_ids)).map(Some)
    }

    /// Reads `dataset.toml` (the default [`DatasetInfo`] if the folder has none).
    pub fn read_info(&self) -> Result<DatasetInfo, DatasetError> {
        let path = self.dir.join("dataset.toml");
        if !path.exists() {
            return Ok(DatasetInfo::default());
        }
        let mut bytes = Vec::new();
        read_file_into(&path, &mut bytes)?;
        parse_info_toml(&bytes, &path)
    }

    /// True when the folder has a `dataset.toml`.
    pub fn has_info(&self) -> bool {
        self.dir.join("dataset.toml").is_file()
    }
}

/// Iterator of [`Dataset::batches`]: each item is one batch of operations read in
/// parallel, or the error that stopped the reading.
pub struct FolderBatches<'a> {
    ds: &'a Dataset,
    next: usize,
    size: usize,
    opts: ReadOptions,
    first: bool,
    done: bool,
}

impl FolderBatches<'_> {
    /// Operations of the manifest handed out so far (read or skipped), for progress.
    pub fn position(&self) -> usize {
        self.next
    }
}

impl Iterator for FolderBatches<'_> {
    type Item = Result<Loaded, DatasetError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let mut out = Loaded::default();
        if self.first {
            self.first = false;
            if let Some(s) = self.ds.skipped.first()
                && self.opts.on_error == OnError::Fail
            {
                self.done = true;
                return Some(Err(copy_error(&s.error)));
            }
            out.skipped = self
                .ds
                .skipped
                .iter()
                .map(|s| Skipped {
                    operation_id: s.operation_id.clone(),
                    error: copy_error(&s.error),
                })
                .collect();
        }
        let n = self.ds.entries.len();
        if self.next >= n {
            self.done = true;
            return if out.skipped.is_empty() {
                None
            } else {
                Some(Ok(out))
            };
        }
        let end = self.next.saturating_add(self.size).min(n);
        let batch = &self.ds.entries[self.next..end];
        self.next = end;
        let results: Vec<Result<Operation, DatasetError>> = batch
            .par_iter()
            .map_init(ReadScratch::default, |s, e| self.ds.load(e, s))
            .collect();
        out.operations.reserve(results.len());
        for (r, e) in results.into_iter().zip(batch) {
            match r {
                Ok(op) => out.operations.push(op),
                Err(error) => match self.opts.on_error {
                    OnError::Fail => {
                        self.done = true;
                        return Some(Err(error));
                    }
                    OnError::Skip => out.skipped.push(Skipped {
                        operation_id: Some(e.operation_id.clone()),
                        error,
                    }),
                },
            }
        }
        Some(Ok(out))
    }
}

/// A copy of an error made while opening (those hold only paths and text).
pub(crate) fn copy_error(e: &DatasetError) -> DatasetError {
    match e {
        DatasetError::Io { path, source } => DatasetError::Io {
            path: path.clone(),
            source: std::io::Error::new(source.kind(), source.to_string()),
        },
        DatasetError::Parse {
            path,
            line,
            column,
            message,
        } => DatasetError::Parse {
            path: path.clone(),
            line: *line,
            column: *column,
            message: message.clone(),
        },
        DatasetError::Invalid { context, message } => DatasetError::Invalid {
            context: context.clone(),
            message: message.clone(),
        },
        DatasetError::Json {
            path,
            line,
            column,
            message,
        } => DatasetError::Json {
            path: path.clone(),
            line: *line,
            column: *column,
            message: message.clone(),
        },
    }
}
