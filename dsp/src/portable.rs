//! The kernels in portable Rust: the meaning of every function of the crate, and the code the
//! host runs. On the Cortex-M4F they compute what the asm leaves over (the inputs past the last
//! whole block).

use super::{GroupF32, GroupI8, GroupI16, INT8_ORDER, Int8Codes, Int16Codes};

/// Input `i` of `x`, or 0 past its end.
#[inline(always)]
fn input(x: &[i16], i: usize) -> i32 {
    x.get(i).map_or(0, |&v| i32::from(v))
}

/// See [`crate::dot_f32`].
#[inline]
pub fn dot_f32(panel: &[GroupF32], x: &[f32], acc: &mut [f32; 4]) {
    let [mut a0, mut a1, mut a2, mut a3] = *acc;
    for (w, &x) in panel.iter().zip(x) {
        a0 += w[0] * x;
        a1 += w[1] * x;
        a2 += w[2] * x;
        a3 += w[3] * x;
    }
    *acc = [a0, a1, a2, a3];
}

/// The inputs `first .. first + N` of `x`, 0 past its end.
#[inline(always)]
fn inputs<const N: usize>(x: &[i16], first: usize) -> [i32; N] {
    core::array::from_fn(|j| input(x, first + j))
}

/// See [`crate::dot_i16`].
#[inline]
pub fn dot_i16(panel: &[GroupI16], x: &[i16], half: usize, acc: &mut [i64; 2]) {
    let rows = 2 * (half & 1);
    for (g, group) in panel.iter().enumerate() {
        let [x0, x1] = inputs(x, 2 * g);
        for (a, &[w0, w1]) in acc.iter_mut().zip(group.iter().skip(rows)) {
            // Each product fits i32 (at most 2^30), their sum i64.
            *a += i64::from(i32::from(w0) * x0) + i64::from(i32::from(w1) * x1);
        }
    }
}

/// The four products of an int8 group's row with its inputs (`x` in the stored order), summed
/// (at most 4 * 2^22 in magnitude: i32).
#[inline(always)]
fn group_sum(w: [i8; 4], x: [i32; 4]) -> i32 {
    w.iter().zip(x).map(|(&w, x)| i32::from(w) * x).sum()
}

/// Group `g`'s four inputs in the order of its stored weights.
#[inline(always)]
fn group_inputs(x: &[i16], g: usize) -> [i32; 4] {
    let x: [i32; 4] = inputs(x, 4 * g);
    INT8_ORDER.map(|j| x[j])
}

/// See [`crate::dot_i8_i32`].
#[inline(always)]
pub fn dot_i8_i32(panel: &[GroupI8], x: &[i16], acc: &mut [i32; 4]) {
    for (g, group) in panel.iter().enumerate() {
        let x = group_inputs(x, g);
        for (a, &w) in acc.iter_mut().zip(group) {
            *a = a.wrapping_add(group_sum(w, x));
        }
    }
}

/// See [`crate::dot_i8_i64`].
#[inline(always)]
pub fn dot_i8_i64(panel: &[GroupI8], x: &[i16], half: usize, acc: &mut [i64; 2]) {
    let rows = 2 * (half & 1);
    for (g, group) in panel.iter().enumerate() {
        let x = group_inputs(x, g);
        for (a, &w) in acc.iter_mut().zip(group.iter().skip(rows)) {
            *a += i64::from(group_sum(w, x));
        }
    }
}

/// See [`crate::dot_i16_panels`].
#[inline]
pub fn dot_i16_panels(
    panels: &[GroupI16],
    groups: usize,
    x: &[i16],
    bias: &[i64],
    sums: &mut [i64],
) {
    crate::start_from(sums, bias);
    crate::each_pair(panels, groups, sums, |panel, half, acc| {
        dot_i16(panel, x, half, acc)
    });
}

