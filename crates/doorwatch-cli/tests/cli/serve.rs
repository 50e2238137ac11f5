//! CLI tests: serve.
