//! Fixed-point inference with int16 activations (CMSIS-NN's s16 kernels, TFLite's "16x8"
//! quantization): int8 or int16 weights (symmetric, per output channel), int16 activations
//! (symmetric, per tensor, zero point 0), i64 bias and accumulation, requantization by a Q31
//! multiplier and a shift per output channel, and tanh by the Q3.12 -> Q0.15 table.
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
//! Why: with int8 activations the 29-400-300-6 test actor's action error reached 4 to 10 % of
//! the action range; int16 activations with int8 weights (`Int16x8`) bring it to about 2 %,
//! int16 weights (`Int16`) to 0.06 % (`docs/policy-format.md`, section 7).

use super::error::QuantFault;
use super::format::{Activation, LayerDesc};
use super::le::{i32s, i64s};
use super::quant::{LayerQuant, tanh_q12_to_q15};

/// Largest bias magnitude accepted (2^40): with `|W| <= 2^15`, `|x| <= 2^15` and at most 4096
/// inputs, `|acc| < 2^41`, and `|acc| * 2^15` (the reduced multiplier) stays inside i64.
pub const MAX_BIAS_S64: i64 = 1 << 40;
/// Largest shift accepted (the right shift `14 - shift` of [`requantize_s64`] stays >= 0).
pub const MAX_SHIFT_S64: i32 = 14;
/// Smallest shift accepted.
pub const MIN_SHIFT_S64: i32 = -31;

/// The per-channel limits of a layer with an i64 accumulator, as the decoder checks them and
/// the quantizer must respect them: `|bias| <= bias`, `multiplier >= 0`, `shift` in `shift`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChannelBounds {
    /// Largest bias magnitude.
    pub bias: i64,
    /// Accepted shifts.
    pub shift: core::ops::RangeInclusive<i32>,
}

/// The limits of the int16-activation formats.
pub const CHANNEL_BOUNDS: ChannelBounds = ChannelBounds {
    bias: MAX_BIAS_S64,
    shift: MIN_SHIFT_S64..=MAX_SHIFT_S64,
};

impl ChannelBounds {
    /// The first channel of `channels` (`(bias, multiplier, shift)`) outside the limits.
    pub(crate) fn check(
        &self,
        channels: impl Iterator<Item = (i64, i32, i32)>,
    ) -> Result<(), QuantFault> {
        for (channel, (bias, multiplier, shift)) in channels.enumerate() {
            let channel = channel as u32;
            if !(-self.bias..=self.bias).contains(&bias) {
                return Err(QuantFault::Bias { channel });
            }
            if multiplier < 0 {
                return Err(QuantFault::Multiplier { channel });
            }
            if !self.shift.contains(&shift) {
                return Err(QuantFault::Shift { channel });
            }
        }
        Ok(())
    }
}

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
#[inline]
pub fn requantize_s64(val: i64, multiplier: i32, shift: i32) -> i32 {
    let m15 = i64::from(reduce_multiplier(multiplier));
    let right = (14 - shift.clamp(MIN_SHIFT_S64, MAX_SHIFT_S64)) as u32;
    let product = val.saturating_mul(m15);
    let r = (product >> right).saturating_add(1) >> 1;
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
}

/// One int16-activation dense layer, its parameters read in place from the file.
///
/// Block layout after the 16-byte [`LayerQuant`] (both zero points 0): weights
/// `W[outputs][inputs]` row-major (int8, or int16 little-endian), then `bias: i64[outputs]`,
/// `multiplier: i32[outputs]`, `shift: i32[outputs]`, all little-endian, no padding.
#[derive(Clone, Copy, Debug)]
pub struct DenseQ16<'a> {
    desc: LayerDesc,
    quant: LayerQuant,
    width: WeightWidth,
    weights: &'a [u8],
    bias: &'a [u8],
    multiplier: &'a [u8],
    shift: &'a [u8],
}

