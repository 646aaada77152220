//! host-sim's plants on the host side of a HIL link: [`EnvPlant`] adapts an [`Env`] to
//! rlfc-firmware-sim's [`Plant`].

use rlfc_firmware_sim::{Channel, Plant, PlantError, PlantStep};

use crate::env::Env;

/// An [`Env`] as a HIL plant. Every observation is measured as an ADC channel of
/// `full_scale` (rlfc-firmware-sim's default 10) unless [`EnvPlant::with_channels`] says
/// otherwise.
pub struct EnvPlant<E> {
    env: E,
    channels: Vec<Channel>,
}

impl<E: Env> EnvPlant<E> {
    /// Wraps `env` with default channels.
    pub fn new(env: E) -> Self {
        let n = env.spec().obs_dim();
        Self {
            env,
            channels: vec![
                Channel::Adc {
                    full_scale: rlfc_firmware_sim::DEFAULT_FULL_SCALE
                };
                n
            ],
        }
    }

    /// Sets how each observation is measured (one entry per observation).
    pub fn with_channels(mut self, channels: Vec<Channel>) -> Self {
        self.channels = channels;
        self
    }

    /// The wrapped plant.
    pub fn env(&self) -> &E {
        &self.env
    }
}

impl<E: Env> Plant for EnvPlant<E> {
    fn name(&self) -> &str {
        &self.env.spec().name
    }
    fn obs_dim(&self) -> usize {
        self.env.spec().obs_dim()
    }
    fn act_dim(&self) -> usize {
        self.env.spec().act_dim()
    }
    fn sample_time(&self) -> f32 {
        self.env.spec().sample_time
    }
    fn max_steps(&self) -> usize {
        self.env.spec().max_steps
    }
    fn channels(&self) -> Vec<Channel> {
        self.channels.clone()
    }
    fn reset(&mut self, seed: u64, obs: &mut [f32]) -> Result<(), PlantError> {
        self.env
            .reset(seed, obs)
            .map_err(|e| PlantError(e.to_string()))
    }
    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<PlantStep, PlantError> {
        let s = self
            .env
            .step(action, obs)
            .map_err(|e| PlantError(e.to_string()))?;
        Ok(PlantStep {
            reward: s.reward,
            terminated: s.terminated,
            truncated: s.truncated,
        })
    }
    fn distance(&self) -> f32 {
        self.env.distance()
    }
}
