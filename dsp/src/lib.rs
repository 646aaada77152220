//! The inner loops of rlfc's dense layers: the dot products of one panel of four weight rows with
//! the layer's input, in each number format's arithmetic.
//!
//! Each function has one meaning and two implementations that give the same bits:
//!
//! - portable Rust ([`portable`]), used on the host and wherever the Cortex-M4F instructions are
//!   not enabled;
//! - with the feature `cortex-m4f` on a 32-bit ARM target, inline asm (`src/arm.rs`, the only
//!   unsafe code the device runs) for the part of the input that fills whole blocks, the rest
//!   through the portable code. The asm uses what LLVM does not form from the portable code in
//!   the firmware images (opt-level 3, LTO, `target-cpu=cortex-m4`: no `SMLAD` or `SMLALD` at
//!   all, no `VLDM`): `VLDM` loads of 4 and 16 floats, `LDRD` pairs, `SMLAD` / `SMLALD` (two
//!   16-bit multiply-adds per instruction) and `SXTB16` (two bytes to two halfwords)
//!   (docs/firmware.md, "The inner loops").
//!
//! The QEMU test `tests/tests/qemu_inference.rs` runs both implementations on the emulated
//! Cortex-M4F over the same random operands (firmware-sim/qemu/src/bin/dsp_check.rs) and
//! requires equal bits; the host tests check the portable code against the formulas below.
//!
//! Panel layouts (the policy file's, docs/policy-format.md section 3): a panel holds four rows;
//! group `g` holds, for each of the four rows, one 32-bit word of weights: one f32 (input `g`),
//! two int16 (inputs `2g`, `2g + 1`) or four int8 (inputs `4g .. 4g + 4`, stored in the order
//! 0, 2, 1, 3, so that `SXTB16` unpacks the pairs (0, 1) and (2, 3)). Inputs past the end of `x`
//! read as 0 (their weights are zero padding).
#![no_std]
#![deny(unsafe_code)]

#[cfg(all(feature = "cortex-m4f", target_arch = "arm"))]
#[allow(unsafe_code)]
mod arm;
pub mod portable;

/// One group of an f32 panel: input `g`'s weight in each of the four rows.
pub type GroupF32 = [f32; 4];
/// One group of an int16 panel: inputs `2g` and `2g + 1` of each of the four rows.
pub type GroupI16 = [[i16; 2]; 4];
/// One group of an int8 panel: inputs `4g + 0, 2, 1, 3` of each of the four rows.
pub type GroupI8 = [[i8; 4]; 4];

/// f32: `acc[r] = acc[r] + w[i][r] * x[i]` for every input `i`, in increasing `i`, each product
/// and each sum rounded to f32 (no fused multiply-add). `panel` has one group per input.
#[inline]
pub fn dot_f32(panel: &[GroupF32], x: &[f32], acc: &mut [f32; 4]) {
    #[cfg(all(feature = "cortex-m4f", target_arch = "arm"))]
    let (panel, x) = arm::dot_f32_blocks(panel, x, acc);
    portable::dot_f32(panel, x, acc);
}

/// int16 weights and inputs, i64 sums, two rows of the panel (`half` 0: rows 0 and 1, 1: rows 2
/// and 3): `acc[k] += sum_g w[g][2 half + k][j] * x[2g + j]`. Exact (no overflow for the
/// decoder's bounds: `|acc| < 2^41`).
#[inline]
pub fn dot_i16(panel: &[GroupI16], x: &[i16], half: usize, acc: &mut [i64; 2]) {
    #[cfg(all(feature = "cortex-m4f", target_arch = "arm"))]
    let (panel, x) = arm::dot_i16_blocks(panel, x, half, acc);
    portable::dot_i16(panel, x, half, acc);
}

/// int16 weights and inputs, i64 sums, every row of a layer's panels: with `groups` groups to
/// a panel, `sums[r] = bias[r] + sum_g sum_j w[r / 4][g][r % 4][j] * x[2g + j]` for every `r <
/// sums.len()` (`bias[r]` read as 0 past its end), a pair of rows at a time through
/// [`dot_i16`] (on the Cortex-M4F its asm for the whole blocks, the portable code for the rest).
/// Exact. [`dense_i16`] takes it for the layers its own asm loop cannot (unaligned operands, an
/// input that ends in half a group).
#[inline]
pub fn dot_i16_panels(
    panels: &[GroupI16],
    groups: usize,
    x: &[i16],
    bias: &[i64],
    sums: &mut [i64],
) {
    start_from(sums, bias);
    each_pair(panels, groups, sums, |panel, half, acc| {
        dot_i16(panel, x, half, acc)
    });
}

