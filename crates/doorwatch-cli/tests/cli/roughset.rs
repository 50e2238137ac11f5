//! CLI tests: roughset.
