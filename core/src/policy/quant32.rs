//! Fixed-point inference with int32 activations and bit-packed weights of 2 to 16 bits
//! (format `Int32`): the format for actors that int16 activations cannot serve, and for
//! large actors whose int16 weights do not fit the flash.
//!
//! - weights: symmetric per output channel, `b`-bit two's-complement codes (`b` = the
//!   format's `weight_bits`, the same for every layer), packed into a little-endian bit
//!   stream (code `k` of the layer occupies bits `k b .. k b + b`, bit `j` of the stream being
//!   bit `j % 8` of byte `j / 8`), rows one after the other, the last byte zero-padded;
//! - activations: int32 codes, symmetric per tensor, zero point 0 (`r = scale * q`, `|q| <=
//!   2^31 - 1`); hidden tanh outputs are Q0.15 (scale 2^-15);
//! - per channel `c`: i64 bias, and a Q31 multiplier and a shift for
//!   `s_in * s_w[c] / s_target`, applied as one rounding of an i128 product:
//!
//! ```text
//! acc[c] = bias[c] + sum_i W[c][i] * x[i]             (i64: |W| <= 2^15, |x| < 2^31, <= 4096 inputs)
//! v[c]   = requantize_q31(acc[c], multiplier[c], shift[c])
//!        = round_half_up(acc[c] * multiplier[c] * 2^(shift[c] - 31))      saturated to i32
//! ```
//!
//! `s_target` is the output scale for identity and ReLU layers and 2^-12 for tanh layers
//! (the Q3.12 input of [`tanh_q12_to_q15`]). The last layer's `v` goes to f32 as in the
//! int16 formats.
//!
//! Why: the walking biped actors are so steep that a 16-bit grid on any one activation tensor
//! costs about half of the 1 % error budget (`docs/policy-format.md`, section 7); 31-bit
//! codes remove that error, leaving the weights' rounding. And packing the weights in fewer
//! bits than 16 is what lets MATLAB's 29-400-300-6 actor fit 200 KB of flash.

use super::format::{Activation, LayerDesc};
use super::le::{i32s, i64s};
use super::quant::{LayerQuant, TANH_OUTPUT_SCALE, tanh_q12_to_q15};
use super::quant16::ChannelBounds;

/// Fewest weight bits a file may declare.
pub const MIN_WEIGHT_BITS: u8 = 2;
/// Most weight bits a file may declare.
pub const MAX_WEIGHT_BITS: u8 = 16;
/// Largest activation code magnitude.
pub const MAX_CODE_Q32: i32 = i32::MAX;
/// Largest bias magnitude accepted (2^58): with `|W| <= 2^15`, `|x| < 2^31` and at most 4096
/// inputs, `|sum_i W x| < 2^58`, so `|acc| < 2^59` fits i64 and `acc * multiplier` fits i128.
pub const MAX_BIAS_Q32: i64 = 1 << 58;
/// Smallest shift accepted (the right shift `31 - shift` stays below 94).
pub const MIN_SHIFT_Q32: i32 = -62;
/// Largest shift accepted (the right shift `31 - shift` stays at least 1).
pub const MAX_SHIFT_Q32: i32 = 30;
/// The per-channel limits of the int32 format.
pub const CHANNEL_BOUNDS: ChannelBounds = ChannelBounds {
    bias: MAX_BIAS_Q32,
    shift: MIN_SHIFT_Q32..=MAX_SHIFT_Q32,
};

/// `acc * multiplier * 2^(shift - 31)`, rounded half up once, saturated to i32. `shift` is
/// clamped to `[-62, 30]`. Exact: the product is formed in i128.
#[inline]
pub fn requantize_q31(acc: i64, multiplier: i32, shift: i32) -> i32 {
    let right = (31 - shift.clamp(MIN_SHIFT_Q32, MAX_SHIFT_Q32)) as u32;
    let product = i128::from(acc) * i128::from(multiplier);
    let r = (product + (1i128 << (right - 1))) >> right;
    r.clamp(i128::from(i32::MIN), i128::from(i32::MAX)) as i32
}

/// Bytes of `count` packed `bits`-bit codes: `ceil(count * bits / 8)`.
pub const fn packed_bytes(count: u64, bits: u8) -> u64 {
    (count * bits as u64).div_ceil(8)
}

/// The `bits`-bit two's-complement code that starts at bit `bit` of the little-endian stream
/// `bytes`, sign-extended (bits past the end read as 0). One unaligned 32-bit window holds it:
/// `bit % 8 + bits <= 23`.
#[inline(always)]
fn code_at(bytes: &[u8], bit: usize, bits: u32) -> i32 {
    let at = bit / 8;
    let window = match bytes.get(at..at + 4) {
        Some(&[a, b, c, d]) => u32::from_le_bytes([a, b, c, d]),
        _ => {
            let byte = |k: usize| u32::from(bytes.get(at + k).copied().unwrap_or(0));
            byte(0) | byte(1) << 8 | byte(2) << 16
        }
    };
    let unused = 32 - bits;
    (((window >> (bit % 8)) << unused) as i32) >> unused
}

