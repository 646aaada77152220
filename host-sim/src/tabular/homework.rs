//! Homework Tasks 1-12 end to end.
//!
//! - [`run_homework_to_dir`]: the one call for `rlfc homework`: runs everything with
//!   [`HomeworkOptions`] (default = Tasks 10-11), writes the outputs into a folder and returns a
//!   [`HomeworkSummary`];
//! - [`run_homework`] returns every answer as a structured [`HomeworkReport`] (also saved as
//!   `report.json`): Tasks 1-12, the check against dynamic programming, and the same training
//!   with the other update rule ([`RuleRun`]);
//! - [`render_text`] (`rlfc mdp homework`, `report.txt`) and [`render_markdown`] (`report.md`,
//!   a `##` section for a larger report) present it with Task labels; [`write_outputs`] writes
//!   them with the learning curve (PNG) and the per-episode CSVs.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use rlfc_core::tabular::{
    AgentOptions, DpOptions, HOMEWORK_AGENT_BYTES_32BIT, HOMEWORK_TABLE_BYTES_32BIT, HomeworkMdp,
    MdpError, QTable, StopReason, TrainingOptions, UpdateRule, homework, homework_mdp,
};
use serde::Serialize;

use crate::io::FileError;

use super::{
    DpMethod, EpisodeRecord, SimRun, StateComparison, TableKind, compare, episodes_csv,
    method_name, optimal_expected_return, rule_name, simulate, solve, stop_name, train_agent,
};
use crate::plot::{Figure, Panel, Series};
use crate::progress::Progress;

/// The homework run's settings. `Default` = Tasks 10-11 exactly.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HomeworkOptions {
    /// Task 10's agent (sgdm, LearnRate 0.1, L2 0, discount 1, epsilon 0.9 / 1e-3 / 0.1).
    pub agent: AgentOptions,
    /// Task 11's training (400 episodes of at most 50 steps, window 30, AverageReward 13).
    pub training: TrainingOptions,
    /// f32 or Q16.16 table.
    pub table: TableKind,
    /// Seed of training and of the Task 12 simulation.
    pub seed: u64,
    /// `rlSimulationOptions.MaxSteps` for Task 12 (default 500).
    pub sim_max_steps: u32,
}

impl Default for HomeworkOptions {
    fn default() -> Self {
        Self {
            agent: AgentOptions::homework(),
            training: TrainingOptions::homework(),
            table: TableKind::F32,
            seed: 0,
            sim_max_steps: rlfc_core::tabular::DEFAULT_SIM_MAX_STEPS,
        }
    }
}

/// Task 1's parameters.
#[derive(Clone, Debug, Serialize)]
pub struct Task1 {
    /// `States`.
    pub states: usize,
    /// `Actions`.
    pub actions: Vec<String>,
    /// `RewardNT`.
    pub reward_non_terminal: f32,
    /// `RewardT`.
    pub reward_terminal: f32,
    /// `Transition_Probability`.
    pub transition_probability: f32,
}

/// A dense 3-D array as MATLAB shows it: `pages[a][s][s']` = `X(s, s', a)`.
pub type Pages = Vec<Vec<Vec<f32>>>;

/// Everything Tasks 1-12 ask to see, plus the DP check and the figures' data.
#[derive(Clone, Debug, Serialize)]
pub struct HomeworkReport {
    /// Task 1.
    pub task1: Task1,
    /// Task 3: `MDP.States`.
    pub states: Vec<String>,
    /// Task 3: `MDP.Actions`.
    pub actions: Vec<String>,
    /// Task 3: `T` right after `createMDP` (all zero).
    pub t_created: Pages,
    /// Task 3: `R` right after `createMDP` (all zero).
    pub r_created: Pages,
    /// Task 4: `MDP.TerminalStates`.
    pub terminal_states: Vec<String>,
    /// Task 4: `NonTerminalStates`.
    pub non_terminal_states: Vec<String>,
    /// Tasks 5-6: `T` after the transitions are set.
    pub t: Pages,
    /// Tasks 5-6: `R` after the rewards are set.
    pub r: Pages,
    /// Task 8: the table before training, rows = states.
    pub q_before: Vec<Vec<f32>>,
    /// Tasks 9-10: critic and agent options, `(MATLAB name, value)`.
    pub agent_options: Vec<(String, String)>,
    /// Task 11: training options, `(MATLAB name, value)`.
    pub training_options: Vec<(String, String)>,
    /// Task 11: per-episode statistics.
    pub episodes: Vec<EpisodeRecord>,
    /// Task 11: why training stopped (`"StopTrainingCriteria"` or `"MaxEpisodes"`).
    pub stop_reason: String,
    /// Task 11: epsilon at the end.
    pub final_epsilon: f32,
    /// Task 11: wall time of training, seconds.
    pub training_seconds: f64,
    /// Task 12: the greedy rollout.
    pub sim: SimRun,
    /// Task 12 (and Task 11's trained table): the table after training.
    pub q_after: Vec<Vec<f32>>,
    /// `Q*` from value iteration, rows = states.
    pub q_star: Vec<Vec<f32>>,
    /// Per non-terminal state: learned vs DP.
    pub comparison: Vec<StateComparison>,
    /// The optimal expected episode return under the uniform reset (mean of V*).
    pub optimal_expected_return: f32,
    /// Whether training produced a non-finite or exploding (|Q| > 1e6) table.
    pub diverged: bool,
    /// Bytes of the Q-table on a 32-bit device.
    pub device_table_bytes: usize,
    /// Bytes of the whole agent on a 32-bit device.
    pub device_agent_bytes: usize,
    /// The same training with the other update rule (textbook with alpha = LearnRate when the
    /// run is sgdm, sgdm when it is textbook), same exploration and seed: MATLAB's code and
    /// documentation disagree on which one a table critic runs (docs/tabular.md).
    pub alternative: RuleRun,
}

