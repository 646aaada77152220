//! The policy file: a postcard header, a little-endian parameter block, a CRC32.
//!
//! ```text
//! "RLFP" | version (varint u16) | Header (postcard) | parameter block | CRC32 (u32 LE)
//! ```
//!
//! The CRC is CRC-32/ISO-HDLC (the zlib/PNG CRC: polynomial 0x04C11DB7 reflected, init and
//! final xor 0xFFFFFFFF) over every byte before it. `docs/policy-format.md` gives the layout
//! byte by byte. [`Policy::decode`] borrows the file: the header's strings and the parameter
//! block stay where they are (flash, on a device), nothing is copied.

use serde::{Deserialize, Serialize};

use super::dense::{ActionScaling, DenseF32, Normalization};
use super::error::{HeaderField, NameList, PolicyError, QuantFault, Section};
use super::le::first_non_finite;
use super::quant::{DenseQ8, LayerQuant, MAX_BIAS, TANH_HIDDEN_OUTPUT_SCALE, TANH_OUTPUT_SCALE};
use super::quant16::{self, DenseQ16, WeightWidth};
use super::quant32::{self, DenseQ32, MAX_WEIGHT_BITS, MIN_WEIGHT_BITS, packed_bytes};

/// The first four bytes of every policy file.
pub const MAGIC: [u8; 4] = *b"RLFP";
/// The format version this build writes and reads.
pub const VERSION: u16 = 1;
/// Most dense layers in a file (three hidden layers and the output layer).
pub const MAX_LAYERS: usize = 4;
/// Widest layer (inputs or outputs) in a file.
pub const MAX_WIDTH: u32 = 4096;
/// Bytes of the CRC32 at the end of the file.
pub const CRC_BYTES: usize = 4;

const CRC32: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);

/// CRC-32/ISO-HDLC of `bytes` (the checksum stored at the end of a policy file).
pub fn crc32(bytes: &[u8]) -> u32 {
    CRC32.checksum(bytes)
}

/// How the parameters are stored. Wire tag: 0 = `F32`, 1 = `Int8`, 2 = `Int16x8`,
/// 3 = `Int16`, 4 = `Int32` (followed by its `weight_bits`, one byte).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum NumberFormat {
    /// IEEE-754 single precision, little-endian.
    F32,
    /// int8 weights and activations, i32 biases, per-channel Q31 multiplier and shift
    /// (CMSIS-NN s8).
    Int8,
    /// int8 weights, int16 activations, i64 biases, per-channel Q31 multiplier and shift
    /// (CMSIS-NN s16, TFLite 16x8).
    Int16x8,
    /// int16 weights and activations, i64 biases, per-channel Q31 multiplier and shift.
    Int16,
    /// int32 activations, `weight_bits`-bit packed weights (2 to 16), i64 biases, per-channel
    /// Q31 multiplier and shift ([`quant32`](super::quant32)).
    Int32 {
        /// Bits per weight code, the same in every layer.
        weight_bits: u8,
    },
}

impl NumberFormat {
    /// The weight width of a format with int16 activations (`None` for `F32` and `Int8`).
    pub const fn q16_weights(self) -> Option<WeightWidth> {
        match self {
            Self::Int16x8 => Some(WeightWidth::I8),
            Self::Int16 => Some(WeightWidth::I16),
            Self::F32 | Self::Int8 | Self::Int32 { .. } => None,
        }
    }

    /// The weight bits of an `Int32` format (`None` for the others).
    pub const fn q32_weight_bits(self) -> Option<u8> {
        match self {
            Self::Int32 { weight_bits } => Some(weight_bits),
            _ => None,
        }
    }

    /// Whether a reader of this version supports the format (`Int32`'s weight bits in
    /// `[2, 16]`).
    pub const fn is_supported(self) -> bool {
        match self {
            Self::Int32 { weight_bits } => {
                weight_bits >= MIN_WEIGHT_BITS && weight_bits <= MAX_WEIGHT_BITS
            }
            _ => true,
        }
    }
}

impl core::fmt::Display for NumberFormat {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::F32 => "f32",
            Self::Int8 => "int8",
            Self::Int16x8 => "int16x8",
            Self::Int16 => "int16",
            Self::Int32 { weight_bits } => return write!(f, "int32w{weight_bits}"),
        })
    }
}

/// A layer's activation. Wire tag: 0 = `Identity`, 1 = `Relu`, 2 = `Tanh`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Activation {
    /// `y = x`.
    Identity,
    /// `y = max(x, 0)`.
    Relu,
    /// `y = tanh(x)`.
    Tanh,
}

impl core::fmt::Display for Activation {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::Identity => "identity",
            Self::Relu => "relu",
            Self::Tanh => "tanh",
        })
    }
}

