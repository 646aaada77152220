//! Task 13: DDPG vs TD3 on the walking biped, several seeds, checkpoints, evaluation, report.
//!
//! `run` trains every (algorithm, seed) pair with [`crate::train::run`] (one run per core, in
//! parallel), keeping checkpoints at the requested episode counts; evaluates every checkpoint
//! with the greedy policy on the same evaluation seeds; exports the best checkpoint of each
//! algorithm as policy files; and writes the report ([`report`]).
//!
//! Layout of the output directory:
//! - `runs/<algo>-seed<N>/`: one training run (see [`crate::train`]), plus `timing.json` (wall
//!   time of its training) and `eval/episode-<E>.json` (the evaluation of each checkpoint).
//! - `policies/`: the exported best policies, f32 and fixed point.
//! - `report.md`, `learning_curves.png`, `checkpoints.png`, `checkpoints.csv`,
//!   `evaluations.csv`, `summary.json`.
//!
//! A run that was interrupted resumes from its last resume state when the same command is given
//! again; a finished run is not trained again.
//!
//! The runs are independent, so a study also runs one run per process: [`run_one`] trains and
//! evaluates one run and writes only its `runs/<run>/` directory, and [`merge`] exports and
//! reports from the finished runs without training (the same files as [`run`]). [`plan`] writes
//! these as a Slurm job array.

pub mod eval;
pub mod export;
pub mod plan;
pub mod report;

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use indicatif::MultiProgress;
use serde::{Deserialize, Serialize};

use crate::agent::{Algorithm, CriticTopology, Preset, Td3Options};
use crate::bounds::{self, OptionError};
use crate::nn::gemm::Precision;
use crate::noise::NoiseOptions;
use crate::plant::biped::BipedOptions;
use crate::plant::{PlantKind, Randomization, make};
use crate::progress::Progress;
use crate::train::{self, RunConfig, RunFiles, Start, TrainOptions, TrainSummary};

use eval::{CheckpointActor, CheckpointEval};

