//! Plants behind one interface: observation and action specs, `reset(seed)`, `step(action)`.
//!
//! Conventions shared by every plant and every agent:
//! - Actions live in `[-1, 1]` per element; only the plant scales them to physical units
//!   (torque, force). Out-of-range elements are clamped by the plant; a non-finite element is an
//!   error ([`EnvError::NonFiniteAction`]), never a panic.
//! - `terminated` and `truncated` are separate: a terminal state (a fall) must not be
//!   bootstrapped, a time limit must.
//! - All randomness of an episode comes from the seed given to [`Env::reset`], so an episode is
//!   reproducible bit for bit on one machine.
//! - Observations are written into a caller-provided buffer: stepping does not allocate.

use serde::Serialize;

pub mod biped;
pub mod bridge;
pub mod pendulum;
mod registry;
pub mod variation;

pub use bridge::{BoardPlant, EnvPlant};
pub use registry::{MakeError, PlantKind, make, make_hil, make_with};
pub use variation::{Axis, AxisRange, Randomization, VariationError};

/// What a plant observes and accepts, and its timing.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EnvSpec {
    /// Short name, e.g. `pendulum` or `biped`.
    pub name: String,
    /// One name per observation element, with its unit where it has one.
    pub observations: Vec<String>,
    /// One name per action element; every element lives in `[-1, 1]`.
    pub actions: Vec<String>,
    /// Control period Ts, seconds.
    pub sample_time: f32,
    /// Steps after which the plant truncates an episode (MATLAB: `floor(Tf/Ts)`).
    pub max_steps: usize,
}

impl EnvSpec {
    /// Number of observation elements.
    pub fn obs_dim(&self) -> usize {
        self.observations.len()
    }

    /// Number of action elements.
    pub fn act_dim(&self) -> usize {
        self.actions.len()
    }
}

/// What one control step returned besides the next observation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Step {
    /// Reward for this transition.
    pub reward: f32,
    /// The episode ended in a terminal state (e.g. the biped fell): do not bootstrap.
    pub terminated: bool,
    /// The episode hit the plant's time limit: bootstrap from the next observation.
    /// Never set together with `terminated` (termination wins).
    pub truncated: bool,
}

impl Step {
    /// True when the episode is over for either reason.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// A plant refused a call.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EnvError {
    /// The action slice has the wrong length.
    #[error("action has {got} elements, the plant takes {expected}")]
    ActionDims {
        /// Elements the plant takes.
        expected: usize,
        /// Elements given.
        got: usize,
    },
    /// The observation buffer has the wrong length.
    #[error("observation buffer has {got} elements, the plant writes {expected}")]
    ObsDims {
        /// Elements the plant writes.
        expected: usize,
        /// Elements in the buffer.
        got: usize,
    },
    /// An action element is NaN or infinite.
    #[error("action element {index} is {value}, not a finite number")]
    NonFiniteAction {
        /// Index of the offending element.
        index: usize,
        /// Its value.
        value: f32,
    },
    /// `step` was called after the episode ended, or before the first `reset`.
    #[error("step called outside an episode: call reset first")]
    NotRunning,
    /// The plant has no variation axes ([`Env::vary`]).
    #[error("the {0} plant has no variation axes (the biped has)")]
    NotVariable(String),
    /// A variation of the plant is unusable.
    #[error(transparent)]
    Variation(#[from] VariationError),
    /// An option outside its allowed range ([`crate::bounds`]).
    #[error(transparent)]
    Option(#[from] crate::bounds::OptionError),
    /// A plant option is out of its valid range.
    #[error("invalid plant option {name}: {reason}")]
    InvalidOption {
        /// The option's name.
        name: &'static str,
        /// Why it was refused.
        reason: String,
    },
    /// A plant of rlfc-firmware-sim refused a call ([`BoardPlant`]).
    #[error("{0}")]
    Plant(String),
    /// The plant's resets offered fewer distinct initial states than evaluation asked for.
    #[error(
        "only {found} distinct initial states in {candidates} resets, {wanted} wanted: ask for fewer evaluation episodes"
    )]
    FewDistinctStarts {
        /// Distinct starts asked for.
        wanted: usize,
        /// Distinct starts found.
        found: usize,
        /// Resets tried.
        candidates: usize,
    },
}

/// A plant: a reinforcement-learning environment with continuous observations and actions.
pub trait Env {
    /// Observation and action names, sample time and time limit.
    fn spec(&self) -> &EnvSpec;

    /// Starts an episode whose every random choice comes from `seed`, and writes the first
    /// observation into `obs` (length [`EnvSpec::obs_dim`]).
    fn reset(&mut self, seed: u64, obs: &mut [f32]) -> Result<(), EnvError>;

    /// Applies `action` (length [`EnvSpec::act_dim`], elements in `[-1, 1]`) for one control
    /// period and writes the next observation into `obs`.
    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<Step, EnvError>;

    /// Forward distance covered since the last reset, metres (0 for plants that do not travel).
    fn distance(&self) -> f32 {
        0.0
    }

    /// Varies the plant's parameters (domain randomization, robustness sweeps): `variation`'s
    /// values on top of the options the plant was built with; an empty variation restores
    /// those. Ends any episode in progress: call [`Env::reset`] next. Plants without
    /// [`variation::Axis`] refuse a non-empty variation.
    fn vary(&mut self, variation: &[(Axis, f32)]) -> Result<(), EnvError> {
        if variation.is_empty() {
            Ok(())
        } else {
            Err(EnvError::NotVariable(self.spec().name.clone()))
        }
    }
}

/// Checks the lengths of an action and an observation buffer against a spec and that every
/// action element is finite: the common first lines of every `step`.
pub fn check_step_args(spec: &EnvSpec, action: &[f32], obs: &[f32]) -> Result<(), EnvError> {
    if action.len() != spec.act_dim() {
        return Err(EnvError::ActionDims {
            expected: spec.act_dim(),
            got: action.len(),
        });
    }
    if obs.len() != spec.obs_dim() {
        return Err(EnvError::ObsDims {
            expected: spec.obs_dim(),
            got: obs.len(),
        });
    }
    if let Some((index, &value)) = action.iter().enumerate().find(|(_, a)| !a.is_finite()) {
        return Err(EnvError::NonFiniteAction { index, value });
    }
    Ok(())
}
