//! `rlfc task13`: DDPG vs TD3 on the biped (homework Task 13), several seeds, checkpoints at
//! 3000/4000/5000/6000 episodes, evaluation, report, export. On a cluster: `--plan` writes the
//! study as a Slurm job array, `--run` is one task of it, `--merge` the report (docs/cluster.md).

use std::path::PathBuf;

use clap::Args;
use indicatif::MultiProgress;

use anyhow::Context;

use crate::agent::Algorithm;
use crate::bounds::OptionError;
use crate::nn::gemm::Precision;
use crate::plant::Randomization;
use crate::study::plan::{self, Plan, Rate};
use crate::study::{self, BipedPreset, Task13Config};
use crate::train::Start;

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
    /// Write each run's resume state every N episodes as well as every 60 s (0: by time only).
    /// The results do not depend on it.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub resume_every_episodes: usize,
    /// Plan the study for a Slurm cluster instead of training it: write to FILE a job-array
    /// script with one run per array task (time limit from the measured seconds per training
    /// step), and create OUT/slurm/ for the tasks' logs. Give --out on a shared filesystem.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["run", "merge"])]
    pub plan: Option<PathBuf>,
    /// With --plan: seconds per training step to estimate the time limit from (e.g. from an
    /// earlier study's report on the compute nodes), instead of measuring 1000 steps of each
    /// algorithm here.
    #[arg(long, value_name = "S", requires = "plan")]
    pub seconds_per_step: Option<f64>,
    /// Train and evaluate only this run of the study, `<algo>-seed<N>` (e.g. td3-seed2): one task
    /// of a job array. Writes only OUT/runs/<run>/; resumes it when interrupted earlier.
    #[arg(long, value_name = "RUN", conflicts_with = "merge")]
    pub run: Option<String>,
    /// Export and report from the finished runs in OUT without training (after a job array);
    /// refuses, naming them, while runs are unfinished. The report is the one this command
    /// without --merge writes.
    #[arg(long)]
    pub merge: bool,
    /// Domain randomization: per training episode, each AXIS drawn uniformly from LO:HI, e.g.
    /// `mass=0.7:1.3,friction=0.4:1,slope=-5:5,push=-0.05:0.05` (axes: `rlfc robustness
    /// --help`).
    #[arg(long, default_value = "")]
    pub randomize: Randomization,
    /// Also measure the exported policies' robustness (mass, friction, slope, push, sensor
    /// noise, actuator delay; 20 episodes per point) into `OUT/robustness/` and a section of
    /// the report.
    #[arg(long)]
    pub robustness: bool,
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
                crate::study::MAX_SEEDS,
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
            // The merge's report names the study's command, which writes the same report.
            command: command_line_without("--merge"),
            precision: self.precision,
            resume_every_episodes: self.resume_every_episodes,
            randomize: self.randomize.clone(),
            robustness: self.robustness,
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

/// The command line of this process without the argument `skip`.
fn command_line_without(skip: &str) -> String {
    let mut args: Vec<String> = std::env::args().collect();
    if let Some(first) = args.first_mut() {
        *first = "rlfc".into();
    }
    args.retain(|a| a != skip);
    args.join(" ")
}

