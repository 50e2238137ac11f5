//! Connecting to an MQTT broker, shared by the service ([`crate::mqtt`]) and `replay`:
//! the broker URL (`mqtt://` plain TCP, `mqtts://` TLS), the login (user name and
//! password) and the TLS settings (CA file, optional client certificate and key), turned
//! into rumqttc options. TLS is rustls with the *ring* provider only.

use rumqttc::v5::MqttOptions;
use rumqttc::v5::mqttbytes::v5::ConnectReturnCode;
use rumqttc::{TlsConfiguration, Transport};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use tokio_rustls::rustls;
use tokio_rustls::rustls::pki_types::{CertificateDer, PrivateKeyDer};

/// Largest password read from a file or the environment, bytes.
pub const MAX_PASSWORD_BYTES: usize = 4096;

/// Why a broker connection could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum ConnectError {
    /// The URL is not `mqtt://HOST[:PORT]` or `mqtts://HOST[:PORT]`.
    #[error("`{url}`: {message}")]
    Url {
        /// The URL.
        url: String,
        /// What is wrong.
        message: String,
    },
    /// A setting contradicts another (a key without a certificate, TLS files on plain TCP).
    #[error("{0}")]
    Setting(String),
    /// A PEM file could not be read or holds nothing usable.
    #[error("{what} {path}: {message}")]
    Pem {
        /// Which file (`CA file`, `client certificate`, `client key`).
        what: &'static str,
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// rustls refused the configuration (e.g. a key that does not match the certificate).
    #[error("TLS setup: {0}")]
    Tls(String),
}

/// A broker address: host, port, and whether it speaks TLS.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BrokerAddr {
    /// Host name or IP address (no brackets).
    pub host: String,
    /// TCP port (default 1883, or 8883 with TLS).
    pub port: u16,
    /// `mqtts://`.
    pub tls: bool,
}

/// Parses `mqtt://HOST[:PORT]` (also `tcp://`; port 1883 by default) or
/// `mqtts://HOST[:PORT]` (also `ssl://`; TLS, port 8883 by default).
pub fn parse_broker_url(url: &str) -> Result<BrokerAddr, ConnectError> {
    let bad = |message: &str| ConnectError::Url {
        url: url.to_string(),
        message: message.to_string(),
    };
    const USAGE: &str = "expected mqtt://HOST[:PORT] or mqtts://HOST[:PORT]";
    let (rest, tls) = if let Some(r) = url.strip_prefix("mqtts://") {
        (r, true)
    } else if let Some(r) = url.strip_prefix("ssl://") {
        (r, true)
    } else if let Some(r) = url.strip_prefix("mqtt://") {
        (r, false)
    } else if let Some(r) = url.strip_prefix("tcp://") {
        (r, false)
    } else {
        return Err(bad(USAGE));
    };
    let default_port = if tls { 8883 } else { 1883 };
    let rest = rest.trim_end_matches('/');
    let (host, port) = match rest.rsplit_once(':') {
        Some((h, p)) if !h.ends_with(']') || h.starts_with('[') => {
            let port = p
                .parse::<u16>()
                .map_err(|_| bad(&format!("port `{p}` is not a number 1–65535")))?;
            (
                h.trim_start_matches('[').trim_end_matches(']').to_string(),
                port,
            )
        }
        _ => (rest.to_string(), default_port),
    };
    if host.is_empty() || host.contains(['/', '?', '@', '[', ']']) || port == 0 {
        return Err(bad(USAGE));
    }
    Ok(BrokerAddr { host, port, tls })
}

/// The login and TLS settings of a broker connection. The password is never serialised
/// and never shown by `Debug`.
#[derive(Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MqttAuth {
    /// User name of the MQTT login.
    pub username: Option<String>,
    /// Password of the MQTT login (needs `username`).
    #[serde(skip_serializing)]
    pub password: Option<String>,
    /// PEM file of the CA certificates that sign the broker's certificate (`mqtts://`);
    /// default: the system's roots.
    pub ca_file: Option<PathBuf>,
    /// PEM file of the client certificate (chain), for brokers that require one.
    pub cert_file: Option<PathBuf>,
    /// PEM file of the client certificate's private key.
    pub key_file: Option<PathBuf>,
}

