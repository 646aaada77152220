//! The training loop: one linear loop with MATLAB `rlTrainingOptions` semantics.
//!
//! Per episode: reset the plant (seed from the run seed and the episode index) and the noise,
//! record EpisodeQ0, then per step: act (uniform random during warm-up, else actor + noise),
//! step the plant, store the transition (terminated vs truncated), update the agent. After the
//! episode: statistics, stop criteria, evaluation, checkpoints, resume state.
//!
//! Output directory: `options.json` (the resolved options), `episodes.csv`, `summary.json`,
//! `learning_curve.png`, `actor.json` (the final actor, row-major `[out][in]` layers),
//! `policy.rlfp` (the actor as an f32 policy file, `rlfc_core::policy`), `agent.bin`,
//! `checkpoints/episode-N/` (at the requested counts), `resume/state.bin` (exact resume);
//! with domain randomization, `randomization.csv` (every episode's plant variation).

mod checkpoint;
mod formats;
mod options;

use std::path::{Path, PathBuf};
use std::time::Instant;

use rand::RngExt;
use rand_core::SeedableRng;
use serde::{Deserialize, Serialize};

pub use checkpoint::{
    ActorFile, AgentFile, CheckpointError, learning_curve, load_agent, load_resume, policy_file,
    read_episode_log,
};
pub use options::{RunConfig, StopCriterion, TrainOptions};

use crate::agent::Td3;
use crate::bounds::{self, OptionError};
use crate::noise::Noise;
use crate::plant::{Env, EnvError};
use crate::progress::Progress;
use crate::replay::ReplayBuffer;

/// The run's random number generator (minibatches, exploration, warm-up actions, smoothing).
pub type RunRng = rand_pcg::Pcg64Mcg;

/// Statistics of one episode (MATLAB `train` output fields).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeStats {
    /// 1-based episode index. MATLAB `EpisodeIndex`.
    pub episode: usize,
    /// Sum of rewards. MATLAB `EpisodeReward`.
    pub episode_reward: f64,
    /// Steps taken. MATLAB `EpisodeSteps`.
    pub episode_steps: usize,
    /// Mean EpisodeReward of the last `min(k, window)` episodes. MATLAB `AverageReward`.
    pub average_reward: f64,
    /// Mean EpisodeSteps over the same window. MATLAB `AverageSteps`.
    pub average_steps: f64,
    /// Steps since the start of training. MATLAB `TotalAgentSteps`.
    pub total_agent_steps: u64,
    /// The critic's estimate at the first observation with the actor's action (min over the
    /// critics). MATLAB `EpisodeQ0`.
    pub episode_q0: f64,
    /// The episode's actual discounted return `sum_t gamma^t r_t` (gamma = the agent's
    /// `discount_factor`): what EpisodeQ0 estimates, so `episode_q0 - discounted_return` is the
    /// critic's overestimation at the start state (for the exploring policy; a truncated
    /// episode's tail beyond the limit is not in it).
    pub discounted_return: f64,
    /// Mean greedy return on the evaluation seeds, when evaluated after this episode.
    pub eval_return: Option<f64>,
    /// Forward distance of the episode, metres (plants that travel).
    pub distance: f64,
}

/// What a finished run reports.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainSummary {
    /// Episodes run.
    pub episodes: usize,
    /// Total agent steps.
    pub total_agent_steps: u64,
    /// Gradient updates.
    pub updates: u64,
    /// AverageReward after the last episode.
    pub final_average_reward: f64,
    /// EpisodeQ0 of the last episode.
    pub final_episode_q0: f64,
    /// Last evaluation's mean return, if any.
    pub final_eval_return: Option<f64>,
    /// Why training stopped.
    pub stopped_by: String,
    /// Wall time of this process's part of the run, s (not part of the determinism contract).
    pub wall_seconds: f64,
    /// Agent steps per second in this process.
    pub steps_per_second: f64,
}

/// Result of a greedy evaluation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalResult {
    /// Return of each episode.
    pub returns: Vec<f64>,
    /// Steps of each episode.
    pub steps: Vec<usize>,
    /// Forward distance of each episode, metres.
    pub distances: Vec<f64>,
    /// Mean return.
    pub mean_return: f64,
    /// Population standard deviation of the returns.
    pub std_return: f64,
    /// Mean distance.
    pub mean_distance: f64,
    /// Mean steps per episode.
    pub mean_steps: f64,
}

