//! Where a PostgreSQL history is: `--db postgres://USER@HOST:PORT/DB[?sslmode=…]`.
//!
//! The password is never in the URL (it would show in the process list and the logs):
//! a URL with one is refused. It comes from `--db-password-file FILE` (its first line)
//! or else the `PGPASSWORD` environment variable. TLS follows `sslmode`:
//! - `disable`: plain TCP;
//! - `prefer` (the default, as libpq's): TLS when the server offers it, plain otherwise;
//! - `require`, `verify-full`: TLS or no connection.
//!
//! Whenever TLS is used the server's certificate is verified (chain and host name, as
//! libpq's `verify-full`), against `sslrootcert=FILE` (PEM) or else the system's roots:
//! rustls has no unverified mode, and doorwatch adds none. rustls runs on the ring
//! provider only (never aws-lc).

use crate::store::error::{StoreError, pg};
use postgres::config::SslMode;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The most bytes read of a password file.
const MAX_PASSWORD_BYTES: u64 = 4096;

/// The `sslmode` of a URL.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SslChoice {
    /// Plain TCP.
    Disable,
    /// TLS if the server offers it.
    Prefer,
    /// TLS, verified, or no connection.
    Require,
    /// The same as `Require` (the certificate is verified either way).
    VerifyFull,
}

/// A parsed `postgres://` target with its password (kept out of every message).
#[derive(Clone)]
pub struct PgTarget {
    config: postgres::Config,
    shown: String,
    ssl: SslChoice,
    root_cert: Option<PathBuf>,
}

impl std::fmt::Debug for PgTarget {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PgTarget")
            .field("url", &self.shown)
            .field("ssl", &self.ssl)
            .finish_non_exhaustive()
    }
}

/// Whether `db` names a PostgreSQL database rather than a SQLite file.
pub fn is_postgres_url(db: &str) -> bool {
    db.starts_with("postgres://") || db.starts_with("postgresql://")
}

/// `url` with a password (of its user part, or a `password=` parameter) replaced by
/// `***`.
fn redacted(url: &str) -> String {
    let url = match url.split_once('?') {
        Some((base, query)) if query.split('&').any(|p| p.starts_with("password=")) => {
            let kept: Vec<&str> = query
                .split('&')
                .map(|p| {
                    if p.starts_with("password=") {
                        "password=***"
                    } else {
                        p
                    }
                })
                .collect();
            format!("{base}?{}", kept.join("&"))
        }
        _ => url.to_string(),
    };
    let Some((scheme, rest)) = url.split_once("://") else {
        return url;
    };
    let end = rest.find(['/', '?']).unwrap_or(rest.len());
    let (authority, tail) = rest.split_at(end);
    match authority.rsplit_once('@') {
        Some((user, host)) if user.contains(':') => {
            let name = user.split(':').next().unwrap_or("");
            format!("{scheme}://{name}:***@{host}{tail}")
        }
        _ => url.clone(),
    }
}

impl PgTarget {
    /// Parses `url`; the password from `password_file` (its first line) or `PGPASSWORD`.
    pub fn parse(url: &str, password_file: Option<&Path>) -> Result<PgTarget, StoreError> {
        let shown = redacted(url);
        let bad = |message: String| StoreError::DbUrl {
            url: shown.clone(),
            message,
        };
        let (base, query) = url.split_once('?').unwrap_or((url, ""));
        let mut ssl = SslChoice::Prefer;
        let mut root_cert = None;
        let mut kept = Vec::new();
        for pair in query.split('&').filter(|p| !p.is_empty()) {
            let (k, v) = pair.split_once('=').unwrap_or((pair, ""));
            match k {
                "sslmode" => {
                    ssl = match v {
                        "disable" => SslChoice::Disable,
                        "prefer" => SslChoice::Prefer,
                        "require" => SslChoice::Require,
                        "verify-full" => SslChoice::VerifyFull,
                        other => {
                            return Err(bad(format!(
                                "sslmode `{}`: use disable, prefer, require or verify-full",
                                other.escape_debug()
                            )));
                        }
                    }
                }
                "sslrootcert" => root_cert = Some(PathBuf::from(v)),
                "password" => return Err(bad(no_password_in_url())),
                _ => kept.push(pair),
            }
        }
        let rebuilt = if kept.is_empty() {
            base.to_string()
        } else {
            format!("{base}?{}", kept.join("&"))
        };
        let mut config: postgres::Config = rebuilt.parse().map_err(|e| bad(format!("{e}")))?;
        if config.get_password().is_some() {
            return Err(bad(no_password_in_url()));
        }
        if config.get_user().is_none() {
            return Err(bad("no user: postgres://USER@HOST:PORT/DB".into()));
        }
        let password = match password_file {
            Some(f) => Some(read_password(f).map_err(bad)?),
            None => std::env::var("PGPASSWORD").ok().filter(|p| !p.is_empty()),
        };
        if let Some(p) = password {
            config.password(p);
        }
        config.ssl_mode(match ssl {
            SslChoice::Disable => SslMode::Disable,
            SslChoice::Prefer => SslMode::Prefer,
            SslChoice::Require | SslChoice::VerifyFull => SslMode::Require,
        });
        if config.get_connect_timeout().is_none() {
            config.connect_timeout(Duration::from_secs(10));
        }
        config.application_name("doorwatch");
        Ok(PgTarget {
            config,
            shown,
            ssl,
            root_cert,
        })
    }

