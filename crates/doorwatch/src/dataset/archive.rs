//! Fleet archives: a folder of datasets read as one [`Source`](super::Source) (the work
//! stream over them is in `work.rs`). Its members are single datasets ([`Leaf`]), never
//! archives.
//!
//! # An archive
//!
//! A folder that is not itself a dataset (it has no `manifest.csv`) but holds datasets:
//! dataset folders, JSON Lines files (`.jsonl`, `.ndjson`) and Parquet archives
//! (`.parquet`, cargo feature `parquet`), at any depth (for example
//! `archive/2025-03-01/T01/manifest.csv`). [`Archive::open`] walks it in name order (so
//! the order of the operations is the same on every run), opens every member (a
//! folder's manifest is read and checked, a Parquet file's footer read), and lists the
//! files it does not read ([`Archive::ignored`]: nothing is left out silently). A
//! `dataset.toml` at the top of the archive gives the settings (e.g. the torque constant)
//! of the members that have none of their own (JSON Lines files never do). A
//! dataset folder is not searched further; hidden entries (names starting with `.`) are
//! ignored and listed; symbolic links are followed to a depth of 16.

use super::folder::{Dataset, ReadOptions};
use super::leaf::{
    Leaf, LeafRef, SizeHint, SourceKind, is_jsonl_path, is_parquet_path, open_parquet,
};
use super::tables::parse_info_toml;
use super::{Answer, DatasetError, DatasetInfo, Truth, io_err};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Deepest folder nesting [`Archive::open`] descends to.
pub const MAX_ARCHIVE_DEPTH: usize = 16;

/// One dataset of an [`Archive`].
#[derive(Debug)]
pub struct Member {
    name: String,
    source: Leaf,
    bytes: u64,
}

impl Member {
    /// The member's path relative to the archive folder, `/`-separated (e.g.
    /// `2025-03-01/T01` or `T02.jsonl`): the `dataset` column of fleet outputs.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The member (a folder, JSON Lines or Parquet dataset; never an archive).
    pub fn source(&self) -> LeafRef<'_> {
        self.source.view()
    }

    /// Its size in bytes (the unit of progress when some member is JSON Lines; 0
    /// otherwise).
    pub(crate) fn bytes(&self) -> u64 {
        self.bytes
    }
}

/// A folder of datasets read as one [`Source`](super::Source): its dataset folders, JSON Lines files and
/// (feature `parquet`) Parquet archives at any depth, in name order; files it does not read
/// are listed in [`Archive::ignored`].
#[derive(Debug)]
pub struct Archive {
    dir: PathBuf,
    members: Vec<Member>,
    ignored: Vec<PathBuf>,
    /// `dataset.toml` at the top of the archive: the settings of members without one.
    root_info: Option<DatasetInfo>,
}

impl Archive {
    /// Opens the archive folder `dir`: finds and opens its members (see
    /// [`Archive`]). `opts` applies to every member. Errors when a member cannot
    /// be opened (with its path), and when the folder holds no dataset.
    pub fn open(dir: impl AsRef<Path>, opts: &ReadOptions) -> Result<Self, DatasetError> {
        let dir = dir.as_ref().to_path_buf();
        let mut a = Archive {
            dir: dir.clone(),
            members: Vec::new(),
            ignored: Vec::new(),
            root_info: None,
        };
        let root_toml = dir.join("dataset.toml");
        if root_toml.is_file() {
            let mut bytes = Vec::new();
            super::read_file_into(&root_toml, &mut bytes)?;
            a.root_info = Some(parse_info_toml(&bytes, &root_toml)?);
        }
        a.walk(&dir, "", 0, opts)?;
        if a.members.is_empty() {
            return Err(DatasetError::Invalid {
                context: dir.display().to_string(),
                message: if dir.is_dir() {
                    "no `manifest.csv` here and no dataset inside: expected a dataset folder, \
                     or a folder of datasets (sub-folders with `manifest.csv`, `.jsonl` / \
                     `.ndjson` or `.parquet` files)"
                        .into()
                } else {
                    "no such folder".into()
                },
            });
        }
        if a.members
            .iter()
            .any(|m| m.source().kind() == SourceKind::Jsonl)
        {
            // Progress is then counted in bytes: a folder member counts its stroke files.
            for m in &mut a.members {
                m.bytes = match &m.source {
                    Leaf::Folder(d) => d
                        .entries()
                        .iter()
                        .flat_map(|e| [&e.open, &e.close])
                        .map(|p| std::fs::metadata(p).map(|m| m.len()).unwrap_or(0))
                        .sum(),
                    Leaf::Jsonl { len, .. } => *len,
                    #[cfg(feature = "parquet")]
                    Leaf::Parquet(p) => p.len_bytes(),
                };
            }
        }
        Ok(a)
    }

