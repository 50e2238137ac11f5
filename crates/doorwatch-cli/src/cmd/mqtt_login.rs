//! The MQTT login and TLS flags `serve` and `replay` share, and where the password
//! comes from (a file or the environment, never the command line).

use doorwatch_server::mqtt_connect::{MAX_PASSWORD_BYTES, MqttAuth, read_password_file};
use std::path::PathBuf;

/// The environment variable that may hold the MQTT password.
pub const MQTT_PASSWORD_ENV: &str = "DOORWATCH_MQTT_PASSWORD";

/// `--mqtt-user`, `--mqtt-password-file`, `--mqtt-ca`, `--mqtt-cert`, `--mqtt-key`.
#[derive(Debug, Clone, clap::Args)]
pub struct MqttLogin {
    /// MQTT login user name. The password comes from --mqtt-password-file or the
    /// environment variable DOORWATCH_MQTT_PASSWORD, never from the command line.
    #[arg(long, value_name = "NAME", requires = "mqtt")]
    pub mqtt_user: Option<String>,
    /// File whose first line is the MQTT password (needs --mqtt-user).
    #[arg(long, value_name = "FILE", requires = "mqtt_user")]
    pub mqtt_password_file: Option<PathBuf>,
    /// PEM file of the CA certificates that sign the broker's certificate (mqtts://);
    /// default: the system's roots.
    #[arg(long, value_name = "FILE", requires = "mqtt")]
    pub mqtt_ca: Option<PathBuf>,
    /// PEM client certificate (chain) for brokers that require one (mqtts://; with
    /// --mqtt-key).
    #[arg(long, value_name = "FILE", requires = "mqtt", requires = "mqtt_key")]
    pub mqtt_cert: Option<PathBuf>,
    /// PEM private key of --mqtt-cert.
    #[arg(long, value_name = "FILE", requires = "mqtt", requires = "mqtt_cert")]
    pub mqtt_key: Option<PathBuf>,
}

impl MqttLogin {
    /// The settings, with the password read from its file or the environment (none
    /// without a user name).
    pub fn auth(&self) -> anyhow::Result<MqttAuth> {
        let password = match &self.mqtt_password_file {
            Some(f) => Some(read_password_file(f)?),
            None if self.mqtt_user.is_none() => None,
            None => match std::env::var(MQTT_PASSWORD_ENV) {
                Ok(p) if !p.is_empty() => {
                    anyhow::ensure!(
                        p.len() <= MAX_PASSWORD_BYTES,
                        "{MQTT_PASSWORD_ENV} is longer than {MAX_PASSWORD_BYTES} bytes"
                    );
                    Some(p)
                }
                _ => None,
            },
        };
        Ok(MqttAuth {
            username: self.mqtt_user.clone(),
            password,
            ca_file: self.mqtt_ca.clone(),
            cert_file: self.mqtt_cert.clone(),
            key_file: self.mqtt_key.clone(),
        })
    }
}