/// Why a study could not run, merge or be written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum StudyError {
    /// The request is unusable (the message says why and what to do).
    #[error("{0}")]
    Invalid(String),
    /// An option outside its allowed range.
    #[error(transparent)]
    Option(#[from] OptionError),
    /// Training failed.
    #[error(transparent)]
    Train(#[from] crate::train::TrainError),
    /// A run file is unusable.
    #[error(transparent)]
    Checkpoint(#[from] crate::train::CheckpointError),
    /// The plant could not be built.
    #[error(transparent)]
    Make(#[from] crate::plant::MakeError),
    /// The plant refused a call.
    #[error(transparent)]
    Env(#[from] crate::plant::EnvError),
    /// A policy file could not be built, quantized or run.
    #[error(transparent)]
    Policy(#[from] crate::deploy::PolicyBuildError),
    /// The robustness study of the exported policies failed.
    #[error(transparent)]
    Robustness(#[from] crate::robustness::RobustnessError),
    /// A file could not be read or written.
    #[error(transparent)]
    File(#[from] crate::io::FileError),
    /// A figure could not be drawn.
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
    /// A checkpoint has neither of the files its actor can come from.
    #[error(
        "neither {} nor {} exists (nor policy.rlfc, the policy file's older name): the \
         checkpoint cannot be evaluated or exported",
        .agent.display(),
        .policy.display()
    )]
    NoCheckpoint {
        /// The agent file looked for.
        agent: PathBuf,
        /// The f32 policy file looked for.
        policy: PathBuf,
    },
    /// A JSON file does not decode.
    #[error("decoding {}: {error}", .path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// Why.
        error: serde_json::Error,
    },
    /// One run of the study failed.
    #[error("run {label}: {error}")]
    Run {
        /// The run, e.g. `td3-seed1`.
        label: String,
        /// Why.
        error: Box<StudyError>,
    },
    /// A worker thread panicked.
    #[error("a training thread panicked")]
    Panicked,
}

impl StudyError {
    /// `error` as the failure of the run `label`.
    fn in_run(label: impl Into<String>) -> impl FnOnce(StudyError) -> StudyError {
        let label = label.into();
        move |error| StudyError::Run {
            label,
            error: Box::new(error),
        }
    }
}

/// The option sets Task 13 offers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum BipedPreset {
    /// MATLAB's walking-biped example, unchanged (400-300 networks, batch 256, OU noise, ...).
    MatlabBiped,
    /// Smaller networks and batch, Gaussian exploration and a random warm-up: trains a walking
    /// TD3 policy on 2 cores in a fraction of the time. Deviations: docs/task13.md, "Presets".
    Fast,
}

impl BipedPreset {
    /// The name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            BipedPreset::MatlabBiped => "matlab-biped",
            BipedPreset::Fast => "fast",
        }
    }
}

/// Hidden widths of the `fast` preset's actor and critics.
pub const FAST_HIDDEN: [usize; 2] = [128, 128];
/// Minibatch of the `fast` preset.
pub const FAST_BATCH: usize = 128;
/// Replay capacity of the `fast` preset.
pub const FAST_BUFFER: usize = 300_000;
/// Uniform random warm-up steps of the `fast` preset.
pub const FAST_WARMUP: usize = 5_000;

/// AverageReward's window in a study: MATLAB's example's `ScoreAveragingWindowLength`
/// (docs/references.md), or the whole run when it is shorter.
pub const AVERAGING_WINDOW: usize = 250;

/// [`AVERAGING_WINDOW`] for a run of `episodes`.
pub fn averaging_window(episodes: usize) -> usize {
    AVERAGING_WINDOW.min(episodes.max(1))
}

/// The resolved options of one Task 13 run.
pub fn run_config(
    preset: BipedPreset,
    algorithm: Algorithm,
    seed: u64,
    episodes: usize,
    checkpoints: &[usize],
    precision: Precision,
) -> RunConfig {
    let mut config = match preset {
        BipedPreset::MatlabBiped => {
            RunConfig::preset(PlantKind::Biped, algorithm, Preset::MatlabBiped)
        }
        BipedPreset::Fast => {
            let mut agent = Td3Options::preset(Preset::Sb3, algorithm);
            agent.actor_hidden = FAST_HIDDEN.to_vec();
            agent.critic_hidden = FAST_HIDDEN.to_vec();
            agent.critic_topology = CriticTopology::Concat;
            agent.mini_batch_size = FAST_BATCH;
            agent.experience_buffer_length = FAST_BUFFER;
            agent.exploration = NoiseOptions::Gaussian { std: 0.1 };
            RunConfig {
                env: PlantKind::Biped,
                algorithm,
                preset: Preset::Sb3,
                agent,
                train: TrainOptions {
                    warmup_steps: FAST_WARMUP,
                    ..TrainOptions::default()
                },
                randomize: Randomization::default(),
            }
        }
    };
    config.agent.precision = precision;
    let t = &mut config.train;
    t.max_episodes = episodes;
    t.seed = seed;
    t.score_averaging_window_length = averaging_window(episodes);
    t.eval_every_episodes = 0;
    t.checkpoints = checkpoints.to_vec();
    t.resume_every_secs = RESUME_EVERY_SECS;
    // The replay buffer goes into the resume state in both presets, so that a resumed or
    // extended run is the uninterrupted one bit for bit; it grows with use, to 232 MB at the
    // MATLAB preset's 1e6 transitions.
    t.resume_with_replay = true;
    config
}

/// Most seeds of one study: each trains one run per algorithm, and a study of Task 13's
/// budget takes about 25 minutes per run on one core.
pub const MAX_SEEDS: usize = 1000;

/// The first value of `list` that occurs twice.
fn duplicate<T: PartialEq + Copy>(list: &[T]) -> Option<T> {
    list.iter()
        .enumerate()
        .find(|&(i, x)| list[..i].contains(x))
        .map(|(_, &x)| x)
}

/// What `rlfc task13` was asked to do.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Task13Config {
    /// Option set.
    pub preset: BipedPreset,
    /// Episodes per run (the homework: 6000).
    pub episodes: usize,
    /// Episode counts at which checkpoints are kept and compared (the homework: 3000, 4000,
    /// 5000, 6000). The last is always `episodes`.
    pub checkpoints: Vec<usize>,
    /// Run seeds; each algorithm is trained once per seed.
    pub seeds: Vec<u64>,
    /// The algorithms compared.
    pub algorithms: Vec<Algorithm>,
    /// Greedy evaluation episodes per checkpoint (the same seeds for every checkpoint).
    pub eval_episodes: usize,
    /// Runs trained at the same time (one core each).
    pub jobs: usize,
    /// Output directory.
    pub out: PathBuf,
    /// The command line that produced this, for the report.
    pub command: String,
    /// Arithmetic of the large training products (`Td3Options::precision`); absent from the
    /// summary of an f32 study, as before the option existed.
    #[serde(default, skip_serializing_if = "is_f32")]
    pub precision: Precision,
    /// Each run writes its resume state every this many episodes as well as every
    /// [`RESUME_EVERY_SECS`] (0: by time only). The results do not depend on it. Absent from the
    /// summary when 0, as before the option existed.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub resume_every_episodes: usize,
    /// Domain randomization of every run's training episodes (`RunConfig::randomize`);
    /// absent from the summary of a study on the nominal plant, as before the option existed.
    #[serde(default, skip_serializing_if = "Randomization::is_empty")]
    pub randomize: Randomization,
    /// Also measure the robustness of the exported policies (`rlfc robustness`, a section of
    /// the report); absent from the summary when off, as before the option existed.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub robustness: bool,
}

