//! One module per subcommand.

pub mod calibrate;
pub mod common;
pub mod convert;
pub mod demo;
pub mod diagnose;
pub mod estimate;
pub mod evaluate;
#[cfg(feature = "server")]
pub mod export;
pub mod features;
pub mod history;
pub mod inspect;
#[cfg(feature = "server")]
pub mod mqtt_login;
#[cfg(feature = "server")]
pub mod nats_login;
pub mod pca;
#[cfg(feature = "server")]
pub mod replay;
pub mod roughset;
#[cfg(feature = "server")]
pub mod serve;
pub mod simulate;
#[cfg(feature = "server")]
pub mod token;
pub mod train;
