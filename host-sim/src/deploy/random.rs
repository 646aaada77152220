//! Seeded random actors and observations: fixtures, benchmarks, quantization checks.

use rand_core::SeedableRng;
use rand_distr::{Distribution, StandardNormal, Uniform};
use rand_pcg::Pcg64Mcg;
use rlfc_core::policy::Activation;

use super::{ActorDesc, DenseLayer};

/// How random weights are drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum InitStyle {
    /// MATLAB's `createNetworks.m`: hidden weights and biases U(-1/sqrt(fan_in), 1/sqrt(fan_in)),
    /// output layer U(-5e-3, 5e-3). Untrained: the actions stay near 0.
    Matlab,
    /// Scaled like a trained net: hidden weights He-uniform U(-sqrt(6/fan_in), sqrt(6/fan_in)),
    /// biases U(-0.1, 0.1), output weights U(-a, a) with `a = sqrt(3 * 2.25 / fan_in)` so that
    /// the pre-tanh output has a standard deviation of about 1.5 on unit-variance observations
    /// (actions spread over [-1, 1], part of them saturated).
    Trained,
}

/// A random actor with layer widths `sizes` (`[obs, hidden..., act]`), ReLU hidden layers and
/// a tanh output, drawn from `Pcg64Mcg::seed_from_u64(seed)`.
pub fn random_actor(sizes: &[usize], style: InitStyle, seed: u64) -> ActorDesc {
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let n = sizes.len().saturating_sub(1);
    let layers = (0..n)
        .map(|k| {
            let (inputs, outputs) = (sizes[k], sizes[k + 1]);
            let last = k + 1 == n;
            let fan_in = inputs as f32;
            let (w, b) = match (style, last) {
                (InitStyle::Matlab, false) => (1.0 / fan_in.sqrt(), 1.0 / fan_in.sqrt()),
                (InitStyle::Matlab, true) => (5e-3, 5e-3),
                (InitStyle::Trained, false) => ((6.0 / fan_in).sqrt(), 0.1),
                (InitStyle::Trained, true) => ((3.0 * 2.25 / fan_in).sqrt(), 0.1),
            };
            let activation = if last {
                Activation::Tanh
            } else {
                Activation::Relu
            };
            DenseLayer::new(
                inputs,
                outputs,
                uniform(&mut rng, w, inputs * outputs),
                uniform(&mut rng, b, outputs),
                activation,
            )
        })
        .collect();
    let mut desc = ActorDesc::new(layers);
    desc.metadata.name = format!("random-{style:?}-{sizes:?}").to_lowercase();
    desc.metadata.seed = seed;
    desc
}

fn uniform(rng: &mut Pcg64Mcg, half_width: f32, n: usize) -> Vec<f32> {
    match Uniform::new_inclusive(-half_width, half_width) {
        Ok(dist) => (0..n).map(|_| dist.sample(rng)).collect(),
        Err(_) => vec![0.0; n],
    }
}

/// `rows` observations of `n_obs` standard-normal values, row-major.
pub fn random_observations(n_obs: usize, rows: usize, seed: u64) -> Vec<f32> {
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    (0..n_obs * rows)
        .map(|_| StandardNormal.sample(&mut rng))
        .collect()
}