impl std::fmt::Debug for MqttAuth {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MqttAuth")
            .field("username", &self.username)
            .field("password", &self.password.as_ref().map(|_| "<redacted>"))
            .field("ca_file", &self.ca_file)
            .field("cert_file", &self.cert_file)
            .field("key_file", &self.key_file)
            .finish()
    }
}

impl MqttAuth {
    /// Checks the settings against the broker address (without reading files).
    pub fn check(&self, addr: &BrokerAddr) -> Result<(), ConnectError> {
        let bad = |m: &str| Err(ConnectError::Setting(m.to_string()));
        if self.password.is_some() && self.username.is_none() {
            return bad("an MQTT password needs a user name (--mqtt-user)");
        }
        if let Some(u) = &self.username
            && (u.is_empty() || u.len() > 256 || u.chars().any(char::is_control))
        {
            return bad("the MQTT user name must have 1 to 256 bytes without control characters");
        }
        if let Some(p) = &self.password
            && p.len() > MAX_PASSWORD_BYTES
        {
            return bad("the MQTT password is longer than 4096 bytes");
        }
        if self.cert_file.is_some() != self.key_file.is_some() {
            return bad("a client certificate (--mqtt-cert) and its key (--mqtt-key) go together");
        }
        let tls_file = self.ca_file.is_some() || self.cert_file.is_some();
        if tls_file && !addr.tls {
            return bad("--mqtt-ca, --mqtt-cert and --mqtt-key need an mqtts:// broker URL");
        }
        Ok(())
    }

    /// The rustls client configuration (ring provider): the CA file's roots (or the
    /// system's), and the client certificate if given.
    pub fn tls_config(&self) -> Result<rustls::ClientConfig, ConnectError> {
        let mut roots = rustls::RootCertStore::empty();
        match &self.ca_file {
            Some(path) => {
                let certs = read_certs(path, "CA file")?;
                for c in certs {
                    roots.add(c).map_err(|e| ConnectError::Pem {
                        what: "CA file",
                        path: path.clone(),
                        message: e.to_string(),
                    })?;
                }
            }
            None => {
                let found = rustls_native_certs::load_native_certs();
                for c in found.certs {
                    let _ = roots.add(c);
                }
                if roots.is_empty() {
                    return Err(ConnectError::Setting(
                        "no system CA certificates found; give the broker's CA with --mqtt-ca"
                            .into(),
                    ));
                }
            }
        }
        // The ring provider, the only one built (never aws-lc).
        let provider = crate::transport::tls::ring_provider();
        let builder = rustls::ClientConfig::builder_with_provider(provider)
            .with_safe_default_protocol_versions()
            .map_err(|e| ConnectError::Tls(e.to_string()))?
            .with_root_certificates(roots);
        match (&self.cert_file, &self.key_file) {
            (Some(cert), Some(key)) => {
                let chain = read_certs(cert, "client certificate")?;
                let key_der = read_key(key)?;
                builder
                    .with_client_auth_cert(chain, key_der)
                    .map_err(|e| ConnectError::Tls(format!("client certificate: {e}")))
            }
            _ => Ok(builder.with_no_client_auth()),
        }
    }

    /// rumqttc options for `url` with this login and TLS.
    pub fn options(&self, url: &str, client_id: String) -> Result<MqttOptions, ConnectError> {
        let addr = parse_broker_url(url)?;
        self.check(&addr)?;
        let mut opts = MqttOptions::new(client_id, addr.host.clone(), addr.port);
        if let Some(u) = &self.username {
            opts.set_credentials(u.clone(), self.password.clone().unwrap_or_default());
        }
        if addr.tls {
            let cfg = self.tls_config()?;
            opts.set_transport(Transport::tls_with_config(TlsConfiguration::Rustls(
                Arc::new(cfg),
            )));
        }
        Ok(opts)
    }
}

fn read_certs(
    path: &Path,
    what: &'static str,
) -> Result<Vec<CertificateDer<'static>>, ConnectError> {
    crate::pem::certificates(path).map_err(|e| pem_err(what, e))
}

