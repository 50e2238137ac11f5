//! `doorwatch demo`.

/// Arguments of `doorwatch demo`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs `doorwatch demo`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`doorwatch demo` is not built yet")
}