/// Runs `rlfc task13`.
pub fn run(args: Task13Args) -> anyhow::Result<()> {
    let config = args.config()?;
    if let Some(script) = &args.plan {
        return plan(&args, &config, script);
    }
    if let Some(label) = &args.run {
        return run_one(&config, label, args.quiet);
    }
    let outcome = if args.merge {
        study::merge(&config, &MultiProgress::new(), args.quiet)?
    } else {
        study::run(&config, &MultiProgress::new(), args.quiet)?
    };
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

/// `--plan FILE`: measures (or takes) the seconds per training step and writes the script.
fn plan(args: &Task13Args, config: &Task13Config, script: &std::path::Path) -> anyhow::Result<()> {
    let program = std::env::current_exe().context("finding the rlfc binary")?;
    let workdir = std::env::current_dir().context("reading the working directory")?;
    Plan::check(config, &program, &workdir, script)?;
    let rate = match args.seconds_per_step {
        Some(seconds_per_step) => Rate::Given { seconds_per_step },
        None => {
            let mut slowest: Option<Rate> = None;
            for &algorithm in &config.algorithms {
                eprintln!(
                    "measuring {} training steps of {} ...",
                    plan::MEASURE_STEPS,
                    study::algo_title(algorithm)
                );
                let seconds_per_step =
                    plan::measure_seconds_per_step(config, algorithm, plan::MEASURE_STEPS)?;
                if slowest.is_none_or(|r| seconds_per_step > r.seconds_per_step()) {
                    slowest = Some(Rate::Measured {
                        seconds_per_step,
                        algorithm,
                        steps: plan::MEASURE_STEPS,
                    });
                }
            }
            slowest.context("no algorithm to measure")?
        }
    };
    let plan = Plan::new(config, &program, &workdir, script, args.quiet, rate)?;
    plan.write()?;
    outln!(
        "plan: {} ({} runs as a job array, time limit {} per task from {:.2e} s per training \
         step)",
        script.display(),
        config.runs().len(),
        plan::slurm_time(plan.time_limit_secs()),
        rate.seconds_per_step()
    );
    outln!("submit: sbatch {}", script.display());
    outln!(
        "merge when every task has finished: {}",
        plan.merge_command()?
    );
    Ok(())
}

/// `--run RUN`: one run of the study.
fn run_one(config: &Task13Config, label: &str, quiet: bool) -> anyhow::Result<()> {
    let outcome = study::run_one(config, label, &MultiProgress::new(), quiet)?;
    let r = &outcome.record;
    let how = match outcome.start {
        Some(Start::Fresh) => "trained from the start",
        Some(Start::Resume) => "resumed from its resume state and trained to the end",
        None => "already finished by an earlier invocation",
    };
    outln!(
        "run {label}: {how} ({} episodes, {} agent steps); evaluated at {} checkpoints in {}",
        r.summary.episodes,
        r.summary.total_agent_steps,
        r.evals.len(),
        r.files(&config.out).dir.join("eval").display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: Task13Args,
    }

    fn parse(argv: &[&str]) -> Result<Task13Args, clap::Error> {
        Cli::try_parse_from(std::iter::once("task13").chain(argv.iter().copied())).map(|c| c.args)
    }

    #[test]
    fn a_plans_study_arguments_parse_back_to_the_same_study() {
        let original = parse(&[
            "--preset",
            "matlab-biped",
            "--episodes",
            "300",
            "--checkpoints",
            "100,300",
            "--seed-list",
            "4,9",
            "--algos",
            "td3",
            "--eval-episodes",
            "3",
            "--resume-every-episodes",
            "25",
            "--out",
            "/shared/x",
            "--quiet",
        ])
        .unwrap();
        let config = original.config().unwrap();
        let plan = Plan::new(
            &config,
            std::path::Path::new("/bin/rlfc"),
            std::path::Path::new("/w"),
            std::path::Path::new("/w/p.sbatch"),
            original.quiet,
            Rate::Given {
                seconds_per_step: 1e-3,
            },
        )
        .unwrap();
        let args = plan.study_args().unwrap();
        let back = parse(&args.iter().map(String::as_str).collect::<Vec<_>>()).unwrap();
        assert!(back.quiet);
        let key = |c: &Task13Config| {
            (
                c.preset,
                c.episodes,
                c.checkpoints.clone(),
                c.seeds.clone(),
                c.algorithms.clone(),
                c.eval_episodes,
                c.out.clone(),
                c.precision,
                c.resume_every_episodes,
            )
        };
        assert_eq!(key(&back.config().unwrap()), key(&config));
    }

    #[test]
    fn plan_run_and_merge_exclude_each_other() {
        assert!(parse(&["--plan", "p.sbatch", "--merge"]).is_err());
        assert!(parse(&["--run", "td3-seed1", "--merge"]).is_err());
        assert!(parse(&["--plan", "p.sbatch", "--run", "td3-seed1"]).is_err());
        assert!(parse(&["--seconds-per-step", "0.002"]).is_err());
        assert!(parse(&["--plan", "p.sbatch", "--seconds-per-step", "0.002"]).is_ok());
    }
}