/// One training run, reduced to what the report compares.
#[derive(Clone, Debug, Serialize)]
pub struct RuleRun {
    /// The update rule's name.
    pub rule: String,
    /// `LearnRate`.
    pub learn_rate: f32,
    /// sgdm `Momentum` (unused by the textbook rule).
    pub momentum: f32,
    /// Per-episode statistics.
    pub episodes: Vec<EpisodeRecord>,
    /// `"StopTrainingCriteria"` or `"MaxEpisodes"`.
    pub stop_reason: String,
    /// The trained table, rows = states.
    pub q_after: Vec<Vec<f32>>,
    /// Per non-terminal state: learned vs DP.
    pub comparison: Vec<StateComparison>,
    /// Non-finite or exploding (|Q| > 1e6) table.
    pub diverged: bool,
    /// The Task 12 rollout of this table (same seed).
    pub sim: SimRun,
}

impl RuleRun {
    /// Non-terminal states whose greedy action is optimal.
    pub fn optimal_states(&self) -> usize {
        self.comparison.iter().filter(|c| c.policy_matches).count()
    }

    /// Largest `|Q - Q*|` over non-terminal states.
    pub fn max_q_error(&self) -> f32 {
        self.comparison
            .iter()
            .map(|c| c.max_q_error)
            .fold(0.0, f32::max)
    }

    /// AverageReward after the last episode.
    pub fn final_average_reward(&self) -> f32 {
        self.episodes.last().map_or(f32::NAN, |e| e.average_reward)
    }
}

fn stop_reason_name(reason: StopReason) -> String {
    match reason {
        StopReason::Criterion => "StopTrainingCriteria".into(),
        StopReason::MaxEpisodes => "MaxEpisodes".into(),
    }
}

fn diverged<const S: usize, const A: usize>(mdp: &HomeworkMdp, q: &QTable<S, A, f32>) -> bool {
    let mut diverged = false;
    q.for_each(|s, _, v| {
        if mdp.is_start_state(s) && !(v.is_finite() && v.abs() < 1e6) {
            diverged = true;
        }
    });
    diverged
}

/// The other update rule: sgdm -> textbook at alpha = LearnRate (the documented table rule);
/// textbook -> sgdm with the same LearnRate and Momentum.
pub fn alternative_options(agent: &AgentOptions) -> AgentOptions {
    AgentOptions {
        rule: match agent.rule {
            UpdateRule::Sgdm => UpdateRule::Textbook,
            UpdateRule::Textbook => UpdateRule::Sgdm,
        },
        ..*agent
    }
}

/// Runs Tasks 1-12 with `options` and checks the result against dynamic programming. One
/// function in the homework's order: each Task uses what the ones before it built, and the
/// report's fields are filled as the Tasks produce them.
pub fn run_homework(options: &HomeworkOptions) -> Result<HomeworkReport, MdpError> {
    let created = HomeworkMdp::new(8, 2, [0.0; 128], [0.0; 128])?;
    let mdp = homework_mdp()?;
    let mut progress = Progress::hidden();
    let run = train_agent(
        &mdp,
        None,
        &options.agent,
        &options.training,
        options.table,
        options.seed,
        &mut progress,
    )?;
    let sim = simulate(&mdp, &run.q, None, options.sim_max_steps, options.seed)?;
    let dp = solve(
        &mdp,
        DpMethod::Value,
        &DpOptions::new(options.agent.discount),
    )?;
    let other_agent = alternative_options(&options.agent);
    let other = train_agent(
        &mdp,
        None,
        &other_agent,
        &options.training,
        options.table,
        options.seed,
        &mut progress,
    )?;
    let alternative = RuleRun {
        rule: rule_name(other_agent.rule).into(),
        learn_rate: other_agent.learn_rate,
        momentum: other_agent.momentum,
        stop_reason: stop_reason_name(other.stop_reason),
        q_after: rows(&other.q),
        comparison: compare(&mdp, &other.q, &dp),
        diverged: diverged(&mdp, &other.q),
        sim: simulate(&mdp, &other.q, None, options.sim_max_steps, options.seed)?,
        episodes: other.episodes,
    };
    let names = |n: usize, f: &dyn Fn(usize) -> String| (0..n).map(f).collect::<Vec<_>>();
    let states = names(8, &|s| mdp.state_name(s).to_string());
    let (stop, stop_value) = stop_name(options.training.stop);
    let a = &options.agent;
    Ok(HomeworkReport {
        task1: Task1 {
            states: homework::HOMEWORK_STATES,
            actions: names(2, &|a| mdp.action_name(a).to_string()),
            reward_non_terminal: homework::REWARD_NON_TERMINAL,
            reward_terminal: homework::REWARD_TERMINAL,
            transition_probability: homework::TRANSITION_PROBABILITY,
        },
        actions: names(2, &|a| mdp.action_name(a).to_string()),
        t_created: pages(&created, true),
        r_created: pages(&created, false),
        terminal_states: states
            .iter()
            .enumerate()
            .filter(|&(s, _)| mdp.is_terminal(s))
            .map(|(_, n)| n.clone())
            .collect(),
        non_terminal_states: states
            .iter()
            .enumerate()
            .filter(|&(s, _)| !mdp.is_terminal(s))
            .map(|(_, n)| n.clone())
            .collect(),
        t: pages(&mdp, true),
        r: pages(&mdp, false),
        q_before: rows(&run.q_before),
        agent_options: vec![
            ("Agent".into(), method_name(a.method).into()),
            ("DiscountFactor".into(), a.discount.to_string()),
            (
                "EpsilonGreedyExploration.Epsilon".into(),
                a.epsilon.to_string(),
            ),
            (
                "EpsilonGreedyExploration.EpsilonDecay".into(),
                a.epsilon_decay.to_string(),
            ),
            (
                "EpsilonGreedyExploration.EpsilonMin".into(),
                a.epsilon_min.to_string(),
            ),
            (
                "CriticOptimizerOptions.Algorithm".into(),
                rule_name(a.rule).into(),
            ),
            (
                "CriticOptimizerOptions.LearnRate".into(),
                a.learn_rate.to_string(),
            ),
            (
                "CriticOptimizerOptions.Momentum".into(),
                a.momentum.to_string(),
            ),
            (
                "CriticOptimizerOptions.L2RegularizationFactor".into(),
                a.l2.to_string(),
            ),
            (
                "CriticOptimizerOptions.GradientThreshold".into(),
                "Inf (no clipping)".into(),
            ),
            ("rlTable initial value".into(), a.initial_q.to_string()),
            (
                "Q-table number type".into(),
                format!("{:?}", options.table).to_lowercase(),
            ),
        ],
        training_options: vec![
            (
                "MaxEpisodes".into(),
                options.training.max_episodes.to_string(),
            ),
            (
                "MaxStepsPerEpisode".into(),
                options.training.max_steps_per_episode.to_string(),
            ),
            (
                "ScoreAveragingWindowLength".into(),
                options.training.averaging_window.to_string(),
            ),
            ("StopTrainingCriteria".into(), stop),
            ("StopTrainingValue".into(), stop_value),
            ("seed".into(), options.seed.to_string()),
        ],
        stop_reason: stop_reason_name(run.stop_reason),
        final_epsilon: run.final_epsilon,
        training_seconds: run.seconds,
        optimal_expected_return: optimal_expected_return(&mdp, &dp, None),
        comparison: compare(&mdp, &run.q, &dp),
        q_star: rows(&dp.q),
        q_after: rows(&run.q),
        episodes: run.episodes.clone(),
        states,
        sim,
        diverged: diverged(&mdp, &run.q),
        alternative,
        device_table_bytes: HOMEWORK_TABLE_BYTES_32BIT,
        device_agent_bytes: HOMEWORK_AGENT_BYTES_32BIT,
    })
}