/// One dense layer `y = act(W x + b)`: its sizes and activation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct LayerDesc {
    /// Input count (columns of `W`).
    pub inputs: u32,
    /// Output count (rows of `W`).
    pub outputs: u32,
    /// Applied to `W x + b`.
    pub activation: Activation,
}

impl LayerDesc {
    /// A layer description.
    pub const fn new(inputs: u32, outputs: u32, activation: Activation) -> Self {
        Self {
            inputs,
            outputs,
            activation,
        }
    }

    /// Bytes of this layer's parameters in `format`.
    ///
    /// f32: `4 * outputs * inputs` (weights) `+ 4 * outputs` (bias).
    /// int8: 16 (quantization record) `+ outputs * inputs` (weights) `+ 12 * outputs`
    /// (i32 bias, multiplier, shift).
    /// int16x8 / int16: 16 `+ w * outputs * inputs` (`w` = 1 or 2 bytes per weight)
    /// `+ 16 * outputs` (i64 bias, i32 multiplier, i32 shift).
    /// int32 with `b`-bit weights: 16 `+ ceil(b * outputs * inputs / 8) + 16 * outputs`.
    pub const fn param_bytes(&self, format: NumberFormat) -> u64 {
        let (i, o) = (self.inputs as u64, self.outputs as u64);
        let record = LayerQuant::BYTES as u64;
        match format {
            NumberFormat::F32 => 4 * (o * i + o),
            NumberFormat::Int8 => record + o * i + 12 * o,
            NumberFormat::Int16x8 => record + o * i + 16 * o,
            NumberFormat::Int16 => record + 2 * o * i + 16 * o,
            NumberFormat::Int32 { weight_bits } => {
                record + packed_bytes(o * i, weight_bits) + 16 * o
            }
        }
    }
}

/// Who made the policy. Strings are borrowed from the file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Metadata<'a> {
    /// Free-form policy name.
    pub name: &'a str,
    /// Training algorithm (e.g. `"td3"`, `"ddpg"`, or `""`).
    pub algorithm: &'a str,
    /// Training episodes.
    pub episodes: u64,
    /// Training seed.
    pub seed: u64,
    /// Observation names joined by `'\n'`, one per observation, or `""` for none.
    pub observation_names: &'a str,
    /// Action names joined by `'\n'`, one per action, or `""` for none.
    pub action_names: &'a str,
}

impl Metadata<'static> {
    /// Empty metadata: no name, no algorithm, zero episodes and seed, no names.
    pub const EMPTY: Self = Self {
        name: "",
        algorithm: "",
        episodes: 0,
        seed: 0,
        observation_names: "",
        action_names: "",
    };
}

impl<'a> Metadata<'a> {
    /// The observation names, in order (empty when the file has none).
    pub fn observation_names(&self) -> impl Iterator<Item = &'a str> {
        names(self.observation_names)
    }

    /// The action names, in order (empty when the file has none).
    pub fn action_names(&self) -> impl Iterator<Item = &'a str> {
        names(self.action_names)
    }
}

fn names(joined: &str) -> impl Iterator<Item = &str> {
    joined.split('\n').filter(move |_| !joined.is_empty())
}

fn name_count(joined: &str) -> u32 {
    if joined.is_empty() {
        0
    } else {
        joined.split('\n').count() as u32
    }
}

/// The header after the magic and the version, in wire order.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Header<'a> {
    /// How the parameters are stored.
    pub format: NumberFormat,
    /// The dense layers, input to output (postcard: a varint count, then each layer).
    #[serde(serialize_with = "serialize_layers")]
    pub layers: heapless::Vec<LayerDesc, MAX_LAYERS>,
    /// Length of the parameter block in bytes.
    pub param_bytes: u32,
    /// Who made the policy.
    pub metadata: Metadata<'a>,
}

fn serialize_layers<S: serde::Serializer>(
    layers: &heapless::Vec<LayerDesc, MAX_LAYERS>,
    serializer: S,
) -> Result<S::Ok, S::Error> {
    layers.as_slice().serialize(serializer)
}

impl<'a> Header<'a> {
    /// A header for `layers` in `format`, with the parameter-block length computed and the
    /// architecture validated (the same checks as decoding).
    pub fn new(
        format: NumberFormat,
        layers: &[LayerDesc],
        metadata: Metadata<'a>,
    ) -> Result<Self, PolicyError> {
        let found = layers.len() as u32;
        let layers =
            heapless::Vec::from_slice(layers).map_err(|_| PolicyError::LayerCount { found })?;
        let mut header = Self {
            format,
            layers,
            param_bytes: 0,
            metadata,
        };
        header.param_bytes = header.architecture_param_bytes()?;
        header.validate()?;
        Ok(header)
    }

