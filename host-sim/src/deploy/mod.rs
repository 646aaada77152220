//! Policy files on the host: build them from plain f32 layers, quantize them to fixed point, load
//! and run them with runtime sizes, compare forward passes.
//!
//! - [`desc`], [`ActorDesc`] / [`DenseLayer`] (plain data the trainer fills) and
//!   [`encode_f32`].
//! - [`quantize`](mod@quantize): [`quantize()`](quantize::quantize) with calibration, per-layer
//!   scales and the measured action error.
//! - [`runtime`], [`load`], [`LoadedPolicy`] (runtime-sized forward on the core kernels).
//! - [`gptq`], weight rounding with error feedback on calibration inputs.
//! - [`parity`], [`compare_forward`] (hook for the trainer's own forward pass).
//! - [`random`], seeded random actors and observations.

pub mod desc;
pub mod error;
pub mod gptq;
pub mod hil;
pub mod parity;
pub mod quantize;
pub mod random;
pub mod runtime;

pub use desc::{ActorDesc, ActorMetadata, DenseLayer, encode_f32};
pub use error::PolicyBuildError;
pub use parity::{Parity, compare_forward, ulp_distance};
pub use quantize::{
    ErrorStats, LayerScales, QuantizeOptions, Quantized, measure_error, quantize,
    quantize_and_measure,
};
pub use random::{InitStyle, random_actor, random_observations};
pub use runtime::{LoadedPolicy, PolicyRunner, load};
