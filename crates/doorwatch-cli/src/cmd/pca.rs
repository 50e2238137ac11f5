//! `doorwatch pca fit|score`.

/// `doorwatch pca` subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Fit a PCA monitoring model on healthy rows.
    Fit,
    /// Score rows with a fitted model.
    Score,
}

/// Runs `doorwatch pca`.
pub fn run(_c: Command) -> anyhow::Result<()> {
    anyhow::bail!("`doorwatch pca` is not built yet")
}