fn is_f32(p: &Precision) -> bool {
    *p == Precision::F32
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// Seconds between two resume states of a run (and at the end of it).
pub const RESUME_EVERY_SECS: f64 = 60.0;

impl Task13Config {
    /// Checks the request before anything is trained or written; the error names the option,
    /// the value and the allowed range ([`crate::bounds`]).
    pub fn validate(&self) -> Result<(), OptionError> {
        bounds::capped(
            "episodes",
            self.episodes,
            1,
            bounds::MAX_EPISODES,
            "every episode's statistics stay in memory",
        )?;
        bounds::capped(
            "seeds",
            self.seeds.len(),
            1,
            MAX_SEEDS,
            "each seed trains one run per algorithm",
        )?;
        if let Some(seed) = duplicate(&self.seeds) {
            return Err(OptionError::new(
                "seed_list",
                seed,
                "each seed once (two runs of one seed would share a directory)",
            ));
        }
        bounds::count("algorithms", self.algorithms.len(), 1, 2)?;
        if let Some(algorithm) = duplicate(&self.algorithms) {
            return Err(OptionError::new(
                "algos",
                algo_name(algorithm),
                "each algorithm once",
            ));
        }
        bounds::eval_episodes("eval_episodes", self.eval_episodes)?;
        let cores = std::thread::available_parallelism().map_or(1, usize::from);
        bounds::capped(
            "jobs",
            self.jobs,
            1,
            cores,
            "one run per core of this machine",
        )?;
        self.precision.check_available()?;
        for &c in &self.checkpoints {
            bounds::capped(
                "checkpoints",
                c,
                1,
                self.episodes,
                "episode counts the runs reach",
            )?;
        }
        self.randomize
            .check(&BipedOptions::default())
            .map_err(|e| e.option_error("randomize", &self.randomize))
    }

    /// The checkpoints, sorted, with `episodes` included.
    pub fn checkpoint_list(&self) -> Vec<usize> {
        let mut c = self.checkpoints.clone();
        c.push(self.episodes);
        c.sort_unstable();
        c.dedup();
        c
    }

    /// The study's (algorithm, seed) runs, seed by seed (so that an interrupted study has both
    /// algorithms for its first seeds); a run's position here is its job-array index.
    pub fn runs(&self) -> Vec<(Algorithm, u64)> {
        self.seeds
            .iter()
            .flat_map(|&s| self.algorithms.iter().map(move |&a| (a, s)))
            .collect()
    }

    /// The run named `label` (`<algo>-seed<N>`, [`run_label`]), if it is one of the study's.
    pub fn find_run(&self, label: &str) -> Result<(Algorithm, u64), StudyError> {
        let runs = self.runs();
        runs.iter()
            .copied()
            .find(|&(a, s)| run_label(a, s) == label)
            .ok_or_else(|| {
                let names: Vec<String> = runs.iter().map(|&(a, s)| run_label(a, s)).collect();
                StudyError::Invalid(format!(
                    "--run {label}: not a run of this study; its runs are {}",
                    names.join(", ")
                ))
            })
    }

    /// The checkpoint list scaled from the homework's 3000/4000/5000/6000 to `episodes`.
    pub fn scaled_checkpoints(episodes: usize) -> Vec<usize> {
        [3, 4, 5, 6]
            .iter()
            .map(|k| (episodes.saturating_mul(*k) / 6).max(1))
            .collect()
    }
}

/// One (algorithm, seed) run of a Task 13 study.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunRecord {
    /// The algorithm.
    pub algorithm: Algorithm,
    /// The run seed.
    pub seed: u64,
    /// The run directory, relative to the study's output directory (`runs/<label>`).
    pub dir: PathBuf,
    /// Training wall time, seconds, summed over the invocations that trained it.
    pub wall_seconds: f64,
    /// The final summary of the training run.
    pub summary: TrainSummary,
    /// The evaluation of every checkpoint, in episode order.
    pub evals: Vec<CheckpointEval>,
    /// Whether this invocation trained the run (false: it was finished by an earlier one with
    /// the same `--out`).
    #[serde(default)]
    pub trained_now: bool,
}

