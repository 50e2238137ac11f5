//! `doorwatch evaluate`.

/// Arguments of `doorwatch evaluate`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `doorwatch evaluate`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`doorwatch evaluate` is not built yet")
}
