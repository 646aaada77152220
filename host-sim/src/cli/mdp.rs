//! `rlfc mdp`: finite MDPs and grid worlds (homework Tasks 1-12).
//!
//! - `rlfc mdp homework`: Tasks 1-12 with the options of Tasks 10-11, checked against DP;
//! - `rlfc mdp train --spec FILE [--out AGENT]`: train Q-learning or SARSA on any spec;
//! - `rlfc mdp solve --spec FILE`: value or policy iteration;
//! - `rlfc mdp sim --spec FILE --agent AGENT`: a greedy rollout of a saved table.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::{Args, Subcommand, ValueEnum};
use rlfc_core::tabular::{
    AgentOptions, DEFAULT_SIM_MAX_STEPS, DpOptions, Method, StopCriterion, TrainingOptions,
    UpdateRule,
};
use serde::Serialize;

use crate::progress::Progress;
use crate::tabular::agent_file::AgentFile;
use crate::tabular::homework::{HomeworkOptions, render_text, run_homework, write_outputs};
use crate::tabular::spec::{LoadedMdp, describe, load_spec};
use crate::tabular::{
    DpMethod, TableKind, compare, episodes_csv, optimal_expected_return, simulate, solve,
    stop_name, train_agent,
};

/// Arguments of `rlfc mdp`.
#[derive(Debug, Args)]
pub struct MdpArgs {
    /// What to do.
    #[command(subcommand)]
    pub command: MdpCommand,
}

/// The subcommands of `rlfc mdp`.
#[derive(Debug, Subcommand)]
pub enum MdpCommand {
    /// Homework Tasks 1-12 (defaults = Tasks 10-11), checked against dynamic programming.
    Homework(Box<HomeworkArgs>),
    /// Train a Q-learning or SARSA agent on a spec file.
    Train(Box<TrainArgs>),
    /// Solve a spec file by value or policy iteration.
    Solve(Box<SolveArgs>),
    /// Simulate a saved agent greedily on a spec file.
    Sim(Box<SimArgs>),
}

/// `rlfc mdp homework`.
#[derive(Debug, Args)]
pub struct HomeworkArgs {
    /// Output folder (learning-curve.png, training*.csv, report.json, report.txt, report.md).
    #[arg(long, default_value = "rlfc-mdp")]
    pub out: PathBuf,
    /// Seed of training and simulation.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print the report as JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// Agent options (defaults: Task 10).
    #[command(flatten)]
    pub agent: AgentFlags,
    /// Training options (defaults: Task 11).
    #[command(flatten)]
    pub training: TrainingFlags,
    /// `rlSimulationOptions.MaxSteps` for Task 12.
    #[arg(long, default_value_t = DEFAULT_SIM_MAX_STEPS)]
    pub sim_max_steps: u32,
}

/// `rlfc mdp train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// The MDP or grid world (.toml or .json, docs/mdp-format.md).
    #[arg(long)]
    pub spec: PathBuf,
    /// Save the trained table here (postcard, checked on load).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write per-episode statistics as CSV here.
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Start every episode in this state (overrides the spec's `start`; without either, MATLAB's
    /// uniform reset over the non-terminal states).
    #[arg(long)]
    pub start: Option<String>,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
    /// Agent options (defaults: MATLAB's).
    #[command(flatten)]
    pub agent: AgentFlags,
    /// Training options (defaults: MATLAB's).
    #[command(flatten)]
    pub training: TrainingFlags,
}

/// `rlfc mdp solve`.
#[derive(Debug, Args)]
pub struct SolveArgs {
    /// The MDP or grid world.
    #[arg(long)]
    pub spec: PathBuf,
    /// Discount factor gamma.
    #[arg(long, default_value_t = 0.99)]
    pub discount: f32,
    /// Value or policy iteration.
    #[arg(long, value_enum, default_value_t = DpMethod::Value)]
    pub method: DpMethod,
    /// Stop when a sweep changes no value by more than this.
    #[arg(long, default_value_t = 1e-9)]
    pub tolerance: f64,
    /// Cap on sweeps; past it the solve fails instead of hanging.
    #[arg(long, default_value_t = 100_000)]
    pub max_iterations: u32,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
}

