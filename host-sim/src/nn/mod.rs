//! Trainable networks for DDPG and TD3: batched MLPs over one GEMM, both critic topologies,
//! MATLAB's initialisation, and Adam with MATLAB's gradient clipping and L2 regularization.

pub mod adam;
#[cfg(target_arch = "x86_64")]
pub mod amx;
#[cfg(not(target_arch = "x86_64"))]
#[path = "amx_none.rs"]
pub mod amx;
pub mod gemm;
pub mod mlp;

pub use adam::{Adam, AdamOptions};
pub use mlp::{Activation, Dense, Init, Mlp, MlpSpec, Side, SideSpec, Tape};