/// Training failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TrainError {
    /// An option is out of range.
    #[error("invalid option: {0}")]
    Options(OptionError),
    /// The second thread could not be started.
    #[error("starting 2 threads: {0}")]
    Threads(#[from] rayon::ThreadPoolBuildError),
    /// The plant refused a call.
    #[error("plant error: {0}")]
    Env(#[from] EnvError),
    /// A run file could not be written.
    #[error(transparent)]
    File(#[from] crate::io::FileError),
    /// The learning curve could not be drawn.
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
    /// A run file's body does not encode.
    #[error("encoding: {0}")]
    Encode(postcard::Error),
    /// A fresh run was asked for in a directory that holds one.
    #[error(
        "{} already holds a run: use --resume to continue it or choose another --out",
        .0.display()
    )]
    Occupied(PathBuf),
    /// A resume was asked for in a directory that has no resume state yet.
    #[error(
        "{} holds no resume state yet: a run saves its first one {every_secs} s in (after the \
         episode that passes resume_every_secs), so this run stopped before; start it over \
         with --out {} after removing that directory",
        .dir.display(),
        .dir.display()
    )]
    NoResumeState {
        /// The run directory.
        dir: PathBuf,
        /// The run's resume cadence, seconds.
        every_secs: f64,
    },
    /// A resume or checkpoint file is unusable.
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
}

impl From<OptionError> for TrainError {
    fn from(e: OptionError) -> Self {
        TrainError::Options(e)
    }
}

/// How `run` starts.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Start {
    /// A new run; the output directory must not hold a run already.
    Fresh,
    /// Continue the run in the output directory from its resume state.
    Resume,
}

/// Everything that changes during training and is saved for an exact resume.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LoopState {
    /// The configuration of the run (checked on resume).
    pub config: RunConfig,
    /// The agent's networks and optimizers.
    pub agent: crate::agent::Td3State,
    /// Exploration noise process.
    pub noise: Noise,
    /// The run's RNG.
    pub rng: RunRng,
    /// Statistics of every episode so far.
    pub stats: Vec<EpisodeStats>,
    /// Agent steps so far.
    pub total_steps: u64,
    /// The replay buffer (absent when `resume_with_replay` is off).
    pub replay: Option<ReplayBuffer>,
}

/// Seed of episode `episode` (1-based) of a run: SplitMix64 of the pair, so that every
/// episode's start is fixed by the run seed alone.
pub fn episode_seed(run_seed: u64, episode: usize) -> u64 {
    splitmix64(run_seed ^ splitmix64(episode as u64))
}

/// Seed of the plant variation of episode `episode` (1-based) of a randomized run: like
/// [`episode_seed`], a function of the run seed and the episode alone (so a resumed run draws
/// what the uninterrupted one would), from a stream of its own.
pub fn randomization_seed(run_seed: u64, episode: usize) -> u64 {
    splitmix64(episode_seed(run_seed, episode) ^ 0xD0_3A11_2A7D_0312)
}

/// Seeds of the greedy evaluation episodes: the same for every run and every checkpoint.
pub fn eval_seeds(n: usize) -> Vec<u64> {
    (0..n).map(eval_seed).collect()
}

/// The `i`-th evaluation seed (`eval_seeds(n)` is the first `n`).
pub fn eval_seed(i: usize) -> u64 {
    splitmix64(0x5EED_E7A1 + i as u64)
}

/// Evaluation seeds whose episodes start from pairwise distinct initial states.
#[derive(Clone, Debug, PartialEq)]
pub struct DistinctStarts {
    /// The seeds, in [`eval_seed`] order.
    pub seeds: Vec<u64>,
    /// Candidates looked at: `eval_seed(0..scanned)`; seeds from `scanned` on were not used.
    pub scanned: usize,
}