fn read_key(path: &Path) -> Result<PrivateKeyDer<'static>, ConnectError> {
    crate::pem::private_key(path).map_err(|e| pem_err("client key", e))
}

fn pem_err(what: &'static str, e: crate::pem::PemError) -> ConnectError {
    ConnectError::Pem {
        what,
        path: e.path,
        message: e.message,
    }
}

/// Reads an MQTT password: the first line of `file` (trailing `\r\n` removed), at most
/// [`MAX_PASSWORD_BYTES`].
pub fn read_password_file(file: &Path) -> Result<String, ConnectError> {
    let err = |message: String| {
        ConnectError::Setting(format!("MQTT password file {}: {message}", file.display()))
    };
    let meta = std::fs::metadata(file).map_err(|e| err(e.to_string()))?;
    if meta.len() > MAX_PASSWORD_BYTES as u64 + 2 {
        return Err(err(format!("larger than {MAX_PASSWORD_BYTES} bytes")));
    }
    let text = std::fs::read_to_string(file).map_err(|e| err(e.to_string()))?;
    let line = text.lines().next().unwrap_or("");
    if line.is_empty() {
        return Err(err("empty".into()));
    }
    Ok(line.to_string())
}

/// A clear message for a refused CONNECT.
pub fn refusal(code: &ConnectReturnCode) -> String {
    match code {
        ConnectReturnCode::BadUserNamePassword | ConnectReturnCode::NotAuthorized => format!(
            "the broker refused the login ({code:?}): check the MQTT user name and password"
        ),
        other => format!("the broker refused the connection ({other:?})"),
    }
}

/// A clear message for a connection error (a refused login is named as such).
pub fn describe(e: &rumqttc::v5::ConnectionError) -> String {
    match e {
        rumqttc::v5::ConnectionError::ConnectionRefused(code) => refusal(code),
        other => format!("cannot connect: {other}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls_with_and_without_tls() {
        let a = parse_broker_url("mqtts://broker.example").expect("mqtts");
        assert_eq!(
            (a.host.as_str(), a.port, a.tls),
            ("broker.example", 8883, true)
        );
        let a = parse_broker_url("mqtt://127.0.0.1").expect("mqtt");
        assert_eq!((a.port, a.tls), (1883, false));
        let a = parse_broker_url("mqtts://[::1]:9000").expect("v6");
        assert_eq!((a.host.as_str(), a.port, a.tls), ("::1", 9000, true));
        for bad in [
            "http://x",
            "mqtts://",
            "mqtt://x:0",
            "mqtt://u@x",
            "mqtts://x:99999",
        ] {
            assert!(parse_broker_url(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn the_password_is_neither_serialised_nor_shown() {
        let a = MqttAuth {
            username: Some("door".into()),
            password: Some("s3cret-pw".into()),
            ..MqttAuth::default()
        };
        let dbg = format!("{a:?}");
        assert!(
            !dbg.contains("s3cret-pw") && dbg.contains("<redacted>"),
            "{dbg}"
        );
        let json = serde_json::to_string(&a).expect("json");
        assert!(
            !json.contains("s3cret-pw") && json.contains("door"),
            "{json}"
        );
    }

    #[test]
    fn contradicting_settings_are_refused() {
        let plain = parse_broker_url("mqtt://h").expect("url");
        let tls = parse_broker_url("mqtts://h").expect("url");
        let pw_only = MqttAuth {
            password: Some("x".into()),
            ..MqttAuth::default()
        };
        assert!(pw_only.check(&plain).is_err());
        let ca_plain = MqttAuth {
            ca_file: Some("ca.pem".into()),
            ..MqttAuth::default()
        };
        assert!(ca_plain.check(&plain).is_err());
        assert!(ca_plain.check(&tls).is_ok());
        let half = MqttAuth {
            cert_file: Some("c.pem".into()),
            ..MqttAuth::default()
        };
        assert!(half.check(&tls).is_err());
        let missing = MqttAuth {
            ca_file: Some("/nonexistent/ca.pem".into()),
            ..MqttAuth::default()
        };
        let e = missing.tls_config().expect_err("missing CA file");
        assert!(e.to_string().contains("/nonexistent/ca.pem"), "{e}");
    }
}
