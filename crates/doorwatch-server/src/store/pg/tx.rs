//! One PostgreSQL write transaction of the writer: the transaction, a cache of
//! prepared statements (kept by the connection across transactions), and the error of
//! each step. Implements [`BookDb`] so that the writer's book of doors reads and writes
//! door states through it.

use crate::store::book::BookDb;
use crate::store::error::BatchError;
use doorwatch::door::STATE_VERSION;
use postgres::types::ToSql;
use postgres::{Row, Statement, Transaction};
use std::cell::RefCell;
use std::collections::HashMap;
use std::path::Path;

/// Statements prepared on the writer's connection, by text.
pub(crate) type Prepared = HashMap<&'static str, Statement>;

/// Parameters of a statement.
pub(crate) type Params<'p> = &'p [&'p (dyn ToSql + Sync)];

/// The writer's open transaction.
pub(crate) struct PgTx<'c, 'p> {
    tx: RefCell<Transaction<'c>>,
    prepared: &'p RefCell<Prepared>,
    pub(crate) db: &'p str,
}

/// The [`BatchError`] of a failed step.
pub(crate) fn step_err(db: &str, step: &'static str) -> impl Fn(postgres::Error) -> BatchError {
    let db = db.to_string();
    move |source| BatchError::Postgres {
        db: db.clone(),
        step,
        source,
    }
}

impl<'c, 'p> PgTx<'c, 'p> {
    pub(crate) fn new(tx: Transaction<'c>, prepared: &'p RefCell<Prepared>, db: &'p str) -> Self {
        PgTx {
            tx: RefCell::new(tx),
            prepared,
            db,
        }
    }

    /// The database as a path, for the errors that name one.
    pub(crate) fn path(&self) -> &Path {
        Path::new(self.db)
    }

    fn statement(&self, text: &'static str) -> Result<Statement, BatchError> {
        if let Some(s) = self.prepared.borrow().get(text) {
            return Ok(s.clone());
        }
        let s = self
            .tx
            .borrow_mut()
            .prepare(text)
            .map_err(step_err(self.db, "prepare"))?;
        self.prepared.borrow_mut().insert(text, s.clone());
        Ok(s)
    }

    /// Runs a statement; the rows it changed.
    pub(crate) fn execute(
        &self,
        step: &'static str,
        text: &'static str,
        params: Params<'_>,
    ) -> Result<u64, BatchError> {
        let st = self.statement(text)?;
        self.tx
            .borrow_mut()
            .execute(&st, params)
            .map_err(step_err(self.db, step))
    }

    /// The rows of a query.
    pub(crate) fn query(
        &self,
        step: &'static str,
        text: &'static str,
        params: Params<'_>,
    ) -> Result<Vec<Row>, BatchError> {
        let st = self.statement(text)?;
        self.tx
            .borrow_mut()
            .query(&st, params)
            .map_err(step_err(self.db, step))
    }

    /// The row of a query that returns at most one.
    pub(crate) fn query_opt(
        &self,
        step: &'static str,
        text: &'static str,
        params: Params<'_>,
    ) -> Result<Option<Row>, BatchError> {
        Ok(self.query(step, text, params)?.into_iter().next())
    }

    /// Runs statements built at run time (not prepared; DDL).
    pub(crate) fn batch(&self, step: &'static str, text: &str) -> Result<(), BatchError> {
        self.tx
            .borrow_mut()
            .batch_execute(text)
            .map_err(step_err(self.db, step))
    }

    /// The rows of a query built at run time.
    pub(crate) fn query_text(
        &self,
        step: &'static str,
        text: &str,
        params: Params<'_>,
    ) -> Result<Vec<Row>, BatchError> {
        self.tx
            .borrow_mut()
            .query(text, params)
            .map_err(step_err(self.db, step))
    }

    /// Commits.
    pub(crate) fn commit(self) -> Result<(), BatchError> {
        let db = self.db;
        self.tx
            .into_inner()
            .commit()
            .map_err(step_err(db, "commit"))
    }
}

/// A column of a row, or a [`BatchError`] naming it.
pub(crate) fn col<'r, T: postgres::types::FromSql<'r>>(
    db: &str,
    r: &'r Row,
    i: usize,
) -> Result<T, BatchError> {
    r.try_get(i).map_err(step_err(db, "read column"))
}

impl BookDb for PgTx<'_, '_> {
    fn read_state(
        &self,
        _path: &Path,
        door_id: &str,
    ) -> Result<Option<(i64, String, Option<String>)>, BatchError> {
        let row = self.query_opt(
            "read door state",
            "SELECT version, state, report FROM door_state WHERE door_id = $1",
            &[&door_id],
        )?;
        row.map(|r| {
            Ok((
                col(self.db, &r, 0)?,
                col(self.db, &r, 1)?,
                col(self.db, &r, 2)?,
            ))
        })
        .transpose()
    }

    fn read_active_alarm(&self, _path: &Path, door_id: &str) -> Result<Option<i64>, BatchError> {
        let row = self.query_opt(
            "find active alarm",
            "SELECT max(alarm_id) FROM alarms WHERE door_id = $1 AND state <> 'closed'",
            &[&door_id],
        )?;
        match row {
            Some(r) => col(self.db, &r, 0),
            None => Ok(None),
        }
    }

    fn write_state(
        &self,
        _path: &Path,
        door_id: &str,
        state: &str,
        report: Option<&str>,
        seq: i64,
    ) -> Result<(), BatchError> {
        self.execute(
            "write door state",
            "INSERT INTO door_state (door_id, version, state, report, updated_seq)
             VALUES ($1, $2, $3, $4, $5)
             ON CONFLICT (door_id) DO UPDATE SET version = excluded.version,
                state = excluded.state, report = excluded.report,
                updated_seq = excluded.updated_seq",
            &[&door_id, &i64::from(STATE_VERSION), &state, &report, &seq],
        )?;
        Ok(())
    }
}

/// The error of a statement that returned no row where one was due.
pub(crate) fn no_row(db: &str, what: &str) -> BatchError {
    BatchError::Corrupt {
        path: db.into(),
        what: what.into(),
        message: "the statement returned no row".into(),
    }
}
