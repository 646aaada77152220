//! f32 inference: dense layers, input normalization and action scaling, read in place from the
//! parameter bytes of a policy file.
//!
//! Every float operation is a plain IEEE-754 single-precision add, multiply or `libm::tanhf`,
//! in a fixed order, with no fused multiply-add (Rust never contracts `a * b + c` on its own).
//! The host and a Cortex-M4F therefore compute the same bits.

use super::format::{Activation, LayerDesc};
use super::le::{f32_at, f32s};

impl Activation {
    /// Applies the activation to one f32 value: identity, `max(x, 0)`, or `libm::tanhf(x)`.
    #[inline]
    pub fn apply(self, x: f32) -> f32 {
        match self {
            Activation::Identity => x,
            // `x.max(0.0)` would map NaN to 0; keep NaN visible instead.
            Activation::Relu => {
                if x < 0.0 {
                    0.0
                } else {
                    x
                }
            }
            Activation::Tanh => libm::tanhf(x),
        }
    }
}

/// Per-observation input normalization `x[i] = (obs[i] - offset[i]) * scale[i]`, read in place.
#[derive(Clone, Copy, Debug)]
pub struct Normalization<'a> {
    offset: &'a [u8],
    scale: &'a [u8],
}

impl<'a> Normalization<'a> {
    /// Views `offset` and `scale` (each `4 * n` bytes of little-endian f32).
    pub(crate) const fn new(offset: &'a [u8], scale: &'a [u8]) -> Self {
        Self { offset, scale }
    }

    /// Writes `x[i] = (obs[i] - offset[i]) * scale[i]` (one subtraction, then one
    /// multiplication, each rounded to f32). Uses the shorter of the two lengths.
    pub fn apply(&self, obs: &[f32], x: &mut [f32]) {
        let params = f32s(self.offset).zip(f32s(self.scale));
        for ((x, &o), (offset, scale)) in x.iter_mut().zip(obs).zip(params) {
            *x = (o - offset) * scale;
        }
    }

    /// The offsets, in observation order.
    pub fn offsets(&self) -> impl Iterator<Item = f32> + 'a {
        f32s(self.offset)
    }

    /// The scales, in observation order.
    pub fn scales(&self) -> impl Iterator<Item = f32> + 'a {
        f32s(self.scale)
    }
}

/// Per-action output scaling `action[j] = y[j] * scale[j] + offset[j]`, read in place.
#[derive(Clone, Copy, Debug)]
pub struct ActionScaling<'a> {
    scale: &'a [u8],
    offset: &'a [u8],
}

impl<'a> ActionScaling<'a> {
    /// Views `scale` and `offset` (each `4 * n` bytes of little-endian f32).
    pub(crate) const fn new(scale: &'a [u8], offset: &'a [u8]) -> Self {
        Self { scale, offset }
    }

    /// Replaces `y[j]` by `y[j] * scale[j] + offset[j]` (a multiplication, then an addition,
    /// each rounded to f32).
    pub fn apply(&self, y: &mut [f32]) {
        let params = f32s(self.scale).zip(f32s(self.offset));
        for (y, (scale, offset)) in y.iter_mut().zip(params) {
            *y = *y * scale + offset;
        }
    }

    /// The scales, in action order.
    pub fn scales(&self) -> impl Iterator<Item = f32> + 'a {
        f32s(self.scale)
    }

    /// The offsets, in action order.
    pub fn offsets(&self) -> impl Iterator<Item = f32> + 'a {
        f32s(self.offset)
    }
}

/// One f32 dense layer `y = act(W x + b)`, its parameters read in place from the file.
///
/// Memory layout: `W` is row-major `[outputs][inputs]` little-endian f32 (row `o` holds the
/// weights of output `o`), followed by `b`, `outputs` little-endian f32.
///
/// Summation order (part of the contract, so that every build computes the same bits):
/// `acc = 0; for i in 0..inputs { acc = acc + W[o][i] * x[i] }; y[o] = act(acc + b[o])`,
/// each product and sum rounded to f32.
#[derive(Clone, Copy, Debug)]
pub struct DenseF32<'a> {
    desc: LayerDesc,
    weights: &'a [u8],
    bias: &'a [u8],
}

