//! Actor-critic agents: TD3 and DDPG (a configuration of TD3), with MATLAB's options.

pub mod options;
pub mod td3;

pub use options::{ActorObjective, Algorithm, CriticLoss, CriticTopology, Preset, Td3Options};
pub use td3::{CriticState, Td3, Td3State, UpdateInfo};
