//! A trainable multilayer perceptron with batched forward and backward passes, and an optional
//! second input joined at one layer: the critic's action.
//!
//! Layout. All parameters of a network live in one flat `Vec<f32>`, layer after layer: the weight
//! matrix `W` of layer `l` is row-major `[inputs][outputs]` (so a batch of row vectors `X`, one
//! sample per row, maps to `Y = f(X W + b)`), then its bias `[outputs]`. Per sample this is
//! `y = f(W^T x + b)`: the row-major `[out][in]` matrix of a policy file is `W` transposed
//! ([`Mlp::layer_out_in`]). Activations are row-major `[batch][features]`. This layout was the
//! fastest of the four (weights `[in][out]` or `[out][in]`, activations batch- or feature-major)
//! on the training shapes (docs/performance.md).
//!
//! Side input. A network may take a second input `s` (the critic's action) that joins layer `j`
//! before its activation: `h_j = f(h_{j-1} W_j + b_j + s W_s [+ b_s])`. With `j = 0` and no bias
//! of its own this is exactly the concatenated input `[x, s]` of Stable-Baselines3's critic; with
//! `j` = the last hidden layer and a bias it is MATLAB's two-path critic (observation path
//! FC400-ReLU-FC300 plus action path FC300, summed, ReLU, FC1).

use std::ops::Range;

use rand_core::Rng;
use serde::{Deserialize, Serialize};

use super::gemm::{Op, Precision, matmul_in};

/// An elementwise activation function.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Activation {
    /// `f(z) = z`.
    Identity,
    /// `f(z) = max(z, 0)`.
    Relu,
    /// `f(z) = tanh(z)`.
    Tanh,
}

impl Activation {
    /// Applies the function in place.
    fn apply(self, z: &mut [f32]) {
        match self {
            Activation::Identity => {}
            Activation::Relu => z.iter_mut().for_each(|v| *v = v.max(0.0)),
            Activation::Tanh => z.iter_mut().for_each(|v| *v = v.tanh()),
        }
    }

    /// The same function as the device computes it (`rlfc_core`'s f32 kernel).
    pub fn device(self) -> rlfc_core::policy::Activation {
        match self {
            Activation::Identity => rlfc_core::policy::Activation::Identity,
            Activation::Relu => rlfc_core::policy::Activation::Relu,
            Activation::Tanh => rlfc_core::policy::Activation::Tanh,
        }
    }

    /// Turns `d = dL/dy` into `dL/dz` in place, from the activation's output `y = f(z)`.
    fn backward(self, y: &[f32], d: &mut [f32]) {
        match self {
            Activation::Identity => {}
            Activation::Relu => d
                .iter_mut()
                .zip(y)
                .for_each(|(d, &y)| *d = if y > 0.0 { *d } else { 0.0 }),
            Activation::Tanh => d.iter_mut().zip(y).for_each(|(d, &y)| *d *= 1.0 - y * y),
        }
    }
}

/// How a network's parameters are drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Init {
    /// MATLAB's biped example (`createNetworks.m`): hidden layers' weights and biases
    /// `U(-1/sqrt(fan_in), 1/sqrt(fan_in))`, the output layer's `U(-5e-3, 5e-3)`.
    Matlab,
    /// PyTorch's `nn.Linear` default (SB3, sfujim, CleanRL): every layer's weights and biases
    /// `U(-1/sqrt(fan_in), 1/sqrt(fan_in))`.
    Torch,
}

/// One fully connected layer inside a network's flat parameter vector.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Dense {
    /// Input features.
    pub inputs: usize,
    /// Output features.
    pub outputs: usize,
    /// Activation applied to the output.
    pub activation: Activation,
    /// Offset of `W` (`[inputs][outputs]`, row-major) in the parameter vector.
    pub weight: usize,
    /// Offset of `b` (`[outputs]`) in the parameter vector.
    pub bias: usize,
}

/// The second input and where it joins.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Side {
    /// Side input features (the action dimension).
    pub inputs: usize,
    /// Index of the layer whose pre-activation receives `s W_s (+ b_s)`.
    pub at_layer: usize,
    /// Offset of `W_s` (`[inputs][outputs of at_layer]`, row-major).
    pub weight: usize,
    /// Offset of `b_s`, if the side path has a bias of its own (MATLAB's action path does; a
    /// concatenated input does not).
    pub bias: Option<usize>,
}

