//! Actor inference on the device: the policy file, f32 and fixed-point dense layers, and
//! actors whose layer sizes are const generics.
//!
//! ```text
//! bytes in flash --Policy::decode--> Policy<'_> --Actor2::<OBS, H1, H2, ACT>::new--> actor
//! actor.forward(&obs, &mut action)        // RAM: activations only, weights read in place
//! ```
//!
//! - [`format`]: the file layout, [`Policy::decode`] (every check, never a panic) and
//!   [`encode`] (used by the host builder).
//! - [`dense`]: f32 kernels (`libm::tanhf`, documented summation order).
//! - [`quant`]: int8 kernels with CMSIS-NN's requantization and a table tanh.
//! - [`quant16`]: int16-activation kernels (int8 or int16 weights, CMSIS-NN's s16
//!   conventions); int16 weights are the fixed-point format that meets the 1 % bound.
//! - [`quant32`]: int32-activation kernels with 2- to 16-bit packed weights: the format for
//!   steep trained actors and for large actors in small flash.
//! - [`actor`]: [`Actor1`], [`Actor2`], [`Actor3`] (1 to 3 hidden layers), and the
//!   runtime-sized [`Policy::forward_dyn`].
//! - [`probe`]: deterministic probe observations, the same on the device and the host.
//! - [`error`]: the error type, [`PolicyError`].

pub mod actor;
pub mod dense;
pub mod error;
pub mod format;
mod le;
pub mod probe;
pub mod quant;
pub mod quant16;
pub mod quant32;

pub use actor::{Actor1, Actor2, Actor3, Scratch, ScratchLen};
pub use dense::{ActionScaling, DenseF32, Normalization};
pub use error::{Dim, HeaderField, NameList, PolicyError, QuantFault, Section};
pub use format::{
    Activation, CRC_BYTES, Header, LayerDesc, MAGIC, MAX_LAYERS, MAX_WIDTH, Metadata, NumberFormat,
    Policy, VERSION, crc32, encode,
};
pub use quant::{DenseQ8, LayerQuant};
pub use quant16::{DenseQ16, WeightWidth};
pub use quant32::DenseQ32;
