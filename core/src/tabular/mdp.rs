//! A finite MDP as MATLAB's `createMDP` builds it: named states and actions, the dense arrays
//! `T(s,s',a) = P(s'|s,a)` and `R(s,s',a)` (zero by default), terminal states.
//!
//! # Memory
//! Names and per-state flags live inline, sized by the capacities `MAX_STATES` and
//! `MAX_ACTIONS`. `T` and `R` are the only parts that grow as `n_states^2 * n_actions`, so they
//! live in a storage type `M: AsRef<[f32]> + AsMut<[f32]>` chosen by the caller:
//! - on the device a fixed array, `[f32; model_len(S, A)]` (see [`ArrayMdp`]), no allocator;
//! - on the host a `Vec<f32>` of exactly `n_states^2 * n_actions` values, so a 1024-state spec
//!   never puts megabytes on a thread's stack.
//!
//! Both run the same code below. Layout of `T` and `R` (row-major, one row per `(s, a)`):
//! `index(s, s', a) = (a * n_states + s) * n_states + s'`, so the row `T(s,:,a)` is contiguous.

use heapless::{String, Vec};

use super::error::{Item, MdpError};

/// Longest state or action name, in bytes (grid cells `"[12,34]"` need 7).
pub const NAME_CAPACITY: usize = 24;

/// A state or action name.
pub type Name = String<NAME_CAPACITY>;

/// How far a non-terminal row `T(s,:,a)` may sum from 1. MATLAB's `ProbabilityTolerance` is
/// `8.8818e-16`, four ulps of 1.0 in f64; rlfc stores probabilities in f32 and sums a row in
/// f64, so the same four ulps in f32 apply (rounding each entry of a row that sums to exactly 1
/// moves the sum by at most half an ulp).
pub const PROBABILITY_TOLERANCE: f64 = 4.0 * f32::EPSILON as f64;

/// Length of the dense `T` (or `R`) storage for `n_states` states and `n_actions` actions.
pub const fn model_len(n_states: usize, n_actions: usize) -> usize {
    n_states * n_states * n_actions
}

/// An MDP whose `T` and `R` live in fixed arrays: `ArrayMdp<8, 2, 128>` is the homework MDP
/// (`LEN = model_len(MAX_STATES, MAX_ACTIONS)`).
pub type ArrayMdp<const MAX_STATES: usize, const MAX_ACTIONS: usize, const LEN: usize> =
    Mdp<MAX_STATES, MAX_ACTIONS, [f32; LEN]>;

/// A finite MDP with at most `MAX_STATES` states and `MAX_ACTIONS` actions (see the module doc
/// for the storage `M`). Indices are 0-based: state 0 is MATLAB's `"s1"`.
#[derive(Clone, Debug)]
pub struct Mdp<const MAX_STATES: usize, const MAX_ACTIONS: usize, M> {
    n_states: usize,
    n_actions: usize,
    state_names: Vec<Name, MAX_STATES>,
    action_names: Vec<Name, MAX_ACTIONS>,
    terminal: [bool; MAX_STATES],
    obstacle: [bool; MAX_STATES],
    t: M,
    r: M,
}

