//! Actors with compile-time layer sizes over a decoded [`Policy`]: one type per depth
//! (1, 2 or 3 hidden layers), any number format, weights read in place.
//!
//! RAM: the actor itself holds only slices into the file; [`Actor2::forward`] keeps the
//! normalized observation and one buffer per hidden layer on the stack (f32: `4 * (OBS + H1 +
//! H2)` bytes; int8: `4 * OBS + OBS + H1 + H2` bytes; int16x8 and int16: `4 * OBS + 2 * (OBS +
//! H1 + H2)` bytes; int32: `4 * OBS + 4 * (OBS + H1 + H2)` bytes).

use super::dense::{ActionScaling, DenseF32, Normalization};
use super::error::{Dim, PolicyError};
use super::format::{NumberFormat, Policy};
use super::quant::DenseQ8;
use super::quant16::DenseQ16;
use super::quant32::DenseQ32;

/// The kernels of one policy, resolved once at construction.
#[derive(Clone, Copy, Debug)]
enum Layers<'a, const N: usize> {
    F32([DenseF32<'a>; N]),
    Int8([DenseQ8<'a>; N]),
    Q16([DenseQ16<'a>; N]),
    Q32([DenseQ32<'a>; N]),
}

/// What every actor holds: normalization, layers, action scaling.
#[derive(Clone, Copy, Debug)]
struct Net<'a, const N: usize> {
    normalization: Normalization<'a>,
    layers: Layers<'a, N>,
    scaling: ActionScaling<'a>,
}

impl<'a, const N: usize> Net<'a, N> {
    /// Checks `policy` against the compiled sizes `dims` (`dims[0]` observations, then each
    /// layer's outputs) and resolves the layers.
    fn new(
        policy: &Policy<'a>,
        dims: [usize; N],
        observations: usize,
    ) -> Result<Self, PolicyError> {
        let layers = policy.layers();
        check(Dim::Layers, layers.len(), N)?;
        check(Dim::Observations, policy.observations(), observations)?;
        for (index, (layer, &compiled)) in layers.iter().zip(&dims).enumerate() {
            let dim = if index + 1 == N {
                Dim::Actions
            } else {
                Dim::Hidden(index as u8 + 1)
            };
            check(dim, layer.outputs as usize, compiled)?;
        }
        let missing = PolicyError::LayerCount {
            found: layers.len() as u32,
        };
        let layers = match policy.format() {
            NumberFormat::F32 => Layers::F32(try_array(|i| policy.dense_f32(i)).ok_or(missing)?),
            NumberFormat::Int8 => Layers::Int8(try_array(|i| policy.dense_q8(i)).ok_or(missing)?),
            NumberFormat::Int16x8 | NumberFormat::Int16 => {
                Layers::Q16(try_array(|i| policy.dense_q16(i)).ok_or(missing)?)
            }
            NumberFormat::Int32 { .. } => {
                Layers::Q32(try_array(|i| policy.dense_q32(i)).ok_or(missing)?)
            }
        };
        Ok(Self {
            normalization: policy.normalization(),
            layers,
            scaling: policy.action_scaling(),
        })
    }
}

fn check(dim: Dim, in_file: usize, compiled: usize) -> Result<(), PolicyError> {
    if in_file == compiled {
        Ok(())
    } else {
        Err(PolicyError::Architecture {
            dim,
            in_file: in_file as u32,
            compiled: compiled as u32,
        })
    }
}

/// `[f(0), ..., f(N - 1)]`, or `None` if any is `None`.
fn try_array<T: Copy, const N: usize>(f: impl Fn(usize) -> Option<T>) -> Option<[T; N]> {
    let first = f(0)?;
    let mut out = [first; N];
    for (i, slot) in out.iter_mut().enumerate().skip(1) {
        *slot = f(i)?;
    }
    Some(out)
}

/// A fixed-point layer kind: its activation code, and the three steps every depth chains
/// (quantize the input, hidden layers, the output layer), so that each actor writes the chain
/// once for all fixed-point formats.
trait FixedLayer {
    /// The activation code (i8, i16 or i32).
    type Code: Copy + Default;
    fn quantize_input(&self, x: &[f32], q: &mut [Self::Code]);
    fn forward(&self, x: &[Self::Code], y: &mut [Self::Code]);
    fn forward_output(&self, x: &[Self::Code], y: &mut [f32]);
}

macro_rules! fixed_layer {
    ($layer:ident, $code:ty) => {
        impl FixedLayer for $layer<'_> {
            type Code = $code;
            #[inline(always)]
            fn quantize_input(&self, x: &[f32], q: &mut [$code]) {
                $layer::quantize_input(self, x, q)
            }
            #[inline(always)]
            fn forward(&self, x: &[$code], y: &mut [$code]) {
                $layer::forward(self, x, y)
            }
            #[inline(always)]
            fn forward_output(&self, x: &[$code], y: &mut [f32]) {
                $layer::forward_output(self, x, y)
            }
        }
    };
}
fixed_layer!(DenseQ8, i8);
fixed_layer!(DenseQ16, i16);
fixed_layer!(DenseQ32, i32);

/// `OBS -> H1 -> ACT` in fixed point, activations on the stack.
#[inline(always)]
fn fixed1<L: FixedLayer, const OBS: usize, const H1: usize, const ACT: usize>(
    [l1, out]: &[L; 2],
    x: &[f32; OBS],
    action: &mut [f32; ACT],
) {
    let mut q = [L::Code::default(); OBS];
    l1.quantize_input(x, &mut q);
    let mut h1 = [L::Code::default(); H1];
    l1.forward(&q, &mut h1);
    out.forward_output(&h1, action);
}

/// `OBS -> H1 -> H2 -> ACT` in fixed point, activations on the stack.
#[inline(always)]
fn fixed2<L: FixedLayer, const OBS: usize, const H1: usize, const H2: usize, const ACT: usize>(
    [l1, l2, out]: &[L; 3],
    x: &[f32; OBS],
    action: &mut [f32; ACT],
) {
    let mut q = [L::Code::default(); OBS];
    l1.quantize_input(x, &mut q);
    let mut h1 = [L::Code::default(); H1];
    l1.forward(&q, &mut h1);
    let mut h2 = [L::Code::default(); H2];
    l2.forward(&h1, &mut h2);
    out.forward_output(&h2, action);
}

/// `OBS -> H1 -> H2 -> H3 -> ACT` in fixed point, activations on the stack.
#[inline(always)]
fn fixed3<
    L: FixedLayer,
    const OBS: usize,
    const H1: usize,
    const H2: usize,
    const H3: usize,
    const ACT: usize,
>(
    [l1, l2, l3, out]: &[L; 4],
    x: &[f32; OBS],
    action: &mut [f32; ACT],
) {
    let mut q = [L::Code::default(); OBS];
    l1.quantize_input(x, &mut q);
    let mut h1 = [L::Code::default(); H1];
    l1.forward(&q, &mut h1);
    let mut h2 = [L::Code::default(); H2];
    l2.forward(&h1, &mut h2);
    let mut h3 = [L::Code::default(); H3];
    l3.forward(&h2, &mut h3);
    out.forward_output(&h3, action);
}

macro_rules! actor_doc {
    () => {
        "\n\nConstruct with `new(&policy)`, which fails with [`PolicyError::Architecture`] \
         naming the dimension when the file's sizes differ from the compiled ones. \
         `forward` is infallible: normalization, the dense layers (f32 or fixed point, as in the \
         file), then action scaling."
    };
}

/// An actor `OBS -> ACT` with one hidden layer of `H1` units.
#[doc = actor_doc!()]
#[derive(Clone, Copy, Debug)]
pub struct Actor1<'a, const OBS: usize, const H1: usize, const ACT: usize> {
    net: Net<'a, 2>,
}

impl<'a, const OBS: usize, const H1: usize, const ACT: usize> Actor1<'a, OBS, H1, ACT> {
    /// Checks the policy's sizes against `OBS`, `H1`, `ACT`.
    pub fn new(policy: &Policy<'a>) -> Result<Self, PolicyError> {
        const { assert!(OBS > 0 && H1 > 0 && ACT > 0) };
        Ok(Self {
            net: Net::new(policy, [H1, ACT], OBS)?,
        })
    }

    /// Computes the action for `obs`.
    pub fn forward(&self, obs: &[f32; OBS], action: &mut [f32; ACT]) {
        let mut x = [0.0f32; OBS];
        self.net.normalization.apply(obs, &mut x);
        match &self.net.layers {
            Layers::F32([l1, out]) => {
                let mut h1 = [0.0f32; H1];
                l1.forward(&x, &mut h1);
                out.forward(&h1, action);
            }
            Layers::Int8(l) => fixed1::<_, OBS, H1, ACT>(l, &x, action),
            Layers::Q16(l) => fixed1::<_, OBS, H1, ACT>(l, &x, action),
            Layers::Q32(l) => fixed1::<_, OBS, H1, ACT>(l, &x, action),
        }
        self.net.scaling.apply(action);
    }
}

/// An actor `OBS -> ACT` with hidden layers of `H1` and `H2` units (MATLAB's actor is
/// `Actor2<29, 400, 300, 6>`).
#[doc = actor_doc!()]
#[derive(Clone, Copy, Debug)]
pub struct Actor2<'a, const OBS: usize, const H1: usize, const H2: usize, const ACT: usize> {
    net: Net<'a, 3>,
}

impl<'a, const OBS: usize, const H1: usize, const H2: usize, const ACT: usize>
    Actor2<'a, OBS, H1, H2, ACT>
{
    /// Checks the policy's sizes against `OBS`, `H1`, `H2`, `ACT`.
    pub fn new(policy: &Policy<'a>) -> Result<Self, PolicyError> {
        const { assert!(OBS > 0 && H1 > 0 && H2 > 0 && ACT > 0) };
        Ok(Self {
            net: Net::new(policy, [H1, H2, ACT], OBS)?,
        })
    }

    /// Computes the action for `obs`.
    pub fn forward(&self, obs: &[f32; OBS], action: &mut [f32; ACT]) {
        let mut x = [0.0f32; OBS];
        self.net.normalization.apply(obs, &mut x);
        match &self.net.layers {
            Layers::F32([l1, l2, out]) => {
                let mut h1 = [0.0f32; H1];
                l1.forward(&x, &mut h1);
                let mut h2 = [0.0f32; H2];
                l2.forward(&h1, &mut h2);
                out.forward(&h2, action);
            }
            Layers::Int8(l) => fixed2::<_, OBS, H1, H2, ACT>(l, &x, action),
            Layers::Q16(l) => fixed2::<_, OBS, H1, H2, ACT>(l, &x, action),
            Layers::Q32(l) => fixed2::<_, OBS, H1, H2, ACT>(l, &x, action),
        }
        self.net.scaling.apply(action);
    }
}

/// An actor `OBS -> ACT` with hidden layers of `H1`, `H2` and `H3` units.
#[doc = actor_doc!()]
#[derive(Clone, Copy, Debug)]
pub struct Actor3<
    'a,
    const OBS: usize,
    const H1: usize,
    const H2: usize,
    const H3: usize,
    const ACT: usize,
> {
    net: Net<'a, 4>,
}

impl<'a, const OBS: usize, const H1: usize, const H2: usize, const H3: usize, const ACT: usize>
    Actor3<'a, OBS, H1, H2, H3, ACT>
{
    /// Checks the policy's sizes against `OBS`, `H1`, `H2`, `H3`, `ACT`.
    pub fn new(policy: &Policy<'a>) -> Result<Self, PolicyError> {
        const { assert!(OBS > 0 && H1 > 0 && H2 > 0 && H3 > 0 && ACT > 0) };
        Ok(Self {
            net: Net::new(policy, [H1, H2, H3, ACT], OBS)?,
        })
    }

    /// Computes the action for `obs`.
    pub fn forward(&self, obs: &[f32; OBS], action: &mut [f32; ACT]) {
        let mut x = [0.0f32; OBS];
        self.net.normalization.apply(obs, &mut x);
        match &self.net.layers {
            Layers::F32([l1, l2, l3, out]) => {
                let mut h1 = [0.0f32; H1];
                l1.forward(&x, &mut h1);
                let mut h2 = [0.0f32; H2];
                l2.forward(&h1, &mut h2);
                let mut h3 = [0.0f32; H3];
                l3.forward(&h2, &mut h3);
                out.forward(&h3, action);
            }
            Layers::Int8(l) => fixed3::<_, OBS, H1, H2, H3, ACT>(l, &x, action),
            Layers::Q16(l) => fixed3::<_, OBS, H1, H2, H3, ACT>(l, &x, action),
            Layers::Q32(l) => fixed3::<_, OBS, H1, H2, H3, ACT>(l, &x, action),
        }
        self.net.scaling.apply(action);
    }
}

/// Caller-provided scratch for [`Policy::forward_dyn`]; each slice needs at least the length
/// [`Policy::scratch_len`] gives (0 for the slices a format does not use).
#[derive(Debug)]
pub struct Scratch<'s> {
    /// f32 elements: the normalized observation, then (f32 format) two layer buffers.
    pub f32: &'s mut [f32],
    /// i8 elements (int8 format): the quantized observation and two layer buffers.
    pub i8: &'s mut [i8],
    /// i16 elements (int16x8 and int16 formats): the quantized observation and two layer
    /// buffers.
    pub i16: &'s mut [i16],
    /// i32 elements (int32 formats): the quantized observation and two layer buffers.
    pub i32: &'s mut [i32],
}

/// Scratch lengths, in elements, for [`Policy::forward_dyn`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ScratchLen {
    /// f32 elements.
    pub f32: usize,
    /// i8 elements.
    pub i8: usize,
    /// i16 elements.
    pub i16: usize,
    /// i32 elements.
    pub i32: usize,
}

/// Runs the hidden layers and the output layer of a fixed-point policy over runtime-sized
/// buffers: `q` holds the quantized input, `src`/`dst` alternate as layer buffers.
macro_rules! run_fixed {
    ($policy:expr, $dense:ident, $x:expr, $action:expr, $scratch:expr, $short:expr) => {{
        let policy = $policy;
        let width = policy.max_width();
        let last = policy.layers().len().saturating_sub(1);
        let (q, rest) = $scratch
            .split_at_mut_checked(policy.observations())
            .ok_or($short)?;
        let (mut src, rest) = rest.split_at_mut_checked(width).ok_or($short)?;
        let mut dst = rest.get_mut(..width).ok_or($short)?;
        for index in 0..=last {
            let layer = policy.$dense(index).ok_or($short)?;
            let (inputs, outputs) = (layer.desc().inputs as usize, layer.desc().outputs as usize);
            if index == 0 {
                layer.quantize_input($x, q);
            }
            let input = if index == 0 {
                &*q
            } else {
                src.get(..inputs).unwrap_or_default()
            };
            if index == last {
                layer.forward_output(input, $action);
            } else {
                layer.forward(input, dst.get_mut(..outputs).unwrap_or_default());
                core::mem::swap(&mut src, &mut dst);
            }
        }
    }};
}

/// Runtime-sized inference, for callers that know the sizes only at run time (host tools,
/// simulators). Same kernels and bits as the typed actors.
impl Policy<'_> {
    /// Scratch lengths [`Policy::forward_dyn`] needs.
    pub fn scratch_len(&self) -> ScratchLen {
        let n = self.observations() + 2 * self.max_width();
        let obs = self.observations();
        match self.format() {
            NumberFormat::F32 => ScratchLen {
                f32: n,
                i8: 0,
                i16: 0,
                i32: 0,
            },
            NumberFormat::Int8 => ScratchLen {
                f32: obs,
                i8: n,
                i16: 0,
                i32: 0,
            },
            NumberFormat::Int16x8 | NumberFormat::Int16 => ScratchLen {
                f32: obs,
                i8: 0,
                i16: n,
                i32: 0,
            },
            NumberFormat::Int32 { .. } => ScratchLen {
                f32: obs,
                i8: 0,
                i16: 0,
                i32: n,
            },
        }
    }

    /// Computes the action for `obs` with caller-provided scratch buffers of at least
    /// [`Policy::scratch_len`] elements. Fails only on wrong buffer lengths.
    pub fn forward_dyn(
        &self,
        obs: &[f32],
        action: &mut [f32],
        scratch: Scratch<'_>,
    ) -> Result<(), PolicyError> {
        let length = |expected: usize, found: usize| {
            if expected == found {
                Ok(())
            } else {
                Err(PolicyError::BufferLength { expected, found })
            }
        };
        length(self.observations(), obs.len())?;
        length(self.actions(), action.len())?;
        let need = self.scratch_len();
        let short = |expected: usize, found: usize| PolicyError::BufferLength { expected, found };
        let f_short = short(need.f32, scratch.f32.len());
        let (x, f_rest) = scratch
            .f32
            .split_at_mut_checked(self.observations())
            .ok_or(f_short)?;
        self.normalization().apply(obs, x);
        let last = self.layers().len().saturating_sub(1);
        let width = self.max_width();
        match self.format() {
            NumberFormat::F32 => {
                let (mut src, rest) = f_rest.split_at_mut_checked(width).ok_or(f_short)?;
                let mut dst = rest.get_mut(..width).ok_or(f_short)?;
                for index in 0..=last {
                    let layer = self.dense_f32(index).ok_or(f_short)?;
                    let (inputs, outputs) =
                        (layer.desc().inputs as usize, layer.desc().outputs as usize);
                    let input: &[f32] = if index == 0 {
                        x
                    } else {
                        src.get(..inputs).unwrap_or_default()
                    };
                    if index == last {
                        layer.forward(input, action);
                    } else {
                        layer.forward(input, dst.get_mut(..outputs).unwrap_or_default());
                        core::mem::swap(&mut src, &mut dst);
                    }
                }
            }
            NumberFormat::Int8 => {
                let too_short = short(need.i8, scratch.i8.len());
                run_fixed!(self, dense_q8, x, action, scratch.i8, too_short);
            }
            NumberFormat::Int16x8 | NumberFormat::Int16 => {
                let too_short = short(need.i16, scratch.i16.len());
                run_fixed!(self, dense_q16, x, action, scratch.i16, too_short);
            }
            NumberFormat::Int32 { .. } => {
                let too_short = short(need.i32, scratch.i32.len());
                run_fixed!(self, dense_q32, x, action, scratch.i32, too_short);
            }
        }
        self.action_scaling().apply(action);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::error::QuantFault;
    use crate::policy::format::tests::{TINY_PARAMS, tiny_file, tiny_layers};
    use crate::policy::format::{Header, Metadata, encode};
    use crate::policy::quant::LayerQuant;
    use std::vec::Vec;

    /// The tiny net in int8: identity weights scaled by 1/64, ReLU hidden, tanh output.
    fn tiny_int8_file() -> Vec<u8> {
        let header = Header::new(NumberFormat::Int8, &tiny_layers(), Metadata::EMPTY).unwrap();
        let mut p = Vec::new();
        let f32s = |p: &mut Vec<u8>, v: &[f32]| p.extend(v.iter().flat_map(|x| x.to_le_bytes()));
        let i32s = |p: &mut Vec<u8>, v: &[i32]| p.extend(v.iter().flat_map(|x| x.to_le_bytes()));
        f32s(&mut p, &[0.0, 0.0, 1.0, 1.0]);
        let q0 = LayerQuant {
            input_scale: 1.0 / 64.0,
            input_zero_point: 0,
            output_scale: 1.0 / 32.0,
            output_zero_point: -128,
        };
        p.extend(q0.to_le_bytes());
        p.extend([64u8, 0, 0, 64]); // W0 = I with s_w = 1/64
        i32s(&mut p, &[0, 0]); // bias
        i32s(&mut p, &[1 << 30, 1 << 30]); // s_in s_w / s_out = 2^-7
        i32s(&mut p, &[-6, -6]);
        let q1 = LayerQuant {
            input_scale: 1.0 / 32.0,
            input_zero_point: -128,
            output_scale: 1.0 / 32768.0,
            output_zero_point: 0,
        };
        p.extend(q1.to_le_bytes());
        p.extend([64u8, (-64i8) as u8]); // W1 = [1, -1]
        i32s(&mut p, &[0]); // -z_in * (64 - 64) = 0
        i32s(&mut p, &[1 << 30]); // s_in s_w / 2^-12 = 2
        i32s(&mut p, &[2]);
        f32s(&mut p, &[1.0, 0.0]);
        let mut out = [0u8; 256];
        let n = encode(&header, &p, &mut out).unwrap();
        out[..n].to_vec()
    }

    /// The tiny net with symmetric activations (int16x8 or int32): inputs and hidden outputs at
    /// scale `2^-scale_bits`, weight 1 as code `one` (a power of two) written by `push`.
    fn tiny_symmetric_file(
        format: NumberFormat,
        scale_bits: i32,
        one: i32,
        push: fn(&[i32], &mut Vec<u8>),
    ) -> Vec<u8> {
        let header = Header::new(format, &tiny_layers(), Metadata::EMPTY).unwrap();
        let mut p = Vec::new();
        let f32s = |p: &mut Vec<u8>, v: &[f32]| p.extend(v.iter().flat_map(|x| x.to_le_bytes()));
        let i32s = |p: &mut Vec<u8>, v: &[i32]| p.extend(v.iter().flat_map(|x| x.to_le_bytes()));
        let i64s = |p: &mut Vec<u8>, v: &[i64]| p.extend(v.iter().flat_map(|x| x.to_le_bytes()));
        let one_bits = one.trailing_zeros() as i32;
        f32s(&mut p, &[0.0, 0.0, 1.0, 1.0]);
        let scale = libm::exp2f(-scale_bits as f32);
        let q0 = LayerQuant {
            input_scale: scale,
            input_zero_point: 0,
            output_scale: scale,
            output_zero_point: 0,
        };
        p.extend(q0.to_le_bytes());
        push(&[one, 0, 0, one], &mut p); // W0 = I with s_w = 1 / one
        i64s(&mut p, &[0, 0]); // bias
        // s_in s_w / s_out = 1 / one = 2^30 * 2^(shift - 31).
        i32s(&mut p, &[1 << 30, 1 << 30]);
        i32s(&mut p, &[1 - one_bits, 1 - one_bits]);
        let q1 = LayerQuant {
            output_scale: 1.0 / 32768.0,
            ..q0
        };
        p.extend(q1.to_le_bytes());
        push(&[one, -one], &mut p); // W1 = [1, -1]
        i64s(&mut p, &[0]);
        // s_in s_w / 2^-12 = 2^(12 - scale_bits) / one.
        i32s(&mut p, &[1 << 30]);
        i32s(&mut p, &[13 - scale_bits - one_bits]);
        f32s(&mut p, &[1.0, 0.0]);
        let mut out = [0u8; 256];
        let n = encode(&header, &p, &mut out).unwrap();
        out[..n].to_vec()
    }

    /// The tiny net in int16x8: inputs and hidden outputs Q3.12, weights as in the int8 file.
    pub(crate) fn tiny_int16x8_file() -> Vec<u8> {
        let push = |w: &[i32], p: &mut Vec<u8>| p.extend(w.iter().map(|&w| w as i8 as u8));
        tiny_symmetric_file(NumberFormat::Int16x8, 12, 64, push)
    }

    /// The tiny net in int32 with 10-bit weights: inputs and hidden outputs at scale 2^-20,
    /// weight 1 as code 256.
    pub(crate) fn tiny_int32_file() -> Vec<u8> {
        let push = |w: &[i32], p: &mut Vec<u8>| {
            crate::policy::quant32::pack_codes(w.iter().copied(), 10, p)
        };
        tiny_symmetric_file(NumberFormat::Int32 { weight_bits: 10 }, 20, 256, push)
    }

    /// Writes `value` at `at` of `good`, reseals the CRC and expects `fault` in `layer`.
    fn assert_quant_fault(good: &[u8], at: usize, value: &[u8], layer: u8, fault: QuantFault) {
        let mut bad = good.to_vec();
        bad[at..at + value.len()].copy_from_slice(value);
        let body = bad.len() - 4;
        let crc = crate::policy::crc32(&bad[..body]);
        bad[body..].copy_from_slice(&crc.to_le_bytes());
        assert_eq!(
            Policy::decode(&bad).unwrap_err(),
            PolicyError::Quantization { layer, fault },
            "{fault:?}"
        );
    }

    #[test]
    fn symmetric_actors_compute_the_tiny_net_in_fixed_point() {
        for file in [tiny_int16x8_file(), tiny_int32_file()] {
            let policy = Policy::decode(&file).unwrap();
            let actor = Actor1::<2, 2, 1>::new(&policy).unwrap();
            let mut action = [0.0];
            actor.forward(&[0.5, 0.25], &mut action);
            // q = [0.5, 0.25] / s; h = the same (0.5, 0.25); pre = 0.25 in Q12 = 1024; table[8].
            assert_eq!(action[0], 8025.0 / 32768.0);
            // Negative pre-activations go through ReLU to 0, then tanh(-0.25).
            actor.forward(&[0.25, 0.5], &mut action);
            assert_eq!(action[0], -8025.0 / 32768.0);
            actor.forward(&[-0.5, -0.25], &mut action);
            assert_eq!(action[0], 0.0);
        }
        let file = tiny_int32_file();
        let policy = Policy::decode(&file).unwrap();
        assert_eq!(policy.dense_q32(0).unwrap().weight(1, 1), Some(256));
        assert_eq!(policy.dense_q32(1).unwrap().weight(0, 1), Some(-256));
    }

    #[test]
    fn int32_faults_are_rejected() {
        let good = tiny_int32_file();
        let header_len = Policy::decode(&good).unwrap().header_len();
        // Layer 1's block: after normalization (16) and layer 0 (16 + 5 + 32); its 2 weights
        // take 3 bytes.
        let layer1 = header_len + 16 + 16 + 5 + 32;
        let bias = layer1 + 16 + 3;
        let fault = |at, value: &[u8], fault| assert_quant_fault(&good, at, value, 1, fault);
        let channel = 0;
        fault(
            bias,
            &((1i64 << 58) + 1).to_le_bytes(),
            QuantFault::Bias { channel },
        );
        fault(
            bias + 12,
            &31i32.to_le_bytes(),
            QuantFault::Shift { channel },
        );
        fault(
            bias + 12,
            &(-63i32).to_le_bytes(),
            QuantFault::Shift { channel },
        );
        // Weight bits outside [2, 16]: the format byte follows the tag.
        for bits in [0u8, 1, 17, 255] {
            let mut bad = good.clone();
            bad[6] = bits;
            assert_eq!(
                Policy::decode_unverified(&bad).unwrap_err(),
                PolicyError::MalformedHeader {
                    field: crate::policy::HeaderField::NumberFormat
                },
                "{bits} bits"
            );
        }
    }

    #[test]
    fn int16x8_quantization_faults_are_rejected_with_their_layer() {
        let good = tiny_int16x8_file();
        let header_len = Policy::decode(&good).unwrap().header_len();
        let layer1 = header_len + 16 + 16 + 4 + 32; // after normalization and layer 0
        let bias = layer1 + 16 + 2;
        let channel = 0;
        let scale = |v: f32| v.to_bits().to_le_bytes();
        let fault =
            |at, value: &[u8], layer, fault| assert_quant_fault(&good, at, value, layer, fault);
        fault(
            header_len + 20,
            &1i32.to_le_bytes(),
            0,
            QuantFault::ZeroPoint,
        );
        fault(layer1, &scale(1.0 / 16.0), 1, QuantFault::Chain);
        fault(layer1 + 8, &scale(1.0 / 256.0), 1, QuantFault::TanhScale);
        fault(
            bias + 12,
            &15i32.to_le_bytes(),
            1,
            QuantFault::Shift { channel },
        );
        fault(
            bias + 8,
            &(-1i32).to_le_bytes(),
            1,
            QuantFault::Multiplier { channel },
        );
        fault(
            bias,
            &((1i64 << 40) + 1).to_le_bytes(),
            1,
            QuantFault::Bias { channel },
        );
    }

    #[test]
    fn f32_actor_computes_the_tiny_net() {
        let file = tiny_file();
        let policy = Policy::decode(&file).unwrap();
        let actor = Actor1::<2, 2, 1>::new(&policy).unwrap();
        let mut action = [0.0];
        actor.forward(&[1.5, 1.0], &mut action);
        // x = [1.5, 1.0]; h = relu([0.75, 2.25]); y = 2 * tanh(0.75 - 2.25 + 0.125).
        assert_eq!(action[0].to_bits(), (2.0 * libm::tanhf(-1.375)).to_bits());
        assert_eq!(TINY_PARAMS[13], 2.0);
    }

    #[test]
    fn int8_actor_computes_the_tiny_net_in_fixed_point() {
        let file = tiny_int8_file();
        let policy = Policy::decode(&file).unwrap();
        let actor = Actor1::<2, 2, 1>::new(&policy).unwrap();
        let mut action = [0.0];
        actor.forward(&[0.5, 0.25], &mut action);
        // q = [32, 16]; h = [-112, -120] (0.5, 0.25); pre = 0.25 in Q12 = 1024; table[8].
        assert_eq!(action[0], 8025.0 / 32768.0);
    }

    #[test]
    fn runtime_forward_gives_the_same_bits_as_the_typed_actor() {
        for file in [
            tiny_file(),
            tiny_int8_file(),
            tiny_int16x8_file(),
            tiny_int32_file(),
        ] {
            let policy = Policy::decode(&file).unwrap();
            let actor = Actor1::<2, 2, 1>::new(&policy).unwrap();
            let need = policy.scratch_len();
            let (mut f, mut q, mut w, mut d) = (
                std::vec![0.0; need.f32],
                std::vec![0i8; need.i8],
                std::vec![0i16; need.i16],
                std::vec![0i32; need.i32],
            );
            macro_rules! scratch {
                () => {
                    Scratch {
                        f32: &mut f,
                        i8: &mut q,
                        i16: &mut w,
                        i32: &mut d,
                    }
                };
            }
            for obs in [[1.5f32, 1.0], [-3.0, 0.7], [0.1, -0.2]] {
                let (mut typed, mut dynamic) = ([0.0f32], [0.0f32]);
                actor.forward(&obs, &mut typed);
                policy.forward_dyn(&obs, &mut dynamic, scratch!()).unwrap();
                assert_eq!(typed[0].to_bits(), dynamic[0].to_bits());
            }
            assert!(matches!(
                policy.forward_dyn(&[0.0; 3], &mut [0.0], scratch!()),
                Err(PolicyError::BufferLength {
                    expected: 2,
                    found: 3
                })
            ));
            assert!(matches!(
                policy.forward_dyn(
                    &[0.0; 2],
                    &mut [0.0],
                    Scratch {
                        f32: &mut [],
                        i8: &mut [],
                        i16: &mut [],
                        i32: &mut []
                    }
                ),
                Err(PolicyError::BufferLength { .. })
            ));
        }
    }

    #[test]
    fn architecture_mismatch_names_the_dimension() {
        let file = tiny_file();
        let policy = Policy::decode(&file).unwrap();
        let err = |e: Result<(), PolicyError>| e.unwrap_err();
        assert_eq!(
            err(Actor1::<3, 2, 1>::new(&policy).map(|_| ())),
            PolicyError::Architecture {
                dim: Dim::Observations,
                in_file: 2,
                compiled: 3
            }
        );
        assert_eq!(
            err(Actor1::<2, 4, 1>::new(&policy).map(|_| ())),
            PolicyError::Architecture {
                dim: Dim::Hidden(1),
                in_file: 2,
                compiled: 4
            }
        );
        assert_eq!(
            err(Actor1::<2, 2, 6>::new(&policy).map(|_| ())),
            PolicyError::Architecture {
                dim: Dim::Actions,
                in_file: 1,
                compiled: 6
            }
        );
        assert_eq!(
            err(Actor2::<2, 2, 2, 1>::new(&policy).map(|_| ())),
            PolicyError::Architecture {
                dim: Dim::Layers,
                in_file: 2,
                compiled: 3
            }
        );
    }

    #[test]
    fn quantization_faults_are_rejected_with_their_layer() {
        let good = tiny_int8_file();
        assert!(Policy::decode(&good).is_ok());
        let header_len = Policy::decode(&good).unwrap().header_len();
        let layer1 = header_len + 16 + 16 + 4 + 24; // after normalization and layer 0
        let cases = [
            (header_len + 16, (-1.0f32).to_bits(), 0, QuantFault::Scale),
            (layer1, (1.0f32 / 16.0).to_bits(), 1, QuantFault::Chain),
            (
                layer1 + 8,
                (1.0f32 / 256.0).to_bits(),
                1,
                QuantFault::TanhScale,
            ),
            (layer1 + 16 + 2 + 8, 31, 1, QuantFault::Shift { channel: 0 }),
            (
                layer1 + 16 + 2 + 4,
                (-1i32) as u32,
                1,
                QuantFault::Multiplier { channel: 0 },
            ),
            (
                layer1 + 16 + 2,
                (1u32 << 30) + 1,
                1,
                QuantFault::Bias { channel: 0 },
            ),
        ];
        for (at, value, layer, fault) in cases {
            assert_quant_fault(&good, at, &value.to_le_bytes(), layer, fault);
        }
    }
}