/// See [`crate::dense_i16`].
#[inline]
pub fn dense_i16(
    panels: &[GroupI16],
    groups: usize,
    x: &[i16],
    channels: (&[i64], [&[i32]; 2]),
    out: impl FnMut(&[i32]),
) {
    dense_i16_with(dot_i16_panels, panels, groups, x, channels, out);
}

/// See [`crate::dense_i16_codes`].
#[inline]
pub fn dense_i16_codes(
    panels: &[GroupI16],
    groups: usize,
    x: &[i16],
    (bias, [multiplier, shift]): (&[i64], [&[i32]; 2]),
    codes: Int16Codes,
    y: &mut [i16],
) {
    let n = bias
        .len()
        .min(multiplier.len())
        .min(shift.len())
        .min(y.len());
    let channels = (
        bias.get(..n).unwrap_or_default(),
        [
            multiplier.get(..n).unwrap_or_default(),
            shift.get(..n).unwrap_or_default(),
        ],
    );
    let mut y = y.iter_mut();
    dense_i16(panels, groups, x, channels, |values| {
        // Values first: a chunk's end must not take a `y` from the next chunk.
        for (&v, y) in values.iter().zip(&mut y) {
            *y = codes.code(v);
        }
    });
}

/// [`crate::dense_i16`] with `sums_of` for each chunk's sums ([`dot_i16_panels`]'s meaning), 32
/// channels at a time.
#[inline]
pub(crate) fn dense_i16_with(
    sums_of: impl Fn(&[GroupI16], usize, &[i16], &[i64], &mut [i64]),
    panels: &[GroupI16],
    groups: usize,
    x: &[i16],
    (bias, [multiplier, shift]): (&[i64], [&[i32]; 2]),
    mut out: impl FnMut(&[i32]),
) {
    const CHUNK: usize = 32;
    let chunks = bias
        .chunks(CHUNK)
        .zip(multiplier.chunks(CHUNK).zip(shift.chunks(CHUNK)));
    for (k, (bias, (multiplier, shift))) in chunks.enumerate() {
        let mut sums = [0i64; CHUNK];
        let rows = bias.len().next_multiple_of(4);
        let panels = panels.get(k * (CHUNK / 4) * groups..).unwrap_or_default();
        let Some(sums) = sums.get_mut(..rows) else {
            return;
        };
        sums_of(panels, groups, x, bias, sums);
        // The sums as the little-endian word pairs the requantization takes.
        let mut words = [0i32; 2 * CHUNK];
        for (w, &s) in words.chunks_exact_mut(2).zip(sums.iter()) {
            w.copy_from_slice(&[s as i32, (s >> 32) as i32]);
        }
        requantize_s64_in_place(&mut words, multiplier, shift);
        out(words.get(..bias.len()).unwrap_or_default());
    }
}

/// See [`crate::dot_i8_panels`].
#[inline]
pub fn dot_i8_panels(panels: &[GroupI8], groups: usize, x: &[i16], bias: &[i32], sums: &mut [i32]) {
    crate::each_panel(panels, groups, bias, sums, |panel, acc| {
        dot_i8_i32(panel, x, acc)
    });
}

/// See [`crate::dense_i8`].
#[inline]
pub fn dense_i8(
    panels: &[GroupI8],
    groups: usize,
    x: &[i16],
    channels: (&[i32], [&[i32]; 2]),
    out: impl FnMut(&[i32]),
) {
    dense_i8_with(dot_i8_panels, panels, groups, x, channels, out);
}

/// See [`crate::dense_i8_codes`].
#[inline]
pub fn dense_i8_codes(
    panels: &[GroupI8],
    groups: usize,
    x: &[i16],
    channels: (&[i32], [&[i32]; 2]),
    codes: Int8Codes,
    y: &mut [i16],
) {
    dense_i8_codes_with(dot_i8_panels, panels, groups, x, channels, codes, y);
}

/// Channels of the portable int8 layer per chunk.
const CHUNK_I8: usize = 32;