impl RunRecord {
    /// Short label, e.g. `td3-seed1`.
    pub fn label(&self) -> String {
        run_label(self.algorithm, self.seed)
    }

    /// The run's files, in the study at `out`.
    pub fn files(&self, out: &Path) -> RunFiles {
        RunFiles {
            dir: out.join(&self.dir),
        }
    }
}

/// A run's directory relative to its study.
fn run_dir(label: &str) -> PathBuf {
    Path::new("runs").join(label)
}

/// Directory name of a run.
pub fn run_label(algorithm: Algorithm, seed: u64) -> String {
    format!("{}-seed{seed}", algo_name(algorithm))
}

/// `ddpg` or `td3`.
pub fn algo_name(algorithm: Algorithm) -> &'static str {
    match algorithm {
        Algorithm::Ddpg => "ddpg",
        Algorithm::Td3 => "td3",
    }
}

/// `DDPG` or `TD3`.
pub fn algo_title(algorithm: Algorithm) -> &'static str {
    match algorithm {
        Algorithm::Ddpg => "DDPG",
        Algorithm::Td3 => "TD3",
    }
}

/// Training wall time of a run, summed over the invocations that trained it (a resumed run
/// adds its part), so that seconds per step is `wall_seconds / total_agent_steps`.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
struct Timing {
    wall_seconds: f64,
}

/// Everything a finished study produced.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Task13Outcome {
    /// The request.
    pub config: Task13Config,
    /// Every run with its evaluations.
    pub runs: Vec<RunRecord>,
    /// The exported policies.
    pub exports: Vec<export::Exported>,
    /// The robustness study of the exported f32 policies (with `--robustness`); its own
    /// files are in `robustness/`, so it stays out of `summary.json`.
    #[serde(skip)]
    pub robustness: Option<crate::robustness::Outcome>,
    /// Wall time of this invocation, seconds.
    pub wall_seconds: f64,
    /// The report's observations ("What the numbers show"), one statement each.
    #[serde(skip)]
    pub observations: Vec<String>,
}

/// Trains, evaluates, exports and reports. Progress goes to `multi` (one bar per run).
pub fn run(
    config: &Task13Config,
    multi: &MultiProgress,
    quiet: bool,
) -> Result<Task13Outcome, StudyError> {
    config.validate()?;
    let t0 = Instant::now();
    crate::io::step(std::fs::create_dir_all(&config.out), || {
        format!("creating {}", config.out.display())
    })?;
    let checkpoints = config.checkpoint_list();
    let jobs = config.runs();
    let workers = config.jobs.clamp(1, jobs.len());

    // Train (and evaluate) every run; a worker takes the next job when it is free.
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<(usize, Result<RunRecord, StudyError>)>> = Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(&(algorithm, seed)) = jobs.get(i) else {
                        break;
                    };
                    let result =
                        train_and_evaluate(config, &checkpoints, algorithm, seed, multi, quiet)
                            .map(|(record, _)| record)
                            .map_err(StudyError::in_run(run_label(algorithm, seed)));
                    if let Ok(mut r) = results.lock() {
                        r.push((i, result));
                    }
                }
            });
        }
    });
    let mut results = results.into_inner().map_err(|_| StudyError::Panicked)?;
    results.sort_by_key(|(i, _)| *i);
    let mut runs = Vec::with_capacity(results.len());
    for (_, r) in results {
        runs.push(r?);
    }
    runs.sort_by_key(|r| {
        (
            config.algorithms.iter().position(|&a| a == r.algorithm),
            r.seed,
        )
    });

    let exports = export::export_best(config, &runs)?;
    let robustness = if config.robustness {
        Some(robustness_of(config, &exports, multi, quiet)?)
    } else {
        None
    };
    let mut outcome = Task13Outcome {
        config: config.clone(),
        runs,
        exports,
        robustness,
        wall_seconds: t0.elapsed().as_secs_f64(),
        observations: Vec::new(),
    };
    outcome.observations = report::write(&outcome)?;
    Ok(outcome)
}

