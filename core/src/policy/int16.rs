//! The formats with int16 activations (CMSIS-NN's s16 kernels, TFLite's "16x8" quantization):
//! `Int16x8` (tag 2, int8 weights) and `Int16` (tag 3, int16 weights). Weights symmetric per
//! output channel, activations symmetric per tensor (zero point 0), i64 bias and accumulation,
//! requantization by a Q31 multiplier and a shift per output channel, tanh by the Q3.12 ->
//! Q0.15 table.
//!
//! A real value `r` and its code `q` relate as `r = scale * q`. For one output channel `c`:
//!
//! ```text
//! acc[c] = bias[c] + sum_i W[c][i] * x[i]           (i64; W int8 or int16, x int16)
//! v[c]   = requantize_s64(acc[c], multiplier[c], shift[c])
//!        ~= acc[c] * s_in * s_w[c] / s_target       (multiplier[c] * 2^(shift[c] - 31) = that ratio)
//! ```
//!
//! `s_target` is the layer's output scale for identity and ReLU layers and 2^-12 for tanh
//! layers (the Q3.12 input of [`tanh_q12_to_q15`]). Hidden layers store int16 (tanh: Q0.15);
//! the last layer's `v` goes straight to f32. [`requantize_s64`] is CMSIS-NN's
//! `arm_nn_requantize_s64` (the multiplier reduced to Q15, one rounding), with saturation
//! where CMSIS-NN truncates.
//!
//! Block layout: the 16-byte [`LayerQuant`], the weights in panels of four rows (two int16 per
//! word, or four int8 in the input order 0, 2, 1, 3 as in [`int8`](super::int8)), then `bias:
//! i64[outputs]`, `multiplier: i32[outputs]`, `shift: i32[outputs]`, each part padded to 8
//! bytes.
//!
//! Why: with int8 activations the 29-400-300-6 test actor's action error reached 4 to 10 % of
//! the action range; int16 activations with int8 weights (`Int16x8`) bring it to about 2 %,
//! int16 weights (`Int16`) to 0.05 % (`docs/policy-format.md`, section 7).

use rlfc_dsp::{GroupI8, GroupI16, INT8_ORDER, Int16Codes};

use super::error::{PolicyError, Section};
use super::format::{Activation, LayerDesc, NumberFormat};
use super::layer::{
    Block, ChannelBounds, Layer, LayerQuant, MAX_PARTS, OutputQuant, PANEL_ROWS, Panels, bias_of,
    channels, check_symmetric, push_padding, push_part, push_values, round_for_codes, typed,
    whole_blocks,
};
use super::tanh::{TANH_OUTPUT_SCALE, tanh_q12_to_q15};

/// Largest bias magnitude accepted (2^40): with `|W| <= 2^15`, `|x| <= 2^15` and at most 4096
/// inputs, `|acc| < 2^41`, and `|acc| * 2^15` (the reduced multiplier) stays inside i64.
pub const MAX_BIAS_S64: i64 = 1 << 40;
/// Largest shift accepted (the right shift `14 - shift` of [`requantize_s64`] stays >= 0).
pub const MAX_SHIFT_S64: i32 = 14;
/// Smallest shift accepted.
pub const MIN_SHIFT_S64: i32 = -31;

/// The limits of the int16-activation formats.
pub const CHANNEL_BOUNDS: ChannelBounds = ChannelBounds {
    bias: MAX_BIAS_S64,
    shift: MIN_SHIFT_S64..=MAX_SHIFT_S64,
};

/// CMSIS-NN's `REDUCE_MULTIPLIER`: a Q31 multiplier rounded to Q15.
#[inline]
pub const fn reduce_multiplier(multiplier: i32) -> i32 {
    if multiplier < 0x7FFF_0000 {
        (multiplier + (1 << 15)) >> 16
    } else {
        0x7FFF
    }
}

