//! `rlfc render`: Rendering.

use clap::Args;

/// Arguments of `rlfc render`.
#[derive(Debug, Args)]
pub struct RenderArgs {}

/// Runs `rlfc render`.
pub fn run(_args: RenderArgs) -> anyhow::Result<()> {
    anyhow::bail!("`rlfc render` is not built yet (issue #5)")
}
