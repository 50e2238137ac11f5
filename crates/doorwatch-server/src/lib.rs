//! The doorwatch door-health service: SQLite history, HTTP API, live dashboard, MQTT
//! ingestion. (Being built.)
