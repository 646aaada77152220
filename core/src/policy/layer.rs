//! What the dense layers of every number format have in common: the [`Layer`] trait (a format's
//! byte layout, checks and kernels), the layout rules of a layer block (parts padded to
//! [`SECTION_ALIGN`], weights in panels of four rows), and, for the fixed-point formats, the
//! quantization record and the checks they share.
//!
//! A number format is one type implementing [`Layer`] in a file of its own
//! ([`float32`](super::float32), [`int8`](super::int8), [`int16`](super::int16),
//! [`int32`](super::int32)) and one arm of [`NumberFormat`] and of `with_layer!`
//! (`format.rs`): everything else (the file's sizes and checks, the typed actors, the
//! runtime-sized forward pass, the upgrade of format-1 files) goes through the trait.

use super::error::{PolicyError, QuantFault};
use super::format::{Activation, LayerDesc, NumberFormat};
use super::tanh::TANH_OUTPUT_SCALE;

/// Every part of the parameter block starts at a multiple of this many bytes from the start of
/// the file, so that a device reads it in place as a typed slice; zero bytes pad each part.
pub const SECTION_ALIGN: usize = 8;

/// Most parts of a layer block (quantization record, weights, bias, multiplier, shift).
pub const MAX_PARTS: usize = 5;

/// Rows of a weight panel: the kernels compute four output channels per pass over the input.
pub const PANEL_ROWS: usize = 4;

/// `len` rounded up to a multiple of [`SECTION_ALIGN`].
pub const fn padded(len: usize) -> usize {
    len.div_ceil(SECTION_ALIGN) * SECTION_ALIGN
}

/// The parts of a layer block in file order: each one's length in bytes before its padding.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Block {
    lens: [usize; MAX_PARTS],
    parts: usize,
}

impl Block {
    /// A block of parts with these lengths (at most [`MAX_PARTS`]; more are ignored).
    pub fn new(lens: &[usize]) -> Self {
        let mut block = Self {
            lens: [0; MAX_PARTS],
            parts: lens.len().min(MAX_PARTS),
        };
        for (slot, &len) in block.lens.iter_mut().zip(lens) {
            *slot = len;
        }
        block
    }

    /// The parts' lengths before padding.
    pub fn lens(&self) -> &[usize] {
        self.lens.get(..self.parts).unwrap_or_default()
    }

    /// Bytes of the block in the file: every part padded.
    pub fn bytes(&self) -> usize {
        self.lens().iter().map(|&len| padded(len)).sum()
    }

    /// The parts of `block` without their padding (`None` if `block` is shorter than the
    /// layout); unused entries are empty.
    pub fn split<'a>(&self, block: &'a [u8]) -> Option<[&'a [u8]; MAX_PARTS]> {
        let mut parts = [&[][..]; MAX_PARTS];
        let mut at = 0;
        for (part, &len) in parts.iter_mut().zip(self.lens()) {
            *part = block.get(at..at + len)?;
            at += padded(len);
        }
        Some(parts)
    }

    /// Offset in `block` of the first non-zero padding byte, if any.
    pub fn first_nonzero_padding(&self, block: &[u8]) -> Option<usize> {
        let mut at = 0;
        for &len in self.lens() {
            let pad = block.get(at + len..at + padded(len)).unwrap_or_default();
            if let Some(k) = pad.iter().position(|&b| b != 0) {
                return Some(at + len + k);
            }
            at += padded(len);
        }
        None
    }
}

/// The weight panels of a layer: rows in panels of [`PANEL_ROWS`] (the last one completed with
/// zero rows), each panel a sequence of groups, one 32-bit word per row per group holding
/// `per_word` consecutive inputs (the last group completed with zero weights).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Panels {
    /// Inputs of the layer.
    pub inputs: usize,
    /// Outputs of the layer.
    pub outputs: usize,
    /// Weights per word: 1 (f32), 2 (int16) or 4 (int8).
    pub per_word: usize,
}