impl<'a> DenseF32<'a> {
    /// Views a layer; `weights` must be `4 * inputs * outputs` bytes and `bias` `4 * outputs`
    /// (the decoder guarantees this).
    pub(crate) const fn new(desc: LayerDesc, weights: &'a [u8], bias: &'a [u8]) -> Self {
        Self {
            desc,
            weights,
            bias,
        }
    }

    /// Sizes and activation.
    pub const fn desc(&self) -> LayerDesc {
        self.desc
    }

    /// The weight `W[output][input]`, or `None` outside the layer.
    pub fn weight(&self, output: usize, input: usize) -> Option<f32> {
        let inputs = self.desc.inputs as usize;
        if input >= inputs {
            return None;
        }
        let at = output
            .checked_mul(inputs)?
            .checked_add(input)?
            .checked_mul(4)?;
        self.weights.get(at..at + 4).map(f32_at)
    }

    /// The bias `b[output]`, or `None` outside the layer.
    pub fn bias(&self, output: usize) -> Option<f32> {
        let at = output.checked_mul(4)?;
        self.bias.get(at..at + 4).map(f32_at)
    }

    /// Computes `y = act(W x + b)` in the documented summation order.
    ///
    /// `x` must have `inputs` elements and `y` `outputs` (the typed actors guarantee this at
    /// compile time and construction). With other lengths the loops stop at the shorter side:
    /// no panic, but the result is meaningless.
    pub fn forward(&self, x: &[f32], y: &mut [f32]) {
        debug_assert_eq!(x.len(), self.desc.inputs as usize);
        debug_assert_eq!(y.len(), self.desc.outputs as usize);
        let row_bytes = 4 * (self.desc.inputs as usize).max(1);
        let rows = self.weights.chunks_exact(row_bytes);
        for ((y, row), bias) in y.iter_mut().zip(rows).zip(f32s(self.bias)) {
            let mut acc = 0.0f32;
            for (w, &x) in row.chunks_exact(4).zip(x) {
                acc += f32_at(w) * x;
            }
            *y = self.desc.activation.apply(acc + bias);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bytes(values: &[f32]) -> std::vec::Vec<u8> {
        values.iter().flat_map(|v| v.to_le_bytes()).collect()
    }

    #[test]
    fn dense_computes_w_x_plus_b_then_activation() {
        let w = bytes(&[1.0, 2.0, -1.0, 0.5, -3.0, 1.0]); // 2 outputs x 3 inputs
        let b = bytes(&[0.5, -1.0]);
        let desc = LayerDesc::new(3, 2, Activation::Identity);
        let layer = DenseF32::new(desc, &w, &b);
        let mut y = [0.0; 2];
        layer.forward(&[1.0, 2.0, 3.0], &mut y);
        assert_eq!(y, [1.0 + 4.0 - 3.0 + 0.5, 0.5 - 6.0 + 3.0 - 1.0]);
        let relu = DenseF32::new(LayerDesc::new(3, 2, Activation::Relu), &w, &b);
        relu.forward(&[1.0, 2.0, 3.0], &mut y);
        assert_eq!(y, [2.5, 0.0]);
        assert_eq!(layer.weight(1, 2), Some(1.0));
        assert_eq!(layer.weight(1, 3), None);
        assert_eq!(layer.weight(2, 0), None);
        assert_eq!(layer.bias(1), Some(-1.0));
        assert_eq!(layer.bias(2), None);
    }

    #[test]
    fn tanh_is_libm_tanhf_and_relu_keeps_nan() {
        assert_eq!(
            Activation::Tanh.apply(0.3).to_bits(),
            libm::tanhf(0.3).to_bits()
        );
        assert!(Activation::Relu.apply(f32::NAN).is_nan());
        assert_eq!(Activation::Relu.apply(-0.0), -0.0);
    }

    #[test]
    fn normalization_and_action_scaling_are_affine() {
        let (off, sc) = (bytes(&[1.0, -2.0]), bytes(&[0.5, 2.0]));
        let mut x = [0.0; 2];
        Normalization::new(&off, &sc).apply(&[3.0, 0.0], &mut x);
        assert_eq!(x, [1.0, 4.0]);
        let mut y = [0.5, -1.0];
        ActionScaling::new(&sc, &off).apply(&mut y);
        assert_eq!(y, [1.25, -4.0]);
    }
}
