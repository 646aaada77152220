//! The kernels' whole blocks in Cortex-M4F (ARMv7E-M with FPv4-SP) instructions. Each function
//! runs its loop over the whole blocks of the input and returns the panel groups and the inputs
//! left over, which the portable code then adds in the same order.
//!
//! Every loop reads memory only through the two pointers it is given and only within the slices
//! they come from (the block count is computed from both lengths), with the word alignment that
//! `LDRD` and `VLDM` require (checked, or guaranteed by the element type); it writes nothing but
//! the registers it declares.

use core::arch::asm;

use super::{GroupF32, GroupI8, GroupI16};

/// The loop over `{n}` blocks, four per pass: first one block on its own if `{n}` is odd, then
/// two if `{n} / 2` is, then groups of four blocks (one loop branch per four blocks). The
/// block's instructions must leave the flags alone.
macro_rules! unrolled {
    ($block:expr) => {
        concat!(
            "lsrs {n}, {n}, #1\n",
            "bcc 2f\n",
            $block,
            "2:\n",
            "lsrs {n}, {n}, #1\n",
            "bcc 3f\n",
            $block,
            $block,
            "3:\n",
            "cmp {n}, #0\n",
            "beq 5f\n",
            "4:\n",
            $block,
            $block,
            $block,
            $block,
            "subs {n}, {n}, #1\n",
            "bne 4b\n",
            "5:\n",
        )
    };
}

/// f32, one block: 4 inputs (s0-s3) and their 16 weights (s4-s19, input by input, the 4 rows
/// each), the 4 rows' sums in s24-s27, products in s20-s23.
macro_rules! f32_block {
    () => {
        concat!(
            "vldmia {x}!, {{s0-s3}}\n",
            "vldmia {w}!, {{s4-s19}}\n",
            "vmul.f32 s20, s4, s0\n",
            "vmul.f32 s21, s5, s0\n",
            "vmul.f32 s22, s6, s0\n",
            "vmul.f32 s23, s7, s0\n",
            "vadd.f32 s24, s24, s20\n",
            "vadd.f32 s25, s25, s21\n",
            "vadd.f32 s26, s26, s22\n",
            "vadd.f32 s27, s27, s23\n",
            "vmul.f32 s20, s8, s1\n",
            "vmul.f32 s21, s9, s1\n",
            "vmul.f32 s22, s10, s1\n",
            "vmul.f32 s23, s11, s1\n",
            "vadd.f32 s24, s24, s20\n",
            "vadd.f32 s25, s25, s21\n",
            "vadd.f32 s26, s26, s22\n",
            "vadd.f32 s27, s27, s23\n",
            "vmul.f32 s20, s12, s2\n",
            "vmul.f32 s21, s13, s2\n",
            "vmul.f32 s22, s14, s2\n",
            "vmul.f32 s23, s15, s2\n",
            "vadd.f32 s24, s24, s20\n",
            "vadd.f32 s25, s25, s21\n",
            "vadd.f32 s26, s26, s22\n",
            "vadd.f32 s27, s27, s23\n",
            "vmul.f32 s20, s16, s3\n",
            "vmul.f32 s21, s17, s3\n",
            "vmul.f32 s22, s18, s3\n",
            "vmul.f32 s23, s19, s3\n",
            "vadd.f32 s24, s24, s20\n",
            "vadd.f32 s25, s25, s21\n",
            "vadd.f32 s26, s26, s22\n",
            "vadd.f32 s27, s27, s23\n",
        )
    };
}

/// int16, one block: 4 inputs, the 2 rows' words of 2 groups.
macro_rules! i16_block {
    () => {
        concat!(
            "ldrd {x01}, {x23}, [{x}], #8\n",
            "ldrd {a}, {b}, [{w}], #16\n",
            "smlald {l0}, {h0}, {a}, {x01}\n",
            "smlald {l1}, {h1}, {b}, {x01}\n",
            "ldrd {a}, {b}, [{w}], #16\n",
            "smlald {l0}, {h0}, {a}, {x23}\n",
            "smlald {l1}, {h1}, {b}, {x23}\n",
        )
    };
}

/// int8 weights, i32 sums, one block: 4 inputs, one group of the 4 rows.
macro_rules! i8_i32_block {
    () => {
        concat!(
            "ldrd {x01}, {x23}, [{x}], #8\n",
            "ldrd {a}, {b}, [{w}], #8\n",
            "sxtb16 {t}, {a}\n",
            "smlad {c0}, {t}, {x01}, {c0}\n",
            "sxtb16 {a}, {a}, ror #8\n",
            "smlad {c0}, {a}, {x23}, {c0}\n",
            "sxtb16 {t}, {b}\n",
            "smlad {c1}, {t}, {x01}, {c1}\n",
            "sxtb16 {b}, {b}, ror #8\n",
            "smlad {c1}, {b}, {x23}, {c1}\n",
            "ldrd {a}, {b}, [{w}], #8\n",
            "sxtb16 {t}, {a}\n",
            "smlad {c2}, {t}, {x01}, {c2}\n",
            "sxtb16 {a}, {a}, ror #8\n",
            "smlad {c2}, {a}, {x23}, {c2}\n",
            "sxtb16 {t}, {b}\n",
            "smlad {c3}, {t}, {x01}, {c3}\n",
            "sxtb16 {b}, {b}, ror #8\n",
            "smlad {c3}, {b}, {x23}, {c3}\n",
        )
    };
}

