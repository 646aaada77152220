//! The int8 format (tag 1), CMSIS-NN's s8 conventions: int8 weights (symmetric, per output
//! channel), int8 activations (per tensor, with zero point), i32 accumulation, requantization by
//! a Q31 multiplier and a shift per output channel, and tanh by a table.
//!
//! A real value `r` and its int8 code `q` relate as `r = scale * (q - zero_point)`
//! (TFLite's quantization spec). For one output channel `c` of a dense layer:
//!
//! ```text
//! acc[c] = bias[c] + sum_i W[c][i] * x[i]          (i32; bias already holds -z_in * sum_i W[c][i])
//! v[c]   = requantize(acc[c], multiplier[c], shift[c])
//!        ~= acc[c] * s_in * s_w[c] / s_target      (multiplier[c] * 2^(shift[c] - 31) = that ratio)
//! ```
//!
//! `s_target` is the layer's output scale for identity and ReLU layers, and 2^-12 for tanh
//! layers, whose `v` is the pre-activation in Q3.12 fed to [`tanh_q12_to_q15`]. Hidden layers
//! output int8 (tanh: scale 2^-7, zero point 0); the last layer's result goes straight to f32.
//! [`requantize`] is bit-exact with CMSIS-NN's `arm_nn_requantize` (double rounding: rounding
//! doubling high multiply, then rounding divide by a power of two, ties away from zero); the
//! layer computes it with `rlfc_dsp`'s int8 kernels (the sums of a chunk of channels, then their
//! requantization, with the zero point and the clamp for identity and ReLU), which give its
//! bits for every channel inside the decoder's bounds (test
//! `the_layers_requantization_is_requantize_inside_the_decoders_bounds`).
//!
//! Block layout: the 16-byte [`LayerQuant`], the weights in panels of four rows (four int8 per
//! word, stored in the input order 0, 2, 1, 3 that `SXTB16` unpacks into pairs, [`Panels`]),
//! then `bias: i32[outputs]`, `multiplier: i32[outputs]`, `shift: i32[outputs]`, each part
//! padded to 8 bytes. The activations between layers are int8 values held as i16 (the DSP's
//! multiply-adds take 16-bit pairs).

use rlfc_dsp::{GroupI8, INT8_ORDER, Int8Codes};

use super::error::{PolicyError, QuantFault, Section};
use super::format::{Activation, LayerDesc, NumberFormat};
use super::layer::{
    Block, Layer, LayerQuant, MAX_PARTS, OutputQuant, Panels, channels, positive_finite,
    push_padding, push_part, push_values, round_for_codes, typed,
};
use super::tanh::{TANH_OUTPUT_SCALE, tanh_q12_to_q15};

/// Scale of a hidden tanh layer's int8 output (Q0.7, zero point 0).
pub const TANH_HIDDEN_OUTPUT_SCALE: f32 = 1.0 / 128.0;
/// Largest bias magnitude accepted (keeps `bias + sum W x` inside i32 for widths up to 4096).
pub const MAX_BIAS: i32 = 1 << 30;

/// CMSIS-NN's `arm_nn_requantize`: `val * multiplier * 2^(shift - 31)`, rounded twice.
///
/// `multiplier` is a Q31 number (for a real ratio `m = M * 2^(shift - 31)`, `M` in
/// `[2^30, 2^31)`), `shift` in `[-31, 30]` (clamped to it). Step 1 multiplies by `2^max(shift, 0)`
/// (saturating, where CMSIS leaves overflow undefined), step 2 is the rounding doubling high
/// multiply `(x * M + 2^30) >> 31`, step 3 divides by `2^max(-shift, 0)` rounding half away
/// from zero.
///
/// A shift in `[-31, 0]` (a rescaling ratio below 1, the usual case) takes a path without the
/// left shift and its saturation: the same steps with `x = val`.
#[inline]
pub fn requantize(val: i32, multiplier: i32, shift: i32) -> i32 {
    if (-31..=0).contains(&shift) {
        let high = ((i64::from(val) * i64::from(multiplier) + (1 << 30)) >> 31) as i32;
        return divide_by_power_of_two(high, shift.unsigned_abs());
    }
    let shift = shift.clamp(-31, 30);
    let left = shift.max(0) as u32;
    let right = (-shift).max(0) as u32;
    let x = val.saturating_mul(1 << left);
    let high = ((i64::from(x) * i64::from(multiplier) + (1 << 30)) >> 31) as i32;
    divide_by_power_of_two(high, right)
}

