//! rlfc on the PC: plants, training, evaluation, reports and export.
//!
//! Data flows one way: a [`plant`] is learned by an [`agent`] in the [`train`] loop; the trained
//! actor is exported by [`deploy`] as a policy file (the format of `rlfc_core::policy`), run on
//! the simulated board or under QEMU through `rlfc-firmware-sim`, and checked there against the
//! host ([`deploy::hil`]) and across plant variations ([`robustness`]). The binary `rlfc` is a
//! thin layer over this library: [`cli`] parses arguments, calls the modules below and prints.
//!
//! Plants and learning:
//! - [`plant`]: the `Env` interface, the plant registry ([`plant::PlantKind`]: one match arm per
//!   plant, used by `rlfc train`, `eval`, `render`, `hil` and `robustness` alike), the pendulum,
//!   the rapier2d biped and its variations (pushes, bias, delay, domain randomization).
//! - [`agent`]: TD3, and DDPG as TD3 configured down, with MATLAB's options.
//! - [`nn`]: batched MLPs over one GEMM, Adam, and the AMX bf16 kernels.
//! - [`replay`], [`noise`]: the replay buffer and the exploration noise.
//! - [`train`]: the training loop with `rlTrainingOptions` semantics, its run files and resume.
//! - [`tabular`]: finite MDPs from spec files, Tasks 1-12 of the homework, on `rlfc_core::tabular`.
//!
//! From actor to device:
//! - [`deploy`]: policy files from trained layers, quantization to fixed point, runtime-sized
//!   inference, and the HIL runs on the simulated MCU board or QEMU's Cortex-M4F.
//! - [`robustness`]: walk rates of policy files over plant variations, with margins.
//! - [`study`]: Task 13, DDPG vs TD3 on the biped over seeds and checkpoints, its export and
//!   report; [`homework`]: `rlfc homework`, Tasks 1-13 in one folder.
//!
//! Shared plumbing: [`bounds`] (every numeric option's range), [`io`] (atomic writes),
//! [`plot`] (PNG/SVG charts), [`progress`] (progress bars and log lines), [`machine`] (the CPU
//! beside every speed figure).

pub mod agent;
pub mod bounds;
pub mod cli;
pub mod deploy;
pub mod homework;
pub mod io;
pub mod machine;
pub mod nn;
pub mod noise;
pub mod plant;
pub mod plot;
pub mod progress;
pub mod replay;
pub mod robustness;
pub mod study;
pub mod tabular;
pub mod train;