impl<const MAX_STATES: usize, const MAX_ACTIONS: usize, M> Mdp<MAX_STATES, MAX_ACTIONS, M>
where
    M: AsRef<[f32]> + AsMut<[f32]>,
{
    /// `createMDP(n_states, n_actions)`: states named `"s1".."sN"`, actions `"a1".."aN"`, `T` and
    /// `R` zero, no terminal state. `t` and `r` must hold at least
    /// [`model_len`]`(n_states, n_actions)` values (they are zeroed).
    pub fn new(n_states: usize, n_actions: usize, mut t: M, mut r: M) -> Result<Self, MdpError> {
        check_count(Item::State, n_states, MAX_STATES)?;
        check_count(Item::Action, n_actions, MAX_ACTIONS)?;
        let len = model_len(n_states, n_actions);
        for store in [t.as_mut(), r.as_mut()] {
            let Some(used) = store.get_mut(..len) else {
                return Err(MdpError::OverCapacity {
                    what: Item::Model,
                    requested: len,
                    capacity: store.len(),
                });
            };
            used.fill(0.0);
        }
        Ok(Self {
            n_states,
            n_actions,
            state_names: numbered_names(b's', n_states)?,
            action_names: numbered_names(b'a', n_actions)?,
            terminal: [false; MAX_STATES],
            obstacle: [false; MAX_STATES],
            t,
            r,
        })
    }

    /// Number of states.
    pub fn n_states(&self) -> usize {
        self.n_states
    }

    /// Number of actions.
    pub fn n_actions(&self) -> usize {
        self.n_actions
    }

    /// Names the states (MATLAB `createMDP(["a","b"], ...)`): one unique, non-empty name each.
    pub fn set_state_names(&mut self, names: &[&str]) -> Result<(), MdpError> {
        self.state_names = checked_names(Item::State, names, self.n_states)?;
        Ok(())
    }

    /// Names the actions: one unique, non-empty name each.
    pub fn set_action_names(&mut self, names: &[&str]) -> Result<(), MdpError> {
        self.action_names = checked_names(Item::Action, names, self.n_actions)?;
        Ok(())
    }

    /// Renames one state; the name must be non-empty, fit, and differ from the others.
    pub fn set_state_name(&mut self, s: usize, name: &str) -> Result<(), MdpError> {
        let mut new = Name::new();
        if name.is_empty() || new.push_str(name).is_err() {
            return Err(MdpError::BadName {
                what: Item::State,
                index: s,
            });
        }
        if let Some(other) = find_name(&self.state_names, name).filter(|&i| i != s) {
            return Err(MdpError::DuplicateName {
                what: Item::State,
                first: other.min(s),
                second: other.max(s),
            });
        }
        let n_states = self.n_states;
        let slot = self.state_names.get_mut(s);
        *slot.ok_or(MdpError::StateOutOfRange { state: s, n_states })? = new;
        Ok(())
    }

    /// The name of state `s` (`""` when out of range).
    pub fn state_name(&self, s: usize) -> &str {
        self.state_names.get(s).map_or("", |n| n.as_str())
    }

    /// The name of action `a` (`""` when out of range).
    pub fn action_name(&self, a: usize) -> &str {
        self.action_names.get(a).map_or("", |n| n.as_str())
    }

    /// `state2idx`: the index of the state called `name`.
    pub fn state_index(&self, name: &str) -> Result<usize, MdpError> {
        find_name(&self.state_names, name).ok_or(MdpError::UnknownName { what: Item::State })
    }

    /// `action2idx`: the index of the action called `name`.
    pub fn action_index(&self, name: &str) -> Result<usize, MdpError> {
        find_name(&self.action_names, name).ok_or(MdpError::UnknownName { what: Item::Action })
    }

    /// Marks state `s` terminal (`MDP.TerminalStates`) or not.
    pub fn set_terminal(&mut self, s: usize, terminal: bool) -> Result<(), MdpError> {
        let flag = self.terminal.get_mut(s).filter(|_| s < self.n_states);
        *flag.ok_or(MdpError::StateOutOfRange {
            state: s,
            n_states: self.n_states,
        })? = terminal;
        Ok(())
    }

    /// Whether state `s` is terminal (false when out of range).
    pub fn is_terminal(&self, s: usize) -> bool {
        s < self.n_states && self.terminal.get(s).copied().unwrap_or(false)
    }

    /// Marks state `s` an obstacle (a grid-world cell that can't be entered or started from).
    pub fn set_obstacle(&mut self, s: usize, obstacle: bool) -> Result<(), MdpError> {
        let flag = self.obstacle.get_mut(s).filter(|_| s < self.n_states);
        *flag.ok_or(MdpError::StateOutOfRange {
            state: s,
            n_states: self.n_states,
        })? = obstacle;
        Ok(())
    }

    /// Whether state `s` is an obstacle (false when out of range).
    pub fn is_obstacle(&self, s: usize) -> bool {
        s < self.n_states && self.obstacle.get(s).copied().unwrap_or(false)
    }

    /// Whether an episode may start in `s`: in range, not terminal, not an obstacle.
    pub fn is_start_state(&self, s: usize) -> bool {
        s < self.n_states && !self.is_terminal(s) && !self.is_obstacle(s)
    }

    /// `T(s, next, a)`.
    pub fn t(&self, s: usize, next: usize, a: usize) -> Result<f32, MdpError> {
        let i = self.index(s, next, a)?;
        Ok(self.t.as_ref().get(i).copied().unwrap_or(0.0))
    }

    /// `R(s, next, a)`.
    pub fn r(&self, s: usize, next: usize, a: usize) -> Result<f32, MdpError> {
        let i = self.index(s, next, a)?;
        Ok(self.r.as_ref().get(i).copied().unwrap_or(0.0))
    }

    /// Sets `T(s, next, a) = p` (checked by [`Mdp::validate`], not here, as MATLAB does).
    pub fn set_t(&mut self, s: usize, next: usize, a: usize, p: f32) -> Result<(), MdpError> {
        let i = self.index(s, next, a)?;
        if let Some(slot) = self.t.as_mut().get_mut(i) {
            *slot = p;
        }
        Ok(())
    }

    /// Sets `R(s, next, a) = reward`.
    pub fn set_r(&mut self, s: usize, next: usize, a: usize, reward: f32) -> Result<(), MdpError> {
        let i = self.index(s, next, a)?;
        if let Some(slot) = self.r.as_mut().get_mut(i) {
            *slot = reward;
        }
        Ok(())
    }

    /// `R(:,:,:) = reward`.
    pub fn fill_r(&mut self, reward: f32) {
        let len = model_len(self.n_states, self.n_actions);
        if let Some(used) = self.r.as_mut().get_mut(..len) {
            used.fill(reward);
        }
    }

    /// `R(:, next, :) = reward`: the reward for entering `next` from anywhere.
    pub fn set_r_into(&mut self, next: usize, reward: f32) -> Result<(), MdpError> {
        for a in 0..self.n_actions {
            for s in 0..self.n_states {
                self.set_r(s, next, a, reward)?;
            }
        }
        Ok(())
    }

    /// The row `T(s, :, a)` (`n_states` values).
    pub fn t_row(&self, s: usize, a: usize) -> Result<&[f32], MdpError> {
        let start = self.index(s, 0, a)?;
        Ok(self
            .t
            .as_ref()
            .get(start..start + self.n_states)
            .unwrap_or(&[]))
    }

    /// The row `R(s, :, a)` (`n_states` values).
    pub fn r_row(&self, s: usize, a: usize) -> Result<&[f32], MdpError> {
        let start = self.index(s, 0, a)?;
        Ok(self
            .r
            .as_ref()
            .get(start..start + self.n_states)
            .unwrap_or(&[]))
    }

    /// Whether action `a` is valid in state `s`: its row `T(s,:,a)` is not all zero.
    pub fn is_valid_action(&self, s: usize, a: usize) -> bool {
        self.t_row(s, a)
            .is_ok_and(|row| row.iter().any(|&p| p > 0.0))
    }

    /// Checks the model as `rlMDPEnv` does: every `T` entry a probability in [0, 1] (not NaN),
    /// every `R` entry finite, and every non-terminal, non-obstacle row `T(s,:,a)` summing to 1
    /// (within [`PROBABILITY_TOLERANCE`]) or to 0 (an invalid action). Reports the first fault
    /// in `(s, a, s')` order.
    pub fn validate(&self) -> Result<(), MdpError> {
        for s in 0..self.n_states {
            for a in 0..self.n_actions {
                let t_row = self.t_row(s, a)?;
                let r_row = self.r_row(s, a)?;
                let mut sum = 0.0f64;
                for (next, (&p, &r)) in t_row.iter().zip(r_row).enumerate() {
                    if !(0.0..=1.0).contains(&p) {
                        return Err(MdpError::ProbabilityOutOfRange {
                            state: s,
                            next,
                            action: a,
                        });
                    }
                    if !r.is_finite() {
                        return Err(MdpError::RewardNotFinite {
                            state: s,
                            next,
                            action: a,
                        });
                    }
                    sum += f64::from(p);
                }
                let used = !self.is_terminal(s) && !self.is_obstacle(s);
                if used && sum != 0.0 && (sum - 1.0).abs() > PROBABILITY_TOLERANCE {
                    return Err(MdpError::MdpRowSum {
                        state: s,
                        action: a,
                    });
                }
            }
        }
        Ok(())
    }

    fn index(&self, s: usize, next: usize, a: usize) -> Result<usize, MdpError> {
        let n_states = self.n_states;
        if s >= n_states || next >= n_states {
            return Err(MdpError::StateOutOfRange {
                state: if s >= n_states { s } else { next },
                n_states,
            });
        }
        if a >= self.n_actions {
            return Err(MdpError::ActionOutOfRange {
                action: a,
                n_actions: self.n_actions,
            });
        }
        Ok((a * n_states + s) * n_states + next)
    }
}