/// CMSIS-NN's `arm_nn_requantize_s64`: `val * multiplier * 2^(shift - 31)`, with `multiplier`
/// first reduced to Q15 ([`reduce_multiplier`]), then `(val * m15) >> (14 - shift)`, then one
/// rounding `(r + 1) >> 1` (half up). `shift` is clamped to `[-31, 14]`; the product saturates
/// and the result saturates to i32 (CMSIS-NN leaves both overflows undefined; the decoder's
/// bounds make them impossible for a valid file).
///
/// For a negative `shift` (where the quantizer puts every channel of the int16 formats),
/// `multiplier >= 0` and `val` in `[-2^48, 2^48)` (where the 64-bit product cannot overflow)
/// it computes the same value in 32 x 32-bit multiplies
/// ([`requantize_q32`]).
#[inline]
pub fn requantize_s64(val: i64, multiplier: i32, shift: i32) -> i32 {
    match Q32::new(multiplier, shift) {
        Some(q) if (-(1 << 16)..1 << 16).contains(&((val >> 32) as i32)) => requantize_q32(val, q),
        _ => requantize_s64_wide(val, multiplier, shift),
    }
}

/// One channel's requantization as [`requantize_q32`] computes it: with `k = 15 - shift` the
/// total right shift of [`requantize_s64`] (`floor((val * m15 + 2^(k - 1)) / 2^k)`),
///
/// - `k` in `[16, 32]`: `multiplier = m15 * 2^(32 - k)` (below 2^31), `low_round = 2^31`,
///   `round = 0`, `shift = 0`: the value is `floor((val * multiplier + 2^31) / 2^32)`;
/// - `k` in `[33, 46]`: `multiplier = m15`, `low_round = 0`, `round = 2^(k - 33)`, `shift = k -
///   32`: the value is `floor((floor(val * m15 / 2^32) + round) / 2^shift)` (`2^(k - 1)` is a
///   multiple of 2^32 there, and nested floor divisions are one).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Q32 {
    multiplier: u32,
    low_round: u32,
    round: i32,
    shift: u32,
}

impl Q32 {
    /// The form for `multiplier >= 0` and `shift` in `[-31, -1]`; `None` otherwise.
    #[inline(always)]
    pub const fn new(multiplier: i32, shift: i32) -> Option<Self> {
        if multiplier < 0 || shift < MIN_SHIFT_S64 || shift > -1 {
            return None;
        }
        let m15 = reduce_multiplier(multiplier) as u32;
        let k = (15 - shift) as u32;
        Some(if k <= 32 {
            Self {
                multiplier: m15 << (32 - k),
                low_round: 1 << 31,
                round: 0,
                shift: 0,
            }
        } else {
            Self {
                multiplier: m15,
                low_round: 0,
                round: 1 << (k - 33),
                shift: k - 32,
            }
        })
    }
}

/// [`requantize_s64`]'s value for `val` in `[-2^48, 2^48)`, from 32 x 32-bit products: `val = hi * 2^32 +
/// lo` with `lo` unsigned, so `floor((val * q + c) / 2^32) = hi * q + floor((lo * q + c) /
/// 2^32)` for `c < 2^32` (the first term is a multiple of 2^32 before the division); then the
/// rounding and the shift of [`Q32`], and saturation to i32.
#[inline(always)]
pub fn requantize_q32(val: i64, q: Q32) -> i32 {
    let low = (u64::from(val as u32) * u64::from(q.multiplier) + u64::from(q.low_round)) >> 32;
    let high = i64::from((val >> 32) as i32) * i64::from(q.multiplier as i32);
    let r = high + low as i64 + i64::from(q.round);
    if r as i32 as i64 == r {
        (r as i32) >> q.shift
    } else {
        (r >> q.shift).clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32
    }
}

/// [`requantize_s64`] for any shift, in 64-bit arithmetic.
#[inline]
fn requantize_s64_wide(val: i64, multiplier: i32, shift: i32) -> i32 {
    let m15 = i64::from(reduce_multiplier(multiplier));
    let right = (14 - shift.clamp(MIN_SHIFT_S64, MAX_SHIFT_S64)) as u32;
    let r = if val.unsigned_abs() < 1 << 47 {
        // |m15| <= 2^15: the product stays below 2^62 (the decoder's bounds keep every valid
        // accumulator here), and `((p >> right) + 1) >> 1 == (p + 2^right) >> (right + 1)`.
        (val * m15 + (1 << right)) >> (right + 1)
    } else {
        (val.saturating_mul(m15) >> right).saturating_add(1) >> 1
    };
    r.clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32
}

