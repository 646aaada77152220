//! A policy file as the host-native board's controller: the same core kernels as the
//! firmware's typed actor (`Policy::forward_dyn`, "same kernels and bits"), with the sizes
//! checked at run time.

use rlfc_core::control::Controller;
use rlfc_core::policy::{NumberFormat, Policy, PolicyError, Scratch};

/// A validated policy file driving an `OBS -> ACT` control loop.
pub struct PolicyController<const OBS: usize, const ACT: usize> {
    policy: Policy<'static>,
    f32: Vec<f32>,
    i8: Vec<i8>,
    i16: Vec<i16>,
    i32: Vec<i32>,
}

/// The policy file could not drive the loop.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PolicyControllerError {
    /// The file failed a check of `Policy::decode`.
    #[error("policy file: {0}")]
    Policy(#[from] PolicyError),
    /// Its sizes are not the plant's.
    #[error("the policy is {obs} -> {act}, the plant {plant_obs} -> {plant_act}")]
    Sizes {
        /// The policy's observations.
        obs: usize,
        /// The policy's actions.
        act: usize,
        /// The plant's observations.
        plant_obs: usize,
        /// The plant's actions.
        plant_act: usize,
    },
}

impl<const OBS: usize, const ACT: usize> PolicyController<OBS, ACT> {
    /// Checks `bytes` (every check, CRC included) and its sizes against `OBS` and `ACT`. The
    /// bytes are kept for the life of the process (a controller lives as long as a session).
    pub fn new(bytes: Vec<u8>) -> Result<Self, PolicyControllerError> {
        let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        let policy = Policy::decode(bytes)?;
        if policy.observations() != OBS || policy.actions() != ACT {
            return Err(PolicyControllerError::Sizes {
                obs: policy.observations(),
                act: policy.actions(),
                plant_obs: OBS,
                plant_act: ACT,
            });
        }
        let need = policy.scratch_len();
        Ok(Self {
            f32: vec![0.0; need.f32],
            i8: vec![0; need.i8],
            i16: vec![0; need.i16],
            i32: vec![0; need.i32],
            policy,
        })
    }

    /// Whether the policy computes in fixed point.
    pub fn fixed_point(&self) -> bool {
        self.policy.format() != NumberFormat::F32
    }

    /// The decoded policy.
    pub fn policy(&self) -> &Policy<'static> {
        &self.policy
    }
}

impl<const OBS: usize, const ACT: usize> Controller<OBS, ACT> for PolicyController<OBS, ACT> {
    fn act(&mut self, obs: &[f32; OBS], action: &mut [f32; ACT]) {
        let scratch = Scratch {
            f32: &mut self.f32,
            i8: &mut self.i8,
            i16: &mut self.i16,
            i32: &mut self.i32,
        };
        // The sizes and buffers were checked in `new`: this cannot fail. Should it, the
        // action is NaN and the control loop answers with its safe action.
        if self.policy.forward_dyn(obs, action, scratch).is_err() {
            *action = [f32::NAN; ACT];
        }
    }
}
