//! Post-training quantization to the fixed-point formats, calibrated on recorded observations.
//!
//! Two schemes (see `rlfc_core::policy::int8`, `rlfc_core::policy::int16` and
//! `rlfc_core::policy::int32`), both after one exact rewrite of the network: every input
//! feature is rescaled to a calibration range of 1, the factor moved into the first layer's
//! weights ([`QuantizeOptions::equalize`]).
//!
//! **int16 / int16x8** (the default is int16; int16x8 is CMSIS-NN s16 / TFLite 16x8):
//! - weights: symmetric per output channel, `s_w[c] = max_i |W[c][i]| / 127` (int16: `/ 32767`);
//! - activations: symmetric per tensor, zero point 0, `s = headroom * max |value| / 32767` from
//!   the calibration run (`headroom` keeps unseen observations from saturating: the default 2
//!   costs one of the 15 bits); hidden tanh outputs are Q0.15;
//! - bias: `round(b / (s_in s_w[c]))` in i64 (a channel whose bias would not fit, because its
//!   weights are almost zero, gets a larger `s_w[c]`);
//! - requantization: `s_in s_w[c] / s_target` as a Q31 multiplier and shift, `s_target` the
//!   output scale, or 2^-12 for tanh layers;
//! - last layer: tanh by the Q3.12 -> Q0.15 table, identity/ReLU with
//!   `s = headroom * max |y| / 2^23`.
//!
//! **int32** (int32 activations, `b`-bit packed weights) follows the same rules with
//! `s_w[c] = max_i |W[c][i]| / (2^(b-1) - 1)`, activation scales `headroom * max |value| /
//! 2^30` (hidden and last layers), biases up to 2^58 and shifts down to -62.
//!
//! **int8** (CMSIS-NN s8 / TFLite int8; kept for comparison, it misses the 1 % bound):
//!
//! Measured errors and the reasons for the default: `docs/policy-format.md`, section 7.
//!
//! - weights: symmetric per output channel, `s_w[c] = max_i |W[c][i]| / 127`, codes in
//!   `[-127, 127]`;
//! - activations: asymmetric per tensor from the calibration min/max (0 always included),
//!   `s = (max - min) / 255`, `z = round(-128 - min / s)`; a ReLU output therefore gets
//!   `z = -128` and all 256 codes for `[0, max]`; hidden tanh outputs are fixed Q0.7;
//! - bias: `round(b / (s_in s_w[c])) - z_in * sum_i q[c][i]` (the input zero point folded in);
//! - requantization: `s_in s_w[c] / s_target` as a Q31 multiplier and shift (TFLite's
//!   `QuantizeMultiplier`), `s_target` the output scale, or 2^-12 for tanh layers;
//! - last layer: identity/ReLU outputs in 16 bits with `s = max |y| / 32767`; tanh by the
//!   Q3.12 -> Q0.15 table.

use rlfc_core::policy::int8::TANH_HIDDEN_OUTPUT_SCALE;
use rlfc_core::policy::tanh::{TANH_INPUT_SCALE, TANH_OUTPUT_SCALE};
use rlfc_core::policy::{
    Activation, ChannelBounds, DenseInt8, DenseInt16, DenseInt32, HeaderField, LayerDesc,
    LayerQuant, NumberFormat, Policy, PolicyError, WeightWidth, int16, int32,
};
use rlfc_firmware_sim::PolicyBytes;
use serde::Serialize;

use super::desc::{push_f32s, write_file};
use super::gptq::{SecondMoment, quantize_rows};
use super::{ActorDesc, LoadedPolicy, PolicyBuildError, encode_f32};

/// Quantization of one layer, for the report.
#[derive(Clone, Debug, Serialize)]
pub struct LayerScales {
    /// Layer index.
    pub layer: usize,
    /// Activation.
    pub activation: String,
    /// Input scale and zero point.
    pub input_scale: f32,
    /// Input zero point.
    pub input_zero_point: i32,
    /// Output scale (hidden: int8; last: the f32 conversion factor).
    pub output_scale: f32,
    /// Output zero point.
    pub output_zero_point: i32,
    /// Smallest per-channel weight scale.
    pub weight_scale_min: f32,
    /// Largest per-channel weight scale.
    pub weight_scale_max: f32,
    /// Calibration range of the layer's f32 output (post-activation).
    pub output_min: f32,
    /// Calibration range of the layer's f32 output (post-activation).
    pub output_max: f32,
}

