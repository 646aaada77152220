//! Errors of building, quantizing and loading policy files on the host.

use rlfc_core::policy::PolicyError;

/// Why a policy could not be built, quantized, loaded or run.
#[derive(Debug, thiserror::Error)]
pub enum PolicyBuildError {
    /// The core format rejected the file or the header (see the message).
    #[error(transparent)]
    Format(#[from] PolicyError),
    /// A layer's weights or biases have the wrong length, or layers do not chain.
    #[error("layer {layer}: {what}")]
    LayerShape {
        /// Layer index (0 = first dense layer).
        layer: usize,
        /// What is wrong.
        what: String,
    },
    /// A normalization or scaling vector has the wrong length.
    #[error("{what} has {found} values, {expected} expected (or none for the default)")]
    VectorLength {
        /// Which vector.
        what: &'static str,
        /// Values needed.
        expected: usize,
        /// Values given.
        found: usize,
    },
    /// A parameter is NaN or infinite.
    #[error("non-finite value in {what} at index {index}")]
    NonFinite {
        /// Where.
        what: String,
        /// Index inside it.
        index: usize,
    },
    /// A name is empty or contains a newline (names are stored joined by newlines).
    #[error("{what} name {index} ({name:?}) is empty or contains a newline")]
    BadName {
        /// Which list.
        what: &'static str,
        /// Index in the list.
        index: usize,
        /// The name.
        name: String,
    },
    /// An observation row has the wrong number of values.
    #[error("observation {row} has {found} values, the policy takes {expected}")]
    ObservationLength {
        /// Row index.
        row: usize,
        /// Values needed.
        expected: usize,
        /// Values given.
        found: usize,
    },
    /// Quantization needs at least one calibration observation.
    #[error("no calibration observations")]
    NoCalibration,
    /// The activation headroom is not a number of at least 1.
    #[error("headroom must be a number of at least 1, got {0}")]
    Headroom(f32),
    /// A quantized bias does not fit the format (a layer's scales are extreme).
    #[error("layer {layer} channel {channel}: quantized bias {value} exceeds the format's range")]
    BiasOverflow {
        /// Layer index.
        layer: usize,
        /// Output channel.
        channel: usize,
        /// The quantized bias.
        value: i64,
    },
    /// A requantization ratio is too large for the format (the layer's scales are extreme).
    #[error("layer {layer} channel {channel}: requantization ratio {ratio:e} is too large")]
    RatioOverflow {
        /// Layer index.
        layer: usize,
        /// Output channel.
        channel: usize,
        /// `s_in * s_w / s_target`.
        ratio: f64,
    },
    /// Quantization to a format that is not fixed point.
    #[error("{0} is not a fixed-point format (int8, int16x8, int16)")]
    NotFixedPoint(rlfc_core::policy::NumberFormat),
    /// The operation needs an f32 policy file.
    #[error("this operation needs an f32 policy file, the file is {0}")]
    NotF32(rlfc_core::policy::NumberFormat),
    /// Reading a file failed.
    #[error("reading {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The plant refused a call while observations were recorded.
    #[error("plant error: {0}")]
    Env(#[from] crate::plant::EnvError),
}
