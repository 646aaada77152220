//! The homework's MDP (Tasks 1-7), built exactly as the reference code does: 8 states `s1..s8`,
//! actions `left`/`right`, `s1` and `s8` terminal, `R(:,:,:) = -1` then `R(:,[s1 s8],:) = 10`,
//! deterministic moves one cell left or right (`T(1,1,left)`, `T(8,8,right)` stay).

use super::agent::TabularAgent;
use super::error::MdpError;
use super::mdp::{ArrayMdp, model_len};
use super::qtable::QTable;

/// Number of states (Task 1: `States = 8`).
pub const HOMEWORK_STATES: usize = 8;
/// Number of actions (Task 1: `Actions = ["left", "right"]`).
pub const HOMEWORK_ACTIONS: usize = 2;
/// Task 1: `RewardNT`, the reward for entering a non-terminal state.
pub const REWARD_NON_TERMINAL: f32 = -1.0;
/// Task 1: `RewardT`, the reward for entering a terminal state.
pub const REWARD_TERMINAL: f32 = 10.0;
/// Task 1: `Transition_Probability`, 1 for every move.
pub const TRANSITION_PROBABILITY: f32 = 1.0;

/// The homework MDP type: exactly its size, in fixed arrays (what a device would hold).
pub type HomeworkMdp =
    ArrayMdp<HOMEWORK_STATES, HOMEWORK_ACTIONS, { model_len(HOMEWORK_STATES, HOMEWORK_ACTIONS) }>;

/// The homework agent as a device holds it: an 8 x 2 f32 table, its sgdm velocity, options,
/// epsilon and the pending `(state, action)`.
pub type HomeworkAgent = TabularAgent<HOMEWORK_STATES, HOMEWORK_ACTIONS, f32>;

/// Bytes of the homework Q-table on the target compiled for (64 of values + two counts).
pub const HOMEWORK_TABLE_BYTES: usize = core::mem::size_of::<QTable<8, 2, f32>>();
/// Bytes of the whole homework agent on the target compiled for (two tables + learner state).
pub const HOMEWORK_AGENT_BYTES: usize = core::mem::size_of::<HomeworkAgent>();

/// [`HOMEWORK_TABLE_BYTES`] on a 32-bit target such as the Cortex-M4F (the host may differ:
/// the counts are `usize`); checked at compile time by the thumb build (scripts/cross-check.sh).
pub const HOMEWORK_TABLE_BYTES_32BIT: usize = 72;
/// [`HOMEWORK_AGENT_BYTES`] on a 32-bit target, checked the same way.
pub const HOMEWORK_AGENT_BYTES_32BIT: usize = 216;

#[cfg(target_pointer_width = "32")]
const _: () = assert!(
    HOMEWORK_TABLE_BYTES == HOMEWORK_TABLE_BYTES_32BIT
        && HOMEWORK_AGENT_BYTES == HOMEWORK_AGENT_BYTES_32BIT
);

/// Tasks 2-6: `createMDP(8, ["left","right"])`, terminal states, rewards, transitions.
pub fn homework_mdp() -> Result<HomeworkMdp, MdpError> {
    const LEN: usize = model_len(HOMEWORK_STATES, HOMEWORK_ACTIONS);
    let mut mdp = HomeworkMdp::new(HOMEWORK_STATES, HOMEWORK_ACTIONS, [0.0; LEN], [0.0; LEN])?;
    mdp.set_action_names(&["left", "right"])?;
    let (left, right) = (0, 1);
    let last = HOMEWORK_STATES - 1;
    for terminal in [0, last] {
        mdp.set_terminal(terminal, true)?;
    }
    mdp.fill_r(REWARD_NON_TERMINAL);
    for terminal in [0, last] {
        mdp.set_r_into(terminal, REWARD_TERMINAL)?;
    }
    for s in 0..HOMEWORK_STATES {
        mdp.set_t(s, s.saturating_sub(1), left, TRANSITION_PROBABILITY)?;
        mdp.set_t(s, (s + 1).min(last), right, TRANSITION_PROBABILITY)?;
    }
    mdp.validate()?;
    Ok(mdp)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn homework_mdp_matches_the_reference_code() -> Result<(), MdpError> {
        let mdp = homework_mdp()?;
        assert_eq!(mdp.state_name(7), "s8");
        assert!(mdp.is_terminal(0) && mdp.is_terminal(7));
        // MDP.T(1,1,1) = 1; MDP.T(1,2,2) = 1; ... MDP.T(8,7,1) = 1; MDP.T(8,8,2) = 1.
        assert_eq!(mdp.t(0, 0, 0)?, 1.0);
        assert_eq!(mdp.t(0, 1, 1)?, 1.0);
        assert_eq!(mdp.t(4, 3, 0)?, 1.0);
        assert_eq!(mdp.t(4, 5, 1)?, 1.0);
        assert_eq!(mdp.t(7, 6, 0)?, 1.0);
        assert_eq!(mdp.t(7, 7, 1)?, 1.0);
        assert_eq!(mdp.r(3, 4, 0)?, -1.0, "R = -1 even where T = 0");
        assert_eq!(mdp.r(6, 7, 1)?, 10.0);
        assert_eq!(mdp.r(2, 0, 1)?, 10.0);
        Ok(())
    }
}
