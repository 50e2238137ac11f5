//! API tokens in PostgreSQL, for `doorwatch token --db postgres://…` (the rules are
//! [`crate::store::Tokens`]'; this is only its storage).

use super::PgConn;
use super::target::PgTarget;
use crate::store::error::{StoreError, pg};
use crate::store::tokens::TokenRecord;

/// One connection to a PostgreSQL history, migrated.
pub(crate) struct PgTokens {
    conn: PgConn,
}

impl PgTokens {
    pub(crate) fn open(t: &PgTarget) -> Result<PgTokens, StoreError> {
        let mut conn = PgConn::connect(t)?;
        let db = t.shown().to_string();
        conn.with(|c| super::schema::migrate(c, &db))?;
        Ok(PgTokens { conn })
    }

    pub(crate) fn name_taken(&mut self, name: &str) -> Result<bool, StoreError> {
        let db = self.conn.db().to_string();
        self.conn.with(|c| {
            c.query_opt("SELECT 1 FROM tokens WHERE name = $1", &[&name])
                .map(|r| r.is_some())
                .map_err(pg(&db))
        })
    }

    pub(crate) fn insert(
        &mut self,
        id: &str,
        name: &str,
        scopes: &str,
        doors: Option<&str>,
        hash: &[u8],
        now: i64,
    ) -> Result<(), StoreError> {
        let db = self.conn.db().to_string();
        self.conn.with(|c| {
            c.execute(
                "INSERT INTO tokens (token_id, name, scopes, doors, secret_hash, created_ms)
                 VALUES ($1, $2, $3, $4, $5, $6)",
                &[&id, &name, &scopes, &doors, &hash, &now],
            )
            .map(|_| ())
            .map_err(pg(&db))
        })
    }

    pub(crate) fn revoke(&mut self, name_or_id: &str, now: i64) -> Result<usize, StoreError> {
        let db = self.conn.db().to_string();
        self.conn.with(|c| {
            c.execute(
                "UPDATE tokens SET revoked_ms = $2
                 WHERE (name = $1 OR token_id = $1) AND revoked_ms IS NULL",
                &[&name_or_id, &now],
            )
            .map(|n| n as usize)
            .map_err(pg(&db))
        })
    }

    pub(crate) fn list(&mut self) -> Result<Vec<TokenRecord>, StoreError> {
        let db = self.conn.db().to_string();
        self.conn.with(|c| super::queries::token_list(c, &db))
    }
}
