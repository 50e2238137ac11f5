//! `doorwatch features`.

/// Arguments of `doorwatch features`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `doorwatch features`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`doorwatch features` is not built yet")
}
