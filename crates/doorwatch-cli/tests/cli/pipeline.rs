//! CLI tests: pipeline.
