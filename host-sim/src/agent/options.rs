//! DDPG and TD3 options: one struct mirroring MATLAB's `rlTD3AgentOptions` / `rlDDPGAgentOptions`
//! (names in the docs), and the presets. DDPG is a configuration of TD3: one critic, no target
//! policy smoothing, actor and targets updated every step (SB3 treats it so).

use serde::{Deserialize, Serialize};

use crate::bounds::{self, OptionError};
use crate::nn::gemm::Precision;
use crate::nn::{AdamOptions, Init};
use crate::noise::NoiseOptions;

/// The algorithm a set of options configures.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Algorithm {
    /// Deep deterministic policy gradient (Lillicrap et al. 2015): one critic.
    Ddpg,
    /// Twin delayed DDPG (Fujimoto et al. 2018): twin critics, target smoothing, delayed actor.
    Td3,
}

/// How the critic takes the action.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum CriticTopology {
    /// `[obs, act]` concatenated into the first layer (SB3, sfujim, CleanRL).
    Concat,
    /// MATLAB's biped critic: obs -> FC h1 -> ReLU -> FC h2, plus act -> FC h2, summed, ReLU,
    /// FC 1 (`createNetworks.m`). Needs exactly two hidden widths `[h1, h2]`.
    Matlab,
}

/// The critic's regression loss.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum CriticLoss {
    /// `mean (Q - y)^2` (PyTorch `F.mse_loss`: SB3, sfujim, CleanRL).
    Mse,
    /// `mean (Q - y)^2 / 2` (MATLAB Deep Learning Toolbox `mse`, "half mean squared error";
    /// inferred for the RL Toolbox critics). Matters with gradient clipping and L2.
    HalfMse,
}

/// Which critic value the actor ascends.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum ActorObjective {
    /// `Q_1(s, pi(s))` (sfujim, SB3, CleanRL).
    FirstCritic,
    /// `min_k Q_k(s, pi(s))` (MATLAB's TD3 doc: "uses the minimum value function estimate
    /// during policy updates"; the same as `first-critic` with one critic).
    MinCritic,
}

/// Named option sets.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Preset {
    /// MATLAB's walking-biped example (`createNetworks.m`, `createDDPGAgent.m`,
    /// `createTD3Agent.m`, R2021a; docs/references.md, "MATLAB's biped agents").
    MatlabBiped,
    /// Stable-Baselines3 2.x library defaults, with the Gaussian 0.1 exploration of SB3's TD3
    /// example (SB3 has no default noise).
    Sb3,
    /// rl-baselines3-zoo `td3.yml` / `ddpg.yml` for Pendulum-v1 and BipedalWalker-v3:
    /// SB3 defaults with gamma 0.98, buffer 2e5, Gaussian 0.1 (warm-up 1e4 is a training
    /// option).
    Zoo,
    /// RLtools' TD3 Pendulum benchmark (docs/references.md, "RLtools' TD3 Pendulum benchmark"): 64-64 nets, batch 100, buffer 1e4.
    Rltools,
}

impl Preset {
    /// The name used on the command line and in run files.
    pub fn name(self) -> &'static str {
        match self {
            Preset::MatlabBiped => "matlab-biped",
            Preset::Sb3 => "sb3",
            Preset::Zoo => "zoo",
            Preset::Rltools => "rltools",
        }
    }
}