    /// Observation count (inputs of the first layer).
    pub fn observations(&self) -> u32 {
        self.layers.first().map_or(0, |l| l.inputs)
    }

    /// Action count (outputs of the last layer).
    pub fn actions(&self) -> u32 {
        self.layers.last().map_or(0, |l| l.outputs)
    }

    /// The parameter-block length the architecture needs: input normalization (`8 * obs`),
    /// the layers in order, action scaling (`8 * act`).
    pub fn architecture_param_bytes(&self) -> Result<u32, PolicyError> {
        self.check_layers()?;
        let edges = 8 * (u64::from(self.observations()) + u64::from(self.actions()));
        let layers: u64 = self.layers.iter().map(|l| l.param_bytes(self.format)).sum();
        // Below 4 * 4 * (4096^2 + 4096) + edges < 2^32: cannot fail after check_layers.
        u32::try_from(edges + layers).map_err(|_| PolicyError::ParamLength {
            expected: u32::MAX,
            found: self.param_bytes,
        })
    }

    fn check_layers(&self) -> Result<(), PolicyError> {
        if !self.format.is_supported() {
            return Err(PolicyError::MalformedHeader {
                field: HeaderField::NumberFormat,
            });
        }
        let found = self.layers.len() as u32;
        if self.layers.is_empty() {
            return Err(PolicyError::LayerCount { found });
        }
        let mut previous: Option<u32> = None;
        for (index, layer) in self.layers.iter().enumerate() {
            let layer_index = index as u8;
            for width in [layer.inputs, layer.outputs] {
                if width == 0 || width > MAX_WIDTH {
                    return Err(PolicyError::LayerWidth {
                        layer: layer_index,
                        width,
                    });
                }
            }
            match previous {
                Some(previous_outputs) if previous_outputs != layer.inputs => {
                    return Err(PolicyError::LayerChain {
                        layer: layer_index,
                        inputs: layer.inputs,
                        previous_outputs,
                    });
                }
                _ => {}
            }
            previous = Some(layer.outputs);
        }
        Ok(())
    }

    /// Checks the architecture, the parameter-block length and the name counts.
    pub fn validate(&self) -> Result<(), PolicyError> {
        let expected = self.architecture_param_bytes()?;
        if expected != self.param_bytes {
            return Err(PolicyError::ParamLength {
                expected,
                found: self.param_bytes,
            });
        }
        let lists = [
            (
                NameList::Observations,
                self.metadata.observation_names,
                self.observations(),
            ),
            (
                NameList::Actions,
                self.metadata.action_names,
                self.actions(),
            ),
        ];
        for (list, joined, expected) in lists {
            let found = name_count(joined);
            if found != 0 && found != expected {
                return Err(PolicyError::NameCount {
                    list,
                    expected,
                    found,
                });
            }
        }
        Ok(())
    }

    /// An upper bound on the encoded header (magic and version included), for sizing buffers.
    pub fn max_encoded_len(&self) -> usize {
        let m = &self.metadata;
        let strings = [m.name, m.algorithm, m.observation_names, m.action_names];
        4 + 3
            + 2
            + 1
            + 11 * self.layers.len()
            + 5
            + 20
            + strings.iter().map(|s| 5 + s.len()).sum::<usize>()
    }
}

/// Writes a complete policy file (magic, version, header, `params`, CRC32) into `out` and
/// returns its length. `params` must be the parameter block the header describes.
///
/// The header is validated first; parameter values are not (the host builder decodes what it
/// wrote with [`Policy::decode`] for that).
pub fn encode(header: &Header<'_>, params: &[u8], out: &mut [u8]) -> Result<usize, PolicyError> {
    header.validate()?;
    if params.len() != header.param_bytes as usize {
        return Err(PolicyError::ParamLength {
            expected: header.param_bytes,
            found: params.len() as u32,
        });
    }
    let too_small = PolicyError::BufferTooSmall {
        needed: header.max_encoded_len() + params.len() + CRC_BYTES,
    };
    let header_len = postcard::to_slice(&(MAGIC, VERSION, header), out)
        .map_err(|_| too_small)?
        .len();
    let body_end = header_len + params.len();
    out.get_mut(header_len..body_end)
        .ok_or(too_small)?
        .copy_from_slice(params);
    let crc = crc32(out.get(..body_end).ok_or(too_small)?);
    out.get_mut(body_end..body_end + CRC_BYTES)
        .ok_or(too_small)?
        .copy_from_slice(&crc.to_le_bytes());
    Ok(body_end + CRC_BYTES)
}

/// A decoded policy file: the header and the parameter block, both borrowed from the file.
#[derive(Clone, Debug)]
pub struct Policy<'a> {
    header: Header<'a>,
    header_len: usize,
    params: &'a [u8],
}