/// The shape of a network: what [`Mlp::new`] builds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MlpSpec {
    /// Input features.
    pub inputs: usize,
    /// Hidden layer widths, e.g. `[400, 300]`.
    pub hidden: Vec<usize>,
    /// Output features.
    pub outputs: usize,
    /// Activation of every hidden layer.
    pub hidden_activation: Activation,
    /// Activation of the output layer.
    pub output_activation: Activation,
    /// A second input: `(features, joining layer, own bias)`.
    pub side: Option<SideSpec>,
}

/// Where a second input joins (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SideSpec {
    /// Side input features.
    pub inputs: usize,
    /// Index of the joining layer (0 = the first layer).
    pub at_layer: usize,
    /// Whether the side path has its own bias.
    pub bias: bool,
}

/// A trainable MLP: layout plus the flat parameter vector.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Mlp {
    /// Input features.
    pub inputs: usize,
    /// The layers, input to output.
    pub layers: Vec<Dense>,
    /// The second input, if any.
    pub side: Option<Side>,
    /// Every parameter, in the layout of the module docs.
    pub params: Vec<f32>,
    /// The parameter tensors (each weight matrix and each bias vector) as `(offset, len)`: the
    /// unit of MATLAB's per-parameter gradient clipping.
    pub tensors: Vec<(usize, usize)>,
}

/// A network's buffers for one batch: the input copies, every layer's output and every layer's
/// gradient. Allocated once for a batch capacity; passes do not allocate.
#[derive(Clone, Debug)]
pub struct Tape {
    capacity: usize,
    precision: Precision,
    batch: usize,
    input: Vec<f32>,
    side: Vec<f32>,
    outs: Vec<Vec<f32>>,
    grads: Vec<Vec<f32>>,
}

impl Tape {
    /// The same buffers, with the large products of the passes in `precision` (f32 unless
    /// set; see [`Precision`]).
    pub fn with_precision(mut self, precision: Precision) -> Self {
        self.precision = precision;
        self
    }

    /// The batch size of the last forward pass.
    pub fn batch(&self) -> usize {
        self.batch
    }

    /// The output of the last forward pass, `[batch][outputs]`.
    pub fn output(&self) -> &[f32] {
        let last = self.outs.last().map(|v| v.as_slice()).unwrap_or(&[]);
        &last[..self.batch * (last.len() / self.capacity.max(1))]
    }
}

/// `U(-bound, bound)` from 24 random bits.
fn uniform(rng: &mut impl Rng, bound: f32) -> f32 {
    let u = (rng.next_u32() >> 8) as f32 * (1.0 / 16_777_216.0);
    bound * (2.0 * u - 1.0)
}

/// Adds `b` to every row of `z` (`[rows][b.len()]`).
fn add_rows(z: &mut [f32], b: &[f32]) {
    for row in z.chunks_exact_mut(b.len()) {
        row.iter_mut().zip(b).for_each(|(z, b)| *z += b);
    }
}

/// `db = sum over rows of g` (`g` is `[rows][db.len()]`).
fn column_sums(g: &[f32], db: &mut [f32]) {
    db.fill(0.0);
    for row in g.chunks_exact(db.len()) {
        db.iter_mut().zip(row).for_each(|(d, g)| *d += g);
    }
}