/// CMSIS-NN's `arm_nn_divide_by_power_of_two`: `dividend / 2^exponent`, ties away from zero.
/// `exponent` in `[0, 31]` (larger values are treated as 31).
#[inline]
pub fn divide_by_power_of_two(dividend: i32, exponent: u32) -> i32 {
    let exponent = exponent.min(31);
    let mask = ((1i64 << exponent) - 1) as i32;
    let remainder = mask & dividend;
    let mut result = dividend >> exponent;
    let mut threshold = mask >> 1;
    if result < 0 {
        threshold += 1;
    }
    if remainder > threshold {
        result += 1;
    }
    result
}

/// The byte of an int8 group's word that holds input `k` of the group.
#[inline(always)]
fn slot(k: usize) -> usize {
    INT8_ORDER.get(k).copied().unwrap_or(k)
}

/// One int8 dense layer, its parameters read in place from the file.
#[derive(Clone, Copy, Debug)]
pub struct DenseInt8<'a> {
    desc: LayerDesc,
    quant: LayerQuant,
    panels: &'a [GroupI8],
    bias: &'a [i32],
    multiplier: &'a [i32],
    shift: &'a [i32],
}

impl<'a> DenseInt8<'a> {
    /// Sizes and activation.
    pub const fn desc(&self) -> LayerDesc {
        self.desc
    }

    /// The weight layout of a layer.
    pub const fn panels(desc: LayerDesc) -> Panels {
        Panels::new(desc, 4)
    }

    /// Quantization parameters.
    pub const fn quant(&self) -> LayerQuant {
        self.quant
    }

    /// Per output channel: `(bias, multiplier, shift)`.
    pub fn channels(&self) -> impl Iterator<Item = (i32, i32, i32)> + 'a {
        channels(self.bias, self.multiplier, self.shift)
    }

    /// The weight code `W[output][input]`, or `None` outside the layer.
    pub fn weight(&self, output: usize, input: usize) -> Option<i8> {
        let panels = Self::panels(self.desc);
        if input >= panels.inputs || output >= panels.outputs {
            return None;
        }
        let at = panels.index(output, input, slot);
        self.panels
            .get(at / 16)?
            .get(at / 4 % 4)?
            .get(at % 4)
            .copied()
    }

    /// Appends a layer block: `weight(o, i)` is the code of `W[o][i]`; one bias, multiplier and
    /// shift per output.
    pub fn write_block(
        desc: LayerDesc,
        quant: &LayerQuant,
        weight: impl Fn(usize, usize) -> i8,
        [bias, multiplier, shift]: [&[i32]; 3],
        out: &mut impl Extend<u8>,
    ) {
        push_part(out, &quant.to_le_bytes());
        let panels = Self::panels(desc);
        let codes = panels
            .order(slot)
            .map(|at| at.map_or(0, |(o, i)| weight(o, i)) as u8);
        let mut len = 0;
        out.extend(codes.inspect(|_| len += 1));
        push_padding(out, len);
        for values in [bias, multiplier, shift] {
            push_values(out, values.iter().map(|v| v.to_le_bytes()));
        }
    }

    /// The layer's channels for the kernels: the biases of the outputs that `y` has (at most
    /// the layer's), the multipliers and shifts. (The kernels take an input that ends in a
    /// partial group as it is: no copy to whole blocks.)
    #[inline(always)]
    fn channels_for(&self, outputs: usize) -> (&'a [i32], [&'a [i32]; 2]) {
        let bias = self.bias.get(..outputs).unwrap_or(self.bias);
        (bias, [self.multiplier, self.shift])
    }

    /// `y[o] = act(requantize(acc[o], multiplier[o], shift[o]))` for every output channel `o`
    /// that `y` has: the requantized values of a chunk of channels at a time
    /// ([`rlfc_dsp::dense_i8`]), then their activation.
    #[inline(always)]
    fn values_into<T>(&self, x: &[i16], y: &mut [T], act: impl Fn(i32) -> T) {
        let groups = Self::panels(self.desc).groups();
        let channels = self.channels_for(y.len());
        let mut y = y.iter_mut();
        rlfc_dsp::dense_i8(self.panels, groups, x, channels, |values| {
            // `values` first: it ends the zip without taking an output from `y`.
            for (&v, y) in values.iter().zip(&mut y) {
                *y = act(v);
            }
        });
    }

    /// `y[o] = codes.code(requantize(acc[o], multiplier[o], shift[o]))` for every output
    /// channel `o` that `y` has, the codes written by the requantization
    /// ([`rlfc_dsp::dense_i8_codes`]).
    #[inline(always)]
    fn codes_into(&self, x: &[i16], y: &mut [i16], codes: Int8Codes) {
        let groups = Self::panels(self.desc).groups();
        let channels = self.channels_for(y.len());
        rlfc_dsp::dense_i8_codes(self.panels, groups, x, channels, codes, y);
    }
}

