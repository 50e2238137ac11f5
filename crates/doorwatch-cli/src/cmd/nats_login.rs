//! The NATS login and TLS flags `serve` and `replay` share, and where the password or
//! token comes from (a file or the environment, never the command line).

use doorwatch_server::nats::{MAX_SECRET_BYTES, NatsConfig};
use std::path::{Path, PathBuf};

/// The environment variable that may hold the NATS password.
pub const NATS_PASSWORD_ENV: &str = "DOORWATCH_NATS_PASSWORD";

/// `--nats-user`, `--nats-password-file`, `--nats-token-file`, `--nats-ca`.
#[derive(Debug, Clone, clap::Args)]
pub struct NatsLogin {
    /// NATS login user name. The password comes from --nats-password-file or the
    /// environment variable DOORWATCH_NATS_PASSWORD, never from the command line.
    #[arg(long, value_name = "NAME", requires = "nats")]
    pub nats_user: Option<String>,
    /// File whose first line is the NATS password (needs --nats-user).
    #[arg(long, value_name = "FILE", requires = "nats_user")]
    pub nats_password_file: Option<PathBuf>,
    /// File whose first line is a NATS login token (instead of a user and password).
    #[arg(
        long,
        value_name = "FILE",
        requires = "nats",
        conflicts_with = "nats_user"
    )]
    pub nats_token_file: Option<PathBuf>,
    /// PEM file of the CA certificates that sign the NATS server's certificate (with a
    /// tls://HOST:PORT URL); default: the system's roots.
    #[arg(long, value_name = "FILE", requires = "nats")]
    pub nats_ca: Option<PathBuf>,
}

/// The first line of a secret file, bounded.
fn first_line(what: &str, file: &Path) -> anyhow::Result<String> {
    let meta = std::fs::metadata(file)
        .map_err(|e| anyhow::anyhow!("NATS {what} file {}: {e}", file.display()))?;
    anyhow::ensure!(
        meta.len() <= MAX_SECRET_BYTES as u64 + 2,
        "NATS {what} file {}: larger than {MAX_SECRET_BYTES} bytes",
        file.display()
    );
    let text = std::fs::read_to_string(file)
        .map_err(|e| anyhow::anyhow!("NATS {what} file {}: {e}", file.display()))?;
    let line = text.lines().next().unwrap_or("").to_string();
    anyhow::ensure!(
        !line.is_empty(),
        "NATS {what} file {}: empty",
        file.display()
    );
    Ok(line)
}

impl NatsLogin {
    /// The settings for `url`, with the password or token read from its file or the
    /// environment.
    pub fn config(&self, url: &str) -> anyhow::Result<NatsConfig> {
        let password = match &self.nats_password_file {
            Some(f) => Some(first_line("password", f)?),
            None if self.nats_user.is_none() => None,
            None => std::env::var(NATS_PASSWORD_ENV)
                .ok()
                .filter(|p| !p.is_empty()),
        };
        let token = match &self.nats_token_file {
            Some(f) => Some(first_line("token", f)?),
            None => None,
        };
        Ok(NatsConfig {
            url: url.to_string(),
            user: self.nats_user.clone(),
            password,
            token,
            ca_file: self.nats_ca.clone(),
            ..NatsConfig::default()
        })
    }
}