fn check_count(what: Item, n: usize, capacity: usize) -> Result<(), MdpError> {
    if n == 0 {
        return Err(MdpError::Empty { what });
    }
    if n > capacity {
        return Err(MdpError::OverCapacity {
            what,
            requested: n,
            capacity,
        });
    }
    Ok(())
}

/// `"s1".."sN"` (MATLAB's default state names) or `"a1".."aN"`.
fn numbered_names<const N: usize>(prefix: u8, n: usize) -> Result<Vec<Name, N>, MdpError> {
    let mut names = Vec::new();
    for i in 1..=n {
        let mut name = Name::new();
        let mut digits = [0u8; 20];
        let mut len = 0;
        let mut rest = i;
        while rest > 0 || len == 0 {
            if let Some(d) = digits.get_mut(len) {
                *d = b'0' + (rest % 10) as u8;
            }
            rest /= 10;
            len += 1;
        }
        let ok = name.push(char::from(prefix)).is_ok()
            && digits
                .iter()
                .take(len)
                .rev()
                .all(|&d| name.push(char::from(d)).is_ok());
        if !ok || names.push(name).is_err() {
            return Err(MdpError::OverCapacity {
                what: if prefix == b's' {
                    Item::State
                } else {
                    Item::Action
                },
                requested: n,
                capacity: N,
            });
        }
    }
    Ok(names)
}