/// The `n` channels of an int8 layer, `n = min(bias.len(), multiplier.len(), shift.len(),
/// most)`, a chunk of [`CHUNK_I8`] at a time: `chunk(first, sums, multiplier, shift)` with the
/// chunk's first channel, its sums by `sums_of` ([`dot_i8_panels`]'s meaning; whole panels, the
/// last one's missing rows with zero biases) and its multipliers and shifts.
#[inline(always)]
fn each_chunk_i8(
    sums_of: impl Fn(&[GroupI8], usize, &[i16], &[i32], &mut [i32]),
    (panels, groups, x): (&[GroupI8], usize, &[i16]),
    (bias, [multiplier, shift]): (&[i32], [&[i32]; 2]),
    most: usize,
    mut chunk: impl FnMut(usize, &mut [i32], &[i32], &[i32]),
) {
    let n = bias.len().min(multiplier.len()).min(shift.len()).min(most);
    for first in (0..n).step_by(CHUNK_I8) {
        let end = (first + CHUNK_I8).min(n);
        let mut sums = [0i32; CHUNK_I8];
        let rows = (end - first).next_multiple_of(4);
        let panels = panels.get(first / 4 * groups..).unwrap_or_default();
        let (Some(sums), Some(bias)) = (sums.get_mut(..rows), bias.get(first..end)) else {
            return;
        };
        sums_of(panels, groups, x, bias, sums);
        let (m, s) = (&multiplier[first..end], &shift[first..end]);
        chunk(first, sums, m, s);
    }
}

/// [`crate::dense_i8`] with `sums_of` for each chunk's sums ([`dot_i8_panels`]'s meaning), 32
/// channels at a time.
#[inline]
pub(crate) fn dense_i8_with(
    sums_of: impl Fn(&[GroupI8], usize, &[i16], &[i32], &mut [i32]),
    panels: &[GroupI8],
    groups: usize,
    x: &[i16],
    channels: (&[i32], [&[i32]; 2]),
    mut out: impl FnMut(&[i32]),
) {
    let layer = (panels, groups, x);
    each_chunk_i8(sums_of, layer, channels, usize::MAX, |_, sums, m, s| {
        let sums = sums.get_mut(..m.len()).unwrap_or_default();
        requantize_i8_in_place(sums, m, s);
        out(sums);
    });
}

/// [`crate::dense_i8_codes`] with `sums_of` for each chunk's sums, 32 channels at a time.
#[inline]
pub(crate) fn dense_i8_codes_with(
    sums_of: impl Fn(&[GroupI8], usize, &[i16], &[i32], &mut [i32]),
    panels: &[GroupI8],
    groups: usize,
    x: &[i16],
    channels: (&[i32], [&[i32]; 2]),
    codes: Int8Codes,
    y: &mut [i16],
) {
    let layer = (panels, groups, x);
    each_chunk_i8(sums_of, layer, channels, y.len(), |first, sums, m, s| {
        let y = y.get_mut(first..).unwrap_or_default();
        requantize_i8_codes(sums, m, s, codes, y);
    });
}

/// One channel of [`crate::requantize_i8_in_place`], as the arm.rs loop computes it.
#[inline(always)]
fn requantize_i8(v: i32, m: i32, shift: i32) -> i32 {
    let product = i64::from(v) * i64::from(m);
    if shift < 0 {
        // k = e - 1; c = 2^k - [v < 0]; the 64-bit sum v m + 2^30 + 2^31 c, its high word >> k.
        let k = !shift as u32;
        let c = lsl(1, k).wrapping_add((v >> 31) as u32);
        let start = (i64::from((c as i32) >> 1) << 32) | i64::from((c << 31) | 0x4000_0000);
        asr((start.wrapping_add(product) >> 32) as i32, k)
    } else {
        // x = v << shift, saturated; (x m + 2^30) >> 31 in 32 bits.
        let s = shift as u32;
        let mut x = lsl(v as u32, s) as i32;
        if asr(x, s) != v {
            x = (v >> 31) ^ 0x7FFF_FFFF;
        }
        ((i64::from(x) * i64::from(m) + (1 << 30)) >> 31) as i32
    }
}

