//! Fixed-point inference with the CMSIS-NN int8 conventions: int8 weights (symmetric,
//! per output channel), int8 activations (per tensor, with zero point), i32 accumulation,
//! requantization by a Q31 multiplier and a shift per output channel, and tanh by a table.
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
//! store int8 (tanh: scale 2^-7, zero point 0); the last layer's result goes straight to f32.
//! [`requantize`] is bit-exact with CMSIS-NN's `arm_nn_requantize` (double rounding: rounding
//! doubling high multiply, then rounding divide by a power of two, ties away from zero).

use super::format::{Activation, LayerDesc};
use super::le::{f32_at, i32_at, i32s};

/// Scale of the Q3.12 tanh input: a tanh layer requantizes its accumulator to `x * 2^12`.
pub const TANH_INPUT_SCALE: f32 = 1.0 / 4096.0;
/// Scale of a hidden tanh layer's int8 output (Q0.7, zero point 0).
pub const TANH_HIDDEN_OUTPUT_SCALE: f32 = 1.0 / 128.0;
/// Scale of the last layer's tanh output (Q0.15).
pub const TANH_OUTPUT_SCALE: f32 = 1.0 / 32768.0;
/// Largest bias magnitude accepted (keeps `bias + sum W x` inside i32 for widths up to 4096).
pub const MAX_BIAS: i32 = 1 << 30;
/// Bound on `|tanh_q12_to_q15(x) / 2^15 - tanh(x / 2^12)|` over every i32 `x`: linear
/// interpolation on a 1/32 grid (`h^2/8 * max|tanh''|` = 9.40e-5), table rounding (1.53e-5)
/// and result rounding (1.53e-5), plus saturation at |x| >= 8 (below 2.3e-7).
pub const TANH_Q15_MAX_ERROR: f64 = 1.25e-4;

/// `tanh(k / 32)` for `k = 0..=256` in Q0.15, rounded to nearest, saturated at 32767.
const TANH_TABLE: [i16; 257] = [
    0, 1024, 2045, 3063, 4075, 5079, 6073, 7056, 8025, 8980, 9919, 10840, 11743, 12625, 13486,
    14326, 15143, 15936, 16706, 17452, 18173, 18870, 19542, 20189, 20813, 21411, 21986, 22538,
    23066, 23571, 24054, 24516, 24956, 25376, 25776, 26157, 26519, 26864, 27191, 27502, 27797,
    28076, 28341, 28592, 28830, 29055, 29268, 29470, 29660, 29840, 30010, 30170, 30322, 30465,
    30600, 30727, 30847, 30960, 31067, 31167, 31262, 31351, 31435, 31515, 31589, 31659, 31726,
    31788, 31846, 31901, 31953, 32002, 32048, 32091, 32132, 32170, 32206, 32240, 32271, 32301,
    32329, 32356, 32381, 32404, 32426, 32447, 32466, 32484, 32501, 32517, 32532, 32547, 32560,
    32573, 32584, 32596, 32606, 32616, 32625, 32634, 32642, 32649, 32657, 32663, 32670, 32676,
    32681, 32686, 32691, 32696, 32700, 32704, 32708, 32712, 32715, 32718, 32721, 32724, 32727,
    32729, 32732, 32734, 32736, 32738, 32740, 32741, 32743, 32745, 32746, 32747, 32749, 32750,
    32751, 32752, 32753, 32754, 32755, 32755, 32756, 32757, 32758, 32758, 32759, 32759, 32760,
    32760, 32761, 32761, 32762, 32762, 32762, 32763, 32763, 32763, 32764, 32764, 32764, 32764,
    32765, 32765, 32765, 32765, 32765, 32766, 32766, 32766, 32766, 32766, 32766, 32766, 32766,
    32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767,
    32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767,
    32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767,
    32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767,
    32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767,
    32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767,
    32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767,
];

/// Quantization parameters of one fixed-point layer (16 bytes at the start of its block).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LayerQuant {
    /// Scale of the int8 input.
    pub input_scale: f32,
    /// Zero point of the int8 input, in `[-128, 127]`.
    pub input_zero_point: i32,
    /// Scale of the output: int8 for hidden layers, the f32 conversion factor for the last.
    pub output_scale: f32,
    /// Zero point of a hidden layer's int8 output (0 for the last layer).
    pub output_zero_point: i32,
}

impl LayerQuant {
    /// Bytes of the quantization parameters in a layer block.
    pub const BYTES: usize = 16;

