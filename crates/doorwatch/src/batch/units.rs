//! [`SourceUnits`]: the units of a [`Source`] as the [`WorkReader`] hands them out.

use super::{UnitReader, Units};
use crate::Operation;
#[cfg(feature = "parquet")]
use crate::dataset::LeafRef;
use crate::dataset::{
    Cursor, DatasetError, Part, ReadOptions, Skipped, Source, Work, WorkKind, WorkReader,
    WorkScratch, read_work,
};

/// The units of a source in order, from a [`Cursor`] (resumable): one folder entry, one
/// JSON Lines line, one Parquet row group, or the operations a folder left out when it
/// was opened. Each [`Work`] unit says which part (archive member) it belongs to and
/// the cursor just after it.
pub struct SourceUnits<'a> {
    reader: WorkReader<'a>,
}

impl<'a> SourceUnits<'a> {
    /// The units of `src` from `start` (`Cursor::default()` for the beginning).
    pub fn new(src: &'a Source, opts: &ReadOptions, start: Cursor) -> Result<Self, DatasetError> {
        Ok(Self {
            reader: WorkReader::new(src, opts, start)?,
        })
    }

    /// The datasets read (archive members, or the source itself).
    pub fn parts(&self) -> &[Part<'a>] {
        self.reader.parts()
    }
}

/// Reads the units of a [`SourceUnits`].
pub struct SourceReader<'a> {
    parts: Vec<Part<'a>>,
    opts: ReadOptions,
}

impl UnitReader<Work> for SourceReader<'_> {
    type Scratch = WorkScratch;

    fn read(
        &self,
        unit: &Work,
        scratch: &mut WorkScratch,
        each: &mut dyn FnMut(Result<&Operation, Skipped>),
    ) -> Result<(), DatasetError> {
        read_work(&self.parts, unit, &self.opts, scratch, each)
    }
}

impl<'a> Units for SourceUnits<'a> {
    type Unit = Work;
    type Reader = SourceReader<'a>;

    fn reader(&self) -> SourceReader<'a> {
        SourceReader {
            parts: self.reader.parts().to_vec(),
            opts: *self.reader.options(),
        }
    }

    fn next_unit(&mut self) -> Option<Result<Work, DatasetError>> {
        self.reader.next_work()
    }

    /// A JSON Lines operation counts 2 (parsing costs more than a folder's CSV), a
    /// Parquet row group half its rows.
    fn weight(&self, unit: &Work) -> u64 {
        match (
            &unit.kind,
            self.reader.parts().get(unit.part).map(|p| p.source),
        ) {
            #[cfg(feature = "parquet")]
            (WorkKind::RowGroup(g), Some(LeafRef::Parquet(q))) => (q.group_rows(*g) / 2).max(1),
            (WorkKind::Line(..), _) => 2,
            _ => 1,
        }
    }

    fn recycle(&mut self, unit: Work) {
        self.reader.recycle(unit);
    }
}