/// The first `n` of [`eval_seed`]`(0), eval_seed(1), ...` whose first observations differ from
/// every earlier one's in at least one bit, so that no two evaluation episodes of a
/// deterministic policy repeat each other. (The biped's reset, like MATLAB's, returns the exact
/// rest pose with probability 1/2: of 20 plain seeds about 10 are that one episode.) Fails when
/// the plant offers fewer than `n` distinct starts in `64 n + 64` candidates.
pub fn distinct_eval_seeds<E: Env + ?Sized>(
    env: &mut E,
    n: usize,
) -> Result<DistinctStarts, EnvError> {
    let mut obs = vec![0.0f32; env.spec().obs_dim()];
    let mut seen = std::collections::HashSet::new();
    let mut seeds = Vec::with_capacity(n);
    let limit = 64 * n + 64;
    let mut i = 0;
    while seeds.len() < n {
        if i == limit {
            return Err(EnvError::FewDistinctStarts {
                wanted: n,
                found: seeds.len(),
                candidates: limit,
            });
        }
        let seed = eval_seed(i);
        env.reset(seed, &mut obs)?;
        if seen.insert(start_fingerprint(&obs)) {
            seeds.push(seed);
        }
        i += 1;
    }
    Ok(DistinctStarts { seeds, scanned: i })
}

/// The bits of a first observation, as one number (FNV-1a over the f32 bit patterns): equal
/// starts give equal fingerprints.
pub fn start_fingerprint(obs: &[f32]) -> u64 {
    obs.iter().fold(0xcbf2_9ce4_8422_2325, |h, x| {
        x.to_bits()
            .to_le_bytes()
            .iter()
            .fold(h, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
    })
}

fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// One greedy episode of [`rollout`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rollout {
    /// Undiscounted return.
    pub ret: f64,
    /// Steps taken.
    pub steps: usize,
    /// The plant's distance at the end (metres for the biped).
    pub distance: f64,
    /// Whether the episode ended in a terminal state (a fall) rather than the step limit.
    pub fell: bool,
}

/// What a greedy episode runs: an observation in, an action in `[-1, 1]` out. The agent's actor
/// ([`Td3`]) is one, and so is a policy file ([`crate::deploy::PolicyRunner`]), which computes
/// an f32 actor's very bits ([`crate::nn::Mlp::forward_sample`]).
pub trait Actor {
    /// Why an episode stopped: the plant refused a call, or (for an actor that can fail) the
    /// actor did.
    type Error: From<EnvError>;

    /// Writes the action for `obs` into `action`.
    fn act(&mut self, obs: &[f32], action: &mut [f32]) -> Result<(), Self::Error>;
}

impl Actor for Td3 {
    type Error = EnvError;

    fn act(&mut self, obs: &[f32], action: &mut [f32]) -> Result<(), EnvError> {
        Td3::act(self, obs, action);
        Ok(())
    }
}

/// Runs `actor` for one episode from `seed`, at most `limit` steps. When `record` is given,
/// every observation the actor saw is appended to it (row-major).
pub fn rollout<A: Actor + ?Sized, E: Env + ?Sized>(
    actor: &mut A,
    env: &mut E,
    seed: u64,
    limit: usize,
    mut record: Option<&mut Vec<f32>>,
) -> Result<Rollout, A::Error> {
    let mut obs = vec![0.0; env.spec().obs_dim()];
    let mut action = vec![0.0; env.spec().act_dim()];
    env.reset(seed, &mut obs)?;
    let (mut ret, mut steps, mut fell) = (0.0f64, 0, false);
    while steps < limit {
        if let Some(rec) = record.as_deref_mut() {
            rec.extend_from_slice(&obs);
        }
        actor.act(&obs, &mut action)?;
        let step = env.step(&action, &mut obs)?;
        steps += 1;
        ret += f64::from(step.reward);
        if step.done() {
            fell = step.terminated;
            break;
        }
    }
    Ok(Rollout {
        ret,
        steps,
        distance: f64::from(env.distance()),
        fell,
    })
}

/// Runs the greedy policy of `agent` for one episode per seed; at most `max_steps` steps each
/// (0 = the plant's limit).
pub fn evaluate<E: Env + ?Sized>(
    agent: &mut Td3,
    env: &mut E,
    seeds: &[u64],
    max_steps: usize,
) -> Result<EvalResult, EnvError> {
    let spec = env.spec();
    let limit = if max_steps == 0 {
        spec.max_steps
    } else {
        max_steps.min(spec.max_steps)
    };
    let (mut returns, mut distances, mut all_steps) = (Vec::new(), Vec::new(), Vec::new());
    for &seed in seeds {
        let r = rollout(agent, env, seed, limit, None)?;
        returns.push(r.ret);
        all_steps.push(r.steps);
        distances.push(r.distance);
    }
    let n = returns.len().max(1) as f64;
    let mean_return = returns.iter().sum::<f64>() / n;
    let std_return = (returns
        .iter()
        .map(|r| (r - mean_return).powi(2))
        .sum::<f64>()
        / n)
        .sqrt();
    let mean_distance = distances.iter().sum::<f64>() / n;
    let mean_steps = all_steps.iter().sum::<usize>() as f64 / n;
    Ok(EvalResult {
        returns,
        steps: all_steps,
        distances,
        mean_return,
        std_return,
        mean_distance,
        mean_steps,
    })
}

