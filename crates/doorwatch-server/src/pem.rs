//! PEM files of the TLS settings — the service's certificate and key, the MQTT
//! broker's CA and client certificate, `replay`'s CA — read with a size bound and parsed
//! by rustls' PKI types. Callers wrap [`PemError`] in their own error with the setting
//! it belongs to.

use rustls::pki_types::pem::PemObject;
use rustls::pki_types::{CertificateDer, PrivateKeyDer};
use std::path::{Path, PathBuf};

/// Largest certificate or key file read, bytes.
pub const MAX_PEM_BYTES: u64 = 1 << 20;

/// A PEM file that cannot be read or holds nothing usable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{}: {message}", path.display())]
pub struct PemError {
    /// The file.
    pub path: PathBuf,
    /// What is wrong.
    pub message: String,
}

fn err(path: &Path, message: String) -> PemError {
    PemError {
        path: path.to_path_buf(),
        message,
    }
}

/// The bytes of a PEM file of at most [`MAX_PEM_BYTES`].
pub fn read(path: &Path) -> Result<Vec<u8>, PemError> {
    let meta = std::fs::metadata(path).map_err(|e| err(path, format!("cannot read it: {e}")))?;
    if meta.len() > MAX_PEM_BYTES {
        return Err(err(
            path,
            format!(
                "{} bytes; a PEM file here is at most {MAX_PEM_BYTES} bytes",
                meta.len()
            ),
        ));
    }
    std::fs::read(path).map_err(|e| err(path, format!("cannot read it: {e}")))
}

/// The certificates of a PEM file (at least one).
pub fn certificates(path: &Path) -> Result<Vec<CertificateDer<'static>>, PemError> {
    let pem = read(path)?;
    let certs = CertificateDer::pem_slice_iter(&pem)
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| err(path, format!("not PEM certificates: {e}")))?;
    if certs.is_empty() {
        return Err(err(path, "no `-----BEGIN CERTIFICATE-----` block".into()));
    }
    Ok(certs)
}

/// The private key of a PEM file (PKCS#8, PKCS#1 or SEC1).
pub fn private_key(path: &Path) -> Result<PrivateKeyDer<'static>, PemError> {
    let pem = read(path)?;
    PrivateKeyDer::from_pem_slice(&pem).map_err(|e| err(path, format!("no PEM private key: {e}")))
}