/// The robustness study of the exported f32 policies side by side: the plant axes of
/// [`crate::robustness::plan::task13_axes`], one at a time, 20 episodes per point; in
/// `robustness/`.
fn robustness_of(
    config: &Task13Config,
    exports: &[export::Exported],
    multi: &MultiProgress,
    quiet: bool,
) -> Result<crate::robustness::Outcome, StudyError> {
    use crate::robustness::{self, Board, Plan, PolicyEntry, Study, plan};
    let study = Study {
        policies: exports
            .iter()
            .map(|x| PolicyEntry {
                label: format!("{}-{}", x.run, x.episode),
                path: config.out.join(&x.f32_file),
            })
            .collect(),
        base: BipedOptions::default(),
        plan: Plan {
            sweeps: plan::task13_axes()
                .into_iter()
                .map(plan::default_sweep)
                .collect(),
            pairs: Vec::new(),
            grid: Vec::new(),
        },
        episodes: 20,
        board: Board::Host,
        jobs: config.jobs.max(1),
        out: config.out.join("robustness"),
        command: config.command.clone(),
    };
    let progress = if quiet {
        Progress::hidden()
    } else {
        Progress::in_multi(multi, "robustness", 0, "episodes")
    };
    Ok(robustness::run(&study, progress)?)
}

/// One run of a study trained and evaluated by [`run_one`].
#[derive(Clone, Debug)]
pub struct RunOutcome {
    /// The run with its evaluations.
    pub record: RunRecord,
    /// How this invocation trained it: from the start, from its resume state, or not at all
    /// (`None`: an earlier invocation had finished it).
    pub start: Option<Start>,
}

/// Trains and evaluates the one run `label` of the study (e.g. `td3-seed2`), writing only
/// `runs/<label>/` under `config.out`: one task of a job array ([`plan`]). Like [`run`], it
/// resumes an interrupted run from its resume state and does not train a finished one again.
pub fn run_one(
    config: &Task13Config,
    label: &str,
    multi: &MultiProgress,
    quiet: bool,
) -> Result<RunOutcome, StudyError> {
    config.validate()?;
    let (algorithm, seed) = config.find_run(label)?;
    let (record, start) = train_and_evaluate(
        config,
        &config.checkpoint_list(),
        algorithm,
        seed,
        multi,
        quiet,
    )
    .map_err(StudyError::in_run(label))?;
    Ok(RunOutcome { record, start })
}

/// A run of a study that has not finished training.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Unfinished {
    /// Its label, e.g. `td3-seed2`.
    pub label: String,
    /// Its position in [`Task13Config::runs`]: the job-array index of its task.
    pub index: usize,
    /// Whether it has a resume state (it was started and will continue from there).
    pub has_resume_state: bool,
}

/// The runs of the study in `config.out` that have not finished training.
pub fn unfinished_runs(config: &Task13Config) -> Vec<Unfinished> {
    config
        .runs()
        .into_iter()
        .enumerate()
        .filter_map(|(index, (algorithm, seed))| {
            let label = run_label(algorithm, seed);
            let files = RunFiles {
                dir: config.out.join(run_dir(&label)),
            };
            finished_summary(&files, config.episodes)
                .is_none()
                .then(|| Unfinished {
                    label,
                    index,
                    has_resume_state: files.resume_state().exists(),
                })
        })
        .collect()
}

