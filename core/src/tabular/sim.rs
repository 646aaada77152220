//! `sim(env, agent)`: one greedy rollout (no exploration) from a reset, as MATLAB's `sim` with
//! `rlSimulationOptions(MaxSteps=...)`. Each step goes to a callback; the summary carries the
//! cumulative reward (`sum(Data.Reward)`).

use rand_core::Rng;

use super::env::FiniteEnv;
use super::error::MdpError;
use super::qtable::{QTable, QValue};

/// `rlSimulationOptions.MaxSteps` default.
pub const DEFAULT_SIM_MAX_STEPS: u32 = 500;

/// One simulated step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimStep {
    /// Step number, from 1.
    pub step: u32,
    /// s.
    pub state: usize,
    /// The greedy action taken in s.
    pub action: usize,
    /// The reward received.
    pub reward: f32,
    /// s'.
    pub next: usize,
    /// s' is terminal.
    pub done: bool,
}

/// What [`sim`] returns.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimSummary {
    /// The state after the reset.
    pub start_state: usize,
    /// Steps taken.
    pub steps: u32,
    /// Sum of the rewards.
    pub cumulative_reward: f32,
    /// The rollout reached a terminal state (otherwise it stopped at `max_steps`).
    pub done: bool,
    /// The last state.
    pub final_state: usize,
}

/// Resets `env` and follows the greedy policy of `q` for at most `max_steps` steps.
pub fn sim<E, R, V, const MAX_STATES: usize, const MAX_ACTIONS: usize>(
    q: &QTable<MAX_STATES, MAX_ACTIONS, V>,
    env: &mut E,
    max_steps: u32,
    rng: &mut R,
    mut on_step: impl FnMut(&SimStep),
) -> Result<SimSummary, MdpError>
where
    E: FiniteEnv,
    R: Rng,
    V: QValue,
{
    let start_state = env.reset(rng)?;
    let mut summary = SimSummary {
        start_state,
        steps: 0,
        cumulative_reward: 0.0,
        done: false,
        final_state: start_state,
    };
    let mut state = start_state;
    while summary.steps < max_steps && !summary.done {
        let action = q.greedy(state)?;
        let t = env.step(action, rng)?;
        summary.steps += 1;
        summary.cumulative_reward += t.reward;
        summary.done = t.done;
        summary.final_state = t.next;
        on_step(&SimStep {
            step: summary.steps,
            state,
            action,
            reward: t.reward,
            next: t.next,
            done: t.done,
        });
        state = t.next;
    }
    Ok(summary)
}