/// Bytes per weight: 1 (int8) or 2 (int16).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WeightWidth {
    /// int8 weights.
    I8,
    /// int16 weights, little-endian.
    I16,
}

impl WeightWidth {
    /// Bytes per weight.
    pub const fn bytes(self) -> usize {
        match self {
            Self::I8 => 1,
            Self::I16 => 2,
        }
    }

    /// Largest weight code magnitude (symmetric range `[-max, max]`).
    pub const fn max_code(self) -> i32 {
        match self {
            Self::I8 => 127,
            Self::I16 => 32767,
        }
    }

    /// The weight layout of a layer.
    pub const fn panels(self, desc: LayerDesc) -> Panels {
        Panels::new(desc, 4 / self.bytes())
    }

    /// Where input `k` of a group sits in its word.
    fn slot(self) -> fn(usize) -> usize {
        match self {
            Self::I8 => |k| INT8_ORDER.get(k).copied().unwrap_or(k),
            Self::I16 => |k| k,
        }
    }
}

/// The weight width of a format (`None` for the formats without int16 activations).
fn width(format: NumberFormat) -> Option<WeightWidth> {
    format.int16_weights()
}

/// The panels, as the kernels read them.
#[derive(Clone, Copy, Debug)]
enum Weights<'a> {
    I8(&'a [GroupI8]),
    I16(&'a [GroupI16]),
}

/// One int16-activation dense layer, its parameters read in place from the file.
#[derive(Clone, Copy, Debug)]
pub struct DenseInt16<'a> {
    desc: LayerDesc,
    quant: LayerQuant,
    weights: Weights<'a>,
    bias: &'a [i64],
    multiplier: &'a [i32],
    shift: &'a [i32],
}

impl<'a> DenseInt16<'a> {
    /// Sizes and activation.
    pub const fn desc(&self) -> LayerDesc {
        self.desc
    }

    /// Quantization parameters.
    pub const fn quant(&self) -> LayerQuant {
        self.quant
    }

    /// Weight width.
    pub const fn width(&self) -> WeightWidth {
        match self.weights {
            Weights::I8(_) => WeightWidth::I8,
            Weights::I16(_) => WeightWidth::I16,
        }
    }