/// A dense int16 layer's channels: for every output channel `o < bias.len()` its sum `bias[o] +
/// sum_g sum_j w[o / 4][g][o % 4][j] * x[2g + j]` ([`dot_i16_panels`]) requantized
/// ([`requantize_s64_in_place`] with `multiplier[o]`, `shift[o]`); `out` takes the values in
/// channel order, a chunk of channels at a time (128 on the Cortex-M4F, 32 in the portable
/// code).
#[inline(always)]
pub fn dense_i16(
    panels: &[GroupI16],
    groups: usize,
    x: &[i16],
    channels: (&[i64], [&[i32]; 2]),
    mut out: impl FnMut(&[i32]),
) {
    #[cfg(all(feature = "cortex-m4f", target_arch = "arm"))]
    if arm::dense_i16(panels, groups, x, channels, &mut out) {
        return;
    }
    portable::dense_i16_with(dot_i16_panels, panels, groups, x, channels, &mut out);
}

/// [`dense_i16`]'s values as an int16 layer's output codes, the activation fused: for every
/// channel `o < n = min(bias.len(), multiplier.len(), shift.len(), y.len())`, `y[o] =
/// codes.code(v[o])` with `v[o]` the value [`dense_i16`] gives; `y[n..]` is left as it was.
#[inline(always)]
pub fn dense_i16_codes(
    panels: &[GroupI16],
    groups: usize,
    x: &[i16],
    channels: (&[i64], [&[i32]; 2]),
    codes: Int16Codes,
    y: &mut [i16],
) {
    #[cfg(all(feature = "cortex-m4f", target_arch = "arm"))]
    if arm::dense_i16_codes(panels, groups, x, channels, codes, y) {
        return;
    }
    portable::dense_i16_codes(panels, groups, x, channels, codes, y);
}

/// An int16 layer's output codes from its requantized values: ReLU's or the identity's range.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Int16Codes {
    /// Whether negative values become 0 (ReLU).
    pub relu: bool,
}

impl Int16Codes {
    /// `clamp(v, 0, 32767)` for ReLU, else `clamp(v, -32767, 32767)` (the symmetric int16
    /// range).
    #[inline(always)]
    pub fn code(self, v: i32) -> i16 {
        let low = if self.relu { 0 } else { -32767 };
        v.clamp(low, 32767) as i16
    }
}

/// `sums[r] = bias[r]`, 0 past the end of `bias`.
#[inline(always)]
fn start_from(sums: &mut [i64], bias: &[i64]) {
    for (r, s) in sums.iter_mut().enumerate() {
        *s = bias.get(r).copied().unwrap_or(0);
    }
}

/// Runs `pair(panel, half, acc)` for every pair of rows of `sums` (the last may hold one row),
/// with the pair's panel (`groups` groups of `panels`, those it holds) and sums.
#[inline(always)]
fn each_pair<G>(
    panels: &[G],
    groups: usize,
    sums: &mut [i64],
    mut pair: impl FnMut(&[G], usize, &mut [i64; 2]),
) {
    for (p, rows) in sums.chunks_mut(4).enumerate() {
        let end = ((p + 1) * groups).min(panels.len());
        let panel = panels.get((p * groups).min(end)..end).unwrap_or_default();
        for (half, rows) in rows.chunks_mut(2).enumerate() {
            let mut acc = [0; 2];
            for (a, &s) in acc.iter_mut().zip(rows.iter()) {
                *a = s;
            }
            pair(panel, half, &mut acc);
            for (s, a) in rows.iter_mut().zip(acc) {
                *s = a;
            }
        }
    }
}

