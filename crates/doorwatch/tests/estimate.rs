//! Integration tests: `estimate`.