/// Mean of the last `min(k, window)` values (MATLAB `computeMetrics`).
fn window_mean(values: impl DoubleEndedIterator<Item = f64>, window: usize) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for v in values.rev().take(window) {
        sum += v;
        n += 1;
    }
    sum / n.max(1) as f64
}

/// The files of a run directory.
#[derive(Clone, Debug)]
pub struct RunFiles {
    /// The directory.
    pub dir: PathBuf,
}

impl RunFiles {
    /// `options.json`.
    pub fn options(&self) -> PathBuf {
        self.dir.join("options.json")
    }
    /// `episodes.csv`.
    pub fn episodes_csv(&self) -> PathBuf {
        self.dir.join("episodes.csv")
    }
    /// `summary.json`.
    pub fn summary(&self) -> PathBuf {
        self.dir.join("summary.json")
    }
    /// `resume/state.bin`.
    pub fn resume_state(&self) -> PathBuf {
        self.dir.join("resume").join("state.bin")
    }
    /// `agent.bin` (the final agent).
    pub fn agent(&self) -> PathBuf {
        self.dir.join("agent.bin")
    }
    /// `checkpoints/episode-N`.
    pub fn checkpoint(&self, episode: usize) -> PathBuf {
        self.dir
            .join("checkpoints")
            .join(format!("episode-{episode}"))
    }
}

/// The loop's state at its first episode: fresh from the seed, or the saved resume state with
/// the given options (after removing the temporary files a killed write left behind).
fn starting_state(
    config: &RunConfig,
    start: Start,
    files: &RunFiles,
    obs_dim: usize,
    act_dim: usize,
    sample_time: f32,
) -> Result<LoopState, TrainError> {
    let opts = &config.train;
    // Temporary files a killed write left behind (the run directory has one writer: this run).
    let mut dirs = vec![files.dir.clone(), files.dir.join("resume")];
    if let Ok(entries) = std::fs::read_dir(files.dir.join("checkpoints")) {
        dirs.extend(entries.filter_map(Result::ok).map(|e| e.path()));
    }
    for dir in &dirs {
        crate::io::step(crate::io::remove_stale_temps(dir), || {
            format!("cleaning {}", dir.display())
        })?;
    }

    // Fresh state, or the saved one.
    let state = match start {
        Start::Fresh => {
            if files.resume_state().exists() || files.summary().exists() {
                return Err(TrainError::Occupied(files.dir.clone()));
            }
            let mut rng = RunRng::seed_from_u64(opts.seed);
            let agent = Td3::new(config.agent.clone(), obs_dim, act_dim, &mut rng);
            LoopState {
                config: config.clone(),
                agent: agent.state().clone(),
                noise: Noise::new(config.agent.exploration, act_dim, sample_time),
                rng,
                stats: Vec::new(),
                total_steps: 0,
                replay: Some(ReplayBuffer::new(
                    config.agent.experience_buffer_length,
                    obs_dim,
                    act_dim,
                )),
            }
        }
        Start::Resume => {
            if !files.resume_state().exists() {
                return Err(TrainError::NoResumeState {
                    dir: files.dir.clone(),
                    every_secs: opts.resume_every_secs,
                });
            }
            let saved = load_resume(&files.resume_state())?;
            if !saved.config.same_run_as(config) {
                return Err(CheckpointError::ConfigMismatch(files.resume_state()).into());
            }
            // The budget, checkpoints and resume cadence may have changed: from now on the
            // given options are the run's.
            LoopState {
                config: config.clone(),
                ..saved
            }
        }
    };
    Ok(state)
}

/// The caller's buffers an episode steps through.
struct StepBuffers {
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    action: Vec<f32>,
}

/// What [`run_episode`] returns.
struct EpisodeSums {
    reward: f64,
    discounted_return: f64,
    steps: usize,
}

