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

/// The biped's scripted [`StandingPd`] written as a policy: a `obs -> 6 -> 6` actor whose
/// identity hidden layer computes `kp (q_rest_j - q_j) - kd qd_j` for each joint and whose
/// identity output passes it on (the control loop saturates to `[-1, 1]`). `q_rest` is the
/// rest pose's joint angles (where `StandingPd` takes the angles at each reset instead), read
/// from a reset of the plant with `options` and `randomize_reset` off. Not trained: a
/// baseline that stands, until a trained walking policy exists.
///
/// [`StandingPd`]: crate::env::biped::StandingPd
pub fn standing_pd_actor(
    options: &crate::env::biped::BipedOptions,
) -> Result<crate::policy::ActorDesc, crate::env::EnvError> {
    use crate::env::biped::{Biped, N_JOINTS, StandingPd, obs};
    use crate::policy::{ActorDesc, DenseLayer};
    use rlfc_core::policy::Activation;

    let rest_options = crate::env::biped::BipedOptions {
        randomize_reset: false,
        ..*options
    };
    let mut biped = Biped::new(rest_options)?;
    let n_obs = biped.spec().obs_dim();
    let mut o = vec![0.0f32; n_obs];
    biped.reset(0, &mut o)?;
    let pd = StandingPd::default();
    let mut weights = vec![0.0f32; N_JOINTS * n_obs];
    let mut bias = vec![0.0f32; N_JOINTS];
    for j in 0..N_JOINTS {
        weights[j * n_obs + obs::joint_angle(j)] = -pd.kp;
        weights[j * n_obs + obs::joint_speed(j)] = -pd.kd;
        bias[j] = pd.kp * o[obs::joint_angle(j)];
    }
    let mut identity = vec![0.0f32; N_JOINTS * N_JOINTS];
    for j in 0..N_JOINTS {
        identity[j * N_JOINTS + j] = 1.0;
    }
    let mut desc = ActorDesc::new(vec![
        DenseLayer::new(n_obs, N_JOINTS, weights, bias, Activation::Identity),
        DenseLayer::new(
            N_JOINTS,
            N_JOINTS,
            identity,
            vec![0.0; N_JOINTS],
            Activation::Identity,
        ),
    ]);
    desc.metadata.name = "biped standing PD (scripted, rest-pose reference)".into();
    desc.metadata.algorithm = "scripted".into();
    Ok(desc)
}