    /// The URL as shown in messages (never with a password).
    pub fn shown(&self) -> &str {
        &self.shown
    }

    /// The TLS choice.
    pub fn ssl(&self) -> SslChoice {
        self.ssl
    }

    /// Opens one connection.
    pub fn connect(&self) -> Result<postgres::Client, StoreError> {
        let e = pg(&self.shown);
        match self.ssl {
            SslChoice::Disable => self.config.connect(postgres::NoTls).map_err(e),
            _ => {
                let tls = tokio_postgres_rustls::MakeRustlsConnect::new(self.tls_config()?);
                self.config.connect(tls).map_err(e)
            }
        }
    }

    fn tls_config(&self) -> Result<rustls::ClientConfig, StoreError> {
        let bad = |message: String| StoreError::DbUrl {
            url: self.shown.clone(),
            message,
        };
        let mut roots = rustls::RootCertStore::empty();
        match &self.root_cert {
            Some(path) => {
                for c in crate::pem::certificates(path).map_err(|e| bad(e.to_string()))? {
                    roots
                        .add(c)
                        .map_err(|e| bad(format!("sslrootcert {}: {e}", path.display())))?;
                }
            }
            None => {
                for c in rustls_native_certs::load_native_certs().certs {
                    let _ = roots.add(c);
                }
            }
        }
        let provider = crate::transport::tls::ring_provider();
        Ok(rustls::ClientConfig::builder_with_provider(provider)
            .with_safe_default_protocol_versions()
            .map_err(|e| bad(e.to_string()))?
            .with_root_certificates(roots)
            .with_no_client_auth())
    }
}

fn no_password_in_url() -> String {
    "a password in the URL would show in the process list and the logs; \
     give it in PGPASSWORD or --db-password-file FILE"
        .into()
}

/// The first line of `path` (at most [`MAX_PASSWORD_BYTES`]).
fn read_password(path: &Path) -> Result<String, String> {
    use std::io::Read;
    let f =
        std::fs::File::open(path).map_err(|e| format!("password file {}: {e}", path.display()))?;
    let mut text = String::new();
    f.take(MAX_PASSWORD_BYTES + 1)
        .read_to_string(&mut text)
        .map_err(|e| format!("password file {}: {e}", path.display()))?;
    if text.len() as u64 > MAX_PASSWORD_BYTES {
        return Err(format!(
            "password file {}: longer than {MAX_PASSWORD_BYTES} bytes",
            path.display()
        ));
    }
    let line = text.lines().next().unwrap_or("").to_string();
    if line.is_empty() {
        return Err(format!(
            "password file {}: its first line is empty",
            path.display()
        ));
    }
    Ok(line)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls_with_passwords_are_refused_without_showing_them() {
        let e =
            PgTarget::parse("postgres://me:s3cret@127.0.0.1:5432/db", None).expect_err("refused");
        let text = e.to_string();
        assert!(!text.contains("s3cret"), "{text}");
        assert!(text.contains("PGPASSWORD"), "{text}");
        let e = PgTarget::parse("postgres://me@h/db?password=s3cret", None).expect_err("q");
        assert!(!e.to_string().contains("s3cret"));
        let e = PgTarget::parse("postgres://me@h/db?sslmode=allow", None).expect_err("mode");
        assert!(e.to_string().contains("verify-full"), "{e}");
        assert!(PgTarget::parse("postgres://h/db", None).is_err(), "no user");
        let t =
            PgTarget::parse("postgresql://me@127.0.0.1:5/db?sslmode=require", None).expect("ok");
        assert_eq!(t.ssl(), SslChoice::Require);
        assert_eq!(t.shown(), "postgresql://me@127.0.0.1:5/db?sslmode=require");
        assert!(!format!("{t:?}").contains("password"));
        assert!(is_postgres_url("postgres://x") && !is_postgres_url("history.sqlite"));
    }

    #[test]
    fn the_password_file_gives_its_first_line_and_is_bounded() {
        let dir = std::env::temp_dir().join(format!("doorwatch-pgpw-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let f = dir.join("pw");
        std::fs::write(&f, "pa ss\nignored\n").expect("write");
        assert_eq!(read_password(&f).expect("read"), "pa ss");
        std::fs::write(&f, "\n").expect("write");
        assert!(read_password(&f).is_err());
        std::fs::write(&f, vec![b'x'; 5000]).expect("write");
        assert!(read_password(&f).expect_err("big").contains("longer"));
        assert!(read_password(&dir.join("missing")).is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
