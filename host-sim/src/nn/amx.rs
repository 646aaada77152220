//! bf16 matrix products on Intel AMX (`TDPBF16PS`), for training with `--precision bf16`.
//!
//! Both operands are rounded to bfloat16 (8 bits of mantissa, f32's exponent range; round to
//! nearest even) and the tile unit sums the exact products in f32, as PyTorch's bf16 autocast
//! does on this hardware. On this CPU the tile unit multiplies about 15 times faster than the
//! AVX-512 FMA units multiply f32 (docs/performance.md, "bf16 products").
//!
//! The product `C = op(A) op(B)` is computed in 32 x 32 blocks of `C` (2 x 2 tiles of 16 x 16
//! f32), the operands first packed into tile order: `A` as 16-row x 32-column bf16 tiles, `B` in
//! the pair-interleaved ("VNNI") layout the instruction reads, both padded with zeros to whole
//! blocks. The packing buffers are per thread and grow once; a product does not allocate after
//! the first of its size. The result depends only on the inputs and shapes: the same bytes on
//! every run.
#![allow(unsafe_code)]

use std::arch::x86_64::*;
use std::cell::RefCell;

use super::gemm::Op;

/// Rows of a tile, and bf16 values per tile row (64 bytes).
const ROWS: usize = 16;
const TILE_K: usize = 32;
/// Side of the block of `C` one kernel call computes (2 x 2 tiles).
const BLOCK: usize = 32;
/// bf16 values in one tile (1 KiB).
const TILE: usize = ROWS * TILE_K;

/// Whether this CPU and OS can run the tile instructions (checked once per process; asks Linux
/// for permission to use the tile registers the first time).
pub fn available() -> bool {
    use std::sync::OnceLock;
    static OK: OnceLock<bool> = OnceLock::new();
    *OK.get_or_init(detect)
}

#[cfg(all(target_arch = "x86_64", target_os = "linux"))]
fn detect() -> bool {
    // CPUID leaf 7, sub-leaf 0: EDX bit 22 = AMX-BF16, bit 24 = AMX-TILE.
    let leaf = std::arch::x86_64::__cpuid_count(7, 0);
    let has = leaf.edx & (1 << 22) != 0
        && leaf.edx & (1 << 24) != 0
        && is_x86_feature_detected!("avx512f")
        && is_x86_feature_detected!("avx512bw")
        && is_x86_feature_detected!("avx512bf16");
    // arch_prctl(ARCH_REQ_XCOMP_PERM, XFEATURE_XTILEDATA): Linux enables the 8 KiB tile state
    // for this process only on request.
    const ARCH_REQ_XCOMP_PERM: libc::c_long = 0x1023;
    const XFEATURE_XTILEDATA: libc::c_long = 18;
    // SAFETY: arch_prctl with these arguments only changes which register state the kernel
    // saves for this process; it reads and writes no memory of ours.
    has && unsafe {
        libc::syscall(
            libc::SYS_arch_prctl,
            ARCH_REQ_XCOMP_PERM,
            XFEATURE_XTILEDATA,
        )
    } == 0
}

#[cfg(not(all(target_arch = "x86_64", target_os = "linux")))]
fn detect() -> bool {
    false
}

fn round_up(x: usize, to: usize) -> usize {
    x.div_ceil(to) * to
}

/// Lanes `0..len` of a 16-lane mask.
fn lanes(len: usize) -> u16 {
    if len >= 16 {
        u16::MAX
    } else {
        (1u16 << len) - 1
    }
}

/// 16 values of `x` from `base + t * stride` (`t` in lanes `0..len`, zeros beyond): one load
/// when `stride` is 1, else a gather.
///
/// # Safety
/// Every `base + t * stride` for `t < len` must be a readable f32; AVX-512F must be present.
#[target_feature(enable = "avx512f")]
unsafe fn load16(base: *const f32, stride: usize, len: usize) -> __m512 {
    let mask = lanes(len);
    // SAFETY: masked-off lanes read no memory; the others are readable per the contract.
    unsafe {
        if stride == 1 {
            _mm512_maskz_loadu_ps(mask, base)
        } else {
            let step = _mm512_set1_epi32(stride as i32);
            let offsets = _mm512_mullo_epi32(
                _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15),
                step,
            );
            _mm512_mask_i32gather_ps::<4>(_mm512_setzero_ps(), mask, offsets, base)
        }
    }
}

