//! This crate's [`Env`] and rlfc-firmware-sim's [`Plant`] (the host side of a HIL link), each as
//! the other: [`EnvPlant`] puts a plant of this crate behind a HIL link, [`BoardPlant`] trains
//! on a plant of rlfc-firmware-sim (the cart).

use rlfc_firmware_sim::{Channel, Plant, PlantError, PlantStep};

use super::{Env, EnvError, EnvSpec, Step, check_step_args};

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

/// A rlfc-firmware-sim [`Plant`] as an [`Env`], under the names of `spec`.
pub struct BoardPlant<P> {
    plant: P,
    spec: EnvSpec,
    running: bool,
}

impl<P: Plant> BoardPlant<P> {
    /// Wraps `plant`; `observations` and `actions` name its elements (one name each).
    pub fn new(plant: P, observations: &[&str], actions: &[&str]) -> Self {
        debug_assert_eq!(observations.len(), plant.obs_dim());
        debug_assert_eq!(actions.len(), plant.act_dim());
        let spec = EnvSpec {
            name: plant.name().to_string(),
            observations: observations.iter().map(|s| s.to_string()).collect(),
            actions: actions.iter().map(|s| s.to_string()).collect(),
            sample_time: plant.sample_time(),
            max_steps: plant.max_steps(),
        };
        Self {
            plant,
            spec,
            running: false,
        }
    }
}

impl<P: Plant> Env for BoardPlant<P> {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn reset(&mut self, seed: u64, obs: &mut [f32]) -> Result<(), EnvError> {
        if obs.len() != self.spec.obs_dim() {
            return Err(EnvError::ObsDims {
                expected: self.spec.obs_dim(),
                got: obs.len(),
            });
        }
        self.plant
            .reset(seed, obs)
            .map_err(|e| EnvError::Plant(e.0))?;
        self.running = true;
        Ok(())
    }
    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<Step, EnvError> {
        check_step_args(&self.spec, action, obs)?;
        if !self.running {
            return Err(EnvError::NotRunning);
        }
        let s = self
            .plant
            .step(action, obs)
            .map_err(|e| EnvError::Plant(e.0))?;
        self.running = !(s.terminated || s.truncated);
        Ok(Step {
            reward: s.reward,
            terminated: s.terminated,
            truncated: s.truncated && !s.terminated,
        })
    }
    fn distance(&self) -> f32 {
        self.plant.distance()
    }
}
