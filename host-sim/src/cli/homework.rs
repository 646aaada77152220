//! `rlfc homework`: Tasks 1-13 end to end with one report ([`crate::homework`]).

use std::path::PathBuf;

use clap::Args;

use crate::homework::HomeworkRequest;
use crate::study::BipedPreset;

/// Arguments of `rlfc homework`.
#[derive(Debug, Args)]
pub struct HomeworkArgs {
    /// Run Task 13 with the homework's full budgets (3 seeds x 6000 episodes per agent).
    #[arg(long)]
    pub full: bool,
    /// Episodes per Task 13 run (default 1200, or 6000 with --full).
    #[arg(long)]
    pub episodes: Option<usize>,
    /// Seeds per agent (default 1, or 3 with --full).
    #[arg(long)]
    pub seeds: Option<u64>,
    /// Task 13 option preset.
    #[arg(long, value_enum, default_value = "fast")]
    pub preset: BipedPreset,
    /// Also run the deployment check on the Cortex-M4F firmware under QEMU (builds it first).
    #[arg(long)]
    pub qemu: bool,
    /// Output directory (giving it again resumes interrupted Task 13 runs).
    #[arg(long, default_value = "rlfc-homework")]
    pub out: PathBuf,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
}

/// Runs `rlfc homework`.
pub fn run(args: HomeworkArgs) -> anyhow::Result<()> {
    let outcome = crate::homework::run(&HomeworkRequest {
        full: args.full,
        episodes: args.episodes,
        seeds: args.seeds,
        preset: args.preset,
        qemu: args.qemu,
        out: args.out,
        quiet: args.quiet,
        command: super::task13::command_line(),
    })?;
    for d in &outcome.deployments {
        let f = &d.figures;
        outln!(
            "deployed {} on {}: return {:.1} ({:.3} of the host's), details {}",
            d.policy.file_name().unwrap_or_default().to_string_lossy(),
            f.device,
            f.mean_return,
            f.return_ratio,
            d.json.display()
        );
    }
    outln!("report: {}", outcome.report.display());
    Ok(())
}