impl Panels {
    /// Panels of a layer with weights of `per_word` to a 32-bit word.
    pub const fn new(desc: LayerDesc, per_word: usize) -> Self {
        Self {
            inputs: desc.inputs as usize,
            outputs: desc.outputs as usize,
            per_word,
        }
    }

    /// Number of panels.
    pub const fn count(&self) -> usize {
        self.outputs.div_ceil(PANEL_ROWS)
    }

    /// Groups per panel.
    pub const fn groups(&self) -> usize {
        self.inputs.div_ceil(self.per_word)
    }

    /// Bytes of all panels.
    pub const fn bytes(&self) -> usize {
        self.count() * self.groups() * 4 * PANEL_ROWS
    }

    /// Index, counted in weights, of `W[output][input]` in the panels, where `slot` maps an
    /// input's place in its group to its place in the word.
    pub fn index(&self, output: usize, input: usize, slot: impl Fn(usize) -> usize) -> usize {
        let (panel, row) = (output / PANEL_ROWS, output % PANEL_ROWS);
        let (group, k) = (input / self.per_word, input % self.per_word);
        ((panel * self.groups() + group) * PANEL_ROWS + row) * self.per_word + slot(k)
    }

    /// Every weight position in file order, as `(output, input)` (`None` for padding), where
    /// `place` maps a word's place to the input's place in its group.
    pub fn order(
        self,
        place: impl Fn(usize) -> usize + Copy,
    ) -> impl Iterator<Item = Option<(usize, usize)>> {
        let groups = self.groups();
        (0..self.count()).flat_map(move |panel| {
            (0..groups).flat_map(move |group| {
                (0..PANEL_ROWS).flat_map(move |row| {
                    (0..self.per_word).map(move |j| {
                        let (output, input) =
                            (panel * PANEL_ROWS + row, group * self.per_word + place(j));
                        (output < self.outputs && input < self.inputs).then_some((output, input))
                    })
                })
            })
        })
    }
}

/// Appends `bytes` and the zero padding after them.
pub fn push_part(out: &mut impl Extend<u8>, bytes: &[u8]) {
    out.extend(bytes.iter().copied());
    push_padding(out, bytes.len());
}

/// Appends the zero padding of a part of `len` bytes.
pub fn push_padding(out: &mut impl Extend<u8>, len: usize) {
    out.extend(core::iter::repeat_n(0, padded(len) - len));
}

/// Appends little-endian values as one padded part.
pub fn push_values<const N: usize>(
    out: &mut impl Extend<u8>,
    values: impl Iterator<Item = [u8; N]>,
) {
    let mut len = 0;
    out.extend(values.flat_map(|v| {
        len += N;
        v
    }));
    push_padding(out, len);
}

/// The scale and zero point of a fixed-point layer's output, which the next layer's input must
/// repeat bit for bit.
pub type OutputQuant = (f32, i32);

