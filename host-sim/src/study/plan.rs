//! A study on a cluster: its runs as a Slurm job array (docs/cluster.md).
//!
//! Every (algorithm, seed) run of a study is independent and deterministic from its seed, so a
//! job array trains them one per task: task `i` runs `rlfc task13 <study> --run <label>` for the
//! `i`-th run of [`Task13Config::runs`] ([`super::run_one`]), which writes only `runs/<label>/`
//! under `--out`, on a filesystem every node shares. A task that runs again (requeued after a
//! preemption, or submitted again after a time-out) continues from its run's resume state. When
//! every task has finished, `rlfc task13 <study> --merge` ([`super::merge`]) exports and writes
//! the report: the files `rlfc task13 <study>` writes on one machine, the same bytes apart from
//! wall times. [`Plan::sbatch_script`] is the whole plan, one line per run inside a script that
//! `sbatch` takes as it is; the scheduling is Slurm's.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use super::StudyError;
use rand::RngExt;
use rand_core::SeedableRng;

use super::{RESUME_EVERY_SECS, Task13Config, algo_title, run_config, run_label};
use crate::agent::{Algorithm, Td3};
use crate::noise::Noise;
use crate::plant::{PlantKind, make};
use crate::replay::ReplayBuffer;
use crate::train::{RunRng, episode_seed};

/// Factor on a task's estimated training time: the rate is measured early in a run on the
/// planning machine, while a compute node may be slower or shared and late updates sample a
/// larger replay buffer.
pub const TIME_MARGIN: f64 = 1.5;
/// Seconds added to every task's time limit: start-up, loading a resume state, checkpoints.
pub const TIME_SLACK_SECS: f64 = 600.0;
/// Training steps per algorithm that [`measure_seconds_per_step`] times for a plan.
pub const MEASURE_STEPS: usize = 1000;

/// Where a plan's seconds per training step come from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Rate {
    /// Measured on the planning machine ([`measure_seconds_per_step`]); the slower algorithm's.
    Measured {
        /// Seconds per training step.
        seconds_per_step: f64,
        /// The algorithm it was measured on.
        algorithm: Algorithm,
        /// Training steps timed.
        steps: usize,
    },
    /// Given on the command line (`--seconds-per-step`), e.g. from an earlier study's report.
    Given {
        /// Seconds per training step.
        seconds_per_step: f64,
    },
}

impl Rate {
    /// Seconds per training step.
    pub fn seconds_per_step(self) -> f64 {
        match self {
            Rate::Measured {
                seconds_per_step, ..
            }
            | Rate::Given { seconds_per_step } => seconds_per_step,
        }
    }
}

/// A study planned as a Slurm job array.
#[derive(Clone, Debug)]
pub struct Plan {
    /// The study (its `out` is where the tasks write).
    pub config: Task13Config,
    /// The `rlfc` binary the tasks run: an absolute path every node sees.
    pub program: PathBuf,
    /// The directory the tasks run in (`--chdir`): a relative `--out` resolves from it.
    pub workdir: PathBuf,
    /// The script's own path, as the commands in its comments name it.
    pub script: PathBuf,
    /// Whether the commands pass `--quiet` (no progress lines in the tasks' logs).
    pub quiet: bool,
    /// The rate the time limit is estimated from.
    pub rate: Rate,
    /// The biped's step limit per episode (the plant's `max_steps`).
    pub max_steps_per_episode: usize,
}

impl Plan {
    /// A plan for `config`; checks the study, the rate and the paths ([`Plan::check`]).
    pub fn new(
        config: &Task13Config,
        program: &Path,
        workdir: &Path,
        script: &Path,
        quiet: bool,
        rate: Rate,
    ) -> Result<Self, StudyError> {
        Self::check(config, program, workdir, script)?;
        let s = rate.seconds_per_step();
        if !(s.is_finite() && s > 0.0) {
            return Err(StudyError::Invalid(format!(
                "--seconds-per-step must be a positive number of seconds, got {s}"
            )));
        }
        let env = make(PlantKind::Biped)?;
        Ok(Self {
            config: config.clone(),
            program: program.to_path_buf(),
            workdir: workdir.to_path_buf(),
            script: script.to_path_buf(),
            quiet,
            rate,
            max_steps_per_episode: env.spec().max_steps,
        })
    }

