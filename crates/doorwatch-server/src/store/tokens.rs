//! API tokens in the history file: create (the secret is returned once, only its hash
//! stored), list, revoke, and the lookup the service makes for every request.

use super::error::{StoreError, sql};
use super::reads::SqliteReads;
use crate::auth::{AuthError, DoorPattern, Principal, Scope, Scopes, Secret, check_name};
use crate::time::{format_rfc3339_ms, now_ms};
use rusqlite::{Connection, OptionalExtension, params};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// A stored token, without its secret.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TokenRecord {
    /// The public id (the `dw_<id>_…` part).
    pub token_id: String,
    /// Its name.
    pub name: String,
    /// What it may do.
    pub scopes: Scopes,
    /// The doors an ingest token may write (`null`: all).
    pub doors: Option<DoorPattern>,
    /// When it was created (RFC 3339).
    pub created_at: String,
    /// When it was revoked (`null`: in force).
    pub revoked_at: Option<String>,
}

impl TokenRecord {
    /// Who a request with this token is.
    pub fn principal(&self) -> Principal {
        Principal {
            token_id: self.token_id.clone(),
            name: self.name.clone(),
            scopes: self.scopes,
            doors: self.doors.clone(),
        }
    }
}

pub(crate) const COLUMNS: &str = "token_id, name, scopes, doors, created_ms, revoked_ms";

fn record(path: &Path, r: &rusqlite::Row<'_>) -> Result<TokenRecord, StoreError> {
    let get = |e: rusqlite::Error| sql(path)(e);
    token_record(
        path,
        r.get(0).map_err(get)?,
        r.get(1).map_err(get)?,
        &r.get::<_, String>(2).map_err(get)?,
        r.get(3).map_err(get)?,
        r.get(4).map_err(get)?,
        r.get(5).map_err(get)?,
    )
}

/// A token from its stored columns ([`COLUMNS`]); either backend.
pub(crate) fn token_record(
    path: &Path,
    id: String,
    name: String,
    scopes: &str,
    doors: Option<String>,
    created_ms: i64,
    revoked_ms: Option<i64>,
) -> Result<TokenRecord, StoreError> {
    let corrupt = |message: String| StoreError::Corrupt {
        path: path.to_path_buf(),
        what: format!("token {id}"),
        message,
    };
    Ok(TokenRecord {
        token_id: id.clone(),
        name,
        scopes: Scopes::parse(scopes).map_err(|e| corrupt(e.to_string()))?,
        doors: doors
            .map(|d| DoorPattern::parse(&d))
            .transpose()
            .map_err(|e| corrupt(e.to_string()))?,
        created_at: format_rfc3339_ms(created_ms),
        revoked_at: revoked_ms.map(format_rfc3339_ms),
    })
}

/// The token table of one history (a SQLite file or a PostgreSQL database), for
/// `doorwatch token` (its own connection; the service may run meanwhile).
pub struct Tokens {
    db: TokensDb,
    path: PathBuf,
}

enum TokensDb {
    Sqlite(Connection),
    Postgres(Box<std::sync::Mutex<super::pg::tokens::PgTokens>>),
}

impl Tokens {
    /// Opens the history file (created and migrated if needed), or the PostgreSQL
    /// database of a `postgres://` URL (password from `PGPASSWORD`).
    pub fn open(path: &Path) -> Result<Tokens, StoreError> {
        Self::open_db(&super::DbTarget::parse(path, None)?)
    }

    /// Opens the history `target` names (created and migrated if needed).
    pub fn open_db(target: &super::DbTarget) -> Result<Tokens, StoreError> {
        match target {
            super::DbTarget::Sqlite(path) => Ok(Tokens {
                db: TokensDb::Sqlite(super::schema::open_writer(path)?),
                path: path.clone(),
            }),
            super::DbTarget::Postgres(t) => Ok(Tokens {
                db: TokensDb::Postgres(Box::new(std::sync::Mutex::new(
                    super::pg::tokens::PgTokens::open(t)?,
                ))),
                path: PathBuf::from(t.shown()),
            }),
        }
    }