impl Mlp {
    /// Builds a network of shape `spec` with parameters drawn by `init` from `rng`.
    ///
    /// The fan-in of a layer is its number of inputs; a side input without its own bias is a
    /// block of the joined layer's weights (a concatenated input), so both blocks get the fan-in
    /// `inputs + side inputs`. Parameters are drawn layer by layer, `W` then `b` (side `W_s`,
    /// `b_s` right after the joined layer's).
    pub fn new(spec: &MlpSpec, init: Init, rng: &mut impl Rng) -> Self {
        let mut widths = vec![spec.inputs];
        widths.extend(&spec.hidden);
        widths.push(spec.outputs);
        let n_layers = widths.len() - 1;
        let mut offset = 0;
        let mut tensors = Vec::new();
        let mut take = |len: usize, tensors: &mut Vec<(usize, usize)>| {
            let at = offset;
            offset += len;
            tensors.push((at, len));
            at
        };
        let mut layers = Vec::with_capacity(n_layers);
        let mut side = None;
        for l in 0..n_layers {
            let (inputs, outputs) = (widths[l], widths[l + 1]);
            let weight = take(inputs * outputs, &mut tensors);
            let bias = take(outputs, &mut tensors);
            let activation = if l + 1 == n_layers {
                spec.output_activation
            } else {
                spec.hidden_activation
            };
            layers.push(Dense {
                inputs,
                outputs,
                activation,
                weight,
                bias,
            });
            if let Some(s) = spec.side.filter(|s| s.at_layer == l) {
                let weight = take(s.inputs * outputs, &mut tensors);
                let bias = s.bias.then(|| take(outputs, &mut tensors));
                side = Some(Side {
                    inputs: s.inputs,
                    at_layer: l,
                    weight,
                    bias,
                });
            }
        }
        let mut net = Self {
            inputs: spec.inputs,
            layers,
            side,
            params: vec![0.0; offset],
            tensors,
        };
        net.init(init, rng);
        net
    }

    /// Redraws every parameter (see [`Mlp::new`]).
    fn init(&mut self, init: Init, rng: &mut impl Rng) {
        let n_layers = self.layers.len();
        for l in 0..n_layers {
            let layer = self.layers[l].clone();
            let side = self.side.clone().filter(|s| s.at_layer == l);
            let concat = side.as_ref().is_some_and(|s| s.bias.is_none());
            let fan_in = layer.inputs
                + if concat {
                    side.as_ref().map_or(0, |s| s.inputs)
                } else {
                    0
                };
            let bound = |fan_in: usize| {
                if init == Init::Matlab && l + 1 == n_layers {
                    5e-3
                } else {
                    1.0 / (fan_in as f32).sqrt()
                }
            };
            let b = bound(fan_in);
            let w = layer.weight..layer.weight + layer.inputs * layer.outputs;
            self.params[w].iter_mut().for_each(|p| *p = uniform(rng, b));
            let bias = layer.bias..layer.bias + layer.outputs;
            self.params[bias]
                .iter_mut()
                .for_each(|p| *p = uniform(rng, b));
            if let Some(s) = side {
                let bs = if concat { b } else { bound(s.inputs) };
                let w = s.weight..s.weight + s.inputs * layer.outputs;
                self.params[w]
                    .iter_mut()
                    .for_each(|p| *p = uniform(rng, bs));
                if let Some(off) = s.bias {
                    let r = off..off + layer.outputs;
                    self.params[r]
                        .iter_mut()
                        .for_each(|p| *p = uniform(rng, bs));
                }
            }
        }
    }

    /// Output features.
    pub fn outputs(&self) -> usize {
        self.layers.last().map_or(0, |l| l.outputs)
    }

    /// Side input features (0 without a side input).
    pub fn side_inputs(&self) -> usize {
        self.side.as_ref().map_or(0, |s| s.inputs)
    }

    /// Multiply-accumulates of one forward pass for one sample.
    pub fn macs_per_sample(&self) -> usize {
        let side = self
            .side
            .as_ref()
            .map_or(0, |s| s.inputs * self.layers[s.at_layer].outputs);
        self.layers
            .iter()
            .map(|l| l.inputs * l.outputs)
            .sum::<usize>()
            + side
    }

    /// Buffers for batches of up to `capacity` samples.
    pub fn tape(&self, capacity: usize) -> Tape {
        Tape {
            capacity,
            precision: Precision::F32,
            batch: 0,
            input: vec![0.0; capacity * self.inputs],
            side: vec![0.0; capacity * self.side_inputs()],
            outs: self
                .layers
                .iter()
                .map(|l| vec![0.0; capacity * l.outputs])
                .collect(),
            grads: self
                .layers
                .iter()
                .map(|l| vec![0.0; capacity * l.outputs])
                .collect(),
        }
    }

    /// The parameter ranges of layer `l`'s weight and bias.
    pub fn layer_ranges(&self, l: usize) -> (Range<usize>, Range<usize>) {
        let d = &self.layers[l];
        (
            d.weight..d.weight + d.inputs * d.outputs,
            d.bias..d.bias + d.outputs,
        )
    }