    /// Checks the study and that its paths can go into a script: before measuring the rate.
    pub fn check(
        config: &Task13Config,
        program: &Path,
        workdir: &Path,
        script: &Path,
    ) -> Result<(), StudyError> {
        config.validate()?;
        if !program.is_absolute() || !workdir.is_absolute() {
            return Err(StudyError::Invalid(format!(
                "the plan needs absolute paths for the rlfc binary ({}) and the working directory ({})",
                program.display(),
                workdir.display()
            )));
        }
        for (what, path) in [
            ("the rlfc binary", program),
            ("the working directory", workdir),
            ("--out", config.out.as_path()),
            ("--plan", script),
        ] {
            let text = path_str(path)?;
            if text.chars().any(|c| c.is_whitespace() || c == '%') {
                return Err(StudyError::Invalid(format!(
                    "{what} {text:?} holds a space or '%', which a #SBATCH line or Slurm's log \
                     name pattern would misread: use a path without them"
                )));
            }
        }
        Ok(())
    }

    /// The study's options after `rlfc task13`, every one spelled out, so that each task and the
    /// merge see the same study whatever defaults a later rlfc has.
    pub fn study_args(&self) -> Result<Vec<String>, StudyError> {
        let c = &self.config;
        let join = |v: Vec<String>| v.join(",");
        let mut args = vec![
            "--preset".to_string(),
            value_name(&c.preset)?,
            "--episodes".into(),
            c.episodes.to_string(),
            "--checkpoints".into(),
            join(c.checkpoints.iter().map(usize::to_string).collect()),
            "--seed-list".into(),
            join(c.seeds.iter().map(u64::to_string).collect()),
            "--algos".into(),
            join(
                c.algorithms
                    .iter()
                    .map(value_name)
                    .collect::<Result<_, _>>()?,
            ),
            "--eval-episodes".into(),
            c.eval_episodes.to_string(),
            "--precision".into(),
            value_name(&c.precision)?,
        ];
        if c.resume_every_episodes > 0 {
            args.push("--resume-every-episodes".into());
            args.push(c.resume_every_episodes.to_string());
        }
        if !c.randomize.is_empty() {
            args.push("--randomize".into());
            args.push(c.randomize.to_string());
        }
        if c.robustness {
            args.push("--robustness".into());
        }
        args.push("--out".into());
        args.push(path_str(&c.out)?.to_string());
        if self.quiet {
            args.push("--quiet".into());
        }
        Ok(args)
    }

    /// `rlfc task13 <study> <extra>` as one shell line.
    fn command(&self, extra: &[&str]) -> Result<String, StudyError> {
        let mut words = vec![path_str(&self.program)?.to_string(), "task13".into()];
        words.extend(self.study_args()?);
        words.extend(extra.iter().map(|s| s.to_string()));
        Ok(words
            .iter()
            .map(|w| shell_word(w))
            .collect::<Vec<_>>()
            .join(" "))
    }

    /// The command of array task `index`: train and evaluate that one run.
    pub fn run_command(&self, index: usize) -> Result<String, StudyError> {
        let (algorithm, seed) = *self
            .config
            .runs()
            .get(index)
            .ok_or_else(|| StudyError::Invalid(format!("the study has no run {index}")))?;
        self.command(&["--run", &run_label(algorithm, seed)])
    }

    /// The merge: export and report from the finished runs.
    pub fn merge_command(&self) -> Result<String, StudyError> {
        self.command(&["--merge"])
    }

    /// The same study on one machine.
    pub fn study_command(&self) -> Result<String, StudyError> {
        self.command(&[])
    }

    /// Agent steps of one run at most: every episode at the step limit, plus the evaluation
    /// episodes of every checkpoint.
    pub fn max_steps_per_run(&self) -> usize {
        let c = &self.config;
        let episodes = c.episodes + c.checkpoint_list().len() * c.eval_episodes;
        episodes * self.max_steps_per_episode
    }

    /// A task's time limit, seconds: [`Plan::max_steps_per_run`] at the plan's rate, times
    /// [`TIME_MARGIN`], plus [`TIME_SLACK_SECS`], in whole minutes.
    pub fn time_limit_secs(&self) -> u64 {
        let secs = self.max_steps_per_run() as f64 * self.rate.seconds_per_step() * TIME_MARGIN
            + TIME_SLACK_SECS;
        (secs / 60.0).ceil() as u64 * 60
    }

