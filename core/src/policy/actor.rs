//! Actors with compile-time layer sizes over a decoded [`Policy`]: one type per depth (1, 2 or 3
//! hidden layers), generic over the layer type `L` of the file's number format
//! ([`DenseF32`](super::DenseF32), [`DenseInt8`](super::DenseInt8),
//! [`DenseInt16`](super::DenseInt16), [`DenseInt32`](super::DenseInt32)), weights read in place.
//! A firmware is built for one format, so only that format's kernels are in its flash.
//!
//! RAM: the actor itself holds only slices into the file. A pass needs the normalized
//! observation (`4 * OBS` bytes) and one buffer of codes per layer input (f32 and int32: 4 bytes
//! a code, int8 and the int16 formats: 2; `OBS + H1 + H2` codes for [`Actor2`]): [`Buffers`].
//! `forward_with` takes them from the caller, who keeps them from one control step to the next
//! (every pass writes every value it reads, so they are zeroed once); `forward` makes and zeroes
//! them on the stack for each pass.
//!
//! [`Policy::forward_dyn`] is the same computation with sizes known only at run time.

use super::error::{Dim, PolicyError};
use super::format::{Policy, with_layer};
use super::layer::Layer;
use super::scaling::{ActionScaling, Normalization};

/// `N` activation codes, 8-byte aligned (the kernels load input pairs with `LDRD`).
#[derive(Clone, Debug)]
#[repr(C, align(8))]
struct Codes<T, const N: usize>([T; N]);

impl<T: Copy + Default, const N: usize> Codes<T, N> {
    #[inline(always)]
    fn new() -> Self {
        Self([T::default(); N])
    }
}

/// The buffers of one forward pass of an actor with hidden layers of `H1`, `H2` and `H3` units
/// (0 for the layers it does not have) and codes of type `C` (the layer type's
/// [`Layer::Code`]). Zeroed once by [`Buffers::new`]; a pass writes each value before it reads
/// it, so no pass depends on what an earlier one left.
#[derive(Clone, Debug)]
pub struct Buffers<C, const OBS: usize, const H1: usize, const H2: usize = 0, const H3: usize = 0> {
    x: [f32; OBS],
    q: Codes<C, OBS>,
    h1: Codes<C, H1>,
    h2: Codes<C, H2>,
    h3: Codes<C, H3>,
}

impl<C: Copy + Default, const OBS: usize, const H1: usize, const H2: usize, const H3: usize>
    Buffers<C, OBS, H1, H2, H3>
{
    /// Zeroed buffers.
    #[inline(always)]
    pub fn new() -> Self {
        Self {
            x: [0.0; OBS],
            q: Codes::new(),
            h1: Codes::new(),
            h2: Codes::new(),
            h3: Codes::new(),
        }
    }
}

impl<C: Copy + Default, const OBS: usize, const H1: usize, const H2: usize, const H3: usize> Default
    for Buffers<C, OBS, H1, H2, H3>
{
    fn default() -> Self {
        Self::new()
    }
}

/// The first layer's input: the normalized observation `x` quantized into `spare` (a buffer
/// the first layer does not write: the second hidden layer's) with zeros up to a whole block of
/// four codes, when the layer takes that as it is ([`Layer::WHOLE_BLOCK_INPUT`]), `x` ends in a
/// partial block and `spare` has room; else into `q`.
#[inline(always)]
fn first_input<'b, 'a, L: Layer<'a>>(
    l1: &L,
    x: &[f32],
    q: &'b mut [L::Code],
    spare: &'b mut [L::Code],
) -> &'b [L::Code] {
    let n = x.len().next_multiple_of(4);
    match spare.get_mut(..n) {
        Some(block) if L::WHOLE_BLOCK_INPUT && n != x.len() => {
            let (codes, padding) = block.split_at_mut(x.len());
            l1.quantize_input(x, codes);
            padding.fill(L::Code::default());
            block
        }
        _ => {
            l1.quantize_input(x, q);
            q
        }
    }
}

/// What every actor holds: normalization, layers, action scaling.
#[derive(Clone, Copy, Debug)]
struct Net<'a, L, const N: usize> {
    normalization: Normalization<'a>,
    layers: [L; N],
    scaling: ActionScaling<'a>,
}

