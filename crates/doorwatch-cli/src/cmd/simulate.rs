//! `doorwatch simulate`.

/// Arguments of `doorwatch simulate`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `doorwatch simulate`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`doorwatch simulate` is not built yet")
}