/// int8 weights, i64 sums, one block: 4 inputs, the 2 rows' words of one group.
macro_rules! i8_i64_block {
    () => {
        concat!(
            "ldrd {x01}, {x23}, [{x}], #8\n",
            "ldrd {a}, {b}, [{w}], #16\n",
            "sxtb16 {t}, {a}\n",
            "smlald {l0}, {h0}, {t}, {x01}\n",
            "sxtb16 {a}, {a}, ror #8\n",
            "smlald {l0}, {h0}, {a}, {x23}\n",
            "sxtb16 {t}, {b}\n",
            "smlald {l1}, {h1}, {t}, {x01}\n",
            "sxtb16 {b}, {b}, ror #8\n",
            "smlald {l1}, {h1}, {b}, {x23}\n",
        )
    };
}

/// Whether `p` is 4-byte aligned (`LDRD` faults otherwise).
#[inline(always)]
fn word_aligned<T>(p: *const T) -> bool {
    (p as usize) & 3 == 0
}

/// The halves of an i64 accumulator, as `SMLALD` takes them: `(low, high)`.
#[inline(always)]
fn halves(v: i64) -> (u32, u32) {
    (v as u32, (v >> 32) as u32)
}

#[inline(always)]
fn join(low: u32, high: u32) -> i64 {
    ((u64::from(high) << 32) | u64::from(low)) as i64
}

/// The rest of `s` after `n` elements (empty if shorter).
#[inline(always)]
fn rest<T>(s: &[T], n: usize) -> &[T] {
    s.get(n..).unwrap_or_default()
}

/// f32, blocks of 4 inputs: `VLDM` of the 4 inputs and of the 16 weights (4 inputs x 4 rows),
/// then per input and row one `VMUL` and one `VADD` (34 instructions per 16 multiply-adds, four
/// blocks to a loop branch).
///
/// rustc does not take the target's `+vfp4d16sp` as the `vfp2` its floating-point register
/// operands require, so the asm saves and restores every FPU register it uses (s0-s27) itself
/// and takes the accumulators through memory.
#[inline]
pub(crate) fn dot_f32_blocks<'p, 'x>(
    panel: &'p [GroupF32],
    x: &'x [f32],
    acc: &mut [f32; 4],
) -> (&'p [GroupF32], &'x [f32]) {
    let blocks = panel.len().min(x.len()) / 4;
    if blocks == 0 {
        return (panel, x);
    }
    // SAFETY: the loop runs `blocks` times and reads 16 bytes of `x` and 64 of `panel` per
    // pass, within both slices (`4 * blocks` inputs and groups at most); it reads and writes
    // the 16 bytes of `acc`. f32 data is 4-byte aligned, as VLDM and VSTM require. The FPU
    // registers it uses are pushed first and popped last (112 bytes of stack); it writes no
    // other register than the declared ones and the flags.
    unsafe {
        asm!(
            "vpush {{s0-s27}}",
            "vldmia {acc}, {{s24-s27}}",
            unrolled!(f32_block!()),
            "vstmia {acc}, {{s24-s27}}",
            "vpop {{s0-s27}}",
            x = inout(reg) x.as_ptr() => _,
            w = inout(reg) panel.as_ptr() => _,
            n = inout(reg) blocks => _,
            acc = in(reg) acc.as_mut_ptr(),
        );
    }
    (rest(panel, 4 * blocks), rest(x, 4 * blocks))
}