    /// Reads the 16-byte little-endian record (`f32, i32, f32, i32`).
    pub fn from_le_bytes(bytes: &[u8]) -> Option<Self> {
        let field = |k: usize| bytes.get(4 * k..4 * k + 4);
        Some(Self {
            input_scale: f32_at(field(0)?),
            input_zero_point: i32_at(field(1)?),
            output_scale: f32_at(field(2)?),
            output_zero_point: i32_at(field(3)?),
        })
    }

    /// The 16-byte little-endian record.
    pub fn to_le_bytes(&self) -> [u8; 16] {
        let mut out = [0u8; 16];
        let parts = [
            self.input_scale.to_le_bytes(),
            self.input_zero_point.to_le_bytes(),
            self.output_scale.to_le_bytes(),
            self.output_zero_point.to_le_bytes(),
        ];
        for (dst, src) in out.chunks_exact_mut(4).zip(parts) {
            dst.copy_from_slice(&src);
        }
        out
    }
}

/// CMSIS-NN's `arm_nn_requantize`: `val * multiplier * 2^(shift - 31)`, rounded twice.
///
/// `multiplier` is a Q31 number (for a real ratio `m = M * 2^(shift - 31)`, `M` in
/// `[2^30, 2^31)`), `shift` in `[-31, 30]` (clamped to it). Step 1 multiplies by `2^max(shift, 0)`
/// (saturating, where CMSIS leaves overflow undefined), step 2 is the rounding doubling high
/// multiply `(x * M + 2^30) >> 31`, step 3 divides by `2^max(-shift, 0)` rounding half away
/// from zero.
#[inline]
pub fn requantize(val: i32, multiplier: i32, shift: i32) -> i32 {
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

/// tanh of the Q3.12 value `x / 2^12` as Q0.15 (`y / 2^15`), by linear interpolation in a
/// 257-entry table over `[0, 8]` (odd symmetry for negative inputs, saturation beyond 8).
/// Error bound: [`TANH_Q15_MAX_ERROR`].
#[inline]
pub fn tanh_q12_to_q15(x: i32) -> i16 {
    let a = x.unsigned_abs().min(32767);
    let index = (a >> 7) as usize;
    let frac = (a & 127) as i32;
    let lo = i32::from(TANH_TABLE.get(index).copied().unwrap_or(i16::MAX));
    let hi = i32::from(TANH_TABLE.get(index + 1).copied().unwrap_or(i16::MAX));
    let y = (lo + (((hi - lo) * frac + 64) >> 7)) as i16;
    if x < 0 { -y } else { y }
}

/// One fixed-point dense layer, its parameters read in place from the file.
///
/// Block layout after the 16-byte [`LayerQuant`]: weights `i8[outputs][inputs]` row-major,
/// then `bias: i32[outputs]`, `multiplier: i32[outputs]`, `shift: i32[outputs]`, all
/// little-endian, no padding.
#[derive(Clone, Copy, Debug)]
pub struct DenseQ8<'a> {
    desc: LayerDesc,
    quant: LayerQuant,
    weights: &'a [u8],
    bias: &'a [u8],
    multiplier: &'a [u8],
    shift: &'a [u8],
}

impl<'a> DenseQ8<'a> {
    /// Views a layer block (quantization record already read); the slices must have the
    /// lengths of the layout (the decoder guarantees this).
    pub(crate) const fn new(
        desc: LayerDesc,
        quant: LayerQuant,
        weights: &'a [u8],
        bias: &'a [u8],
        multiplier: &'a [u8],
        shift: &'a [u8],
    ) -> Self {
        Self {
            desc,
            quant,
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

    /// Per output channel: `(bias, multiplier, shift)`.
    pub fn channels(&self) -> impl Iterator<Item = (i32, i32, i32)> + 'a {
        i32s(self.bias)
            .zip(i32s(self.multiplier))
            .zip(i32s(self.shift))
            .map(|((b, m), s)| (b, m, s))
    }

    /// The int8 weight `W[output][input]`, or `None` outside the layer.
    pub fn weight(&self, output: usize, input: usize) -> Option<i8> {
        let inputs = self.desc.inputs as usize;
        if input >= inputs {
            return None;
        }
        let at = output.checked_mul(inputs)?.checked_add(input)?;
        self.weights.get(at).map(|&w| w as i8)
    }

    /// Quantizes the (normalized) f32 input of the first layer:
    /// `q[i] = clamp(round(x[i] / input_scale) + input_zero_point, -128, 127)`, rounding half
    /// away from zero (`libm::roundf`).
    pub fn quantize_input(&self, x: &[f32], q: &mut [i8]) {
        let (scale, zero) = (self.quant.input_scale, self.quant.input_zero_point);
        for (q, &x) in q.iter_mut().zip(x) {
            let code = (libm::roundf(x / scale) as i32).saturating_add(zero);
            *q = code.clamp(-128, 127) as i8;
        }
    }

    /// Row `output`'s accumulator `bias + sum_i W[output][i] * x[i]`, requantized.
    #[inline]
    fn channel(row: &[u8], x: &[i8], (bias, multiplier, shift): (i32, i32, i32)) -> i32 {
        let mut acc = bias;
        for (&w, &x) in row.iter().zip(x) {
            acc = acc.wrapping_add(i32::from(w as i8) * i32::from(x));
        }
        requantize(acc, multiplier, shift)
    }

    /// The weight rows, one per output channel.
    fn rows(&self) -> core::slice::ChunksExact<'a, u8> {
        self.weights
            .chunks_exact((self.desc.inputs as usize).max(1))
    }