/// Action error of a fixed-point policy against its f32 original over a set of observations.
#[derive(Clone, Debug, Default, Serialize)]
pub struct ErrorStats {
    /// Observations compared.
    pub samples: usize,
    /// Largest `|a_int8 - a_f32|` over every action of every observation.
    pub max_abs: f32,
    /// Mean `|a_int8 - a_f32|` over every action of every observation.
    pub mean_abs: f64,
    /// Largest per-action `max |error| / range`, where the range is `2 |action_scale|` for a
    /// tanh output and the observed f32 range otherwise.
    pub max_fraction_of_range: f64,
}

/// How to quantize.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QuantizeOptions {
    /// Target format: `Int16` (default: within 1 % of the action range on the 29-400-300-6
    /// test actor and the walking TD3 actor, and the fastest accurate one on the device),
    /// `Int32 { weight_bits }` (16 bits: steep trained actors such as the walking DDPG one;
    /// 10 bits: the 400-300 actor in 200 KB of flash), `Int16x8` (about 2 %) or `Int8`.
    pub format: NumberFormat,
    /// int16x8 / int16 / int32: activation ranges are `headroom` times the largest magnitude seen
    /// in calibration, so that observations beyond the calibration set do not saturate.
    /// Default 2 (one bit of the 15).
    pub headroom: f32,
    /// Round the weights with error feedback on the calibration inputs
    /// ([`gptq`](super::gptq)) instead of to nearest. Default off: on the random test actors
    /// it lowers the mean error by about a quarter (int8, int16x8) but not the max.
    pub error_feedback: bool,
    /// Rescale every input feature to the same calibration range before quantizing
    /// ([`equalize`]; the f32 function is unchanged). Default on.
    pub equalize: bool,
}

impl Default for QuantizeOptions {
    fn default() -> Self {
        Self {
            format: NumberFormat::Int16,
            headroom: 2.0,
            error_feedback: false,
            equalize: true,
        }
    }
}

/// The result of [`quantize`].
#[derive(Clone, Debug)]
pub struct Quantized {
    /// The int8 policy file.
    pub bytes: Vec<u8>,
    /// Per-layer scales.
    pub layers: Vec<LayerScales>,
    /// Action error over the calibration observations.
    pub calibration_error: ErrorStats,
}

/// `real = multiplier * 2^(shift - 31)` with `multiplier` in `[2^30, 2^31)` (TFLite's
/// `QuantizeMultiplier`); 0 maps to `(0, 0)`, values below `2^-32` flush to `(0, 0)`.
pub fn quantize_multiplier(real: f64) -> (i32, i32) {
    quantize_multiplier_down_to(real, -31)
}

/// [`quantize_multiplier`] with shifts down to `min_shift` (values below `2^(min_shift - 1)`
/// flush to `(0, 0)`): the int32 format takes shifts down to -62.
pub fn quantize_multiplier_down_to(real: f64, min_shift: i32) -> (i32, i32) {
    if real <= 0.0 || !real.is_finite() {
        return (0, 0);
    }
    let (fraction, exponent) = libm::frexp(real);
    let mut q = (fraction * (1u64 << 31) as f64).round() as i64;
    let mut shift = exponent;
    if q == 1 << 31 {
        q /= 2;
        shift += 1;
    }
    if shift < min_shift {
        return (0, 0);
    }
    if shift > 30 {
        return (i32::MAX, 30);
    }
    (q as i32, shift)
}

/// Asymmetric int8 parameters covering `[min, max]` (0 included).
fn asymmetric(min: f32, max: f32) -> (f32, i32) {
    let (min, max) = (min.min(0.0), max.max(0.0));
    let scale = ((max - min) / 255.0).max(1e-8);
    let zero = (-128.0 - min / scale).round().clamp(-128.0, 127.0) as i32;
    (scale, zero)
}

/// What a calibration run records per layer input (index 0: the normalized observation, `k`:
/// layer `k - 1`'s output): the value range, and (for error feedback) the second moments of
/// each layer's input.
struct Calibration {
    ranges: Vec<(f32, f32)>,
    moments: Option<Vec<SecondMoment>>,
}

