//! Actor inference on the device: the policy file, its dense layers in each number format, and
//! actors whose layer sizes are const generics.
//!
//! ```text
//! bytes in flash --Policy::decode--> Policy<'_> --Actor2::<L, OBS, H1, H2, ACT>::new--> actor
//! actor.forward(&obs, &mut action)        // RAM: activations only, weights read in place
//! ```
//!
//! - [`format`]: the file layout, [`Policy::decode`] (every check, never a panic) and
//!   [`encode`] (used by the host builder); [`NumberFormat`].
//! - [`layer`]: what every format's layer type implements ([`Layer`]: byte layout, checks,
//!   kernels), the block and panel layout rules, the fixed-point quantization record.
//! - One file per number format, each a [`Layer`]: [`float32`] ([`DenseF32`], `libm::tanhf`,
//!   documented summation order), [`int8`] ([`DenseInt8`], CMSIS-NN's s8 requantization),
//!   [`int16`] ([`DenseInt16`]: int16 activations with int8 or int16 weights, CMSIS-NN's s16
//!   conventions; int16 weights are the fixed-point format that meets the 1 % bound), [`int32`]
//!   ([`DenseInt32`]: int32 activations with 2- to 16-bit packed weights, for steep trained
//!   actors and for large actors in small flash). Their inner loops are `rlfc_dsp`'s.
//! - [`tanh`]: the fixed-point table tanh of the integer formats.
//! - [`scaling`]: input normalization and action scaling (f32, every format).
//! - [`actor`]: [`Actor1`], [`Actor2`], [`Actor3`] (1 to 3 hidden layers, generic over the
//!   layer type), and the runtime-sized [`Policy::forward_dyn`].
//! - [`upgrade`]: format-1 files rewritten in format 2.
//! - [`probe`]: deterministic probe observations, the same on the device and the host.
//! - [`error`]: the error type, [`PolicyError`].

pub mod actor;
pub mod error;
pub mod float32;
pub mod format;
pub mod int16;
pub mod int32;
pub mod int8;
pub mod layer;
pub mod probe;
pub mod scaling;
pub mod tanh;
pub mod upgrade;

pub use actor::{Actor1, Actor2, Actor3, Buffers};
pub use error::{Dim, HeaderField, NameList, PolicyError, QuantFault, Section};
pub use float32::DenseF32;
pub use format::{
    Activation, CRC_BYTES, Header, LayerDesc, MAGIC, MAX_LAYERS, MAX_WIDTH, Metadata, NumberFormat,
    Policy, VERSION, crc32, encode,
};
pub use int8::DenseInt8;
pub use int16::{DenseInt16, WeightWidth};
pub use int32::DenseInt32;
pub use layer::{ChannelBounds, Layer, LayerQuant, SECTION_ALIGN};
pub use scaling::{ActionScaling, Normalization};
pub use upgrade::{load, upgrade, upgraded_len};
