//! CLI tests: simulate.
