//! The binary run files' formats and how each older one is read.
//!
//! A file is an 8-byte magic plus a postcard body. postcard stores struct fields one after the
//! other without names, so a field added to a serialized struct changes the layout: each such
//! change gets a new magic, and the older layouts below stay readable.
//!
//! | format | magic (resume state, agent) | added |
//! |---|---|---|
//! | 1 | `RLFCRES1`, `RLFCAGT1` | |
//! | 2 | `RLFCRES2`, `RLFCAGT2` | `Td3Options::precision` (format 1 reads as f32) |
//! | 3 | `RLFCRES3`, `RLFCAGT3` | `RunConfig::randomize` (formats 1 and 2 read as none) |

use serde::Deserialize;

use super::{EpisodeStats, LoopState, RunConfig, RunRng};
use crate::agent::{
    ActorObjective, Algorithm, CriticLoss, CriticTopology, Preset, Td3Options, Td3State,
};
use crate::nn::gemm::Precision;
use crate::nn::{AdamOptions, Init};
use crate::noise::{Noise, NoiseOptions};
use crate::plant::{PlantKind, Randomization};
use crate::replay::ReplayBuffer;

/// The current format's magic of a resume state.
pub(super) const RESUME_MAGIC: &[u8; 8] = b"RLFCRES3";
/// The current format's magic of an agent file.
pub(super) const AGENT_MAGIC: &[u8; 8] = b"RLFCAGT3";

/// A format a run file can be in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Format {
    /// Before `Td3Options::precision`.
    V1,
    /// Before `RunConfig::randomize`.
    V2,
    /// The current one.
    V3,
}

/// The kinds of binary run file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Kind {
    /// `resume/state.bin`.
    Resume,
    /// `agent.bin`.
    Agent,
}

impl Format {
    /// The format whose magic starts `bytes`, and the body after it.
    pub(super) fn detect(bytes: &[u8], kind: Kind) -> Option<(Format, &[u8])> {
        let magics: [(&[u8; 8], Format); 3] = match kind {
            Kind::Resume => [
                (b"RLFCRES1", Format::V1),
                (b"RLFCRES2", Format::V2),
                (RESUME_MAGIC, Format::V3),
            ],
            Kind::Agent => [
                (b"RLFCAGT1", Format::V1),
                (b"RLFCAGT2", Format::V2),
                (AGENT_MAGIC, Format::V3),
            ],
        };
        magics
            .iter()
            .find_map(|(magic, f)| bytes.strip_prefix(magic.as_slice()).map(|b| (*f, b)))
    }
}

/// [`super::AgentFile`] with the configuration of any format.
#[derive(Deserialize)]
pub(super) struct AgentFileOf<C> {
    pub config: C,
    pub obs_dim: usize,
    pub act_dim: usize,
    pub agent: Td3State,
}

/// [`LoopState`] with the configuration of any format.
#[derive(Deserialize)]
pub(super) struct LoopStateOf<C> {
    config: C,
    agent: Td3State,
    noise: Noise,
    rng: RunRng,
    stats: Vec<EpisodeStats>,
    total_steps: u64,
    replay: Option<ReplayBuffer>,
}

impl<C: Into<RunConfig>> LoopStateOf<C> {
    pub(super) fn current(self) -> LoopState {
        LoopState {
            config: self.config.into(),
            agent: self.agent,
            noise: self.noise,
            rng: self.rng,
            stats: self.stats,
            total_steps: self.total_steps,
            replay: self.replay,
        }
    }
}

/// [`RunConfig`] as formats 1 (with `A` = [`Td3OptionsV1`]) and 2 (`A` = [`Td3Options`])
/// stored it: without the randomization.
#[derive(Deserialize)]
pub(super) struct RunConfigV2<A> {
    env: PlantKind,
    algorithm: Algorithm,
    preset: Preset,
    agent: A,
    train: super::TrainOptions,
}

impl<A: Into<Td3Options>> From<RunConfigV2<A>> for RunConfig {
    fn from(c: RunConfigV2<A>) -> Self {
        RunConfig {
            env: c.env,
            algorithm: c.algorithm,
            preset: c.preset,
            agent: c.agent.into(),
            train: c.train,
            randomize: Randomization::default(),
        }
    }
}

/// [`Td3Options`] as format 1 stored it: without `precision`, i.e. f32.
#[derive(Deserialize)]
pub(super) struct Td3OptionsV1 {
    algorithm: Algorithm,
    actor_hidden: Vec<usize>,
    critic_hidden: Vec<usize>,
    critic_topology: CriticTopology,
    init: Init,
    num_critics: usize,
    discount_factor: f32,
    mini_batch_size: usize,
    experience_buffer_length: usize,
    target_smooth_factor: f32,
    target_update_frequency: usize,
    policy_update_frequency: usize,
    target_policy_noise: f32,
    target_noise_clip: f32,
    exploration: NoiseOptions,
    actor_optimizer: AdamOptions,
    critic_optimizer: AdamOptions,
    critic_loss: CriticLoss,
    actor_objective: ActorObjective,
}

impl From<Td3OptionsV1> for Td3Options {
    fn from(o: Td3OptionsV1) -> Self {
        Td3Options {
            algorithm: o.algorithm,
            actor_hidden: o.actor_hidden,
            critic_hidden: o.critic_hidden,
            critic_topology: o.critic_topology,
            init: o.init,
            num_critics: o.num_critics,
            discount_factor: o.discount_factor,
            mini_batch_size: o.mini_batch_size,
            experience_buffer_length: o.experience_buffer_length,
            target_smooth_factor: o.target_smooth_factor,
            target_update_frequency: o.target_update_frequency,
            policy_update_frequency: o.policy_update_frequency,
            target_policy_noise: o.target_policy_noise,
            target_noise_clip: o.target_noise_clip,
            exploration: o.exploration,
            actor_optimizer: o.actor_optimizer,
            critic_optimizer: o.critic_optimizer,
            critic_loss: o.critic_loss,
            actor_objective: o.actor_objective,
            precision: Precision::F32,
        }
    }
}

/// Decodes a resume state body of `format`.
pub(super) fn resume(format: Format, body: &[u8]) -> Result<LoopState, postcard::Error> {
    Ok(match format {
        Format::V1 => {
            postcard::from_bytes::<LoopStateOf<RunConfigV2<Td3OptionsV1>>>(body)?.current()
        }
        Format::V2 => postcard::from_bytes::<LoopStateOf<RunConfigV2<Td3Options>>>(body)?.current(),
        Format::V3 => postcard::from_bytes::<LoopState>(body)?,
    })
}

/// Decodes an agent file body of `format`.
pub(super) fn agent(format: Format, body: &[u8]) -> Result<super::AgentFile, postcard::Error> {
    fn current<C: Into<RunConfig>>(f: AgentFileOf<C>) -> super::AgentFile {
        super::AgentFile {
            config: f.config.into(),
            obs_dim: f.obs_dim,
            act_dim: f.act_dim,
            agent: f.agent,
        }
    }
    Ok(match format {
        Format::V1 => current(postcard::from_bytes::<
            AgentFileOf<RunConfigV2<Td3OptionsV1>>,
        >(body)?),
        Format::V2 => current(postcard::from_bytes::<AgentFileOf<RunConfigV2<Td3Options>>>(body)?),
        Format::V3 => postcard::from_bytes(body)?,
    })
}