/// Runs the f32 layers over `obs`.
fn calibrate(policy: &Policy<'_>, obs: &[f32], moments: bool) -> Calibration {
    let n_obs = policy.observations();
    let mut ranges = vec![(f32::INFINITY, f32::NEG_INFINITY); policy.layers().len() + 1];
    let mut moments = moments.then(|| {
        policy
            .layers()
            .iter()
            .map(|l| SecondMoment::new(l.inputs as usize))
            .collect::<Vec<_>>()
    });
    for o in obs.chunks_exact(n_obs) {
        let mut x = vec![0.0f32; n_obs];
        policy.normalization().apply(o, &mut x);
        update(&mut ranges[0], &x);
        for (index, range) in ranges.iter_mut().skip(1).enumerate() {
            let Some(layer) = policy.dense_f32(index) else {
                break;
            };
            if let Some(m) = moments.as_mut().and_then(|m| m.get_mut(index)) {
                m.add(&x);
            }
            let mut y = vec![0.0f32; layer.desc().outputs as usize];
            layer.forward(&x, &mut y);
            update(range, &y);
            x = y;
        }
    }
    Calibration { ranges, moments }
}

/// The same function with every input feature rescaled to a calibration range of 1: the input
/// normalization divides feature `i` by its largest calibration magnitude `m_i`, and the first
/// layer's column `i` is multiplied by `m_i` (features never seen non-zero are left alone).
///
/// Why: the input is quantized per tensor, with one scale for all features. A trained biped
/// actor's observations span a factor of 10 or more (joint velocities up to about 6 next to
/// angles below 0.5), so the small ones kept only a few of the 15 bits; after this each uses
/// them all, and the per-channel weight scales absorb the factors. On the walking TD3 and DDPG
/// actors it cuts the max int16 error 2x to 12x (host-sim/tests/policy_trained.rs). Hidden channels are
/// not rescaled: some are silent in calibration and active later, and would then saturate.
fn equalize(
    desc: &ActorDesc,
    policy: &Policy<'_>,
    obs: &[f32],
) -> Result<ActorDesc, PolicyBuildError> {
    let n_obs = policy.observations();
    let mut input_max = vec![0.0f32; n_obs];
    let mut x = vec![0.0f32; n_obs];
    for o in obs.chunks_exact(n_obs) {
        policy.normalization().apply(o, &mut x);
        for (m, v) in input_max.iter_mut().zip(&x) {
            *m = m.max(v.abs());
        }
    }
    let [offset, mut scale, action_scale, action_offset] = desc.affine()?;
    let mut out = desc.clone();
    if let Some(first) = out.layers.first_mut() {
        for (i, &m) in input_max.iter().enumerate() {
            if m.is_finite() && m > 0.0 {
                scale[i] /= m;
                first
                    .weights
                    .iter_mut()
                    .skip(i)
                    .step_by(first.inputs)
                    .for_each(|w| *w *= m);
            }
        }
    }
    out.input_offset = offset;
    out.input_scale = scale;
    out.action_scale = action_scale;
    out.action_offset = action_offset;
    Ok(out)
}

/// Per-channel weight scales `max_i |W[c][i]| / max_code` (1 for an all-zero row), raised where
/// needed so that the channel's bias fits the accumulator (`|b| / (s_in s_w) <= bias_limit`),
/// and the codes: plain rounding, or with error feedback when `moment` is given.
///
/// A raised scale only coarsens weights that are negligible next to their bias: a bias of more
/// than `bias_limit` (2^39 for int16) accumulator units dwarfs `sum_i q_i x_i`, which is at most
/// `inputs * 2^30` units. This is the case of a channel whose weights training has decayed to
/// almost nothing.
fn layer_codes(
    layer: &super::DenseLayer,
    max_code: i32,
    s_in: f32,
    bias_limit: f64,
    moment: Option<&SecondMoment>,
) -> (Vec<i32>, Vec<f32>) {
    let scales: Vec<f32> = layer
        .weights
        .chunks_exact(layer.inputs)
        .zip(&layer.bias)
        .map(|(row, &b)| {
            let max_abs = row.iter().fold(0.0f32, |m, w| m.max(w.abs()));
            let plain = if max_abs > 0.0 {
                max_abs / max_code as f32
            } else {
                1.0
            };
            let floor = (f64::from(b.abs()) / (f64::from(s_in) * bias_limit)) as f32;
            // Above the floor by a margin, so that rounding cannot push the bias back out.
            plain.max(floor * 1.001)
        })
        .collect();
    let codes = match moment {
        Some(h) => quantize_rows(&layer.weights, layer.inputs, &scales, max_code, h),
        None => {
            let limit = max_code as f32;
            layer
                .weights
                .chunks_exact(layer.inputs)
                .zip(&scales)
                .flat_map(|(row, &s)| {
                    row.iter()
                        .map(move |w| (w / s).round().clamp(-limit, limit) as i32)
                })
                .collect()
        }
    };
    (codes, scales)
}