impl<'a> Layer<'a> for DenseInt8<'a> {
    type Code = i16;

    const WEIGHTS: usize = 1;

    const PATH: &'static str = "rlfc_core::policy::DenseInt8";

    const WHOLE_BLOCK_INPUT: bool = true;

    fn reads(format: NumberFormat) -> bool {
        format == NumberFormat::Int8
    }

    fn block(desc: LayerDesc, _: NumberFormat) -> Block {
        let n = 4 * desc.outputs as usize;
        Block::new(&[LayerQuant::BYTES, Self::panels(desc).bytes(), n, n, n])
    }

    fn view(desc: LayerDesc, _: NumberFormat, parts: [&'a [u8]; MAX_PARTS]) -> Option<Self> {
        let [quant, weights, bias, multiplier, shift] = parts;
        let layer = Self {
            desc,
            quant: LayerQuant::from_le_bytes(quant)?,
            panels: typed(weights)?,
            bias: typed(bias)?,
            multiplier: typed(multiplier)?,
            shift: typed(shift)?,
        };
        let panels = Self::panels(desc);
        let outputs = panels.outputs;
        (layer.panels.len() == panels.count() * panels.groups()
            && [layer.bias, layer.multiplier, layer.shift]
                .iter()
                .all(|v| v.len() == outputs))
        .then_some(layer)
    }

    fn desc(&self) -> LayerDesc {
        self.desc
    }

    fn quantization(&self) -> Option<LayerQuant> {
        Some(self.quant)
    }

    fn check(
        &self,
        layer: u8,
        last: bool,
        previous: Option<OutputQuant>,
    ) -> Result<Option<OutputQuant>, PolicyError> {
        check_quant(self, last, previous)
            .map_err(|fault| PolicyError::Quantization { layer, fault })?;
        let panels = Self::panels(self.desc);
        let codes = self.panels.iter().flatten().flatten();
        for (at, (place, &w)) in panels.order(slot).zip(codes).enumerate() {
            if place.is_none() && w != 0 {
                return Err(PolicyError::Padding {
                    section: Section::Weights(layer),
                    index: at as u32,
                });
            }
        }
        Ok(Some(self.quant.output()))
    }

    /// `q[i] = clamp(round(x[i] / input_scale) + input_zero_point, -128, 127)`, rounding half
    /// away from zero (as `libm::roundf`; [`round_for_codes`]).
    fn quantize_input(&self, x: &[f32], q: &mut [i16]) {
        let (scale, zero) = (self.quant.input_scale, self.quant.input_zero_point);
        for (q, &x) in q.iter_mut().zip(x) {
            *q = round_for_codes(x / scale)
                .saturating_add(zero)
                .clamp(-128, 127) as i16;
        }
    }

    /// A hidden layer: int8 input to int8 output (activation fused, as in CMSIS-NN).
    ///
    /// Identity: `clamp(v + z_out, -128, 127)`; ReLU: the lower bound is `max(z_out, -128)`;
    /// tanh: `tanh_q12_to_q15(v) / 2^8` rounded, i.e. int8 with scale 2^-7, zero point 0.
    /// ([`Int8Codes`] gives the identity's and ReLU's codes, for a zero point in `[-128, 127]`
    /// as the decoder requires.)
    fn forward(&self, x: &[i16], y: &mut [i16]) {
        let zero = self.quant.output_zero_point;
        match self.desc.activation {
            Activation::Tanh => self.values_into(x, y, |v| {
                let t = i32::from(tanh_q12_to_q15(v));
                divide_by_power_of_two(t, 8).clamp(-128, 127) as i16
            }),
            Activation::Relu | Activation::Identity => {
                let relu = self.desc.activation == Activation::Relu;
                self.codes_into(x, y, Int8Codes { zero, relu })
            }
        }
    }

    /// The last layer: int8 input to f32 output.
    ///
    /// tanh: `tanh_q12_to_q15(v) * 2^-15`; identity: `clamp(v, -32768, 32767) * output_scale`;
    /// ReLU: `clamp(v, 0, 32767) * output_scale`.
    fn forward_output(&self, x: &[i16], y: &mut [f32]) {
        // One copy of the channel loop for every activation: the last layer has few channels.
        let scale = self.quant.output_scale;
        let activation = self.desc.activation;
        self.values_into(x, y, |v| match activation {
            Activation::Tanh => f32::from(tanh_q12_to_q15(v)) * TANH_OUTPUT_SCALE,
            Activation::Identity => v.clamp(-32768, 32767) as f32 * scale,
            Activation::Relu => v.clamp(0, 32767) as f32 * scale,
        });
    }

    fn v1_weight_bytes(desc: LayerDesc, _: NumberFormat) -> usize {
        desc.inputs as usize * desc.outputs as usize
    }

    fn upgrade_weights(desc: LayerDesc, _: NumberFormat, v1: &[u8], out: &mut impl Extend<u8>) {
        let inputs = desc.inputs as usize;
        let panels = Self::panels(desc);
        let codes = panels.order(slot).map(|at| {
            at.and_then(|(o, i)| v1.get(o * inputs + i).copied())
                .unwrap_or(0)
        });
        out.extend(codes);
        push_padding(out, panels.bytes());
    }
}