/// Every option of the DDPG/TD3 update. Actions are in `[-1, 1]` throughout.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Td3Options {
    /// The algorithm these options were resolved for (informational; the fields decide).
    pub algorithm: Algorithm,
    /// Actor hidden widths; ReLU hidden layers, tanh output. MATLAB biped `[400, 300]`;
    /// SB3 `net_arch` `[400, 300]`.
    pub actor_hidden: Vec<usize>,
    /// Critic hidden widths; ReLU hidden layers, linear output. MATLAB `[400, 300]`.
    pub critic_hidden: Vec<usize>,
    /// Where the action enters the critic.
    pub critic_topology: CriticTopology,
    /// Parameter initialisation.
    pub init: Init,
    /// Number of critics: 2 for TD3 (clipped double Q), 1 for DDPG. SB3 `n_critics`.
    pub num_critics: usize,
    /// Discount factor gamma. MATLAB `DiscountFactor`; SB3 `gamma`.
    pub discount_factor: f32,
    /// Transitions per gradient step. MATLAB `MiniBatchSize`; SB3 `batch_size`.
    pub mini_batch_size: usize,
    /// Replay capacity, transitions. MATLAB `ExperienceBufferLength`; SB3 `buffer_size`.
    pub experience_buffer_length: usize,
    /// Polyak factor tau of the target update, `target <- (1 - tau) target + tau net`.
    /// MATLAB `TargetSmoothFactor`; SB3 `tau`.
    pub target_smooth_factor: f32,
    /// Critic updates between two target updates. MATLAB `TargetUpdateFrequency`; in SB3 the
    /// targets move with the actor (`policy_delay`).
    pub target_update_frequency: usize,
    /// Critic updates between two actor updates (the TD3 delay d). MATLAB
    /// `PolicyUpdateFrequency`; SB3 `policy_delay`; sfujim `policy_freq`.
    pub policy_update_frequency: usize,
    /// Std of the target policy smoothing noise, action units (0 = none, DDPG). MATLAB
    /// `TargetPolicySmoothModel.StandardDeviation`; SB3 `target_policy_noise`.
    pub target_policy_noise: f32,
    /// Clip of the smoothing noise, action units. MATLAB `TargetPolicySmoothModel`
    /// `LowerLimit`/`UpperLimit` (+-); SB3 `target_noise_clip`.
    pub target_noise_clip: f32,
    /// Exploration noise. MATLAB `ExplorationModel` (TD3) / `NoiseOptions` (DDPG); SB3
    /// `action_noise`.
    pub exploration: NoiseOptions,
    /// The actor's optimizer. MATLAB `ActorOptimizerOptions` (R2021a: actor
    /// `rlRepresentationOptions`).
    pub actor_optimizer: AdamOptions,
    /// Each critic's optimizer. MATLAB `CriticOptimizerOptions`.
    pub critic_optimizer: AdamOptions,
    /// Critic regression loss.
    pub critic_loss: CriticLoss,
    /// Which critic value the actor ascends.
    pub actor_objective: ActorObjective,
    /// Arithmetic of the large training products: f32, or bf16 operands with f32 sums on the
    /// AMX tile unit (PyTorch's `autocast(dtype=torch.bfloat16)` on such CPUs; neither MATLAB
    /// nor SB3 has it). Acting and exported policies are f32 either way. Absent from run files
    /// written before it existed: f32.
    #[serde(default)]
    pub precision: Precision,
}

impl Td3Options {
    /// The options of `preset` for `algorithm`.
    pub fn preset(preset: Preset, algorithm: Algorithm) -> Self {
        let td3 = algorithm == Algorithm::Td3;
        let sb3_adam = AdamOptions::default();
        let mut o = match preset {
            Preset::MatlabBiped => {
                let adam = |l2| AdamOptions {
                    learn_rate: 1e-3,
                    gradient_threshold: 1.0,
                    l2_regularization: l2,
                    ..AdamOptions::default()
                };
                Self {
                    algorithm,
                    actor_hidden: vec![400, 300],
                    critic_hidden: vec![400, 300],
                    critic_topology: CriticTopology::Matlab,
                    init: Init::Matlab,
                    num_critics: 2,
                    discount_factor: 0.99,
                    mini_batch_size: 256,
                    experience_buffer_length: 1_000_000,
                    target_smooth_factor: 5e-3,
                    target_update_frequency: 2,
                    policy_update_frequency: 2,
                    target_policy_noise: 0.2,
                    target_noise_clip: 0.5,
                    exploration: NoiseOptions::OrnsteinUhlenbeck {
                        mean: 0.0,
                        theta: 1.0,
                        std: 0.1,
                        initial: 0.0,
                    },
                    actor_optimizer: adam(1e-5),
                    critic_optimizer: adam(2e-4),
                    critic_loss: CriticLoss::HalfMse,
                    actor_objective: ActorObjective::MinCritic,
                    precision: Precision::F32,
                }
            }
            Preset::Sb3 | Preset::Zoo => Self {
                algorithm,
                actor_hidden: vec![400, 300],
                critic_hidden: vec![400, 300],
                critic_topology: CriticTopology::Concat,
                init: Init::Torch,
                num_critics: 2,
                discount_factor: if preset == Preset::Zoo { 0.98 } else { 0.99 },
                mini_batch_size: 256,
                experience_buffer_length: if preset == Preset::Zoo {
                    200_000
                } else {
                    1_000_000
                },
                target_smooth_factor: 0.005,
                target_update_frequency: 2,
                policy_update_frequency: 2,
                target_policy_noise: 0.2,
                target_noise_clip: 0.5,
                exploration: NoiseOptions::Gaussian { std: 0.1 },
                actor_optimizer: sb3_adam,
                critic_optimizer: sb3_adam,
                critic_loss: CriticLoss::Mse,
                actor_objective: ActorObjective::FirstCritic,
                precision: Precision::F32,
            },
            Preset::Rltools => Self {
                algorithm,
                actor_hidden: vec![64, 64],
                critic_hidden: vec![64, 64],
                critic_topology: CriticTopology::Concat,
                init: Init::Torch,
                num_critics: 2,
                discount_factor: 0.99,
                mini_batch_size: 100,
                experience_buffer_length: 10_000,
                target_smooth_factor: 0.005,
                target_update_frequency: 2,
                policy_update_frequency: 2,
                target_policy_noise: 0.2,
                target_noise_clip: 0.5,
                exploration: NoiseOptions::Gaussian { std: 0.1 },
                actor_optimizer: sb3_adam,
                critic_optimizer: sb3_adam,
                critic_loss: CriticLoss::Mse,
                actor_objective: ActorObjective::FirstCritic,
                precision: Precision::F32,
            },
        };
        if !td3 {
            // DDPG = TD3 configured down: one critic, no smoothing, no delays.
            o.num_critics = 1;
            o.target_policy_noise = 0.0;
            o.target_noise_clip = 0.0;
            o.policy_update_frequency = 1;
            o.target_update_frequency = 1;
        }
        o
    }

