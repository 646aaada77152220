//! The plant on the host side of the link, as the board sees it.
//!
//! This mirrors `rlfc_host_sim::plant::Env` (reset with a seed, step with an action in
//! `[-1, 1]`, a reward, terminated vs truncated) so that host-sim's plants plug in through a
//! thin adapter (`rlfc_host_sim::deploy::hil::EnvPlant`). The trait lives here, not in host-sim,
//! because host-sim depends on this crate for `rlfc hil` (docs/architecture.md).

/// How a plant's observation element is measured, which decides how the board quantizes it.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub enum Channel {
    /// An ADC reading: clipped to `[-full_scale, full_scale]` and quantized to the ADC's
    /// resolution ([`crate::SensorConfig::adc_bits`]).
    Adc {
        /// Largest magnitude the channel measures, in its units.
        full_scale: f32,
    },
    /// An angle from an incremental encoder, radians: quantized to one count
    /// ([`crate::SensorConfig::encoder_counts_per_rev`]).
    Encoder,
    /// A value the board computes exactly (e.g. a phase or a commanded quantity).
    Exact,
}

/// Full scale of an ADC channel whose plant gives none, in the channel's units.
pub const DEFAULT_FULL_SCALE: f32 = 10.0;

/// What one plant step returned besides the next observation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlantStep {
    /// Reward of the transition.
    pub reward: f32,
    /// The episode ended in a terminal state (a fall).
    pub terminated: bool,
    /// The episode hit its time limit.
    pub truncated: bool,
}

impl PlantStep {
    /// True when the episode is over for either reason.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// A plant refused a call; the message names what was wrong.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("plant: {0}")]
pub struct PlantError(pub String);

/// A continuous plant stepped at a fixed sample time.
pub trait Plant {
    /// Short name, e.g. `pendulum`.
    fn name(&self) -> &str;
    /// Observation elements.
    fn obs_dim(&self) -> usize;
    /// Action elements (each in `[-1, 1]`).
    fn act_dim(&self) -> usize;
    /// Control period Ts, seconds.
    fn sample_time(&self) -> f32;
    /// Steps after which the plant truncates an episode.
    fn max_steps(&self) -> usize;
    /// How each observation element is measured (length [`Plant::obs_dim`]). Default: all
    /// ADC channels of full scale [`DEFAULT_FULL_SCALE`].
    fn channels(&self) -> Vec<Channel> {
        vec![
            Channel::Adc {
                full_scale: DEFAULT_FULL_SCALE
            };
            self.obs_dim()
        ]
    }
    /// Starts an episode from `seed` and writes the first observation.
    fn reset(&mut self, seed: u64, obs: &mut [f32]) -> Result<(), PlantError>;
    /// Applies `action` for one period and writes the next observation.
    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<PlantStep, PlantError>;
    /// Forward distance since the last reset, metres (0 for plants that do not travel).
    fn distance(&self) -> f32 {
        0.0
    }
}