    fn walk(
        &mut self,
        dir: &Path,
        rel: &str,
        depth: usize,
        opts: &ReadOptions,
    ) -> Result<(), DatasetError> {
        let rd = std::fs::read_dir(dir).map_err(io_err(dir))?;
        let mut names: Vec<std::ffi::OsString> = Vec::new();
        for e in rd {
            names.push(e.map_err(io_err(dir))?.file_name());
        }
        names.sort();
        for name in names {
            let path = dir.join(&name);
            let shown = name.to_string_lossy();
            let rel_name = if rel.is_empty() {
                shown.to_string()
            } else {
                format!("{rel}/{shown}")
            };
            if shown.starts_with('.') {
                self.ignored.push(path);
                continue;
            }
            if depth == 0 && shown == "dataset.toml" && self.root_info.is_some() {
                continue;
            }
            let Ok(meta) = std::fs::metadata(&path) else {
                // A dangling link or a file that vanished: not a dataset.
                self.ignored.push(path);
                continue;
            };
            if meta.is_dir() {
                if path.join("manifest.csv").is_file() {
                    let ds = Dataset::open_with(&path, opts)?;
                    self.members.push(Member {
                        name: rel_name,
                        source: Leaf::Folder(ds),
                        bytes: 0,
                    });
                } else if depth < MAX_ARCHIVE_DEPTH {
                    self.walk(&path, &rel_name, depth + 1, opts)?;
                } else {
                    self.ignored.push(path);
                }
            } else if is_jsonl_path(&path) {
                self.members.push(Member {
                    name: rel_name,
                    source: Leaf::Jsonl {
                        len: meta.len(),
                        path,
                    },
                    bytes: 0,
                });
            } else if is_parquet_path(&path) {
                self.members.push(Member {
                    name: rel_name,
                    source: open_parquet(&path)?,
                    bytes: 0,
                });
            } else {
                self.ignored.push(path);
            }
        }
        Ok(())
    }

    /// The archive folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The datasets, in name order.
    pub fn members(&self) -> &[Member] {
        &self.members
    }

    /// Files and folders of the archive that are not datasets (not read).
    pub fn ignored(&self) -> &[PathBuf] {
        &self.ignored
    }

    /// `dataset.toml` of the archive: the torque constant common to every member, with
    /// the first member's `source` text. A member without a `dataset.toml` of its own
    /// (JSON Lines always) takes the one at the top of the archive, if any, else counts as
    /// "not given". An error names two members whose torque constants differ.
    pub fn info(&self) -> Result<DatasetInfo, DatasetError> {
        let mut first: Option<(DatasetInfo, &str)> = None;
        let shown = |k: Option<f64>| match k {
            Some(k) => format!("torque_constant {k}"),
            None => "no torque_constant".to_string(),
        };
        for m in &self.members {
            let info = match (&self.root_info, m.source().has_info()) {
                (Some(root), false) => root.clone(),
                _ => m.source().info()?,
            };
            match &first {
                None => first = Some((info, &m.name)),
                Some((f, name)) if f.torque_constant != info.torque_constant => {
                    return Err(DatasetError::Invalid {
                        context: self.dir.display().to_string(),
                        message: format!(
                            "members `{name}` ({}) and `{}` ({}) differ: give the torque \
                             constant explicitly (--torque-constant) or process the members \
                             one by one",
                            shown(f.torque_constant),
                            m.name,
                            shown(info.torque_constant)
                        ),
                    });
                }
                Some(_) => {}
            }
        }
        Ok(first
            .map(|(i, _)| i)
            .or_else(|| self.root_info.clone())
            .unwrap_or_default())
    }

    /// The `truth.csv` rows of every member (`None` if no member has one). Operation ids
    /// must be unique across the members that have truth.
    pub fn truth(&self) -> Result<Option<Vec<Truth>>, DatasetError> {
        let mut all: Option<Vec<Truth>> = None;
        let mut owner: HashMap<String, &str> = HashMap::new();
        for m in &self.members {
            if let Some(rows) = m.source().truth()? {
                for t in &rows {
                    self.claim(&mut owner, &t.operation_id, &m.name)?;
                }
                all.get_or_insert_with(Vec::new).extend(rows);
            }
        }
        Ok(all)
    }

    /// The `answers.csv` rows of every member (`None` if no member has one). Operation
    /// ids must be unique across the members that have answers.
    pub fn answers(&self) -> Result<Option<Vec<Answer>>, DatasetError> {
        let mut all: Option<Vec<Answer>> = None;
        let mut owner: HashMap<String, &str> = HashMap::new();
        for m in &self.members {
            if let Some(rows) = m.source().answers()? {
                for a in &rows {
                    self.claim(&mut owner, &a.operation_id, &m.name)?;
                }
                all.get_or_insert_with(Vec::new).extend(rows);
            }
        }
        Ok(all)
    }

    fn claim<'m>(
        &self,
        owner: &mut HashMap<String, &'m str>,
        id: &str,
        member: &'m str,
    ) -> Result<(), DatasetError> {
        match owner.get(id) {
            Some(other) if *other != member => Err(DatasetError::Invalid {
                context: self.dir.display().to_string(),
                message: format!(
                    "operation `{id}` is in members `{other}` and `{member}`: their truth or \
                     answers cannot be told apart; process the members one by one"
                ),
            }),
            Some(_) => Ok(()),
            None => {
                owner.insert(id.to_string(), member);
                Ok(())
            }
        }
    }

    /// Operations in all members, when every member knows its count (no JSON Lines).
    pub fn operations(&self) -> Option<u64> {
        self.members
            .iter()
            .map(|m| match m.source().size_hint() {
                SizeHint::Operations(n) => Some(n),
                SizeHint::Bytes(_) => None,
            })
            .sum()
    }

    /// Total bytes (the unit of progress when some member is JSON Lines).
    pub fn bytes(&self) -> u64 {
        self.members.iter().map(|m| m.bytes).sum()
    }
}