/// `rlfc mdp sim`.
#[derive(Debug, Args)]
pub struct SimArgs {
    /// The MDP or grid world.
    #[arg(long)]
    pub spec: PathBuf,
    /// The trained table (from `rlfc mdp train --out`).
    #[arg(long)]
    pub agent: PathBuf,
    /// Start every episode in this state (overrides the spec's `start`; without either, MATLAB's
    /// uniform reset over the non-terminal states).
    #[arg(long)]
    pub start: Option<String>,
    /// `rlSimulationOptions.MaxSteps`.
    #[arg(long, default_value_t = DEFAULT_SIM_MAX_STEPS)]
    pub max_steps: u32,
    /// Seed of the reset and of stochastic transitions.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Q-learning or SARSA.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum AgentKind {
    /// rlQAgent.
    Q,
    /// rlSARSAAgent.
    Sarsa,
}

/// The update rule.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum RuleKind {
    /// MATLAB's sgdm optimizer applied to the table.
    Sgdm,
    /// Q += LearnRate (y - Q).
    Textbook,
}

/// `StopTrainingCriteria`.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum StopKind {
    /// AverageReward >= value.
    AverageReward,
    /// EpisodeReward >= value.
    EpisodeReward,
    /// AverageSteps >= value.
    AverageSteps,
    /// TotalAgentSteps >= value.
    GlobalStepCount,
    /// Episodes >= value.
    EpisodeCount,
    /// Only MaxEpisodes.
    None,
}

/// Agent options as flags; unset flags keep the command's defaults.
#[derive(Debug, Args)]
pub struct AgentFlags {
    /// Agent: q (rlQAgent) or sarsa (rlSARSAAgent).
    #[arg(long = "agent-type", value_enum)]
    pub agent_type: Option<AgentKind>,
    /// DiscountFactor.
    #[arg(long)]
    pub discount: Option<f32>,
    /// EpsilonGreedyExploration.Epsilon.
    #[arg(long)]
    pub epsilon: Option<f32>,
    /// EpsilonGreedyExploration.EpsilonDecay.
    #[arg(long)]
    pub epsilon_decay: Option<f32>,
    /// EpsilonGreedyExploration.EpsilonMin.
    #[arg(long)]
    pub epsilon_min: Option<f32>,
    /// Update rule: sgdm or textbook.
    #[arg(long, value_enum)]
    pub rule: Option<RuleKind>,
    /// CriticOptimizerOptions.LearnRate (the textbook alpha).
    #[arg(long)]
    pub learn_rate: Option<f32>,
    /// sgdm Momentum.
    #[arg(long)]
    pub momentum: Option<f32>,
    /// CriticOptimizerOptions.L2RegularizationFactor.
    #[arg(long)]
    pub l2: Option<f32>,
    /// Initial value of every table entry.
    #[arg(long)]
    pub initial_q: Option<f32>,
    /// Q-table number type.
    #[arg(long, value_enum, default_value_t = TableKind::F32)]
    pub table: TableKind,
}

impl AgentFlags {
    fn apply(&self, mut o: AgentOptions) -> AgentOptions {
        if let Some(k) = self.agent_type {
            o.method = match k {
                AgentKind::Q => Method::QLearning,
                AgentKind::Sarsa => Method::Sarsa,
            };
        }
        if let Some(r) = self.rule {
            o.rule = match r {
                RuleKind::Sgdm => UpdateRule::Sgdm,
                RuleKind::Textbook => UpdateRule::Textbook,
            };
        }
        let set = |slot: &mut f32, v: Option<f32>| {
            if let Some(v) = v {
                *slot = v;
            }
        };
        set(&mut o.discount, self.discount);
        set(&mut o.epsilon, self.epsilon);
        set(&mut o.epsilon_decay, self.epsilon_decay);
        set(&mut o.epsilon_min, self.epsilon_min);
        set(&mut o.learn_rate, self.learn_rate);
        set(&mut o.momentum, self.momentum);
        set(&mut o.l2, self.l2);
        set(&mut o.initial_q, self.initial_q);
        o
    }
}

/// Training options as flags; unset flags keep the command's defaults.
#[derive(Debug, Args)]
pub struct TrainingFlags {
    /// MaxEpisodes.
    #[arg(long)]
    pub max_episodes: Option<u32>,
    /// MaxStepsPerEpisode.
    #[arg(long)]
    pub max_steps: Option<u32>,
    /// ScoreAveragingWindowLength.
    #[arg(long)]
    pub window: Option<usize>,
    /// StopTrainingCriteria.
    #[arg(long, value_enum)]
    pub stop_criterion: Option<StopKind>,
    /// StopTrainingValue (with --stop-criterion, or replacing the default criterion's value).
    #[arg(long)]
    pub stop_value: Option<f64>,
}

