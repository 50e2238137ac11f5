//! `doorwatch roughset`.

/// Arguments of `doorwatch roughset`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `doorwatch roughset`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`doorwatch roughset` is not built yet")
}
