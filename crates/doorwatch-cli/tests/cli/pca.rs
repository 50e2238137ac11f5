//! CLI tests: pca.
