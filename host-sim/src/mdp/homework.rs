//! Homework Tasks 1-12 end to end: [`run_homework`] returns every answer as a structured
//! [`HomeworkReport`] (for `rlfc mdp homework` and, later, `rlfc homework`), [`render_text`]
//! prints it with Task labels, [`write_outputs`] writes the learning curve (PNG), CSV and JSON.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use rlfc_core::tabular::{
    AgentOptions, DpOptions, HOMEWORK_AGENT_BYTES, HOMEWORK_TABLE_BYTES, HomeworkMdp, MdpError,
    QTable, StopReason, TrainingOptions, homework, homework_mdp,
};
use serde::Serialize;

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
}

/// Runs Tasks 1-12 with `options` and checks the result against dynamic programming.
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
    let dp = solve(&mdp, DpMethod::Value, &DpOptions::new(options.agent.discount))?;
    let mut diverged = false;
    run.q.for_each(|s, _, v| {
        if mdp.is_start_state(s) && !(v.is_finite() && v.abs() < 1e6) {
            diverged = true;
        }
    });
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
            ("EpsilonGreedyExploration.Epsilon".into(), a.epsilon.to_string()),
            ("EpsilonGreedyExploration.EpsilonDecay".into(), a.epsilon_decay.to_string()),
            ("EpsilonGreedyExploration.EpsilonMin".into(), a.epsilon_min.to_string()),
            ("CriticOptimizerOptions.Algorithm".into(), rule_name(a.rule).into()),
            ("CriticOptimizerOptions.LearnRate".into(), a.learn_rate.to_string()),
            ("CriticOptimizerOptions.Momentum".into(), a.momentum.to_string()),
            ("CriticOptimizerOptions.L2RegularizationFactor".into(), a.l2.to_string()),
            ("CriticOptimizerOptions.GradientThreshold".into(), "Inf (no clipping)".into()),
            ("rlTable initial value".into(), a.initial_q.to_string()),
            ("Q-table number type".into(), format!("{:?}", options.table).to_lowercase()),
        ],
        training_options: vec![
            ("MaxEpisodes".into(), options.training.max_episodes.to_string()),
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
        stop_reason: match run.stop_reason {
            StopReason::Criterion => "StopTrainingCriteria".into(),
            StopReason::MaxEpisodes => "MaxEpisodes".into(),
        },
        final_epsilon: run.final_epsilon,
        training_seconds: run.seconds,
        optimal_expected_return: optimal_expected_return(&mdp, &dp, None),
        comparison: compare(&mdp, &run.q, &dp),
        q_star: rows(&dp.q),
        q_after: rows(&run.q),
        episodes: run.episodes.clone(),
        states,
        sim,
        diverged,
        device_table_bytes: HOMEWORK_TABLE_BYTES,
        device_agent_bytes: HOMEWORK_AGENT_BYTES,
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
            let _ = write!(out, " {v:>9.4}");
        }
        out.push('\n');
    }
}