    /// Layer `l`'s weights as a row-major `[outputs][inputs]` matrix (per sample `y = W x + b`),
    /// the layout of a policy file.
    pub fn layer_out_in(&self, l: usize) -> Vec<f32> {
        let d = &self.layers[l];
        let w = &self.params[d.weight..d.weight + d.inputs * d.outputs];
        let mut out = vec![0.0; w.len()];
        for i in 0..d.inputs {
            for o in 0..d.outputs {
                out[o * d.inputs + i] = w[i * d.outputs + o];
            }
        }
        out
    }

    /// Forward pass over a batch: `x` is `[batch][inputs]`, `side` is `[batch][side inputs]`
    /// (empty without a side input). Returns the output `[batch][outputs]`, which stays in the
    /// tape for [`Mlp::backward`].
    pub fn forward<'t>(
        &self,
        x: &[f32],
        side: &[f32],
        batch: usize,
        tape: &'t mut Tape,
    ) -> &'t [f32] {
        assert!(batch <= tape.capacity, "batch exceeds the tape's capacity");
        assert_eq!(x.len(), batch * self.inputs, "input length");
        assert_eq!(side.len(), batch * self.side_inputs(), "side input length");
        tape.batch = batch;
        tape.input[..x.len()].copy_from_slice(x);
        tape.side[..side.len()].copy_from_slice(side);
        let precision = tape.precision;
        let Tape {
            input,
            side: side_in,
            outs,
            ..
        } = tape;
        for (l, layer) in self.layers.iter().enumerate() {
            let (done, rest) = outs.split_at_mut(l);
            let input: &[f32] = if l == 0 { input } else { &done[l - 1] };
            let z = &mut rest[0][..batch * layer.outputs];
            // z = b + X W (+ s W_s + b_s), then y = f(z).
            for row in z.chunks_exact_mut(layer.outputs) {
                row.copy_from_slice(&self.params[layer.bias..layer.bias + layer.outputs]);
            }
            let w = &self.params[layer.weight..layer.weight + layer.inputs * layer.outputs];
            matmul_in(
                precision,
                Op::N,
                Op::N,
                batch,
                layer.inputs,
                layer.outputs,
                input,
                layer.inputs,
                w,
                layer.outputs,
                z,
                layer.outputs,
                true,
            );
            if let Some(s) = self.side.as_ref().filter(|s| s.at_layer == l) {
                if let Some(b) = s.bias {
                    add_rows(z, &self.params[b..b + layer.outputs]);
                }
                let ws = &self.params[s.weight..s.weight + s.inputs * layer.outputs];
                matmul_in(
                    precision,
                    Op::N,
                    Op::N,
                    batch,
                    s.inputs,
                    layer.outputs,
                    side_in,
                    s.inputs,
                    ws,
                    layer.outputs,
                    z,
                    layer.outputs,
                    true,
                );
            }
            layer.activation.apply(z);
        }
        tape.output()
    }

    /// Forward pass of one sample in the device's arithmetic: the summation order and the
    /// functions of `rlfc_core`'s f32 kernel (`acc = 0; acc += W[o][i] x[i]` for `i` in order,
    /// then `act(acc + b[o])`, tanh by `libm::tanhf`, no fused multiply-add), so that an exported
    /// policy file computes these very bits on the host and on a Cortex-M4F. The agent acts with
    /// this pass; training batches use [`Mlp::forward`], whose blocked GEMM sums in another order
    /// (a few 1e-7 apart).
    ///
    /// Each output still accumulates over its inputs in order; the loop runs input-major so that
    /// the `[inputs][outputs]` weights are read contiguously and the adds vectorize across
    /// outputs. The output stays in the tape as for a batch of 1. Networks with a side input are
    /// not supported (the actor has none).
    pub fn forward_sample<'t>(&self, x: &[f32], tape: &'t mut Tape) -> &'t [f32] {
        assert!(self.side.is_none(), "forward_sample: a side input");
        assert!(tape.capacity >= 1, "forward_sample: an empty tape");
        assert_eq!(x.len(), self.inputs, "input length");
        tape.batch = 1;
        tape.input[..x.len()].copy_from_slice(x);
        let Tape { input, outs, .. } = tape;
        for (l, layer) in self.layers.iter().enumerate() {
            let (done, rest) = outs.split_at_mut(l);
            let input: &[f32] = if l == 0 {
                &input[..layer.inputs]
            } else {
                &done[l - 1][..layer.inputs]
            };
            let z = &mut rest[0][..layer.outputs];
            z.fill(0.0);
            let w = &self.params[layer.weight..layer.weight + layer.inputs * layer.outputs];
            for (row, &xi) in w.chunks_exact(layer.outputs).zip(input) {
                z.iter_mut().zip(row).for_each(|(z, &w)| *z += w * xi);
            }
            let device = layer.activation.device();
            let b = &self.params[layer.bias..layer.bias + layer.outputs];
            z.iter_mut()
                .zip(b)
                .for_each(|(z, &b)| *z = device.apply(*z + b));
        }
        tape.output()
    }

    /// Backward pass of the last forward pass, from `d_out = dL/dy` (`[batch][outputs]`).
    ///
    /// - `grads` (length = parameters): if given, overwritten with `dL/dparams`.
    /// - `d_side` (`[batch][side inputs]`): if given, overwritten with `dL/ds`.
    ///
    /// Without `grads`, only the layers down to the side input's are visited: the actor step
    /// needs `dQ/da` and nothing of the critic's own gradient.
    ///
    /// One function for the whole backward pass, layer by layer from the output: the tape,
    /// the gradient buffers and the side input are indexed together, and splitting the loop
    /// would pass all of them around.
    pub fn backward(
        &self,
        tape: &mut Tape,
        d_out: &[f32],
        mut grads: Option<&mut [f32]>,
        mut d_side: Option<&mut [f32]>,
    ) {
        let batch = tape.batch;
        let n = self.layers.len();
        assert_eq!(
            d_out.len(),
            batch * self.outputs(),
            "output gradient length"
        );
        if let Some(g) = grads.as_deref() {
            assert_eq!(g.len(), self.params.len(), "gradient length");
        }
        let stop = match (&grads, &self.side) {
            (None, Some(s)) if d_side.is_some() => s.at_layer,
            _ => 0,
        };
        tape.grads[n - 1][..d_out.len()].copy_from_slice(d_out);
        let precision = tape.precision;
        let Tape {
            input,
            side: side_in,
            outs,
            grads: tape_grads,
            ..
        } = tape;
        for l in (stop..n).rev() {
            let layer = &self.layers[l];
            let (below, here) = tape_grads.split_at_mut(l);
            let g = &mut here[0][..batch * layer.outputs];
            // dL/dz = dL/dy * f'(z)
            layer
                .activation
                .backward(&outs[l][..batch * layer.outputs], g);
            let input: &[f32] = if l == 0 { input } else { &outs[l - 1] };
            if let Some(grads) = grads.as_deref_mut() {
                // dW = X^T dZ, db = column sums of dZ.
                let (w, b) = self.layer_ranges(l);
                matmul_in(
                    precision,
                    Op::T,
                    Op::N,
                    layer.inputs,
                    batch,
                    layer.outputs,
                    input,
                    layer.inputs,
                    g,
                    layer.outputs,
                    &mut grads[w],
                    layer.outputs,
                    false,
                );
                column_sums(g, &mut grads[b]);
            }
            if let Some(s) = self.side.as_ref().filter(|s| s.at_layer == l) {
                let ws = s.weight..s.weight + s.inputs * layer.outputs;
                if let Some(grads) = grads.as_deref_mut() {
                    // dW_s = S^T dZ, db_s = column sums of dZ.
                    matmul_in(
                        precision,
                        Op::T,
                        Op::N,
                        s.inputs,
                        batch,
                        layer.outputs,
                        side_in,
                        s.inputs,
                        g,
                        layer.outputs,
                        &mut grads[ws.clone()],
                        layer.outputs,
                        false,
                    );
                    if let Some(b) = s.bias {
                        column_sums(g, &mut grads[b..b + layer.outputs]);
                    }
                }
                if let Some(ds) = d_side.as_deref_mut() {
                    // dS = dZ W_s^T
                    matmul_in(
                        precision,
                        Op::N,
                        Op::T,
                        batch,
                        layer.outputs,
                        s.inputs,
                        g,
                        layer.outputs,
                        &self.params[ws],
                        layer.outputs,
                        &mut ds[..batch * s.inputs],
                        s.inputs,
                        false,
                    );
                }
            }
            if l > stop {
                // dL/dy of the layer below = dZ W^T
                let (w, _) = self.layer_ranges(l);
                matmul_in(
                    precision,
                    Op::N,
                    Op::T,
                    batch,
                    layer.outputs,
                    layer.inputs,
                    g,
                    layer.outputs,
                    &self.params[w],
                    layer.outputs,
                    &mut below[l - 1][..batch * layer.inputs],
                    layer.inputs,
                    false,
                );
            }
        }
    }

    /// `self <- (1 - tau) self + tau source`, parameter by parameter (Polyak averaging of a target
    /// network; SB3's `polyak_update`, MATLAB's `TargetSmoothFactor`).
    pub fn polyak_from(&mut self, source: &Mlp, tau: f32) {
        assert_eq!(self.params.len(), source.params.len(), "same layout");
        self.params
            .iter_mut()
            .zip(&source.params)
            .for_each(|(t, &p)| *t = (1.0 - tau) * *t + tau * p);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_core::SeedableRng;

    fn spec(side: Option<SideSpec>) -> MlpSpec {
        MlpSpec {
            inputs: 3,
            hidden: vec![5, 4],
            outputs: 2,
            hidden_activation: Activation::Relu,
            output_activation: Activation::Tanh,
            side,
        }
    }

    #[test]
    fn parameters_are_laid_out_back_to_back_and_tensors_cover_them() {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(1);
        let side = SideSpec {
            inputs: 2,
            at_layer: 1,
            bias: true,
        };
        let net = Mlp::new(&spec(Some(side)), Init::Matlab, &mut rng);
        let expected = 3 * 5 + 5 + 5 * 4 + 4 + 2 * 4 + 4 + 4 * 2 + 2;
        assert_eq!(net.params.len(), expected);
        let total: usize = net.tensors.iter().map(|t| t.1).sum();
        assert_eq!(total, expected);
        assert_eq!(net.macs_per_sample(), 15 + 20 + 8 + 8);
    }

    #[test]
    fn matlab_init_draws_output_layer_within_5e_3_and_hidden_within_fan_in_bound() {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(2);
        let net = Mlp::new(&spec(None), Init::Matlab, &mut rng);
        let (w, b) = net.layer_ranges(2);
        assert!(
            net.params[w]
                .iter()
                .chain(&net.params[b])
                .all(|p| p.abs() <= 5e-3)
        );
        let (w, _) = net.layer_ranges(1);
        let bound = 1.0 / 5f32.sqrt();
        assert!(net.params[w.clone()].iter().all(|p| p.abs() <= bound));
        assert!(net.params[w].iter().any(|p| p.abs() > 0.5 * bound));
    }

    #[test]
    fn one_sample_forward_equals_the_per_sample_formula() {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        let net = Mlp::new(&spec(None), Init::Torch, &mut rng);
        let x = [0.3, -0.7, 1.1];
        let mut tape = net.tape(1);
        let y = net.forward(&x, &[], 1, &mut tape).to_vec();
        let mut h = x.to_vec();
        for (l, layer) in net.layers.iter().enumerate() {
            let w = net.layer_out_in(l);
            let (_, b) = net.layer_ranges(l);
            let mut z: Vec<f32> = (0..layer.outputs)
                .map(|o| {
                    net.params[b.start + o]
                        + (0..layer.inputs)
                            .map(|i| w[o * layer.inputs + i] * h[i])
                            .sum::<f32>()
                })
                .collect();
            layer.activation.apply(&mut z);
            h = z;
        }
        for (a, b) in y.iter().zip(&h) {
            assert!((a - b).abs() < 1e-6);
        }
    }

    #[test]
    fn polyak_moves_a_target_by_tau_of_the_gap() {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(4);
        let source = Mlp::new(&spec(None), Init::Torch, &mut rng);
        let mut target = Mlp::new(&spec(None), Init::Torch, &mut rng);
        let before = target.params.clone();
        target.polyak_from(&source, 0.25);
        for ((t, b), s) in target.params.iter().zip(&before).zip(&source.params) {
            assert!((t - (0.75 * b + 0.25 * s)).abs() < 1e-6);
        }
    }
}
