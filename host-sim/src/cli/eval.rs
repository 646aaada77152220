//! `rlfc eval`: Evaluation.

use clap::Args;

/// Arguments of `rlfc eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {}

/// Runs `rlfc eval`.
pub fn run(_args: EvalArgs) -> anyhow::Result<()> {
    anyhow::bail!("`rlfc eval` is not built yet (issue #4)")
}