    /// Per output channel: `(bias, multiplier, shift)`.
    pub fn channels(&self) -> impl Iterator<Item = (i64, i32, i32)> + 'a {
        channels(self.bias, self.multiplier, self.shift)
    }

    /// The weight code `W[output][input]`, or `None` outside the layer.
    pub fn weight(&self, output: usize, input: usize) -> Option<i32> {
        let width = self.width();
        let panels = width.panels(self.desc);
        if input >= panels.inputs || output >= panels.outputs {
            return None;
        }
        let at = panels.index(output, input, width.slot());
        match self.weights {
            Weights::I8(p) => p
                .get(at / 16)?
                .get(at / 4 % 4)?
                .get(at % 4)
                .map(|&w| w.into()),
            Weights::I16(p) => p
                .get(at / 8)?
                .get(at / 2 % 4)?
                .get(at % 2)
                .map(|&w| w.into()),
        }
    }

    /// Appends a layer block: `weight(o, i)` is the code of `W[o][i]` (in `width`'s range); one
    /// bias, multiplier and shift per output.
    pub fn write_block(
        desc: LayerDesc,
        width: WeightWidth,
        quant: &LayerQuant,
        weight: impl Fn(usize, usize) -> i32,
        bias: &[i64],
        [multiplier, shift]: [&[i32]; 2],
        out: &mut impl Extend<u8>,
    ) {
        push_part(out, &quant.to_le_bytes());
        let panels = width.panels(desc);
        let codes = panels
            .order(width.slot())
            .map(|at| at.map_or(0, |(o, i)| weight(o, i)));
        match width {
            WeightWidth::I8 => out.extend(codes.map(|w| w as i8 as u8)),
            WeightWidth::I16 => out.extend(codes.flat_map(|w| (w as i16).to_le_bytes())),
        }
        push_padding(out, panels.bytes());
        push_values(out, bias.iter().map(|v| v.to_le_bytes()));
        for values in [multiplier, shift] {
            push_values(out, values.iter().map(|v| v.to_le_bytes()));
        }
    }

    /// `y[o] = act(requantize_s64(acc[o], multiplier[o], shift[o]))` for every output channel
    /// `o` that `y` has, two channels per pass over `x`.
    #[inline(always)]
    fn channels_into<T>(&self, x: &[i16], y: &mut [T], act: impl Fn(i32) -> T) {
        match self.weights {
            Weights::I8(panels) => self.pairs(panels, x, rlfc_dsp::dot_i8_i64, y, act),
            Weights::I16(panels) => self.chunks(panels, x, y, act),
        }
    }

    /// `y[o] = codes.code(requantize_s64(acc[o], multiplier[o], shift[o]))` for every output
    /// channel `o` that `y` has: for int16 weights the activation fused into the requantization
    /// ([`rlfc_dsp::dense_i16_codes`]).
    #[inline(always)]
    fn codes_into(&self, x: &[i16], y: &mut [i16], codes: Int16Codes) {
        let Weights::I16(panels) = self.weights else {
            return self.channels_into(x, y, |v| codes.code(v));
        };
        let groups = WeightWidth::I16.panels(self.desc).groups();
        let n = y.len().min(self.desc.outputs as usize);
        let mut buf = None;
        let x = whole_blocks(x, &mut buf);
        let channels = (
            self.bias.get(..n).unwrap_or_default(),
            [self.multiplier, self.shift],
        );
        rlfc_dsp::dense_i16_codes(panels, groups, x, channels, codes, y);
    }

    /// [`Self::channels_into`] for int16 weights: the requantized values of a chunk of channels
    /// at a time ([`rlfc_dsp::dense_i16`]), then their activation.
    #[inline(always)]
    fn chunks<T>(&self, panels: &[GroupI16], x: &[i16], y: &mut [T], act: impl Fn(i32) -> T) {
        let groups = WeightWidth::I16.panels(self.desc).groups();
        let n = y.len().min(self.desc.outputs as usize);
        let Some(y) = y.get_mut(..n) else { return };
        let mut buf = None;
        let x = whole_blocks(x, &mut buf);
        let mut y = y;
        let channels = (
            self.bias.get(..n).unwrap_or_default(),
            [self.multiplier, self.shift],
        );
        rlfc_dsp::dense_i16(panels, groups, x, channels, |values| {
            // The chunk's outputs as a slice of the values' length: one loop bound, not two.
            let at = values.len().min(y.len());
            let (head, rest) = core::mem::take(&mut y).split_at_mut(at);
            for (y, &v) in head.iter_mut().zip(values) {
                *y = act(v);
            }
            y = rest;
        });
    }

    /// The panels whose four rows are all outputs, then the last panel's rows that are.
    #[inline(always)]
    fn pairs<G, T>(
        &self,
        panels: &[G],
        x: &[i16],
        dot: impl Fn(&[G], &[i16], usize, &mut [i64; 2]),
        y: &mut [T],
        act: impl Fn(i32) -> T,
    ) {
        let groups = self.width().panels(self.desc).groups().max(1);
        let n = y.len().min(self.desc.outputs as usize);
        let Some(y) = y.get_mut(..n) else { return };
        let (whole, rest) = y.as_chunks_mut::<PANEL_ROWS>();
        let (bias, _) = self.bias.as_chunks::<PANEL_ROWS>();
        let (multiplier, _) = self.multiplier.as_chunks::<PANEL_ROWS>();
        let (shift, _) = self.shift.as_chunks::<PANEL_ROWS>();
        let channels = bias.iter().zip(multiplier).zip(shift);
        let mut buf = None;
        let x = whole_blocks(x, &mut buf);
        let mut panels = panels.chunks_exact(groups);
        for ((y, ((b, m), s)), panel) in whole.iter_mut().zip(channels).zip(&mut panels) {
            for half in 0..PANEL_ROWS / 2 {
                let r = 2 * half;
                let mut acc = [b[r], b[r + 1]];
                dot(panel, x, half, &mut acc);
                y[r] = act(requantize_s64(acc[0], m[r], s[r]));
                y[r + 1] = act(requantize_s64(acc[1], m[r + 1], s[r + 1]));
            }
        }
        // The last panel's rows past the outputs are zero padding.
        let (Some(panel), first) = (panels.next(), PANEL_ROWS * whole.len()) else {
            return;
        };
        for (half, y) in rest.chunks_mut(2).enumerate() {
            let o = first + 2 * half;
            let mut acc = [bias_of(self.bias, o), bias_of(self.bias, o + 1)];
            dot(panel, x, half, &mut acc);
            for (k, (y, acc)) in y.iter_mut().zip(acc).enumerate() {
                let (m, s) = (bias_of(self.multiplier, o + k), bias_of(self.shift, o + k));
                *y = act(requantize_s64(acc, m, s));
            }
        }
    }
}