fn pages(mdp: &HomeworkMdp, t: bool) -> Pages {
    (0..mdp.n_actions())
        .map(|a| {
            (0..mdp.n_states())
                .map(|s| {
                    let row = if t { mdp.t_row(s, a) } else { mdp.r_row(s, a) };
                    row.map(<[f32]>::to_vec).unwrap_or_default()
                })
                .collect()
        })
        .collect()
}

fn rows<const S: usize, const A: usize>(q: &QTable<S, A, f32>) -> Vec<Vec<f32>> {
    (0..q.n_states())
        .map(|s| q.row(s).map(<[f32]>::to_vec).unwrap_or_default())
        .collect()
}

fn table(out: &mut String, header: &[String], row_names: &[String], values: &[Vec<f32>]) {
    let _ = write!(out, "{:>8}", "");
    for h in header {
        let _ = write!(out, " {h:>9}");
    }
    out.push('\n');
    for (name, row) in row_names.iter().zip(values) {
        let _ = write!(out, "{name:>8}");
        for v in row {
            let _ = write!(out, " {:>9}", number(*v));
        }
        out.push('\n');
    }
}

/// `v` with 4 decimals, or in scientific notation when it is too large for a table column.
pub fn number(v: f32) -> String {
    if v.is_finite() && v.abs() >= 1e5 {
        format!("{v:.3e}")
    } else {
        format!("{v:.4}")
    }
}

/// Steps of a long rollout shown before it is elided (the full trajectory is in report.json).
const SHOWN_STEPS: usize = 12;

fn matlab_pages(
    out: &mut String,
    name: &str,
    pages: &Pages,
    states: &[String],
    actions: &[String],
) {
    for (a, page) in pages.iter().enumerate() {
        let action = actions.get(a).map_or("?", String::as_str);
        let _ = writeln!(out, "{name}(:,:,{}) = {name}(s, s', {action}):", a + 1);
        let _ = write!(out, "{:>6}", "");
        for s in states {
            let _ = write!(out, " {s:>4}");
        }
        out.push('\n');
        for (s, row) in states.iter().zip(page) {
            let _ = write!(out, "{s:>6}");
            for v in row {
                let _ = write!(out, " {v:>4}");
            }
            out.push('\n');
        }
    }
}

/// The report as text, each section labelled with its Task.
pub fn render_text(r: &HomeworkReport) -> String {
    let mut o = String::new();
    text_model(&mut o, r);
    text_training(&mut o, r);
    text_checks(&mut o, r);
    o
}

/// Tasks 1-8 as text: the parameters, the MDP, the environment, the table before training.
fn text_model(o: &mut String, r: &HomeworkReport) {
    let t1 = &r.task1;
    let _ = writeln!(o, "== Task 1: parameters");
    let _ = writeln!(
        o,
        "States = {}; Actions = [\"{}\"]; RewardNT = {}; RewardT = {}; Transition_Probability = {}",
        t1.states,
        t1.actions.join("\", \""),
        t1.reward_non_terminal,
        t1.reward_terminal,
        t1.transition_probability
    );
    let _ = writeln!(o, "\n== Task 2: MDP = createMDP({}, Actions)", t1.states);
    let _ = writeln!(
        o,
        "\n== Task 3: states, actions, and T, R right after createMDP"
    );
    let _ = writeln!(o, "MDP.States  = [{}]", r.states.join(" "));
    let _ = writeln!(o, "MDP.Actions = [{}]", r.actions.join(" "));
    let zero_t = r.t_created.iter().flatten().flatten().all(|&v| v == 0.0);
    let zero_r = r.r_created.iter().flatten().flatten().all(|&v| v == 0.0);
    let _ = writeln!(
        o,
        "MDP.T and MDP.R are {n}x{n}x{a} arrays; observation: every entry is 0 (T all zero: {zero_t}, R all zero: {zero_r}). createMDP only sizes the model; transitions and rewards must be filled in.",
        n = r.states.len(),
        a = r.actions.len()
    );
    matlab_pages(o, "T", &r.t_created, &r.states, &r.actions);
    let _ = writeln!(o, "\n== Task 4: terminal states");
    let _ = writeln!(o, "MDP.TerminalStates = [{}]", r.terminal_states.join(" "));
    let _ = writeln!(
        o,
        "NonTerminalStates  = [{}]",
        r.non_terminal_states.join(" ")
    );
    let _ = writeln!(
        o,
        "\n== Tasks 5-6: rewards R(:,:,:) = RewardNT, R(:,[s1 s8],:) = RewardT; deterministic moves"
    );
    matlab_pages(o, "R", &r.r, &r.states, &r.actions);
    matlab_pages(o, "T", &r.t, &r.states, &r.actions);
    let _ = writeln!(
        o,
        "\n== Task 7: env = rlMDPEnv(MDP): {} observations, {} actions, ResetFcn = [] (uniform over non-terminal states)",
        r.states.len(),
        r.actions.len()
    );
    let _ = writeln!(
        o,
        "\n== Task 8: qTable = rlTable(stateInfo, actionInfo), before training"
    );
    table(o, &r.actions, &r.states, &r.q_before);
}

