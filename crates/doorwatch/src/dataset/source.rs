//! [`Source`]: either form of a dataset behind one interface, so that every command can
//! take a dataset folder or a JSON Lines file.

use super::archive::Archive;
use super::folder::{Dataset, FolderBatches, Loaded, ReadOptions};
use super::jsonl::{JsonlBatches, JsonlReader};
use super::leaf::{
    Leaf, LeafRef, SizeHint, SourceKind, is_jsonl_path, is_parquet_path, open_parquet,
};
use super::work::WorkBatches;
use super::{Answer, DatasetError, DatasetInfo, Truth};
use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};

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
            return open_parquet(path).map(Source::from);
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
        match self.leaf() {
            Ok(l) => l.path(),
            Err(a) => a.dir(),
        }
    }

    /// Which form.
    pub fn kind(&self) -> SourceKind {
        match self.leaf() {
            Ok(l) => l.kind(),
            Err(_) => SourceKind::Archive,
        }
    }

    /// The size of the source, in the unit of [`Batches::position`].
    pub fn size_hint(&self) -> SizeHint {
        match self.leaf() {
            Ok(l) => l.size_hint(),
            Err(a) => a
                .operations()
                .map_or_else(|| SizeHint::Bytes(a.bytes()), SizeHint::Operations),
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
        match self.leaf() {
            Ok(l) => l.info(),
            Err(a) => a.info(),
        }
    }

    /// `truth.csv` of a folder, if any; always `None` for JSON Lines.
    pub fn truth(&self) -> Result<Option<Vec<Truth>>, DatasetError> {
        match self.leaf() {
            Ok(l) => l.truth(),
            Err(a) => a.truth(),
        }
    }

    /// `answers.csv` of a folder, if any; always `None` for JSON Lines.
    pub fn answers(&self) -> Result<Option<Vec<Answer>>, DatasetError> {
        match self.leaf() {
            Ok(l) => l.answers(),
            Err(a) => a.answers(),
        }
    }

    /// The single dataset the source is, or the archive it is.
    pub fn leaf(&self) -> Result<LeafRef<'_>, &Archive> {
        match self {
            Source::Folder(d) => Ok(LeafRef::Folder(d)),
            Source::Jsonl { path, len } => Ok(LeafRef::Jsonl { path, len: *len }),
            #[cfg(feature = "parquet")]
            Source::Parquet(p) => Ok(LeafRef::Parquet(p)),
            Source::Archive(a) => Err(a),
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

impl From<Leaf> for Source {
    fn from(l: Leaf) -> Self {
        match l {
            Leaf::Folder(d) => Source::Folder(d),
            Leaf::Jsonl { path, len } => Source::Jsonl { path, len },
            #[cfg(feature = "parquet")]
            Leaf::Parquet(p) => Source::Parquet(p),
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