impl<'a> Layer<'a> for DenseInt16<'a> {
    type Code = i16;

    const WEIGHTS: usize = 1;

    const PATH: &'static str = "rlfc_core::policy::DenseInt16";

    const WHOLE_BLOCK_INPUT: bool = true;

    fn reads(format: NumberFormat) -> bool {
        width(format).is_some()
    }

    fn block(desc: LayerDesc, format: NumberFormat) -> Block {
        let weights = width(format).map_or(0, |w| w.panels(desc).bytes());
        let n = desc.outputs as usize;
        Block::new(&[LayerQuant::BYTES, weights, 8 * n, 4 * n, 4 * n])
    }

    fn view(desc: LayerDesc, format: NumberFormat, parts: [&'a [u8]; MAX_PARTS]) -> Option<Self> {
        let [quant, weights, bias, multiplier, shift] = parts;
        let width = width(format)?;
        let panels = width.panels(desc);
        let (weights, groups) = match width {
            WeightWidth::I8 => {
                let w: &[GroupI8] = typed(weights)?;
                (Weights::I8(w), w.len())
            }
            WeightWidth::I16 => {
                let w: &[GroupI16] = typed(weights)?;
                (Weights::I16(w), w.len())
            }
        };
        let layer = Self {
            desc,
            quant: LayerQuant::from_le_bytes(quant)?,
            weights,
            bias: typed(bias)?,
            multiplier: typed(multiplier)?,
            shift: typed(shift)?,
        };
        let outputs = panels.outputs;
        (groups == panels.count() * panels.groups()
            && layer.bias.len() == outputs
            && layer.multiplier.len() == outputs
            && layer.shift.len() == outputs)
            .then_some(layer)
    }

    fn desc(&self) -> LayerDesc {
        self.desc
    }

    fn quantization(&self) -> Option<LayerQuant> {
        Some(self.quant)
    }

    /// Positive finite scales, zero points 0, chained to the previous layer, tanh output Q0.15,
    /// and per channel `|bias| <= 2^40`, `multiplier >= 0`, `shift` in `[-31, 14]`; zero padding.
    fn check(
        &self,
        layer: u8,
        _: bool,
        previous: Option<OutputQuant>,
    ) -> Result<Option<OutputQuant>, PolicyError> {
        check_symmetric(self.quant, self.desc, previous)
            .and_then(|()| CHANNEL_BOUNDS.check(self.channels()))
            .map_err(|fault| PolicyError::Quantization { layer, fault })?;
        let width = self.width();
        let panels = width.panels(self.desc);
        let padding = |at: usize| PolicyError::Padding {
            section: Section::Weights(layer),
            index: (at * width.bytes()) as u32,
        };
        let order = panels.order(width.slot());
        match self.weights {
            Weights::I8(p) => {
                let codes = p.iter().flatten().flatten().map(|&w| i32::from(w));
                check_padding(order, codes).map_err(padding)?;
            }
            Weights::I16(p) => {
                let codes = p.iter().flatten().flatten().map(|&w| i32::from(w));
                check_padding(order, codes).map_err(padding)?;
            }
        }
        Ok(Some(self.quant.output()))
    }

    /// `q[i] = clamp(round(x[i] / input_scale), -32767, 32767)`, rounding half away from zero
    /// (as `libm::roundf`; [`round_for_codes`]).
    fn quantize_input(&self, x: &[f32], q: &mut [i16]) {
        let scale = self.quant.input_scale;
        for (q, &x) in q.iter_mut().zip(x) {
            *q = round_for_codes(x / scale).clamp(-32767, 32767) as i16;
        }
    }

    /// A hidden layer: int16 input to int16 output (activation fused).
    ///
    /// Identity: `clamp(v, -32767, 32767)`; ReLU: `clamp(v, 0, 32767)`; tanh:
    /// `tanh_q12_to_q15(v)` (Q0.15).
    fn forward(&self, x: &[i16], y: &mut [i16]) {
        match self.desc.activation {
            Activation::Tanh => self.channels_into(x, y, tanh_q12_to_q15),
            Activation::Relu => self.codes_into(x, y, Int16Codes { relu: true }),
            Activation::Identity => self.codes_into(x, y, Int16Codes { relu: false }),
        }
    }

    /// The last layer: int16 input to f32 output.
    ///
    /// tanh: `tanh_q12_to_q15(v) * 2^-15`; identity: `v * output_scale`; ReLU:
    /// `max(v, 0) * output_scale` (`v` converted to f32 with one rounding).
    fn forward_output(&self, x: &[i16], y: &mut [f32]) {
        // One copy of the channel loop for every activation: the last layer has few channels.
        let scale = self.quant.output_scale;
        let activation = self.desc.activation;
        self.channels_into(x, y, |v| match activation {
            Activation::Tanh => f32::from(tanh_q12_to_q15(v)) * TANH_OUTPUT_SCALE,
            Activation::Identity => v as f32 * scale,
            Activation::Relu => v.max(0) as f32 * scale,
        });
    }

    fn v1_weight_bytes(desc: LayerDesc, format: NumberFormat) -> usize {
        width(format).map_or(0, |w| w.bytes()) * desc.inputs as usize * desc.outputs as usize
    }

    fn upgrade_weights(
        desc: LayerDesc,
        format: NumberFormat,
        v1: &[u8],
        out: &mut impl Extend<u8>,
    ) {
        let Some(width) = width(format) else {
            return;
        };
        let (inputs, b) = (desc.inputs as usize, width.bytes());
        let panels = width.panels(desc);
        for at in panels.order(width.slot()) {
            let code = at.and_then(|(o, i)| v1.get(b * (o * inputs + i)..b * (o * inputs + i + 1)));
            out.extend(code.unwrap_or(&[0, 0][..b]).iter().copied());
        }
        push_padding(out, panels.bytes());
    }
}