impl<'a> Policy<'a> {
    /// Decodes and validates a policy file, borrowing it (no copy).
    ///
    /// Checks, in order: magic, version, header (postcard, architecture, parameter length,
    /// name counts), total length (truncated or trailing bytes), CRC32, then every parameter:
    /// f32 values finite; int8 layers' scales, zero points, multipliers, shifts and biases in
    /// range and chained. Each failure is a specific [`PolicyError`].
    pub fn decode(bytes: &'a [u8]) -> Result<Self, PolicyError> {
        let policy = Self::decode_unverified(bytes)?;
        let body_end = policy.header_len + policy.params.len();
        let stored = bytes
            .get(body_end..body_end + CRC_BYTES)
            .map_or(0, super::le::i32_at) as u32;
        let computed = crc32(bytes.get(..body_end).unwrap_or_default());
        if stored != computed {
            return Err(PolicyError::Crc { stored, computed });
        }
        policy.check_params()?;
        Ok(policy)
    }

    /// Decodes the header and checks the lengths, but neither the CRC nor the parameter
    /// values: for bytes that already passed [`Policy::decode`] (re-parsing is cheap, the CRC
    /// over a large block is not). Never panics on any input; inference on an unverified
    /// policy is memory-safe but may be meaningless.
    pub fn decode_unverified(bytes: &'a [u8]) -> Result<Self, PolicyError> {
        let (header, header_len) = decode_header(bytes)?;
        let body_end = header_len + header.param_bytes as usize;
        let expected = body_end + CRC_BYTES;
        let found = bytes.len();
        if found < expected {
            return Err(PolicyError::Truncated { expected, found });
        }
        if found > expected {
            return Err(PolicyError::TrailingBytes { expected, found });
        }
        let params = bytes
            .get(header_len..body_end)
            .ok_or(PolicyError::Truncated { expected, found })?;
        Ok(Self {
            header,
            header_len,
            params,
        })
    }

