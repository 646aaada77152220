//! `rlfc homework`: The homework end to end.

use clap::Args;

/// Arguments of `rlfc homework`.
#[derive(Debug, Args)]
pub struct HomeworkArgs {}

/// Runs `rlfc homework`.
pub fn run(_args: HomeworkArgs) -> anyhow::Result<()> {
    anyhow::bail!("`rlfc homework` is not built yet (issue #6)")
}