/// Packs `op(A)` (`m x k`, element `(i, p)` at `a[i * rs + p * cs]`) into 16 x 32 tiles: tile
/// `(i / 16, p / 32)` at index `(i / 16) * kt + p / 32`, `kt = kp / 32`; `mp`, `kp` are the
/// padded sizes, the padding zeros.
///
/// # Safety
/// `a` must hold every element of `op(A)`; `out` must hold `mp * kp` values; AVX-512F, BW and
/// BF16 must be present.
#[allow(clippy::too_many_arguments)]
#[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
unsafe fn pack_a(
    m: usize,
    k: usize,
    a: &[f32],
    rs: usize,
    cs: usize,
    mp: usize,
    kp: usize,
    out: &mut [u16],
) {
    let kt = kp / TILE_K;
    for it in 0..mp / ROWS {
        for kb in 0..kt {
            let p0 = kb * TILE_K;
            let tile = &mut out[(it * kt + kb) * TILE..][..TILE];
            for (r, row) in tile.chunks_exact_mut(TILE_K).enumerate() {
                let i = it * ROWS + r;
                // SAFETY: the loads read (i, p) for i < m, p < k only; the store writes the 32
                // values of `row`.
                unsafe {
                    let v = if i < m && p0 < k {
                        let base = a.as_ptr().add(i * rs + p0 * cs);
                        let lo = load16(base, cs, k - p0);
                        let hi = if p0 + 16 < k {
                            load16(base.add(16 * cs), cs, k - p0 - 16)
                        } else {
                            _mm512_setzero_ps()
                        };
                        std::mem::transmute::<__m512bh, __m512i>(_mm512_cvtne2ps_pbh(hi, lo))
                    } else {
                        _mm512_setzero_si512()
                    };
                    _mm512_storeu_si512(row.as_mut_ptr().cast(), v);
                }
            }
        }
    }
}

/// Packs `op(B)` (`k x n`, element `(p, j)` at `b[p * rs + j * cs]`) into pair-interleaved
/// tiles: tile `(p / 32, j / 16)` at index `(j / 16) * kt + p / 32`, its row `q` holding
/// `(B[2q][j], B[2q + 1][j])` for the tile's 16 columns; padding zeros.
///
/// # Safety
/// As [`pack_a`], for `op(B)` and `kp * np` values.
#[allow(clippy::too_many_arguments)]
#[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
unsafe fn pack_b(
    k: usize,
    n: usize,
    b: &[f32],
    rs: usize,
    cs: usize,
    kp: usize,
    np: usize,
    out: &mut [u16],
) {
    let kt = kp / TILE_K;
    // Lanes 0-15 hold row 2q, lanes 16-31 row 2q + 1: interleave them.
    let zip = _mm512_set_epi16(
        31, 15, 30, 14, 29, 13, 28, 12, 27, 11, 26, 10, 25, 9, 24, 8, 23, 7, 22, 6, 21, 5, 20, 4,
        19, 3, 18, 2, 17, 1, 16, 0,
    );
    for jt in 0..np / ROWS {
        let j0 = jt * ROWS;
        let cols = n.saturating_sub(j0);
        for kb in 0..kt {
            let tile = &mut out[(jt * kt + kb) * TILE..][..TILE];
            for (q, row) in tile.chunks_exact_mut(TILE_K).enumerate() {
                let p = kb * TILE_K + 2 * q;
                // SAFETY: the loads read (p, j) and (p + 1, j) for p < k, j < n only; the
                // store writes the 32 values of `row`.
                unsafe {
                    let v = if cols > 0 && p < k {
                        let base = b.as_ptr().add(p * rs + j0 * cs);
                        let even = load16(base, cs, cols);
                        let odd = if p + 1 < k {
                            load16(base.add(rs), cs, cols)
                        } else {
                            _mm512_setzero_ps()
                        };
                        let pair = std::mem::transmute::<__m512bh, __m512i>(_mm512_cvtne2ps_pbh(
                            odd, even,
                        ));
                        _mm512_permutexvar_epi16(zip, pair)
                    } else {
                        _mm512_setzero_si512()
                    };
                    _mm512_storeu_si512(row.as_mut_ptr().cast(), v);
                }
            }
        }
    }
}

