//! `doorwatch estimate`.

/// Arguments of `doorwatch estimate`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `doorwatch estimate`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`doorwatch estimate` is not built yet")
}
