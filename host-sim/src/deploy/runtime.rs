//! A policy file loaded on the host, with sizes known only at run time.

use std::path::Path;

use rlfc_core::policy::{NumberFormat, Policy};
use rlfc_firmware_sim::PolicyBytes;

use super::PolicyBuildError;

/// A validated policy file held in memory (in format 2, at an aligned address: a format-1 file is
/// rewritten when it is loaded); [`LoadedPolicy::forward`] runs it with the core kernels (the
/// same bits as the device).
#[derive(Clone, Debug)]
pub struct LoadedPolicy {
    bytes: PolicyBytes,
    observations: usize,
    actions: usize,
    format: NumberFormat,
}

/// Reads and validates a policy file (every check of [`Policy::decode`]).
pub fn load(path: &Path) -> Result<LoadedPolicy, PolicyBuildError> {
    let bytes = std::fs::read(path).map_err(|source| PolicyBuildError::Io {
        path: path.display().to_string(),
        source,
    })?;
    LoadedPolicy::from_bytes(bytes)
}

impl LoadedPolicy {
    /// Validates `bytes` (every check of [`Policy::decode`], after the upgrade of a format-1
    /// file) and keeps them.
    pub fn from_bytes(bytes: Vec<u8>) -> Result<Self, PolicyBuildError> {
        let bytes = PolicyBytes::new(&bytes)?;
        let policy = bytes.policy()?;
        let (observations, actions, format) =
            (policy.observations(), policy.actions(), policy.format());
        Ok(Self {
            bytes,
            observations,
            actions,
            format,
        })
    }

    /// The decoded view (cheap: re-reads the header; the CRC was checked at load).
    pub fn policy(&self) -> Result<Policy<'_>, PolicyBuildError> {
        Ok(self.bytes.policy()?)
    }

    /// The file's bytes (format 2).
    pub fn bytes(&self) -> &[u8] {
        self.bytes.bytes()
    }

    /// Observation count.
    pub fn observations(&self) -> usize {
        self.observations
    }

    /// Action count.
    pub fn actions(&self) -> usize {
        self.actions
    }

    /// Number format.
    pub fn format(&self) -> NumberFormat {
        self.format
    }

    /// Computes the action for one observation.
    pub fn forward(&self, obs: &[f32], action: &mut [f32]) -> Result<(), PolicyBuildError> {
        self.runner()?.forward(obs, action)
    }

    /// A runner that keeps its scratch buffers between forward passes (a control loop's).
    pub fn runner(&self) -> Result<PolicyRunner<'_>, PolicyBuildError> {
        let policy = self.policy()?;
        let scratch = vec![0u32; policy.scratch_words()];
        Ok(PolicyRunner { policy, scratch })
    }

    /// The observations this policy sees when it drives `env`, episode after episode from
    /// seed `first_seed` (each to its end or the plant's step limit), until at least `rows` are
    /// recorded; row-major. Calibration and held-out sets for quantization.
    pub fn record_observations(
        &self,
        env: &mut dyn crate::plant::Env,
        first_seed: u64,
        rows: usize,
    ) -> Result<Vec<f32>, PolicyBuildError> {
        let spec = env.spec().clone();
        let (mut obs, mut action) = (vec![0.0; spec.obs_dim()], vec![0.0; spec.act_dim()]);
        let mut out = Vec::new();
        let mut seed = first_seed;
        while out.len() < rows * spec.obs_dim() {
            env.reset(seed, &mut obs)?;
            for _ in 0..spec.max_steps {
                out.extend_from_slice(&obs);
                self.forward(&obs, &mut action)?;
                if env.step(&action, &mut obs)?.done() {
                    break;
                }
            }
            seed += 1;
        }
        Ok(out)
    }

    /// Actions for many observations (`obs` row-major, `observations()` per row), returned
    /// row-major, `actions()` per row.
    pub fn forward_batch(&self, obs: &[f32]) -> Result<Vec<f32>, PolicyBuildError> {
        let policy = self.policy()?;
        let mut scratch = vec![0u32; policy.scratch_words()];
        if !obs.len().is_multiple_of(self.observations) {
            return Err(PolicyBuildError::ObservationLength {
                row: obs.len() / self.observations,
                expected: self.observations,
                found: obs.len() % self.observations,
            });
        }
        let rows = obs.len() / self.observations;
        let mut out = vec![0.0f32; rows * self.actions];
        for (o, a) in obs
            .chunks_exact(self.observations)
            .zip(out.chunks_exact_mut(self.actions))
        {
            policy.forward_dyn(o, a, &mut scratch)?;
        }
        Ok(out)
    }
}

/// A [`LoadedPolicy`] with its scratch buffer: forward passes without allocating.
pub struct PolicyRunner<'a> {
    policy: Policy<'a>,
    scratch: Vec<u32>,
}

impl PolicyRunner<'_> {
    /// Computes the action for one observation.
    pub fn forward(&mut self, obs: &[f32], action: &mut [f32]) -> Result<(), PolicyBuildError> {
        self.policy.forward_dyn(obs, action, &mut self.scratch)?;
        Ok(())
    }
}

impl crate::train::Actor for PolicyRunner<'_> {
    type Error = PolicyBuildError;

    fn act(&mut self, obs: &[f32], action: &mut [f32]) -> Result<(), PolicyBuildError> {
        self.forward(obs, action)
    }
}
