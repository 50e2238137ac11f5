//! Joining the stroke rows of a record batch into operations (two adjacent rows that
//! agree on the operation's fields), with the row and operation named in every error.

use super::columns::{Cols, ListCol, StrCol, TimeCol, list_col, str_col};
use super::{PARQUET_COLUMNS, ParquetSource, invalid};
use crate::dataset::folder::Skipped;
use crate::dataset::{DatasetError, Direction, Operation, Stroke};
use arrow_array::Array;
use arrow_array::RecordBatch;
use arrow_array::cast::AsArray;
use arrow_array::types::Float64Type;
use jiff::Timestamp;

/// One stroke row read but not yet joined with its partner.
pub(super) struct Pending {
    pub(super) row: u64,
    pub(super) operation_id: String,
    pub(super) door_id: String,
    pub(super) profile_s: f64,
    pub(super) label: Option<String>,
    pub(super) started_at: Option<Timestamp>,
    pub(super) ambient_c: Option<f64>,
    pub(super) direction: Direction,
    pub(super) stroke: Stroke,
}

/// Joins consecutive rows into operations.
pub(super) struct Pairing<'a> {
    pub(super) src: &'a ParquetSource,
    /// File row of the next row.
    pub(super) row: u64,
    pub(super) pending: Option<Pending>,
    /// The operation of the last bad row, whose partner row is left out with it.
    pub(super) bad: Option<String>,
    pub(super) fail: bool,
}