    /// The header.
    pub fn header(&self) -> &Header<'a> {
        &self.header
    }

    /// Bytes of magic, version and header (where the parameter block starts).
    pub fn header_len(&self) -> usize {
        self.header_len
    }

    /// The parameter block.
    pub fn params(&self) -> &'a [u8] {
        self.params
    }

    /// How the parameters are stored.
    pub fn format(&self) -> NumberFormat {
        self.header.format
    }

    /// The dense layers' descriptions.
    pub fn layers(&self) -> &[LayerDesc] {
        &self.header.layers
    }

    /// Observation count.
    pub fn observations(&self) -> usize {
        self.header.observations() as usize
    }

    /// Action count.
    pub fn actions(&self) -> usize {
        self.header.actions() as usize
    }

    /// Width of the widest layer output (for sizing runtime buffers).
    pub fn max_width(&self) -> usize {
        self.layers()
            .iter()
            .map(|l| l.outputs as usize)
            .max()
            .unwrap_or(0)
    }

    fn section(&self, start: usize, len: usize) -> &'a [u8] {
        self.params.get(start..start + len).unwrap_or_default()
    }

    /// Input normalization (the first `8 * obs` bytes of the block).
    pub fn normalization(&self) -> Normalization<'a> {
        let n = 4 * self.observations();
        Normalization::new(self.section(0, n), self.section(n, n))
    }

    /// Action scaling (the last `8 * act` bytes of the block).
    pub fn action_scaling(&self) -> ActionScaling<'a> {
        let n = 4 * self.actions();
        let start = self.params.len().saturating_sub(2 * n);
        ActionScaling::new(self.section(start, n), self.section(start + n, n))
    }

    /// Layer `index`'s description and parameter bytes.
    fn layer_block(&self, index: usize) -> Option<(LayerDesc, &'a [u8])> {
        let desc = *self.layers().get(index)?;
        let before: u64 = self
            .layers()
            .get(..index)?
            .iter()
            .map(|l| l.param_bytes(self.format()))
            .sum();
        let start = 8 * self.observations() + before as usize;
        let len = desc.param_bytes(self.format()) as usize;
        Some((desc, self.params.get(start..start + len)?))
    }

    /// Layer `index` of an f32 policy (`None` for an int8 policy or past the last layer).
    pub fn dense_f32(&self, index: usize) -> Option<DenseF32<'a>> {
        if self.format() != NumberFormat::F32 {
            return None;
        }
        let (desc, block) = self.layer_block(index)?;
        let (weights, bias) = block.split_at_checked(4 * (desc.inputs * desc.outputs) as usize)?;
        Some(DenseF32::new(desc, weights, bias))
    }

    /// Layer `index` of an int8 policy (`None` for an f32 policy or past the last layer).
    pub fn dense_q8(&self, index: usize) -> Option<DenseQ8<'a>> {
        if self.format() != NumberFormat::Int8 {
            return None;
        }
        let (desc, block) = self.layer_block(index)?;
        let (quant, rest) = block.split_at_checked(LayerQuant::BYTES)?;
        let (weights, rest) = rest.split_at_checked((desc.inputs * desc.outputs) as usize)?;
        let n = 4 * desc.outputs as usize;
        let (bias, rest) = rest.split_at_checked(n)?;
        let (multiplier, shift) = rest.split_at_checked(n)?;
        Some(DenseQ8::new(
            desc,
            LayerQuant::from_le_bytes(quant)?,
            weights,
            bias,
            multiplier,
            shift,
        ))
    }

    /// Layer `index` of an int16-activation policy (`Int16x8` or `Int16`; `None` for other
    /// formats or past the last layer).
    pub fn dense_q16(&self, index: usize) -> Option<DenseQ16<'a>> {
        let width = self.format().q16_weights()?;
        let (desc, block) = self.layer_block(index)?;
        let (quant, rest) = block.split_at_checked(LayerQuant::BYTES)?;
        let n_weights = width.bytes() * (desc.inputs * desc.outputs) as usize;
        let (weights, rest) = rest.split_at_checked(n_weights)?;
        let (bias, rest) = rest.split_at_checked(8 * desc.outputs as usize)?;
        let (multiplier, shift) = rest.split_at_checked(4 * desc.outputs as usize)?;
        Some(DenseQ16::new(
            desc,
            LayerQuant::from_le_bytes(quant)?,
            width,
            weights,
            bias,
            multiplier,
            shift,
        ))
    }

    /// Layer `index` of an int32-activation policy (`None` for other formats or past the last
    /// layer).
    pub fn dense_q32(&self, index: usize) -> Option<DenseQ32<'a>> {
        let bits = self.format().q32_weight_bits()?;
        let (desc, block) = self.layer_block(index)?;
        let (quant, rest) = block.split_at_checked(LayerQuant::BYTES)?;
        let n_weights = packed_bytes(u64::from(desc.inputs * desc.outputs), bits) as usize;
        let (weights, rest) = rest.split_at_checked(n_weights)?;
        let (bias, rest) = rest.split_at_checked(8 * desc.outputs as usize)?;
        let (multiplier, shift) = rest.split_at_checked(4 * desc.outputs as usize)?;
        Some(DenseQ32::new(
            desc,
            LayerQuant::from_le_bytes(quant)?,
            bits,
            weights,
            bias,
            multiplier,
            shift,
        ))
    }

    /// Checks every parameter value (see [`Policy::decode`]).
    fn check_params(&self) -> Result<(), PolicyError> {
        let n_obs = 4 * self.observations();
        let n_act = 4 * self.actions();
        let act_start = self.params.len().saturating_sub(2 * n_act);
        let edges = [
            (Section::InputOffset, self.section(0, n_obs)),
            (Section::InputScale, self.section(n_obs, n_obs)),
            (Section::ActionScale, self.section(act_start, n_act)),
            (
                Section::ActionOffset,
                self.section(act_start + n_act, n_act),
            ),
        ];
        for (section, bytes) in edges {
            finite(section, bytes)?;
        }
        let mut previous_output: Option<(f32, i32)> = None;
        for index in 0..self.layers().len() {
            let layer = index as u8;
            let last = index + 1 == self.layers().len();
            match self.format() {
                NumberFormat::F32 => {
                    let (desc, block) = self.layer_block(index).ok_or(PolicyError::LayerCount {
                        found: self.layers().len() as u32,
                    })?;
                    let (weights, bias) = block.split_at(
                        (4 * desc.inputs as usize * desc.outputs as usize).min(block.len()),
                    );
                    finite(Section::Weights(layer), weights)?;
                    finite(Section::Bias(layer), bias)?;
                }
                NumberFormat::Int8 => {
                    let dense = self.dense_q8(index).ok_or(PolicyError::LayerCount {
                        found: self.layers().len() as u32,
                    })?;
                    check_quant(&dense, last, previous_output)
                        .map_err(|fault| PolicyError::Quantization { layer, fault })?;
                    let q = dense.quant();
                    previous_output = Some((q.output_scale, q.output_zero_point));
                }
                NumberFormat::Int16x8 | NumberFormat::Int16 => {
                    let dense = self.dense_q16(index).ok_or(PolicyError::LayerCount {
                        found: self.layers().len() as u32,
                    })?;
                    check_quant16(&dense, previous_output)
                        .map_err(|fault| PolicyError::Quantization { layer, fault })?;
                    let q = dense.quant();
                    previous_output = Some((q.output_scale, q.output_zero_point));
                }
                NumberFormat::Int32 { .. } => {
                    let dense = self.dense_q32(index).ok_or(PolicyError::LayerCount {
                        found: self.layers().len() as u32,
                    })?;
                    check_symmetric(dense.quant(), dense.desc(), previous_output)
                        .and_then(|()| quant32::CHANNEL_BOUNDS.check(dense.channels()))
                        .map_err(|fault| PolicyError::Quantization { layer, fault })?;
                    let q = dense.quant();
                    previous_output = Some((q.output_scale, q.output_zero_point));
                }
            }
        }
        Ok(())
    }
}