/// A dense layer in one number format, viewed in place in a policy file: its byte layout, its
/// checks, and its kernels.
///
/// A typed actor chains `quantize_input`, `forward` for every hidden layer and
/// `forward_output`, the activations living in buffers of [`Layer::Code`] between them.
pub trait Layer<'a>: Copy + Sized {
    /// An activation between layers: f32, or a fixed-point code.
    type Code: bytemuck::Pod + Default;

    /// Index of the weights among the block's parts.
    const WEIGHTS: usize;

    /// The type's path from outside the crate, for generated code (the firmware's `build.rs`
    /// names the actor's layer type with it).
    const PATH: &'static str;

    /// Whether [`Layer::forward`] takes an input longer than the layer's, zeros past its inputs
    /// up to a whole block of four codes, as it is (its kernels take whole blocks; an input
    /// that ends in a partial block it would copy). The typed actors then quantize the
    /// observation into such a block.
    const WHOLE_BLOCK_INPUT: bool = false;

    /// Whether this type reads layers of `format`.
    fn reads(format: NumberFormat) -> bool;

    /// The parts of a layer block of `format` (lengths before padding).
    fn block(desc: LayerDesc, format: NumberFormat) -> Block;

    /// The layer from its block's parts (`None` if a part has the wrong length or alignment).
    fn view(desc: LayerDesc, format: NumberFormat, parts: [&'a [u8]; MAX_PARTS]) -> Option<Self>;

    /// Sizes and activation.
    fn desc(&self) -> LayerDesc;

    /// The quantization record of a fixed-point layer (`None` for f32).
    fn quantization(&self) -> Option<LayerQuant> {
        None
    }

    /// Checks every value of the layer (`layer` is its index; `last` whether it is the output
    /// layer; `previous` the previous fixed-point layer's output quantization) and returns this
    /// layer's output quantization for the next one.
    fn check(
        &self,
        layer: u8,
        last: bool,
        previous: Option<OutputQuant>,
    ) -> Result<Option<OutputQuant>, PolicyError>;

    /// The first layer's input: the normalized observation in this format's codes.
    fn quantize_input(&self, x: &[f32], q: &mut [Self::Code]);

    /// A hidden layer: `y = act(W x + b)` in codes.
    fn forward(&self, x: &[Self::Code], y: &mut [Self::Code]);

    /// The output layer: `y = act(W x + b)` as f32.
    fn forward_output(&self, x: &[Self::Code], y: &mut [f32]);

    /// Bytes of the weights in format 1 (row-major, no padding).
    fn v1_weight_bytes(desc: LayerDesc, format: NumberFormat) -> usize;

    /// Appends the weights part (padded) from format 1's row-major weight bytes.
    fn upgrade_weights(desc: LayerDesc, format: NumberFormat, v1: &[u8], out: &mut impl Extend<u8>);
}

/// Quantization parameters of one fixed-point layer (the 16-byte record at the start of its
/// block).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LayerQuant {
    /// Scale of the input codes.
    pub input_scale: f32,
    /// Zero point of the input codes (int8: in `[-128, 127]`; the other formats: 0).
    pub input_zero_point: i32,
    /// Scale of the output: the codes of a hidden layer, the f32 conversion factor of the last.
    pub output_scale: f32,
    /// Zero point of a hidden int8 layer's output (0 otherwise).
    pub output_zero_point: i32,
}

impl LayerQuant {
    /// Bytes of the record.
    pub const BYTES: usize = 16;

    /// Reads the 16-byte little-endian record (`f32, i32, f32, i32`).
    pub fn from_le_bytes(bytes: &[u8]) -> Option<Self> {
        let field = |k: usize| -> Option<[u8; 4]> { bytes.get(4 * k..4 * k + 4)?.try_into().ok() };
        Some(Self {
            input_scale: f32::from_le_bytes(field(0)?),
            input_zero_point: i32::from_le_bytes(field(1)?),
            output_scale: f32::from_le_bytes(field(2)?),
            output_zero_point: i32::from_le_bytes(field(3)?),
        })
    }

    /// The 16-byte little-endian record.
    pub fn to_le_bytes(&self) -> [u8; 16] {
        let mut out = [0u8; 16];
        let parts = [
            self.input_scale.to_le_bytes(),
            self.input_zero_point.to_le_bytes(),
            self.output_scale.to_le_bytes(),
            self.output_zero_point.to_le_bytes(),
        ];
        for (dst, src) in out.chunks_exact_mut(4).zip(parts) {
            dst.copy_from_slice(&src);
        }
        out
    }

    /// This record's output quantization, for chaining.
    pub const fn output(&self) -> OutputQuant {
        (self.output_scale, self.output_zero_point)
    }
}

