//! `doorwatch inspect`.

/// Arguments of `doorwatch inspect`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `doorwatch inspect`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`doorwatch inspect` is not built yet")
}
