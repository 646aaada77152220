//! The learners on the homework MDP against dynamic programming (issue #2, "Done when").
//!
//! Q-learning and SARSA with the textbook rule must learn the optimal greedy policy from every
//! non-terminal start, with values within 0.1 of DP, for at least 9 of 10 seeds.

use rand_core::SeedableRng;
use rand_pcg::Pcg32;
use rlfc_core::fixed::I16F16;
use rlfc_core::tabular::{
    AgentOptions, DpOptions, DpSolution, EpisodeStats, HomeworkMdp, MdpEnv, MdpError, Method,
    QTable, QValue, ResetMode, StopCriterion, TabularAgent, TrainingOptions, UpdateRule,
    homework_mdp, sim, train, value_iteration,
};

const S: usize = 8;
const A: usize = 2;
const TOLERANCE: f32 = 0.1;

/// Trains on the homework MDP (uniform random starts, MATLAB's default reset).
fn trained<V: QValue>(
    mdp: &HomeworkMdp,
    agent: AgentOptions,
    training: TrainingOptions,
    seed: u64,
) -> Result<(TabularAgent<S, A, V>, Vec<EpisodeStats>), MdpError> {
    let mut env = MdpEnv::new(mdp)?;
    let mut learner = TabularAgent::new(S, A, agent)?;
    let mut rng = Pcg32::seed_from_u64(seed);
    let mut stats = Vec::new();
    train(&mut learner, &mut env, &training, &mut rng, |e| {
        stats.push(*e)
    })?;
    Ok((learner, stats))
}

/// From every non-terminal start the greedy rollout takes only optimal actions and earns V*.
fn greedy_is_optimal_from_every_start<V: QValue>(
    mdp: &HomeworkMdp,
    q: &QTable<S, A, V>,
    dp: &DpSolution<S, A>,
) -> Result<bool, MdpError> {
    let mut all = true;
    for start in (0..S).filter(|&s| mdp.is_start_state(s)) {
        let mut env = MdpEnv::new(mdp)?.with_reset(ResetMode::Fixed(start))?;
        let mut optimal = true;
        let summary = sim(q, &mut env, 50, &mut Pcg32::seed_from_u64(0), |step| {
            optimal &= dp.is_optimal_action(step.state, step.action, 1e-6);
        })?;
        all &= optimal && summary.done && summary.cumulative_reward == dp.v[start];
    }
    Ok(all)
}

/// Largest |Q(s,a) - Q*(s,a)| over non-terminal states and all actions.
fn worst_q_error<V: QValue>(mdp: &HomeworkMdp, q: &QTable<S, A, V>, dp: &DpSolution<S, A>) -> f32 {
    let mut worst = 0.0f32;
    q.for_each(|s, a, v| {
        if mdp.is_start_state(s) {
            let target = dp.q.get(s, a).unwrap_or(f32::NAN);
            worst = worst.max((v.to_f32() - target).abs());
        }
    });
    worst
}

/// Largest |max_a Q(s,a) - V*(s)| over non-terminal states.
fn worst_v_error<V: QValue>(mdp: &HomeworkMdp, q: &QTable<S, A, V>, dp: &DpSolution<S, A>) -> f32 {
    (0..S)
        .filter(|&s| mdp.is_start_state(s))
        .map(|s| (q.max(s).map_or(f32::NAN, |v| v.to_f32()) - dp.v[s]).abs())
        .fold(0.0, f32::max)
}

fn textbook_q_learning() -> (AgentOptions, TrainingOptions) {
    // The homework's exploration (epsilon 0.9, decay 1e-3, min 0.1, discount 1) with the
    // textbook rule at alpha 0.5, all 400 episodes (the stop value 13 is unreachable anyway).
    let agent = AgentOptions {
        rule: UpdateRule::Textbook,
        learn_rate: 0.5,
        ..AgentOptions::homework()
    };
    let training = TrainingOptions {
        stop: StopCriterion::None,
        ..TrainingOptions::homework()
    };
    (agent, training)
}