fn finite(section: Section, bytes: &[u8]) -> Result<(), PolicyError> {
    match first_non_finite(bytes) {
        Some(index) => Err(PolicyError::NonFinite {
            section,
            index: index as u32,
        }),
        None => Ok(()),
    }
}

fn positive_finite(scale: f32) -> bool {
    scale.is_finite() && scale > 0.0
}

/// Checks a fixed-point layer's quantization record and per-channel parameters.
fn check_quant(
    layer: &DenseQ8<'_>,
    last: bool,
    previous_output: Option<(f32, i32)>,
) -> Result<(), QuantFault> {
    let q = layer.quant();
    let zero_ok = |z: i32| (-128..=127).contains(&z);
    if !positive_finite(q.input_scale) || !positive_finite(q.output_scale) {
        return Err(QuantFault::Scale);
    }
    if !zero_ok(q.input_zero_point) || !zero_ok(q.output_zero_point) {
        return Err(QuantFault::ZeroPoint);
    }
    if last && q.output_zero_point != 0 {
        return Err(QuantFault::ZeroPoint);
    }
    let chained = previous_output.is_none_or(|(scale, zero)| {
        scale.to_bits() == q.input_scale.to_bits() && zero == q.input_zero_point
    });
    if !chained {
        return Err(QuantFault::Chain);
    }
    if layer.desc().activation == Activation::Tanh {
        let fixed = if last {
            TANH_OUTPUT_SCALE
        } else {
            TANH_HIDDEN_OUTPUT_SCALE
        };
        if q.output_scale != fixed || q.output_zero_point != 0 {
            return Err(QuantFault::TanhScale);
        }
    }
    for (channel, (bias, multiplier, shift)) in layer.channels().enumerate() {
        let channel = channel as u32;
        if !(-MAX_BIAS..=MAX_BIAS).contains(&bias) {
            return Err(QuantFault::Bias { channel });
        }
        if multiplier < 0 {
            return Err(QuantFault::Multiplier { channel });
        }
        if !(-31..=30).contains(&shift) {
            return Err(QuantFault::Shift { channel });
        }
    }
    Ok(())
}

/// Checks an int16-activation layer: positive finite scales, zero points 0, chained to the
/// previous layer, tanh output Q0.15, and per channel `|bias| <= 2^40`, `multiplier >= 0`,
/// `shift` in `[-31, 14]`.
fn check_quant16(
    layer: &DenseQ16<'_>,
    previous_output: Option<(f32, i32)>,
) -> Result<(), QuantFault> {
    check_symmetric(layer.quant(), layer.desc(), previous_output)?;
    quant16::CHANNEL_BOUNDS.check(layer.channels())
}

/// The record of a layer with symmetric activations (int16 and int32): positive finite
/// scales, zero points 0, chained to the previous layer, tanh output Q0.15.
fn check_symmetric(
    q: LayerQuant,
    desc: LayerDesc,
    previous_output: Option<(f32, i32)>,
) -> Result<(), QuantFault> {
    if !positive_finite(q.input_scale) || !positive_finite(q.output_scale) {
        return Err(QuantFault::Scale);
    }
    if q.input_zero_point != 0 || q.output_zero_point != 0 {
        return Err(QuantFault::ZeroPoint);
    }
    let chained =
        previous_output.is_none_or(|(scale, _)| scale.to_bits() == q.input_scale.to_bits());
    if !chained {
        return Err(QuantFault::Chain);
    }
    if desc.activation == Activation::Tanh && q.output_scale != TANH_OUTPUT_SCALE {
        return Err(QuantFault::TanhScale);
    }
    Ok(())
}

/// postcard's `take_from_bytes`, with its errors mapped: an early end is
/// [`PolicyError::Truncated`], anything else [`PolicyError::MalformedHeader`] for `field`.
fn take<'a, T: Deserialize<'a>>(
    bytes: &'a [u8],
    field: HeaderField,
    file_len: usize,
) -> Result<(T, &'a [u8]), PolicyError> {
    postcard::take_from_bytes(bytes).map_err(|e| match e {
        postcard::Error::DeserializeUnexpectedEnd => PolicyError::Truncated {
            expected: 0,
            found: file_len,
        },
        _ => PolicyError::MalformedHeader { field },
    })
}

