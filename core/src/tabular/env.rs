//! `rlMDPEnv`: an [`Mdp`] as an environment, plus the small [`FiniteEnv`] interface that the
//! training loop and `sim` drive.
//!
//! Random draws (see [`uniform01`], [`random_index`]) take an explicit `rand_core::Rng`, so the
//! same seed gives the same episode on the host and on the device.

use rand_core::Rng;

use super::error::MdpError;
use super::mdp::Mdp;

/// A uniform sample in `[0, 1)` with 24 random bits (every value exactly representable in f32).
pub fn uniform01<R: Rng>(rng: &mut R) -> f32 {
    (rng.next_u32() >> 8) as f32 * (1.0 / 16_777_216.0)
}

/// A uniform index in `0..n` (Lemire's multiply-shift; bias below `n / 2^32`). `n` must be > 0.
pub fn random_index<R: Rng>(rng: &mut R, n: usize) -> usize {
    ((u64::from(rng.next_u32()) * n as u64) >> 32) as usize
}

/// One environment step: the next state, its reward, and whether the next state is terminal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transition {
    /// s'.
    pub next: usize,
    /// `R(s, s', a)`.
    pub reward: f32,
    /// s' is terminal (the episode ends without bootstrapping).
    pub done: bool,
}

/// A finite environment: what the training loop and `sim` need. [`MdpEnv`] implements it; a
/// plant behind a serial link does not need to (drive the agent directly instead).
pub trait FiniteEnv {
    /// Number of states (observations `0..n_states`).
    fn n_states(&self) -> usize;
    /// Number of actions (`0..n_actions`).
    fn n_actions(&self) -> usize;
    /// Starts an episode and returns its first state.
    fn reset<R: Rng>(&mut self, rng: &mut R) -> Result<usize, MdpError>;
    /// Applies `action` in the current state.
    fn step<R: Rng>(&mut self, action: usize, rng: &mut R) -> Result<Transition, MdpError>;
}

/// How [`MdpEnv::reset`] picks the first state.
#[derive(Clone, Copy, Debug, Default)]
pub enum ResetMode {
    /// MATLAB's default (`ResetFcn = []`): uniform over the states that are neither terminal nor
    /// obstacles.
    #[default]
    Uniform,
    /// Always this state.
    Fixed(usize),
    /// `env.ResetFcn = @() ...`: a function of one uniform `u32` drawn from the environment's
    /// RNG; it must return a start state (checked).
    Function(fn(u32) -> usize),
}

/// `rlMDPEnv(MDP)`: samples `s'` from `T(s,:,a)`, returns `R(s,s',a)`, done when `s'` is
/// terminal.
#[derive(Clone, Debug)]
pub struct MdpEnv<'m, const MAX_STATES: usize, const MAX_ACTIONS: usize, M> {
    mdp: &'m Mdp<MAX_STATES, MAX_ACTIONS, M>,
    reset_mode: ResetMode,
    state: usize,
}

impl<'m, const MAX_STATES: usize, const MAX_ACTIONS: usize, M>
    MdpEnv<'m, MAX_STATES, MAX_ACTIONS, M>
where
    M: AsRef<[f32]> + AsMut<[f32]>,
{
    /// Wraps a model after [`Mdp::validate`]. The current state starts at 0 (MATLAB's
    /// `CurrentState = "s1"`) until the first reset.
    pub fn new(mdp: &'m Mdp<MAX_STATES, MAX_ACTIONS, M>) -> Result<Self, MdpError> {
        mdp.validate()?;
        Ok(Self {
            mdp,
            reset_mode: ResetMode::Uniform,
            state: 0,
        })
    }

    /// Chooses how episodes start. A fixed start must be a start state.
    pub fn with_reset(mut self, mode: ResetMode) -> Result<Self, MdpError> {
        if let ResetMode::Fixed(s) = mode
            && !self.mdp.is_start_state(s)
        {
            return Err(MdpError::BadStartState { state: s });
        }
        self.reset_mode = mode;
        Ok(self)
    }

    /// The model.
    pub fn mdp(&self) -> &'m Mdp<MAX_STATES, MAX_ACTIONS, M> {
        self.mdp
    }

    /// The current state.
    pub fn state(&self) -> usize {
        self.state
    }
}

impl<const MAX_STATES: usize, const MAX_ACTIONS: usize, M> FiniteEnv
    for MdpEnv<'_, MAX_STATES, MAX_ACTIONS, M>
where
    M: AsRef<[f32]> + AsMut<[f32]>,
{
    fn n_states(&self) -> usize {
        self.mdp.n_states()
    }

    fn n_actions(&self) -> usize {
        self.mdp.n_actions()
    }

    fn reset<R: Rng>(&mut self, rng: &mut R) -> Result<usize, MdpError> {
        let mdp = self.mdp;
        let s = match self.reset_mode {
            ResetMode::Fixed(s) => s,
            ResetMode::Uniform => {
                let n_start = (0..mdp.n_states())
                    .filter(|&s| mdp.is_start_state(s))
                    .count();
                if n_start == 0 {
                    return Err(MdpError::NoStartState);
                }
                let k = random_index(rng, n_start);
                (0..mdp.n_states())
                    .filter(|&s| mdp.is_start_state(s))
                    .nth(k)
                    .ok_or(MdpError::NoStartState)?
            }
            ResetMode::Function(f) => {
                let s = f(rng.next_u32());
                if !mdp.is_start_state(s) {
                    return Err(MdpError::BadStartState { state: s });
                }
                s
            }
        };
        self.state = s;
        Ok(s)
    }

    fn step<R: Rng>(&mut self, action: usize, rng: &mut R) -> Result<Transition, MdpError> {
        let s = self.state;
        let row = self.mdp.t_row(s, action)?;
        if self.mdp.is_terminal(s) {
            // MATLAB's GenericMDP: a step from a terminal state stays put with reward 0.
            return Ok(Transition {
                next: s,
                reward: 0.0,
                done: true,
            });
        }
        // MATLAB: s' = find(cumsum(T(s,:,a)) >= rand, 1). With u in [0, 1) the first s' whose
        // running sum exceeds u; entries with p = 0 are never picked. Rounding may leave the
        // last running sum just under u: then the last s' with p > 0 is taken.
        let u = uniform01(rng);
        let mut cumulative = 0.0f32;
        let mut last_possible = None;
        let mut picked = None;
        for (next, &p) in row.iter().enumerate() {
            if p > 0.0 {
                cumulative += p;
                last_possible = Some(next);
                if cumulative > u {
                    picked = Some(next);
                    break;
                }
            }
        }
        let next = picked
            .or(last_possible)
            .ok_or(MdpError::ZeroRow { state: s, action })?;
        let reward = self.mdp.r(s, next, action)?;
        self.state = next;
        Ok(Transition {
            next,
            reward,
            done: self.mdp.is_terminal(next),
        })
    }
}

