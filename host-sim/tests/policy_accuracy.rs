//! Accuracy of the device kernels: f32 against an f64 reference forward pass, and the
//! fixed-point formats against f32 over 10,000 held-out observations (the bound:
//! max absolute error <= 1 % of the action range).

use rlfc_core::policy::NumberFormat;
use rlfc_host_sim::deploy::{
    ActorDesc, ErrorStats, InitStyle, LoadedPolicy, QuantizeOptions, encode_f32, measure_error,
    quantize, random_actor, random_observations,
};

/// MATLAB's actor shape with weights scaled like a trained net, actions scaled by 2.
fn matlab_actor() -> ActorDesc {
    let mut desc = random_actor(&[29, 400, 300, 6], InitStyle::Trained, 11);
    desc.action_scale = vec![2.0; 6];
    desc.input_offset = (0..29).map(|i| 0.1 * i as f32).collect();
    desc.input_scale = (0..29).map(|i| 1.0 / (1.0 + 0.05 * i as f32)).collect();
    desc
}

/// Observations in raw units: standard normal around the normalization offsets.
fn observations(desc: &ActorDesc, rows: usize, seed: u64) -> Vec<f32> {
    let n = desc.observations();
    let mut obs = random_observations(n, rows, seed);
    for row in obs.chunks_exact_mut(n) {
        for ((o, off), scale) in row
            .iter_mut()
            .zip(&desc.input_offset)
            .zip(&desc.input_scale)
        {
            *o = *o / scale + off;
        }
    }
    obs
}

/// `desc` quantized to `format` (default options) on `calibration`, and its action error
/// against the f32 `reference` on `validation`.
fn quantized_error(
    desc: &ActorDesc,
    reference: &LoadedPolicy,
    format: NumberFormat,
    calibration: &[f32],
    validation: &[f32],
) -> ErrorStats {
    let options = QuantizeOptions {
        format,
        ..QuantizeOptions::default()
    };
    let q = quantize(desc, calibration, &options).unwrap_or_else(|e| panic!("{format}: {e}"));
    let candidate = LoadedPolicy::from_bytes(q.bytes).unwrap();
    measure_error(reference, &candidate, validation).unwrap()
}

#[test]
fn f32_inference_matches_the_f64_reference_to_1e_5_relative() {
    for sizes in [[29, 400, 300, 6], [29, 64, 64, 6]] {
        let mut desc = random_actor(&sizes, InitStyle::Trained, 5);
        desc.action_scale = vec![2.0; 6];
        let policy = LoadedPolicy::from_bytes(encode_f32(&desc).unwrap()).unwrap();
        let obs = random_observations(29, 1000, 6);
        let actions = policy.forward_batch(&obs).unwrap();
        // Norm-wise relative error per observation: max_j |a32 - a64| / max_j |a64|.
        let (mut worst, mut worst_abs) = (0.0f64, 0.0f64);
        for (o, a) in obs.chunks_exact(29).zip(actions.chunks_exact(6)) {
            let want = desc.forward_f64(o);
            let norm = want.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let diff = a
                .iter()
                .zip(&want)
                .fold(0.0f64, |m, (&got, w)| m.max((f64::from(got) - w).abs()));
            worst = worst.max(diff / norm);
            worst_abs = worst_abs.max(diff);
        }
        println!(
            "{sizes:?}: f32 vs f64 over 1000 observations: max norm-wise relative error \
             {worst:.3e}, max absolute error {worst_abs:.3e}"
        );
        assert!(worst <= 1e-5, "{sizes:?}: {worst:e}");
        assert!(worst > 0.0, "the f64 reference is not independent");
    }
}

#[test]
fn fixed_point_stays_within_1_percent_of_the_action_range_on_10000_observations() {
    let desc = matlab_actor();
    let calibration = observations(&desc, 2000, 21);
    let validation = observations(&desc, 10_000, 22);
    let reference = LoadedPolicy::from_bytes(encode_f32(&desc).unwrap()).unwrap();
    // int16, int32 with 16-bit weights, and int32 with 10-bit weights (the one that fits
    // 200 KB of flash): the bound (1 % of the action range). int16x8 misses it
    // (about 2 %, from the int8 weights); its bound here only guards against regressions.
    for (format, bound) in [
        (NumberFormat::Int16, 0.01),
        (NumberFormat::Int32 { weight_bits: 16 }, 0.01),
        (NumberFormat::Int32 { weight_bits: 10 }, 0.01),
        (NumberFormat::Int16x8, 0.03),
    ] {
        let e = quantized_error(&desc, &reference, format, &calibration, &validation);
        println!(
            "{format}: {} observations, max {:.3e} mean {:.3e} = {:.3} % of the range",
            e.samples,
            e.max_abs,
            e.mean_abs,
            100.0 * e.max_fraction_of_range
        );
        assert_eq!(e.samples, 10_000);
        assert!(e.max_fraction_of_range <= bound, "{format}: {e:?}");
        assert!(
            e.max_abs > 0.0,
            "{format}: identical to f32, the test is not measuring"
        );
    }
}