/// The tile configuration of palette 1: tiles 0-7 all 16 rows x 64 bytes.
#[repr(C, align(64))]
struct TileConfig([u8; 64]);

impl TileConfig {
    fn new() -> Self {
        let mut c = [0u8; 64];
        c[0] = 1; // palette
        for t in 0..8 {
            c[16 + 2 * t..18 + 2 * t].copy_from_slice(&64u16.to_le_bytes());
            c[48 + t] = ROWS as u8;
        }
        Self(c)
    }
}

/// One 32 x 32 block of `C` over `kt` tile steps: `a0`/`a1` the packed tiles of its two block
/// rows, `b0`/`b1` of its two block columns (consecutive tiles 1 KiB apart). The block is at `c`
/// (row-major, `ldc` f32 between rows): summed onto it when `load`, else overwritten.
///
/// # Safety
/// The tile configuration of [`TileConfig::new`] must be loaded on this thread; `a0`, `a1`,
/// `b0`, `b1` must each point to `kt >= 1` readable tiles and `c` to 32 rows of 32 readable and
/// writable f32, `ldc` apart.
#[allow(clippy::too_many_arguments)]
unsafe fn block(
    a0: *const u16,
    a1: *const u16,
    b0: *const u16,
    b1: *const u16,
    kt: usize,
    c: *mut f32,
    ldc: usize,
    load: bool,
) {
    let cs = ldc * 4;
    // SAFETY: per the function's contract; the tile registers are not used by compiled code
    // (no AMX target feature is enabled), so they carry nothing between asm blocks.
    unsafe {
        let (c1, c2) = (c.add(16), c.add(16 * ldc));
        let c3 = c2.add(16);
        if load {
            std::arch::asm!(
                "tileloadd tmm0, [{c} + {cs}*1]",
                "tileloadd tmm1, [{c1} + {cs}*1]",
                "tileloadd tmm2, [{c2} + {cs}*1]",
                "tileloadd tmm3, [{c3} + {cs}*1]",
                c = in(reg) c, c1 = in(reg) c1, c2 = in(reg) c2, c3 = in(reg) c3,
                cs = in(reg) cs,
                options(nostack, readonly),
            );
        } else {
            std::arch::asm!(
                "tilezero tmm0",
                "tilezero tmm1",
                "tilezero tmm2",
                "tilezero tmm3",
                options(nostack, nomem),
            );
        }
        std::arch::asm!(
            "2:",
            "tileloadd tmm4, [{a0} + {s}*1]",
            "tileloadd tmm5, [{a1} + {s}*1]",
            "tileloadd tmm6, [{b0} + {s}*1]",
            "tileloadd tmm7, [{b1} + {s}*1]",
            "tdpbf16ps tmm0, tmm4, tmm6",
            "tdpbf16ps tmm1, tmm4, tmm7",
            "tdpbf16ps tmm2, tmm5, tmm6",
            "tdpbf16ps tmm3, tmm5, tmm7",
            "add {a0}, 1024",
            "add {a1}, 1024",
            "add {b0}, 1024",
            "add {b1}, 1024",
            "dec {kt}",
            "jnz 2b",
            "tilestored [{c} + {cs}*1], tmm0",
            "tilestored [{c1} + {cs}*1], tmm1",
            "tilestored [{c2} + {cs}*1], tmm2",
            "tilestored [{c3} + {cs}*1], tmm3",
            a0 = inout(reg) a0 => _,
            a1 = inout(reg) a1 => _,
            b0 = inout(reg) b0 => _,
            b1 = inout(reg) b1 => _,
            kt = inout(reg) kt => _,
            s = in(reg) 64usize,
            c = in(reg) c, c1 = in(reg) c1, c2 = in(reg) c2, c3 = in(reg) c3,
            cs = in(reg) cs,
            options(nostack),
        );
    }
}

