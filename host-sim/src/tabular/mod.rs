//! Finite MDPs on the host: spec files, trained-table files, and the train / solve / sim runs
//! behind `rlfc mdp`, all on the core's `rlfc_core::tabular` (no algorithm here).
//!
//! Sizes: a spec loads into [`HostMdp`], capacity [`HOST_MAX_STATES`] x [`HOST_MAX_ACTIONS`].
//! `T` and `R` (the part that grows as `n_states^2 * n_actions`) are `Vec<f32>` sized to the
//! spec, so they never sit on a stack; the Q-tables (64 KiB each at full capacity) and DP
//! arrays are inline and small enough for any thread. The homework runs the same generic code
//! on its exact 8 x 2 device types.

pub mod agent_file;
pub mod homework;
pub mod sparse;
pub mod spec;

use std::time::Instant;

use rand_core::SeedableRng;
use rand_pcg::Pcg64Mcg;
use rlfc_core::fixed::I16F16;
use rlfc_core::tabular::{
    AgentOptions, DpOptions, DpSolution, EpisodeStats, Mdp, MdpEnv, MdpError, Method, QTable,
    QValue, ResetMode, SimStep, StopCriterion, StopReason, TabularAgent, TrainingOptions,
    UpdateRule, policy_iteration, sim, train, value_iteration,
};
use serde::Serialize;

use crate::progress::Progress;

/// Most states a spec may have.
pub const HOST_MAX_STATES: usize = 1024;
/// Most actions a spec may have.
pub const HOST_MAX_ACTIONS: usize = 16;
/// An MDP loaded from a spec.
pub type HostMdp = Mdp<HOST_MAX_STATES, HOST_MAX_ACTIONS, Vec<f32>>;

/// The number type of the Q-table.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum TableKind {
    /// f32.
    #[default]
    F32,
    /// Q16.16 fixed point, saturating.
    Q16,
}

/// One episode of training, with names (the CSV/JSON row).
#[derive(Clone, Debug, Serialize)]
pub struct EpisodeRecord {
    /// EpisodeIndex.
    pub episode: u32,
    /// The start state's name.
    pub start_state: String,
    /// EpisodeReward.
    pub episode_reward: f32,
    /// EpisodeSteps.
    pub episode_steps: u32,
    /// AverageReward.
    pub average_reward: f32,
    /// AverageSteps.
    pub average_steps: f32,
    /// TotalAgentSteps.
    pub total_agent_steps: u64,
    /// EpisodeQ0.
    pub episode_q0: f32,
    /// Ended in a terminal state.
    pub terminated: bool,
    /// Epsilon after the episode.
    pub epsilon: f32,
}

/// What a training run produced.
#[derive(Clone, Debug)]
pub struct TrainRun<const S: usize, const A: usize> {
    /// The table before training.
    pub q_before: QTable<S, A, f32>,
    /// The trained table (converted to f32 when trained in Q16.16).
    pub q: QTable<S, A, f32>,
    /// Per-episode statistics.
    pub episodes: Vec<EpisodeRecord>,
    /// Why training stopped.
    pub stop_reason: StopReason,
    /// Epsilon at the end.
    pub final_epsilon: f32,
    /// Wall time of the training loop, seconds.
    pub seconds: f64,
}

/// The episode start rule for a run.
pub fn reset_mode(start: Option<usize>) -> ResetMode {
    start.map_or(ResetMode::Uniform, ResetMode::Fixed)
}

/// Trains an agent on `mdp` (the core's `train`), in f32 or Q16.16.
pub fn train_agent<const S: usize, const A: usize, M>(
    mdp: &Mdp<S, A, M>,
    start: Option<usize>,
    agent: &AgentOptions,
    training: &TrainingOptions,
    table: TableKind,
    seed: u64,
    progress: &mut Progress,
) -> Result<Box<TrainRun<S, A>>, MdpError>
where
    M: AsRef<[f32]> + AsMut<[f32]>,
{
    match table {
        TableKind::F32 => train_typed::<f32, S, A, M>(mdp, start, agent, training, seed, progress),
        TableKind::Q16 => {
            train_typed::<I16F16, S, A, M>(mdp, start, agent, training, seed, progress)
        }
    }
}

