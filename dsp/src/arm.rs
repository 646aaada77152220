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

/// int16, one pass of [`panels_i16`] over the current pair of rows: its two biases from `{s}`
/// plus the distance to the biases (`[sp, #20]`), the input from its start (`[sp]`), the
/// unrolled blocks of [`dot_i16_blocks`], entered at the address in `[sp, $entry]` (labels
/// `$first` and `$second`: the first two blocks), then `$odd` (an odd last group, or nothing),
/// the sums back to `{s}` (which moves on 16 bytes). `loop`: the blocks sixteen to a loop pass,
/// the loop passes from `[sp, #4]`; `once`: the sixteen blocks and no loop (at most sixteen
/// blocks).
macro_rules! pass_i16 {
    (loop, $entry:literal, $first:literal, $second:literal, $odd:expr) => {
        pass_i16!(
            $entry,
            $first,
            $second,
            "ldr {n}, [sp, #4]\n",
            concat!("subs {n}, {n}, #1\n", "bne ", $first, "b\n", $odd)
        )
    };
    (once, $entry:literal, $first:literal, $second:literal, $odd:expr) => {
        pass_i16!($entry, $first, $second, "", $odd)
    };
    ($entry:literal, $first:literal, $second:literal, $count:expr, $after:expr) => {
        concat!(
            "ldr {a}, [sp, #20]\n",
            "add {a}, {a}, {s}\n",
            "ldrd {l0}, {h0}, [{a}]\n",
            "ldrd {l1}, {h1}, [{a}, #8]\n",
            "ldr {x}, [sp]\n",
            $count,
            "ldr {a}, [sp, #",
            $entry,
            "]\n",
            "bx {a}\n",
            $first,
            ":\n",
            i16_block!(),
            $second,
            ":\n",
            i16_block!(),
            i16_block!(),
            i16_block!(),
            i16_block!(),
            i16_block!(),
            i16_block!(),
            i16_block!(),
            i16_block!(),
            i16_block!(),
            i16_block!(),
            i16_block!(),
            i16_block!(),
            i16_block!(),
            i16_block!(),
            i16_block!(),
            $after,
            "strd {l1}, {h1}, [{s}, #8]\n",
            "strd {l0}, {h0}, [{s}], #16\n",
        )
    };
}

/// The odd last group of a pass of [`pass_i16!`], after the blocks have moved the input and the
/// weight pointer to it: `LDR` of its 2 inputs, `LDRD` of the 2 rows' words, two `SMLALD`.
macro_rules! odd_group_i16 {
    () => {
        concat!(
            "ldr {x01}, [{x}]\n",
            "ldrd {a}, {b}, [{w}]\n",
            "smlald {l0}, {h0}, {a}, {x01}\n",
            "smlald {l1}, {h1}, {b}, {x01}\n",
        )
    };
}

