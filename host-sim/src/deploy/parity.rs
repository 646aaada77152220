//! Comparing another forward pass (the host training network's) with the core kernels.

use serde::Serialize;

use super::{LoadedPolicy, PolicyBuildError};

/// How far two forward passes are apart over a set of observations.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Parity {
    /// Observations compared.
    pub samples: usize,
    /// Outputs that are bit-identical.
    pub identical: usize,
    /// Outputs compared.
    pub outputs: usize,
    /// Largest distance in units in the last place (f32 ordering distance).
    pub max_ulp: u32,
    /// Largest absolute difference.
    pub max_abs: f32,
}

/// Distance between two f32 values in ulps (0 for equal values, `u32::MAX` if one is NaN).
pub fn ulp_distance(a: f32, b: f32) -> u32 {
    if a.is_nan() || b.is_nan() {
        return u32::MAX;
    }
    // Map the sign-magnitude bit patterns to a monotone integer line.
    let key = |x: f32| {
        let bits = x.to_bits() as i32;
        if bits < 0 { i32::MIN - bits } else { bits }
    };
    key(a).abs_diff(key(b))
}

/// Runs `other` (e.g. the trainer's own actor forward) and the core kernels on `policy` over
/// `obs` (row-major) and reports how far they are apart. The hook for the check "the host
/// training network's forward pass matches bit for bit or within 1 ulp".
pub fn compare_forward(
    policy: &LoadedPolicy,
    obs: &[f32],
    mut other: impl FnMut(&[f32], &mut [f32]),
) -> Result<Parity, PolicyBuildError> {
    let core = policy.forward_batch(obs)?;
    let (n_obs, n_act) = (policy.observations(), policy.actions());
    let mut parity = Parity::default();
    let mut out = vec![0.0f32; n_act];
    for (o, a) in obs.chunks_exact(n_obs).zip(core.chunks_exact(n_act)) {
        other(o, &mut out);
        parity.samples += 1;
        for (&x, &y) in a.iter().zip(&out) {
            parity.outputs += 1;
            parity.identical += usize::from(x.to_bits() == y.to_bits());
            parity.max_ulp = parity.max_ulp.max(ulp_distance(x, y));
            parity.max_abs = parity.max_abs.max((x - y).abs());
        }
    }
    Ok(parity)
}
