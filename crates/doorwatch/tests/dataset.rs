//! Integration tests: `dataset`.
