//! Weight rounding with error feedback (GPTQ, Frantar et al. 2023, "OPTQ: Accurate
//! Quantization for Generative Pre-trained Transformers"): the weights of each output channel
//! are quantized one input at a time, and each rounding error is compensated on the inputs
//! not yet quantized, weighted by the calibration inputs' second moments, so that the layer's
//! *output* on calibration data moves as little as possible (rather than each weight).
//!
//! With `H = E[x x^T] + lambda I` (the layer input's second-moment matrix, damped) and `U` the
//! upper Cholesky factor of `H^-1` (`H^-1 = U^T U`), for each row `w` and `i = 0..n`:
//!
//! ```text
//! q_i  = clamp(round(w_i / s), -max, max)
//! e    = (w_i - s q_i) / U[i][i]
//! w_j -= e U[i][j]            for j > i
//! ```
//!
//! The scale `s` (per channel, from the original weights) is unchanged, so the file format is
//! the same as with plain rounding; only the codes differ.

/// Accumulates `E[x x^T]` of a layer's inputs (row-major `n x n`, f64).
#[derive(Clone, Debug)]
pub struct SecondMoment {
    n: usize,
    sum: Vec<f64>,
    count: usize,
}

impl SecondMoment {
    /// An empty accumulator for `n` inputs.
    pub fn new(n: usize) -> Self {
        Self {
            n,
            sum: vec![0.0; n * n],
            count: 0,
        }
    }

    /// Adds one input vector (upper triangle only; mirrored in [`SecondMoment::matrix`]).
    pub fn add(&mut self, x: &[f32]) {
        for (i, &xi) in x.iter().enumerate().take(self.n) {
            if xi == 0.0 {
                continue; // ReLU zeros: most of the work skipped
            }
            let xi = f64::from(xi);
            let row = &mut self.sum[i * self.n..(i + 1) * self.n];
            for (s, &xj) in row.iter_mut().zip(x).skip(i) {
                *s += xi * f64::from(xj);
            }
        }
        self.count += 1;
    }

    /// The symmetric mean matrix.
    pub fn matrix(&self) -> Vec<f64> {
        let n = self.n;
        let scale = 1.0 / self.count.max(1) as f64;
        let mut m = vec![0.0; n * n];
        for i in 0..n {
            for j in i..n {
                let v = self.sum[i * n + j] * scale;
                m[i * n + j] = v;
                m[j * n + i] = v;
            }
        }
        m
    }
}

/// In-place lower Cholesky factor `A = L L^T` of a symmetric positive definite `n x n`
/// matrix (the upper triangle is zeroed). `false` if `A` is not positive definite.
fn cholesky_lower(a: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if d.is_nan() || d <= 0.0 {
            return false;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / d;
        }
        for k in j + 1..n {
            a[j * n + k] = 0.0;
        }
    }
    true
}

/// `U` with `H^-1 = U^T U` (upper triangular, row-major), for the damped `h`.
fn inverse_cholesky_upper(mut h: Vec<f64>, n: usize, damping: f64) -> Option<Vec<f64>> {
    let mean_diag = (0..n).map(|i| h[i * n + i]).sum::<f64>() / n.max(1) as f64;
    let lambda = (damping * mean_diag).max(1e-12);
    for i in 0..n {
        // Inputs that are always 0 (dead ReLU units) get a unit diagonal: their weights
        // never matter, and H stays invertible.
        if h[i * n + i] == 0.0 {
            h[i * n + i] = 1.0;
        }
        h[i * n + i] += lambda;
    }
    if !cholesky_lower(&mut h, n) {
        return None;
    }
    // L^-1 by forward substitution (lower triangular).
    let l = h;
    let mut linv = vec![0.0; n * n];
    for j in 0..n {
        linv[j * n + j] = 1.0 / l[j * n + j];
        for i in j + 1..n {
            let mut s = 0.0;
            for k in j..i {
                s += l[i * n + k] * linv[k * n + j];
            }
            linv[i * n + j] = -s / l[i * n + i];
        }
    }
    // H^-1 = L^-T L^-1.
    let mut hinv = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..=i {
            let mut s = 0.0;
            for k in i..n {
                s += linv[k * n + i] * linv[k * n + j];
            }
            hinv[i * n + j] = s;
            hinv[j * n + i] = s;
        }
    }
    // H^-1 = M M^T (M lower) = U^T U with U = M^T.
    if !cholesky_lower(&mut hinv, n) {
        return None;
    }
    let mut u = vec![0.0; n * n];
    for i in 0..n {
        for j in i..n {
            u[i * n + j] = hinv[j * n + i];
        }
    }
    Some(u)
}