/// int16, blocks of 4 inputs (2 groups) for 2 rows: `LDRD` of the 4 inputs, `LDRD` of each
/// group's 2 rows, one `SMLALD` per row and group (7 instructions per 8 multiply-adds, four
/// blocks to a loop branch); an odd last group first, on its own (`LDR` of its 2 inputs). The
/// sums are exact, so the order does not change them.
#[inline]
pub(crate) fn dot_i16_blocks<'p, 'x>(
    panel: &'p [GroupI16],
    x: &'x [i16],
    half: usize,
    acc: &mut [i64; 2],
) -> (&'p [GroupI16], &'x [i16]) {
    let groups = panel.len().min(x.len() / 2);
    if groups == 0 || !word_aligned(x.as_ptr()) || !word_aligned(panel.as_ptr()) {
        return (panel, x);
    }
    let ((mut l0, mut h0), (mut l1, mut h1)) = (halves(acc[0]), halves(acc[1]));
    // Rows 2 * half and 2 * half + 1 are the 8 bytes at 8 * half of each 16-byte group.
    let rows = panel.as_ptr().cast::<u8>().wrapping_add(8 * (half & 1));
    // SAFETY: with `blocks = groups / 2`, an odd last group reads 4 bytes of `x` at input
    // `4 * blocks` and 8 bytes of group `2 * blocks`; then `blocks` passes read 8 bytes of `x`
    // and 8 bytes of each of 2 groups per pass: within both slices (`2 * groups` inputs and
    // `groups` groups at most); both word aligned (checked above; groups are 16 bytes), as
    // LDR and LDRD require. Writes only the declared registers and the flags.
    unsafe {
        asm!(
            "lsrs {n}, {n}, #1",
            "bcc 7f",
            "ldr {x01}, [{x}, {n}, lsl #3]",
            "add {a}, {w}, {n}, lsl #5",
            "ldrd {a}, {b}, [{a}]",
            "smlald {l0}, {h0}, {a}, {x01}",
            "smlald {l1}, {h1}, {b}, {x01}",
            "7:",
            unrolled!(i16_block!()),
            x = inout(reg) x.as_ptr() => _,
            w = inout(reg) rows => _,
            n = inout(reg) groups => _,
            x01 = out(reg) _,
            x23 = out(reg) _,
            a = out(reg) _,
            b = out(reg) _,
            l0 = inout(reg) l0,
            h0 = inout(reg) h0,
            l1 = inout(reg) l1,
            h1 = inout(reg) h1,
            options(nostack, readonly),
        );
    }
    *acc = [join(l0, h0), join(l1, h1)];
    (rest(panel, groups), rest(x, 2 * groups))
}

/// int8 weights with int32 sums, one group (4 inputs) per pass for all 4 rows: `LDRD` of the
/// inputs, two `LDRD` of the 4 rows' words, per row two `SXTB16` and two `SMLAD` (19
/// instructions per 16 multiply-adds, four blocks to a loop branch).
#[inline]
pub(crate) fn dot_i8_i32_blocks<'p, 'x>(
    panel: &'p [GroupI8],
    x: &'x [i16],
    acc: &mut [i32; 4],
) -> (&'p [GroupI8], &'x [i16]) {
    let blocks = panel.len().min(x.len() / 4);
    if blocks == 0 || !word_aligned(x.as_ptr()) || !word_aligned(panel.as_ptr()) {
        return (panel, x);
    }
    let [mut c0, mut c1, mut c2, mut c3] = *acc;
    // SAFETY: `blocks` passes read 8 bytes of `x` and one 16-byte group per pass, within both
    // slices; both word aligned (checked above), as LDRD requires. Writes only the declared
    // registers and the flags.
    unsafe {
        asm!(
            unrolled!(i8_i32_block!()),
            x = inout(reg) x.as_ptr() => _,
            w = inout(reg) panel.as_ptr() => _,
            n = inout(reg) blocks => _,
            x01 = out(reg) _,
            x23 = out(reg) _,
            a = out(reg) _,
            b = out(reg) _,
            t = out(reg) _,
            c0 = inout(reg) c0,
            c1 = inout(reg) c1,
            c2 = inout(reg) c2,
            c3 = inout(reg) c3,
            options(nostack, readonly),
        );
    }
    *acc = [c0, c1, c2, c3];
    (rest(panel, blocks), rest(x, 4 * blocks))
}

/// int8 weights with i64 sums, one group (4 inputs) per pass for 2 rows: `LDRD` of the inputs
/// and of the 2 rows' words, per row two `SXTB16` and two `SMLALD` (10 instructions per 8
/// multiply-adds, four blocks to a loop branch).
#[inline]
pub(crate) fn dot_i8_i64_blocks<'p, 'x>(
    panel: &'p [GroupI8],
    x: &'x [i16],
    half: usize,
    acc: &mut [i64; 2],
) -> (&'p [GroupI8], &'x [i16]) {
    let blocks = panel.len().min(x.len() / 4);
    if blocks == 0 || !word_aligned(x.as_ptr()) || !word_aligned(panel.as_ptr()) {
        return (panel, x);
    }
    let ((mut l0, mut h0), (mut l1, mut h1)) = (halves(acc[0]), halves(acc[1]));
    let rows = panel.as_ptr().cast::<u8>().wrapping_add(8 * (half & 1));
    // SAFETY: `blocks` passes read 8 bytes of `x` and 8 bytes of one group per pass, within
    // both slices; both word aligned (checked above; groups are 16 bytes), as LDRD requires.
    // Writes only the declared registers and the flags.
    unsafe {
        asm!(
            unrolled!(i8_i64_block!()),
            x = inout(reg) x.as_ptr() => _,
            w = inout(reg) rows => _,
            n = inout(reg) blocks => _,
            x01 = out(reg) _,
            x23 = out(reg) _,
            a = out(reg) _,
            b = out(reg) _,
            t = out(reg) _,
            l0 = inout(reg) l0,
            h0 = inout(reg) h0,
            l1 = inout(reg) l1,
            h1 = inout(reg) h1,
            options(nostack, readonly),
        );
    }
    *acc = [join(l0, h0), join(l1, h1)];
    (rest(panel, blocks), rest(x, 4 * blocks))
}