    /// The sbatch script: the job array's options, how to submit, resubmit and merge, and one
    /// command per run.
    pub fn sbatch_script(&self) -> Result<String, StudyError> {
        let c = &self.config;
        let runs = c.runs();
        let last = runs.len() - 1;
        let out = path_str(&c.out)?;
        let script = path_str(&self.script)?;
        let cadence = match c.resume_every_episodes {
            0 => format!("{RESUME_EVERY_SECS:.0} s"),
            n => format!("{RESUME_EVERY_SECS:.0} s and every {n} episodes"),
        };
        let rate = match self.rate {
            Rate::Measured {
                algorithm, steps, ..
            } => format!(
                "measured by the plan on its machine over {steps} steps of {}, the slower \
                 algorithm",
                algo_title(algorithm)
            ),
            Rate::Given { .. } => "given with --seconds-per-step".into(),
        };
        let agent = run_config(c.preset, runs[0].0, runs[0].1, c.episodes, &[], c.precision).agent;
        let env = make(PlantKind::Biped)?;
        let row_bytes = 4 * (2 * env.spec().obs_dim() + env.spec().act_dim() + 2);
        let transitions = agent
            .experience_buffer_length
            .min(c.episodes * self.max_steps_per_episode);
        let replay_mb = (transitions * row_bytes).div_ceil(1_000_000);

        let mut s = String::new();
        let _ = writeln!(s, "#!/bin/bash");
        let _ = writeln!(
            s,
            "# An rlfc Task 13 study as a Slurm job array: {} independent runs, one per array task.",
            runs.len()
        );
        for line in [
            "# Written by `rlfc task13 --plan`. Submit it as it is, or add the cluster's own",
            "# #SBATCH lines (--partition, --account, --mem) after the plan's and before the",
            "# first command: sbatch reads none after it.",
            "#",
            "# Submit every run:",
            &format!("#   sbatch {script}"),
            "# Submit again the runs that were cancelled, failed or ran out of time (the",
            "# array indices are the numbers in the case statement below):",
            &format!("#   sbatch --array=<i,j,...> {script}"),
            "# A task that runs again (requeued by Slurm after a preemption or a node failure,",
            "# or submitted again) continues its run from the run's resume state, written",
            &format!("# every {cadence}:"),
            &format!("#   {out}/runs/<run>/resume/state.bin"),
            "# A finished run is not trained again. Each task writes only its run's directory",
            "# and its log:",
            &format!("#   {out}/runs/<run>/"),
            &format!("#   {out}/slurm/<array job id>_<index>.out"),
            "#",
            "# When every task has finished, export and report (no training; the files the",
            "# study writes on one machine):",
            &format!("#   {}", self.merge_command()?),
            "# The study on one machine:",
            &format!("#   {}", self.study_command()?),
            "#",
            &format!(
                "# Time limit per task: at most {} agent steps ({} training and {} evaluation",
                self.max_steps_per_run(),
                c.episodes,
                c.checkpoint_list().len() * c.eval_episodes
            ),
            &format!(
                "# episodes of at most {} steps) x {:.2e} s per training step x {TIME_MARGIN} + {:.0} min.",
                self.max_steps_per_episode,
                self.rate.seconds_per_step(),
                TIME_SLACK_SECS / 60.0
            ),
            &format!("# The rate was {rate}."),
            &format!(
                "# Memory: the replay buffer grows to {replay_mb} MB (each run's resume state holds it"
            ),
            "# too, on disk).",
        ] {
            let _ = writeln!(s, "{line}");
        }
        let _ = writeln!(s, "#SBATCH --job-name=rlfc-task13");
        let _ = writeln!(s, "#SBATCH --array=0-{last}");
        let _ = writeln!(s, "#SBATCH --cpus-per-task=1");
        let _ = writeln!(s, "#SBATCH --time={}", slurm_time(self.time_limit_secs()));
        let _ = writeln!(s, "#SBATCH --requeue");
        let _ = writeln!(s, "#SBATCH --chdir={}", path_str(&self.workdir)?);
        let _ = writeln!(s, "#SBATCH --output={out}/slurm/%A_%a.out");
        let _ = writeln!(s, "#SBATCH --open-mode=append");
        let _ = writeln!(s, "set -eu");
        let _ = writeln!(
            s,
            "case \"${{SLURM_ARRAY_TASK_ID:?submit this script with sbatch}}\" in"
        );
        for index in 0..runs.len() {
            let _ = writeln!(s, "  {index}) exec {} ;;", self.run_command(index)?);
        }
        let _ = writeln!(
            s,
            "  *) echo \"array task $SLURM_ARRAY_TASK_ID: this study has runs 0-{last}\" >&2; \
             exit 2 ;;\nesac"
        );
        Ok(s)
    }