fn update(range: &mut (f32, f32), values: &[f32]) {
    for &v in values {
        range.0 = range.0.min(v);
        range.1 = range.1.max(v);
    }
}

impl QuantizeOptions {
    /// Checks the options before any calibration work: the headroom must be finite and `>= 1`.
    pub fn validate(&self) -> Result<(), PolicyBuildError> {
        if !(self.headroom.is_finite() && self.headroom >= 1.0) {
            return Err(PolicyBuildError::Headroom(self.headroom));
        }
        Ok(())
    }
}

/// Quantizes `desc` to a fixed-point policy file in `options.format`, calibrating activation
/// ranges on `calibration` (row-major observations, `desc.observations()` per row), and
/// measures the action error on the same observations.
pub fn quantize(
    desc: &ActorDesc,
    calibration: &[f32],
    options: &QuantizeOptions,
) -> Result<Quantized, PolicyBuildError> {
    let n_obs = desc.observations();
    check_rows(calibration, n_obs)?;
    if calibration.is_empty() {
        return Err(PolicyBuildError::NoCalibration);
    }
    options.validate()?;
    // The decoder's own test (int32 weight bits in [2, 16]), before any scale is computed.
    if !options.format.is_supported() {
        return Err(PolicyError::MalformedHeader {
            field: HeaderField::NumberFormat,
        }
        .into());
    }
    let f32_bytes = encode_f32(desc)?;
    let f32_file = PolicyBytes::new(&f32_bytes)?;
    let f32_policy = f32_file.policy()?;
    let equalized;
    let (desc, calib) = if options.equalize {
        equalized = equalize(desc, &f32_policy, calibration)?;
        let file = PolicyBytes::new(&encode_f32(&equalized)?)?;
        (
            &equalized,
            calibrate(&file.policy()?, calibration, options.error_feedback),
        )
    } else {
        (
            desc,
            calibrate(&f32_policy, calibration, options.error_feedback),
        )
    };
    let scheme = match (
        options.format.int16_weights(),
        options.format.int32_weight_bits(),
    ) {
        (Some(width), _) => Some(Symmetric::Int16(width)),
        (_, Some(bits)) => Some(Symmetric::Int32(bits)),
        _ => None,
    };
    let (params, layers) = match (options.format, scheme) {
        (NumberFormat::Int8, _) => int8_params(desc, &calib)?,
        (_, Some(scheme)) => symmetric_params(desc, &calib, scheme, options.headroom)?,
        (format, None) => return Err(PolicyBuildError::NotFixedPoint(format)),
    };
    let bytes = write_file(desc, options.format, &params)?;
    let reference = LoadedPolicy::from_bytes(f32_bytes)?;
    let quantized = LoadedPolicy::from_bytes(bytes.clone())?;
    let calibration_error = measure_error(&reference, &quantized, calibration)?;
    Ok(Quantized {
        bytes,
        layers,
        calibration_error,
    })
}

/// The formats with symmetric activations and i64 accumulators: int16 activations with int8
/// or int16 weights, or int32 activations with packed weights of some bits.
#[derive(Clone, Copy, Debug)]
enum Symmetric {
    /// int16 activations (formats int16x8 and int16), weights of this width.
    Int16(WeightWidth),
    /// int32 activations, packed weights of this many bits.
    Int32(u8),
}

