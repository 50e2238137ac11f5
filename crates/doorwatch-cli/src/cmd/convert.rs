//! `doorwatch convert`.

/// Arguments of `doorwatch convert`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `doorwatch convert`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`doorwatch convert` is not built yet")
}