    /// Checks every option's range and the combinations, before anything is built; the error
    /// names the option (as in `options.json`), the value and the allowed range
    /// ([`crate::bounds`]).
    pub fn validate(&self) -> Result<(), OptionError> {
        bounds::widths(
            "actor_hidden",
            &self.actor_hidden,
            bounds::MAX_ACTOR_HIDDEN_LAYERS,
        )?;
        bounds::widths(
            "critic_hidden",
            &self.critic_hidden,
            bounds::MAX_CRITIC_HIDDEN_LAYERS,
        )?;
        if self.critic_topology == CriticTopology::Matlab && self.critic_hidden.len() != 2 {
            return Err(OptionError::new(
                "critic_hidden",
                format!("{:?}", self.critic_hidden),
                "two hidden widths [h1, h2] with the matlab critic topology",
            ));
        }
        bounds::count("num_critics", self.num_critics, 1, 2)?;
        bounds::real("discount_factor", self.discount_factor, 0.0, 1.0)?;
        bounds::capped(
            "experience_buffer_length",
            self.experience_buffer_length,
            1,
            bounds::MAX_BUFFER_LENGTH,
            "a full buffer must fit in memory",
        )?;
        bounds::capped(
            "mini_batch_size",
            self.mini_batch_size,
            1,
            bounds::MAX_BATCH.min(self.experience_buffer_length),
            "at most the buffer length and 65536",
        )?;
        bounds::real("target_smooth_factor", self.target_smooth_factor, 0.0, 1.0)?;
        bounds::count(
            "target_update_frequency",
            self.target_update_frequency,
            1,
            usize::MAX,
        )?;
        bounds::count(
            "policy_update_frequency",
            self.policy_update_frequency,
            1,
            usize::MAX,
        )?;
        // Actions live in [-1, 1]: a smoothing std or clip beyond 10 action ranges means nothing.
        bounds::real("target_policy_noise", self.target_policy_noise, 0.0, 10.0)?;
        bounds::real("target_noise_clip", self.target_noise_clip, 0.0, 10.0)?;
        self.exploration.validate()?;
        for (name, o) in [
            ("actor_optimizer", &self.actor_optimizer),
            ("critic_optimizer", &self.critic_optimizer),
        ] {
            o.validate(name)?;
        }
        self.precision.check_available()?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ddpg_is_td3_configured_down() {
        for preset in [
            Preset::MatlabBiped,
            Preset::Sb3,
            Preset::Zoo,
            Preset::Rltools,
        ] {
            let ddpg = Td3Options::preset(preset, Algorithm::Ddpg);
            let td3 = Td3Options::preset(preset, Algorithm::Td3);
            assert_eq!(ddpg.num_critics, 1);
            assert_eq!(td3.num_critics, 2);
            assert_eq!(ddpg.policy_update_frequency, 1);
            assert_eq!(ddpg.target_policy_noise, 0.0);
            assert_eq!(ddpg.actor_hidden, td3.actor_hidden);
            assert!(ddpg.validate().is_ok() && td3.validate().is_ok());
        }
    }

    #[test]
    fn matlab_preset_carries_the_biped_examples_settings() {
        let o = Td3Options::preset(Preset::MatlabBiped, Algorithm::Td3);
        assert_eq!(o.critic_optimizer.l2_regularization, 2e-4);
        assert_eq!(o.actor_optimizer.l2_regularization, 1e-5);
        assert_eq!(o.critic_optimizer.gradient_threshold, 1.0);
        assert_eq!(o.mini_batch_size, 256);
        assert_eq!(o.experience_buffer_length, 1_000_000);
        assert!(
            matches!(o.exploration, NoiseOptions::OrnsteinUhlenbeck { theta, std, .. } if theta == 1.0 && std == 0.1)
        );
    }

    #[test]
    fn invalid_options_name_the_field() {
        let mut o = Td3Options::preset(Preset::Sb3, Algorithm::Td3);
        o.mini_batch_size = 0;
        assert_eq!(o.validate().unwrap_err().option, "mini_batch_size");
        let mut o = Td3Options::preset(Preset::MatlabBiped, Algorithm::Td3);
        o.critic_hidden = vec![64];
        assert!(
            o.validate()
                .unwrap_err()
                .to_string()
                .contains("matlab critic")
        );
    }
}