/// Checks an int8 layer's quantization record and per-channel parameters.
fn check_quant(
    layer: &DenseInt8<'_>,
    last: bool,
    previous: Option<OutputQuant>,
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
    let chained = previous.is_none_or(|(scale, zero)| {
        scale.to_bits() == q.input_scale.to_bits() && zero == q.input_zero_point
    });
    if !chained {
        return Err(QuantFault::Chain);
    }
    if layer.desc.activation == Activation::Tanh {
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

#[cfg(test)]
mod tests {
    use super::*;

    /// CMSIS-NN's reference arithmetic in i64, written out directly.
    fn reference(val: i32, multiplier: i32, shift: i32) -> i32 {
        let x = i64::from(val) << shift.max(0);
        let high = (x * i64::from(multiplier) + (1 << 30)) >> 31;
        let exponent = (-shift).max(0);
        if exponent == 0 {
            return high as i32;
        }
        // Round half away from zero.
        let d = 1i64 << exponent;
        let q = high.div_euclid(d);
        let r = high.rem_euclid(d);
        let up = if high < 0 { 2 * r > d } else { 2 * r >= d };
        (q + i64::from(up)) as i32
    }

    #[test]
    fn requantize_matches_the_cmsis_arithmetic() {
        let cases = [
            (2048, 1 << 30, -6, 16),
            (-2048, 1 << 30, -6, -16),
            (3, 1 << 30, -1, 1),   // 0.75 rounds to 1
            (-3, 1 << 30, -1, -1), // -0.75 rounds to -1
            (1, 1 << 30, -1, 1),   // 0.25: double rounding, 0.5 then 1 (as CMSIS-NN)
            (-1, 1 << 30, -1, 0),  // -0.25: -0.5 rounds up to 0 first, then 0
            (2, 1 << 30, -1, 1),   // 0.5 rounds away from zero
            (-2, 1 << 30, -1, -1), // -0.5 rounds away from zero
            (512, 1 << 30, 2, 1024),
        ];
        for (val, m, s, want) in cases {
            assert_eq!(requantize(val, m, s), want, "{val} {m} {s}");
        }
        let mut state = 0x1234_5678_u32;
        for _ in 0..100_000 {
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            let val = (state as i32) >> 8;
            let m = (1 << 30) + (state >> 2) as i32 % (1 << 30);
            let s = -((state >> 27) as i32);
            assert_eq!(requantize(val, m, s), reference(val, m, s), "{val} {m} {s}");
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

    #[test]
    fn the_layers_requantization_is_requantize_inside_the_decoders_bounds() {
        let mut next = xorshift(0x3C6E_F372_FE94_F82B);
        let edges = [
            i32::MIN,
            i32::MIN + 1,
            -(1 << 30),
            -1,
            0,
            1,
            1 << 30,
            i32::MAX,
        ];
        let multipliers = [0, 1, 1 << 30, i32::MAX - 1, i32::MAX];
        for shift in -31..=30 {
            let mut values = [0i32; 64];
            let mut m = [0i32; 64];
            for round in 0..400 {
                for (k, (v, m)) in values.iter_mut().zip(&mut m).enumerate() {
                    let r = next();
                    // Sums of every magnitude and the edges; multipliers over [0, 2^31).
                    *v = match (round + k) % 40 {
                        j @ 0..8 => edges[j],
                        j => (r as i32) >> (j - 8),
                    };
                    *m = match k % 8 {
                        j @ 0..5 => multipliers[j],
                        _ => (r >> 33) as i32 & i32::MAX,
                    };
                }
                let want: std::vec::Vec<i32> = values
                    .iter()
                    .zip(&m)
                    .map(|(&v, &m)| requantize(v, m, shift))
                    .collect();
                rlfc_dsp::requantize_i8_in_place(&mut values, &m, &[shift; 64]);
                assert_eq!(&values[..], &want[..], "shift {shift}");
            }
        }
    }

    #[test]
    fn the_layers_codes_are_the_identity_and_relu_activations() {
        let values = (-300..300).chain([i32::MIN, i32::MIN + 1, i32::MAX - 1, i32::MAX]);
        for zero in -128..=127 {
            let low = zero.clamp(-128, 127);
            for v in values.clone() {
                let relu = Int8Codes { zero, relu: true }.code(v);
                let identity = Int8Codes { zero, relu: false }.code(v);
                assert_eq!(
                    relu,
                    v.saturating_add(zero).clamp(-128, 127).max(low) as i16
                );
                assert_eq!(identity, v.saturating_add(zero).clamp(-128, 127) as i16);
            }
        }
    }

    #[test]
    fn requantize_never_panics_on_extreme_inputs() {
        for val in [i32::MIN, -1, 0, 1, i32::MAX] {
            for m in [i32::MIN, 0, 1, i32::MAX] {
                for s in [i32::MIN, -40, -31, 0, 30, 40, i32::MAX] {
                    let _ = requantize(val, m, s);
                }
            }
        }
    }
}