/// The per-channel limits of a layer with an i64 accumulator, as the decoder checks them and
/// the quantizer must respect them: `|bias| <= bias`, `multiplier >= 0`, `shift` in `shift`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChannelBounds {
    /// Largest bias magnitude.
    pub bias: i64,
    /// Accepted shifts.
    pub shift: core::ops::RangeInclusive<i32>,
}

impl ChannelBounds {
    /// The first channel of `channels` (`(bias, multiplier, shift)`) outside the limits.
    pub(crate) fn check(
        &self,
        channels: impl Iterator<Item = (i64, i32, i32)>,
    ) -> Result<(), QuantFault> {
        for (channel, (bias, multiplier, shift)) in channels.enumerate() {
            let channel = channel as u32;
            if !(-self.bias..=self.bias).contains(&bias) {
                return Err(QuantFault::Bias { channel });
            }
            if multiplier < 0 {
                return Err(QuantFault::Multiplier { channel });
            }
            if !self.shift.contains(&shift) {
                return Err(QuantFault::Shift { channel });
            }
        }
        Ok(())
    }
}

/// Whether `scale` is a positive finite number.
pub(crate) fn positive_finite(scale: f32) -> bool {
    scale.is_finite() && scale > 0.0
}

/// The record of a layer with symmetric activations (int16 and int32): positive finite
/// scales, zero points 0, chained to the previous layer, tanh output Q0.15.
pub(crate) fn check_symmetric(
    q: LayerQuant,
    desc: LayerDesc,
    previous: Option<OutputQuant>,
) -> Result<(), QuantFault> {
    if !positive_finite(q.input_scale) || !positive_finite(q.output_scale) {
        return Err(QuantFault::Scale);
    }
    if q.input_zero_point != 0 || q.output_zero_point != 0 {
        return Err(QuantFault::ZeroPoint);
    }
    let chained = previous.is_none_or(|(scale, _)| scale.to_bits() == q.input_scale.to_bits());
    if !chained {
        return Err(QuantFault::Chain);
    }
    if desc.activation == Activation::Tanh && q.output_scale != TANH_OUTPUT_SCALE {
        return Err(QuantFault::TanhScale);
    }
    Ok(())
}

/// `libm::roundf(v) as i32` (half away from zero; saturating; NaN to 0), in a truncating
/// conversion and one comparison, the same bits for every `v` (test below).
///
/// The subtraction is exact: below 2^23 in magnitude `v` and its truncation are within a factor
/// of 2 of each other (or the truncation is 0); above, `v` is an integer and equals it until
/// the conversion saturates, where the remainder is 0 or at least 128.
#[inline]
pub(crate) fn round_to_i32(v: f32) -> i32 {
    let t = v as i32;
    let rest = v - t as f32;
    if rest >= 0.5 {
        t.saturating_add(1)
    } else if rest <= -0.5 {
        t.saturating_sub(1)
    } else {
        t
    }
}

/// `v` rounded half away from zero for codes clamped to a range inside `[-2^30 + 128, 2^30 -
/// 128]` (int8's with any zero point in `[-128, 127]`, int16's): `libm::roundf(v)` for `|v| <
/// 2^30`, above a value of at least 2^30 with `v`'s sign (NaN: 0), so that the clamped code is
/// [`round_to_i32`]'s (test below).
///
/// From one truncating conversion and no float comparison: `n = trunc(2v)` (doubling is exact;
/// the conversion saturates), then `ceil(n / 2)` for `n >= 0` (`floor(v + 1/2)`) and `floor(n /
/// 2)` below (`-floor(-v + 1/2)`).
#[inline(always)]
pub(crate) fn round_for_codes(v: f32) -> i32 {
    let n = (v + v) as i32;
    (n >> 1) + (n & !(n >> 31) & 1)
}

/// A fixed-point layer's bias, multiplier and shift of one channel.
pub(crate) type Channel<B> = (B, i32, i32);