impl<'a, L: Layer<'a>, const N: usize> Net<'a, L, N> {
    /// Checks `policy` against the layer type and the compiled sizes (`observations`, then
    /// `dims`: each layer's outputs) and views the layers.
    fn new(
        policy: &Policy<'a>,
        dims: [usize; N],
        observations: usize,
    ) -> Result<Self, PolicyError> {
        if !L::reads(policy.format()) {
            return Err(PolicyError::WrongFormat {
                in_file: policy.format(),
            });
        }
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
        Ok(Self {
            normalization: policy.normalization(),
            layers: try_array(|i| policy.layer::<L>(i)).ok_or(missing)?,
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

macro_rules! actor_doc {
    () => {
        "\n\nConstruct with `new(&policy)`, which fails with [`PolicyError::WrongFormat`] when \
         `L` does not read the file's number format and with [`PolicyError::Architecture`] \
         naming the dimension when the file's sizes differ from the compiled ones. `forward` \
         is infallible: normalization, the dense layers, then action scaling."
    };
}

/// An actor `OBS -> ACT` with one hidden layer of `H1` units.
#[doc = actor_doc!()]
#[derive(Clone, Copy, Debug)]
pub struct Actor1<'a, L, const OBS: usize, const H1: usize, const ACT: usize> {
    net: Net<'a, L, 2>,
}

impl<'a, L: Layer<'a>, const OBS: usize, const H1: usize, const ACT: usize>
    Actor1<'a, L, OBS, H1, ACT>
{
    /// Checks the policy's format and sizes against `L`, `OBS`, `H1`, `ACT`.
    pub fn new(policy: &Policy<'a>) -> Result<Self, PolicyError> {
        const { assert!(OBS > 0 && H1 > 0 && ACT > 0) };
        Ok(Self {
            net: Net::new(policy, [H1, ACT], OBS)?,
        })
    }

    /// Computes the action for `obs`, in buffers made for this pass.
    pub fn forward(&self, obs: &[f32; OBS], action: &mut [f32; ACT]) {
        self.forward_with(obs, action, &mut Buffers::new());
    }

    /// Computes the action for `obs` in the caller's `buffers`.
    pub fn forward_with(
        &self,
        obs: &[f32; OBS],
        action: &mut [f32; ACT],
        buffers: &mut Buffers<L::Code, OBS, H1>,
    ) {
        let Buffers { x, q, h1, .. } = buffers;
        self.net.normalization.apply(obs, x);
        let [l1, out] = &self.net.layers;
        l1.quantize_input(x, &mut q.0);
        l1.forward(&q.0, &mut h1.0);
        out.forward_output(&h1.0, action);
        self.net.scaling.apply(action);
    }
}

/// An actor `OBS -> ACT` with hidden layers of `H1` and `H2` units (MATLAB's actor is
/// `Actor2<L, 29, 400, 300, 6>`).
#[doc = actor_doc!()]
#[derive(Clone, Copy, Debug)]
pub struct Actor2<'a, L, const OBS: usize, const H1: usize, const H2: usize, const ACT: usize> {
    net: Net<'a, L, 3>,
}

impl<'a, L: Layer<'a>, const OBS: usize, const H1: usize, const H2: usize, const ACT: usize>
    Actor2<'a, L, OBS, H1, H2, ACT>
{
    /// Checks the policy's format and sizes against `L`, `OBS`, `H1`, `H2`, `ACT`.
    pub fn new(policy: &Policy<'a>) -> Result<Self, PolicyError> {
        const { assert!(OBS > 0 && H1 > 0 && H2 > 0 && ACT > 0) };
        Ok(Self {
            net: Net::new(policy, [H1, H2, ACT], OBS)?,
        })
    }

    /// Computes the action for `obs`, in buffers made for this pass.
    pub fn forward(&self, obs: &[f32; OBS], action: &mut [f32; ACT]) {
        self.forward_with(obs, action, &mut Buffers::new());
    }

    /// Computes the action for `obs` in the caller's `buffers`.
    pub fn forward_with(
        &self,
        obs: &[f32; OBS],
        action: &mut [f32; ACT],
        buffers: &mut Buffers<L::Code, OBS, H1, H2>,
    ) {
        let Buffers { x, q, h1, h2, .. } = buffers;
        self.net.normalization.apply(obs, x);
        let [l1, l2, out] = &self.net.layers;
        let input = first_input(l1, x, &mut q.0, &mut h2.0);
        l1.forward(input, &mut h1.0);
        l2.forward(&h1.0, &mut h2.0);
        out.forward_output(&h2.0, action);
        self.net.scaling.apply(action);
    }
}

/// An actor `OBS -> ACT` with hidden layers of `H1`, `H2` and `H3` units.
#[doc = actor_doc!()]
#[derive(Clone, Copy, Debug)]
pub struct Actor3<
    'a,
    L,
    const OBS: usize,
    const H1: usize,
    const H2: usize,
    const H3: usize,
    const ACT: usize,
> {
    net: Net<'a, L, 4>,
}

impl<
    'a,
    L: Layer<'a>,
    const OBS: usize,
    const H1: usize,
    const H2: usize,
    const H3: usize,
    const ACT: usize,
> Actor3<'a, L, OBS, H1, H2, H3, ACT>
{
    /// Checks the policy's format and sizes against `L`, `OBS`, `H1`, `H2`, `H3`, `ACT`.
    pub fn new(policy: &Policy<'a>) -> Result<Self, PolicyError> {
        const { assert!(OBS > 0 && H1 > 0 && H2 > 0 && H3 > 0 && ACT > 0) };
        Ok(Self {
            net: Net::new(policy, [H1, H2, H3, ACT], OBS)?,
        })
    }

    /// Computes the action for `obs`, in buffers made for this pass.
    pub fn forward(&self, obs: &[f32; OBS], action: &mut [f32; ACT]) {
        self.forward_with(obs, action, &mut Buffers::new());
    }

    /// Computes the action for `obs` in the caller's `buffers`.
    pub fn forward_with(
        &self,
        obs: &[f32; OBS],
        action: &mut [f32; ACT],
        buffers: &mut Buffers<L::Code, OBS, H1, H2, H3>,
    ) {
        let Buffers { x, q, h1, h2, h3 } = buffers;
        self.net.normalization.apply(obs, x);
        let [l1, l2, l3, out] = &self.net.layers;
        let input = first_input(l1, x, &mut q.0, &mut h2.0);
        l1.forward(input, &mut h1.0);
        l2.forward(&h1.0, &mut h2.0);
        l3.forward(&h2.0, &mut h3.0);
        out.forward_output(&h3.0, action);
        self.net.scaling.apply(action);
    }
}

/// 32-bit words that `n` codes of type `C` take.
const fn code_words<C>(n: usize) -> usize {
    (n * core::mem::size_of::<C>()).div_ceil(4)
}

/// Scratch words of `L`'s runtime-sized pass: the normalized observation, the quantized one,
/// and two layer buffers as wide as the widest layer.
fn scratch_words<'a, L: Layer<'a>>(policy: &Policy<'a>) -> usize {
    let obs = policy.observations();
    obs + code_words::<L::Code>(obs) + 2 * code_words::<L::Code>(policy.max_width())
}

/// The runtime-sized pass of `L` over `scratch` (at least [`scratch_words`] words).
fn run<'a, L: Layer<'a>>(
    policy: &Policy<'a>,
    obs: &[f32],
    action: &mut [f32],
    scratch: &mut [u32],
) -> Result<(), PolicyError> {
    let short = PolicyError::BufferLength {
        expected: scratch_words::<L>(policy),
        found: scratch.len(),
    };
    let (n_obs, width) = (policy.observations(), policy.max_width());
    let (x, rest) = scratch.split_at_mut_checked(n_obs).ok_or(short)?;
    let (q, rest) = rest
        .split_at_mut_checked(code_words::<L::Code>(n_obs))
        .ok_or(short)?;
    let (a, rest) = rest
        .split_at_mut_checked(code_words::<L::Code>(width))
        .ok_or(short)?;
    let b = rest.get_mut(..code_words::<L::Code>(width)).ok_or(short)?;
    let x: &mut [f32] = bytemuck::cast_slice_mut(x);
    fn codes<C: bytemuck::Pod>(words: &mut [u32], n: usize) -> Option<&mut [C]> {
        bytemuck::cast_slice_mut::<u32, C>(words).get_mut(..n)
    }
    let q = codes::<L::Code>(q, n_obs).ok_or(short)?;
    let mut src = codes::<L::Code>(a, width).ok_or(short)?;
    let mut dst = codes::<L::Code>(b, width).ok_or(short)?;
    policy.normalization().apply(obs, x);
    let last = policy.layers().len().saturating_sub(1);
    for index in 0..=last {
        let layer = policy.layer::<L>(index).ok_or(short)?;
        let (inputs, outputs) = (layer.desc().inputs as usize, layer.desc().outputs as usize);
        if index == 0 {
            layer.quantize_input(x, q);
        }
        let input = if index == 0 {
            &*q
        } else {
            src.get(..inputs).unwrap_or_default()
        };
        if index == last {
            layer.forward_output(input, action);
        } else {
            layer.forward(input, dst.get_mut(..outputs).unwrap_or_default());
            core::mem::swap(&mut src, &mut dst);
        }
    }
    policy.action_scaling().apply(action);
    Ok(())
}

/// Runtime-sized inference, for callers that know the sizes only at run time (host tools,
/// simulators). Same kernels and bits as the typed actors.
impl Policy<'_> {
    /// 32-bit words of scratch [`Policy::forward_dyn`] needs.
    pub fn scratch_words(&self) -> usize {
        with_layer!(self.format(), L => scratch_words::<L>(self))
    }

    /// Computes the action for `obs` with a caller-provided scratch of at least
    /// [`Policy::scratch_words`] words. Fails only on wrong buffer lengths.
    pub fn forward_dyn(
        &self,
        obs: &[f32],
        action: &mut [f32],
        scratch: &mut [u32],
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
        with_layer!(self.format(), L => run::<L>(self, obs, action, scratch))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::error::{QuantFault, Section};
    use crate::policy::format::tests::{Aligned, encode_aligned, tiny_file, tiny_layers};
    use crate::policy::format::{Activation, Header, LayerDesc, Metadata, NumberFormat};
    use crate::policy::int8::{TANH_HIDDEN_OUTPUT_SCALE, divide_by_power_of_two, requantize};
    use crate::policy::int16::{WeightWidth, requantize_s64};
    use crate::policy::int32::requantize_q31;
    use crate::policy::layer::{LayerQuant, padded, push_values};
    use crate::policy::tanh::{TANH_OUTPUT_SCALE, tanh_q12_to_q15};
    use crate::policy::{DenseF32, DenseInt8, DenseInt16, DenseInt32};
    use std::vec::Vec;

    fn push_f32s(p: &mut Vec<u8>, v: &[f32]) {
        push_values(p, v.iter().map(|x| x.to_le_bytes()));
    }

    /// One layer of a test net, row-major, in whatever format the file has.
    #[derive(Clone, Debug)]
    struct TestLayer {
        desc: LayerDesc,
        weights: Vec<f32>,
        codes: Vec<i32>,
        quant: LayerQuant,
        bias: Vec<i64>,
        multiplier: Vec<i32>,
        shift: Vec<i32>,
    }

    /// A net's file and its layers: normalization and action scaling are the identity.
    struct TestNet {
        format: NumberFormat,
        layers: Vec<TestLayer>,
        file: Aligned,
    }

    /// xorshift64*, for the test data.
    struct Rng(u64);

    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
        }
        /// Uniform in `[lo, hi]`.
        fn int(&mut self, lo: i64, hi: i64) -> i64 {
            lo + (self.next() % (hi - lo + 1) as u64) as i64
        }
        fn float(&mut self) -> f32 {
            (self.next() >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
        }
    }

    /// A random valid net of `sizes` in `format`: ReLU hidden layers, tanh output.
    fn random_net(format: NumberFormat, sizes: &[usize], seed: u64) -> TestNet {
        let mut rng = Rng(seed | 1);
        let n = sizes.len() - 1;
        let mut layers = Vec::new();
        let (code_max, bias_max, shifts): (i64, i64, (i64, i64)) = match format {
            NumberFormat::F32 => (0, 0, (0, 0)),
            NumberFormat::Int8 => (127, 1 << 20, (-12, -1)),
            NumberFormat::Int16x8 => (127, 1 << 30, (-25, -8)),
            NumberFormat::Int16 => (32767, 1 << 36, (-31, -14)),
            NumberFormat::Int32 { weight_bits } => {
                ((1 << (weight_bits - 1)) - 1, 1 << 50, (-50, -20))
            }
        };
        let (mut in_scale, mut in_zero) = (0.01f32, 0i32);
        if format == NumberFormat::Int8 {
            in_zero = rng.int(-20, 20) as i32;
        }
        for k in 0..n {
            let (inputs, outputs) = (sizes[k], sizes[k + 1]);
            let last = k + 1 == n;
            let activation = if last {
                Activation::Tanh
            } else {
                Activation::Relu
            };
            let desc = LayerDesc::new(inputs as u32, outputs as u32, activation);
            let count = inputs * outputs;
            let weights: Vec<f32> = (0..count).map(|_| rng.float()).collect();
            let codes: Vec<i32> = (0..count)
                .map(|_| rng.int(-code_max, code_max) as i32)
                .collect();
            let out_scale = match (format, last) {
                (_, true) => TANH_OUTPUT_SCALE,
                _ => 0.02,
            };
            let out_zero = match (format, last) {
                (NumberFormat::Int8, false) => rng.int(-128, -100) as i32,
                _ => 0,
            };
            let quant = LayerQuant {
                input_scale: in_scale,
                input_zero_point: in_zero,
                output_scale: out_scale,
                output_zero_point: out_zero,
            };
            let bias = (0..outputs)
                .map(|_| match format {
                    NumberFormat::F32 => (rng.float() * 1000.0) as i64,
                    _ => rng.int(-bias_max, bias_max),
                })
                .collect();
            let multiplier = (0..outputs)
                .map(|_| rng.int(1 << 30, (1 << 31) - 1) as i32)
                .collect();
            let shift = (0..outputs)
                .map(|_| rng.int(shifts.0, shifts.1) as i32)
                .collect();
            layers.push(TestLayer {
                desc,
                weights,
                codes,
                quant,
                bias,
                multiplier,
                shift,
            });
            (in_scale, in_zero) = (out_scale, out_zero);
        }
        let descs: Vec<LayerDesc> = layers.iter().map(|l| l.desc).collect();
        let header = Header::new(format, &descs, Metadata::EMPTY).unwrap();
        let mut p = Vec::new();
        let (obs, act) = (sizes[0], sizes[n]);
        push_f32s(&mut p, &std::vec![0.0; obs]);
        push_f32s(&mut p, &std::vec![1.0; obs]);
        for l in &layers {
            let inputs = l.desc.inputs as usize;
            let code = |o: usize, i: usize| l.codes[o * inputs + i];
            match format {
                NumberFormat::F32 => {
                    let bias: Vec<f32> = l.bias.iter().map(|&b| b as f32 / 1000.0).collect();
                    DenseF32::write_block(l.desc, |o, i| l.weights[o * inputs + i], &bias, &mut p);
                }
                NumberFormat::Int8 => {
                    let bias: Vec<i32> = l.bias.iter().map(|&b| b as i32).collect();
                    DenseInt8::write_block(
                        l.desc,
                        &l.quant,
                        |o, i| code(o, i) as i8,
                        [&bias, &l.multiplier, &l.shift],
                        &mut p,
                    );
                }
                NumberFormat::Int16x8 | NumberFormat::Int16 => {
                    let width = format.int16_weights().unwrap();
                    DenseInt16::write_block(
                        l.desc,
                        width,
                        &l.quant,
                        code,
                        &l.bias,
                        [&l.multiplier, &l.shift],
                        &mut p,
                    );
                }
                NumberFormat::Int32 { weight_bits } => DenseInt32::write_block(
                    weight_bits,
                    &l.quant,
                    &l.codes,
                    &l.bias,
                    [&l.multiplier, &l.shift],
                    &mut p,
                ),
            }
        }
        push_f32s(&mut p, &std::vec![1.0; act]);
        push_f32s(&mut p, &std::vec![0.0; act]);
        TestNet {
            format,
            layers,
            file: encode_aligned(&header, &p),
        }
    }

    /// The net computed directly from its row-major values, one output at a time: the
    /// formulas of docs/policy-format.md section 4.
    fn reference(net: &TestNet, obs: &[f32]) -> Vec<f32> {
        let layers = &net.layers;
        let last = layers.len() - 1;
        if net.format == NumberFormat::F32 {
            let mut x = obs.to_vec();
            for l in layers {
                let inputs = l.desc.inputs as usize;
                x = (0..l.desc.outputs as usize)
                    .map(|o| {
                        let mut acc = 0.0f32;
                        for (w, &x) in l.weights[o * inputs..][..inputs].iter().zip(&x) {
                            acc += w * x;
                        }
                        l.desc.activation.apply(acc + l.bias[o] as f32 / 1000.0)
                    })
                    .collect();
            }
            return x;
        }
        let q0 = layers[0].quant;
        let mut x: Vec<i64> = obs
            .iter()
            .map(|&v| {
                let r = libm::roundf(v / q0.input_scale) as i32;
                i64::from(match net.format {
                    NumberFormat::Int8 => r.saturating_add(q0.input_zero_point).clamp(-128, 127),
                    NumberFormat::Int32 { .. } => r.max(-i32::MAX),
                    _ => r.clamp(-32767, 32767),
                })
            })
            .collect();
        let mut out = Vec::new();
        for (k, l) in layers.iter().enumerate() {
            let inputs = l.desc.inputs as usize;
            let mut y = Vec::new();
            for o in 0..l.desc.outputs as usize {
                let mut acc = l.bias[o];
                for (&w, &x) in l.codes[o * inputs..][..inputs].iter().zip(&x) {
                    acc += i64::from(w) * x;
                }
                let (m, s) = (l.multiplier[o], l.shift[o]);
                let v = match net.format {
                    NumberFormat::Int8 => requantize(acc as i32, m, s),
                    NumberFormat::Int32 { .. } => requantize_q31(acc, m, s),
                    _ => requantize_s64(acc, m, s),
                };
                if k == last {
                    // Every test net ends in tanh.
                    out.push(f32::from(tanh_q12_to_q15(v)) * TANH_OUTPUT_SCALE);
                } else {
                    let z = l.quant.output_zero_point;
                    y.push(i64::from(match net.format {
                        NumberFormat::Int8 => v.saturating_add(z).clamp(z.max(-128), 127),
                        NumberFormat::Int32 { .. } => v.max(0),
                        _ => v.clamp(0, 32767),
                    }));
                }
            }
            x = y;
        }
        out
    }

    /// The typed actor of `L` over `policy`, for a 2-hidden-layer net of these sizes.
    fn typed<'a, L: Layer<'a>, const O: usize, const H1: usize, const H2: usize, const A: usize>(
        policy: &Policy<'a>,
        obs: &[f32],
    ) -> Vec<f32> {
        let actor = Actor2::<L, O, H1, H2, A>::new(policy).unwrap();
        let mut action = [0.0f32; A];
        actor.forward(obs.try_into().unwrap(), &mut action);
        action.to_vec()
    }

    /// [`typed`] for each of `observations` in turn, through one set of buffers that every
    /// pass reuses (what the firmware does from step to step).
    fn typed_reusing<
        'a,
        L: Layer<'a>,
        const O: usize,
        const H1: usize,
        const H2: usize,
        const A: usize,
    >(
        policy: &Policy<'a>,
        observations: &[Vec<f32>],
    ) -> Vec<Vec<f32>> {
        let actor = Actor2::<L, O, H1, H2, A>::new(policy).unwrap();
        let mut buffers = Buffers::<L::Code, O, H1, H2>::new();
        observations
            .iter()
            .map(|obs| {
                let mut action = [0.0f32; A];
                actor.forward_with(
                    obs.as_slice().try_into().unwrap(),
                    &mut action,
                    &mut buffers,
                );
                action.to_vec()
            })
            .collect()
    }

    fn all_formats() -> [NumberFormat; 7] {
        [
            NumberFormat::F32,
            NumberFormat::Int8,
            NumberFormat::Int16x8,
            NumberFormat::Int16,
            NumberFormat::Int32 { weight_bits: 16 },
            NumberFormat::Int32 { weight_bits: 8 },
            NumberFormat::Int32 { weight_bits: 11 },
        ]
    }

    /// Every format's typed actor (fresh buffers and buffers reused from pass to pass) and
    /// runtime-sized actor of sizes `O-H1-H2-A` (random net `seed`) against the formulas, bit
    /// for bit, on `rounds` random observations.
    fn formulas<const O: usize, const H1: usize, const H2: usize, const A: usize>(
        seed: u64,
        rounds: usize,
    ) {
        for format in all_formats() {
            let net = random_net(format, &[O, H1, H2, A], seed);
            let policy = Policy::decode(&net.file).unwrap();
            let mut words = std::vec![0u32; policy.scratch_words()];
            let mut rng = Rng(seed * 77);
            let observations: Vec<Vec<f32>> = (0..rounds)
                .map(|_| (0..O).map(|_| rng.float() * 0.3).collect())
                .collect();
            let reused = with_layer!(format, L => {
                typed_reusing::<L, O, H1, H2, A>(&policy, &observations)
            });
            let bits = |v: &[f32]| v.iter().map(|a| a.to_bits()).collect::<Vec<_>>();
            for (obs, reused) in observations.iter().zip(&reused) {
                let want = reference(&net, obs);
                let got = with_layer!(format, L => typed::<L, O, H1, H2, A>(&policy, obs));
                assert_eq!(bits(&got), bits(&want), "{format} seed {seed}");
                assert_eq!(
                    bits(reused),
                    bits(&want),
                    "{format} seed {seed}, reused buffers"
                );
                let mut dynamic = [0.0f32; A];
                policy.forward_dyn(obs, &mut dynamic, &mut words).unwrap();
                assert_eq!(bits(&dynamic), bits(&want), "{format} seed {seed}");
            }
        }
    }

    #[test]
    fn every_format_computes_its_formulas_on_layers_wider_than_a_chunk() {
        // 70 and 37 hidden units: several of the portable int16 kernel's 32-channel chunks,
        // the last one partial, over inputs that end in a partial block (13) and that do not
        // (70).
        formulas::<13, 70, 37, 3>(5, 10);
    }

    #[test]
    fn every_format_computes_its_formulas_on_widths_that_fill_no_panel_or_group() {
        // 13 inputs, 9 and 6 hidden units, 3 actions: partial panels and groups everywhere.
        for seed in 1..4 {
            formulas::<13, 9, 6, 3>(seed, 20);
        }
    }

    #[test]
    fn weights_read_back_from_the_panels_as_written() {
        for format in all_formats() {
            let net = random_net(format, &[13, 9, 6, 3], 5);
            let policy = Policy::decode(&net.file).unwrap();
            for (k, l) in net.layers.iter().enumerate() {
                let inputs = l.desc.inputs as usize;
                for o in 0..l.desc.outputs as usize {
                    for i in 0..inputs {
                        let got = match format {
                            NumberFormat::F32 => policy
                                .dense_f32(k)
                                .unwrap()
                                .weight(o, i)
                                .map(|w| w.to_bits() as i64),
                            NumberFormat::Int8 => policy
                                .layer::<DenseInt8<'_>>(k)
                                .unwrap()
                                .weight(o, i)
                                .map(i64::from),
                            NumberFormat::Int16x8 | NumberFormat::Int16 => policy
                                .layer::<DenseInt16<'_>>(k)
                                .unwrap()
                                .weight(o, i)
                                .map(i64::from),
                            NumberFormat::Int32 { .. } => policy
                                .layer::<DenseInt32<'_>>(k)
                                .unwrap()
                                .weight(o, i)
                                .map(i64::from),
                        };
                        let want = match format {
                            NumberFormat::F32 => l.weights[o * inputs + i].to_bits() as i64,
                            _ => i64::from(l.codes[o * inputs + i]),
                        };
                        assert_eq!(got, Some(want), "{format} layer {k} ({o}, {i})");
                    }
                }
            }
        }
    }

    /// The same net in format 1, as version 1 wrote it: no padding, weights row-major.
    fn as_v1(net: &TestNet) -> Aligned {
        let policy = Policy::decode(&net.file).unwrap();
        let format = net.format;
        let mut p = Vec::new();
        let (obs, act) = (policy.observations(), policy.actions());
        let raw = |p: &mut Vec<u8>, v: &[f32]| p.extend(v.iter().flat_map(|x| x.to_le_bytes()));
        raw(&mut p, &std::vec![0.0; obs]);
        raw(&mut p, &std::vec![1.0; obs]);
        for l in &net.layers {
            let ints =
                |p: &mut Vec<u8>, v: &[i32]| p.extend(v.iter().flat_map(|x| x.to_le_bytes()));
            if format == NumberFormat::F32 {
                raw(&mut p, &l.weights);
                let bias: Vec<f32> = l.bias.iter().map(|&b| b as f32 / 1000.0).collect();
                raw(&mut p, &bias);
                continue;
            }
            p.extend(l.quant.to_le_bytes());
            match format {
                NumberFormat::Int8 | NumberFormat::Int16x8 => {
                    p.extend(l.codes.iter().map(|&c| c as i8 as u8))
                }
                NumberFormat::Int16 => {
                    p.extend(l.codes.iter().flat_map(|&c| (c as i16).to_le_bytes()))
                }
                NumberFormat::Int32 { weight_bits } => {
                    crate::policy::int32::pack_codes(l.codes.iter().copied(), weight_bits, &mut p)
                }
                NumberFormat::F32 => {}
            }
            if format == NumberFormat::Int8 {
                let bias: Vec<i32> = l.bias.iter().map(|&b| b as i32).collect();
                ints(&mut p, &bias);
            } else {
                p.extend(l.bias.iter().flat_map(|b| b.to_le_bytes()));
            }
            ints(&mut p, &l.multiplier);
            ints(&mut p, &l.shift);
        }
        raw(&mut p, &std::vec![1.0; act]);
        raw(&mut p, &std::vec![0.0; act]);
        let mut header = policy.header().clone();
        header.param_bytes = p.len() as u32;
        let mut out = std::vec![0u8; p.len() + 256];
        let n = postcard::to_slice(&(crate::policy::MAGIC, 1u16, &header), &mut out)
            .unwrap()
            .len();
        out.truncate(n);
        out.extend(&p);
        let crc = crate::policy::crc32(&out);
        out.extend(crc.to_le_bytes());
        Aligned::new(&out)
    }

    #[test]
    fn format_1_files_of_every_format_upgrade_to_the_bytes_format_2_writes() {
        for format in all_formats() {
            let net = random_net(format, &[13, 9, 6, 3], 9);
            let v1 = as_v1(&net);
            let mut out = std::vec![0u8; crate::policy::upgraded_len(&v1).unwrap()];
            let n = crate::policy::upgrade(&v1, &mut out).unwrap();
            assert_eq!(&out[..n], &net.file[..], "{format}");
            let mut words = std::vec![0u64; out.len().div_ceil(8)];
            let loaded = crate::policy::load(&v1, &mut words).unwrap();
            assert_eq!(loaded.format(), format);
        }
    }

    /// Writes `value` at `at` of `good`, reseals the CRC and expects `fault` in `layer`.
    fn assert_fault(good: &Aligned, at: usize, value: &[u8], expected: PolicyError) {
        let mut bad = good.clone();
        bad[at..at + value.len()].copy_from_slice(value);
        let body = bad.len() - 4;
        let crc = crate::policy::crc32(&bad[..body]);
        bad[body..].copy_from_slice(&crc.to_le_bytes());
        assert_eq!(Policy::decode(&bad).unwrap_err(), expected, "{expected:?}");
    }

    /// File offset of part `part` of layer `layer`.
    fn part_offset(file: &[u8], layer: usize, part: usize) -> usize {
        let policy = Policy::decode(file).unwrap();
        let (desc, _, start) = policy.layer_block(layer).unwrap();
        let lens = with_layer!(policy.format(), L => L::block(desc, policy.format()));
        policy.header_len()
            + start
            + lens.lens()[..part]
                .iter()
                .map(|&l| padded(l))
                .sum::<usize>()
    }

    #[test]
    fn quantization_faults_are_rejected_with_their_layer() {
        for format in all_formats().into_iter().skip(1) {
            let net = random_net(format, &[13, 9, 6, 3], 11);
            let good = &net.file;
            let quant = |layer: usize| part_offset(good, layer, 0);
            let at = |layer: usize, part: usize| part_offset(good, layer, part);
            let fault = |layer: u8, fault: QuantFault| PolicyError::Quantization { layer, fault };
            let channel = 0;
            assert_fault(
                good,
                quant(0),
                &(-1.0f32).to_le_bytes(),
                fault(0, QuantFault::Scale),
            );
            assert_fault(
                good,
                quant(1),
                &0.5f32.to_le_bytes(),
                fault(1, QuantFault::Chain),
            );
            assert_fault(
                good,
                quant(2) + 8,
                &(1.0f32 / 256.0).to_le_bytes(),
                fault(2, QuantFault::TanhScale),
            );
            assert_fault(
                good,
                at(1, 3),
                &(-1i32).to_le_bytes(),
                fault(1, QuantFault::Multiplier { channel }),
            );
            let (too_big_shift, too_big_bias): (i32, i64) = match format {
                NumberFormat::Int8 => (31, (1 << 30) + 1),
                NumberFormat::Int32 { .. } => (31, (1 << 58) + 1),
                _ => (15, (1 << 40) + 1),
            };
            assert_fault(
                good,
                at(1, 4),
                &too_big_shift.to_le_bytes(),
                fault(1, QuantFault::Shift { channel }),
            );
            let bias = if format == NumberFormat::Int8 {
                (too_big_bias as i32).to_le_bytes().to_vec()
            } else {
                too_big_bias.to_le_bytes().to_vec()
            };
            assert_fault(
                good,
                at(1, 2),
                &bias,
                fault(1, QuantFault::Bias { channel }),
            );
            if format != NumberFormat::Int8 {
                assert_fault(
                    good,
                    quant(0) + 4,
                    &1i32.to_le_bytes(),
                    fault(0, QuantFault::ZeroPoint),
                );
            }
            if format.int32_weight_bits().is_none() {
                // Layer 2 has 3 outputs: row 3 of its panel is padding.
                let padding = at(2, 1) + 3 * 4;
                assert_fault(
                    good,
                    padding,
                    &[1],
                    PolicyError::Padding {
                        section: Section::Weights(2),
                        index: 12,
                    },
                );
            }
        }
    }

    #[test]
    fn int32_weight_bits_outside_2_to_16_are_a_malformed_header() {
        let net = random_net(NumberFormat::Int32 { weight_bits: 10 }, &[13, 9, 6, 3], 1);
        for bits in [0u8, 1, 17, 255] {
            let mut bad = net.file.clone();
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
    fn f32_actor_computes_the_tiny_net() {
        let file = tiny_file();
        let policy = Policy::decode(&file).unwrap();
        let actor = Actor1::<DenseF32<'_>, 2, 2, 1>::new(&policy).unwrap();
        let mut action = [0.0];
        actor.forward(&[1.5, 1.0], &mut action);
        // x = [1.5, 1.0]; h = relu([0.75, 2.25]); y = 2 * tanh(0.75 - 2.25 + 0.125).
        assert_eq!(action[0].to_bits(), (2.0 * libm::tanhf(-1.375)).to_bits());
    }

    /// The tiny net in int8: identity weights scaled by 1/64, ReLU hidden, tanh output.
    fn tiny_int8_file() -> Aligned {
        let header = Header::new(NumberFormat::Int8, &tiny_layers(), Metadata::EMPTY).unwrap();
        let [l0, l1] = tiny_layers();
        let mut p = Vec::new();
        push_f32s(&mut p, &[0.0, 0.0]);
        push_f32s(&mut p, &[1.0, 1.0]);
        let q0 = LayerQuant {
            input_scale: 1.0 / 64.0,
            input_zero_point: 0,
            output_scale: 1.0 / 32.0,
            output_zero_point: -128,
        };
        // W0 = I with s_w = 1/64; s_in s_w / s_out = 2^-7.
        let w0 = [[64i8, 0], [0, 64]];
        DenseInt8::write_block(
            l0,
            &q0,
            |o, i| w0[o][i],
            [&[0, 0], &[1 << 30; 2], &[-6; 2]],
            &mut p,
        );
        let q1 = LayerQuant {
            input_scale: 1.0 / 32.0,
            input_zero_point: -128,
            output_scale: 1.0 / 32768.0,
            output_zero_point: 0,
        };
        // W1 = [1, -1]; bias -z_in * (64 - 64) = 0; s_in s_w / 2^-12 = 2.
        DenseInt8::write_block(
            l1,
            &q1,
            |_, i| [64, -64][i],
            [&[0], &[1 << 30], &[2]],
            &mut p,
        );
        push_f32s(&mut p, &[1.0]);
        push_f32s(&mut p, &[0.0]);
        encode_aligned(&header, &p)
    }

    #[test]
    fn int8_actor_computes_the_tiny_net_in_fixed_point() {
        let file = tiny_int8_file();
        let policy = Policy::decode(&file).unwrap();
        let actor = Actor1::<DenseInt8<'_>, 2, 2, 1>::new(&policy).unwrap();
        let mut action = [0.0];
        actor.forward(&[0.5, 0.25], &mut action);
        // q = [32, 16]; h = [-112, -120] (0.5, 0.25); pre = 0.25 in Q12 = 1024; table[8].
        assert_eq!(action[0], 8025.0 / 32768.0);
        assert_eq!(TANH_HIDDEN_OUTPUT_SCALE, 1.0 / 128.0);
        assert_eq!(divide_by_power_of_two(-3, 1), -2);
    }

    #[test]
    fn symmetric_actors_compute_the_tiny_net_in_fixed_point() {
        // Inputs and hidden outputs at scale 2^-12, weight 1 as code 64 (or 256 for int32 at
        // 2^-20).
        for (format, scale_bits, one) in [
            (NumberFormat::Int16x8, 12, 64i32),
            (NumberFormat::Int16, 12, 64),
            (NumberFormat::Int32 { weight_bits: 10 }, 20, 256),
        ] {
            let header = Header::new(format, &tiny_layers(), Metadata::EMPTY).unwrap();
            let [l0, l1] = tiny_layers();
            let one_bits = one.trailing_zeros() as i32;
            let scale = libm::exp2f(-scale_bits as f32);
            let q0 = LayerQuant {
                input_scale: scale,
                input_zero_point: 0,
                output_scale: scale,
                output_zero_point: 0,
            };
            let q1 = LayerQuant {
                output_scale: 1.0 / 32768.0,
                ..q0
            };
            let mut p = Vec::new();
            push_f32s(&mut p, &[0.0, 0.0]);
            push_f32s(&mut p, &[1.0, 1.0]);
            // s_in s_w / s_out = 1 / one = 2^30 * 2^(shift - 31); layer 1: 2^(12 - scale_bits) / one.
            let shift0 = [1 - one_bits; 2];
            let shift1 = [13 - scale_bits - one_bits];
            let w0 = [[one, 0], [0, one]];
            match format.int16_weights() {
                Some(width) => {
                    DenseInt16::write_block(
                        l0,
                        width,
                        &q0,
                        |o, i| w0[o][i],
                        &[0, 0],
                        [&[1 << 30; 2], &shift0],
                        &mut p,
                    );
                    DenseInt16::write_block(
                        l1,
                        width,
                        &q1,
                        |_, i| [one, -one][i],
                        &[0],
                        [&[1 << 30], &shift1],
                        &mut p,
                    );
                }
                None => {
                    DenseInt32::write_block(
                        10,
                        &q0,
                        &[one, 0, 0, one],
                        &[0, 0],
                        [&[1 << 30; 2], &shift0],
                        &mut p,
                    );
                    DenseInt32::write_block(
                        10,
                        &q1,
                        &[one, -one],
                        &[0],
                        [&[1 << 30], &shift1],
                        &mut p,
                    );
                }
            }
            push_f32s(&mut p, &[1.0]);
            push_f32s(&mut p, &[0.0]);
            let file = encode_aligned(&header, &p);
            let policy = Policy::decode(&file).unwrap();
            let forward = |obs: [f32; 2]| -> f32 {
                let mut action = [0.0];
                match format {
                    NumberFormat::Int32 { .. } => Actor1::<DenseInt32<'_>, 2, 2, 1>::new(&policy)
                        .unwrap()
                        .forward(&obs, &mut action),
                    _ => Actor1::<DenseInt16<'_>, 2, 2, 1>::new(&policy)
                        .unwrap()
                        .forward(&obs, &mut action),
                }
                action[0]
            };
            // q = [0.5, 0.25] / s; h = the same (0.5, 0.25); pre = 0.25 in Q12 = 1024; table[8].
            assert_eq!(forward([0.5, 0.25]), 8025.0 / 32768.0, "{format}");
            // Negative pre-activations go through ReLU to 0, then tanh(-0.25).
            assert_eq!(forward([0.25, 0.5]), -8025.0 / 32768.0, "{format}");
            assert_eq!(forward([-0.5, -0.25]), 0.0, "{format}");
            if format.int16_weights() == Some(WeightWidth::I8) {
                let l = policy.layer::<DenseInt16<'_>>(1).unwrap();
                assert_eq!((l.weight(0, 0), l.weight(0, 1)), (Some(64), Some(-64)));
            }
        }
    }

    #[test]
    fn runtime_forward_checks_its_buffers() {
        let file = tiny_file();
        let policy = Policy::decode(&file).unwrap();
        let mut words = std::vec![0u32; policy.scratch_words()];
        assert!(matches!(
            policy.forward_dyn(&[0.0; 3], &mut [0.0], &mut words),
            Err(PolicyError::BufferLength {
                expected: 2,
                found: 3
            })
        ));
        assert!(matches!(
            policy.forward_dyn(&[0.0; 2], &mut [0.0], &mut []),
            Err(PolicyError::BufferLength { .. })
        ));
    }

    #[test]
    fn architecture_and_format_mismatches_name_what_differs() {
        let file = tiny_file();
        let policy = Policy::decode(&file).unwrap();
        let err = |e: Result<(), PolicyError>| e.unwrap_err();
        type F<'a> = DenseF32<'a>;
        assert_eq!(
            err(Actor1::<F<'_>, 3, 2, 1>::new(&policy).map(|_| ())),
            PolicyError::Architecture {
                dim: Dim::Observations,
                in_file: 2,
                compiled: 3
            }
        );
        assert_eq!(
            err(Actor1::<F<'_>, 2, 4, 1>::new(&policy).map(|_| ())),
            PolicyError::Architecture {
                dim: Dim::Hidden(1),
                in_file: 2,
                compiled: 4
            }
        );
        assert_eq!(
            err(Actor1::<F<'_>, 2, 2, 6>::new(&policy).map(|_| ())),
            PolicyError::Architecture {
                dim: Dim::Actions,
                in_file: 1,
                compiled: 6
            }
        );
        assert_eq!(
            err(Actor2::<F<'_>, 2, 2, 2, 1>::new(&policy).map(|_| ())),
            PolicyError::Architecture {
                dim: Dim::Layers,
                in_file: 2,
                compiled: 3
            }
        );
        assert_eq!(
            err(Actor1::<DenseInt16<'_>, 2, 2, 1>::new(&policy).map(|_| ())),
            PolicyError::WrongFormat {
                in_file: NumberFormat::F32
            }
        );
    }
}
