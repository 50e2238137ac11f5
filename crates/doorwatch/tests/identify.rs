//! Integration tests: `identify`.