/// Exports and reports from the finished runs in `config.out` without training any: the
/// merge after every task of a job array has finished. The files are those [`run`] writes
/// (it reuses the runs' cached evaluations and evaluates a checkpoint that has none). Refuses,
/// naming them and their array indices, while a run is unfinished.
pub fn merge(
    config: &Task13Config,
    multi: &MultiProgress,
    quiet: bool,
) -> Result<Task13Outcome, StudyError> {
    config.validate()?;
    let unfinished = unfinished_runs(config);
    if !unfinished.is_empty() {
        let names: Vec<String> = unfinished
            .iter()
            .map(|u| {
                format!(
                    "{} (array task {}, {})",
                    u.label,
                    u.index,
                    if u.has_resume_state {
                        "resumes from its resume state"
                    } else {
                        "not started"
                    }
                )
            })
            .collect();
        let indices: Vec<String> = unfinished.iter().map(|u| u.index.to_string()).collect();
        return Err(StudyError::Invalid(format!(
            "{} of the {} runs in {} {} not finished training: {}. Wait for the tasks, or \
             submit them again (`sbatch --array={} <plan script>`), then merge",
            unfinished.len(),
            config.runs().len(),
            config.out.display(),
            if unfinished.len() == 1 { "has" } else { "have" },
            names.join(", "),
            indices.join(",")
        )));
    }
    run(config, multi, quiet)
}

/// The summary of a run that has trained its whole budget.
fn finished_summary(files: &RunFiles, episodes: usize) -> Option<TrainSummary> {
    read_json(&files.summary()).filter(|s: &TrainSummary| s.episodes >= episodes)
}

/// Trains (unless finished) and evaluates one run; the second value says how it was trained
/// (`None`: not at all).
fn train_and_evaluate(
    config: &Task13Config,
    checkpoints: &[usize],
    algorithm: Algorithm,
    seed: u64,
    multi: &MultiProgress,
    quiet: bool,
) -> Result<(RunRecord, Option<Start>), StudyError> {
    let label = run_label(algorithm, seed);
    let dir = config.out.join(run_dir(&label));
    let files = RunFiles { dir: dir.clone() };
    let mut run_config = run_config(
        config.preset,
        algorithm,
        seed,
        config.episodes,
        checkpoints,
        config.precision,
    );
    run_config.train.resume_every_episodes = config.resume_every_episodes;
    run_config.randomize = config.randomize.clone();
    let timing_path = dir.join("timing.json");
    let mut timing: Timing = read_json(&timing_path).unwrap_or_default();

    let done = finished_summary(&files, config.episodes);
    // A finished run is reported as it is: it must have been trained on the plant asked for.
    if done.is_some()
        && let Some(saved) = read_json::<RunConfig>(&files.options())
        && saved.randomize != run_config.randomize
    {
        return Err(StudyError::Invalid(format!(
            "{} was trained with --randomize `{}`, not `{}`: choose another --out",
            dir.display(),
            saved.randomize,
            run_config.randomize
        )));
    }
    let trained_now = done.is_none();
    let mut how = None;
    let summary = match done {
        Some(summary) => summary,
        None => {
            let mut env = make(PlantKind::Biped)?;
            let start = if files.resume_state().exists() {
                Start::Resume
            } else {
                Start::Fresh
            };
            let mut progress = if quiet {
                Progress::hidden()
            } else {
                Progress::in_multi(multi, &label, config.episodes as u64, "episodes")
            };
            let t = Instant::now();
            let summary = train::run(
                &run_config,
                env.as_mut(),
                &dir,
                start.clone(),
                1,
                &mut progress,
            )?;
            timing.wall_seconds += t.elapsed().as_secs_f64();
            crate::io::write_json_atomic(&timing_path, &timing)?;
            how = Some(start);
            summary
        }
    };

    // Evaluate every checkpoint from the same distinct initial states (cached in
    // eval/episode-N.json; a cache made from other seeds is evaluated again).
    let mut env = make(PlantKind::Biped)?;
    let seeds = train::distinct_eval_seeds(env.as_mut(), config.eval_episodes)?.seeds;
    let sample_time = f64::from(env.spec().sample_time);
    let mut evals = Vec::new();
    for &episode in checkpoints {
        let cache = dir.join("eval").join(format!("episode-{episode}.json"));
        let same_seeds = |e: &CheckpointEval| e.episodes.iter().map(|x| x.seed).eq(seeds.clone());
        if let Some(e) = read_json::<CheckpointEval>(&cache).filter(same_seeds) {
            evals.push(e);
            continue;
        }
        let mut actor = CheckpointActor::open(&files.checkpoint(episode), env.spec())?;
        let episodes = actor.evaluate(env.as_mut(), &seeds, None)?;
        let e = CheckpointEval {
            episode,
            sample_time,
            episodes,
        };
        crate::io::write_json_atomic(&cache, &e)?;
        evals.push(e);
    }
    let record = RunRecord {
        algorithm,
        seed,
        dir: run_dir(&label),
        wall_seconds: timing.wall_seconds,
        summary,
        evals,
        trained_now,
    };
    Ok((record, how))
}

fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Option<T> {
    let text = std::fs::read_to_string(path).ok()?;
    serde_json::from_str(&text).ok()
}

/// Reads a run's per-episode statistics up to its last checkpoint, from its `episodes.csv`
/// (which a study commits; the checkpoints' binary files it does not need).
pub fn read_stats(
    out: &Path,
    run: &RunRecord,
    last_checkpoint: usize,
) -> Result<Vec<train::EpisodeStats>, StudyError> {
    let path = run.files(out).episodes_csv();
    let mut stats = train::read_episode_log(&path)?;
    if stats.len() < last_checkpoint {
        return Err(StudyError::Invalid(format!(
            "{} has {} episodes, the study's last checkpoint is {last_checkpoint}",
            path.display(),
            stats.len()
        )));
    }
    stats.truncate(last_checkpoint);
    Ok(stats)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checkpoints_scale_from_the_homework_and_include_the_budget() {
        assert_eq!(
            Task13Config::scaled_checkpoints(6000),
            vec![3000, 4000, 5000, 6000]
        );
        assert_eq!(
            Task13Config::scaled_checkpoints(120),
            vec![60, 80, 100, 120]
        );
        let cfg = Task13Config {
            preset: BipedPreset::Fast,
            episodes: 100,
            checkpoints: vec![80, 20],
            seeds: vec![1],
            algorithms: vec![Algorithm::Td3],
            eval_episodes: 2,
            jobs: 1,
            out: PathBuf::from("x"),
            command: String::new(),
            precision: Precision::F32,
            resume_every_episodes: 0,
            randomize: Randomization::default(),
            robustness: false,
        };
        assert_eq!(cfg.checkpoint_list(), vec![20, 80, 100]);
        assert!(cfg.validate().is_ok());
        let bad = Task13Config {
            checkpoints: vec![200],
            ..cfg
        };
        assert!(
            bad.validate()
                .unwrap_err()
                .to_string()
                .starts_with("checkpoints = 200 is out of range")
        );
    }

    #[test]
    fn presets_differ_only_where_documented_and_validate() {
        for algo in [Algorithm::Ddpg, Algorithm::Td3] {
            let fast = run_config(
                BipedPreset::Fast,
                algo,
                3,
                6000,
                &[3000, 6000],
                Precision::F32,
            );
            let matlab = run_config(
                BipedPreset::MatlabBiped,
                algo,
                3,
                6000,
                &[3000, 6000],
                Precision::Bf16,
            );
            assert_eq!(matlab.agent.precision, Precision::Bf16);
            assert!(fast.validate().is_ok());
            // bf16 validates only where the CPU has the tile unit; elsewhere the refusal is
            // the behaviour under test.
            match Precision::Bf16.check_available() {
                Ok(()) => assert!(matlab.validate().is_ok()),
                Err(_) => {
                    let err = matlab.validate().unwrap_err().to_string();
                    assert!(err.contains("bf16"), "{err}");
                }
            }
            assert_eq!(fast.agent.actor_hidden, FAST_HIDDEN.to_vec());
            assert_eq!(matlab.agent.actor_hidden, vec![400, 300]);
            assert_eq!(fast.train.seed, 3);
            assert_eq!(
                fast.agent.num_critics,
                if algo == Algorithm::Td3 { 2 } else { 1 }
            );
        }
    }
}