/// Per output channel of a layer's typed parts: `(bias, multiplier, shift)`.
pub(crate) fn channels<'s, B: Copy>(
    bias: &'s [B],
    multiplier: &'s [i32],
    shift: &'s [i32],
) -> impl Iterator<Item = Channel<B>> + 's {
    bias.iter()
        .zip(multiplier)
        .zip(shift)
        .map(|((&b, &m), &s)| (b, m, s))
}

/// The typed view of a part (`None` if its length or alignment does not fit `T`).
pub(crate) fn typed<T: bytemuck::Pod>(part: &[u8]) -> Option<&[T]> {
    bytemuck::try_cast_slice(part).ok()
}

/// Most codes of an input that [`whole_blocks`] copies.
pub(crate) const SHORT: usize = 64;

/// [`SHORT`] codes, 8-byte aligned (the kernels load input pairs with `LDRD`).
#[repr(C, align(8))]
pub(crate) struct Short(pub [i16; SHORT]);

impl Short {
    pub const fn new() -> Self {
        Self([0; SHORT])
    }
}

/// `x` as the kernels take it: the kernels run their asm on whole blocks of four inputs only,
/// so an input that ends in a partial block would have every panel add its last inputs in
/// portable code. An input of at most [`SHORT`] codes that does (the first layer's
/// observation) is copied into `buf` (created, and zeroed, only then) with zeros up to a whole
/// block; the zeros meet the panels' zero padding, as an input past the end reads 0 anyway.
/// Others are returned as they are.
#[inline(always)]
pub(crate) fn whole_blocks<'b>(x: &'b [i16], buf: &'b mut Option<Short>) -> &'b [i16] {
    let n = x.len().next_multiple_of(4);
    if n == x.len() || n > SHORT {
        return x;
    }
    let buf = buf.insert(Short::new());
    for (b, &v) in buf.0.iter_mut().zip(x) {
        *b = v;
    }
    buf.0.get(..n).unwrap_or_default()
}

/// The output `y[o]` of panel `panel`'s row `row`, if the layer has that output.
#[inline(always)]
pub(crate) fn output_of<T>(y: &mut [T], panel: usize, row: usize) -> Option<&mut T> {
    y.get_mut(panel * PANEL_ROWS + row)
}

