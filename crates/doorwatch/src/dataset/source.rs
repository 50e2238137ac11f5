//! [`Source`]: either form of a dataset behind one interface, so that every command can
//! take a dataset folder or a JSON Lines file.

use super::archive::Archive;
use super::folder::{Dataset, FolderBatches, Loaded, ReadOptions};
use super::jsonl::{JsonlBatches, JsonlReader};
use super::work::WorkBatches;
use super::{Answer, DatasetError, DatasetInfo, Truth};
use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};

/// Which form a [`Source`] is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SourceKind {
    /// A dataset folder (`manifest.csv` and stroke CSVs).
    Folder,
    /// A JSON Lines file.
    Jsonl,
    /// A folder of datasets ([`Archive`]).
    Archive,
    /// A Parquet fleet archive (cargo feature `parquet`).
    Parquet,
}

impl SourceKind {
    /// `"folder"`, `"jsonl"`, `"archive"` or `"parquet"`.
    pub fn as_str(self) -> &'static str {
        match self {
            SourceKind::Folder => "folder",
            SourceKind::Jsonl => "jsonl",
            SourceKind::Archive => "archive",
            SourceKind::Parquet => "parquet",
        }
    }
}

/// How far through a source a reader is, for progress bars.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SizeHint {
    /// The source holds this many operations (a folder: known from its manifest).
    Operations(u64),
    /// The source is this many bytes long (a JSON Lines file: the number of operations
    /// is not known without reading it).
    Bytes(u64),
}

impl SizeHint {
    /// The total in the hint's unit (operations or bytes) — the unit of the batch
    /// stream's `position()`, so a progress bar can use either.
    pub fn total(self) -> u64 {
        match self {
            SizeHint::Operations(n) | SizeHint::Bytes(n) => n,
        }
    }
}

/// True when `path` names a JSON Lines file by its extension (`.jsonl` or `.ndjson`).
pub fn is_jsonl_path(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("jsonl") || e.eq_ignore_ascii_case("ndjson"))
}

/// True when `path` names a Parquet file by its extension (`.parquet`).
pub fn is_parquet_path(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("parquet"))
}

/// Opens a `.parquet` path as a [`Source`] (an error without the `parquet` feature).
#[cfg(feature = "parquet")]
pub(crate) fn open_parquet(path: &Path) -> Result<Source, DatasetError> {
    super::ParquetSource::open(path).map(Source::Parquet)
}

/// Opens a `.parquet` path as a [`Source`] (an error without the `parquet` feature).
#[cfg(not(feature = "parquet"))]
pub(crate) fn open_parquet(path: &Path) -> Result<Source, DatasetError> {
    Err(DatasetError::Invalid {
        context: path.display().to_string(),
        message: "this doorwatch was built without Parquet support: rebuild with \
                  `cargo build --release --features parquet`"
            .into(),
    })
}

/// A dataset in either form.
#[derive(Debug)]
pub enum Source {
    /// A dataset folder.
    Folder(Dataset),
    /// A JSON Lines file.
    Jsonl {
        /// The file.
        path: PathBuf,
        /// Its length in bytes when opened.
        len: u64,
    },
    /// A folder of datasets.
    Archive(Archive),
    /// A Parquet fleet archive.
    #[cfg(feature = "parquet")]
    Parquet(super::ParquetSource),
}

impl Source {
    /// Opens `path`: a folder (or its `manifest.csv`) as a dataset folder, a `.jsonl` or
    /// `.ndjson` file as JSON Lines. A folder's manifest is read and checked now (see
    /// [`Dataset::open_with`]); a JSON Lines file is only checked to be readable.
    ///
    /// A folder without `manifest.csv` that holds datasets opens as an [`Archive`]; a
    /// `.parquet` file as a Parquet fleet archive (cargo feature `parquet`).
    pub fn open(path: impl AsRef<Path>, opts: &ReadOptions) -> Result<Self, DatasetError> {
        let path = path.as_ref();
        if path.is_dir() {
            if !path.join("manifest.csv").exists() {
                return Archive::open(path, opts).map(Source::Archive);
            }
            return Dataset::open_with(path, opts).map(Source::Folder);
        }
        if is_parquet_path(path) && path.is_file() {
            return open_parquet(path);
        }
        if path.file_name().is_some_and(|n| n == "manifest.csv") && path.is_file() {
            let dir = path
                .parent()
                .map_or_else(|| PathBuf::from("."), Path::to_path_buf);
            let dir = if dir.as_os_str().is_empty() {
                PathBuf::from(".")
            } else {
                dir
            };
            return Dataset::open_with(dir, opts).map(Source::Folder);
        }
        if is_jsonl_path(path) {
            let f = File::open(path).map_err(super::io_err(path))?;
            let meta = f.metadata().map_err(super::io_err(path))?;
            if meta.is_dir() {
                return Err(DatasetError::Invalid {
                    context: path.display().to_string(),
                    message: "is a folder without `manifest.csv`, not a JSON Lines file".into(),
                });
            }
            return Ok(Source::Jsonl {
                path: path.to_path_buf(),
                len: meta.len(),
            });
        }
        let message = if path.exists() {
            "expected a dataset folder (holding `manifest.csv`), a folder of datasets, a \
             JSON Lines file (`.jsonl` / `.ndjson`) or a Parquet file (`.parquet`)"
        } else {
            "no such file or folder"
        };
        Err(DatasetError::Invalid {
            context: path.display().to_string(),
            message: message.into(),
        })
    }

