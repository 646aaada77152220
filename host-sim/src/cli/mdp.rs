//! `rlfc mdp`: Finite MDPs.

use clap::Args;

/// Arguments of `rlfc mdp`.
#[derive(Debug, Args)]
pub struct MdpArgs {}

/// Runs `rlfc mdp`.
pub fn run(_args: MdpArgs) -> anyhow::Result<()> {
    anyhow::bail!("`rlfc mdp` is not built yet (issue #2)")
}