#[test]
fn channels_with_almost_no_weights_and_silent_layers_still_quantize() {
    // Training with L2 decay leaves dead channels with weights of almost nothing next to their
    // bias: at the plain weight scale that bias does not fit the accumulator (this used to be
    // refused: "quantized bias ... exceeds the format's range").
    let mut desc = matlab_actor();
    let inputs = desc.layers[1].inputs;
    desc.layers[1].weights[155 * inputs..156 * inputs]
        .iter_mut()
        .for_each(|w| *w *= 1e-9);
    desc.layers[1].bias[155] = 0.05;
    // A first layer whose ReLU outputs are all 0 on the calibration set but one channel.
    let mut silent = random_actor(&[29, 64, 64, 6], InitStyle::Trained, 12);
    silent.layers[0].bias.iter_mut().for_each(|b| *b = -100.0);
    silent.layers[0].bias[3] = -99.9;
    for desc in [desc, silent] {
        let calibration = observations(&desc, 2000, 23);
        let validation = observations(&desc, 10_000, 24);
        let reference = LoadedPolicy::from_bytes(encode_f32(&desc).unwrap()).unwrap();
        for format in [
            NumberFormat::Int16,
            NumberFormat::Int32 { weight_bits: 16 },
            NumberFormat::Int16x8,
            NumberFormat::Int8,
        ] {
            let e = quantized_error(&desc, &reference, format, &calibration, &validation);
            println!(
                "{format}: max {:.3} % of the range",
                100.0 * e.max_fraction_of_range
            );
            if matches!(format, NumberFormat::Int16 | NumberFormat::Int32 { .. }) {
                assert!(e.max_fraction_of_range <= 0.01, "{format}: {e:?}");
            }
        }
    }
}

#[test]
fn tanh_hidden_layers_and_identity_outputs_quantize_within_1_percent() {
    // The other activations the format allows: tanh hidden layers (Q0.15 outputs in every
    // symmetric format) and an identity output (the error relative to the observed range).
    let mut desc = random_actor(&[8, 32, 24, 3], InitStyle::Trained, 13);
    desc.layers[0].activation = rlfc_core::policy::Activation::Tanh;
    desc.layers[2].activation = rlfc_core::policy::Activation::Identity;
    let calibration = observations(&desc, 2000, 25);
    let validation = observations(&desc, 10_000, 26);
    let reference = LoadedPolicy::from_bytes(encode_f32(&desc).unwrap()).unwrap();
    for format in [
        NumberFormat::Int16,
        NumberFormat::Int32 { weight_bits: 16 },
        NumberFormat::Int32 { weight_bits: 12 },
    ] {
        let e = quantized_error(&desc, &reference, format, &calibration, &validation);
        println!(
            "{format}: max {:.3e} = {:.3} % of the observed range",
            e.max_abs,
            100.0 * e.max_fraction_of_range
        );
        assert!(e.max_fraction_of_range <= 0.01, "{format}: {e:?}");
        assert!(e.max_abs > 0.0, "{format}: identical to f32");
    }
}

/// A format this version cannot write (int32 with weight bits outside 2..=16) is one clear
/// error, never a panic.
#[test]
fn unsupported_weight_widths_are_an_error() {
    let desc = random_actor(&[3, 8, 1], InitStyle::Trained, 5);
    let calibration = observations(&desc, 50, 6);
    for weight_bits in [0u8, 1, 17] {
        let options = QuantizeOptions {
            format: NumberFormat::Int32 { weight_bits },
            ..QuantizeOptions::default()
        };
        let err = quantize(&desc, &calibration, &options).unwrap_err();
        assert!(
            err.to_string().contains("number format"),
            "{weight_bits}: {err}"
        );
    }
}
