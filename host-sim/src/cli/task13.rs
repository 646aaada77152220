//! `rlfc task13`: DDPG vs TD3 on the biped (homework Task 13), several seeds, checkpoints at
//! 3000/4000/5000/6000 episodes, evaluation, report, export.

use std::path::PathBuf;

use clap::Args;
use indicatif::MultiProgress;

use crate::agent::Algorithm;
use crate::bounds::OptionError;
use crate::nn::gemm::Precision;
use crate::task13::{self, BipedPreset, Task13Config};

/// Arguments of `rlfc task13`.
#[derive(Debug, Args)]
pub struct Task13Args {
    /// Option set: `fast` (small networks, trains in minutes per 1000 episodes) or
    /// `matlab-biped` (MATLAB's example unchanged).
    #[arg(long, value_enum, default_value = "fast")]
    pub preset: BipedPreset,
    /// Episodes per run (the homework: 6000).
    #[arg(long, default_value_t = 6000)]
    pub episodes: usize,
    /// Checkpoints to compare (default: 3/6, 4/6, 5/6 and 6/6 of --episodes, i.e.
    /// 3000,4000,5000,6000 for 6000).
    #[arg(long, value_delimiter = ',')]
    pub checkpoints: Vec<usize>,
    /// Number of seeds (1..=N) when --seed-list is not given.
    #[arg(long, default_value_t = 3)]
    pub seeds: u64,
    /// Explicit run seeds, e.g. 1,2,3.
    #[arg(long, value_delimiter = ',')]
    pub seed_list: Vec<u64>,
    /// Algorithms to compare.
    #[arg(long = "algos", value_enum, value_delimiter = ',', default_values_t = [Algorithm::Ddpg, Algorithm::Td3])]
    pub algorithms: Vec<Algorithm>,
    /// Greedy evaluation episodes per checkpoint.
    #[arg(long, default_value_t = 20)]
    pub eval_episodes: usize,
    /// Runs trained at the same time (default: the number of cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Output directory; giving the same directory again resumes interrupted runs.
    #[arg(long, default_value = "rlfc-task13")]
    pub out: PathBuf,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
    /// Arithmetic of the large training products: f32, or bf16 operands with f32 sums on the
    /// AMX tile unit (see `rlfc train --help`).
    #[arg(long, value_enum, default_value = "f32")]
    pub precision: Precision,
}

impl Task13Args {
    /// The study this command line asks for.
    pub fn config(&self) -> Result<Task13Config, OptionError> {
        let seeds = if self.seed_list.is_empty() {
            // Checked before the list is built: `--seeds 1000000000000` must not allocate it.
            let count = usize::try_from(self.seeds).unwrap_or(usize::MAX);
            crate::bounds::capped(
                "seeds",
                count,
                1,
                crate::task13::MAX_SEEDS,
                "each seed trains one run per algorithm",
            )?;
            (1..=self.seeds).collect()
        } else {
            self.seed_list.clone()
        };
        let checkpoints = if self.checkpoints.is_empty() {
            Task13Config::scaled_checkpoints(self.episodes)
        } else {
            self.checkpoints.clone()
        };
        Ok(Task13Config {
            preset: self.preset,
            episodes: self.episodes,
            checkpoints,
            seeds,
            algorithms: self.algorithms.clone(),
            eval_episodes: self.eval_episodes,
            jobs: self
                .jobs
                .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, usize::from)),
            out: self.out.clone(),
            command: command_line(),
            precision: self.precision,
        })
    }
}

/// The command line of this process, for reports.
pub fn command_line() -> String {
    let mut args: Vec<String> = std::env::args().collect();
    if let Some(first) = args.first_mut() {
        *first = "rlfc".into();
    }
    args.join(" ")
}

/// Runs `rlfc task13`.
pub fn run(args: Task13Args) -> anyhow::Result<()> {
    let config = args.config()?;
    let outcome = task13::run(&config, &MultiProgress::new(), args.quiet)?;
    outln!(
        "report: {} ({:.0} s)",
        config.out.join("report.md").display(),
        outcome.wall_seconds
    );
    for x in &outcome.exports {
        outln!(
            "best {} at {} episodes: walk rate {:.0} %, policies {} and {}",
            x.run,
            x.episode,
            100.0 * x.walk_rate,
            config.out.join(&x.f32_file).display(),
            match (&x.fixed_file, &x.fixed_failure) {
                (Some(f), _) => config.out.join(f).display().to_string(),
                (None, why) => format!("no fixed-point file ({})", why.as_deref().unwrap_or("?")),
            }
        );
    }
    Ok(())
}
