//! CLI tests: features.