/// See [`crate::requantize_i8_in_place`].
#[inline]
pub fn requantize_i8_in_place(values: &mut [i32], multiplier: &[i32], shift: &[i32]) {
    for (v, (&m, &s)) in values.iter_mut().zip(multiplier.iter().zip(shift)) {
        *v = requantize_i8(*v, m, s);
    }
}

/// See [`crate::requantize_i8_codes`].
#[inline]
pub fn requantize_i8_codes(
    sums: &[i32],
    multiplier: &[i32],
    shift: &[i32],
    codes: Int8Codes,
    y: &mut [i16],
) {
    let channels = sums.iter().zip(multiplier.iter().zip(shift));
    for (y, (&v, (&m, &s))) in y.iter_mut().zip(channels) {
        *y = codes.code(requantize_i8(v, m, s));
    }
}

/// `x << n` as an ARM register shift does it: the amount's low byte, 0 from 32 on.
#[inline(always)]
fn lsl(x: u32, n: u32) -> u32 {
    x.checked_shl(n & 255).unwrap_or(0)
}

/// `x >> n` (logical) as an ARM register shift does it.
#[inline(always)]
fn lsr(x: u32, n: u32) -> u32 {
    x.checked_shr(n & 255).unwrap_or(0)
}

/// `x >> n` (arithmetic) as an ARM register shift does it: the sign from 32 on.
#[inline(always)]
fn asr(x: i32, n: u32) -> i32 {
    x.checked_shr(n & 255).unwrap_or(x >> 31)
}

/// See [`crate::requantize_s64_in_place`]: the arm.rs loop's three paths, instruction by
/// instruction.
#[inline]
pub fn requantize_s64_in_place(words: &mut [i32], multiplier: &[i32], shift: &[i32]) {
    let n = (words.len() / 2).min(multiplier.len()).min(shift.len());
    for (i, (&m, &sh)) in multiplier.iter().zip(shift).take(n).enumerate() {
        let (Some(&lo), Some(&hi)) = (words.get(2 * i), words.get(2 * i + 1)) else {
            return;
        };
        let m15 = ((m as u32).wrapping_add(0x8000) >> 16).min(0x7FFF);
        let sum = (i64::from(hi) << 32) | i64::from(lo as u32);
        let a = sh.wrapping_add(17);
        let value = if (a as u32) <= 16 {
            let q = i128::from(m15 << a);
            saturate((i128::from(sum) * q + (1 << 31)) >> 32)
        } else if a < 0 {
            let s = a.wrapping_neg() as u32;
            let high = (sum.wrapping_mul(i64::from(m15)) >> 32) as i32;
            asr(high.wrapping_add(lsl(1, s.wrapping_sub(1)) as i32), s)
        } else {
            shift_64(lo, hi, m15, 14i32.wrapping_sub(sh).clamp(0, 63) as u32)
        };
        if let Some(w) = words.get_mut(i) {
            *w = value;
        }
    }
}

/// `v` saturated to i32.
#[inline(always)]
fn saturate(v: i128) -> i32 {
    v.clamp(i128::from(i32::MIN), i128::from(i32::MAX)) as i32
}

