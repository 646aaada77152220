//! How sensitive the walking biped actors are to 16-bit rounding, one tensor at a time.
//!
//! For each exported f32 actor of docs/results/task13/policies, and each tensor the int16 format
//! stores per tensor (the normalized observation, every hidden layer's output), this rounds that
//! tensor alone to the int16 grid the quantizer would give it (symmetric, step
//! `2 * calibration max / 32767`, headroom 2), keeps everything else in f32, and reports the
//! largest action change over held-out observations as a fraction of the action range. The
//! observation is also rounded per feature, as it is after the quantizer's input equalization.
//! Calibration and held-out observations are recorded as in `tests/policy_trained.rs`.
//!
//! `cargo run --release -p rlfc-host-sim --example quant_sensitivity`

use std::path::PathBuf;

use rlfc_core::policy::Activation;
use rlfc_host_sim::deploy::{ActorDesc, LoadedPolicy, load};
use rlfc_host_sim::plant::{PlantKind, make};

const HEADROOM: f32 = 2.0;
const CODES: f32 = 32767.0;

fn policy_file(algorithm: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../docs/results/task13/policies")
        .join(format!("biped-{algorithm}-best-f32.rlfp"))
}

/// Observations the f32 policy sees on the biped, episodes from `first_seed` on.
fn rollouts(policy: &LoadedPolicy, first_seed: u64, rows: usize) -> anyhow::Result<Vec<f32>> {
    let mut env = make(PlantKind::Biped)?;
    Ok(policy.record_observations(env.as_mut(), first_seed, rows)?)
}

/// Where to round: per tensor `k` (0 = the normalized observation, `k` = layer `k - 1`'s
/// output) a step, or per observation feature.
enum Rounding<'a> {
    None,
    Tensor(usize, f32),
    Features(&'a [f32]),
}

fn round_to(v: &mut [f32], step: impl Fn(usize) -> f32) {
    for (i, x) in v.iter_mut().enumerate() {
        let s = step(i);
        if s > 0.0 {
            *x = (*x / s).round() * s;
        }
    }
}

/// The actor's f32 forward pass (in f64-free plain loops) with the given rounding, returning
/// every tensor and the actions (before action scaling: tanh outputs).
fn forward(desc: &ActorDesc, affine: &[Vec<f32>; 4], obs: &[f32], r: &Rounding) -> Vec<Vec<f32>> {
    let [offset, scale, _, _] = affine;
    let mut x: Vec<f32> = obs
        .iter()
        .zip(offset)
        .zip(scale)
        .map(|((v, o), s)| (v - o) * s)
        .collect();
    match r {
        Rounding::Tensor(0, s) => round_to(&mut x, |_| *s),
        Rounding::Features(steps) => round_to(&mut x, |i| steps[i]),
        _ => {}
    }
    let mut tensors = vec![x.clone()];
    for (k, layer) in desc.layers.iter().enumerate() {
        let mut y: Vec<f32> = (0..layer.outputs)
            .map(|o| {
                let row = &layer.weights[o * layer.inputs..(o + 1) * layer.inputs];
                layer.bias[o] + row.iter().zip(&x).map(|(w, v)| w * v).sum::<f32>()
            })
            .collect();
        match layer.activation {
            Activation::Relu => y.iter_mut().for_each(|v| *v = v.max(0.0)),
            Activation::Tanh => y.iter_mut().for_each(|v| *v = v.tanh()),
            Activation::Identity => {}
        }
        if let Rounding::Tensor(t, s) = r
            && *t == k + 1
            && k + 1 < desc.layers.len()
        {
            round_to(&mut y, |_| *s);
        }
        tensors.push(y.clone());
        x = y;
    }
    tensors
}

/// `desc` with every weight row rounded to `bits`-bit symmetric codes (scale `max |row| /
/// (2^(bits-1) - 1)`).
fn round_weights(desc: &ActorDesc, bits: u32) -> ActorDesc {
    let max_code = ((1i32 << (bits - 1)) - 1) as f32;
    let mut out = desc.clone();
    for layer in &mut out.layers {
        let inputs = layer.inputs;
        for row in layer.weights.chunks_exact_mut(inputs) {
            let s = row.iter().fold(0.0f32, |m, w| m.max(w.abs())) / max_code;
            if s > 0.0 {
                row.iter_mut().for_each(|w| *w = (*w / s).round() * s);
            }
        }
    }
    out
}

fn main() -> anyhow::Result<()> {
    for algorithm in ["td3", "ddpg"] {
        let reference = load(&policy_file(algorithm))?;
        let desc = ActorDesc::from_policy(&reference.policy()?)?;
        let affine = desc.affine()?;
        let n_obs = desc.observations();
        let calibration = rollouts(&reference, 1_000, 4_000)?;
        let validation = rollouts(&reference, 2_000, 10_000)?;
        // Calibration maxima: of every tensor, and of each observation feature.
        let hidden = desc.layers.len() - 1;
        let mut tensor_max = vec![0.0f32; hidden + 1];
        let mut feature_max = vec![0.0f32; n_obs];
        for o in calibration.chunks_exact(n_obs) {
            let t = forward(&desc, &affine, o, &Rounding::None);
            for (m, v) in tensor_max.iter_mut().zip(&t) {
                *m = v.iter().fold(*m, |m, x| m.max(x.abs()));
            }
            for (m, x) in feature_max.iter_mut().zip(&t[0]) {
                *m = m.max(x.abs());
            }
        }
        let exact: Vec<Vec<f32>> = validation
            .chunks_exact(n_obs)
            .map(|o| {
                forward(&desc, &affine, o, &Rounding::None)
                    .pop()
                    .unwrap_or_default()
            })
            .collect();
        // The largest action change of `net` with rounding `r` against the exact actor.
        let max_error_of = |net: &ActorDesc, r: &Rounding| {
            validation
                .chunks_exact(n_obs)
                .zip(&exact)
                .map(|(o, a)| {
                    let b = forward(net, &affine, o, r).pop().unwrap_or_default();
                    a.iter()
                        .zip(&b)
                        .fold(0.0f32, |m, (a, b)| m.max((a - b).abs()))
                })
                .fold(0.0f32, f32::max)
                / 2.0
        };
        let max_error = |r: &Rounding| max_error_of(&desc, r);
        println!(
            "{algorithm} ({} held-out observations; max action change, % of the range):",
            validation.len() / n_obs
        );
        for (k, &m) in tensor_max.iter().enumerate() {
            let what = if k == 0 {
                "observation, one scale".to_string()
            } else {
                format!("hidden layer {k} output")
            };
            let step = HEADROOM * m / CODES;
            let e = max_error(&Rounding::Tensor(k, step));
            println!(
                "  {what:<28} max {m:>9.3}  step {step:.2e}: {:.3} %",
                100.0 * e
            );
        }
        let steps: Vec<f32> = feature_max.iter().map(|m| HEADROOM * m / CODES).collect();
        let e = max_error(&Rounding::Features(&steps));
        println!(
            "  {:<28} (as equalized): {:.3} %",
            "observation, per feature",
            100.0 * e
        );
        // The weights alone (activations in f32): every layer's rows rounded symmetrically per
        // output channel to `bits`-bit codes.
        for bits in [16u32, 12, 10, 8] {
            let e = max_error_of(&round_weights(&desc, bits), &Rounding::None);
            println!(
                "  {:<28} {bits:>2} bits per channel: {:.3} %",
                "weights (all layers)",
                100.0 * e
            );
        }
    }
    Ok(())
}