    /// Writes the script to [`Plan::script`] and creates the tasks' log directory
    /// (`OUT/slurm/`: Slurm does not create it).
    pub fn write(&self) -> Result<(), StudyError> {
        let logs = self.config.out.join("slurm");
        crate::io::step(std::fs::create_dir_all(&logs), || {
            format!("creating {}", logs.display())
        })?;
        crate::io::write_atomic(&self.script, self.sbatch_script()?.as_bytes())?;
        Ok(())
    }
}

/// Seconds per training step of `algorithm` in this study on this machine: `steps` steps of the
/// training loop's work (act with exploration noise, step the biped, store the transition, one
/// update), timed after a minibatch of uniform random transitions is stored. Single-threaded,
/// as a study's runs train.
pub fn measure_seconds_per_step(
    config: &Task13Config,
    algorithm: Algorithm,
    steps: usize,
) -> Result<f64, StudyError> {
    config.validate()?;
    let seed = config.seeds.first().copied().unwrap_or(1);
    let options = run_config(
        config.preset,
        algorithm,
        seed,
        config.episodes,
        &[],
        config.precision,
    )
    .agent;
    let mut env = make(PlantKind::Biped)?;
    let spec = env.spec().clone();
    let (obs_dim, act_dim) = (spec.obs_dim(), spec.act_dim());
    let mut rng = RunRng::seed_from_u64(seed);
    let mut agent = Td3::new(options.clone(), obs_dim, act_dim, &mut rng);
    let mut replay = ReplayBuffer::new(options.experience_buffer_length, obs_dim, act_dim);
    let mut noise = Noise::new(options.exploration, act_dim, spec.sample_time);
    let (mut obs, mut next, mut action) =
        (vec![0.0; obs_dim], vec![0.0; obs_dim], vec![0.0; act_dim]);
    let mut episode = 1;
    env.reset(episode_seed(seed, episode), &mut obs)?;
    let warmup = options.mini_batch_size;
    let mut t0 = Instant::now();
    for i in 0..warmup + steps.max(1) {
        if i == warmup {
            t0 = Instant::now();
        }
        if i < warmup {
            action
                .iter_mut()
                .for_each(|a| *a = rng.random_range(-1.0f32..1.0));
        } else {
            agent.act(&obs, &mut action);
            noise.perturb(&mut rng, &mut action);
        }
        let step = env.step(&action, &mut next)?;
        replay.push(&obs, &action, step.reward, &next, step.terminated);
        if i >= warmup {
            agent.update(&replay, &mut rng);
        }
        std::mem::swap(&mut obs, &mut next);
        if step.done() {
            episode += 1;
            env.reset(episode_seed(seed, episode), &mut obs)?;
            noise.reset();
        }
    }
    Ok(t0.elapsed().as_secs_f64() / steps.max(1) as f64)
}

/// A Slurm time limit: `HH:MM:SS`, or `D-HH:MM:SS` from a day on.
pub fn slurm_time(secs: u64) -> String {
    let (d, h, m, s) = (secs / 86_400, secs / 3600 % 24, secs / 60 % 60, secs % 60);
    if d > 0 {
        format!("{d}-{h:02}:{m:02}:{s:02}")
    } else {
        format!("{h:02}:{m:02}:{s:02}")
    }
}

/// `word` as one word of a POSIX shell line: as it is when it holds only characters the shell
/// leaves alone, otherwise in single quotes.
pub fn shell_word(word: &str) -> String {
    let plain = !word.is_empty()
        && word
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./,:=+@".contains(c));
    if plain {
        word.to_string()
    } else {
        format!("'{}'", word.replace('\'', r"'\''"))
    }
}

/// The command-line spelling of a clap value.
fn value_name<T: clap::ValueEnum>(value: &T) -> Result<String, StudyError> {
    value
        .to_possible_value()
        .map(|v| v.get_name().to_string())
        .ok_or_else(|| StudyError::Invalid("an option value without a command-line name".into()))
}