/// The bias of output `o`, or 0 for a padding row.
#[inline(always)]
pub(crate) fn bias_of<B: Copy + Default>(bias: &[B], o: usize) -> B {
    bias.get(o).copied().unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_codes_rounding_gives_round_to_i32s_int8_and_int16_codes() {
        let mut values = std::vec![
            0.0f32,
            -0.0,
            0.49999997,
            -0.49999997,
            8388607.5,
            -8388607.5,
            1073741760.0,
            -1073741760.0,
            1073741824.0,
            -1073741824.0,
            2147483648.0,
            -2147483904.0,
            f32::MAX,
            f32::MIN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            f32::MIN_POSITIVE,
            1e-45,
        ];
        values.extend((-1200..1200).map(|k| k as f32 * 0.25));
        // Bit patterns across the whole f32 range, every 9973rd.
        values.extend((0..=u32::MAX).step_by(9973).map(f32::from_bits));
        for v in values {
            let (new, old) = (round_for_codes(v), round_to_i32(v));
            if v.abs() < 1073741824.0 {
                assert_eq!(new, old, "{v:e}");
            }
            for zero in -128..=127 {
                let code = |r: i32| r.saturating_add(zero).clamp(-128, 127);
                assert_eq!(code(new), code(old), "{v:e} {zero}");
            }
            let int16 = |r: i32| r.clamp(-32767, 32767);
            assert_eq!(int16(new), int16(old), "{v:e}");
        }
    }

    #[test]
    fn rounding_matches_libm_roundf_on_every_kind_of_value() {
        let mut specials = std::vec![
            0.0f32,
            -0.0,
            0.5,
            -0.5,
            1.5,
            -1.5,
            2.5,
            -2.5,
            0.49999997,
            -0.49999997,
            8388607.5,
            -8388607.5,
            8388608.0,
            16777217.0,
            2147483520.0,
            2147483648.0,
            -2147483648.0,
            -2147483904.0,
            4294967296.0,
            f32::MAX,
            f32::MIN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            f32::MIN_POSITIVE,
            1e-45,
        ];
        for k in -40..40 {
            specials.push(k as f32 * 0.25);
        }
        for v in specials {
            assert_eq!(round_to_i32(v), libm::roundf(v) as i32, "{v:e}");
        }
        // Bit patterns across the whole f32 range, every 997th.
        let mut bits = 0u32;
        while let Some(next) = bits.checked_add(997) {
            let v = f32::from_bits(bits);
            assert_eq!(round_to_i32(v), libm::roundf(v) as i32, "{bits:#x}");
            bits = next;
        }
    }

    #[test]
    fn panels_place_rows_by_four_and_pad_the_last_panel_and_group() {
        let panels = Panels {
            inputs: 3,
            outputs: 5,
            per_word: 2,
        };
        assert_eq!(
            (panels.count(), panels.groups(), panels.bytes()),
            (2, 2, 64)
        );
        let order: std::vec::Vec<_> = panels.order(|j| j).collect();
        assert_eq!(order.len(), 32);
        // Panel 0, group 0: rows 0-3, inputs 0 and 1.
        assert_eq!(
            order[..4],
            [Some((0, 0)), Some((0, 1)), Some((1, 0)), Some((1, 1))]
        );
        // Panel 0, group 1: input 3 does not exist.
        assert_eq!(order[8..10], [Some((0, 2)), None]);
        // Panel 1: only row 4 exists.
        assert_eq!(order[16..20], [Some((4, 0)), Some((4, 1)), None, None]);
        for (k, place) in order.iter().enumerate() {
            if let Some((o, i)) = *place {
                assert_eq!(panels.index(o, i, |k| k), k);
            }
        }
    }

    #[test]
    fn an_input_copied_to_whole_blocks_gives_the_same_sums() {
        for n in (0..=12usize).chain(SHORT - 2..=SHORT + 9) {
            // Enough groups of four rows for the input, weights of every sign.
            let panel: std::vec::Vec<rlfc_dsp::GroupI8> = (0..n.div_ceil(4))
                .map(|g| {
                    core::array::from_fn(|r| {
                        core::array::from_fn(|j| ((16 * g + 4 * r + j) as i8).wrapping_sub(64))
                    })
                })
                .collect();
            let x: std::vec::Vec<i16> = (0..n).map(|i| 7 - 3 * i as i16).collect();
            let mut want = [5i32; 4];
            rlfc_dsp::dot_i8_i32(&panel, &x, &mut want);
            let mut buf = None;
            let padded = whole_blocks(&x, &mut buf);
            let copied = n % 4 != 0 && n <= SHORT;
            assert_eq!(padded.len(), if copied { n.next_multiple_of(4) } else { n });
            let mut got = [5i32; 4];
            rlfc_dsp::dot_i8_i32(&panel, padded, &mut got);
            assert_eq!(got, want, "{n} inputs");
        }
    }

    #[test]
    fn blocks_pad_every_part_and_split_it_back() {
        let block = Block::new(&[16, 5, 12]);
        assert_eq!(block.bytes(), 16 + 8 + 16);
        let mut bytes = [0u8; 40];
        bytes[16..21].copy_from_slice(&[1, 2, 3, 4, 5]);
        let parts = block.split(&bytes).unwrap();
        assert_eq!(parts[1], &[1, 2, 3, 4, 5]);
        assert_eq!(parts[2].len(), 12);
        assert!(parts[3].is_empty());
        assert_eq!(block.first_nonzero_padding(&bytes), None);
        bytes[22] = 9;
        assert_eq!(block.first_nonzero_padding(&bytes), Some(22));
        assert!(block.split(&bytes[..35]).is_none());
    }
}