#[test]
fn q_learning_learns_q_star_and_the_optimal_policy() -> Result<(), MdpError> {
    let mdp = homework_mdp()?;
    let dp = value_iteration(&mdp, &DpOptions::new(1.0))?;
    let (agent, training) = textbook_q_learning();
    let mut good = 0;
    let mut errors = Vec::new();
    for seed in 0..10 {
        let (learner, _) = trained::<f32>(&mdp, agent, training, seed)?;
        let error = worst_q_error(&mdp, learner.q(), &dp);
        errors.push(error);
        if error <= TOLERANCE && greedy_is_optimal_from_every_start(&mdp, learner.q(), &dp)? {
            good += 1;
        }
    }
    assert!(
        good >= 9,
        "{good}/10 seeds; worst |Q - Q*| per seed: {errors:?}"
    );
    Ok(())
}

#[test]
fn sarsa_learns_v_star_and_the_optimal_policy() -> Result<(), MdpError> {
    // SARSA learns the values of the policy it follows, so exploration must fade to zero
    // (epsilon 1 -> decay 5e-5 per step, no floor) over a long run for its greedy values to
    // reach V*. Its non-greedy entries are visited ever more rarely as epsilon fades and stay
    // 0.1-0.2 low (docs/tabular.md), so the check is on V = max_a Q and on the policy.
    let mdp = homework_mdp()?;
    let dp = value_iteration(&mdp, &DpOptions::new(1.0))?;
    let agent = AgentOptions {
        method: Method::Sarsa,
        rule: UpdateRule::Textbook,
        learn_rate: 0.05,
        epsilon: 1.0,
        epsilon_decay: 5e-5,
        epsilon_min: 0.0,
        ..AgentOptions::homework()
    };
    let training = TrainingOptions {
        max_episodes: 40_000,
        stop: StopCriterion::None,
        ..TrainingOptions::homework()
    };
    let mut good = 0;
    let mut errors = Vec::new();
    for seed in 0..10 {
        let (learner, _) = trained::<f32>(&mdp, agent, training, seed)?;
        let error = worst_v_error(&mdp, learner.q(), &dp);
        errors.push(error);
        if error <= TOLERANCE && greedy_is_optimal_from_every_start(&mdp, learner.q(), &dp)? {
            good += 1;
        }
    }
    assert!(
        good >= 9,
        "{good}/10 seeds; worst |V - V*| per seed: {errors:?}"
    );
    Ok(())
}

#[test]
fn training_is_bit_for_bit_deterministic_per_seed() -> Result<(), MdpError> {
    let mdp = homework_mdp()?;
    let (agent, training) = textbook_q_learning();
    let (a, stats_a) = trained::<f32>(&mdp, agent, training, 42)?;
    let (b, stats_b) = trained::<f32>(&mdp, agent, training, 42)?;
    let (_, stats_c) = trained::<f32>(&mdp, agent, training, 43)?;
    assert_eq!(a.q(), b.q());
    assert_eq!(stats_a, stats_b);
    let bits = |q: &QTable<S, A, f32>| {
        let mut v = Vec::new();
        q.for_each(|_, _, x| v.push(x.to_bits()));
        v
    };
    assert_eq!(bits(a.q()), bits(b.q()));
    assert_ne!(stats_a, stats_c, "a different seed gives a different run");
    Ok(())
}

#[test]
fn fixed_point_table_gives_the_same_greedy_policy_as_f32() -> Result<(), MdpError> {
    let mdp = homework_mdp()?;
    let dp = value_iteration(&mdp, &DpOptions::new(1.0))?;
    let (agent, training) = textbook_q_learning();
    for seed in 0..5 {
        // Trained in Q16.16 end to end, and an f32 table quantized after training.
        let (float, _) = trained::<f32>(&mdp, agent, training, seed)?;
        let (fixed, _) = trained::<I16F16>(&mdp, agent, training, seed)?;
        let quantized: QTable<S, A, I16F16> = float.q().convert();
        for s in (0..S).filter(|&s| mdp.is_start_state(s)) {
            assert_eq!(
                fixed.q().greedy(s)?,
                float.q().greedy(s)?,
                "seed {seed}, state {s}"
            );
            assert_eq!(
                quantized.greedy(s)?,
                float.q().greedy(s)?,
                "seed {seed}, state {s}"
            );
        }
        assert!(worst_q_error(&mdp, fixed.q(), &dp) <= TOLERANCE);
        assert!(greedy_is_optimal_from_every_start(&mdp, fixed.q(), &dp)?);
    }
    Ok(())
}