/// Tasks 9-12 as text: the agent and training options, the training summary, the greedy rollout.
fn text_training(o: &mut String, r: &HomeworkReport) {
    let _ = writeln!(
        o,
        "\n== Tasks 9-10: critic (rlQValueFunction) and agent options"
    );
    for (k, v) in &r.agent_options {
        let _ = writeln!(o, "  {k:<46} {v}");
    }
    let _ = writeln!(
        o,
        "  memory on a 32-bit device: Q-table {} bytes, whole agent {} bytes (Q, sgdm velocity, options, epsilon, pending step)",
        r.device_table_bytes, r.device_agent_bytes
    );
    let _ = writeln!(o, "\n== Task 11: training options and summary");
    for (k, v) in &r.training_options {
        let _ = writeln!(o, "  {k:<46} {v}");
    }
    if let Some(last) = r.episodes.last() {
        let _ = writeln!(
            o,
            "  stopped by {} after {} episodes, {} steps in {:.1} ms; final episode reward {}, AverageReward {:.2}, AverageSteps {:.2}, EpisodeQ0 {:.4}, epsilon {:.4}",
            r.stop_reason,
            last.episode,
            last.total_agent_steps,
            r.training_seconds * 1e3,
            last.episode_reward,
            last.average_reward,
            last.average_steps,
            last.episode_q0,
            r.final_epsilon
        );
    }
    let _ = writeln!(
        o,
        "  the best possible expected return is {:.2} (mean of V* over s2..s7), so AverageReward 13 can never be reached: training always runs all MaxEpisodes",
        r.optimal_expected_return
    );
    let _ = writeln!(o, "\n== Task 12: Data = sim(qAgent, env): greedy rollout");
    let n = r.sim.trajectory.len();
    for (i, s) in r.sim.trajectory.iter().enumerate() {
        if n > SHOWN_STEPS + 2 && (SHOWN_STEPS..n - 2).contains(&i) {
            if i == SHOWN_STEPS {
                let _ = writeln!(
                    o,
                    "  ... {} more steps (all in report.json) ...",
                    n - SHOWN_STEPS - 2
                );
            }
            continue;
        }
        let _ = writeln!(
            o,
            "  step {:>2}: {} --{}--> {}  reward {:>4}{}",
            s.step,
            s.state,
            s.action,
            s.next,
            s.reward,
            if s.done { "  (terminal)" } else { "" }
        );
    }
    let _ = writeln!(
        o,
        "  start {}, cumulativeReward = sum(Data.Reward) = {}{}",
        r.sim.start_state,
        r.sim.cumulative_reward,
        if r.sim.done {
            ""
        } else {
            " (stopped at MaxSteps, no terminal state)"
        }
    );
}

/// The text's checks: the trained table, dynamic programming beside it, the other update rule.
fn text_checks(o: &mut String, r: &HomeworkReport) {
    let _ = writeln!(o, "\n== Q-table after training (QTable{{1}})");
    table(o, &r.actions, &r.states, &r.q_after);
    let _ = writeln!(
        o,
        "\n== Check against dynamic programming (value iteration, same discount)"
    );
    let _ = writeln!(
        o,
        "  {:<6} {:>8} {:<12} {:>10} {:<8} {:>12} policy",
        "state", "V*", "optimal", "max Q", "greedy", "max|Q-Q*|"
    );
    for c in &r.comparison {
        let _ = writeln!(
            o,
            "  {:<6} {:>8.4} {:<12} {:>10} {:<8} {:>12} {}",
            c.state,
            c.v_star,
            c.optimal_actions.join(","),
            number(c.learned_value),
            c.learned_action,
            number(c.max_q_error),
            if c.policy_matches {
                "optimal"
            } else {
                "NOT optimal"
            }
        );
    }
    let matches = r.comparison.iter().filter(|c| c.policy_matches).count();
    let _ = writeln!(
        o,
        "  greedy policy optimal in {matches}/{} non-terminal states",
        r.comparison.len()
    );
    if let Some(note) = r.divergence_note() {
        let _ = writeln!(o, "  NOTE: {note}");
    }
    let alt = &r.alternative;
    let _ = writeln!(
        o,
        "\n== The same training with the other update rule: {}, LearnRate {} (docs/tabular.md)",
        alt.rule, alt.learn_rate
    );
    let _ = writeln!(
        o,
        "  stopped by {} after {} episodes; final AverageReward {:.2}; greedy policy optimal in {}/{} non-terminal states; max |Q - Q*| = {:.4}{}",
        alt.stop_reason,
        alt.episodes.len(),
        alt.final_average_reward(),
        alt.optimal_states(),
        alt.comparison.len(),
        alt.max_q_error(),
        if alt.diverged { " (diverged)" } else { "" }
    );
    let _ = writeln!(
        o,
        "  sim: {}; cumulative reward {}",
        trajectory_line(&alt.sim),
        alt.sim.cumulative_reward
    );
    let _ = writeln!(o, "  Q-table after training:");
    table(o, &r.actions, &r.states, &alt.q_after);
}