/// Requantizes i64 sums in place, CMSIS-NN's `arm_nn_requantize_s64` for every channel inside
/// the policy decoder's bounds: `words` holds the sums as little-endian `(low, high)` word
/// pairs (an `[i64]` cast to `[i32]`); for every `i < n = min(words.len() / 2,
/// multiplier.len(), shift.len())`, in increasing `i`, sum `i` becomes `words[i] = clamp((sum *
/// m15 + 2^(k - 1)) >> k)` with `m15 = min((multiplier[i] + 2^15) >> 16, 2^15 - 1)` (the Q31
/// multiplier rounded to Q15), `k = 15 - shift[i]`, saturated to i32: exactly, for
/// `multiplier >= 0`, `shift` in `[-31, 14]` and `|sum| < 2^47`. Outside those bounds the value
/// is what the Cortex-M4F loop computes, and the portable code the same bits: for `shift` in
/// `[-17, -1]` the exact value (`(sum * (m15 << (shift + 17)) + 2^31) >> 32` in 96 bits); below,
/// `((sum * m15) >> 32) + 2^(s - 1)) >> s` with `s = -17 - shift`, the product wrapping in 64
/// bits and the rest in 32; from 0 up, the 64-bit form with `k - 1 = clamp(14 - shift, 0, 63)`,
/// wrapping, with ARM's register shifts (an amount of 32 or more gives 0, or the sign).
#[inline]
pub fn requantize_s64_in_place(words: &mut [i32], multiplier: &[i32], shift: &[i32]) {
    #[cfg(all(feature = "cortex-m4f", target_arch = "arm"))]
    arm::requantize_s64_in_place(words, multiplier, shift);
    #[cfg(not(all(feature = "cortex-m4f", target_arch = "arm")))]
    portable::requantize_s64_in_place(words, multiplier, shift);
}

/// int8 weights, int16 inputs, i32 sums, all four rows: `acc[r] = acc[r] + sum_g sum_j w[g][r][j]
/// * x[4g + order[j]]` (two's complement, wrapping; `order = [0, 2, 1, 3]`).
#[inline]
pub fn dot_i8_i32(panel: &[GroupI8], x: &[i16], acc: &mut [i32; 4]) {
    #[cfg(all(feature = "cortex-m4f", target_arch = "arm"))]
    let (panel, x) = arm::dot_i8_i32_blocks(panel, x, acc);
    portable::dot_i8_i32(panel, x, acc);
}

/// int8 weights, int16 inputs, i32 sums, every row of a layer's panels: with `groups` groups
/// to a panel, `sums[r] = bias[r] + sum_g sum_j w[r / 4][g][r % 4][j] * x[4g + order[j]]`
/// (wrapping) for every `r < sums.len()` (`bias[r]` read as 0 past its end), a panel at a time
/// through [`dot_i8_i32`] (on the Cortex-M4F its asm for the whole blocks, the portable code for
/// the rest). [`dense_i8`] takes it for the layers its own asm loop cannot (unaligned operands,
/// an input that ends in a partial group).
#[inline]
pub fn dot_i8_panels(panels: &[GroupI8], groups: usize, x: &[i16], bias: &[i32], sums: &mut [i32]) {
    each_panel(panels, groups, bias, sums, |panel, acc| {
        dot_i8_i32(panel, x, acc)
    });
}

/// A dense int8 layer's channels: for every output channel `o < n = min(bias.len(),
/// multiplier.len(), shift.len())` its sum `bias[o] + sum_g sum_j w[o / 4][g][o % 4][j] *
/// x[4g + order[j]]` ([`dot_i8_panels`]) requantized ([`requantize_i8_in_place`] with
/// `multiplier[o]`, `shift[o]`); `out` takes the values in channel order, a chunk of channels
/// at a time (128 on the Cortex-M4F, 32 in the portable code).
#[inline(always)]
pub fn dense_i8(
    panels: &[GroupI8],
    groups: usize,
    x: &[i16],
    channels: (&[i32], [&[i32]; 2]),
    mut out: impl FnMut(&[i32]),
) {
    #[cfg(all(feature = "cortex-m4f", target_arch = "arm"))]
    if arm::dense_i8(panels, groups, x, channels, &mut out) {
        return;
    }
    portable::dense_i8_with(dot_i8_panels, panels, groups, x, channels, &mut out);
}

/// [`dense_i8`] to int8 codes: `y[o] = codes.code(v[o])` for every output channel `o <
/// min(n, y.len())`, `v[o]` the requantized value ([`requantize_i8_codes`]).
#[inline(always)]
pub fn dense_i8_codes(
    panels: &[GroupI8],
    groups: usize,
    x: &[i16],
    channels: (&[i32], [&[i32]; 2]),
    codes: Int8Codes,
    y: &mut [i16],
) {
    #[cfg(all(feature = "cortex-m4f", target_arch = "arm"))]
    if arm::dense_i8_codes(panels, groups, x, channels, codes, y) {
        return;
    }
    portable::dense_i8_codes_with(dot_i8_panels, panels, groups, x, channels, codes, y);
}

