//! `rlfc train`: Training.

use clap::Args;

/// Arguments of `rlfc train`.
#[derive(Debug, Args)]
pub struct TrainArgs {}

/// Runs `rlfc train`.
pub fn run(_args: TrainArgs) -> anyhow::Result<()> {
    anyhow::bail!("`rlfc train` is not built yet (issue #4)")
}
