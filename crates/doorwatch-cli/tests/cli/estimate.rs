//! CLI tests: estimate.