fn train_typed<V: QValue, const S: usize, const A: usize, M>(
    mdp: &Mdp<S, A, M>,
    start: Option<usize>,
    options: &AgentOptions,
    training: &TrainingOptions,
    seed: u64,
    progress: &mut Progress,
) -> Result<Box<TrainRun<S, A>>, MdpError>
where
    M: AsRef<[f32]> + AsMut<[f32]>,
{
    let mut env = MdpEnv::new(mdp)?.with_reset(reset_mode(start))?;
    let mut agent = Box::new(TabularAgent::<S, A, V>::new(
        mdp.n_states(),
        mdp.n_actions(),
        *options,
    )?);
    let q_before = agent.q().convert::<f32>();
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let mut episodes = Vec::new();
    let clock = Instant::now();
    let summary = train(
        &mut *agent,
        &mut env,
        training,
        &mut rng,
        |e: &EpisodeStats| {
            episodes.push(EpisodeRecord {
                episode: e.episode,
                start_state: mdp.state_name(e.start_state).to_string(),
                episode_reward: e.episode_reward,
                episode_steps: e.episode_steps,
                average_reward: e.average_reward,
                average_steps: e.average_steps,
                total_agent_steps: e.total_agent_steps,
                episode_q0: e.episode_q0,
                terminated: e.terminated,
                epsilon: e.epsilon,
            });
            if e.episode.is_multiple_of(100) {
                progress.update(
                    u64::from(e.episode),
                    format!("average reward {:.2}", e.average_reward),
                );
            }
        },
    )?;
    let seconds = clock.elapsed().as_secs_f64();
    progress.finish();
    Ok(Box::new(TrainRun {
        q_before,
        q: agent.q().convert::<f32>(),
        episodes,
        stop_reason: summary.reason,
        final_epsilon: agent.epsilon(),
        seconds,
    }))
}

/// One simulated step, with names.
#[derive(Clone, Debug, Serialize)]
pub struct SimRecord {
    /// Step number, from 1.
    pub step: u32,
    /// s.
    pub state: String,
    /// a.
    pub action: String,
    /// r.
    pub reward: f32,
    /// s'.
    pub next: String,
    /// s' terminal.
    pub done: bool,
}

/// A greedy rollout's result.
#[derive(Clone, Debug, Serialize)]
pub struct SimRun {
    /// The state after the reset.
    pub start_state: String,
    /// The steps.
    pub trajectory: Vec<SimRecord>,
    /// `sum(Data.Reward)`.
    pub cumulative_reward: f32,
    /// Reached a terminal state.
    pub done: bool,
}

/// Resets and follows the greedy policy of `q` (the core's `sim`).
pub fn simulate<const S: usize, const A: usize, M>(
    mdp: &Mdp<S, A, M>,
    q: &QTable<S, A, f32>,
    start: Option<usize>,
    max_steps: u32,
    seed: u64,
) -> Result<SimRun, MdpError>
where
    M: AsRef<[f32]> + AsMut<[f32]>,
{
    let mut env = MdpEnv::new(mdp)?.with_reset(reset_mode(start))?;
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let mut trajectory = Vec::new();
    let summary = sim(q, &mut env, max_steps, &mut rng, |s: &SimStep| {
        trajectory.push(SimRecord {
            step: s.step,
            state: mdp.state_name(s.state).to_string(),
            action: mdp.action_name(s.action).to_string(),
            reward: s.reward,
            next: mdp.state_name(s.next).to_string(),
            done: s.done,
        });
    })?;
    Ok(SimRun {
        start_state: mdp.state_name(summary.start_state).to_string(),
        trajectory,
        cumulative_reward: summary.cumulative_reward,
        done: summary.done,
    })
}

/// Value or policy iteration.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum DpMethod {
    /// Value iteration.
    #[default]
    Value,
    /// Policy iteration.
    Policy,
}

/// Solves `mdp` by dynamic programming, on its nonzero transitions ([`sparse::SparseMdp`]:
/// the dense solution bit for bit, without reading the zeros).
pub fn solve<const S: usize, const A: usize, M>(
    mdp: &Mdp<S, A, M>,
    method: DpMethod,
    options: &DpOptions,
) -> Result<Box<DpSolution<S, A>>, MdpError>
where
    M: AsRef<[f32]> + AsMut<[f32]>,
{
    let sparse = sparse::SparseMdp::new(mdp)?;
    Ok(Box::new(match method {
        DpMethod::Value => value_iteration(&sparse, options)?,
        DpMethod::Policy => policy_iteration(&sparse, options)?,
    }))
}

/// One state of the learned-vs-DP comparison.
#[derive(Clone, Debug, Serialize)]
pub struct StateComparison {
    /// The state's name.
    pub state: String,
    /// `V*(s)`.
    pub v_star: f32,
    /// The optimal actions (all within tolerance).
    pub optimal_actions: Vec<String>,
    /// `max_a Q(s,a)` learned.
    pub learned_value: f32,
    /// The learned greedy action.
    pub learned_action: String,
    /// `max_a |Q(s,a) - Q*(s,a)|`.
    pub max_q_error: f32,
    /// The learned greedy action is optimal.
    pub policy_matches: bool,
}

