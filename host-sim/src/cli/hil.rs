//! `rlfc hil`: Hardware-in-the-loop.

use clap::Args;

/// Arguments of `rlfc hil`.
#[derive(Debug, Args)]
pub struct HilArgs {}

/// Runs `rlfc hil`.
pub fn run(_args: HilArgs) -> anyhow::Result<()> {
    anyhow::bail!("`rlfc hil` is not built yet (issue #7)")
}