    fn pg(&self) -> Option<std::sync::MutexGuard<'_, super::pg::tokens::PgTokens>> {
        match &self.db {
            TokensDb::Postgres(m) => Some(m.lock().unwrap_or_else(|p| p.into_inner())),
            TokensDb::Sqlite(_) => None,
        }
    }

    fn name_taken(&self, name: &str) -> Result<bool, StoreError> {
        match &self.db {
            TokensDb::Sqlite(c) => Ok(c
                .query_row("SELECT 1 FROM tokens WHERE name = ?1", [name], |_| Ok(true))
                .optional()
                .map_err(sql(&self.path))?
                .is_some()),
            TokensDb::Postgres(_) => self.pg().map_or(Ok(false), |mut p| p.name_taken(name)),
        }
    }

    /// Creates a token; returns its record and its text (shown once, stored nowhere).
    pub fn create(
        &self,
        name: &str,
        scopes: Scopes,
        doors: Option<DoorPattern>,
    ) -> Result<(TokenRecord, String), StoreError> {
        check_name(name)?;
        if doors.is_some() && !scopes.has(Scope::Ingest) {
            return Err(AuthError::PatternWithoutIngest.into());
        }
        if self.name_taken(name)? {
            return Err(StoreError::TokenExists { name: name.into() });
        }
        let secret = Secret::generate()?;
        let now = now_ms();
        let doors_text = doors.as_ref().map(|d| d.to_string());
        match &self.db {
            TokensDb::Sqlite(c) => {
                c.execute(
                    "INSERT INTO tokens (token_id, name, scopes, doors, secret_hash, created_ms)
                     VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
                    params![
                        secret.id,
                        name,
                        scopes.to_string(),
                        doors_text,
                        &secret.hash()[..],
                        now
                    ],
                )
                .map_err(sql(&self.path))?;
            }
            TokensDb::Postgres(_) => {
                if let Some(mut p) = self.pg() {
                    p.insert(
                        &secret.id,
                        name,
                        &scopes.to_string(),
                        doors_text.as_deref(),
                        &secret.hash()[..],
                        now,
                    )?;
                }
            }
        }
        let rec = TokenRecord {
            token_id: secret.id.clone(),
            name: name.into(),
            scopes,
            doors,
            created_at: format_rfc3339_ms(now),
            revoked_at: None,
        };
        Ok((rec, secret.text()))
    }

    /// Every token, oldest first.
    pub fn list(&self) -> Result<Vec<TokenRecord>, StoreError> {
        match &self.db {
            TokensDb::Sqlite(c) => list(c, &self.path),
            TokensDb::Postgres(_) => self.pg().map_or(Ok(Vec::new()), |mut p| p.list()),
        }
    }

    /// Revokes the token with this name or id (at once for new requests; the service
    /// caches a looked-up token for at most [`crate::access::TOKEN_CACHE_MS`]).
    pub fn revoke(&self, name_or_id: &str) -> Result<TokenRecord, StoreError> {
        let n = match &self.db {
            TokensDb::Sqlite(c) => c
                .execute(
                    "UPDATE tokens SET revoked_ms = ?2
                     WHERE (name = ?1 OR token_id = ?1) AND revoked_ms IS NULL",
                    params![name_or_id, now_ms()],
                )
                .map_err(sql(&self.path))?,
            TokensDb::Postgres(_) => self
                .pg()
                .map_or(Ok(0), |mut p| p.revoke(name_or_id, now_ms()))?,
        };
        let found = self
            .list()?
            .into_iter()
            .find(|t| t.name == name_or_id || t.token_id == name_or_id);
        match found {
            Some(t) if n == 1 || t.revoked_at.is_some() => Ok(t),
            _ => Err(StoreError::NotFound {
                what: format!("token `{name_or_id}`"),
            }),
        }
    }
}

fn list(conn: &Connection, path: &Path) -> Result<Vec<TokenRecord>, StoreError> {
    let e = sql(path);
    let mut st = conn
        .prepare(&format!(
            "SELECT {COLUMNS} FROM tokens ORDER BY created_ms, token_id"
        ))
        .map_err(&e)?;
    let mut rows = st.query([]).map_err(&e)?;
    let mut out = Vec::new();
    while let Some(r) = rows.next().map_err(&e)? {
        out.push(record(path, r)?);
    }
    Ok(out)
}

impl SqliteReads {
    /// The token with this id and the hash of its secret (`None`: no such token).
    pub fn token(&self, token_id: &str) -> Result<Option<(TokenRecord, Vec<u8>)>, StoreError> {
        let path = self.path.clone();
        let found = self.read(|c| {
            c.query_row(
                &format!("SELECT {COLUMNS}, secret_hash FROM tokens WHERE token_id = ?1"),
                [token_id],
                |r| {
                    let hash: Vec<u8> = r.get(6)?;
                    Ok((record(&path, r), hash))
                },
            )
            .optional()
        })?;
        match found {
            Some((rec, hash)) => Ok(Some((rec?, hash))),
            None => Ok(None),
        }
    }

    /// Every token (for `GET /api/v1/tokens`).
    pub fn tokens(&self) -> Result<Vec<TokenRecord>, StoreError> {
        let path = self.path.clone();
        self.read(|c| Ok(list(c, &path)))?
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::store::Store;
    use crate::store::testutil::temp;

    #[test]
    fn created_tokens_are_found_by_id_listed_and_revoked() {
        let path = temp("tokens");
        let t = Tokens::open(&path).expect("open");
        let (rec, text) = t
            .create(
                "train-01",
                Scopes::of(&[Scope::Ingest]),
                Some(DoorPattern::parse("T01-*").expect("pattern")),
            )
            .expect("create");
        assert!(text.starts_with(&format!("dw_{}_", rec.token_id)));
        assert!(matches!(
            t.create("train-01", Scopes::of(&[Scope::Read]), None),
            Err(StoreError::TokenExists { .. })
        ));
        assert!(matches!(
            t.create("r", Scopes::of(&[Scope::Read]), rec.doors.clone()),
            Err(StoreError::Auth(AuthError::PatternWithoutIngest))
        ));
        assert!(matches!(
            t.create("bad name", Scopes::of(&[Scope::Read]), None),
            Err(StoreError::Auth(AuthError::Name(_)))
        ));
        let store = Store::open(&path, false, 16, None).expect("store");
        let secret = Secret::parse(&text).expect("parse");
        let (found, hash) = store.token(&secret.id).expect("read").expect("found");
        assert_eq!(found, rec);
        assert!(secret.verify(&hash));
        // The table holds the hash, never the text.
        let c = Connection::open(&path).expect("conn");
        let stored: Vec<u8> = c
            .query_row("SELECT secret_hash FROM tokens", [], |r| r.get(0))
            .expect("hash");
        assert_eq!(stored, secret.hash().to_vec());
        assert!(!String::from_utf8_lossy(&stored).contains(&text[20..]));
        let gone = t.revoke("train-01").expect("revoke");
        assert!(gone.revoked_at.is_some());
        assert!(
            store
                .token(&secret.id)
                .expect("read")
                .expect("kept")
                .0
                .revoked_at
                .is_some()
        );
        assert!(matches!(
            t.revoke("nobody"),
            Err(StoreError::NotFound { .. })
        ));
        assert_eq!(store.tokens().expect("list").len(), 1);
    }
}
