//! Integration tests of the door-health service, one test binary: each test starts its
//! own server (in process, on a free loopback port, with a temporary database and the
//! deterministic fake diagnoser) and talks to it over real HTTP / MQTT.

mod support;

mod api;
mod auth;
mod browser;
mod cbor;
mod crafted;
mod doors;
mod fuzz;
mod learn;
mod mqtt;
mod mqtt_secure;
mod nats;
mod nats_secure;
mod openapi;
mod pg_cluster;
mod store_suite;
mod transport;