/// Decodes magic, version and header field by field (so each failure names its field);
/// returns the header and its encoded length.
fn decode_header(bytes: &[u8]) -> Result<(Header<'_>, usize), PolicyError> {
    let len = bytes.len();
    let truncated = PolicyError::Truncated {
        expected: 0,
        found: len,
    };
    let (magic, rest) = bytes.split_at_checked(MAGIC.len()).ok_or(truncated)?;
    if magic != MAGIC {
        return Err(PolicyError::BadMagic);
    }
    let (version, rest) = take::<u16>(rest, HeaderField::Version, len)?;
    if version != VERSION {
        return Err(PolicyError::UnsupportedVersion {
            found: version,
            supported: VERSION,
        });
    }
    let (format, rest) = take::<NumberFormat>(rest, HeaderField::NumberFormat, len)?;
    let (count, mut rest) = take::<u32>(rest, HeaderField::LayerCount, len)?;
    if count == 0 || count as usize > MAX_LAYERS {
        return Err(PolicyError::LayerCount { found: count });
    }
    let mut layers = heapless::Vec::new();
    for index in 0..count as u8 {
        let (layer, tail) = take::<LayerDesc>(rest, HeaderField::Layer(index), len)?;
        layers
            .push(layer)
            .map_err(|_| PolicyError::LayerCount { found: count })?;
        rest = tail;
    }
    let (param_bytes, rest) = take::<u32>(rest, HeaderField::ParamBytes, len)?;
    let (metadata, rest) = take::<Metadata<'_>>(rest, HeaderField::Metadata, len)?;
    let header = Header {
        format,
        layers,
        param_bytes,
        metadata,
    };
    header.validate()?;
    Ok((header, len - rest.len()))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use std::vec::Vec;

    /// Header of the tiny net `2 -> 2 (ReLU) -> 1 (tanh)`, f32, name "t", episodes 3,
    /// seed 300, observation names "a", "b", byte by byte.
    pub(crate) const TINY_HEADER: [u8; 25] = [
        0x52, 0x4C, 0x46, 0x50, // "RLFP"
        0x01, // version 1
        0x00, // F32
        0x02, // 2 layers
        0x02, 0x02, 0x01, // 2 -> 2 relu
        0x02, 0x01, 0x02, // 2 -> 1 tanh
        0x3C, // 60 parameter bytes
        0x01, 0x74, // name "t"
        0x00, // algorithm ""
        0x03, // episodes 3
        0xAC, 0x02, // seed 300
        0x03, 0x61, 0x0A, 0x62, // observation names "a\nb"
        0x00, // action names ""
    ];

    /// Parameters of the tiny net: normalization, W0, b0, W1, b1, action scaling.
    pub(crate) const TINY_PARAMS: [f32; 15] = [
        0.0, 0.5, 1.0, 2.0, // input offset, input scale
        1.0, -1.0, 0.5, 2.0, 0.25, -0.5, // W0 (row-major), b0
        1.0, -1.0, 0.125, // W1, b1
        2.0, 0.0, // action scale, offset
    ];

    /// CRC-32/ISO-HDLC of header + parameters, computed independently (Python's zlib.crc32).
    pub(crate) const TINY_CRC: u32 = 0xC08D_F4C4;

    pub(crate) fn tiny_layers() -> [LayerDesc; 2] {
        [
            LayerDesc::new(2, 2, Activation::Relu),
            LayerDesc::new(2, 1, Activation::Tanh),
        ]
    }

    pub(crate) fn tiny_metadata() -> Metadata<'static> {
        Metadata {
            name: "t",
            episodes: 3,
            seed: 300,
            observation_names: "a\nb",
            ..Metadata::EMPTY
        }
    }

    pub(crate) fn tiny_file() -> Vec<u8> {
        let header = Header::new(NumberFormat::F32, &tiny_layers(), tiny_metadata()).unwrap();
        let params: Vec<u8> = TINY_PARAMS.iter().flat_map(|v| v.to_le_bytes()).collect();
        let mut out = [0u8; 256];
        let n = encode(&header, &params, &mut out).unwrap();
        out[..n].to_vec()
    }

    #[test]
    fn tiny_file_has_the_documented_bytes() {
        let file = tiny_file();
        let mut expected = TINY_HEADER.to_vec();
        expected.extend(TINY_PARAMS.iter().flat_map(|v| v.to_le_bytes()));
        expected.extend(TINY_CRC.to_le_bytes());
        assert_eq!(file, expected);
    }

    #[test]
    fn decode_round_trips_the_header_and_borrows_the_parameters() {
        let file = tiny_file();
        let policy = Policy::decode(&file).unwrap();
        assert_eq!(policy.header().layers.as_slice(), &tiny_layers());
        assert_eq!(policy.header().metadata, tiny_metadata());
        assert_eq!(policy.header_len(), TINY_HEADER.len());
        assert_eq!(policy.params().as_ptr(), file[TINY_HEADER.len()..].as_ptr());
        let names: Vec<&str> = policy.header().metadata.observation_names().collect();
        assert_eq!(names, ["a", "b"]);
        assert_eq!(policy.header().metadata.action_names().count(), 0);
        let layer = policy.dense_f32(0).unwrap();
        assert_eq!(layer.weight(1, 0), Some(0.5));
        assert_eq!(policy.dense_f32(1).unwrap().bias(0), Some(0.125));
        assert!(policy.dense_f32(2).is_none());
        assert!(policy.dense_q8(0).is_none());
    }

    #[test]
    fn crc32_is_the_zlib_crc() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
    }

    #[test]
    fn each_header_fault_has_its_own_error() {
        let file = tiny_file();
        let mut bad = file.clone();
        bad[0] = b'X';
        assert_eq!(Policy::decode(&bad).unwrap_err(), PolicyError::BadMagic);
        let mut bad = file.clone();
        bad[4] = 2;
        assert_eq!(
            Policy::decode(&bad).unwrap_err(),
            PolicyError::UnsupportedVersion {
                found: 2,
                supported: 1
            }
        );
        let mut bad = file.clone();
        bad[5] = 7;
        assert_eq!(
            Policy::decode(&bad).unwrap_err(),
            PolicyError::MalformedHeader {
                field: HeaderField::NumberFormat
            }
        );
        let mut bad = file.clone();
        bad[6] = 5;
        assert_eq!(
            Policy::decode(&bad).unwrap_err(),
            PolicyError::LayerCount { found: 5 }
        );
        let mut bad = file.clone();
        bad[10] = 3; // second layer takes 3 inputs
        assert!(matches!(
            Policy::decode(&bad).unwrap_err(),
            PolicyError::LayerChain {
                layer: 1,
                inputs: 3,
                previous_outputs: 2
            }
        ));
        let mut bad = file.clone();
        bad[13] = 0x3D;
        assert_eq!(
            Policy::decode(&bad).unwrap_err(),
            PolicyError::ParamLength {
                expected: 60,
                found: 61
            }
        );
        let mut bad = file.clone();
        bad.push(0);
        assert!(matches!(
            Policy::decode(&bad).unwrap_err(),
            PolicyError::TrailingBytes { .. }
        ));
        let mut bad = file.clone();
        let last = bad.len() - 1;
        bad[last] ^= 1;
        assert!(matches!(
            Policy::decode(&bad).unwrap_err(),
            PolicyError::Crc { .. }
        ));
    }

    #[test]
    fn non_finite_parameters_name_their_layer() {
        let header = Header::new(NumberFormat::F32, &tiny_layers(), tiny_metadata()).unwrap();
        for (at, section) in [
            (1, Section::InputOffset),
            (6, Section::Weights(0)),
            (9, Section::Bias(0)),
            (11, Section::Weights(1)),
            (12, Section::Bias(1)),
            (13, Section::ActionScale),
        ] {
            let mut values = TINY_PARAMS;
            values[at] = f32::NAN;
            let params: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
            let mut out = [0u8; 256];
            let n = encode(&header, &params, &mut out).unwrap();
            match Policy::decode(&out[..n]).unwrap_err() {
                PolicyError::NonFinite { section: s, .. } => assert_eq!(s, section),
                other => panic!("{other:?}"),
            }
        }
    }

    #[test]
    fn header_new_rejects_bad_architectures() {
        let wide = [LayerDesc::new(2, MAX_WIDTH + 1, Activation::Relu)];
        assert!(matches!(
            Header::new(NumberFormat::F32, &wide, Metadata::EMPTY),
            Err(PolicyError::LayerWidth { layer: 0, .. })
        ));
        let five = [LayerDesc::new(2, 2, Activation::Relu); 5];
        assert!(matches!(
            Header::new(NumberFormat::F32, &five, Metadata::EMPTY),
            Err(PolicyError::LayerCount { found: 5 })
        ));
        let meta = Metadata {
            action_names: "x\ny",
            ..Metadata::EMPTY
        };
        assert!(matches!(
            Header::new(NumberFormat::F32, &tiny_layers(), meta),
            Err(PolicyError::NameCount {
                list: NameList::Actions,
                expected: 1,
                found: 2
            })
        ));
    }

    #[test]
    fn encode_reports_a_small_buffer() {
        let header = Header::new(NumberFormat::F32, &tiny_layers(), tiny_metadata()).unwrap();
        let params = [0u8; 60];
        let mut out = [0u8; 40];
        assert!(matches!(
            encode(&header, &params, &mut out),
            Err(PolicyError::BufferTooSmall { .. })
        ));
    }
}