#[cfg(test)]
mod tests {
    use rand_core::SeedableRng;
    use rand_pcg::Pcg32;

    use super::*;
    use crate::tabular::mdp::{ArrayMdp, model_len};

    type Line = ArrayMdp<3, 2, { model_len(3, 2) }>;

    /// s1 <- s2 -> s3 with s1, s3 terminal; action 1 is only valid in s2.
    fn line() -> Result<Line, MdpError> {
        let mut mdp = Line::new(3, 2, [0.0; 18], [0.0; 18])?;
        mdp.set_t(1, 0, 0, 1.0)?;
        mdp.set_r(1, 0, 0, -1.0)?;
        mdp.set_t(1, 2, 1, 1.0)?;
        mdp.set_r(1, 2, 1, 10.0)?;
        mdp.set_terminal(0, true)?;
        mdp.set_terminal(2, true)?;
        Ok(mdp)
    }

    #[test]
    fn step_follows_t_and_returns_r_and_done() -> Result<(), MdpError> {
        let mdp = line()?;
        let mut env = MdpEnv::new(&mdp)?;
        let mut rng = Pcg32::seed_from_u64(1);
        assert_eq!(env.reset(&mut rng)?, 1, "s2 is the only start state");
        let t = env.step(1, &mut rng)?;
        assert_eq!(
            t,
            Transition {
                next: 2,
                reward: 10.0,
                done: true
            }
        );
        // From a terminal state MATLAB stays put with reward 0.
        let t = env.step(0, &mut rng)?;
        assert_eq!(
            t,
            Transition {
                next: 2,
                reward: 0.0,
                done: true
            }
        );
        Ok(())
    }

    #[test]
    fn an_all_zero_row_is_an_error_at_step() -> Result<(), MdpError> {
        let mut mdp = line()?;
        mdp.set_terminal(0, false)?;
        let mut env = MdpEnv::new(&mdp)?.with_reset(ResetMode::Fixed(0))?;
        let mut rng = Pcg32::seed_from_u64(1);
        env.reset(&mut rng)?;
        assert_eq!(
            env.step(1, &mut rng),
            Err(MdpError::ZeroRow {
                state: 0,
                action: 1
            })
        );
        assert_eq!(
            env.step(2, &mut rng),
            Err(MdpError::ActionOutOfRange {
                action: 2,
                n_actions: 2
            })
        );
        Ok(())
    }

    #[test]
    fn fixed_and_function_resets_must_give_start_states() -> Result<(), MdpError> {
        let mdp = line()?;
        let env = MdpEnv::new(&mdp)?;
        assert_eq!(
            env.clone().with_reset(ResetMode::Fixed(0)).err(),
            Some(MdpError::BadStartState { state: 0 })
        );
        assert_eq!(
            env.clone().with_reset(ResetMode::Fixed(5)).err(),
            Some(MdpError::BadStartState { state: 5 })
        );
        let mut rng = Pcg32::seed_from_u64(1);
        let mut bad = env.clone().with_reset(ResetMode::Function(|_| 2))?;
        assert_eq!(
            bad.reset(&mut rng),
            Err(MdpError::BadStartState { state: 2 })
        );
        let mut good = env.with_reset(ResetMode::Function(|_| 1))?;
        assert_eq!(good.reset(&mut rng), Ok(1));
        Ok(())
    }

    #[test]
    fn new_validates_the_model() -> Result<(), MdpError> {
        let mut mdp = line()?;
        mdp.set_t(1, 1, 0, 0.5)?;
        assert_eq!(
            MdpEnv::new(&mdp).err(),
            Some(MdpError::MdpRowSum {
                state: 1,
                action: 0
            })
        );
        Ok(())
    }

    #[test]
    fn reset_with_no_start_state_is_an_error() -> Result<(), MdpError> {
        let mut mdp = line()?;
        mdp.set_obstacle(1, true)?;
        let mut env = MdpEnv::new(&mdp)?;
        assert_eq!(
            env.reset(&mut Pcg32::seed_from_u64(0)),
            Err(MdpError::NoStartState)
        );
        Ok(())
    }

    #[test]
    fn random_index_stays_in_range_and_uniform01_below_one() {
        let mut rng = Pcg32::seed_from_u64(7);
        for n in 1..20 {
            for _ in 0..100 {
                assert!(random_index(&mut rng, n) < n);
                let u = uniform01(&mut rng);
                assert!((0.0..1.0).contains(&u));
            }
        }
    }
}
