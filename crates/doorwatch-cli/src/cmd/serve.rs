//! `doorwatch serve`.

/// Arguments of `doorwatch serve`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `doorwatch serve`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`doorwatch serve` is not built yet")
}
