//! The DSP kernels' check on the device: `rlfc_dsp`'s functions (the Cortex-M4F asm for whole
//! blocks, the portable code for the rest) against `rlfc_dsp::portable` alone, on random panels,
//! inputs and accumulators of every length from 0 to 67 inputs, both halves and both alignments
//! of the input; the int16 layer loop over 0 to 3 whole panels; the int16 dense layer on 0 to 12
//! channels and on 101 to 160 (wider than the asm's chunk of 128), to values and to codes (ReLU
//! or identity); the i64 requantization on
//! operands in and out of the decoder's bounds; the int8 requantization (values and codes) on
//! operands in and out of the decoder's bounds, the int8 dense layer (values and codes) on 0 to
//! 12 channels and on 101 to 160. Prints `dsp ok CASES` and exits successfully, or
//! prints how many cases of each kernel differ and exits with a failure
//! (`rlfc_firmware_sim::run_dsp_check` runs it).
#![no_std]
#![no_main]

use cortex_m_semihosting::{debug, hprintln};
use rlfc_dsp::{GroupF32, GroupI8, GroupI16, Int8Codes, Int16Codes, portable};
// The board crate: its panic handler.
use rlfc_qemu as _;

/// Cases per kernel.
const CASES: u32 = 400;
/// Most inputs of a case.
const MAX_INPUTS: usize = 67;
/// Most rows of the wide dense case (more than the asm's 128-channel chunk).
const WIDE: usize = 160;

#[repr(C, align(8))]
struct Aligned<T>(T);

/// xorshift32.
struct Rng(u32);

impl Rng {
    fn next(&mut self) -> u32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 17;
        self.0 ^= self.0 << 5;
        self.0
    }
    fn below(&mut self, n: u32) -> usize {
        (self.next() % n) as usize
    }
    /// An i32 of 0 to 32 significant bits, either sign.
    fn int(&mut self) -> i32 {
        (self.next() as i32) >> self.below(32)
    }
    /// An int8 layer's multiplier and shift: mostly inside the decoder's bounds (`m >= 0`,
    /// shift in `[-31, 30]`, most of them negative, where both roundings act), else anything.
    fn int8_channel(&mut self) -> (i32, i32) {
        match self.below(8) {
            0 => (self.int(), self.next() as i32),
            1 => (self.int(), self.below(80) as i32 - 40),
            2 => ((self.next() >> 1) as i32, self.below(62) as i32 - 31),
            _ => (
                (self.next() >> 1) as i32 >> self.below(4),
                self.below(32) as i32 - 31,
            ),
        }
    }
    /// What an int8 layer's codes do: a zero point mostly in `[-128, 127]`, ReLU or not.
    fn codes(&mut self) -> Int8Codes {
        let zero = match self.below(8) {
            0 => self.int(),
            _ => self.below(256) as i32 - 128,
        };
        Int8Codes {
            zero,
            relu: self.below(2) == 1,
        }
    }
    /// A finite f32 of any magnitude from about 2^-20 to 2^20, either sign.
    fn float(&mut self) -> f32 {
        let bits = self.next();
        let exponent = 107 + (bits >> 23) % 40;
        f32::from_bits((bits & 0x807F_FFFF) | (exponent << 23))
    }
}

/// An `out` for the layer kernels that stores the values in channel order into `values`.
fn collect<T: Copy>(values: &mut [T]) -> impl FnMut(&[T]) + '_ {
    let mut at = 0;
    move |part| {
        for &v in part {
            if let Some(s) = values.get_mut(at) {
                *s = v;
            }
            at += 1;
        }
    }
}