/// Writes `codes` as a packed little-endian bit stream of `bits`-bit two's-complement codes
/// (the host quantizer's writer; [`DenseQ32`] reads it).
pub fn pack_codes(codes: impl IntoIterator<Item = i32>, bits: u8, out: &mut impl Extend<u8>) {
    let bits = u32::from(bits.clamp(MIN_WEIGHT_BITS, MAX_WEIGHT_BITS));
    let mask = (1u32 << bits) - 1;
    let (mut buffer, mut have) = (0u32, 0u32);
    for code in codes {
        buffer |= (code as u32 & mask) << have;
        have += bits;
        while have >= 8 {
            out.extend([buffer as u8]);
            buffer >>= 8;
            have -= 8;
        }
    }
    if have > 0 {
        out.extend([buffer as u8]);
    }
}

/// One int32-activation dense layer, its parameters read in place from the file.
///
/// Block layout after the 16-byte [`LayerQuant`] (both zero points 0): the packed weights
/// `W[outputs][inputs]` ([`packed_bytes`]`(outputs * inputs, bits)` bytes), then `bias:
/// i64[outputs]`, `multiplier: i32[outputs]`, `shift: i32[outputs]`, all little-endian, no
/// padding.
#[derive(Clone, Copy, Debug)]
pub struct DenseQ32<'a> {
    desc: LayerDesc,
    quant: LayerQuant,
    bits: u8,
    weights: &'a [u8],
    bias: &'a [u8],
    multiplier: &'a [u8],
    shift: &'a [u8],
}