/// `s5 -left-> s4 -left-> s3`: a rollout on one line.
pub fn trajectory_line(sim: &SimRun) -> String {
    let mut line = sim.start_state.clone();
    for s in sim.trajectory.iter().take(SHOWN_STEPS) {
        let _ = write!(line, " -{}-> {}", s.action, s.next);
    }
    if sim.trajectory.len() > SHOWN_STEPS {
        let _ = write!(line, " ... ({} steps)", sim.trajectory.len());
    }
    if !sim.done {
        line.push_str(" (no terminal state within MaxSteps)");
    }
    line
}

/// The report as a markdown section (for `rlfc homework`'s report): a `##` heading, one `###`
/// per group of Tasks, the learning curve linked as `learning-curve.png` (relative to the
/// folder [`write_outputs`] writes).
pub fn render_markdown(r: &HomeworkReport) -> String {
    let mut o = String::new();
    markdown_model(&mut o, r);
    markdown_agent(&mut o, r);
    markdown_checks(&mut o, r);
    o
}

/// A Q-table as a Markdown table, one row per state.
fn q_table(o: &mut String, r: &HomeworkReport, q: &[Vec<f32>]) {
    let _ = writeln!(o, "| state | {} |", r.actions.join(" | "));
    let _ = writeln!(o, "|---|{}", "---:|".repeat(r.actions.len()));
    for (name, row) in r.states.iter().zip(q) {
        let row = row.iter().map(|&v| number(v)).collect::<Vec<_>>();
        let _ = writeln!(o, "| {name} | {} |", row.join(" | "));
    }
}

/// Tasks 1-7 in Markdown: the parameters, the MDP and its environment.
fn markdown_model(o: &mut String, r: &HomeworkReport) {
    let t1 = &r.task1;
    let _ = writeln!(o, "## Finite MDP and Q-learning (Tasks 1-12)\n");
    let _ = writeln!(
        o,
        "The homework MDP built, trained and simulated by `rlfc_core::tabular` (the same code as on the device), and checked against dynamic programming. Full text output: `report.txt`; data: `report.json`, `training.csv`.\n"
    );
    let _ = writeln!(o, "### Tasks 1-7: the MDP and its environment\n");
    let _ = writeln!(
        o,
        "- Task 1: `States = {}`, `Actions = [\"{}\"]`, `RewardNT = {}`, `RewardT = {}`, `Transition_Probability = {}`.",
        t1.states,
        t1.actions.join("\", \""),
        t1.reward_non_terminal,
        t1.reward_terminal,
        t1.transition_probability
    );
    let zero = r
        .t_created
        .iter()
        .chain(&r.r_created)
        .flatten()
        .flatten()
        .all(|&v| v == 0.0);
    let _ = writeln!(
        o,
        "- Tasks 2-3: `MDP.States = [{}]`, `MDP.Actions = [{}]`; `T` and `R` are {n}x{n}x{} arrays, {} right after `createMDP`: it only sizes the model.",
        r.states.join(" "),
        r.actions.join(" "),
        r.actions.len(),
        if zero { "all zero" } else { "NOT all zero" },
        n = r.states.len()
    );
    let _ = writeln!(
        o,
        "- Task 4: `MDP.TerminalStates = [{}]`, `NonTerminalStates = [{}]`.",
        r.terminal_states.join(" "),
        r.non_terminal_states.join(" ")
    );
    let _ = writeln!(
        o,
        "- Tasks 5-6: `R(s,s',a) = {}` except `{}` for entering a terminal state; `T(s,s-1,left) = T(s,s+1,right) = 1` (s1 and s8 stay put on the move off the end). The arrays are printed in `report.txt`.",
        t1.reward_non_terminal, t1.reward_terminal
    );
    let _ = writeln!(
        o,
        "- Task 7: `env = rlMDPEnv(MDP)`: {} observations, {} actions, each episode starts uniformly at random in {}.\n",
        r.states.len(),
        r.actions.len(),
        r.non_terminal_states.join(", ")
    );
}

/// Tasks 8-11 in Markdown: the table, the critic, the agent and the training.
fn markdown_agent(o: &mut String, r: &HomeworkReport) {
    let _ = writeln!(o, "### Tasks 8-10: the table, the critic and the agent\n");
    let before_zero = r.q_before.iter().flatten().all(|&v| v == 0.0);
    let _ = writeln!(
        o,
        "Task 8: `rlTable` is {}x{}, {}before training. Tasks 9-10:\n",
        r.states.len(),
        r.actions.len(),
        if before_zero { "all zero " } else { "" }
    );
    let _ = writeln!(o, "| option | value |\n|---|---|");
    for (k, v) in &r.agent_options {
        let _ = writeln!(o, "| `{k}` | {v} |");
    }
    let _ = writeln!(
        o,
        "\nOn a 32-bit device the table takes {} bytes and the whole agent {} bytes.\n",
        r.device_table_bytes, r.device_agent_bytes
    );
    let _ = writeln!(o, "### Task 11: training\n");
    let _ = writeln!(o, "| option | value |\n|---|---|");
    for (k, v) in &r.training_options {
        let _ = writeln!(o, "| `{k}` | {v} |");
    }
    if let Some(last) = r.episodes.last() {
        let _ = writeln!(
            o,
            "\nStopped by {} after {} episodes ({} agent steps, {:.1} ms): final AverageReward {:.2}, AverageSteps {:.2}, EpisodeQ0 {:.4}, epsilon {:.4}. The best possible expected return is {:.2} (mean of V* over the start states), so `StopTrainingValue = 13` is unreachable and training always runs all `MaxEpisodes`.\n",
            r.stop_reason,
            last.episode,
            last.total_agent_steps,
            r.training_seconds * 1e3,
            last.average_reward,
            last.average_steps,
            last.episode_q0,
            r.final_epsilon,
            r.optimal_expected_return
        );
    }
    let _ = writeln!(
        o,
        "![Episode reward and average reward per episode](learning-curve.png)\n"
    );
}

