//! The service's TLS settings: a PEM certificate chain and private key, read once at
//! start; rustls with the ring provider, TLS 1.2 and 1.3, ALPN `http/1.1`.

use super::TlsFiles;
use crate::service::ServerError;
use rustls::pki_types::CertificateDer;
use std::path::Path;
use std::sync::Arc;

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

/// The certificates of a PEM file (at least one), for the setting `field`.
pub fn certificates(
    field: &'static str,
    path: &Path,
) -> Result<Vec<CertificateDer<'static>>, ServerError> {
    crate::pem::certificates(path).map_err(|e| bad(field, e.to_string()))
}

/// The rustls server settings of `files`.
pub fn server_config(files: &TlsFiles) -> Result<rustls::ServerConfig, ServerError> {
    let certs = certificates("transport.tls.cert", &files.cert)?;
    let key =
        crate::pem::private_key(&files.key).map_err(|e| bad("transport.tls.key", e.to_string()))?;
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
