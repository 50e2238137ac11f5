//! The single datasets: what a [`Source`](super::Source) is when it is not a folder of
//! datasets, and what an [`Archive`](super::Archive) holds — a dataset folder, a JSON
//! Lines file or a Parquet fleet archive ([`Leaf`], owned by an archive member;
//! [`LeafRef`], a view of either). Below both `archive` and `source`, so that the
//! archive does not depend on the source that contains it.

use super::folder::Dataset;
use super::{Answer, DatasetError, DatasetInfo, Truth};
use std::path::{Path, PathBuf};

/// Which form a [`Source`](super::Source) is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SourceKind {
    /// A dataset folder (`manifest.csv` and stroke CSVs).
    Folder,
    /// A JSON Lines file.
    Jsonl,
    /// A folder of datasets ([`Archive`](super::Archive)).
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

/// Opens a `.parquet` path (an error without the `parquet` feature).
#[cfg(feature = "parquet")]
pub(crate) fn open_parquet(path: &Path) -> Result<Leaf, DatasetError> {
    super::ParquetSource::open(path).map(Leaf::Parquet)
}

/// Opens a `.parquet` path (an error without the `parquet` feature).
#[cfg(not(feature = "parquet"))]
pub(crate) fn open_parquet(path: &Path) -> Result<Leaf, DatasetError> {
    Err(DatasetError::Invalid {
        context: path.display().to_string(),
        message: "this doorwatch was built without Parquet support: rebuild with \
                  `cargo build --release --features parquet`"
            .into(),
    })
}

/// A single dataset, owned: the kinds of member an archive holds.
#[derive(Debug)]
pub enum Leaf {
    /// A dataset folder.
    Folder(Dataset),
    /// A JSON Lines file.
    Jsonl {
        /// The file.
        path: PathBuf,
        /// Its length in bytes when opened.
        len: u64,
    },
    /// A Parquet fleet archive.
    #[cfg(feature = "parquet")]
    Parquet(super::ParquetSource),
}

impl Leaf {
    /// A view of it.
    pub fn view(&self) -> LeafRef<'_> {
        match self {
            Leaf::Folder(d) => LeafRef::Folder(d),
            Leaf::Jsonl { path, len } => LeafRef::Jsonl { path, len: *len },
            #[cfg(feature = "parquet")]
            Leaf::Parquet(p) => LeafRef::Parquet(p),
        }
    }
}

/// A single dataset, borrowed: an archive member or a source that is not an archive.
#[derive(Debug, Clone, Copy)]
pub enum LeafRef<'a> {
    /// A dataset folder.
    Folder(&'a Dataset),
    /// A JSON Lines file.
    Jsonl {
        /// The file.
        path: &'a PathBuf,
        /// Its length in bytes when opened.
        len: u64,
    },
    /// A Parquet fleet archive.
    #[cfg(feature = "parquet")]
    Parquet(&'a super::ParquetSource),
}

impl<'a> LeafRef<'a> {
    /// The folder or file.
    pub fn path(self) -> &'a Path {
        match self {
            LeafRef::Folder(d) => d.dir(),
            LeafRef::Jsonl { path, .. } => path,
            #[cfg(feature = "parquet")]
            LeafRef::Parquet(p) => p.path(),
        }
    }

    /// Which form.
    pub fn kind(self) -> SourceKind {
        match self {
            LeafRef::Folder(_) => SourceKind::Folder,
            LeafRef::Jsonl { .. } => SourceKind::Jsonl,
            #[cfg(feature = "parquet")]
            LeafRef::Parquet(_) => SourceKind::Parquet,
        }
    }

    /// Operations (a folder, a Parquet file) or bytes (JSON Lines).
    pub fn size_hint(self) -> SizeHint {
        match self {
            LeafRef::Folder(d) => SizeHint::Operations(d.entries().len() as u64),
            LeafRef::Jsonl { len, .. } => SizeHint::Bytes(len),
            #[cfg(feature = "parquet")]
            LeafRef::Parquet(p) => SizeHint::Operations(p.operations()),
        }
    }

    /// Whether it has a `dataset.toml` of its own (JSON Lines never has).
    pub fn has_info(self) -> bool {
        match self {
            LeafRef::Folder(d) => d.has_info(),
            LeafRef::Jsonl { .. } => false,
            #[cfg(feature = "parquet")]
            LeafRef::Parquet(p) => p.has_info(),
        }
    }

    /// `dataset.toml` of a folder or a Parquet file; the default for JSON Lines.
    pub fn info(self) -> Result<DatasetInfo, DatasetError> {
        match self {
            LeafRef::Folder(d) => d.read_info(),
            LeafRef::Jsonl { .. } => Ok(DatasetInfo::default()),
            #[cfg(feature = "parquet")]
            LeafRef::Parquet(p) => Ok(p.info().clone()),
        }
    }

    /// `truth.csv` of a folder, if any; `None` for the other forms.
    pub fn truth(self) -> Result<Option<Vec<Truth>>, DatasetError> {
        match self {
            LeafRef::Folder(d) => d.read_truth(),
            _ => Ok(None),
        }
    }

    /// `answers.csv` of a folder, if any; `None` for the other forms.
    pub fn answers(self) -> Result<Option<Vec<Answer>>, DatasetError> {
        match self {
            LeafRef::Folder(d) => d.read_answers(),
            _ => Ok(None),
        }
    }
}
