//! `doorwatch replay`.

/// Arguments of `doorwatch replay`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `doorwatch replay`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`doorwatch replay` is not built yet")
}