impl Symmetric {
    /// Largest weight code.
    fn weight_max_code(self) -> i32 {
        match self {
            Self::Int16(width) => width.max_code(),
            Self::Int32(bits) => (1 << (bits - 1)) - 1,
        }
    }

    /// Codes for `headroom * max |value|` of a hidden tensor (int32: 2^30, a bit below the
    /// i32 range, so that f32 rounding of a scale cannot reach it), and of the last layer's
    /// identity or ReLU output (int16 activations: 2^23, exact in f32).
    fn codes(self, last: bool) -> f32 {
        match (self, last) {
            (Self::Int16(_), false) => 32767.0,
            (Self::Int16(_), true) => (1u32 << 23) as f32,
            (Self::Int32(_), _) => (1u32 << 30) as f32,
        }
    }

    /// The per-channel limits the decoder checks.
    fn bounds(self) -> &'static ChannelBounds {
        match self {
            Self::Int16(_) => &int16::CHANNEL_BOUNDS,
            Self::Int32(_) => &int32::CHANNEL_BOUNDS,
        }
    }

    fn max_bias(self) -> i64 {
        self.bounds().bias
    }

    /// The requantization multiplier and shift for `ratio` (`None`: the shift is too large).
    fn multiplier(self, ratio: f64) -> Option<(i32, i32)> {
        let shifts = &self.bounds().shift;
        let (m, s) = quantize_multiplier_down_to(ratio, *shifts.start());
        (s <= *shifts.end()).then_some((m, s))
    }

    /// Appends a layer block in this scheme's format (the layer types own the layout).
    #[allow(clippy::too_many_arguments)]
    fn write_block(
        self,
        layer: LayerDesc,
        quant: &LayerQuant,
        codes: &[i32],
        bias: &[i64],
        multiplier: &[i32],
        shift: &[i32],
        params: &mut Vec<u8>,
    ) {
        let inputs = layer.inputs as usize;
        match self {
            Self::Int16(width) => DenseInt16::write_block(
                layer,
                width,
                quant,
                |o, i| codes[o * inputs + i],
                bias,
                [multiplier, shift],
                params,
            ),
            Self::Int32(bits) => {
                DenseInt32::write_block(bits, quant, codes, bias, [multiplier, shift], params)
            }
        }
    }
}

/// The int16x8 / int16 / int32 parameter block and the per-layer report.
fn symmetric_params(
    desc: &ActorDesc,
    calib: &Calibration,
    scheme: Symmetric,
    headroom: f32,
) -> Result<(Vec<u8>, Vec<LayerScales>), PolicyBuildError> {
    let ranges = &calib.ranges;
    let [input_offset, input_scale, action_scale, action_offset] = desc.affine()?;
    let symmetric = |(min, max): (f32, f32), codes: f32| {
        (headroom * min.abs().max(max.abs()) / codes).max(1e-12)
    };
    let mut params = Vec::new();
    push_f32s(&mut params, &input_offset);
    push_f32s(&mut params, &input_scale);
    let mut report = Vec::new();
    let mut s_in = symmetric(ranges[0], scheme.codes(false));
    let last = desc.layers.len() - 1;
    for (index, layer) in desc.layers.iter().enumerate() {
        let (out_min, out_max) = ranges[index + 1];
        let moment = calib.moments.as_ref().and_then(|m| m.get(index));
        let (codes, weight_scales) = layer_codes(
            layer,
            scheme.weight_max_code(),
            s_in,
            (scheme.max_bias() / 2) as f64,
            moment,
        );
        // A layer that stayed (almost) silent in calibration would get an output scale so small
        // that the requantization ratio leaves the multiplier's range: keep the ratio <= 2^12.
        let ratio_floor = weight_scales.iter().fold(0.0f32, |m, &s| m.max(s)) * s_in / 4096.0;
        let s_out = match (layer.activation, index == last) {
            (Activation::Tanh, _) => TANH_OUTPUT_SCALE,
            (_, last) => symmetric((out_min, out_max), scheme.codes(last)).max(ratio_floor),
        };
        let s_target = if layer.activation == Activation::Tanh {
            TANH_INPUT_SCALE
        } else {
            s_out
        };
        let quant = LayerQuant {
            input_scale: s_in,
            input_zero_point: 0,
            output_scale: s_out,
            output_zero_point: 0,
        };
        let (mut bias, mut multiplier, mut shift) = (Vec::new(), Vec::new(), Vec::new());
        for (c, &s_w) in weight_scales.iter().enumerate() {
            let acc_scale = f64::from(s_in) * f64::from(s_w);
            let b = (f64::from(layer.bias[c]) / acc_scale).round();
            if b.is_nan() || b.abs() > scheme.max_bias() as f64 {
                return Err(PolicyBuildError::BiasOverflow {
                    layer: index,
                    channel: c,
                    value: b as i64,
                });
            }
            bias.push(b as i64);
            let ratio = acc_scale / f64::from(s_target);
            let (m, s) = scheme
                .multiplier(ratio)
                .ok_or(PolicyBuildError::RatioOverflow {
                    layer: index,
                    channel: c,
                    ratio,
                })?;
            multiplier.push(m);
            shift.push(s);
        }
        let desc_l = LayerDesc::new(layer.inputs as u32, layer.outputs as u32, layer.activation);
        scheme.write_block(
            desc_l,
            &quant,
            &codes,
            &bias,
            &multiplier,
            &shift,
            &mut params,
        );
        report.push(LayerScales {
            layer: index,
            activation: layer.activation.to_string(),
            input_scale: s_in,
            input_zero_point: 0,
            output_scale: s_out,
            output_zero_point: 0,
            weight_scale_min: weight_scales.iter().copied().fold(f32::INFINITY, f32::min),
            weight_scale_max: weight_scales.iter().copied().fold(0.0, f32::max),
            output_min: out_min,
            output_max: out_max,
        });
        s_in = s_out;
    }
    push_f32s(&mut params, &action_scale);
    push_f32s(&mut params, &action_offset);
    Ok((params, report))
}

