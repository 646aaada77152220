//! Post-training quantization to the int8 format, calibrated on recorded observations.
//!
//! Scheme (CMSIS-NN / TFLite int8 conventions, see `rlfc_core::policy::quant`):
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

use rlfc_core::policy::quant::{TANH_HIDDEN_OUTPUT_SCALE, TANH_INPUT_SCALE, TANH_OUTPUT_SCALE};
use rlfc_core::policy::{Activation, LayerQuant, NumberFormat, Policy};
use serde::Serialize;

use super::desc::{push_f32s, push_i32s, write_file};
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
    if shift < -31 {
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

/// Runs the f32 layers over `obs` and returns per layer `(min, max)` of the outputs.
fn calibrate(policy: &Policy<'_>, obs: &[f32]) -> Vec<(f32, f32)> {
    let n_obs = policy.observations();
    let mut ranges = vec![(f32::INFINITY, f32::NEG_INFINITY); policy.layers().len() + 1];
    for o in obs.chunks_exact(n_obs) {
        let mut x = vec![0.0f32; n_obs];
        policy.normalization().apply(o, &mut x);
        update(&mut ranges[0], &x);
        for (index, range) in ranges.iter_mut().skip(1).enumerate() {
            let Some(layer) = policy.dense_f32(index) else {
                break;
            };
            let mut y = vec![0.0f32; layer.desc().outputs as usize];
            layer.forward(&x, &mut y);
            update(range, &y);
            x = y;
        }
    }
    ranges
}

fn update(range: &mut (f32, f32), values: &[f32]) {
    for &v in values {
        range.0 = range.0.min(v);
        range.1 = range.1.max(v);
    }
}

/// Quantizes `desc` to an int8 policy file, calibrating activation ranges on `calibration`
/// (row-major observations, `desc.observations()` per row), and measures the action error on
/// the same observations.
pub fn quantize(desc: &ActorDesc, calibration: &[f32]) -> Result<Quantized, PolicyBuildError> {
    let n_obs = desc.observations();
    check_rows(calibration, n_obs)?;
    if calibration.is_empty() {
        return Err(PolicyBuildError::NoCalibration);
    }
    let f32_bytes = encode_f32(desc)?;
    let f32_policy = Policy::decode(&f32_bytes)?;
    let ranges = calibrate(&f32_policy, calibration);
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
        params.extend_from_slice(&quant.to_le_bytes());
        let mut codes = Vec::with_capacity(layer.weights.len());
        let (mut bias, mut multiplier, mut shift) = (Vec::new(), Vec::new(), Vec::new());
        let mut weight_scales = Vec::new();
        for (c, row) in layer.weights.chunks_exact(layer.inputs).enumerate() {
            let max_abs = row.iter().fold(0.0f32, |m, w| m.max(w.abs()));
            let s_w = if max_abs > 0.0 { max_abs / 127.0 } else { 1.0 };
            weight_scales.push(s_w);
            let row_codes: Vec<i8> = row
                .iter()
                .map(|w| (w / s_w).round().clamp(-127.0, 127.0) as i8)
                .collect();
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
            codes.extend(row_codes);
        }
        params.extend(codes.iter().map(|&q| q as u8));
        push_i32s(&mut params, &bias);
        push_i32s(&mut params, &multiplier);
        push_i32s(&mut params, &shift);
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
    let bytes = write_file(desc, NumberFormat::Int8, &params)?;
    let reference = LoadedPolicy::from_bytes(f32_bytes)?;
    let quantized = LoadedPolicy::from_bytes(bytes.clone())?;
    let calibration_error = measure_error(&reference, &quantized, calibration)?;
    Ok(Quantized {
        bytes,
        layers: report,
        calibration_error,
    })
}

fn check_rows(obs: &[f32], n_obs: usize) -> Result<(), PolicyBuildError> {
    if n_obs == 0 || obs.len() % n_obs != 0 {
        return Err(PolicyBuildError::ObservationLength {
            row: obs.len() / n_obs.max(1),
            expected: n_obs,
            found: obs.len() % n_obs.max(1),
        });
    }
    Ok(())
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
