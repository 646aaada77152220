//! `rlfc policy`: Policy files.

use clap::Args;

/// Arguments of `rlfc policy`.
#[derive(Debug, Args)]
pub struct PolicyArgs {}

/// Runs `rlfc policy`.
pub fn run(_args: PolicyArgs) -> anyhow::Result<()> {
    anyhow::bail!("`rlfc policy` is not built yet (issue #3)")
}