/// Codes of every row of `weights` (`[outputs][inputs]`) with error feedback, given each
/// row's scale. Falls back to plain rounding if `h` is not positive definite.
pub fn quantize_rows(
    weights: &[f32],
    inputs: usize,
    scales: &[f32],
    max_code: i32,
    h: &SecondMoment,
) -> Vec<i32> {
    let limit = f64::from(max_code);
    let round = |w: f64, s: f64| (w / s).round().clamp(-limit, limit);
    let Some(u) = inverse_cholesky_upper(h.matrix(), inputs, 0.01) else {
        return weights
            .chunks_exact(inputs)
            .zip(scales)
            .flat_map(|(row, &s)| {
                row.iter()
                    .map(move |&w| round(f64::from(w), f64::from(s)) as i32)
            })
            .collect();
    };
    let mut codes = Vec::with_capacity(weights.len());
    for (row, &s) in weights.chunks_exact(inputs).zip(scales) {
        let s = f64::from(s);
        let mut w: Vec<f64> = row.iter().map(|&v| f64::from(v)).collect();
        for i in 0..inputs {
            let q = round(w[i], s);
            codes.push(q as i32);
            let e = (w[i] - s * q) / u[i * inputs + i];
            for j in i + 1..inputs {
                w[j] -= e * u[i * inputs + j];
            }
        }
    }
    codes
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_of_a_known_matrix() {
        let mut a = vec![4.0, 2.0, 2.0, 3.0];
        assert!(cholesky_lower(&mut a, 2));
        assert_eq!(a, vec![2.0, 0.0, 1.0, 2f64.sqrt()]);
        let mut b = vec![1.0, 2.0, 2.0, 1.0];
        assert!(!cholesky_lower(&mut b, 2));
    }

    #[test]
    fn inverse_factor_reproduces_the_inverse() {
        let h = vec![4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0];
        let u = inverse_cholesky_upper(h.clone(), 3, 0.0).unwrap();
        // (U^T U) H = I
        for i in 0..3 {
            for j in 0..3 {
                let mut s = 0.0;
                for k in 0..3 {
                    let hinv_ik: f64 = (0..3).map(|m| u[m * 3 + i] * u[m * 3 + k]).sum();
                    s += hinv_ik * h[k * 3 + j];
                }
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((s - want).abs() < 1e-9, "{i} {j} {s}");
            }
        }
    }

    #[test]
    fn error_feedback_lowers_the_output_error_on_correlated_inputs() {
        // Inputs 0 and 1 are nearly equal: rounding errors on them can cancel.
        let mut h = SecondMoment::new(2);
        let mut state = 1u32;
        let mut xs = Vec::new();
        for _ in 0..500 {
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            let a = (state >> 8) as f32 / (1 << 24) as f32 - 0.5;
            let x = [a, a * 0.98];
            h.add(&x);
            xs.push(x);
        }
        let w = [0.3f32, 0.3];
        let s = 0.2f32; // coarse: codes 1.5 -> round to 2 each without feedback
        let plain: Vec<i32> = w.iter().map(|v| (v / s).round() as i32).collect();
        let fed = quantize_rows(&w, 2, &[s], 127, &h);
        let err = |codes: &[i32]| -> f32 {
            xs.iter()
                .map(|x| {
                    let exact = w[0] * x[0] + w[1] * x[1];
                    let q = s * (codes[0] as f32 * x[0] + codes[1] as f32 * x[1]);
                    (exact - q).powi(2)
                })
                .sum()
        };
        assert!(err(&fed) < 0.5 * err(&plain), "{fed:?} vs {plain:?}");
    }
}
