//! The doorwatch door-health service: SQLite history, HTTP API, live dashboard, MQTT
//! and NATS JetStream ingestion, and the `replay` client.
//!
//! Every operation that arrives (HTTP `POST /api/v1/operations`, an MQTT or a NATS message) is
//! parsed strictly ([`payload`]), diagnosed by an `Arc<dyn Diagnoser>` (the trained
//! model), written to SQLite by a single group-commit writer ([`store`]) and only then
//! acknowledged. See `docs/service.md` for the guarantees, the API and the schema.

pub mod access;
pub mod alarm_page;
pub mod api;
pub mod auth;
pub mod cbor;
pub mod dashboard;
pub mod dead_letter;
pub mod door_state_page;
pub mod fake;
pub mod hardening;
pub mod login_page;
pub mod logsafe;
pub mod maintain;
pub mod mqtt;
pub mod mqtt_connect;
pub mod nats;
pub mod payload;
pub mod pem;
pub mod server;
pub mod service;
pub mod store;
pub mod time;
pub mod transport;

pub use server::{Server, router};
pub use service::{
    Engine, HistoryMode, IngestError, Ingested, MqttConfig, ServerError, Service, ServiceConfig,
};
pub use store::{Origin, Store, StoreError};
pub use transport::{TlsFiles, TransportConfig};
pub mod replay;
pub mod retention;