    /// The folder or file.
    pub fn path(&self) -> &Path {
        match self {
            Source::Folder(d) => d.dir(),
            Source::Jsonl { path, .. } => path,
            Source::Archive(a) => a.dir(),
            #[cfg(feature = "parquet")]
            Source::Parquet(p) => p.path(),
        }
    }

    /// Which form.
    pub fn kind(&self) -> SourceKind {
        match self {
            Source::Folder(_) => SourceKind::Folder,
            Source::Jsonl { .. } => SourceKind::Jsonl,
            Source::Archive(_) => SourceKind::Archive,
            #[cfg(feature = "parquet")]
            Source::Parquet(_) => SourceKind::Parquet,
        }
    }

    /// The size of the source, in the unit of [`Batches::position`].
    pub fn size_hint(&self) -> SizeHint {
        match self {
            Source::Folder(d) => SizeHint::Operations(d.entries().len() as u64),
            Source::Jsonl { len, .. } => SizeHint::Bytes(*len),
            Source::Archive(a) => a
                .operations()
                .map_or_else(|| SizeHint::Bytes(a.bytes()), SizeHint::Operations),
            #[cfg(feature = "parquet")]
            Source::Parquet(p) => SizeHint::Operations(p.operations()),
        }
    }

    /// Streams the operations in batches of at most `size`, each read in parallel, in
    /// source order; memory is bounded by `size` operations. With [`OnError::Skip`]
    /// a bad operation is listed in its batch's [`Loaded::skipped`].
    ///
    /// [`OnError::Skip`]: super::OnError::Skip
    pub fn batches(&self, opts: &ReadOptions, size: usize) -> Result<Batches<'_>, DatasetError> {
        Ok(match self {
            Source::Folder(d) => Batches::Folder(d.batches(opts, size)),
            Source::Jsonl { path, .. } => {
                Batches::Jsonl(JsonlBatches::new(JsonlReader::open(path)?, opts, size))
            }
            _ => Batches::Work(WorkBatches::new(self, opts, size)?),
        })
    }

    /// Reads every operation (in parallel, source order kept).
    pub fn read_all(&self, opts: &ReadOptions) -> Result<Loaded, DatasetError> {
        let mut out = Loaded::default();
        for b in self.batches(opts, 1024)? {
            let b = b?;
            out.operations.extend(b.operations);
            out.skipped.extend(b.skipped);
        }
        Ok(out)
    }

    /// `dataset.toml` of a folder; the default for JSON Lines (which has none).
    pub fn info(&self) -> Result<DatasetInfo, DatasetError> {
        match self {
            Source::Folder(d) => d.read_info(),
            Source::Jsonl { .. } => Ok(DatasetInfo::default()),
            Source::Archive(a) => a.info(),
            #[cfg(feature = "parquet")]
            Source::Parquet(p) => Ok(p.info().clone()),
        }
    }

    /// `truth.csv` of a folder, if any; always `None` for JSON Lines.
    pub fn truth(&self) -> Result<Option<Vec<Truth>>, DatasetError> {
        match self {
            Source::Folder(d) => d.read_truth(),
            Source::Archive(a) => a.truth(),
            _ => Ok(None),
        }
    }

    /// `answers.csv` of a folder, if any; always `None` for JSON Lines.
    pub fn answers(&self) -> Result<Option<Vec<Answer>>, DatasetError> {
        match self {
            Source::Folder(d) => d.read_answers(),
            Source::Archive(a) => a.answers(),
            _ => Ok(None),
        }
    }

    /// The dataset folder, when the source is one.
    pub fn as_folder(&self) -> Option<&Dataset> {
        match self {
            Source::Folder(d) => Some(d),
            _ => None,
        }
    }

    /// The archive, when the source is a folder of datasets.
    pub fn as_archive(&self) -> Option<&Archive> {
        match self {
            Source::Archive(a) => Some(a),
            _ => None,
        }
    }
}

/// Iterator of [`Source::batches`].
pub enum Batches<'a> {
    /// Over a folder.
    Folder(FolderBatches<'a>),
    /// Over a JSON Lines file.
    Jsonl(JsonlBatches<BufReader<File>>),
    /// Over an archive or a Parquet file.
    Work(WorkBatches<'a>),
}

impl Batches<'_> {
    /// Progress so far in the unit of [`Source::size_hint`]: operations handed out (a
    /// folder) or bytes read (JSON Lines).
    pub fn position(&self) -> u64 {
        match self {
            Batches::Folder(b) => b.position() as u64,
            Batches::Jsonl(b) => b.bytes_read(),
            Batches::Work(b) => b.position(),
        }
    }
}

impl Iterator for Batches<'_> {
    type Item = Result<Loaded, DatasetError>;

    fn next(&mut self) -> Option<Self::Item> {
        match self {
            Batches::Folder(b) => b.next(),
            Batches::Jsonl(b) => b.next(),
            Batches::Work(b) => b.next(),
        }
    }
}