/// One episode's steps from the observation in `buffers.obs` (the plant already reset): act,
/// step the plant, store the transition, update the agent; at most `limit` steps.
fn run_episode<E: Env + ?Sized>(
    env: &mut E,
    agent: &mut Td3,
    replay: &mut ReplayBuffer,
    state: &mut LoopState,
    buffers: &mut StepBuffers,
    limit: usize,
) -> Result<EpisodeSums, TrainError> {
    let config = &state.config;
    let opts = &config.train;
    let gamma = f64::from(config.agent.discount_factor);
    let StepBuffers {
        obs,
        next_obs,
        action,
    } = buffers;
    let mut episode_reward = 0.0f64;
    let mut discounted_return = 0.0f64;
    let mut discount = 1.0f64;
    let mut steps = 0;
    while steps < limit {
        // Act: uniform random during warm-up, else the actor plus exploration noise.
        if state.total_steps < opts.warmup_steps as u64 {
            action
                .iter_mut()
                .for_each(|a| *a = state.rng.random_range(-1.0f32..1.0));
        } else {
            agent.act(obs, action);
            state.noise.perturb(&mut state.rng, action);
        }
        // Step the plant; reaching the loop's step limit is a truncation (bootstrap).
        let step = env.step(action, next_obs)?;
        steps += 1;
        state.total_steps += 1;
        episode_reward += f64::from(step.reward);
        discounted_return += discount * f64::from(step.reward);
        discount *= gamma;
        replay.push(obs, action, step.reward, next_obs, step.terminated);
        // Update once per step once warm-up is over and a minibatch is stored.
        if state.total_steps > opts.warmup_steps as u64
            && replay.len() >= config.agent.mini_batch_size
        {
            agent.update(replay, &mut state.rng);
        }
        std::mem::swap(obs, next_obs);
        if step.done() {
            break;
        }
    }
    Ok(EpisodeSums {
        reward: episode_reward,
        discounted_return,
        steps,
    })
}

