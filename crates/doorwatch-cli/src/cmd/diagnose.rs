//! `doorwatch diagnose`.

/// Arguments of `doorwatch diagnose`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `doorwatch diagnose`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`doorwatch diagnose` is not built yet")
}
