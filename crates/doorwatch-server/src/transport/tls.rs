//! The service's TLS settings: a PEM certificate chain and private key, read once at
//! start; rustls with the ring provider, TLS 1.2 and 1.3, ALPN `http/1.1`.

use super::TlsFiles;
use crate::service::ServerError;
use rustls::pki_types::pem::PemObject;
use rustls::pki_types::{CertificateDer, PrivateKeyDer};
use std::path::Path;
use std::sync::Arc;

/// Largest certificate or key file read, bytes.
pub const MAX_PEM_BYTES: u64 = 1 << 20;

/// rustls's ring provider, the only one built (aws-lc is kept out: /work/shared/STACK.md).
/// rustls 0.23.48 deprecated it for lacking post-quantum key exchange, which only its
/// aws-lc provider has; the service and `replay` use it for HTTPS on TLS 1.2/1.3.
#[allow(deprecated)]
pub fn ring_provider() -> Arc<rustls::crypto::CryptoProvider> {
    Arc::new(rustls::crypto::ring::default_provider())
}

fn bad(field: &'static str, message: String) -> ServerError {
    ServerError::Config { field, message }
}

/// Reads a PEM file of at most [`MAX_PEM_BYTES`].
pub fn read_pem(field: &'static str, path: &Path) -> Result<Vec<u8>, ServerError> {
    let meta = std::fs::metadata(path)
        .map_err(|e| bad(field, format!("cannot read {}: {e}", path.display())))?;
    if meta.len() > MAX_PEM_BYTES {
        return Err(bad(
            field,
            format!(
                "{} has {} bytes; a PEM file here is at most {MAX_PEM_BYTES} bytes",
                path.display(),
                meta.len()
            ),
        ));
    }
    std::fs::read(path).map_err(|e| bad(field, format!("cannot read {}: {e}", path.display())))
}

/// The certificates of a PEM file (at least one).
pub fn certificates(
    field: &'static str,
    path: &Path,
) -> Result<Vec<CertificateDer<'static>>, ServerError> {
    let pem = read_pem(field, path)?;
    let certs = CertificateDer::pem_slice_iter(&pem)
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| {
            bad(
                field,
                format!("{}: not PEM certificates: {e}", path.display()),
            )
        })?;
    if certs.is_empty() {
        return Err(bad(
            field,
            format!("{}: no `-----BEGIN CERTIFICATE-----` block", path.display()),
        ));
    }
    Ok(certs)
}

/// The rustls server settings of `files`.
pub fn server_config(files: &TlsFiles) -> Result<rustls::ServerConfig, ServerError> {
    let certs = certificates("transport.tls.cert", &files.cert)?;
    let pem = read_pem("transport.tls.key", &files.key)?;
    let key = PrivateKeyDer::from_pem_slice(&pem).map_err(|e| {
        bad(
            "transport.tls.key",
            format!("{}: no PEM private key: {e}", files.key.display()),
        )
    })?;
    let provider = ring_provider();
    let mut cfg = rustls::ServerConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .map_err(|e| bad("transport.tls", e.to_string()))?
        .with_no_client_auth()
        .with_single_cert(certs, key)
        .map_err(|e| {
            bad(
                "transport.tls",
                format!(
                    "{} and {} do not make a usable certificate: {e}",
                    files.cert.display(),
                    files.key.display()
                ),
            )
        })?;
    cfg.alpn_protocols = vec![b"http/1.1".to_vec()];
    Ok(cfg)
}

/// The acceptor of `files`.
pub fn acceptor(files: &TlsFiles) -> Result<tokio_rustls::TlsAcceptor, ServerError> {
    Ok(tokio_rustls::TlsAcceptor::from(Arc::new(server_config(
        files,
    )?)))
}