impl<'a> DenseQ32<'a> {
    /// Views a layer block (quantization record already read); the slices must have the
    /// lengths of the layout (the decoder guarantees this).
    #[allow(clippy::too_many_arguments)]
    pub(crate) const fn new(
        desc: LayerDesc,
        quant: LayerQuant,
        bits: u8,
        weights: &'a [u8],
        bias: &'a [u8],
        multiplier: &'a [u8],
        shift: &'a [u8],
    ) -> Self {
        Self {
            desc,
            quant,
            bits,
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

    /// Bits per weight code.
    pub const fn weight_bits(&self) -> u8 {
        self.bits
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
        let (inputs, outputs) = (self.desc.inputs as usize, self.desc.outputs as usize);
        if input >= inputs || output >= outputs {
            return None;
        }
        let bits = u32::from(self.bits.clamp(MIN_WEIGHT_BITS, MAX_WEIGHT_BITS));
        let bit = (output * inputs + input).checked_mul(bits as usize)?;
        Some(code_at(self.weights, bit, bits))
    }

    /// Quantizes the (normalized) f32 input of the first layer:
    /// `q[i] = clamp(round(x[i] / input_scale), -(2^31 - 1), 2^31 - 1)`, rounding half away
    /// from zero (`libm::roundf`; NaN maps to 0).
    pub fn quantize_input(&self, x: &[f32], q: &mut [i32]) {
        let scale = self.quant.input_scale;
        for (q, &x) in q.iter_mut().zip(x) {
            // `as i32` saturates (and maps NaN to 0).
            *q = (libm::roundf(x / scale) as i32).max(-MAX_CODE_Q32);
        }
    }

    /// Every channel's requantized accumulator, in order, passed to `out`.
    #[inline]
    fn channels_into(&self, x: &[i32], mut out: impl FnMut(usize, i32)) {
        for (c, channel) in self.channels().enumerate() {
            out(c, self.channel(c, x, channel));
        }
    }

    /// Channel `c`'s requantized accumulator. 16- and 8-bit codes are whole bytes and are read
    /// directly; other widths one 32-bit window per code ([`code_at`]). One copy of the loops
    /// (not inlined) serves the hidden and the output layers.
    #[inline(never)]
    fn channel(&self, c: usize, x: &[i32], (bias, multiplier, shift): (i64, i32, i32)) -> i32 {
        let inputs = x.len();
        let mut acc = bias;
        match self.bits {
            16 => {
                let row = self.weights.get(2 * c * inputs..2 * (c + 1) * inputs);
                for (w, &x) in row.unwrap_or_default().chunks_exact(2).zip(x) {
                    acc += i64::from(i16::from_le_bytes([w[0], w[1]])) * i64::from(x);
                }
            }
            8 => {
                let row = self.weights.get(c * inputs..(c + 1) * inputs);
                for (&w, &x) in row.unwrap_or_default().iter().zip(x) {
                    acc += i64::from(w as i8) * i64::from(x);
                }
            }
            _ => {
                let bits = u32::from(self.bits.clamp(MIN_WEIGHT_BITS, MAX_WEIGHT_BITS));
                let mut bit = c * inputs * bits as usize;
                for &x in x {
                    acc += i64::from(code_at(self.weights, bit, bits)) * i64::from(x);
                    bit += bits as usize;
                }
            }
        }
        requantize_q31(acc, multiplier, shift)
    }

    /// A hidden layer: int32 input to int32 output (activation fused).
    ///
    /// Identity: `max(v, -(2^31 - 1))`; ReLU: `max(v, 0)`; tanh: `tanh_q12_to_q15(v)` (Q0.15).
    pub fn forward(&self, x: &[i32], y: &mut [i32]) {
        debug_assert_eq!(x.len(), self.desc.inputs as usize);
        debug_assert_eq!(y.len(), self.desc.outputs as usize);
        let activation = self.desc.activation;
        self.channels_into(x, |c, v| {
            if let Some(y) = y.get_mut(c) {
                *y = match activation {
                    Activation::Tanh => i32::from(tanh_q12_to_q15(v)),
                    Activation::Relu => v.max(0),
                    Activation::Identity => v.max(-MAX_CODE_Q32),
                };
            }
        });
    }

    /// The last layer: int32 input to f32 output.
    ///
    /// tanh: `tanh_q12_to_q15(v) * 2^-15`; identity: `v * output_scale`; ReLU:
    /// `max(v, 0) * output_scale` (`v` converted to f32 with one rounding).
    pub fn forward_output(&self, x: &[i32], y: &mut [f32]) {
        debug_assert_eq!(x.len(), self.desc.inputs as usize);
        debug_assert_eq!(y.len(), self.desc.outputs as usize);
        let scale = self.quant.output_scale;
        let activation = self.desc.activation;
        self.channels_into(x, |c, v| {
            if let Some(y) = y.get_mut(c) {
                *y = match activation {
                    Activation::Tanh => f32::from(tanh_q12_to_q15(v)) * TANH_OUTPUT_SCALE,
                    Activation::Identity => v as f32 * scale,
                    Activation::Relu => v.max(0) as f32 * scale,
                };
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::vec::Vec;

    #[test]
    fn packed_codes_round_trip_at_every_width() {
        for bits in MIN_WEIGHT_BITS..=MAX_WEIGHT_BITS {
            let max = (1i32 << (bits - 1)) - 1;
            let codes: Vec<i32> = (0..257)
                .map(|k| (k * 7919) % (2 * max + 2) - max - 1)
                .collect();
            let mut bytes = Vec::new();
            pack_codes(codes.iter().copied(), bits, &mut bytes);
            assert_eq!(bytes.len() as u64, packed_bytes(codes.len() as u64, bits));
            let b = u32::from(bits);
            let read: Vec<i32> = (0..codes.len())
                .map(|k| code_at(&bytes, k * b as usize, b))
                .collect();
            assert_eq!(read, codes, "{bits} bits");
        }
    }

    #[test]
    fn ten_bit_codes_have_the_documented_bytes() {
        // 1 = 0b00_0000_0001, -1 = 0b11_1111_1111, 5 = 0b00_0000_0101: bits 0..30, LSB first.
        let mut bytes = Vec::new();
        pack_codes([1, -1, 5], 10, &mut bytes);
        assert_eq!(bytes, [0x01, 0xFC, 0x5F, 0x00]);
    }

    /// The requantization in f64 for values where f64 is exact enough.
    #[test]
    fn requantize_q31_rounds_once_and_saturates() {
        assert_eq!(requantize_q31(4096, 1 << 30, -6), 32); // 4096 * 0.5 / 64
        assert_eq!(requantize_q31(3, 1 << 30, 0), 2); // 1.5 rounds half up
        assert_eq!(requantize_q31(-3, 1 << 30, 0), -1); // -1.5 rounds half up
        assert_eq!(requantize_q31(1 << 40, 1 << 30, -30), 1 << 9);
        assert_eq!(requantize_q31(MAX_BIAS_Q32 * 2, i32::MAX, 30), i32::MAX);
        assert_eq!(requantize_q31(-MAX_BIAS_Q32 * 2, i32::MAX, 30), i32::MIN);
        let mut state = 0x9E37_79B9_7F4A_7C15_u64;
        for _ in 0..100_000 {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            let acc = (state as i64) >> 20;
            let m = (1 << 30) + ((state >> 33) as i32 & ((1 << 30) - 1));
            let s = -(((state >> 7) & 31) as i32) - 20;
            let exact = acc as f64 * m as f64 * 2f64.powi(s - 31);
            let got = requantize_q31(acc, m, s);
            if exact.abs() < 2e9 {
                assert!(
                    (f64::from(got) - exact).abs() <= 0.5 + 1e-6,
                    "{acc} {m} {s}"
                );
            }
        }
    }
}