#[test]
fn training_statistics_follow_rl_training_options() -> Result<(), MdpError> {
    let mdp = homework_mdp()?;
    let (agent, _) = textbook_q_learning();
    let training = TrainingOptions {
        max_episodes: 200,
        max_steps_per_episode: 2,
        averaging_window: 7,
        stop: StopCriterion::None,
    };
    let (_, stats) = trained::<f32>(&mdp, agent, training, 5)?;
    assert_eq!(stats.len(), 200);
    let mut total = 0u64;
    for (i, e) in stats.iter().enumerate() {
        assert_eq!(e.episode as usize, i + 1);
        assert!(e.episode_steps <= 2);
        assert_eq!(e.terminated, e.episode_steps < 2 || e.episode_reward > 0.0);
        total += u64::from(e.episode_steps);
        assert_eq!(e.total_agent_steps, total);
        let window = &stats[i.saturating_sub(6)..=i];
        let mean = window
            .iter()
            .map(|w| f64::from(w.episode_reward))
            .sum::<f64>()
            / window.len() as f64;
        assert!((f64::from(e.average_reward) - mean).abs() < 1e-5);
        let mean_steps = window
            .iter()
            .map(|w| f64::from(w.episode_steps))
            .sum::<f64>()
            / window.len() as f64;
        assert!((f64::from(e.average_steps) - mean_steps).abs() < 1e-5);
    }
    Ok(())
}

#[test]
fn each_stop_criterion_stops_after_the_first_episode_that_meets_it() -> Result<(), MdpError> {
    let mdp = homework_mdp()?;
    let (agent, _) = textbook_q_learning();
    let base = TrainingOptions {
        max_episodes: 500,
        ..TrainingOptions::homework()
    };
    let run = |stop| trained::<f32>(&mdp, agent, TrainingOptions { stop, ..base }, 9);
    let (_, s) = run(StopCriterion::EpisodeCount(17))?;
    assert_eq!(s.len(), 17);
    let (_, s) = run(StopCriterion::GlobalStepCount(100))?;
    let last = s.last().map_or(0, |e| e.total_agent_steps);
    assert!(
        last >= 100
            && s.iter()
                .rev()
                .nth(1)
                .is_none_or(|e| e.total_agent_steps < 100)
    );
    let (_, s) = run(StopCriterion::EpisodeReward(10.0))?;
    assert_eq!(s.iter().filter(|e| e.episode_reward >= 10.0).count(), 1);
    let (_, s) = run(StopCriterion::AverageReward(8.5))?;
    assert!(s.last().is_some_and(|e| e.average_reward >= 8.5) && s.len() < 500);
    let (_, s) = run(StopCriterion::AverageSteps(1.0))?;
    assert_eq!(s.len(), 1, "every episode takes at least one step");
    // The homework's AverageReward 13 is above the best possible return (10): it runs to the end.
    let (_, s) = run(StopCriterion::AverageReward(13.0))?;
    assert_eq!(s.len(), 500);
    Ok(())
}

#[test]
fn episode_q0_is_max_q_of_the_start_state_before_the_episode() -> Result<(), MdpError> {
    let mdp = homework_mdp()?;
    let agent = AgentOptions {
        initial_q: 5.0,
        ..textbook_q_learning().0
    };
    let training = TrainingOptions {
        max_episodes: 1,
        ..TrainingOptions::homework()
    };
    let (_, stats) = trained::<f32>(&mdp, agent, training, 1)?;
    assert_eq!(stats.first().map(|e| e.episode_q0), Some(5.0));
    Ok(())
}