/// `(sum * m15 + 2^k1) >> (k1 + 1)`, the product and the sum wrapping in 64 bits, the shift
/// from ARM register shifts, saturated to i32 on the high word.
#[inline(always)]
fn shift_64(lo: i32, hi: i32, m15: u32, k1: u32) -> i32 {
    let p = u64::from(lo as u32) * u64::from(m15);
    let ph = ((p >> 32) as u32).wrapping_add((hi as u32).wrapping_mul(m15));
    let (pl, carry) = (p as u32).overflowing_add(lsl(1, k1));
    let ph = ph
        .wrapping_add(lsl(1, k1.wrapping_sub(32)))
        .wrapping_add(u32::from(carry));
    let k = k1 + 1;
    let mut r = lsl(ph, 32u32.wrapping_sub(k)) | lsr(pl, k);
    if k > 32 {
        r = asr(ph as i32, k - 32) as u32;
    }
    let high = asr(ph as i32, k);
    if high == (r as i32) >> 31 {
        r as i32
    } else {
        (high >> 31) ^ 0x7FFF_FFFF
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn int8_groups_pair_the_stored_bytes_with_inputs_0_2_1_3() {
        // Row 0 stores [a, b, c, d] for inputs 0, 2, 1, 3.
        let mut panel = [[[0i8; 4]; 4]];
        panel[0][0] = [1, 10, 100, -1];
        panel[0][3] = [2, 0, 0, 0];
        let x = [1i16, 2, 3, 4];
        let mut acc = [0i32; 4];
        dot_i8_i32(&panel, &x, &mut acc);
        assert_eq!(acc, [1 + 10 * 3 + 100 * 2 - 4, 0, 0, 2]);
        let mut wide = [5i64, 6];
        dot_i8_i64(&panel, &x, 1, &mut wide);
        assert_eq!(wide, [5, 6 + 2]);
        dot_i8_i64(&panel, &x, 0, &mut wide);
        assert_eq!(wide, [5 + 227, 8]);
    }

    #[test]
    fn int16_halves_take_rows_0_1_and_2_3_and_a_short_input_reads_zero() {
        let mut panel = [[[0i16; 2]; 4]; 2];
        for (r, row) in panel[0].iter_mut().enumerate() {
            *row = [r as i16 + 1, 10];
        }
        panel[1][2] = [7, 1000];
        let x = [3i16, -2, 5];
        let mut low = [0i64; 2];
        dot_i16(&panel, &x, 0, &mut low);
        assert_eq!(low, [3 - 20, 6 - 20]);
        let mut high = [1i64; 2];
        dot_i16(&panel, &x, 1, &mut high);
        // Row 2: 3*3 - 20, then 7*5 + 1000*0 (input 3 is past the end).
        assert_eq!(high, [1 + 9 - 20 + 35, 1 + 12 - 20]);
    }

    #[test]
    fn int16_codes_are_the_dense_values_clamped_across_chunks() {
        // 70 channels of one group (more than the portable chunk of 32), ReLU and identity.
        let panels = [[[1000i16, -3]; 4]; 18];
        let x = [300i16, 7];
        let bias: [i64; 70] = core::array::from_fn(|o| (o as i64 - 35) << 20);
        let (multiplier, shift) = ([1 << 30; 70], [-2; 70]);
        let channels = (&bias[..], [&multiplier[..], &shift[..]]);
        let mut values = [0i32; 70];
        let mut at = 0;
        dense_i16(&panels, 1, &x, channels, |chunk| {
            values[at..at + chunk.len()].copy_from_slice(chunk);
            at += chunk.len();
        });
        assert_eq!(at, 70);
        for relu in [false, true] {
            let codes = Int16Codes { relu };
            let mut y = [1i16; 71];
            dense_i16_codes(&panels, 1, &x, channels, codes, &mut y);
            let low = if relu { 0 } else { -32767 };
            for (o, (&y, &v)) in y.iter().zip(&values).enumerate() {
                assert_eq!(i32::from(y), v.clamp(low, 32767), "channel {o}");
            }
            assert_eq!(y[70], 1, "past the channels");
        }
        assert!(values.iter().any(|&v| v > 32767) && values.iter().any(|&v| v < -32767));
    }

    #[test]
    fn f32_sums_each_row_in_input_order() {
        let panel = [[1.0f32, 2.0, 0.0, 1e8], [1e-8, 0.0, 0.0, 1.0]];
        let mut acc = [0.0f32; 4];
        dot_f32(&panel, &[1.0, 1.0], &mut acc);
        // Row 3: 1e8 + 1 rounds back to 1e8 in f32 (the order is part of the meaning).
        assert_eq!(acc, [1.0 + 1e-8, 2.0, 0.0, 1e8]);
    }
}