/// int8 weights, i32 sums, one block: 4 inputs, one group of the 4 rows, the rows' sums in
/// the four registers named (operands, or r0-r3 where the sums are loaded and stored with
/// `LDM` / `STM`).
macro_rules! i8_i32_block {
    () => {
        i8_i32_block!("{c0}", "{c1}", "{c2}", "{c3}")
    };
    ($c0:literal, $c1:literal, $c2:literal, $c3:literal) => {
        concat!(
            "ldrd {x01}, {x23}, [{x}], #8\n",
            "ldrd {a}, {b}, [{w}], #8\n",
            "sxtb16 {t}, {a}\n",
            "smlad ",
            $c0,
            ", {t}, {x01}, ",
            $c0,
            "\n",
            "sxtb16 {a}, {a}, ror #8\n",
            "smlad ",
            $c0,
            ", {a}, {x23}, ",
            $c0,
            "\n",
            "sxtb16 {t}, {b}\n",
            "smlad ",
            $c1,
            ", {t}, {x01}, ",
            $c1,
            "\n",
            "sxtb16 {b}, {b}, ror #8\n",
            "smlad ",
            $c1,
            ", {b}, {x23}, ",
            $c1,
            "\n",
            "ldrd {a}, {b}, [{w}], #8\n",
            "sxtb16 {t}, {a}\n",
            "smlad ",
            $c2,
            ", {t}, {x01}, ",
            $c2,
            "\n",
            "sxtb16 {a}, {a}, ror #8\n",
            "smlad ",
            $c2,
            ", {a}, {x23}, ",
            $c2,
            "\n",
            "sxtb16 {t}, {b}\n",
            "smlad ",
            $c3,
            ", {t}, {x01}, ",
            $c3,
            "\n",
            "sxtb16 {b}, {b}, ror #8\n",
            "smlad ",
            $c3,
            ", {b}, {x23}, ",
            $c3,
            "\n",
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

/// The first `n` elements of `s` (all of it if shorter).
#[inline(always)]
fn head<T>(s: &[T], n: usize) -> &[T] {
    s.get(..n).unwrap_or(s)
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

/// int16, whole panels of a layer in one asm loop: for each panel, rows 0-1 then rows 2-3,
/// each pair's sums started from its biases and computed as [`dot_i16_blocks`] does (the
/// blocks sixteen to a loop pass, the first pass entered part way, as Duff's device does, so
/// that a pass takes no branches to count its odd blocks; an odd last group after the blocks),
/// then stored to `sums`. Four copies of the loop: with or without the odd last group, with the
/// loop over passes of sixteen blocks or, for at most sixteen blocks (64 inputs), without. The
/// pass's constants live in 32 bytes of stack: `[sp]` the input, `[sp, #4]` the loop passes,
/// `[sp, #8]` and `[sp, #12]` the weight pointer's moves between passes, `[sp, #16]` the end of
/// the sums, `[sp, #20]` the distance from the sums to the biases, `[sp, #24]` and `[sp, #28]`
/// the addresses the two passes' blocks start at. 9 instructions per pair of rows outside the
/// multiply-adds for at most sixteen blocks, else 10 and 2 per loop pass; 4 more with an odd
/// last group; 7 per panel. After `whole` panels with their biases at `bias`, one more panel
/// with its biases at `partial` if that is not null (a last panel with fewer than four
/// channels, its biases padded by the caller; `[sp, #32]` holds `partial` until it is taken).
///
/// # Safety
///
/// `x` word aligned with `2 * groups` readable inputs, `groups >= 1`; `panels` word aligned
/// with `(whole + p) * groups` readable groups, `p` 1 if `partial` is not null, else 0; `bias`
/// with `4 * whole` and `partial` (if not null) with 4 readable biases, word aligned; `sums`
/// with `4 * (whole + p)` writable sums, word aligned.
#[inline(always)]
unsafe fn panels_i16(
    panels: *const GroupI16,
    groups: usize,
    x: *const i16,
    (bias, partial): (*const i64, *const i64),
    sums: *mut i64,
    whole: usize,
) {
    // After a pass the weight pointer has moved 32 bytes per whole block (two groups): from
    // rows 0-1 back to rows 2-3 of the same panel is `-(32 * blocks - 8)`, from rows 2-3 to
    // the next panel's rows 0-1 `16 * (groups - 2 * blocks) - 8`.
    let blocks = groups / 2;
    let back = (32 * blocks).wrapping_sub(8) as u32;
    let on = (16 * (groups - 2 * blocks)).wrapping_sub(8) as u32;
    let end = sums.wrapping_add(4 * whole);
    let distance = (bias as usize).wrapping_sub(sums as usize);
    // `blocks` blocks in passes of sixteen, the first entered at block `skip` in 0..16, or at
    // the loop's branch (16) for no block at all.
    let skip = if blocks == 0 {
        16
    } else {
        blocks.wrapping_neg() & 15
    };
    let passes = (blocks + skip) / 16;
    macro_rules! panels {
        ($passes:tt, $odd:expr) => {
            // SAFETY: per pass: the blocks read 8 bytes of `x` and 2 x 8 bytes of weights
            // each, the odd last group (if `groups` is odd) 4 bytes of `x` at input `2 *
            // (groups - 1)` and 8 bytes of the panel's last group, all within `x` (`2 *
            // groups` inputs) and the panel (`groups` groups of 16 bytes, rows 0-1 at offset
            // 0, rows 2-3 at offset 8); `whole` panels and the partial one are read, and 16
            // bytes of biases read (`bias + 16p`, then `partial`) and of `sums` written per
            // pass, 2 passes per panel: what the caller guarantees, word aligned. The computed
            // branches land on a block of their pass's loop or just past its blocks (the
            // blocks' addresses from their labels, so each block's size is measured, not
            // assumed). The 40 bytes of stack are released before the end; no other memory is
            // written, only the declared registers and the flags.
            unsafe {
                asm!(
                    // No whole panel: straight to the partial one (the flags of this CMP
                    // survive the setup, none of whose instructions sets them).
                    "cmp {s}, {a}",
                    "sub sp, sp, #40",
                    "str {x}, [sp]",
                    "str {n}, [sp, #4]",
                    "strd {x01}, {x23}, [sp, #8]",
                    "strd {a}, {b}, [sp, #16]",
                    "str {h0}, [sp, #32]",
                    // Each pass's first block to run: its first block's address plus `skip`
                    // blocks (the size from the first two blocks' labels), in Thumb state.
                    "adr {a}, 2f",
                    "adr {b}, 3f",
                    "sub {b}, {b}, {a}",
                    "mul {b}, {b}, {l0}",
                    "add {a}, {a}, {b}",
                    "orr {a}, {a}, #1",
                    "str {a}, [sp, #24]",
                    "adr {a}, 4f",
                    "add {a}, {a}, {b}",
                    "orr {a}, {a}, #1",
                    "str {a}, [sp, #28]",
                    "beq 8f",
                    "1:",
                    pass_i16!($passes, "24", "2", "3", $odd),
                    "ldr {a}, [sp, #8]",
                    "sub {w}, {w}, {a}",
                    pass_i16!($passes, "28", "4", "5", $odd),
                    "ldr {a}, [sp, #12]",
                    "add {w}, {w}, {a}",
                    "ldr {a}, [sp, #16]",
                    "cmp {s}, {a}",
                    "bne 1b",
                    // The partial panel, once: its biases' distance, the end one panel on.
                    "8:",
                    "ldr {a}, [sp, #32]",
                    "cmp {a}, #0",
                    "beq 9f",
                    "sub {a}, {a}, {s}",
                    "str {a}, [sp, #20]",
                    "add {a}, {s}, #32",
                    "str {a}, [sp, #16]",
                    "mov {a}, #0",
                    "str {a}, [sp, #32]",
                    "b 1b",
                    "9:",
                    "add sp, sp, #40",
                    x = inout(reg) x => _,
                    w = inout(reg) panels => _,
                    n = inout(reg) passes => _,
                    s = inout(reg) sums => _,
                    x01 = inout(reg) back => _,
                    x23 = inout(reg) on => _,
                    a = inout(reg) end => _,
                    b = inout(reg) distance => _,
                    l0 = inout(reg) skip => _,
                    h0 = inout(reg) partial => _,
                    l1 = out(reg) _,
                    h1 = out(reg) _,
                );
            }
        };
    }
    // One copy of the loop per case, so that a pass branches on neither: an odd last group or
    // not, one loop pass (at most 64 inputs) or more.
    match (groups % 2 == 1, passes == 1) {
        (true, true) => panels!(once, odd_group_i16!()),
        (true, false) => panels!(loop, odd_group_i16!()),
        (false, true) => panels!(once, ""),
        (false, false) => panels!(loop, ""),
    }
}

/// One channel of the int16 requantization's loop ([`requantize_s64_in_place`]): `LDRD` of the
/// sum, the multiplier reduced to Q15 (`USAT`), then `a = shift + 17`; `ADDS` sets the carry
/// exactly for `a` in 0..=16 (`shift` in `[-17, -1]`, where the quantizers of rlfc put their
/// channels), the fast path: the multiplier scaled to `m15 << a` and the product's top word
/// taken with its rounding by `UMULL` + `SMLAL` (the 96-bit product), the saturation checked on
/// its high word. The other paths (labels `$sat`, `$slow`, `$wide` of
/// [`requantize_s64_paths!`]) come back to label `$back`, where `$tail` stores the value in
/// `{ph}`.
macro_rules! requantize_s64_channel {
    ($tail:expr, $back:literal, $sat:literal, $slow:literal) => {
        concat!(
            "ldrd {lo}, {hi}, [{src}], #8\n",
            "ldr {m}, [{mp}], #4\n",
            "ldr {a}, [{sp}], #4\n",
            "add {m}, {m}, #0x8000\n",
            "lsr {m}, {m}, #16\n",
            "usat {m}, #15, {m}\n",
            "adds {a}, {a}, #17\n",
            "bcc ",
            $slow,
            "f\n",
            // k <= 32: (sum * (m15 << a) + 2^31) >> 32, saturated; the rounding's carry out of
            // the low word's product is that product's bit 31.
            "lsl {m}, {m}, {a}\n",
            "umull {pl}, {ph}, {lo}, {m}\n",
            "add {ph}, {ph}, {pl}, lsr #31\n",
            "mov {t}, #0\n",
            "smlal {ph}, {t}, {hi}, {m}\n",
            "cmp {t}, {ph}, asr #31\n",
            "bne ",
            $sat,
            "f\n",
            $back,
            ":\n",
            $tail,
        )
    };
}

/// The paths of [`requantize_s64_channel!`] off its fast one, each back to label `$back`:
/// `$sat` the saturation to the sign of the high word `{t}`; `$slow` for `a < 0` (`k = 32 + s`
/// above 32, `s = -a`): the product's high word by `UMULL` + `MLA`, which holds it whole inside
/// the decoder's bounds, then `+ 2^(s-1)` and `>> s`; `$wide` for `a > 16` (`shift >= 0`, which
/// no quantizer of rlfc writes): the 64-bit shift by `k` from three register shifts.
macro_rules! requantize_s64_paths {
    ($back:literal, $sat:literal, $slow:literal, $wide:literal) => {
        concat!(
            $sat,
            ":\n",
            "asr {t}, {t}, #31\n",
            "eor {ph}, {t}, #0x80000000\n",
            "mvn {ph}, {ph}\n",
            "b ",
            $back,
            "b\n",
            $slow,
            ":\n",
            "cmp {a}, #0\n",
            "bgt ",
            $wide,
            "f\n",
            // k > 32: ((high word of sum * m15) + 2^(s-1)) >> s, s = -a.
            "umull {pl}, {ph}, {lo}, {m}\n",
            "mla {ph}, {hi}, {m}, {ph}\n",
            "rsb {a}, {a}, #0\n",
            "sub {t}, {a}, #1\n",
            "mov {pl}, #1\n",
            "lsl {t}, {pl}, {t}\n",
            "add {ph}, {ph}, {t}\n",
            "asr {ph}, {ph}, {a}\n",
            "b ",
            $back,
            "b\n",
            $wide,
            ":\n",
            // shift >= 0: k - 1 = clamp(14 - shift, 0, 63), the 64-bit shift by k.
            "rsb {a}, {a}, #31\n",
            "usat {a}, #6, {a}\n",
            "umull {pl}, {ph}, {lo}, {m}\n",
            "mla {ph}, {hi}, {m}, {ph}\n",
            "mov {lo}, #1\n",
            "lsl {t}, {lo}, {a}\n",
            "adds {pl}, {pl}, {t}\n",
            "sub {hi}, {a}, #32\n",
            "lsl {t}, {lo}, {hi}\n",
            "adc {ph}, {ph}, {t}\n",
            "add {a}, {a}, #1\n",
            "rsb {t}, {a}, #32\n",
            "lsl {m}, {ph}, {t}\n",
            "lsr {t}, {pl}, {a}\n",
            "orr {m}, {m}, {t}\n",
            "subs {t}, {a}, #32\n",
            "it gt\n",
            "asrgt {m}, {ph}, {t}\n",
            "asr {t}, {ph}, {a}\n",
            "mov {ph}, {m}\n",
            "cmp {t}, {m}, asr #31\n",
            "beq ",
            $back,
            "b\n",
            "b ",
            $sat,
            "b\n",
        )
    };
}

/// The int16 requantization's loop over the sums `{src} .. {end}`, two channels per pass
/// ([`requantize_s64_channel!`] twice; an odd count enters at the second), `$tail` storing each
/// value.
macro_rules! requantize_s64 {
    ($tail:expr) => {
        concat!(
            "sub {t}, {end}, {src}\n",
            "tst {t}, #8\n",
            "bne 2f\n",
            "1:\n",
            requantize_s64_channel!($tail, "10", "11", "12"),
            "2:\n",
            requantize_s64_channel!($tail, "20", "21", "22"),
            "cmp {src}, {end}\n",
            "bne 1b\n",
            "b 9f\n",
            requantize_s64_paths!("10", "11", "12", "13"),
            requantize_s64_paths!("20", "21", "22", "23"),
            "9:\n",
        )
    };
}

/// [`crate::requantize_s64_in_place`] for every channel: [`requantize_s64!`] with the value
/// stored over the sum's first word (17 instructions per channel with the loop on the fast
/// path, about 24 for `shift` below -17, about 40 from 0 up).
#[inline]
pub(crate) fn requantize_s64_in_place(words: &mut [i32], multiplier: &[i32], shift: &[i32]) {
    let n = (words.len() / 2).min(multiplier.len()).min(shift.len());
    if n == 0 {
        return;
    }
    let base = words.as_mut_ptr();
    let end = base.wrapping_add(2 * n);
    // SAFETY: the loop reads the 8-byte sum at `base + 8i`, the multiplier and shift `i`, and
    // writes the 4-byte value at `base + 4i`, for `i < n`: within `words` (`2n` words), and
    // `multiplier` and `shift` (`n` each); the write of value `i` lands in sum `i / 2`, read
    // before. `words` is word aligned (i32), as `LDRD` requires. Writes only the declared
    // registers and the flags.
    unsafe {
        asm!(
            requantize_s64!("str {ph}, [{dst}], #4\n"),
            src = inout(reg) base => _,
            dst = inout(reg) base => _,
            mp = inout(reg) multiplier.as_ptr() => _,
            sp = inout(reg) shift.as_ptr() => _,
            end = in(reg) end,
            lo = out(reg) _,
            hi = out(reg) _,
            m = out(reg) _,
            a = out(reg) _,
            pl = out(reg) _,
            ph = out(reg) _,
            t = out(reg) _,
            options(nostack),
        );
    }
}

/// [`crate::dense_i16_codes`]'s requantization over `n >= 1` channels: [`requantize_s64!`] from
/// the sums (word pairs) at `sums`, then the code: `USAT` to 15 bits for ReLU, else `SSAT` to 16
/// bits and -32768 raised to -32767, and `STRH` to `y` (18 instructions per channel with the
/// loop on the fast path for ReLU, 21 for the identity).
///
/// # Safety
///
/// `sums` word aligned with `2n` readable words, `multiplier` and `shift` with `n` readable
/// elements, `y` with `n` writable.
#[inline(always)]
unsafe fn requantize_s64_to_codes(
    sums: *const i32,
    (multiplier, shift): (*const i32, *const i32),
    codes: crate::Int16Codes,
    y: *mut i16,
    n: usize,
) {
    let end = sums.wrapping_add(2 * n);
    macro_rules! codes {
        ($code:expr) => {
            // SAFETY: the loop reads the 8-byte sum at `sums + 8i`, the multiplier and shift
            // `i`, and writes code `i` of `y` (2 bytes), for `i < n`: what the caller
            // guarantees, `sums` word aligned as `LDRD` requires. Writes only the declared
            // registers and the flags.
            unsafe {
                asm!(
                    requantize_s64!(concat!($code, "strh {ph}, [{dst}], #2\n")),
                    src = inout(reg) sums => _,
                    dst = inout(reg) y => _,
                    mp = inout(reg) multiplier => _,
                    sp = inout(reg) shift => _,
                    end = in(reg) end,
                    lo = out(reg) _,
                    hi = out(reg) _,
                    m = out(reg) _,
                    a = out(reg) _,
                    pl = out(reg) _,
                    ph = out(reg) _,
                    t = out(reg) _,
                    options(nostack),
                );
            }
        };
    }
    if codes.relu {
        codes!("usat {ph}, #15, {ph}\n");
    } else {
        codes!("ssat {ph}, #16, {ph}\ncmn {ph}, #32768\nit eq\naddeq {ph}, {ph}, #1\n");
    }
}

/// Rows of [`crate::dense_i16`]'s buffer: the sums of this many output channels at a time (1 KB
/// of stack, not zeroed; fewer chunks mean less of the per-chunk work, about 130 instructions).
const CHUNK: usize = 128;

/// The sums of [`crate::dense_i16`]'s channels, a chunk of [`CHUNK`] at a time ([`panels_i16`]
/// for the whole panels, then the partial one), in a buffer left uninitialized (the kernel
/// writes every row it hands on): `each(first, words)` for the chunk of channels from `first`,
/// `words` its sums (rounded up to whole panels) as the little-endian word pairs that
/// [`requantize_s64_in_place`] takes; `false` (nothing done) if the operands do not suit the
/// asm.
#[inline(always)]
fn sums_i16(
    panels: &[GroupI16],
    groups: usize,
    x: &[i16],
    bias: &[i64],
    mut each: impl FnMut(usize, &mut [i32]),
) -> bool {
    let fits = groups > 0
        && x.len() >= 2 * groups
        && panels.len() >= bias.len().div_ceil(4) * groups
        && word_aligned(x.as_ptr())
        && word_aligned(panels.as_ptr());
    if !fits {
        return false;
    }
    let mut buf = [core::mem::MaybeUninit::<i64>::uninit(); CHUNK];
    for (k, bias) in bias.chunks(CHUNK).enumerate() {
        let rows = bias.len().next_multiple_of(4);
        let first = k * (CHUNK / 4) * groups;
        let sums = buf.as_mut_ptr().cast::<i64>();
        let whole = bias.len() / 4;
        let mut padded = [0i64; 4];
        let partial = match bias.get(4 * whole..) {
            Some(rest) if !rest.is_empty() => {
                for (p, &b) in padded.iter_mut().zip(rest) {
                    *p = b;
                }
                padded.as_ptr()
            }
            _ => core::ptr::null(),
        };
        // SAFETY: panels `first / groups ..` hold the chunk's `rows / 4` panels (checked above,
        // `panels` covers every panel of `bias`); `4 * whole` rows of `bias`, `padded` 4, and
        // `rows <= CHUNK` rows of `buf`.
        unsafe {
            panels_i16(
                panels.as_ptr().wrapping_add(first),
                groups,
                x.as_ptr(),
                (bias.as_ptr(), partial),
                sums,
                whole,
            )
        };
        // SAFETY: the kernel wrote rows `0 .. rows` of `buf` (whole panels, then the partial
        // one); as i32 words they are `2 * rows` initialized words, word aligned.
        let words = unsafe { core::slice::from_raw_parts_mut(sums.cast::<i32>(), 2 * rows) };
        each(k * CHUNK, words);
    }
    true
}

/// [`crate::dense_i16`] on the Cortex-M4F: each chunk's sums ([`sums_i16`]) requantized in
/// place ([`requantize_s64_in_place`]); `false` (nothing done) if the operands do not suit the
/// asm.
#[inline(always)]
pub(crate) fn dense_i16(
    panels: &[GroupI16],
    groups: usize,
    x: &[i16],
    (bias, [multiplier, shift]): (&[i64], [&[i32]; 2]),
    mut out: impl FnMut(&[i32]),
) -> bool {
    // The chunks that all three of bias, multiplier and shift have.
    let chunks = bias
        .len()
        .min(multiplier.len().next_multiple_of(CHUNK))
        .min(shift.len().next_multiple_of(CHUNK));
    let bias = bias.get(..chunks).unwrap_or_default();
    sums_i16(panels, groups, x, bias, |first, words| {
        let (multiplier, shift) = (rest(multiplier, first), rest(shift, first));
        requantize_s64_in_place(words, head(multiplier, CHUNK), head(shift, CHUNK));
        let len = (bias.len() - first).min(CHUNK);
        out(words.get(..len).unwrap_or_default());
    })
}

/// [`crate::dense_i16_codes`] on the Cortex-M4F: each chunk's sums ([`sums_i16`]) to codes
/// ([`requantize_s64_to_codes`]); `false` (nothing done) if the operands do not suit the asm.
#[inline(always)]
pub(crate) fn dense_i16_codes(
    panels: &[GroupI16],
    groups: usize,
    x: &[i16],
    (bias, [multiplier, shift]): (&[i64], [&[i32]; 2]),
    codes: crate::Int16Codes,
    y: &mut [i16],
) -> bool {
    let n = bias
        .len()
        .min(multiplier.len())
        .min(shift.len())
        .min(y.len());
    let bias = bias.get(..n).unwrap_or_default();
    let y = y.as_mut_ptr();
    sums_i16(panels, groups, x, bias, |first, words| {
        let len = (n - first).min(CHUNK);
        let channels = (
            multiplier.as_ptr().wrapping_add(first),
            shift.as_ptr().wrapping_add(first),
        );
        // SAFETY: the chunk's `len <= words.len() / 2` sums are in `words`; channels `first ..
        // first + len` of the multipliers, shifts and `y` are within `n`.
        unsafe {
            requantize_s64_to_codes(words.as_ptr(), channels, codes, y.wrapping_add(first), len)
        };
    })
}

/// int8, the panels of a chunk of channels in one asm loop: for each panel its four sums
/// started from their biases (`LDM` to r0-r3), the unrolled blocks of [`dot_i8_i32_blocks`]
/// over the input's groups but the last (sixteen to a loop pass, the first pass entered part way,
/// as Duff's device does, so that a panel takes no branches to count its odd blocks), the last
/// group from a copy of its inputs on the stack (zeros past the input's end), the sums stored
/// (`STM`). After `whole` panels with their biases at `bias`, one more panel with its biases
/// at `partial` if that is not null (a last panel with fewer than four channels, its biases
/// padded by the caller). The pass's constants live in 40 bytes of stack: `[sp]` the input,
/// `[sp, #4]` the loop passes, `[sp, #8]` the next panel's sums, `[sp, #12]` the end of the
/// sums, `[sp, #16]` the distance from the sums to the biases, `[sp, #20]` `partial` until it
/// is taken, `[sp, #24]` the last group's four inputs (`last`, two halfwords a word), `[sp,
/// #32]` the address the blocks start at. The weight pointer runs on from one panel to the
/// next (a panel's four rows are one pass). 15 instructions per panel outside the blocks and
/// the loop's branch (2 per sixteen blocks).
///
/// # Safety
///
/// `x` word aligned with `4 * (groups - 1)` readable inputs, `groups >= 1`; `panels` word
/// aligned with `(whole + p) * groups` readable groups, `p` 1 if `partial` is not null, else 0;
/// `bias` with `4 * whole` and `partial` (if not null) with 4 readable biases, word aligned;
/// `sums` with `4 * (whole + p)` writable sums, word aligned.
#[inline(always)]
unsafe fn panels_i8(
    panels: *const GroupI8,
    (groups, x, last): (usize, *const i16, [u32; 2]),
    (bias, partial): (*const i32, *const i32),
    sums: *mut i32,
    whole: usize,
) {
    let end = sums.wrapping_add(4 * whole);
    let distance = (bias as usize).wrapping_sub(sums as usize);
    // `groups - 1` blocks in passes of sixteen, the first entered at block `skip` in 1..=16
    // (16: at the loop's branch, so that no block at all runs for a one-group input).
    let blocks = groups - 1;
    let skip = (blocks.wrapping_neg().wrapping_sub(1) & 15) + 1;
    let passes = (blocks + skip) / 16;
    // SAFETY: per panel: 16 bytes of biases read (`bias + 16p`, then `partial`) and of `sums`
    // written at the panel's sums, then `groups - 1` blocks that read 8 bytes of `x` and one
    // 16-byte group each, and one block that reads the 8 bytes of `last` on the stack and the
    // panel's last group, all within `x` (`4 * (groups - 1)` inputs) and the panel; `whole`
    // panels and the partial one: what the caller guarantees, word aligned, as LDRD, LDM and
    // STM require. The computed branch lands on a block of the loop or past it (the blocks'
    // addresses from their labels, so each block's size is measured, not assumed). The 40 bytes
    // of stack are released before the end; no other memory is written, only the declared
    // registers and the flags.
    unsafe {
        asm!(
            "sub sp, sp, #40",
            "str {x}, [sp]",
            "str {a}, [sp, #8]",
            "str {b}, [sp, #12]",
            "str {t}, [sp, #16]",
            "str r0, [sp, #20]",
            "strd {x01}, {x23}, [sp, #24]",
            // The blocks run sixteen to a pass, the first pass entered at block `skip` (its
            // address from the first block's size; 16 is the loop's branch).
            "str {n}, [sp, #4]",
            "adr {a}, 4f",
            "adr {b}, 5f",
            "sub {b}, {b}, {a}",
            "mla {a}, r1, {b}, {a}",
            "orr {a}, {a}, #1",
            "str {a}, [sp, #32]",
            "ldr {a}, [sp, #8]",
            "ldr {b}, [sp, #12]",
            "cmp {a}, {b}",
            "beq 8f",
            "1:",
            "ldr {a}, [sp, #8]",
            "ldr {b}, [sp, #16]",
            "add {b}, {b}, {a}",
            "ldm {b}, {{r0-r3}}",
            "ldr {x}, [sp]",
            "ldr {n}, [sp, #4]",
            "ldr {t}, [sp, #32]",
            "bx {t}",
            "4:",
            i8_i32_block!("r0", "r1", "r2", "r3"),
            "5:",
            i8_i32_block!("r0", "r1", "r2", "r3"),
            i8_i32_block!("r0", "r1", "r2", "r3"),
            i8_i32_block!("r0", "r1", "r2", "r3"),
            i8_i32_block!("r0", "r1", "r2", "r3"),
            i8_i32_block!("r0", "r1", "r2", "r3"),
            i8_i32_block!("r0", "r1", "r2", "r3"),
            i8_i32_block!("r0", "r1", "r2", "r3"),
            i8_i32_block!("r0", "r1", "r2", "r3"),
            i8_i32_block!("r0", "r1", "r2", "r3"),
            i8_i32_block!("r0", "r1", "r2", "r3"),
            i8_i32_block!("r0", "r1", "r2", "r3"),
            i8_i32_block!("r0", "r1", "r2", "r3"),
            i8_i32_block!("r0", "r1", "r2", "r3"),
            i8_i32_block!("r0", "r1", "r2", "r3"),
            i8_i32_block!("r0", "r1", "r2", "r3"),
            "subs {n}, {n}, #1",
            "bne 4b",
            "6:",
            "add {x}, sp, #24",
            i8_i32_block!("r0", "r1", "r2", "r3"),
            "ldr {a}, [sp, #8]",
            "stm {a}!, {{r0-r3}}",
            "str {a}, [sp, #8]",
            "ldr {b}, [sp, #12]",
            "cmp {a}, {b}",
            "bne 1b",
            // The partial panel, once: its biases' distance, the end one panel on.
            "8:",
            "ldr {t}, [sp, #20]",
            "cmp {t}, #0",
            "beq 9f",
            "sub {t}, {t}, {a}",
            "str {t}, [sp, #16]",
            "add {b}, {a}, #16",
            "str {b}, [sp, #12]",
            "mov {t}, #0",
            "str {t}, [sp, #20]",
            "b 1b",
            "9:",
            "add sp, sp, #40",
            x = inout(reg) x => _,
            w = inout(reg) panels => _,
            n = inout(reg) passes => _,
            a = inout(reg) sums => _,
            b = inout(reg) end => _,
            t = inout(reg) distance => _,
            x01 = inout(reg) last[0] => _,
            x23 = inout(reg) last[1] => _,
            inout("r0") partial => _,
            inout("r1") skip => _,
            out("r2") _,
            out("r3") _,
        );
    }
}

/// One channel of the int8 requantization's loop: the sum `{v}`, the multiplier `{m}` and the
/// shift loaded; for a negative shift (`MVNS` gives `k = -shift - 1 >= 0`) the 64-bit start
/// `2^30 + 2^31 c` with `c = 2^k - [v < 0]`, `SMLAL` of `v * m` onto it and the high word
/// shifted by `k` (12 instructions with the loads); for a shift from 0 up (label `$slow`, back
/// to `$back`), `v << shift` saturated and `(x * m + 2^30) >> 31`. `$tail` stores the value in
/// `{hi}`.
macro_rules! requantize_i8_channel {
    ($tail:expr, $slow:literal, $back:literal) => {
        concat!(
            "ldr {v}, [{src}], #4\n",
            "ldr {m}, [{mp}], #4\n",
            "ldr {k}, [{sh}], #4\n",
            "mvns {k}, {k}\n",
            "bmi ",
            $slow,
            "f\n",
            "lsl {c}, {one}, {k}\n",
            "add {c}, {c}, {v}, asr #31\n",
            "asr {hi}, {c}, #1\n",
            "lsl {c}, {c}, #31\n",
            "orr {c}, {c}, #0x40000000\n",
            "smlal {c}, {hi}, {v}, {m}\n",
            "asr {hi}, {hi}, {k}\n",
            $back,
            ":\n",
            $tail,
        )
    };
}

/// The shift-from-0-up path of [`requantize_i8_channel!`]: `x = v << shift`, saturated to v's
/// sign when it does not shift back, then `(x * m + 2^30) >> 31`, back to label `$back`.
macro_rules! requantize_i8_slow {
    ($slow:literal, $back:literal) => {
        concat!(
            $slow,
            ":\n",
            "mvn {k}, {k}\n",
            "lsl {c}, {v}, {k}\n",
            "asr {hi}, {c}, {k}\n",
            "cmp {hi}, {v}\n",
            "beq 8f\n",
            "asr {c}, {v}, #31\n",
            "eor {c}, {c}, #0x80000000\n",
            "mvn {c}, {c}\n",
            "8:\n",
            "mov {v}, #0x40000000\n",
            "mov {hi}, #0\n",
            "smlal {v}, {hi}, {c}, {m}\n",
            "lsl {hi}, {hi}, #1\n",
            "orr {hi}, {hi}, {v}, lsr #31\n",
            "b ",
            $back,
            "b\n",
        )
    };
}

/// The int8 requantization's loop over `{src} .. {end}`, two channels per pass
/// ([`requantize_i8_channel!`] twice; an odd count enters at the second), `$tail` storing each
/// value.
macro_rules! requantize_i8 {
    ($tail:expr) => {
        concat!(
            "sub {c}, {end}, {src}\n",
            "tst {c}, #4\n",
            "bne 2f\n",
            "1:\n",
            requantize_i8_channel!($tail, "4", "3"),
            "2:\n",
            requantize_i8_channel!($tail, "6", "5"),
            "cmp {src}, {end}\n",
            "bne 1b\n",
            "b 9f\n",
            requantize_i8_slow!("4", "3"),
            requantize_i8_slow!("6", "5"),
            "9:\n",
        )
    };
}

/// [`crate::requantize_i8_in_place`] over `n >= 1` channels: [`requantize_i8!`] with the value
/// stored over its sum (13 instructions per channel with the loop, for a negative shift).
///
/// # Safety
///
/// `values`, `multiplier` and `shift` with `n >= 1` readable elements, `values` writable.
#[inline(always)]
unsafe fn requantize_i8_values(
    values: *mut i32,
    (multiplier, shift): (*const i32, *const i32),
    n: usize,
) {
    // SAFETY: the loop reads value, multiplier and shift `i` and writes value `i` (the 4 bytes
    // before the advanced pointer), for `i < n`: what the caller guarantees. Writes only the
    // declared registers and the flags.
    unsafe {
        asm!(
            requantize_i8!("str {hi}, [{src}, #-4]\n"),
            src = inout(reg) values => _,
            mp = inout(reg) multiplier => _,
            sh = inout(reg) shift => _,
            end = in(reg) values.wrapping_add(n),
            one = in(reg) 1u32,
            v = out(reg) _,
            m = out(reg) _,
            k = out(reg) _,
            c = out(reg) _,
            hi = out(reg) _,
            options(nostack),
        );
    }
}

/// [`crate::requantize_i8_codes`] over `n >= 1` channels: [`requantize_i8!`], then `USAT` to 0
/// and up for ReLU, `QADD` of the zero point, `SSAT` to int8 and `STRH` of the code (16
/// instructions per channel with the loop for a negative shift, 17 with ReLU).
///
/// # Safety
///
/// `sums`, `multiplier` and `shift` with `n >= 1` readable elements, `y` with `n` writable.
#[inline(always)]
unsafe fn requantize_i8_to_codes(
    sums: *const i32,
    (multiplier, shift): (*const i32, *const i32),
    codes: crate::Int8Codes,
    y: *mut i16,
    n: usize,
) {
    let end = sums.wrapping_add(n);
    macro_rules! codes {
        ($relu:expr) => {
            // SAFETY: the loop reads sum, multiplier and shift `i` and writes code `i` of `y`
            // (2 bytes), for `i < n`: what the caller guarantees. Writes only the declared
            // registers and the flags.
            unsafe {
                asm!(
                    requantize_i8!(concat!(
                        $relu,
                        "qadd {hi}, {hi}, {zp}\n",
                        "ssat {hi}, #8, {hi}\n",
                        "strh {hi}, [{dst}], #2\n",
                    )),
                    src = inout(reg) sums => _,
                    mp = inout(reg) multiplier => _,
                    sh = inout(reg) shift => _,
                    dst = inout(reg) y => _,
                    end = in(reg) end,
                    zp = in(reg) codes.zero,
                    one = in(reg) 1u32,
                    v = out(reg) _,
                    m = out(reg) _,
                    k = out(reg) _,
                    c = out(reg) _,
                    hi = out(reg) _,
                    options(nostack),
                );
            }
        };
    }
    if codes.relu {
        codes!("usat {hi}, #31, {hi}\n");
    } else {
        codes!("");
    }
}

/// [`crate::requantize_i8_in_place`] on the Cortex-M4F ([`requantize_i8_values`]).
#[inline]
pub(crate) fn requantize_i8_in_place(values: &mut [i32], multiplier: &[i32], shift: &[i32]) {
    let n = values.len().min(multiplier.len()).min(shift.len());
    if n > 0 {
        // SAFETY: `n` elements of each slice, `values` mutable.
        unsafe {
            requantize_i8_values(
                values.as_mut_ptr(),
                (multiplier.as_ptr(), shift.as_ptr()),
                n,
            )
        };
    }
}

/// [`crate::requantize_i8_codes`] on the Cortex-M4F ([`requantize_i8_to_codes`]).
#[inline]
pub(crate) fn requantize_i8_codes(
    sums: &[i32],
    multiplier: &[i32],
    shift: &[i32],
    codes: crate::Int8Codes,
    y: &mut [i16],
) {
    let n = sums
        .len()
        .min(multiplier.len())
        .min(shift.len())
        .min(y.len());
    if n > 0 {
        let channels = (multiplier.as_ptr(), shift.as_ptr());
        // SAFETY: `n` elements of each slice, `y` mutable.
        unsafe { requantize_i8_to_codes(sums.as_ptr(), channels, codes, y.as_mut_ptr(), n) };
    }
}

/// Rows of [`crate::dense_i8`]'s buffer: the sums of this many output channels at a time (512
/// B of stack, not zeroed).
const CHUNK_I8: usize = 128;

/// A layer's operands for [`panels_i8`]: the panels, the input ([`input_i8`]), the biases,
/// multipliers and shifts of the `n` channels it computes.
#[derive(Clone, Copy)]
struct LayerI8 {
    panels: *const GroupI8,
    input: (usize, *const i16, [u32; 2]),
    bias: *const i32,
    channels: (*const i32, *const i32),
    n: usize,
}

impl LayerI8 {
    /// The layer if [`panels_i8`] takes it: word aligned, every panel of the channels there,
    /// the input past the groups but the last (the last group's inputs may end early); its
    /// channels `min(bias.len(), multiplier.len(), shift.len(), most)`.
    #[inline(always)]
    fn new(
        panels: &[GroupI8],
        groups: usize,
        x: &[i16],
        (bias, [multiplier, shift]): (&[i32], [&[i32]; 2]),
        most: usize,
    ) -> Option<Self> {
        let n = bias.len().min(multiplier.len()).min(shift.len()).min(most);
        let fits = groups > 0
            && x.len() > 4 * (groups - 1)
            && panels.len() >= n.div_ceil(4) * groups
            && word_aligned(x.as_ptr())
            && word_aligned(panels.as_ptr());
        fits.then(|| Self {
            panels: panels.as_ptr(),
            input: input_i8(groups, x),
            bias: bias.as_ptr(),
            channels: (multiplier.as_ptr(), shift.as_ptr()),
            n,
        })
    }

    /// The sums of channels `first .. first + rows` (`rows <= CHUNK_I8`, `first` a multiple
    /// of 4 and `first + rows <= n`) in `buf` by [`panels_i8`], the last panel's missing rows
    /// (zero biases) too.
    #[inline(always)]
    fn sums(&self, first: usize, rows: usize, buf: &mut [core::mem::MaybeUninit<i32>; CHUNK_I8]) {
        let whole = rows / 4;
        let bias = self.bias.wrapping_add(first);
        let mut padded = [0i32; 4];
        let partial = if rows % 4 == 0 {
            core::ptr::null()
        } else {
            for (r, p) in padded.iter_mut().enumerate().take(rows % 4) {
                // SAFETY: bias `first + 4 * whole + r < first + rows <= n` is readable.
                *p = unsafe { *bias.wrapping_add(4 * whole + r) };
            }
            padded.as_ptr()
        };
        let panels = self.panels.wrapping_add(first / 4 * self.input.0);
        // SAFETY: `new` checked the input, and that the panels of all `n` channels are there;
        // `4 * whole` biases from `first` are readable, `padded` has 4; `buf` has `CHUNK_I8 >=
        // rows.next_multiple_of(4)` sums (`CHUNK_I8` a multiple of 4).
        unsafe {
            panels_i8(
                panels,
                self.input,
                (bias, partial),
                buf.as_mut_ptr().cast(),
                whole,
            )
        };
    }
}

/// The input as [`panels_i8`] takes it: `groups`, the input, and the last group's four inputs
/// (0 past the end of `x`) as two words of two halfwords.
#[inline(always)]
fn input_i8(groups: usize, x: &[i16]) -> (usize, *const i16, [u32; 2]) {
    let at = 4 * (groups - 1);
    let words = match x.get(at..at + 4) {
        Some(&[a, b, c, d]) => [(a, b), (c, d)],
        _ => {
            let code = |j: usize| x.get(at + j).copied().unwrap_or(0);
            [(code(0), code(1)), (code(2), code(3))]
        }
    };
    let word = |(low, high): (i16, i16)| u32::from(low as u16) | u32::from(high as u16) << 16;
    (groups, x.as_ptr(), words.map(word))
}

/// [`crate::dense_i8`] on the Cortex-M4F: each chunk's sums ([`LayerI8::sums`]) in a buffer of
/// [`CHUNK_I8`] rows left uninitialized, requantized in place ([`requantize_i8_values`]);
/// `false` (nothing done) if the operands do not suit the asm.
#[inline(always)]
pub(crate) fn dense_i8(
    panels: &[GroupI8],
    groups: usize,
    x: &[i16],
    channels: (&[i32], [&[i32]; 2]),
    mut out: impl FnMut(&[i32]),
) -> bool {
    let Some(layer) = LayerI8::new(panels, groups, x, channels, usize::MAX) else {
        return false;
    };
    let mut buf = [core::mem::MaybeUninit::<i32>::uninit(); CHUNK_I8];
    let mut first = 0;
    while first < layer.n {
        let rows = (layer.n - first).min(CHUNK_I8);
        layer.sums(first, rows, &mut buf);
        let (multiplier, shift) = layer.channels;
        let channels = (multiplier.wrapping_add(first), shift.wrapping_add(first));
        let values = buf.as_mut_ptr().cast::<i32>();
        // SAFETY: `sums` wrote rows `0 .. rows` of `buf`; channels `first .. first + rows` of
        // the multipliers and shifts are within `n`.
        let values = unsafe {
            requantize_i8_values(values, channels, rows);
            core::slice::from_raw_parts(values, rows)
        };
        out(values);
        first += rows;
    }
    true
}

/// [`crate::dense_i8_codes`] on the Cortex-M4F: each chunk's sums ([`LayerI8::sums`]) to codes
/// ([`requantize_i8_to_codes`]); `false` (nothing done) if the operands do not suit the asm.
#[inline(always)]
pub(crate) fn dense_i8_codes(
    panels: &[GroupI8],
    groups: usize,
    x: &[i16],
    channels: (&[i32], [&[i32]; 2]),
    codes: crate::Int8Codes,
    y: &mut [i16],
) -> bool {
    let Some(layer) = LayerI8::new(panels, groups, x, channels, y.len()) else {
        return false;
    };
    let mut buf = [core::mem::MaybeUninit::<i32>::uninit(); CHUNK_I8];
    let mut first = 0;
    while first < layer.n {
        let rows = (layer.n - first).min(CHUNK_I8);
        layer.sums(first, rows, &mut buf);
        let (multiplier, shift) = layer.channels;
        let channels = (multiplier.wrapping_add(first), shift.wrapping_add(first));
        let y = y.as_mut_ptr().wrapping_add(first);
        // SAFETY: `sums` wrote rows `0 .. rows` of `buf`; channels `first .. first + rows` of
        // the multipliers, shifts and `y` are within `n <= y.len()`.
        unsafe { requantize_i8_to_codes(buf.as_ptr().cast(), channels, codes, y, rows) };
        first += rows;
    }
    true
}