impl TrainingFlags {
    fn apply(&self, mut o: TrainingOptions) -> anyhow::Result<TrainingOptions> {
        if let Some(v) = self.max_episodes {
            o.max_episodes = v;
        }
        if let Some(v) = self.max_steps {
            o.max_steps_per_episode = v;
        }
        if let Some(v) = self.window {
            o.averaging_window = v;
        }
        let kind = self.stop_criterion.unwrap_or(match o.stop {
            StopCriterion::AverageSteps(_) => StopKind::AverageSteps,
            StopCriterion::AverageReward(_) => StopKind::AverageReward,
            StopCriterion::EpisodeReward(_) => StopKind::EpisodeReward,
            StopCriterion::GlobalStepCount(_) => StopKind::GlobalStepCount,
            StopCriterion::EpisodeCount(_) => StopKind::EpisodeCount,
            StopCriterion::None => StopKind::None,
        });
        let current = match o.stop {
            StopCriterion::AverageSteps(v)
            | StopCriterion::AverageReward(v)
            | StopCriterion::EpisodeReward(v) => f64::from(v),
            StopCriterion::GlobalStepCount(v) => v as f64,
            StopCriterion::EpisodeCount(v) => f64::from(v),
            StopCriterion::None => 0.0,
        };
        let value = self.stop_value.unwrap_or(current);
        let count = |v: f64| -> anyhow::Result<u64> {
            if v.is_finite() && v >= 0.0 && v.fract() == 0.0 {
                Ok(v as u64)
            } else {
                anyhow::bail!("--stop-value {v}: this criterion needs a whole number >= 0")
            }
        };
        o.stop = match kind {
            StopKind::AverageReward => StopCriterion::AverageReward(value as f32),
            StopKind::EpisodeReward => StopCriterion::EpisodeReward(value as f32),
            StopKind::AverageSteps => StopCriterion::AverageSteps(value as f32),
            StopKind::GlobalStepCount => StopCriterion::GlobalStepCount(count(value)?),
            StopKind::EpisodeCount => StopCriterion::EpisodeCount(
                u32::try_from(count(value)?).context("--stop-value is too large")?,
            ),
            StopKind::None => StopCriterion::None,
        };
        Ok(o)
    }
}

/// Runs `rlfc mdp`.
pub fn run(args: MdpArgs) -> anyhow::Result<()> {
    match args.command {
        MdpCommand::Homework(a) => homework(*a),
        MdpCommand::Train(a) => train(*a),
        MdpCommand::Solve(a) => solve_spec(*a),
        MdpCommand::Sim(a) => sim(*a),
    }
}

fn homework(args: HomeworkArgs) -> anyhow::Result<()> {
    // Before the work: a folder that cannot take the report is found now, not after training.
    crate::io::check_writable(&args.out.join("report.json"))?;
    let options = HomeworkOptions {
        agent: args.agent.apply(AgentOptions::homework()),
        training: args.training.apply(TrainingOptions::homework())?,
        table: args.agent.table,
        seed: args.seed,
        sim_max_steps: args.sim_max_steps,
    };
    let report = run_homework(&options).map_err(|e| anyhow::anyhow!("{e}"))?;
    let files = write_outputs(&report, &args.out)?;
    if args.json {
        outln!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        out!("{}", render_text(&report));
        outln!("\nwrote:");
        for f in files {
            outln!("  {}", f.display());
        }
    }
    Ok(())
}

fn load(path: &Path) -> anyhow::Result<LoadedMdp> {
    load_spec(path).map_err(|e| anyhow::anyhow!("{e}"))
}

/// The start state: `--start NAME` if given, else the spec's `start`, else `None` (uniform).
fn start_state(loaded: &LoadedMdp, flag: Option<&str>) -> anyhow::Result<Option<usize>> {
    let Some(name) = flag else {
        return Ok(loaded.start);
    };
    let s = loaded
        .mdp
        .state_index(name)
        .map_err(|_| anyhow::anyhow!("--start: unknown state \"{name}\""))?;
    if !loaded.mdp.is_start_state(s) {
        anyhow::bail!("--start: \"{name}\" is terminal or an obstacle");
    }
    Ok(Some(s))
}