fn path_str(path: &Path) -> Result<&str, StudyError> {
    path.to_str().ok_or_else(|| {
        StudyError::Invalid(format!(
            "{} is not UTF-8, which a script cannot hold",
            path.display()
        ))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gemm::Precision;

    fn study(out: &str) -> Task13Config {
        Task13Config {
            preset: super::super::BipedPreset::Fast,
            episodes: 6000,
            checkpoints: Task13Config::scaled_checkpoints(6000),
            seeds: vec![1, 2, 3],
            algorithms: vec![Algorithm::Ddpg, Algorithm::Td3],
            eval_episodes: 20,
            jobs: 2,
            out: PathBuf::from(out),
            command: String::new(),
            precision: Precision::F32,
            resume_every_episodes: 0,
            randomize: Default::default(),
            robustness: false,
        }
    }

    fn plan(config: &Task13Config, seconds_per_step: f64) -> Plan {
        Plan::new(
            config,
            Path::new("/shared/rlfc/bin/rlfc"),
            Path::new("/shared/home/me"),
            Path::new("/shared/studies/task13.sbatch"),
            false,
            Rate::Given { seconds_per_step },
        )
        .unwrap()
    }

    #[test]
    fn the_time_limit_covers_every_step_at_the_rate_with_the_margin() {
        let p = plan(&study("/shared/studies/task13"), 2.13e-3);
        // 6000 training and 4 x 20 evaluation episodes of at most 400 steps.
        assert_eq!(p.max_steps_per_run(), (6000 + 80) * 400);
        let secs = 2_432_000.0 * 2.13e-3 * 1.5 + 600.0; // 8370.2 s
        assert_eq!(p.time_limit_secs(), 8400);
        assert!(p.time_limit_secs() as f64 >= secs);
        assert_eq!(slurm_time(8400), "02:20:00");
        assert_eq!(slurm_time(90_000), "1-01:00:00");
    }

    #[test]
    fn every_run_is_one_task_in_the_study_order() {
        let p = plan(&study("/shared/studies/task13"), 2e-3);
        let script = p.sbatch_script().unwrap();
        assert!(script.contains("#SBATCH --array=0-5\n"), "{script}");
        for (i, label) in [
            "ddpg-seed1",
            "td3-seed1",
            "ddpg-seed2",
            "td3-seed2",
            "ddpg-seed3",
            "td3-seed3",
        ]
        .iter()
        .enumerate()
        {
            let line = format!("  {i}) exec {} ;;\n", p.run_command(i).unwrap());
            assert!(script.contains(&line), "{line}");
            assert!(line.ends_with(&format!("--run {label} ;;\n")), "{line}");
        }
        assert!(p.run_command(6).is_err());
    }

    #[test]
    fn every_task_trains_with_the_study_s_randomization_and_robustness() {
        let mut config = study("/shared/studies/task13");
        assert!(
            !plan(&config, 2e-3)
                .study_args()
                .unwrap()
                .iter()
                .any(|a| a == "--randomize")
        );
        config.randomize = "mass=0.7:1.3,slope=-5:5".parse().unwrap();
        config.robustness = true;
        let p = plan(&config, 2e-3);
        for command in [p.run_command(0).unwrap(), p.merge_command().unwrap()] {
            assert!(
                command.contains(" --randomize mass=0.7:1.3,slope=-5:5 --robustness "),
                "{command}"
            );
        }
    }

    #[test]
    fn paths_a_script_cannot_carry_are_refused() {
        let config = study("/shared/my study");
        let err = Plan::new(
            &config,
            Path::new("/bin/rlfc"),
            Path::new("/w"),
            Path::new("/w/p.sbatch"),
            false,
            Rate::Given {
                seconds_per_step: 1e-3,
            },
        )
        .unwrap_err();
        assert!(err.to_string().contains("space"), "{err}");
        let bad_rate = Plan::new(
            &study("/shared/s"),
            Path::new("/bin/rlfc"),
            Path::new("/w"),
            Path::new("/w/p.sbatch"),
            false,
            Rate::Given {
                seconds_per_step: 0.0,
            },
        );
        assert!(bad_rate.is_err());
    }

    #[test]
    fn the_script_in_docs_cluster_md_is_the_one_the_plan_writes() {
        let doc =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/cluster.md"))
                .unwrap();
        let script = Plan::new(
            &study("/shared/me/task13"),
            Path::new("/shared/me/rlfc/target/release/rlfc"),
            Path::new("/shared/me"),
            Path::new("/shared/me/task13.sbatch"),
            false,
            Rate::Given {
                seconds_per_step: 2.5e-3,
            },
        )
        .unwrap()
        .sbatch_script()
        .unwrap();
        assert!(
            doc.contains(&format!("```sh\n{script}```\n")),
            "docs/cluster.md, \"The script\", should show:\n{script}"
        );
    }

    #[test]
    fn shell_words_are_quoted_only_when_needed() {
        assert_eq!(shell_word("--seed-list"), "--seed-list");
        assert_eq!(shell_word("1,2,3"), "1,2,3");
        assert_eq!(shell_word("a b"), "'a b'");
        assert_eq!(shell_word("it's"), r"'it'\''s'");
        assert_eq!(shell_word(""), "''");
    }
}