/// The index of the first non-zero padding code of a panel layout (`order` from
/// [`Panels::order`], `codes` the stored codes in file order).
pub(crate) fn check_padding(
    order: impl Iterator<Item = Option<(usize, usize)>>,
    codes: impl Iterator<Item = i32>,
) -> Result<(), usize> {
    for (at, (place, w)) in order.zip(codes).enumerate() {
        if place.is_none() && w != 0 {
            return Err(at);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `arm_nn_requantize_s64` as written in CMSIS-NN (no saturation), in i128.
    fn reference(val: i64, multiplier: i32, shift: i32) -> i32 {
        let m = i128::from(reduce_multiplier(multiplier));
        let r = (i128::from(val) * m) >> (14 - shift);
        ((r + 1) >> 1) as i32
    }

    #[test]
    fn requantize_s64_matches_the_cmsis_arithmetic() {
        assert_eq!(requantize_s64(4096, 1 << 30, -6), 32); // 4096 * 0.5 / 64
        assert_eq!(requantize_s64(-4096, 1 << 30, -6), -32);
        assert_eq!(requantize_s64(3, 1 << 30, 0), 2); // 1.5 rounds half up
        assert_eq!(requantize_s64(-3, 1 << 30, 0), -1); // -1.5 rounds half up
        let mut state = 0x9E37_79B9_7F4A_7C15_u64;
        for _ in 0..100_000 {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            let val = (state as i64) >> 33; // |val| < 2^30: the result fits i32
            let m = (1 << 30) + ((state >> 33) as i32 & ((1 << 30) - 1));
            let s = -(((state >> 20) & 15) as i32);
            assert_eq!(
                requantize_s64(val, m, s),
                reference(val, m, s),
                "{val} {m} {s}"
            );
        }
    }

    /// xorshift64 from `state`.
    fn xorshift(mut state: u64) -> impl FnMut() -> u64 {
        move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        }
    }

    /// A Q31 multiplier over the whole range, the reduction's edge included (`kind` picks the
    /// range, `r` the value).
    fn multiplier(kind: usize, r: u64) -> i32 {
        match kind % 4 {
            0 => 0x7FFF_0000 + (r as i32 & 0xFFFF),
            1 => (r >> 40) as i32 & 0x7FFF,
            _ => (r >> 33) as i32,
        }
    }

    #[test]
    fn the_32_bit_requantization_gives_the_64_bit_bits_for_every_shift_it_takes() {
        let mut next = xorshift(0x2545_F491_4F6C_DD1D);
        let bound = 1i64 << 48;
        let edges = [-bound, -(1 << 41), -1, 0, 1, 1 << 41, bound - 1];
        for shift in MIN_SHIFT_S64..=MAX_SHIFT_S64 {
            let Some(_) = Q32::new(1 << 30, shift) else {
                assert!(shift >= 0, "{shift}");
                continue;
            };
            for round in 0..20_000 {
                let m = multiplier(round, next());
                // Accumulators of every magnitude below 2^48: 0 to 48 significant bits.
                let val = match round % 56 {
                    k @ 0..7 => edges[k],
                    k => (next() as i64) >> (k + 8),
                };
                let q = Q32::new(m, shift).expect("a non-negative multiplier");
                assert_eq!(
                    requantize_q32(val, q),
                    requantize_s64_wide(val, m, shift),
                    "{val} {m} {shift}"
                );
                assert_eq!(requantize_s64(val, m, shift), requantize_q32(val, q));
            }
        }
        assert_eq!(Q32::new(-1, -8), None);
        assert_eq!(Q32::new(1, 0), None);
    }

    #[test]
    fn the_layers_requantization_is_requantize_s64_inside_the_decoders_bounds() {
        let mut next = xorshift(0x6A09_E667_F3BC_C908);
        let bound = 1i64 << 47;
        let edges = [-bound, -(1 << 42), -1, 0, 1, 1 << 42, bound - 1];
        for shift in MIN_SHIFT_S64..=MAX_SHIFT_S64 {
            let mut sums = [0i64; 64];
            let mut multipliers = [0i32; 64];
            for round in 0..500 {
                for (k, (sum, m)) in sums.iter_mut().zip(&mut multipliers).enumerate() {
                    *m = multiplier(k, next());
                    *sum = match (round + k) % 55 {
                        j @ 0..7 => edges[j],
                        j => (next() as i64) >> (j + 9),
                    };
                }
                let want: std::vec::Vec<i32> = sums
                    .iter()
                    .zip(&multipliers)
                    .map(|(&v, &m)| requantize_s64(v, m, shift))
                    .collect();
                let mut words = sums;
                let words: &mut [i32] = bytemuck::cast_slice_mut(&mut words);
                rlfc_dsp::requantize_s64_in_place(words, &multipliers, &[shift; 64]);
                assert_eq!(&words[..64], &want[..], "shift {shift}");
            }
        }
    }

    #[test]
    fn requantize_s64_saturates_instead_of_overflowing() {
        assert_eq!(requantize_s64(i64::MAX, i32::MAX, 14), i32::MAX);
        assert_eq!(requantize_s64(i64::MIN, i32::MAX, 14), i32::MIN);
        // Just past the bound of the unchecked product: still exact.
        let big = (1i64 << 47) + 12345;
        assert_eq!(
            requantize_s64(big, 1 << 20, -31),
            reference(big, 1 << 20, -31)
        );
        for val in [i64::MIN, -1, 0, 1, i64::MAX] {
            for m in [i32::MIN, 0, 1, i32::MAX] {
                for s in [i32::MIN, -40, -31, 0, 14, 30, i32::MAX] {
                    let _ = requantize_s64(val, m, s);
                }
            }
        }
    }
}