fn matlab_pages(out: &mut String, name: &str, pages: &Pages, states: &[String], actions: &[String]) {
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
    let _ = writeln!(o, "\n== Task 3: states, actions, and T, R right after createMDP");
    let _ = writeln!(o, "MDP.States  = [{}]", r.states.join(" "));
    let _ = writeln!(o, "MDP.Actions = [{}]", r.actions.join(" "));
    let zero_t = r.t_created.iter().flatten().flatten().all(|&v| v == 0.0);
    let zero_r = r.r_created.iter().flatten().flatten().all(|&v| v == 0.0);
    let _ = writeln!(
        o,
        "MDP.T and MDP.R are 8x8x2 arrays; observation: every entry is 0 (T all zero: {zero_t}, R all zero: {zero_r}). createMDP only sizes the model; transitions and rewards must be filled in."
    );
    matlab_pages(&mut o, "T", &r.t_created, &r.states, &r.actions);
    let _ = writeln!(o, "\n== Task 4: terminal states");
    let _ = writeln!(o, "MDP.TerminalStates = [{}]", r.terminal_states.join(" "));
    let _ = writeln!(o, "NonTerminalStates  = [{}]", r.non_terminal_states.join(" "));
    let _ = writeln!(o, "\n== Tasks 5-6: rewards R(:,:,:) = RewardNT, R(:,[s1 s8],:) = RewardT; deterministic moves");
    matlab_pages(&mut o, "R", &r.r, &r.states, &r.actions);
    matlab_pages(&mut o, "T", &r.t, &r.states, &r.actions);
    let _ = writeln!(o, "\n== Task 7: env = rlMDPEnv(MDP): {} observations, {} actions, ResetFcn = [] (uniform over non-terminal states)", r.states.len(), r.actions.len());
    let _ = writeln!(o, "\n== Task 8: qTable = rlTable(stateInfo, actionInfo), before training");
    table(&mut o, &r.actions, &r.states, &r.q_before);
    let _ = writeln!(o, "\n== Tasks 9-10: critic (rlQValueFunction) and agent options");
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
    for s in &r.sim.trajectory {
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
        if r.sim.done { "" } else { " (stopped at MaxSteps, no terminal state)" }
    );
    let _ = writeln!(o, "\n== Q-table after training (QTable{{1}})");
    table(&mut o, &r.actions, &r.states, &r.q_after);
    let _ = writeln!(o, "\n== Check against dynamic programming (value iteration, same discount)");
    let _ = writeln!(o, "  {:<6} {:>8} {:<12} {:>10} {:<8} {:>12} {}", "state", "V*", "optimal", "max Q", "greedy", "max|Q-Q*|", "policy");
    for c in &r.comparison {
        let _ = writeln!(
            o,
            "  {:<6} {:>8.4} {:<12} {:>10.4} {:<8} {:>12.4} {}",
            c.state,
            c.v_star,
            c.optimal_actions.join(","),
            c.learned_value,
            c.learned_action,
            c.max_q_error,
            if c.policy_matches { "optimal" } else { "NOT optimal" }
        );
    }
    let matches = r.comparison.iter().filter(|c| c.policy_matches).count();
    let _ = writeln!(o, "  greedy policy optimal in {matches}/{} non-terminal states", r.comparison.len());
    if r.diverged {
        let _ = writeln!(
            o,
            "  NOTE: the table diverged. sgdm applies Momentum (0.9 by default) to the whole table: after a visit an entry keeps moving and travels 2 LearnRate / (1 - Momentum) = {:.1} times its TD error, so each update overshoots and bootstrapping amplifies it (docs/tabular.md). Try --momentum 0, --learn-rate 0.01 or --rule textbook.",
            2.0 * r.agent_options_learn_rate() / (1.0 - r.agent_options_momentum()).max(1e-6)
        );
    }
    o
}

impl HomeworkReport {
    fn option(&self, key: &str) -> f32 {
        self.agent_options
            .iter()
            .find(|(k, _)| k == key)
            .and_then(|(_, v)| v.parse().ok())
            .unwrap_or(f32::NAN)
    }

    fn agent_options_learn_rate(&self) -> f32 {
        self.option("CriticOptimizerOptions.LearnRate")
    }

    fn agent_options_momentum(&self) -> f32 {
        self.option("CriticOptimizerOptions.Momentum")
    }
}

/// Writes `learning-curve.png`, `training.csv`, `report.json` and `report.txt` into `dir`.
pub fn write_outputs(report: &HomeworkReport, dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir)
        .map_err(|e| anyhow::anyhow!("cannot create {}: {e}", dir.display()))?;
    let curve = dir.join("learning-curve.png");
    learning_curve(&report.episodes, report.optimal_expected_return).save(&curve)?;
    let csv = dir.join("training.csv");
    crate::io::write_atomic(&csv, episodes_csv(&report.episodes).as_bytes())?;
    let json = dir.join("report.json");
    crate::io::write_json_atomic(&json, report)?;
    let text = dir.join("report.txt");
    crate::io::write_atomic(&text, render_text(report).as_bytes())?;
    Ok(vec![curve, csv, json, text])
}

/// MATLAB's Episode Manager: episode reward and average reward per episode, with the optimal
/// expected return dashed.
pub fn learning_curve(episodes: &[EpisodeRecord], optimal: f32) -> Figure {
    let points = |f: &dyn Fn(&EpisodeRecord) -> f32| {
        episodes
            .iter()
            .map(|e| (f64::from(e.episode), f64::from(f(e))))
            .collect::<Vec<_>>()
    };
    Figure::single(Panel {
        title: "Q-learning on the homework MDP (Task 11)".into(),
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
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rlfc_core::tabular::UpdateRule;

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
        assert_eq!(report.episodes.len(), 400, "AverageReward 13 is unreachable");
        assert_eq!(report.optimal_expected_return, 9.0);
        let start = report.comparison.iter().find(|c| c.state == report.sim.start_state);
        assert_eq!(start.map(|c| c.v_star), Some(report.sim.cumulative_reward));
        assert!(!report.diverged);
        let text = render_text(&report);
        for task in ["Task 1:", "Task 3:", "Task 4:", "Task 8:", "Tasks 9-10:", "Task 11:", "Task 12:"] {
            assert!(text.contains(task), "{task} missing");
        }
        Ok(())
    }

    #[test]
    fn the_homework_defaults_are_reported_as_diverged() -> Result<(), MdpError> {
        let report = run_homework(&HomeworkOptions::default())?;
        assert!(report.diverged);
        assert!(render_text(&report).contains("NOTE: the table diverged"));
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