/// Trains an agent on `env` with `config`, writing everything into `out_dir`; `start` says
/// whether to continue the run found there. The loop is single-threaded unless `threads` is 2
/// (twin critics side by side; the same numbers).
///
/// One function in MATLAB's order (start state, per episode: vary and reset, the steps,
/// statistics, stop criteria, checkpoints, resume state; then the final files), so that the
/// order of every effect on the run files can be read top to bottom; the parts that stand
/// alone are [`starting_state`] and [`run_episode`].
pub fn run<E: Env + ?Sized>(
    config: &RunConfig,
    env: &mut E,
    out_dir: &Path,
    start: Start,
    threads: usize,
    progress: &mut Progress,
) -> Result<TrainSummary, TrainError> {
    config.validate()?;
    bounds::capped(
        "threads",
        threads,
        1,
        2,
        "the twin critics update side by side on at most 2 threads",
    )?;
    let spec = env.spec().clone();
    let (obs_dim, act_dim) = (spec.obs_dim(), spec.act_dim());
    let files = RunFiles {
        dir: out_dir.to_path_buf(),
    };
    let opts = &config.train;
    let mut state = starting_state(config, start, &files, obs_dim, act_dim, spec.sample_time)?;
    crate::io::write_json_atomic(&files.options(), config)?;

    let mut agent = Td3::from_state(config.agent.clone(), obs_dim, act_dim, state.agent.clone());
    agent.set_threads(threads)?;
    let mut replay = state.replay.take().unwrap_or_else(|| {
        ReplayBuffer::new(config.agent.experience_buffer_length, obs_dim, act_dim)
    });
    let mut log = checkpoint::EpisodeLog::open(&files.episodes_csv(), &state.stats)?;

    let limit = if opts.max_steps_per_episode == 0 {
        spec.max_steps
    } else {
        opts.max_steps_per_episode.min(spec.max_steps)
    };
    let seeds = eval_seeds(opts.eval_episodes);
    let mut buffers = StepBuffers {
        obs: vec![0.0f32; obs_dim],
        next_obs: vec![0.0f32; obs_dim],
        action: vec![0.0f32; act_dim],
    };
    let t0 = Instant::now();
    let steps_at_start = state.total_steps;
    let mut last_resume = Instant::now();
    let mut stopped_by = "MaxEpisodes".to_string();
    let first_episode = state.stats.len() + 1;
    progress.update(state.stats.len() as u64, "");

    let randomized = !config.randomize.is_empty();
    for episode in first_episode..=opts.max_episodes {
        // Vary the plant (domain randomization); reset it and the exploration noise; record
        // EpisodeQ0.
        if randomized {
            env.vary(
                &config
                    .randomize
                    .draw(randomization_seed(opts.seed, episode)),
            )?;
        }
        env.reset(episode_seed(opts.seed, episode), &mut buffers.obs)?;
        state.noise.reset();
        let episode_q0 = f64::from(agent.q0(&buffers.obs));
        let sums = run_episode(
            env,
            &mut agent,
            &mut replay,
            &mut state,
            &mut buffers,
            limit,
        )?;
        let (episode_reward, discounted_return, steps) =
            (sums.reward, sums.discounted_return, sums.steps);

        // Episode statistics (MATLAB's running averages over the last min(k, N) episodes).
        let window = opts.score_averaging_window_length;
        let rewards = state
            .stats
            .iter()
            .map(|s| s.episode_reward)
            .chain([episode_reward]);
        let average_reward = window_mean(rewards, window);
        let steps_hist = state
            .stats
            .iter()
            .map(|s| s.episode_steps as f64)
            .chain([steps as f64]);
        let average_steps = window_mean(steps_hist, window);
        let distance = f64::from(env.distance());
        let eval_return = if opts.eval_every_episodes > 0 && episode % opts.eval_every_episodes == 0
        {
            // Greedy evaluations are on the nominal plant.
            if randomized {
                env.vary(&[])?;
            }
            Some(evaluate(&mut agent, env, &seeds, opts.max_steps_per_episode)?.mean_return)
        } else {
            None
        };
        let stats = EpisodeStats {
            episode,
            episode_reward,
            episode_steps: steps,
            average_reward,
            average_steps,
            total_agent_steps: state.total_steps,
            episode_q0,
            discounted_return,
            eval_return,
            distance,
        };
        log.append(&stats)?;
        let rate =
            (state.total_steps - steps_at_start) as f64 / t0.elapsed().as_secs_f64().max(1e-9);
        progress.update(
            episode as u64,
            format!(
                "avg reward {average_reward:.1}, Q0 {episode_q0:.1}, {rate:.0} steps/s{}",
                eval_return.map_or(String::new(), |e| format!(", eval {e:.1}"))
            ),
        );

        // Stop criteria (checked after every episode).
        let stop = opts
            .stop_training_criteria
            .met(&stats, opts.stop_training_value);
        state.stats.push(stats);

        // Checkpoints at the requested episode counts.
        if opts.checkpoints.contains(&episode) {
            state.agent = agent.state().clone();
            checkpoint::write_checkpoint(&files.checkpoint(episode), &state, &spec)?;
        }
        // Resume state: by episode count, by time, and at the end.
        let last = stop || episode == opts.max_episodes;
        let by_count = opts.resume_every_episodes > 0 && episode % opts.resume_every_episodes == 0;
        let by_time = opts.resume_every_secs > 0.0
            && last_resume.elapsed().as_secs_f64() >= opts.resume_every_secs;
        if by_count || by_time || last {
            state.agent = agent.state().clone();
            checkpoint::write_resume(
                &files.resume_state(),
                &state,
                &replay,
                opts.resume_with_replay,
            )?;
            last_resume = Instant::now();
        }
        if stop {
            stopped_by = format!(
                "{:?} >= {}",
                opts.stop_training_criteria, opts.stop_training_value
            );
            break;
        }
    }
    progress.finish();

    // Final files: the agent, the actor, the logs, the learning curve, the summary.
    state.agent = agent.state().clone();
    let wall = t0.elapsed().as_secs_f64();
    let last = state.stats.last();
    let summary = TrainSummary {
        episodes: state.stats.len(),
        total_agent_steps: state.total_steps,
        updates: state.agent.updates,
        final_average_reward: last.map_or(0.0, |s| s.average_reward),
        final_episode_q0: last.map_or(0.0, |s| s.episode_q0),
        final_eval_return: state.stats.iter().rev().find_map(|s| s.eval_return),
        stopped_by,
        wall_seconds: wall,
        steps_per_second: (state.total_steps - steps_at_start) as f64 / wall.max(1e-9),
    };
    checkpoint::write_final(&files, &state, &summary, &spec)?;
    Ok(summary)
}
