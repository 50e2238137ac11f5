//! `doorwatch train`.

/// Arguments of `doorwatch train`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `doorwatch train`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`doorwatch train` is not built yet")
}
