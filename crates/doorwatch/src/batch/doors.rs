//! [`DoorUnits`]: one unit per door of a dataset folder, so that a door's operations are
//! processed in order by one worker while different doors run in parallel.

use super::{UnitReader, Units};
use crate::Operation;
use crate::dataset::{
    Cursor, DatasetError, LeafRef, Part, ReadOptions, Skipped, Source, Work, WorkKind, WorkScratch,
    read_work,
};
use std::collections::HashMap;

/// A unit of [`DoorUnits`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DoorUnit {
    /// The operations the folder left out when it was opened (skip mode): first.
    Opening,
    /// One door's operations: indices into [`Dataset::entries`](crate::dataset::Dataset::entries),
    /// in manifest order.
    Door {
        /// The door.
        door_id: String,
        /// Its manifest entries, in order.
        entries: Vec<usize>,
    },
}

/// The operations of a dataset folder grouped by `door_id`: within a door in manifest
/// order, doors in order of first appearance (after an [`DoorUnit::Opening`] unit when
/// the folder left operations out).
pub struct DoorUnits<'a> {
    part: Part<'a>,
    opts: ReadOptions,
    units: std::vec::IntoIter<DoorUnit>,
}

impl<'a> DoorUnits<'a> {
    /// The doors of `src`, which must be a dataset folder (the manifest names every
    /// operation's door before any stroke is read).
    pub fn new(src: &'a Source, opts: &ReadOptions) -> Result<Self, DatasetError> {
        let Some(d) = src.as_folder() else {
            return Err(DatasetError::Invalid {
                context: src.path().display().to_string(),
                message: format!(
                    "operations grouped by door need a dataset folder, not a {} source",
                    src.kind().as_str()
                ),
            });
        };
        let mut units = Vec::new();
        if !d.skipped().is_empty() {
            units.push(DoorUnit::Opening);
        }
        let mut index: HashMap<&str, usize> = HashMap::new();
        for (k, e) in d.entries().iter().enumerate() {
            let at = *index.entry(&e.door_id).or_insert_with(|| {
                units.push(DoorUnit::Door {
                    door_id: e.door_id.clone(),
                    entries: Vec::new(),
                });
                units.len() - 1
            });
            if let Some(DoorUnit::Door { entries, .. }) = units.get_mut(at) {
                entries.push(k);
            }
        }
        Ok(Self {
            part: Part {
                name: None,
                source: LeafRef::Folder(d),
            },
            opts: *opts,
            units: units.into_iter(),
        })
    }
}

impl DoorUnits<'_> {
    /// As [`new`](Self::new), with each door's operations in the order of their
    /// `started_at` (unknown times first, ties in manifest order): a door's history.
    pub fn by_time<'s>(src: &'s Source, opts: &ReadOptions) -> Result<DoorUnits<'s>, DatasetError> {
        let mut d = DoorUnits::new(src, opts)?;
        if let Some(f) = src.as_folder() {
            let e = f.entries();
            let key = |k: usize| e[k].started_at;
            let mut units: Vec<DoorUnit> = d.units.by_ref().collect();
            for u in &mut units {
                if let DoorUnit::Door { entries, .. } = u {
                    entries.sort_by_key(|&k| (key(k), k));
                }
            }
            d.units = units.into_iter();
        }
        Ok(d)
    }

    /// Only the first `n` operations of every door (and no opening unit).
    pub fn first(mut self, n: usize) -> Self {
        let units: Vec<DoorUnit> = self
            .units
            .by_ref()
            .filter_map(|u| match u {
                DoorUnit::Door {
                    door_id,
                    mut entries,
                } => {
                    entries.truncate(n);
                    Some(DoorUnit::Door { door_id, entries })
                }
                DoorUnit::Opening => None,
            })
            .collect();
        self.units = units.into_iter();
        self
    }
}

/// Reads the units of a [`DoorUnits`].
pub struct DoorReader<'a> {
    parts: [Part<'a>; 1],
    opts: ReadOptions,
}

impl UnitReader<DoorUnit> for DoorReader<'_> {
    type Scratch = WorkScratch;

    fn read(
        &self,
        unit: &DoorUnit,
        scratch: &mut WorkScratch,
        each: &mut dyn FnMut(Result<&Operation, Skipped>),
    ) -> Result<(), DatasetError> {
        let work = |kind| Work {
            part: 0,
            kind,
            end: Cursor::default(),
        };
        match unit {
            DoorUnit::Opening => read_work(
                &self.parts,
                &work(WorkKind::Opening),
                &self.opts,
                scratch,
                each,
            ),
            DoorUnit::Door { entries, .. } => {
                for &k in entries {
                    read_work(
                        &self.parts,
                        &work(WorkKind::Entry(k)),
                        &self.opts,
                        scratch,
                        each,
                    )?;
                }
                Ok(())
            }
        }
    }
}

impl<'a> Units for DoorUnits<'a> {
    type Unit = DoorUnit;
    type Reader = DoorReader<'a>;

    fn reader(&self) -> DoorReader<'a> {
        DoorReader {
            parts: [self.part],
            opts: self.opts,
        }
    }

    fn next_unit(&mut self) -> Option<Result<DoorUnit, DatasetError>> {
        self.units.next().map(Ok)
    }

    /// The door's operations.
    fn weight(&self, unit: &DoorUnit) -> u64 {
        match unit {
            DoorUnit::Opening => 1,
            DoorUnit::Door { entries, .. } => entries.len() as u64,
        }
    }
}