/// The int8 parameter block and the per-layer report.
fn int8_params(
    desc: &ActorDesc,
    calib: &Calibration,
) -> Result<(Vec<u8>, Vec<LayerScales>), PolicyBuildError> {
    let ranges = &calib.ranges;
    let [input_offset, input_scale, action_scale, action_offset] = desc.affine()?;

    let mut params = Vec::new();
    push_f32s(&mut params, &input_offset);
    push_f32s(&mut params, &input_scale);
    let mut report = Vec::new();
    let (mut s_in, mut z_in) = asymmetric(ranges[0].0, ranges[0].1);
    let last = desc.layers.len() - 1;
    for (index, layer) in desc.layers.iter().enumerate() {
        let (out_min, out_max) = ranges[index + 1];
        let (s_out, z_out) = match (layer.activation, index == last) {
            (Activation::Tanh, false) => (TANH_HIDDEN_OUTPUT_SCALE, 0),
            (Activation::Tanh, true) => (TANH_OUTPUT_SCALE, 0),
            (_, false) => asymmetric(out_min, out_max),
            (_, true) => ((out_min.abs().max(out_max.abs()) / 32767.0).max(1e-8), 0),
        };
        let s_target = if layer.activation == Activation::Tanh {
            TANH_INPUT_SCALE
        } else {
            s_out
        };
        let quant = LayerQuant {
            input_scale: s_in,
            input_zero_point: z_in,
            output_scale: s_out,
            output_zero_point: z_out,
        };
        let (mut bias, mut multiplier, mut shift) = (Vec::new(), Vec::new(), Vec::new());
        let moment = calib.moments.as_ref().and_then(|m| m.get(index));
        let (codes, weight_scales) = layer_codes(layer, 127, s_in, f64::from(1u32 << 29), moment);
        for (c, (&s_w, row_codes)) in weight_scales
            .iter()
            .zip(codes.chunks_exact(layer.inputs))
            .enumerate()
        {
            let code_sum: i64 = row_codes.iter().map(|&q| i64::from(q)).sum();
            let acc_scale = f64::from(s_in) * f64::from(s_w);
            let b =
                (f64::from(layer.bias[c]) / acc_scale).round() as i64 - i64::from(z_in) * code_sum;
            if b.abs() > 1 << 30 {
                return Err(PolicyBuildError::BiasOverflow {
                    layer: index,
                    channel: c,
                    value: b,
                });
            }
            bias.push(b as i32);
            let (m, s) = quantize_multiplier(acc_scale / f64::from(s_target));
            multiplier.push(m);
            shift.push(s);
        }
        let desc_l = LayerDesc::new(layer.inputs as u32, layer.outputs as u32, layer.activation);
        let inputs = layer.inputs;
        DenseInt8::write_block(
            desc_l,
            &quant,
            |o, i| codes[o * inputs + i] as i8,
            [&bias, &multiplier, &shift],
            &mut params,
        );
        report.push(LayerScales {
            layer: index,
            activation: layer.activation.to_string(),
            input_scale: s_in,
            input_zero_point: z_in,
            output_scale: s_out,
            output_zero_point: z_out,
            weight_scale_min: weight_scales.iter().copied().fold(f32::INFINITY, f32::min),
            weight_scale_max: weight_scales.iter().copied().fold(0.0, f32::max),
            output_min: out_min,
            output_max: out_max,
        });
        (s_in, z_in) = (s_out, z_out);
    }
    push_f32s(&mut params, &action_scale);
    push_f32s(&mut params, &action_offset);
    Ok((params, report))
}