/// Compares a learned table with DP over the start states (non-terminal, non-obstacle).
pub fn compare<const S: usize, const A: usize, M>(
    mdp: &Mdp<S, A, M>,
    q: &QTable<S, A, f32>,
    dp: &DpSolution<S, A>,
) -> Vec<StateComparison>
where
    M: AsRef<[f32]> + AsMut<[f32]>,
{
    let slack = 1e-4;
    (0..mdp.n_states())
        .filter(|&s| mdp.is_start_state(s))
        .map(|s| {
            let learned = q.greedy(s).unwrap_or(0);
            let max_q_error = (0..mdp.n_actions())
                .filter(|&a| mdp.is_valid_action(s, a))
                .map(|a| {
                    let e = (q.get(s, a).unwrap_or(f32::NAN) - dp.q.get(s, a).unwrap_or(0.0)).abs();
                    if e.is_nan() { f32::INFINITY } else { e }
                })
                .fold(0.0, f32::max);
            StateComparison {
                state: mdp.state_name(s).to_string(),
                v_star: dp.v.get(s).copied().unwrap_or(0.0),
                optimal_actions: (0..mdp.n_actions())
                    .filter(|&a| dp.is_optimal_action(s, a, slack))
                    .map(|a| mdp.action_name(a).to_string())
                    .collect(),
                learned_value: q.max(s).unwrap_or(f32::NAN),
                learned_action: mdp.action_name(learned).to_string(),
                max_q_error,
                policy_matches: dp.is_optimal_action(s, learned, slack),
            }
        })
        .collect()
}

/// The optimal expected return of an episode from the reset: `V*(start)` for a fixed start,
/// else the mean of `V*` over the start states (MATLAB's uniform reset).
pub fn optimal_expected_return<const S: usize, const A: usize, M>(
    mdp: &Mdp<S, A, M>,
    dp: &DpSolution<S, A>,
    start: Option<usize>,
) -> f32
where
    M: AsRef<[f32]> + AsMut<[f32]>,
{
    if let Some(s) = start {
        return dp.v.get(s).copied().unwrap_or(0.0);
    }
    let starts: Vec<usize> = (0..mdp.n_states())
        .filter(|&s| mdp.is_start_state(s))
        .collect();
    let sum: f64 = starts
        .iter()
        .map(|&s| f64::from(dp.v.get(s).copied().unwrap_or(0.0)))
        .sum();
    (sum / starts.len().max(1) as f64) as f32
}

/// MATLAB-style names of the options, for reports.
pub fn method_name(m: Method) -> &'static str {
    match m {
        Method::QLearning => "rlQAgent (Q-learning)",
        Method::Sarsa => "rlSARSAAgent (SARSA)",
    }
}

/// The update rule's name.
pub fn rule_name(r: UpdateRule) -> &'static str {
    match r {
        UpdateRule::Sgdm => "sgdm",
        UpdateRule::Textbook => "textbook (Q += LearnRate (y - Q))",
    }
}

/// `StopTrainingCriteria` and `StopTrainingValue` as MATLAB writes them.
pub fn stop_name(stop: StopCriterion) -> (String, String) {
    match stop {
        StopCriterion::AverageSteps(v) => ("AverageSteps".into(), v.to_string()),
        StopCriterion::AverageReward(v) => ("AverageReward".into(), v.to_string()),
        StopCriterion::EpisodeReward(v) => ("EpisodeReward".into(), v.to_string()),
        StopCriterion::GlobalStepCount(v) => ("GlobalStepCount".into(), v.to_string()),
        StopCriterion::EpisodeCount(v) => ("EpisodeCount".into(), v.to_string()),
        StopCriterion::None => ("none".into(), "-".into()),
    }
}

/// Writes the per-episode statistics as CSV.
pub fn episodes_csv(episodes: &[EpisodeRecord]) -> String {
    let mut out = String::from(
        "episode,start_state,episode_reward,episode_steps,average_reward,average_steps,total_agent_steps,episode_q0,terminated,epsilon\n",
    );
    for e in episodes {
        out.push_str(&format!(
            "{},\"{}\",{},{},{},{},{},{},{},{}\n",
            e.episode,
            e.start_state.replace('"', "\"\""),
            e.episode_reward,
            e.episode_steps,
            e.average_reward,
            e.average_steps,
            e.total_agent_steps,
            e.episode_q0,
            e.terminated,
            e.epsilon
        ));
    }
    out
}
