//! `rlfc task13`: Task 13.

use clap::Args;

/// Arguments of `rlfc task13`.
#[derive(Debug, Args)]
pub struct Task13Args {}

/// Runs `rlfc task13`.
pub fn run(_args: Task13Args) -> anyhow::Result<()> {
    anyhow::bail!("`rlfc task13` is not built yet (issue #6)")
}
