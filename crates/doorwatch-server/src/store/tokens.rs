//! API tokens in the history file: create (the secret is returned once, only its hash
//! stored), list, revoke, and the lookup the service makes for every request.

use super::Store;
use super::error::{StoreError, sql};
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

const COLUMNS: &str = "token_id, name, scopes, doors, created_ms, revoked_ms";

fn record(path: &Path, r: &rusqlite::Row<'_>) -> Result<TokenRecord, StoreError> {
    let get = |e: rusqlite::Error| sql(path)(e);
    let id: String = r.get(0).map_err(get)?;
    let corrupt = |message: String| StoreError::Corrupt {
        path: path.to_path_buf(),
        what: format!("token {id}"),
        message,
    };
    let scopes: String = r.get(2).map_err(get)?;
    let doors: Option<String> = r.get(3).map_err(get)?;
    let revoked: Option<i64> = r.get(5).map_err(get)?;
    Ok(TokenRecord {
        token_id: id.clone(),
        name: r.get(1).map_err(get)?,
        scopes: Scopes::parse(&scopes).map_err(|e| corrupt(e.to_string()))?,
        doors: doors
            .map(|d| DoorPattern::parse(&d))
            .transpose()
            .map_err(|e| corrupt(e.to_string()))?,
        created_at: format_rfc3339_ms(r.get(4).map_err(get)?),
        revoked_at: revoked.map(format_rfc3339_ms),
    })
}

/// The token table of one history file, for `doorwatch token` (its own connection;
/// the service may run meanwhile).
pub struct Tokens {
    conn: Connection,
    path: PathBuf,
}

impl Tokens {
    /// Opens the history file (created and migrated if needed).
    pub fn open(path: &Path) -> Result<Tokens, StoreError> {
        Ok(Tokens {
            conn: super::schema::open_writer(path)?,
            path: path.to_path_buf(),
        })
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
        let e = sql(&self.path);
        let taken: bool = self
            .conn
            .query_row("SELECT 1 FROM tokens WHERE name = ?1", [name], |_| Ok(true))
            .optional()
            .map_err(&e)?
            .is_some();
        if taken {
            return Err(StoreError::TokenExists { name: name.into() });
        }
        let secret = Secret::generate()?;
        let now = now_ms();
        self.conn
            .execute(
                "INSERT INTO tokens (token_id, name, scopes, doors, secret_hash, created_ms)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
                params![
                    secret.id,
                    name,
                    scopes.to_string(),
                    doors.as_ref().map(|d| d.to_string()),
                    &secret.hash()[..],
                    now
                ],
            )
            .map_err(&e)?;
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
        list(&self.conn, &self.path)
    }

    /// Revokes the token with this name or id (at once for new requests; the service
    /// caches a looked-up token for at most [`crate::access::TOKEN_CACHE_MS`]).
    pub fn revoke(&self, name_or_id: &str) -> Result<TokenRecord, StoreError> {
        let e = sql(&self.path);
        let n = self
            .conn
            .execute(
                "UPDATE tokens SET revoked_ms = ?2
                 WHERE (name = ?1 OR token_id = ?1) AND revoked_ms IS NULL",
                params![name_or_id, now_ms()],
            )
            .map_err(&e)?;
        let found = list(&self.conn, &self.path)?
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

impl Store {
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