thread_local! {
    static PACKED: RefCell<(Vec<u16>, Vec<u16>)> = const { RefCell::new((Vec::new(), Vec::new())) };
}

/// `C <- op(A) op(B) + (accumulate ? C : 0)` with bf16 operands and f32 sums; arguments and
/// panics as [`super::gemm::matmul`]; `m`, `k`, `n` must be positive. Panics if [`available`]
/// is false.
#[allow(clippy::too_many_arguments)]
pub fn matmul_bf16(
    op_a: Op,
    op_b: Op,
    m: usize,
    k: usize,
    n: usize,
    a: &[f32],
    lda: usize,
    b: &[f32],
    ldb: usize,
    c: &mut [f32],
    ldc: usize,
    accumulate: bool,
) {
    assert!(available(), "bf16 products need a CPU with AMX-BF16");
    assert!(m > 0 && k > 0 && n > 0, "empty product");
    // The gathers index 16 rows or columns with i32 offsets.
    assert!(
        lda.max(ldb) <= i32::MAX as usize / 16,
        "leading dimension too large"
    );
    let (a_rs, a_cs, b_rs, b_cs) = super::gemm::check(op_a, op_b, m, k, n, a, lda, b, ldb, c, ldc);
    let (mp, kp, np) = (round_up(m, BLOCK), round_up(k, TILE_K), round_up(n, BLOCK));
    let kt = kp / TILE_K;
    PACKED.with(|cell| {
        let (pa, pb) = &mut *cell.borrow_mut();
        if pa.len() < mp * kp {
            pa.resize(mp * kp, 0);
        }
        if pb.len() < kp * np {
            pb.resize(kp * np, 0);
        }
        // SAFETY: `available` checked the instruction sets; `check` put every
        // element of op(A) and op(B) inside `a` and `b`; the buffers were sized above.
        unsafe {
            pack_a(m, k, a, a_rs, a_cs, mp, kp, pa);
            pack_b(k, n, b, b_rs, b_cs, kp, np, pb);
        }
        let config = TileConfig::new();
        // SAFETY: `config` is a valid palette-1 configuration (64 bytes, aligned).
        unsafe { std::arch::asm!("ldtilecfg [{}]", in(reg) config.0.as_ptr(), options(nostack)) };
        // Blocks reaching past `C`'s edge go through `edge` (32 x 32), as whole blocks would.
        let mut edge = [0f32; BLOCK * BLOCK];
        for jb in (0..np).step_by(BLOCK) {
            let b0 = pb[(jb / ROWS) * kt * TILE..].as_ptr();
            let b1 = pb[(jb / ROWS + 1) * kt * TILE..].as_ptr();
            let cols = BLOCK.min(n - jb);
            for ib in (0..mp).step_by(BLOCK) {
                let a0 = pa[(ib / ROWS) * kt * TILE..].as_ptr();
                let a1 = pa[(ib / ROWS + 1) * kt * TILE..].as_ptr();
                let rows = BLOCK.min(m - ib);
                if rows == BLOCK && cols == BLOCK {
                    // SAFETY: the configuration is loaded above; each packed pointer starts a
                    // run of `kt` tiles inside its buffer (`mp / 16` block rows, `np / 16`
                    // block columns of `kt` tiles each); rows ib..ib + 32 and columns
                    // jb..jb + 32 of `C` lie inside `c` (`check`), which is borrowed mutably.
                    unsafe {
                        let at = c.as_mut_ptr().add(ib * ldc + jb);
                        block(a0, a1, b0, b1, kt, at, ldc, accumulate);
                    }
                    continue;
                }
                for r in 0..BLOCK {
                    let e = &mut edge[r * BLOCK..(r + 1) * BLOCK];
                    e.fill(0.0);
                    if accumulate && r < rows {
                        e[..cols].copy_from_slice(&c[(ib + r) * ldc + jb..][..cols]);
                    }
                }
                // SAFETY: as above, with `edge` (32 x 32) as the block.
                unsafe { block(a0, a1, b0, b1, kt, edge.as_mut_ptr(), BLOCK, accumulate) };
                for r in 0..rows {
                    c[(ib + r) * ldc + jb..][..cols].copy_from_slice(&edge[r * BLOCK..][..cols]);
                }
            }
        }
        // SAFETY: returns the tile registers to their initial state.
        unsafe { std::arch::asm!("tilerelease", options(nostack)) };
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The test's reference: `x` rounded to bfloat16 as the packing instruction
    /// (`VCVTNE2PS2BF16`) rounds it: to nearest even, subnormal inputs to zero, NaN stays NaN.
    fn bf16(x: f32) -> u16 {
        let b = x.to_bits();
        if x.is_nan() {
            return ((b >> 16) | 0x40) as u16;
        }
        if x.is_subnormal() {
            return ((b >> 16) & 0x8000) as u16;
        }
        ((b + 0x7fff + ((b >> 16) & 1)) >> 16) as u16
    }

    /// The f32 value of a bfloat16.
    fn f32_of(h: u16) -> f32 {
        f32::from_bits((h as u32) << 16)
    }

    #[test]
    fn rounding_to_bf16_is_to_nearest_even() {
        assert_eq!(bf16(1.0), 0x3f80);
        // 1 + 2^-8 is halfway between 1 and 1 + 2^-7: ties go to the even 1.0.
        assert_eq!(bf16(1.0 + 1.0 / 256.0), 0x3f80);
        assert_eq!(bf16(1.0 + 3.0 / 256.0), 0x3f82);
        assert_eq!(bf16(-2.0), 0xc000);
        assert!(f32_of(bf16(f32::NAN)).is_nan());
        assert_eq!(bf16(f32::MAX), 0x7f80);
    }

    /// The product of the bf16-rounded operands, summed in f64.
    #[allow(clippy::too_many_arguments)]
    fn reference(
        op_a: Op,
        op_b: Op,
        m: usize,
        k: usize,
        n: usize,
        a: &[f32],
        b: &[f32],
    ) -> Vec<f64> {
        let at = |i: usize, p: usize| match op_a {
            Op::N => a[i * k + p],
            Op::T => a[p * m + i],
        };
        let bt = |p: usize, j: usize| match op_b {
            Op::N => b[p * n + j],
            Op::T => b[j * k + p],
        };
        let r = |x: f32| f32_of(bf16(x)) as f64;
        let mut c = vec![0.0; m * n];
        for i in 0..m {
            for j in 0..n {
                c[i * n + j] = (0..k).map(|p| r(at(i, p)) * r(bt(p, j))).sum();
            }
        }
        c
    }

    #[test]
    fn every_transpose_combination_matches_the_bf16_reference() {
        if !available() {
            eprintln!("no AMX-BF16 on this CPU: nothing to check");
            return;
        }
        for &(m, k, n) in &[(5, 7, 3), (33, 70, 47), (64, 32, 32), (100, 45, 17)] {
            let a: Vec<f32> = (0..m * k).map(|i| (i as f32 * 0.37).sin()).collect();
            let b: Vec<f32> = (0..k * n).map(|i| (i as f32 * 0.11).cos()).collect();
            for op_a in [Op::N, Op::T] {
                for op_b in [Op::N, Op::T] {
                    let lda = if op_a == Op::N { k } else { m };
                    let ldb = if op_b == Op::N { n } else { k };
                    let want = reference(op_a, op_b, m, k, n, &a, &b);
                    let mut c = vec![0.5; m * n];
                    matmul_bf16(op_a, op_b, m, k, n, &a, lda, &b, ldb, &mut c, n, true);
                    for (got, want) in c.iter().zip(&want) {
                        // f32 sums of exact products: within k f32 roundings of the f64 sum.
                        let tol = 1e-6 * k as f64;
                        assert!(
                            (*got as f64 - 0.5 - want).abs() <= tol,
                            "{op_a:?}{op_b:?} {m}x{k}x{n}: {got} vs {}",
                            want + 0.5
                        );
                    }
                }
            }
        }
    }
}