fn checked_names<const N: usize>(
    what: Item,
    names: &[&str],
    expected: usize,
) -> Result<Vec<Name, N>, MdpError> {
    if names.len() != expected {
        return Err(MdpError::NameCount {
            what,
            given: names.len(),
            expected,
        });
    }
    let mut out: Vec<Name, N> = Vec::new();
    for (index, &raw) in names.iter().enumerate() {
        let mut name = Name::new();
        if raw.is_empty() || name.push_str(raw).is_err() {
            return Err(MdpError::BadName { what, index });
        }
        if let Some(first) = find_name(&out, raw) {
            return Err(MdpError::DuplicateName {
                what,
                first,
                second: index,
            });
        }
        out.push(name).map_err(|_| MdpError::OverCapacity {
            what,
            requested: expected,
            capacity: N,
        })?;
    }
    Ok(out)
}

fn find_name(names: &[Name], name: &str) -> Option<usize> {
    names.iter().position(|n| n.as_str() == name)
}

#[cfg(test)]
mod tests {
    use super::*;

    type Small = ArrayMdp<4, 2, { model_len(4, 2) }>;

    fn small(n_states: usize, n_actions: usize) -> Result<Small, MdpError> {
        Mdp::new(n_states, n_actions, [0.0; 32], [0.0; 32])
    }

    #[test]
    fn new_names_states_like_create_mdp() -> Result<(), MdpError> {
        let mdp = small(3, 2)?;
        assert_eq!(mdp.state_name(0), "s1");
        assert_eq!(mdp.state_name(2), "s3");
        assert_eq!(mdp.action_name(1), "a2");
        assert_eq!(mdp.state_index("s2")?, 1);
        assert_eq!(mdp.t(2, 1, 1)?, 0.0);
        assert_eq!(mdp.r(2, 1, 1)?, 0.0);
        Ok(())
    }

    #[test]
    fn sizes_over_capacity_are_rejected() {
        assert_eq!(
            small(5, 2).err(),
            Some(MdpError::OverCapacity {
                what: Item::State,
                requested: 5,
                capacity: 4
            })
        );
        assert_eq!(
            small(2, 3).err(),
            Some(MdpError::OverCapacity {
                what: Item::Action,
                requested: 3,
                capacity: 2
            })
        );
        assert_eq!(
            small(0, 2).err(),
            Some(MdpError::Empty { what: Item::State })
        );
        assert_eq!(
            small(2, 0).err(),
            Some(MdpError::Empty { what: Item::Action })
        );
        let short = Mdp::<4, 2, [f32; 8]>::new(3, 2, [0.0; 8], [0.0; 8]);
        assert_eq!(
            short.err(),
            Some(MdpError::OverCapacity {
                what: Item::Model,
                requested: 18,
                capacity: 8
            })
        );
    }