/// The int8 requantization, CMSIS-NN's `arm_nn_requantize` inside the policy decoder's bounds:
/// for every `i < n = min(values.len(), multiplier.len(), shift.len())` the sum `v = values[i]`
/// becomes `v * multiplier[i] * 2^(shift[i] - 31)` rounded twice, as
/// `rlfc_core::policy::int8::requantize` does it for `multiplier >= 0` and `shift` in `[-31,
/// 30]`:
///
/// - `shift < 0`, `e = -shift`: `h = (v * m + 2^30) >> 31`, then `h / 2^e` rounded half away
///   from zero, computed in one 64-bit sum as `(v * m + 2^30 + 2^31 c) >> (31 + e)` with `c =
///   2^(e - 1) - [v < 0]` (for `m >= 0` the sign of `v` decides the rounding as the sign of `h`
///   does);
/// - `shift >= 0`: `x = v * 2^shift` saturated, then `(x * m + 2^30) >> 31`.
///
/// Outside those bounds the value is what the Cortex-M4F loop computes, and the portable code
/// the same bits: the 64-bit sums wrap, and the shifts are ARM's register shifts (the amount's
/// low byte; 32 or more gives 0, or the sign).
#[inline]
pub fn requantize_i8_in_place(values: &mut [i32], multiplier: &[i32], shift: &[i32]) {
    #[cfg(all(feature = "cortex-m4f", target_arch = "arm"))]
    arm::requantize_i8_in_place(values, multiplier, shift);
    #[cfg(not(all(feature = "cortex-m4f", target_arch = "arm")))]
    portable::requantize_i8_in_place(values, multiplier, shift);
}

/// [`requantize_i8_in_place`]'s values of `sums` as int8 codes: `y[i] = codes.code(v)` for every
/// `i < min(sums.len(), multiplier.len(), shift.len(), y.len())`.
#[inline]
pub fn requantize_i8_codes(
    sums: &[i32],
    multiplier: &[i32],
    shift: &[i32],
    codes: Int8Codes,
    y: &mut [i16],
) {
    #[cfg(all(feature = "cortex-m4f", target_arch = "arm"))]
    arm::requantize_i8_codes(sums, multiplier, shift, codes, y);
    #[cfg(not(all(feature = "cortex-m4f", target_arch = "arm")))]
    portable::requantize_i8_codes(sums, multiplier, shift, codes, y);
}

/// An int8 layer's output codes from its requantized values: the output zero point added,
/// ReLU's lower bound, the int8 range.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Int8Codes {
    /// The output zero point, added with saturation.
    pub zero: i32,
    /// Whether negative values become 0 first (ReLU).
    pub relu: bool,
}

impl Int8Codes {
    /// `clamp((relu ? max(v, 0) : v) + zero, -128, 127)`, the sum saturated to i32. For `zero`
    /// in `[-128, 127]` ReLU's code is `max(clamp(v + zero, -128, 127), zero)`, as CMSIS-NN
    /// clamps a fused ReLU.
    #[inline(always)]
    pub fn code(self, v: i32) -> i16 {
        let v = if self.relu { v.max(0) } else { v };
        v.saturating_add(self.zero).clamp(-128, 127) as i16
    }
}

/// Runs `panel(panel, acc)` for every panel of `sums` (the last may hold fewer than four rows),
/// with the panel's groups (`groups` of `panels`, those it holds) and its rows' sums started at
/// their biases (`bias[r]`, 0 past its end).
#[inline(always)]
fn each_panel<G>(
    panels: &[G],
    groups: usize,
    bias: &[i32],
    sums: &mut [i32],
    mut panel: impl FnMut(&[G], &mut [i32; 4]),
) {
    for (p, rows) in sums.chunks_mut(4).enumerate() {
        let end = ((p + 1) * groups).min(panels.len());
        let weights = panels.get((p * groups).min(end)..end).unwrap_or_default();
        let acc = &mut [0; 4];
        for (r, a) in acc.iter_mut().enumerate() {
            *a = bias.get(4 * p + r).copied().unwrap_or(0);
        }
        panel(weights, acc);
        for (s, &a) in rows.iter_mut().zip(acc.iter()) {
            *s = a;
        }
    }
}

/// int8 weights, int16 inputs, i64 sums, two rows of the panel (`half` as in [`dot_i16`]).
/// Exact.
#[inline]
pub fn dot_i8_i64(panel: &[GroupI8], x: &[i16], half: usize, acc: &mut [i64; 2]) {
    #[cfg(all(feature = "cortex-m4f", target_arch = "arm"))]
    let (panel, x) = arm::dot_i8_i64_blocks(panel, x, half, acc);
    portable::dot_i8_i64(panel, x, half, acc);
}

/// The input order of an int8 group's four weights: stored byte `j` multiplies input
/// `4g + INT8_ORDER[j]`.
pub const INT8_ORDER: [usize; 4] = [0, 2, 1, 3];