    /// A hidden layer: int8 input to int8 output (activation fused, as in CMSIS-NN).
    ///
    /// Identity: `clamp(v + z_out, -128, 127)`; ReLU: the lower bound is `max(z_out, -128)`;
    /// tanh: `tanh_q12_to_q15(v) / 2^8` rounded, i.e. int8 with scale 2^-7, zero point 0.
    pub fn forward(&self, x: &[i8], y: &mut [i8]) {
        debug_assert_eq!(x.len(), self.desc.inputs as usize);
        debug_assert_eq!(y.len(), self.desc.outputs as usize);
        let zero = self.quant.output_zero_point;
        let activation = self.desc.activation;
        let low = match activation {
            Activation::Relu => zero.clamp(-128, 127),
            _ => -128,
        };
        for ((y, row), channel) in y.iter_mut().zip(self.rows()).zip(self.channels()) {
            let v = Self::channel(row, x, channel);
            *y = match activation {
                Activation::Tanh => {
                    let t = i32::from(tanh_q12_to_q15(v));
                    divide_by_power_of_two(t, 8).clamp(-128, 127) as i8
                }
                _ => v.saturating_add(zero).clamp(low, 127) as i8,
            };
        }
    }

    /// The last layer: int8 input to f32 output.
    ///
    /// tanh: `tanh_q12_to_q15(v) * 2^-15`; identity: `clamp(v, -32768, 32767) * output_scale`;
    /// ReLU: `clamp(v, 0, 32767) * output_scale`.
    pub fn forward_output(&self, x: &[i8], y: &mut [f32]) {
        debug_assert_eq!(x.len(), self.desc.inputs as usize);
        debug_assert_eq!(y.len(), self.desc.outputs as usize);
        let scale = self.quant.output_scale;
        let activation = self.desc.activation;
        for ((y, row), channel) in y.iter_mut().zip(self.rows()).zip(self.channels()) {
            let v = Self::channel(row, x, channel);
            *y = match activation {
                Activation::Tanh => f32::from(tanh_q12_to_q15(v)) * TANH_OUTPUT_SCALE,
                Activation::Identity => v.clamp(-32768, 32767) as f32 * scale,
                Activation::Relu => v.clamp(0, 32767) as f32 * scale,
            };
        }
    }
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

    #[test]
    fn table_holds_rounded_tanh() {
        for (k, &t) in TANH_TABLE.iter().enumerate() {
            let exact = ((k as f64 / 32.0).tanh() * 32768.0).round().min(32767.0);
            assert_eq!(f64::from(t), exact, "entry {k}");
        }
    }

    #[test]
    fn fixed_point_tanh_stays_within_its_stated_bound() {
        let mut worst = 0.0f64;
        for x in -40_000..=40_000 {
            let got = f64::from(tanh_q12_to_q15(x)) / 32768.0;
            let exact = (f64::from(x) / 4096.0).tanh();
            worst = worst.max((got - exact).abs());
        }
        assert!(worst <= TANH_Q15_MAX_ERROR, "max error {worst}");
        assert!(
            worst > TANH_Q15_MAX_ERROR / 4.0,
            "bound is not loose: {worst}"
        );
        assert_eq!(tanh_q12_to_q15(i32::MIN), -32767);
        assert_eq!(tanh_q12_to_q15(i32::MAX), 32767);
        assert_eq!(tanh_q12_to_q15(0), 0);
    }

    #[test]
    fn layer_quant_round_trips_its_record() {
        let q = LayerQuant {
            input_scale: 0.25,
            input_zero_point: -3,
            output_scale: 1.5,
            output_zero_point: -128,
        };
        assert_eq!(LayerQuant::from_le_bytes(&q.to_le_bytes()), Some(q));
        assert_eq!(LayerQuant::from_le_bytes(&[0; 15]), None);
    }
}