    #[test]
    fn names_must_be_unique_known_and_fit() -> Result<(), MdpError> {
        let mut mdp = small(3, 2)?;
        assert_eq!(
            mdp.set_state_names(&["a", "b", "a"]),
            Err(MdpError::DuplicateName {
                what: Item::State,
                first: 0,
                second: 2
            })
        );
        assert_eq!(
            mdp.set_action_names(&["left"]),
            Err(MdpError::NameCount {
                what: Item::Action,
                given: 1,
                expected: 2
            })
        );
        assert_eq!(
            mdp.set_action_names(&["left", ""]),
            Err(MdpError::BadName {
                what: Item::Action,
                index: 1
            })
        );
        let long = "x".repeat(NAME_CAPACITY + 1);
        assert_eq!(
            mdp.set_action_names(&["left", &long]),
            Err(MdpError::BadName {
                what: Item::Action,
                index: 1
            })
        );
        mdp.set_action_names(&["left", "right"])?;
        assert_eq!(mdp.action_index("right")?, 1);
        assert_eq!(
            mdp.action_index("up"),
            Err(MdpError::UnknownName { what: Item::Action })
        );
        assert_eq!(
            mdp.state_index("s9"),
            Err(MdpError::UnknownName { what: Item::State })
        );
        Ok(())
    }

    #[test]
    fn indices_out_of_range_are_errors_not_panics() -> Result<(), MdpError> {
        let mut mdp = small(3, 2)?;
        assert_eq!(
            mdp.set_t(3, 0, 0, 1.0),
            Err(MdpError::StateOutOfRange {
                state: 3,
                n_states: 3
            })
        );
        assert_eq!(
            mdp.set_r(0, 7, 0, 1.0),
            Err(MdpError::StateOutOfRange {
                state: 7,
                n_states: 3
            })
        );
        assert_eq!(
            mdp.t(0, 0, 2),
            Err(MdpError::ActionOutOfRange {
                action: 2,
                n_actions: 2
            })
        );
        assert!(mdp.set_terminal(3, true).is_err());
        assert!(mdp.set_obstacle(9, true).is_err());
        assert!(!mdp.is_terminal(3));
        Ok(())
    }

    #[test]
    fn validation_names_the_bad_probability() -> Result<(), MdpError> {
        for bad in [f32::NAN, -0.1, 1.5] {
            let mut mdp = small(3, 2)?;
            mdp.set_t(1, 2, 1, bad)?;
            assert_eq!(
                mdp.validate(),
                Err(MdpError::ProbabilityOutOfRange {
                    state: 1,
                    next: 2,
                    action: 1
                })
            );
        }
        Ok(())
    }

    #[test]
    fn validation_names_the_bad_reward() -> Result<(), MdpError> {
        let mut mdp = small(3, 2)?;
        mdp.set_r(2, 0, 1, f32::INFINITY)?;
        assert_eq!(
            mdp.validate(),
            Err(MdpError::RewardNotFinite {
                state: 2,
                next: 0,
                action: 1
            })
        );
        Ok(())
    }

    #[test]
    fn validation_names_the_row_that_does_not_sum_to_one() -> Result<(), MdpError> {
        let mut mdp = small(3, 2)?;
        mdp.set_t(0, 1, 0, 0.5)?;
        mdp.set_t(0, 2, 0, 0.4)?;
        assert_eq!(
            mdp.validate(),
            Err(MdpError::MdpRowSum {
                state: 0,
                action: 0
            })
        );
        // The same row in a terminal state is never used, so it passes.
        mdp.set_terminal(0, true)?;
        assert_eq!(mdp.validate(), Ok(()));
        Ok(())
    }

    #[test]
    fn rows_summing_to_one_in_decimal_pass_and_zero_rows_are_allowed() -> Result<(), MdpError> {
        let mut mdp = small(4, 2)?;
        mdp.set_t(0, 1, 0, 0.1)?;
        mdp.set_t(0, 2, 0, 0.2)?;
        mdp.set_t(0, 3, 0, 0.7)?;
        for s in 1..3 {
            for next in [s, 0, 3] {
                mdp.set_t(s, next, 0, 1.0 / 3.0)?;
            }
        }
        mdp.set_terminal(3, true)?;
        assert_eq!(mdp.validate(), Ok(()));
        assert!(mdp.is_valid_action(0, 0));
        assert!(!mdp.is_valid_action(0, 1));
        Ok(())
    }
}