impl<'a> DenseQ16<'a> {
    /// Views a layer block (quantization record already read); the slices must have the
    /// lengths of the layout (the decoder guarantees this).
    pub(crate) const fn new(
        desc: LayerDesc,
        quant: LayerQuant,
        width: WeightWidth,
        weights: &'a [u8],
        bias: &'a [u8],
        multiplier: &'a [u8],
        shift: &'a [u8],
    ) -> Self {
        Self {
            desc,
            quant,
            width,
            weights,
            bias,
            multiplier,
            shift,
        }
    }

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
        self.width
    }

    /// Per output channel: `(bias, multiplier, shift)`.
    pub fn channels(&self) -> impl Iterator<Item = (i64, i32, i32)> + 'a {
        i64s(self.bias)
            .zip(i32s(self.multiplier))
            .zip(i32s(self.shift))
            .map(|((b, m), s)| (b, m, s))
    }

    /// The weight code `W[output][input]`, or `None` outside the layer.
    pub fn weight(&self, output: usize, input: usize) -> Option<i32> {
        let inputs = self.desc.inputs as usize;
        if input >= inputs {
            return None;
        }
        let at = output.checked_mul(inputs)?.checked_add(input)?;
        match self.width {
            WeightWidth::I8 => self.weights.get(at).map(|&w| i32::from(w as i8)),
            WeightWidth::I16 => {
                let at = at.checked_mul(2)?;
                let b = self.weights.get(at..at + 2)?;
                Some(i32::from(i16::from_le_bytes([b[0], b[1]])))
            }
        }
    }

    /// Quantizes the (normalized) f32 input of the first layer:
    /// `q[i] = clamp(round(x[i] / input_scale), -32767, 32767)`, rounding half away from zero
    /// (`libm::roundf`).
    pub fn quantize_input(&self, x: &[f32], q: &mut [i16]) {
        let scale = self.quant.input_scale;
        for (q, &x) in q.iter_mut().zip(x) {
            // `as i32` saturates (and maps NaN to 0).
            *q = (libm::roundf(x / scale) as i32).clamp(-32767, 32767) as i16;
        }
    }

    /// Row `output`'s accumulator `bias + sum_i W[output][i] * x[i]` in i64, requantized.
    #[inline]
    fn channel(&self, row: &[u8], x: &[i16], (bias, multiplier, shift): (i64, i32, i32)) -> i32 {
        let mut acc = bias;
        match self.width {
            WeightWidth::I8 => {
                for (&w, &x) in row.iter().zip(x) {
                    acc += i64::from(i32::from(w as i8) * i32::from(x));
                }
            }
            WeightWidth::I16 => {
                for (w, &x) in row.chunks_exact(2).zip(x) {
                    let w = i16::from_le_bytes([w[0], w[1]]);
                    acc += i64::from(i32::from(w) * i32::from(x));
                }
            }
        }
        requantize_s64(acc, multiplier, shift)
    }

    /// The weight rows, one per output channel.
    fn rows(&self) -> core::slice::ChunksExact<'a, u8> {
        self.weights
            .chunks_exact((self.width.bytes() * self.desc.inputs as usize).max(1))
    }

    /// A hidden layer: int16 input to int16 output (activation fused).
    ///
    /// Identity: `clamp(v, -32767, 32767)`; ReLU: `clamp(v, 0, 32767)`; tanh:
    /// `tanh_q12_to_q15(v)` (Q0.15).
    pub fn forward(&self, x: &[i16], y: &mut [i16]) {
        debug_assert_eq!(x.len(), self.desc.inputs as usize);
        debug_assert_eq!(y.len(), self.desc.outputs as usize);
        let activation = self.desc.activation;
        for ((y, row), channel) in y.iter_mut().zip(self.rows()).zip(self.channels()) {
            let v = self.channel(row, x, channel);
            *y = match activation {
                Activation::Tanh => tanh_q12_to_q15(v),
                Activation::Relu => v.clamp(0, 32767) as i16,
                Activation::Identity => v.clamp(-32767, 32767) as i16,
            };
        }
    }

    /// The last layer: int16 input to f32 output.
    ///
    /// tanh: `tanh_q12_to_q15(v) * 2^-15`; identity: `v * output_scale`; ReLU:
    /// `max(v, 0) * output_scale` (`v` converted to f32 with one rounding).
    pub fn forward_output(&self, x: &[i16], y: &mut [f32]) {
        debug_assert_eq!(x.len(), self.desc.inputs as usize);
        debug_assert_eq!(y.len(), self.desc.outputs as usize);
        let scale = self.quant.output_scale;
        let activation = self.desc.activation;
        for ((y, row), channel) in y.iter_mut().zip(self.rows()).zip(self.channels()) {
            let v = self.channel(row, x, channel);
            *y = match activation {
                Activation::Tanh => f32::from(tanh_q12_to_q15(v)) * super::quant::TANH_OUTPUT_SCALE,
                Activation::Identity => v as f32 * scale,
                Activation::Relu => v.max(0) as f32 * scale,
            };
        }
    }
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

    #[test]
    fn requantize_s64_saturates_instead_of_overflowing() {
        assert_eq!(requantize_s64(i64::MAX, i32::MAX, 14), i32::MAX);
        assert_eq!(requantize_s64(i64::MIN, i32::MAX, 14), i32::MIN);
        for val in [i64::MIN, -1, 0, 1, i64::MAX] {
            for m in [i32::MIN, 0, 1, i32::MAX] {
                for s in [i32::MIN, -40, -31, 0, 14, 30, i32::MAX] {
                    let _ = requantize_s64(val, m, s);
                }
            }
        }
    }
}