#[derive(Serialize)]
struct TrainOutput<'a> {
    spec: String,
    agent: crate::tabular::agent_file::SavedOptions,
    max_episodes: u32,
    max_steps_per_episode: u32,
    averaging_window: usize,
    stop_criterion: String,
    stop_value: String,
    seed: u64,
    stop_reason: String,
    episodes: usize,
    total_agent_steps: u64,
    final_average_reward: f32,
    final_epsilon: f32,
    optimal_expected_return: Option<f32>,
    comparison: &'a [crate::tabular::StateComparison],
    q: Vec<Vec<f32>>,
    saved: Option<String>,
}

fn train(args: TrainArgs) -> anyhow::Result<()> {
    for path in args.out.iter().chain(&args.csv) {
        crate::io::check_writable(path)?;
    }
    let loaded = load(&args.spec)?;
    let mdp = &loaded.mdp;
    let start = start_state(&loaded, args.start.as_deref())?;
    let agent = args.agent.apply(AgentOptions::default());
    let training = args.training.apply(TrainingOptions::default())?;
    let mut progress = if args.json {
        Progress::hidden()
    } else {
        Progress::new("mdp train", u64::from(training.max_episodes), "episodes")
    };
    let run = train_agent(
        mdp,
        start,
        &agent,
        &training,
        args.agent.table,
        args.seed,
        &mut progress,
    )
    .map_err(|e| anyhow::anyhow!("{}", describe(&e, mdp)))?;
    // DP is a check, not a requirement: a spec DP cannot solve still trains.
    let dp = solve(mdp, DpMethod::Value, &DpOptions::new(agent.discount)).ok();
    let comparison = dp
        .as_ref()
        .map(|dp| compare(mdp, &run.q, dp))
        .unwrap_or_default();
    if let Some(path) = &args.csv {
        crate::io::write_atomic(path, episodes_csv(&run.episodes).as_bytes())?;
    }
    if let Some(path) = &args.out {
        AgentFile::new(mdp, &run.q, args.agent.table == TableKind::Q16, &agent).save(path)?;
    }
    let last = run.episodes.last();
    let (stop_criterion, stop_value) = stop_name(training.stop);
    let out = TrainOutput {
        spec: args.spec.display().to_string(),
        agent: (&agent).into(),
        max_episodes: training.max_episodes,
        max_steps_per_episode: training.max_steps_per_episode,
        averaging_window: training.averaging_window,
        stop_criterion,
        stop_value,
        seed: args.seed,
        stop_reason: format!("{:?}", run.stop_reason),
        episodes: run.episodes.len(),
        total_agent_steps: last.map_or(0, |e| e.total_agent_steps),
        final_average_reward: last.map_or(f32::NAN, |e| e.average_reward),
        final_epsilon: run.final_epsilon,
        optimal_expected_return: dp
            .as_ref()
            .map(|dp| optimal_expected_return(mdp, dp, start)),
        comparison: &comparison,
        q: (0..mdp.n_states())
            .map(|s| run.q.row(s).map(<[f32]>::to_vec).unwrap_or_default())
            .collect(),
        saved: args.out.as_ref().map(|p| p.display().to_string()),
    };
    if args.json {
        outln!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    outln!(
        "trained {} on {}: {} episodes, {} steps, stopped by {}; final AverageReward {:.3} (optimal expected return {}), epsilon {:.4}",
        crate::tabular::method_name(agent.method),
        out.spec,
        out.episodes,
        out.total_agent_steps,
        out.stop_reason,
        out.final_average_reward,
        out.optimal_expected_return
            .map_or("n/a (DP failed)".into(), |v| format!("{v:.3}")),
        out.final_epsilon
    );
    print_comparison(&comparison);
    if let Some(saved) = &out.saved {
        outln!("saved the table to {saved}");
    }
    Ok(())
}

fn print_comparison(comparison: &[crate::tabular::StateComparison]) {
    if comparison.is_empty() {
        return;
    }
    let matches = comparison.iter().filter(|c| c.policy_matches).count();
    let worst = comparison.iter().map(|c| c.max_q_error).fold(0.0, f32::max);
    outln!(
        "against DP: greedy policy optimal in {matches}/{} states, max |Q - Q*| = {worst:.4}",
        comparison.len()
    );
    for c in comparison.iter().filter(|c| !c.policy_matches).take(10) {
        outln!(
            "  {}: learned {} (max Q {:.3}), optimal {} (V* {:.3})",
            c.state,
            c.learned_action,
            c.learned_value,
            c.optimal_actions.join(","),
            c.v_star
        );
    }
}

#[derive(Serialize)]
struct SolveOutput {
    method: DpMethod,
    discount: f32,
    iterations: u32,
    improvements: u32,
    /// The action names, in the order of every state's `q`.
    actions: Vec<String>,
    states: Vec<SolvedState>,
}

#[derive(Serialize)]
struct SolvedState {
    state: String,
    terminal: bool,
    v: f32,
    action: Option<String>,
    q: Vec<f32>,
}

fn solve_spec(args: SolveArgs) -> anyhow::Result<()> {
    let loaded = load(&args.spec)?;
    let mdp = &loaded.mdp;
    let options = DpOptions {
        discount: args.discount,
        tolerance: args.tolerance,
        max_iterations: args.max_iterations,
    };
    let dp =
        solve(mdp, args.method, &options).map_err(|e| anyhow::anyhow!("{}", describe(&e, mdp)))?;
    let states: Vec<SolvedState> = (0..mdp.n_states())
        .map(|s| SolvedState {
            state: mdp.state_name(s).to_string(),
            terminal: mdp.is_terminal(s),
            v: dp.v.get(s).copied().unwrap_or(0.0),
            action: mdp.is_start_state(s).then(|| {
                mdp.action_name(dp.policy.get(s).copied().unwrap_or(0))
                    .to_string()
            }),
            q: dp.q.row(s).map(<[f32]>::to_vec).unwrap_or_default(),
        })
        .collect();
    let out = SolveOutput {
        method: args.method,
        discount: args.discount,
        iterations: dp.iterations,
        improvements: dp.improvements,
        actions: (0..mdp.n_actions())
            .map(|a| mdp.action_name(a).to_string())
            .collect(),
        states,
    };
    if args.json {
        outln!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    let plural = |n: u32, word: &str| format!("{n} {word}{}", if n == 1 { "" } else { "s" });
    outln!(
        "{:?} iteration, discount {}: converged in {} ({})",
        args.method,
        args.discount,
        plural(out.iterations, "sweep"),
        plural(out.improvements, "improvement")
    );
    outln!(
        "{:<10} {:>10}  {:<8} Q(s,:) over {}",
        "state",
        "V*",
        "action",
        out.actions.join(" ")
    );
    for s in &out.states {
        let q: Vec<String> =
            s.q.iter()
                .map(|v| {
                    if v.is_finite() {
                        format!("{v:.4}")
                    } else {
                        "-".into()
                    }
                })
                .collect();
        outln!(
            "{:<10} {:>10.4}  {:<8} {}",
            s.state,
            s.v,
            s.action.as_deref().unwrap_or(if s.terminal {
                "(terminal)"
            } else {
                "(obstacle)"
            }),
            q.join(" ")
        );
    }
    Ok(())
}

fn sim(args: SimArgs) -> anyhow::Result<()> {
    let loaded = load(&args.spec)?;
    let mdp = &loaded.mdp;
    let file = AgentFile::load(&args.agent)?;
    file.check_matches(mdp)
        .with_context(|| args.agent.display().to_string())?;
    let q = file.table()?;
    let start = start_state(&loaded, args.start.as_deref())?;
    let run = simulate(mdp, &q, start, args.max_steps, args.seed)
        .map_err(|e| anyhow::anyhow!("{}", describe(&e, mdp)))?;
    if args.json {
        outln!("{}", serde_json::to_string_pretty(&run)?);
        return Ok(());
    }
    for s in &run.trajectory {
        outln!(
            "step {:>3}: {} --{}--> {}  reward {}{}",
            s.step,
            s.state,
            s.action,
            s.next,
            s.reward,
            if s.done { "  (terminal)" } else { "" }
        );
    }
    outln!(
        "start {}, {} steps, cumulative reward {}{}",
        run.start_state,
        run.trajectory.len(),
        run.cumulative_reward,
        if run.done {
            ""
        } else {
            " (stopped at --max-steps)"
        }
    );
    Ok(())
}