/// Task 12 in Markdown, with the check against dynamic programming and the other update rule.
fn markdown_checks(o: &mut String, r: &HomeworkReport) {
    let _ = writeln!(
        o,
        "### Task 12: simulation and the check against dynamic programming\n"
    );
    let _ = writeln!(
        o,
        "`Data = sim(qAgent, env)`: {}. **Cumulative reward `sum(Data.Reward)` = {}** (optimal from {}: {}).\n",
        trajectory_line(&r.sim),
        r.sim.cumulative_reward,
        r.sim.start_state,
        r.comparison
            .iter()
            .find(|c| c.state == r.sim.start_state)
            .map_or("n/a".into(), |c| format!("{}", c.v_star))
    );
    let _ = writeln!(o, "Q-table after training:\n");
    q_table(o, r, &r.q_after);
    let _ = writeln!(
        o,
        "\nAgainst value iteration (`Q*` with the same discount):\n"
    );
    let _ = writeln!(
        o,
        "| state | V* | optimal | learned max Q | greedy | max \\|Q-Q*\\| | policy |"
    );
    let _ = writeln!(o, "|---|---:|---|---:|---|---:|---|");
    for c in &r.comparison {
        let _ = writeln!(
            o,
            "| {} | {:.4} | {} | {} | {} | {} | {} |",
            c.state,
            c.v_star,
            c.optimal_actions.join(", "),
            number(c.learned_value),
            c.learned_action,
            number(c.max_q_error),
            if c.policy_matches {
                "optimal"
            } else {
                "**not optimal**"
            }
        );
    }
    let matches = r.comparison.iter().filter(|c| c.policy_matches).count();
    let _ = writeln!(
        o,
        "\nGreedy policy optimal in {matches}/{} non-terminal states.",
        r.comparison.len()
    );
    if let Some(note) = r.divergence_note() {
        let _ = writeln!(o, "\n**Note.** {note}");
    }
    let alt = &r.alternative;
    let _ = writeln!(
        o,
        "\n### The other update rule: {}, LearnRate {}\n",
        alt.rule, alt.learn_rate
    );
    let _ = writeln!(
        o,
        "MATLAB's toolbox code applies the critic's optimizer to the table; its documentation states the textbook rule `Q += LearnRate (y - Q)` for table critics (docs/tabular.md). The same training and seed with the other rule: final AverageReward {:.2}, greedy policy optimal in {}/{} non-terminal states, max |Q - Q*| = {:.4}{}; `sim`: {}, **cumulative reward {}**.\n",
        alt.final_average_reward(),
        alt.optimal_states(),
        alt.comparison.len(),
        alt.max_q_error(),
        if alt.diverged { " (diverged)" } else { "" },
        trajectory_line(&alt.sim),
        alt.sim.cumulative_reward
    );
    q_table(o, r, &alt.q_after);
}

impl HomeworkReport {
    fn option(&self, key: &str) -> f32 {
        self.agent_options
            .iter()
            .find(|(k, _)| k == key)
            .and_then(|(_, v)| v.parse().ok())
            .unwrap_or(f32::NAN)
    }

    /// Why the table diverged and what to try, when it did.
    pub fn divergence_note(&self) -> Option<String> {
        if !self.diverged {
            return None;
        }
        let sgdm = self
            .agent_options
            .iter()
            .any(|(k, v)| k == "CriticOptimizerOptions.Algorithm" && v == "sgdm");
        if !sgdm {
            return Some(
                "The table diverged (non-finite or |Q| > 1e6): lower the learn rate.".into(),
            );
        }
        let lr = self.option("CriticOptimizerOptions.LearnRate");
        let momentum = self.option("CriticOptimizerOptions.Momentum");
        Some(format!(
            "The table diverged (non-finite or |Q| > 1e6), so its greedy policy is arbitrary. sgdm applies Momentum ({momentum}) to the whole table: after a visit an entry keeps moving and travels 2 LearnRate / (1 - Momentum) = {:.1} times its TD error, so each update overshoots and bootstrapping with discount 1 amplifies it (docs/tabular.md). Try --momentum 0, --learn-rate 0.01 or --rule textbook.",
            2.0 * lr / (1.0 - momentum).max(1e-6)
        ))
    }
}

/// The files [`write_outputs`] writes into its folder.
pub const OUTPUT_FILES: [&str; 6] = [
    "learning-curve.png",
    "training.csv",
    "training-alternative.csv",
    "report.json",
    "report.txt",
    "report.md",
];

/// Writes into `dir` (created if missing): `learning-curve.png` (both rules' learning curves),
/// `training.csv` and `training-alternative.csv` (per-episode statistics), `report.json` (the
/// whole [`HomeworkReport`]), `report.txt` ([`render_text`]) and `report.md`
/// ([`render_markdown`]). Every file is written atomically. Returns the paths, in
/// [`OUTPUT_FILES`] order.
pub fn write_outputs(report: &HomeworkReport, dir: &Path) -> Result<Vec<PathBuf>, HomeworkError> {
    crate::io::step(std::fs::create_dir_all(dir), || {
        format!("cannot create {}", dir.display())
    })?;
    let [curve, csv, alt_csv, json, text, markdown] = OUTPUT_FILES.map(|f| dir.join(f));
    learning_curve(report).save(&curve)?;
    crate::io::write_atomic(&csv, episodes_csv(&report.episodes).as_bytes())?;
    crate::io::write_atomic(
        &alt_csv,
        episodes_csv(&report.alternative.episodes).as_bytes(),
    )?;
    crate::io::write_json_atomic(&json, report)?;
    crate::io::write_atomic(&text, render_text(report).as_bytes())?;
    crate::io::write_atomic(&markdown, render_markdown(report).as_bytes())?;
    Ok(vec![curve, csv, alt_csv, json, text, markdown])
}