#[cortex_m_rt::entry]
fn main() -> ! {
    let mut rng = Rng(0x1234_5678);
    let mut f32_panel = Aligned([[0.0f32; 4]; MAX_INPUTS]);
    let mut f32_x = Aligned([0.0f32; MAX_INPUTS + 1]);
    // Three panels of the longest input, or the wide case's 40 panels of one group.
    let mut i16_panel = Aligned([[[0i16; 2]; 4]; 3 * MAX_INPUTS.div_ceil(2)]);
    // Three panels of the longest input, or the wide case's 40 panels of one group.
    let mut i8_panel = Aligned([[[0i8; 4]; 4]; 3 * MAX_INPUTS.div_ceil(4)]);
    // One more input than the longest case, so that the input may also start at an odd index
    // (2-byte aligned: the asm must leave it to the portable code).
    let mut x = Aligned([0i16; MAX_INPUTS + 2]);
    // Cases that differ: f32, i16, i8 with i64 sums, i8 with i32 sums, the i64 requantization,
    // the int16 layer loop, the int16 dense layer, the int8 requantization to values and to
    // codes, the int8 dense layer to values and to codes, the int16 dense layer to codes.
    let mut differ = [0u32; 12];
    for _ in 0..CASES {
        let inputs = rng.below(MAX_INPUTS as u32 + 1);
        let offset = rng.below(2);
        for g in f32_panel.0.iter_mut().flatten() {
            *g = rng.float();
        }
        for v in f32_x.0.iter_mut() {
            *v = rng.float();
        }
        for w in i16_panel.0.iter_mut().flatten().flatten() {
            *w = rng.next() as i16;
        }
        for w in i8_panel.0.iter_mut().flatten().flatten() {
            *w = rng.next() as i8;
        }
        for v in x.0.iter_mut() {
            *v = rng.next() as i16;
        }
        let x_all = &x.0;
        let x = &x_all[offset..offset + inputs];

        let panel: &[GroupF32] = &f32_panel.0[..inputs];
        let start = [rng.float(), rng.float(), rng.float(), rng.float()];
        let (mut a, mut b) = (start, start);
        rlfc_dsp::dot_f32(panel, &f32_x.0[..inputs], &mut a);
        portable::dot_f32(panel, &f32_x.0[..inputs], &mut b);
        differ[0] += u32::from(a.map(f32::to_bits) != b.map(f32::to_bits));

        let half = rng.below(2);
        let start = [(rng.next() as i32).into(), (rng.next() as i32).into()];
        let panel: &[GroupI16] = &i16_panel.0[..inputs.div_ceil(2)];
        let (mut a, mut b): ([i64; 2], [i64; 2]) = (start, start);
        rlfc_dsp::dot_i16(panel, x, half, &mut a);
        portable::dot_i16(panel, x, half, &mut b);
        differ[1] += u32::from(a != b);

        let i8_panels = &i8_panel.0;
        let panel: &[GroupI8] = &i8_panels[..inputs.div_ceil(4)];
        let (mut a, mut b) = (start, start);
        rlfc_dsp::dot_i8_i64(panel, x, half, &mut a);
        portable::dot_i8_i64(panel, x, half, &mut b);
        differ[2] += u32::from(a != b);

        let start = [
            rng.next() as i32,
            rng.next() as i32,
            rng.next() as i32,
            rng.next() as i32,
        ];
        let (mut a, mut b) = (start, start);
        rlfc_dsp::dot_i8_i32(panel, x, &mut a);
        portable::dot_i8_i32(panel, x, &mut b);
        differ[3] += u32::from(a != b);

        // The requantization over every kind of operand: sums of 0 to 64 bits, multipliers and
        // shifts in and out of the decoder's bounds.
        let n = rng.below(17);
        let mut words = Aligned([0i32; 34]);
        let (mut multiplier, mut shift) = ([0i32; 17], [0i32; 17]);
        for k in 0..n {
            let bits = rng.below(64) as u32;
            let sum = ((u64::from(rng.next()) << 32 | u64::from(rng.next())) as i64) >> bits;
            words.0[2 * k] = sum as i32;
            words.0[2 * k + 1] = (sum >> 32) as i32;
            multiplier[k] = rng.next() as i32 >> rng.below(32);
            shift[k] = match rng.below(4) {
                0 => rng.next() as i32,
                _ => rng.below(50) as i32 - 33,
            };
        }
        let (mut a, mut b) = (Aligned(words.0), Aligned(words.0));
        rlfc_dsp::requantize_s64_in_place(&mut a.0[..2 * n], &multiplier[..n], &shift[..n]);
        portable::requantize_s64_in_place(&mut b.0[..2 * n], &multiplier[..n], &shift[..n]);
        differ[4] += u32::from(a.0 != b.0);

        // The int16 layer loop: 0 to 3 whole panels over the same input.
        let groups = inputs.div_ceil(2);
        let count = rng.below(4);
        let start: [i64; 12] =
            core::array::from_fn(|_| ((rng.next() as i32) as i64) << rng.below(9));
        let panels: &[GroupI16] = &i16_panel.0[..count * groups];
        // Biases for all rows but 0 to 3 of the last panel.
        let rows = (4 * count).saturating_sub(rng.below(4));
        let (mut a, mut b) = ([0i64; 12], [0i64; 12]);
        let sums = rows.next_multiple_of(4);
        rlfc_dsp::dot_i16_panels(panels, groups, x, &start[..rows], &mut a[..sums]);
        portable::dot_i16_panels(panels, groups, x, &start[..rows], &mut b[..sums]);
        differ[5] += u32::from(a != b);

        // The int16 dense layer: the same panels and input, 0 to 12 channels, multipliers and
        // shifts in the decoder's bounds.
        let (mut multiplier, mut shift) = ([0i32; 12], [0i32; 12]);
        for (m, s) in multiplier.iter_mut().zip(&mut shift) {
            *m = (rng.next() >> 1) as i32;
            *s = rng.below(46) as i32 - 31;
        }
        let channels = (&start[..rows], [&multiplier[..rows], &shift[..rows]]);
        let (mut a, mut b) = ([0i32; 12], [0i32; 12]);
        rlfc_dsp::dense_i16(panels, groups, x, channels, collect(&mut a));
        portable::dense_i16(panels, groups, x, channels, collect(&mut b));
        differ[6] += u32::from(a != b);
        let codes = Int16Codes {
            relu: rng.below(2) == 0,
        };
        let (mut a, mut b) = ([0i16; 12], [0i16; 12]);
        let y = rng.below(13);
        rlfc_dsp::dense_i16_codes(panels, groups, x, channels, codes, &mut a[..y]);
        portable::dense_i16_codes(panels, groups, x, channels, codes, &mut b[..y]);
        differ[11] += u32::from(a != b);

        // A dense layer wider than the asm's chunk of 128 channels (2 inputs, one group to a
        // panel), so that the chunks' seams differ between the two implementations.
        let rows = WIDE - rng.below(60);
        let panels: &[GroupI16] = &i16_panel.0[..rows.div_ceil(4)];
        let wide_x = Aligned([rng.next() as i16, rng.next() as i16]);
        let x = &wide_x.0;
        let bias: [i64; WIDE] = core::array::from_fn(|_| i64::from(rng.next() as i32));
        let (mut multiplier, mut shift) = ([0i32; WIDE], [0i32; WIDE]);
        for (m, s) in multiplier.iter_mut().zip(&mut shift) {
            *m = (rng.next() >> 1) as i32;
            *s = rng.below(46) as i32 - 31;
        }
        let channels = (&bias[..rows], [&multiplier[..rows], &shift[..rows]]);
        let (mut a, mut b) = ([0i32; WIDE], [0i32; WIDE]);
        rlfc_dsp::dense_i16(panels, 1, x, channels, collect(&mut a));
        portable::dense_i16(panels, 1, x, channels, collect(&mut b));
        differ[6] += u32::from(a != b);
        let codes = Int16Codes {
            relu: rng.below(2) == 0,
        };
        let (mut a, mut b) = ([0i16; WIDE], [0i16; WIDE]);
        rlfc_dsp::dense_i16_codes(panels, 1, x, channels, codes, &mut a);
        portable::dense_i16_codes(panels, 1, x, channels, codes, &mut b);
        differ[11] += u32::from(a != b);

        // The int8 requantization over every kind of operand: sums of 0 to 32 bits (or, half of
        // the time, of the magnitude that a negative shift brings to about int8's range),
        // multipliers and shifts in and out of the decoder's bounds, zero points in and out of
        // int8; 0 to 64 channels.
        let n = rng.below(65);
        let (mut sums, mut multiplier, mut shift) = ([0i32; 64], [0i32; 64], [0i32; 64]);
        for k in 0..n {
            (multiplier[k], shift[k]) = rng.int8_channel();
            let bits = (9 - shift[k].clamp(-23, 0)) as usize;
            sums[k] = match rng.below(2) {
                0 => rng.int(),
                _ => (rng.next() as i32) >> (32 - bits),
            };
        }
        let (mut a, mut b) = (sums, sums);
        let (mp, sh) = (&multiplier[..n], &shift[..rng.below(65)]);
        rlfc_dsp::requantize_i8_in_place(&mut a[..n], mp, sh);
        portable::requantize_i8_in_place(&mut b[..n], mp, sh);
        differ[7] += u32::from(a != b);
        let codes = rng.codes();
        let (mut a, mut b) = ([0i16; 64], [0i16; 64]);
        let y = rng.below(65);
        rlfc_dsp::requantize_i8_codes(&sums, mp, sh, codes, &mut a[..y]);
        portable::requantize_i8_codes(&sums, mp, sh, codes, &mut b[..y]);
        differ[8] += u32::from(a != b);

        // The int8 dense layer: 1 to 17 groups, an input of whole groups (aligned or not) most
        // of the time, else one that ends in a partial group; 0 to 12 channels.
        let groups = rng.below(17) + 1;
        let offset = usize::from(rng.below(4) == 0);
        let short = if rng.below(4) == 0 {
            rng.below(3) + 1
        } else {
            0
        };
        let x_i8 = &x_all[offset..offset + 4 * groups - short];
        let rows = rng.below(13);
        let panels: &[GroupI8] = &i8_panels[..rows.div_ceil(4) * groups];
        let mut bias = [0i32; 12];
        let (mut multiplier, mut shift) = ([0i32; 12], [0i32; 12]);
        for k in 0..12 {
            bias[k] = rng.int();
            (multiplier[k], shift[k]) = rng.int8_channel();
        }
        let channels = (&bias[..rows], [&multiplier[..], &shift[..]]);
        let (mut a, mut b) = ([0i32; 12], [0i32; 12]);
        rlfc_dsp::dense_i8(panels, groups, x_i8, channels, collect(&mut a));
        portable::dense_i8(panels, groups, x_i8, channels, collect(&mut b));
        differ[9] += u32::from(a != b);
        let codes = rng.codes();
        let (mut a, mut b) = ([0i16; 12], [0i16; 12]);
        let y = rng.below(13);
        rlfc_dsp::dense_i8_codes(panels, groups, x_i8, channels, codes, &mut a[..y]);
        portable::dense_i8_codes(panels, groups, x_i8, channels, codes, &mut b[..y]);
        differ[10] += u32::from(a != b);

        // An int8 layer wider than the asm's chunk of 128 channels (4 inputs, one group to a
        // panel).
        let rows = WIDE - rng.below(60);
        let panels: &[GroupI8] = &i8_panels[..rows.div_ceil(4)];
        let wide_x = Aligned([0i16; 4].map(|_| rng.next() as i16));
        let bias: [i32; WIDE] = core::array::from_fn(|_| rng.int());
        let (mut multiplier, mut shift) = ([0i32; WIDE], [0i32; WIDE]);
        for (m, s) in multiplier.iter_mut().zip(&mut shift) {
            (*m, *s) = rng.int8_channel();
        }
        let channels = (&bias[..rows], [&multiplier[..rows], &shift[..rows]]);
        let (mut a, mut b) = ([0i32; WIDE], [0i32; WIDE]);
        rlfc_dsp::dense_i8(panels, 1, &wide_x.0, channels, collect(&mut a));
        portable::dense_i8(panels, 1, &wide_x.0, channels, collect(&mut b));
        differ[9] += u32::from(a != b);
        let codes = rng.codes();
        let (mut a, mut b) = ([0i16; WIDE], [0i16; WIDE]);
        rlfc_dsp::dense_i8_codes(panels, 1, &wide_x.0, channels, codes, &mut a);
        portable::dense_i8_codes(panels, 1, &wide_x.0, channels, codes, &mut b);
        differ[10] += u32::from(a != b);
    }
    if differ == [0; 12] {
        hprintln!("dsp ok {}", CASES);
        debug::exit(debug::EXIT_SUCCESS);
    } else {
        let [
            f,
            i16,
            i8_64,
            i8_32,
            requantize,
            layer,
            dense,
            rq8,
            rq8_codes,
            dense8,
            codes8,
            codes16,
        ] = differ;
        hprintln!(
            "dsp differs: of {} cases per kernel, f32 {}, i16 {}, i8 i64 {}, i8 i32 {}, \
             requantize {}, i16 layer {}, i16 dense {}, i8 requantize {}, i8 requantize codes {}, \
             i8 dense {}, i8 dense codes {}, i16 dense codes {}",
            CASES,
            f,
            i16,
            i8_64,
            i8_32,
            requantize,
            layer,
            dense,
            rq8,
            rq8_codes,
            dense8,
            codes8,
            codes16
        );
        debug::exit(debug::EXIT_FAILURE);
    }
    loop {}
}
