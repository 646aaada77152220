//! `rlfc bench`: Speed benchmarks.

use clap::Args;

/// Arguments of `rlfc bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {}

/// Runs `rlfc bench`.
pub fn run(_args: BenchArgs) -> anyhow::Result<()> {
    anyhow::bail!("`rlfc bench` is not built yet (issue #4)")
}