/// Why the homework's Tasks 1-12 could not run or be written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum HomeworkError {
    /// The core refused the homework's MDP, agent or options.
    #[error("homework MDP: {0}")]
    Mdp(#[from] MdpError),
    /// A file could not be written.
    #[error(transparent)]
    File(#[from] FileError),
    /// The learning curve could not be drawn.
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
}

/// What a caller of [`run_homework_to_dir`] needs without parsing the files.
#[derive(Clone, Debug, Serialize)]
pub struct HomeworkSummary {
    /// The files written, in [`OUTPUT_FILES`] order.
    pub files: Vec<PathBuf>,
    /// The markdown section (`report.md`), to include in a larger report; its picture link is
    /// relative to the folder.
    pub markdown: PathBuf,
    /// The learning-curve picture.
    pub learning_curve: PathBuf,
    /// The update rule of the run (Task 10: sgdm).
    pub rule: String,
    /// Episodes trained (400 with Task 11's options: the stop value is unreachable).
    pub episodes: usize,
    /// `"StopTrainingCriteria"` or `"MaxEpisodes"`.
    pub stop_reason: String,
    /// AverageReward after the last episode.
    pub final_average_reward: f32,
    /// The best expected return under the uniform reset (DP; 9 for the homework).
    pub optimal_expected_return: f32,
    /// Task 12: the state `sim` started in.
    pub sim_start_state: String,
    /// Task 12: `sum(Data.Reward)`.
    pub sim_cumulative_reward: f32,
    /// `V*` of the sim's start state: what an optimal agent would have earned.
    pub sim_optimal_reward: f32,
    /// Non-terminal states whose learned greedy action is optimal.
    pub optimal_states: usize,
    /// Non-terminal states.
    pub non_terminal_states: usize,
    /// Largest `|Q - Q*|` over non-terminal states.
    pub max_q_error: f32,
    /// The table diverged (non-finite or |Q| > 1e6).
    pub diverged: bool,
    /// The other rule's name (textbook with alpha = LearnRate for Task 10's sgdm).
    pub alternative_rule: String,
    /// Its optimal states.
    pub alternative_optimal_states: usize,
    /// Its largest `|Q - Q*|`.
    pub alternative_max_q_error: f32,
    /// Its Task 12 cumulative reward.
    pub alternative_sim_cumulative_reward: f32,
    /// Its divergence flag.
    pub alternative_diverged: bool,
    /// Wall time of the main training loop, seconds.
    pub training_seconds: f64,
}

impl HomeworkSummary {
    fn new(r: &HomeworkReport, files: Vec<PathBuf>) -> Self {
        let alt = &r.alternative;
        let path = |name: &str| {
            files
                .iter()
                .find(|f| f.file_name().is_some_and(|n| n == name))
                .cloned()
                .unwrap_or_default()
        };
        Self {
            markdown: path("report.md"),
            learning_curve: path("learning-curve.png"),
            rule: r
                .agent_options
                .iter()
                .find(|(k, _)| k == "CriticOptimizerOptions.Algorithm")
                .map_or_else(String::new, |(_, v)| v.clone()),
            episodes: r.episodes.len(),
            stop_reason: r.stop_reason.clone(),
            final_average_reward: r.episodes.last().map_or(f32::NAN, |e| e.average_reward),
            optimal_expected_return: r.optimal_expected_return,
            sim_start_state: r.sim.start_state.clone(),
            sim_cumulative_reward: r.sim.cumulative_reward,
            sim_optimal_reward: r
                .comparison
                .iter()
                .find(|c| c.state == r.sim.start_state)
                .map_or(f32::NAN, |c| c.v_star),
            optimal_states: r.comparison.iter().filter(|c| c.policy_matches).count(),
            non_terminal_states: r.comparison.len(),
            max_q_error: r
                .comparison
                .iter()
                .map(|c| c.max_q_error)
                .fold(0.0, f32::max),
            diverged: r.diverged,
            alternative_rule: alt.rule.clone(),
            alternative_optimal_states: alt.optimal_states(),
            alternative_max_q_error: alt.max_q_error(),
            alternative_sim_cumulative_reward: alt.sim.cumulative_reward,
            alternative_diverged: alt.diverged,
            training_seconds: r.training_seconds,
            files,
        }
    }
}

/// Runs homework Tasks 1-12 ([`run_homework`]) and writes every output into `dir`
/// ([`write_outputs`]): the entry point for `rlfc homework`. With
/// `HomeworkOptions::default()` it runs exactly Tasks 10-11 (seed 0) and finishes in well under
/// a second in a release build.
///
/// ```no_run
/// use rlfc_host_sim::tabular::homework::{HomeworkOptions, run_homework_to_dir};
/// let summary = run_homework_to_dir(&HomeworkOptions::default(), "out/mdp".as_ref())?;
/// println!("Task 12 cumulative reward: {}", summary.sim_cumulative_reward);
/// // include summary.markdown in the report
/// # Ok::<(), rlfc_host_sim::tabular::homework::HomeworkError>(())
/// ```
pub fn run_homework_to_dir(
    options: &HomeworkOptions,
    dir: &Path,
) -> Result<HomeworkSummary, HomeworkError> {
    let report = run_homework(options)?;
    let files = write_outputs(&report, dir)?;
    Ok(HomeworkSummary::new(&report, files))
}

/// MATLAB's Episode Manager, one panel per update rule: episode reward (markers) and average
/// reward per episode, with the optimal expected return (DP) dashed.
pub fn learning_curve(report: &HomeworkReport) -> Figure {
    let optimal = report.optimal_expected_return;
    let panel = |title: String, episodes: &[EpisodeRecord]| {
        let points = |f: &dyn Fn(&EpisodeRecord) -> f32| {
            episodes
                .iter()
                .map(|e| (f64::from(e.episode), f64::from(f(e))))
                .collect::<Vec<_>>()
        };
        Panel {
            title,
            x_label: "Episode".into(),
            y_label: "Reward".into(),
            series: vec![
                Series {
                    markers: true,
                    ..Series::line("EpisodeReward", points(&|e| e.episode_reward))
                },
                Series::line("AverageReward", points(&|e| e.average_reward)),
            ],
            hlines: vec![(
                format!("optimal expected return (DP) {optimal:.2}"),
                f64::from(optimal),
            )],
            ..Panel::default()
        }
    };
    let main_rule = report
        .agent_options
        .iter()
        .find(|(k, _)| k == "CriticOptimizerOptions.Algorithm")
        .map_or("", |(_, v)| v.as_str());
    let agent = report
        .agent_options
        .iter()
        .find(|(k, _)| k == "Agent")
        .map_or("", |(_, v)| v.as_str());
    let lr = report.option("CriticOptimizerOptions.LearnRate");
    let alt = &report.alternative;
    Figure::stacked(vec![
        panel(
            format!("Task 11: {agent}, {main_rule}, LearnRate {lr}"),
            &report.episodes,
        ),
        panel(
            format!("Same run, {}, LearnRate {}", alt.rule, alt.learn_rate),
            &alt.episodes,
        ),
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_textbook_rule_answers_the_homework_like_dp() -> Result<(), MdpError> {
        let options = HomeworkOptions {
            agent: AgentOptions {
                rule: UpdateRule::Textbook,
                learn_rate: 0.5,
                ..AgentOptions::homework()
            },
            ..HomeworkOptions::default()
        };
        let report = run_homework(&options)?;
        assert!(report.comparison.iter().all(|c| c.policy_matches));
        assert!(report.comparison.iter().all(|c| c.max_q_error < 0.1));
        assert_eq!(
            report.episodes.len(),
            400,
            "AverageReward 13 is unreachable"
        );
        assert_eq!(report.optimal_expected_return, 9.0);
        let start = report
            .comparison
            .iter()
            .find(|c| c.state == report.sim.start_state);
        assert_eq!(start.map(|c| c.v_star), Some(report.sim.cumulative_reward));
        assert!(!report.diverged);
        let text = render_text(&report);
        for task in [
            "Task 1:",
            "Task 3:",
            "Task 4:",
            "Task 8:",
            "Tasks 9-10:",
            "Task 11:",
            "Task 12:",
        ] {
            assert!(text.contains(task), "{task} missing");
        }
        Ok(())
    }

    #[test]
    fn the_homework_defaults_diverge_and_the_documented_rule_is_reported_beside()
    -> Result<(), MdpError> {
        let report = run_homework(&HomeworkOptions::default())?;
        assert!(report.diverged);
        assert!(render_text(&report).contains("NOTE: The table diverged"));
        // Textbook at alpha = LearnRate = 0.1, same exploration: the optimal policy, and the
        // greedy values within 0.1 of V* (non-greedy entries need more visits than 400 episodes
        // give at epsilon 0.1).
        let alt = &report.alternative;
        assert_eq!(alt.rule, rule_name(UpdateRule::Textbook));
        assert!(!alt.diverged);
        assert_eq!(alt.optimal_states(), 6);
        for c in &alt.comparison {
            assert!(
                (c.learned_value - c.v_star).abs() < 0.1,
                "{}: {}",
                c.state,
                c.learned_value
            );
        }
        let start = alt
            .comparison
            .iter()
            .find(|c| c.state == alt.sim.start_state);
        assert_eq!(start.map(|c| c.v_star), Some(alt.sim.cumulative_reward));
        Ok(())
    }

    #[test]
    fn run_homework_to_dir_writes_every_output_and_summarises_them() -> anyhow::Result<()> {
        let dir = tempfile::tempdir()?;
        let summary = run_homework_to_dir(&HomeworkOptions::default(), dir.path())?;
        assert_eq!(summary.files.len(), OUTPUT_FILES.len());
        for f in &summary.files {
            assert!(std::fs::metadata(f)?.len() > 0, "{}", f.display());
        }
        let markdown = std::fs::read_to_string(&summary.markdown)?;
        assert!(markdown.starts_with("## Finite MDP"));
        assert!(markdown.contains("](learning-curve.png)"));
        for task in ["Task 1:", "Task 4:", "Task 8:", "Task 11:", "Task 12:"] {
            assert!(markdown.contains(task), "{task} missing");
        }
        let png = std::fs::read(&summary.learning_curve)?;
        assert_eq!(png.get(1..4), Some(&b"PNG"[..]));
        assert_eq!(summary.episodes, 400);
        assert_eq!(summary.stop_reason, "MaxEpisodes");
        assert_eq!(summary.rule, "sgdm");
        assert!(summary.diverged && !summary.alternative_diverged);
        assert_eq!(summary.non_terminal_states, 6);
        assert_eq!(summary.alternative_optimal_states, 6);
        assert_eq!(summary.optimal_expected_return, 9.0);
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.path().join("report.json"))?)?;
        assert_eq!(report["episodes"].as_array().map(Vec::len), Some(400));
        let csv = std::fs::read_to_string(dir.path().join("training-alternative.csv"))?;
        assert_eq!(csv.lines().count(), 401);
        Ok(())
    }

    #[test]
    fn same_seed_same_report() -> Result<(), MdpError> {
        let a = serde_json::to_string(&run_homework(&HomeworkOptions::default())?.episodes);
        let b = serde_json::to_string(&run_homework(&HomeworkOptions::default())?.episodes);
        assert_eq!(a.ok(), b.ok());
        Ok(())
    }
}