impl Pairing<'_> {
    pub(super) fn cols<'b>(&self, batch: &'b RecordBatch) -> Result<Cols<'b>, DatasetError> {
        let by = |name: &str| {
            batch
                .column_by_name(name)
                .ok_or_else(|| invalid(&self.src.path, format!("column `{name}` not decoded")))
        };
        let bad = |name: &str| {
            invalid(
                &self.src.path,
                format!("column `{name}` has an unexpected type"),
            )
        };
        let s = |name: &str| -> Result<StrCol<'b>, DatasetError> {
            str_col(by(name)?).ok_or_else(|| bad(name))
        };
        let l = |name: &str| -> Result<ListCol<'b>, DatasetError> {
            list_col(by(name)?).ok_or_else(|| bad(name))
        };
        Ok(Cols {
            id: s("operation_id")?,
            door: s("door_id")?,
            dir: s("direction")?,
            profile: by("profile_s")?
                .as_primitive_opt::<Float64Type>()
                .ok_or_else(|| bad("profile_s"))?,
            label: s("label")?,
            lists: [
                l("time_s")?,
                l("current_a")?,
                l("voltage_v")?,
                l("angle_rad")?,
            ],
            started_at: match batch.column_by_name("started_at") {
                Some(a) => Some(TimeCol::of(a).ok_or_else(|| bad("started_at"))?),
                None => None,
            },
            ambient_c: match batch.column_by_name("ambient_c") {
                Some(a) => Some(
                    a.as_primitive_opt::<Float64Type>()
                        .ok_or_else(|| bad("ambient_c"))?,
                ),
                None => None,
            },
        })
    }

    /// Reports `e` for operation `id`: returned in fail mode, handed to `each` otherwise.
    pub(super) fn problem(
        &self,
        id: Option<String>,
        error: DatasetError,
        each: &mut dyn FnMut(Result<&Operation, Skipped>),
    ) -> Result<(), DatasetError> {
        if self.fail {
            return Err(error);
        }
        each(Err(Skipped {
            operation_id: id,
            error,
        }));
        Ok(())
    }

    pub(super) fn batch(
        &mut self,
        batch: &RecordBatch,
        op: &mut Operation,
        each: &mut dyn FnMut(Result<&Operation, Skipped>),
    ) -> Result<(), DatasetError> {
        let c = self.cols(batch)?;
        for i in 0..batch.num_rows() {
            let row = self.row;
            self.row += 1;
            let id = c.id.get(i);
            let ctx = |m: String| DatasetError::Invalid {
                context: self.src.row_context(row, id),
                message: m,
            };
            // One row → a stroke with its header fields, or the problem.
            let parsed = (|| -> Result<Pending, String> {
                let operation_id = id
                    .filter(|s| !s.is_empty())
                    .ok_or("`operation_id` is null or empty")?;
                let door_id = c
                    .door
                    .get(i)
                    .filter(|s| !s.is_empty())
                    .ok_or("`door_id` is null or empty")?;
                let direction: Direction = c
                    .dir
                    .get(i)
                    .ok_or("`direction` is null")?
                    .parse()
                    .map_err(|e| format!("`direction`: {e}"))?;
                if c.profile.is_null(i) {
                    return Err("`profile_s` is null".into());
                }
                let label = c.label.get(i).filter(|s| !s.is_empty()).map(str::to_string);
                let started_at = match &c.started_at {
                    Some(t) => t.get(i)?,
                    None => None,
                };
                let ambient_c = c
                    .ambient_c
                    .and_then(|a| (!a.is_null(i)).then(|| a.value(i)));
                let mut stroke = Stroke::default();
                for (k, (col, out)) in c
                    .lists
                    .iter()
                    .zip([
                        &mut stroke.time_s,
                        &mut stroke.current_a,
                        &mut stroke.voltage_v,
                        &mut stroke.angle_rad,
                    ])
                    .enumerate()
                {
                    let v = col
                        .get(i)
                        .map_err(|m| format!("`{}` {m}", PARQUET_COLUMNS[5 + k]))?;
                    out.extend_from_slice(v);
                }
                Ok(Pending {
                    row,
                    operation_id: operation_id.to_string(),
                    door_id: door_id.to_string(),
                    profile_s: c.profile.value(i),
                    label,
                    started_at,
                    ambient_c,
                    direction,
                    stroke,
                })
            })();
            let cur = match parsed {
                Ok(p) => p,
                Err(m) => {
                    // A bad row: its partner (if it is the pending one) goes with it.
                    if let Some(p) = self.pending.take()
                        && Some(p.operation_id.as_str()) != id
                    {
                        self.orphan(p, each)?;
                    }
                    self.bad = id.map(str::to_string);
                    self.problem(id.map(str::to_string), ctx(m), each)?;
                    continue;
                }
            };
            if self.pending.is_none() && self.bad.as_deref() == Some(cur.operation_id.as_str()) {
                // The partner of a bad row: its operation is already reported.
                self.bad = None;
                continue;
            }
            self.bad = None;
            match self.pending.take() {
                None => self.pending = Some(cur),
                Some(p) if p.operation_id != cur.operation_id => {
                    self.orphan(p, each)?;
                    self.pending = Some(cur);
                }
                Some(p) => self.join(p, cur, op, each)?,
            }
        }
        Ok(())
    }

    pub(super) fn orphan(
        &self,
        p: Pending,
        each: &mut dyn FnMut(Result<&Operation, Skipped>),
    ) -> Result<(), DatasetError> {
        let e = DatasetError::Invalid {
            context: self.src.row_context(p.row, Some(&p.operation_id)),
            message: format!(
                "the {} stroke has no partner: the two strokes of an operation must be \
                 adjacent rows of one row group",
                p.direction
            ),
        };
        self.problem(Some(p.operation_id), e, each)
    }

    pub(super) fn join(
        &self,
        a: Pending,
        b: Pending,
        op: &mut Operation,
        each: &mut dyn FnMut(Result<&Operation, Skipped>),
    ) -> Result<(), DatasetError> {
        let ctx = format!(
            "{}: rows {}–{} (operation `{}`)",
            self.src.path.display(),
            a.row + 1,
            b.row + 1,
            a.operation_id
        );
        let mismatch = if a.direction == b.direction {
            Some(format!("both strokes are `{}`", a.direction))
        } else if a.door_id != b.door_id {
            Some(format!(
                "`door_id` differs: `{}` and `{}`",
                a.door_id, b.door_id
            ))
        } else if a.profile_s.to_bits() != b.profile_s.to_bits() {
            Some(format!(
                "`profile_s` differs: {} and {}",
                a.profile_s, b.profile_s
            ))
        } else if a.label != b.label {
            Some("`label` differs between the two strokes".to_string())
        } else if a.started_at != b.started_at {
            Some("`started_at` differs between the two strokes".to_string())
        } else if a.ambient_c.map(f64::to_bits) != b.ambient_c.map(f64::to_bits) {
            Some("`ambient_c` differs between the two strokes".to_string())
        } else {
            None
        };
        if let Some(m) = mismatch {
            let e = DatasetError::Invalid {
                context: ctx,
                message: m,
            };
            return self.problem(Some(a.operation_id), e, each);
        }
        let (open, close) = if a.direction == Direction::Open {
            (a, b)
        } else {
            (b, a)
        };
        op.operation_id = open.operation_id;
        op.door_id = open.door_id;
        op.profile_s = open.profile_s;
        op.label = open.label;
        op.started_at = open.started_at;
        op.ambient_c = open.ambient_c;
        op.strokes.open = open.stroke;
        op.strokes.close = close.stroke;
        if let Err(m) = op.validate() {
            let e = DatasetError::Invalid {
                context: ctx,
                message: m,
            };
            return self.problem(Some(op.operation_id.clone()), e, each);
        }
        each(Ok(op));
        Ok(())
    }

    pub(super) fn finish(
        mut self,
        each: &mut dyn FnMut(Result<&Operation, Skipped>),
    ) -> Result<(), DatasetError> {
        match self.pending.take() {
            Some(p) => self.orphan(p, each),
            None => Ok(()),
        }
    }
}
