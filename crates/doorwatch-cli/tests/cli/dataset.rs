//! CLI tests: dataset.
