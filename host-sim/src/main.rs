//! `rlfc`: reinforcement learning for feedback control, from the PC to a Cortex-M.

use std::process::ExitCode;

use clap::Parser;
use rlfc_host_sim::cli::{self, Cli};

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            // One clear line (plus its causes), never a panic.
            eprintln!("error: {err:#}");
            ExitCode::FAILURE
        }
    }
}