fn check_rows(obs: &[f32], n_obs: usize) -> Result<(), PolicyBuildError> {
    if n_obs == 0 || !obs.len().is_multiple_of(n_obs) {
        return Err(PolicyBuildError::ObservationLength {
            row: obs.len() / n_obs.max(1),
            expected: n_obs,
            found: obs.len() % n_obs.max(1),
        });
    }
    Ok(())
}

/// The fixed-point file of `reference`'s actor `desc`, quantized on `calibration`, and its action
/// error against `reference` on `held_out` (when given): the step `rlfc policy quantize` and the
/// Task 13 export share.
pub fn quantize_and_measure(
    desc: &ActorDesc,
    reference: &LoadedPolicy,
    calibration: &[f32],
    held_out: Option<&[f32]>,
    options: &QuantizeOptions,
) -> Result<(Quantized, Option<ErrorStats>), PolicyBuildError> {
    let quantized = quantize(desc, calibration, options)?;
    let error = match held_out {
        Some(obs) => {
            let candidate = LoadedPolicy::from_bytes(quantized.bytes.clone())?;
            Some(measure_error(reference, &candidate, obs)?)
        }
        None => None,
    };
    Ok((quantized, error))
}

/// Action error of `candidate` against `reference` over `obs` (row-major).
pub fn measure_error(
    reference: &LoadedPolicy,
    candidate: &LoadedPolicy,
    obs: &[f32],
) -> Result<ErrorStats, PolicyBuildError> {
    check_rows(obs, reference.observations())?;
    let a = reference.forward_batch(obs)?;
    let b = candidate.forward_batch(obs)?;
    let n_act = reference.actions();
    let policy = reference.policy()?;
    let tanh_out = policy.layers().last().map(|l| l.activation) == Some(Activation::Tanh);
    let scales: Vec<f32> = policy.action_scaling().scales().collect();
    let mut ranges = vec![(f32::INFINITY, f32::NEG_INFINITY); n_act];
    let mut max_err = vec![0.0f32; n_act];
    let (mut sum, mut max_abs) = (0.0f64, 0.0f32);
    for (ra, rb) in a.chunks_exact(n_act).zip(b.chunks_exact(n_act)) {
        for j in 0..n_act {
            let e = (ra[j] - rb[j]).abs();
            sum += f64::from(e);
            max_abs = max_abs.max(e);
            max_err[j] = max_err[j].max(e);
            ranges[j].0 = ranges[j].0.min(ra[j]);
            ranges[j].1 = ranges[j].1.max(ra[j]);
        }
    }
    let max_fraction_of_range = (0..n_act)
        .map(|j| {
            let range = if tanh_out {
                2.0 * scales[j].abs()
            } else {
                ranges[j].1 - ranges[j].0
            };
            f64::from(max_err[j]) / f64::from(range).max(1e-12)
        })
        .fold(0.0, f64::max);
    Ok(ErrorStats {
        samples: a.len() / n_act.max(1),
        max_abs,
        mean_abs: sum / a.len().max(1) as f64,
        max_fraction_of_range,
    })
}
