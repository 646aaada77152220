//! The one matrix product every layer uses, over the `gemm` crate (its AVX-512 kernels when the
//! CPU has them, else AVX2+FMA, chosen at run time: [`crate::machine::f32_kernel`]; see
//! docs/performance.md for the measurement behind the choice).
//!
//! All matrices are row-major with a leading dimension (`ld`: elements between the starts of two
//! rows), as in row-major BLAS. The call is single-threaded, so its result depends only on the
//! shapes and the inputs: the same bytes on every run on one machine. [`matmul_in`] sends the
//! large products to the AMX tile unit instead when training asks for bf16 products.

use serde::{Deserialize, Serialize};

/// The arithmetic of the large products of training.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Precision {
    /// f32 operands and sums (the `gemm` crate's AVX-512 or AVX2 FMA kernels, as the CPU has).
    #[default]
    F32,
    /// Operands rounded to bfloat16, sums in f32, on the AMX tile unit (Intel Xeon 4th
    /// generation or later): for products whose three sizes are all at least 16 (the
    /// hidden-to-hidden layers); the rest stay f32.
    Bf16,
}

impl Precision {
    /// Whether this machine can compute in this precision; the error says what bf16 needs.
    pub fn check_available(self) -> Result<(), Unavailable> {
        if self == Precision::Bf16 && !super::amx::available() {
            return Err(Unavailable);
        }
        Ok(())
    }
}

/// This machine cannot compute in bf16 ([`Precision::check_available`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error(
    "precision bf16 needs a CPU with AMX-BF16 and AVX512-BF16 (Intel Xeon Sapphire Rapids or \
     later) and a Linux that grants the tile registers; this machine has not: use precision f32"
)]
pub struct Unavailable;

impl From<Unavailable> for crate::bounds::OptionError {
    /// The option `precision = bf16`, refused on this machine.
    fn from(reason: Unavailable) -> Self {
        Self::new("precision", "bf16", reason.to_string())
    }
}

/// Smallest `m`, `k` and `n` a product needs to go to the tile unit under [`Precision::Bf16`]:
/// narrower ones (a layer with the observation or action as input, the critic's one output)
/// would be mostly padding, and stay f32.
pub const BF16_MIN_SIZE: usize = 16;

/// [`matmul`] in the given precision (see [`Precision::Bf16`] for which products it affects).
#[allow(clippy::too_many_arguments)]
pub fn matmul_in(
    precision: Precision,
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
    if precision == Precision::Bf16 && m.min(k).min(n) >= BF16_MIN_SIZE {
        super::amx::matmul_bf16(op_a, op_b, m, k, n, a, lda, b, ldb, c, ldc, accumulate);
    } else {
        matmul(op_a, op_b, m, k, n, a, lda, b, ldb, c, ldc, accumulate);
    }
}

/// Whether an operand is used as stored or transposed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Op {
    /// Use the matrix as stored.
    N,
    /// Use its transpose.
    T,
}

/// `C <- op(A) op(B) + (accumulate ? C : 0)`, with `C` of `m x n`, `op(A)` of `m x k` and
/// `op(B)` of `k x n`, all row-major with leading dimensions `lda`, `ldb`, `ldc`.
///
/// Panics if a slice is too short for its shape: shapes come from the network's own layout, so a
/// short slice is a bug here, never bad input.
#[allow(clippy::too_many_arguments)]
pub fn matmul(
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
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            for row in 0..m {
                c[row * ldc..row * ldc + n].fill(0.0);
            }
        }
        return;
    }
    let (a_rs, a_cs, b_rs, b_cs) = check(op_a, op_b, m, k, n, a, lda, b, ldb, c, ldc);
    // SAFETY: `check` asserts that every element the product reads (A: m x k through
    // strides (a_rs, a_cs), B: k x n through (b_rs, b_cs)) and writes (C: m x n through (ldc, 1))
    // lies inside its slice; `c` is borrowed mutably, so it cannot alias `a` or `b`. The `gemm`
    // crate takes column stride before row stride, and computes
    // dst = alpha dst + beta lhs rhs, reading dst only when `read_dst` is true.
    #[allow(unsafe_code)]
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            1,
            ldc as isize,
            accumulate,
            a.as_ptr(),
            a_cs as isize,
            a_rs as isize,
            b.as_ptr(),
            b_cs as isize,
            b_rs as isize,
            1.0f32,
            1.0f32,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// Checks that every element a product of these shapes reads or writes lies inside its slice
/// (`m`, `k`, `n` all positive); returns the (row, column) strides of `op(A)` and `op(B)`.
#[allow(clippy::too_many_arguments)]
pub(super) fn check(
    op_a: Op,
    op_b: Op,
    m: usize,
    k: usize,
    n: usize,
    a: &[f32],
    lda: usize,
    b: &[f32],
    ldb: usize,
    c: &[f32],
    ldc: usize,
) -> (usize, usize, usize, usize) {
    // Stored shapes (rows x cols) of A and B, and their (row stride, column stride) once `op`
    // is applied.
    let (a_rows, a_cols, a_rs, a_cs) = match op_a {
        Op::N => (m, k, lda, 1),
        Op::T => (k, m, 1, lda),
    };
    let (b_rows, b_cols, b_rs, b_cs) = match op_b {
        Op::N => (k, n, ldb, 1),
        Op::T => (n, k, 1, ldb),
    };
    let (a_ld_ok, b_ld_ok) = match (op_a, op_b) {
        (Op::N, Op::N) => (lda >= k, ldb >= n),
        (Op::N, Op::T) => (lda >= k, ldb >= k),
        (Op::T, Op::N) => (lda >= m, ldb >= n),
        (Op::T, Op::T) => (lda >= m, ldb >= k),
    };
    assert!(
        a_ld_ok && b_ld_ok && ldc >= n,
        "leading dimension too small"
    );
    assert!(a.len() >= (a_rows - 1) * lda + a_cols, "A is too short");
    assert!(b.len() >= (b_rows - 1) * ldb + b_cols, "B is too short");
    assert!(c.len() >= (m - 1) * ldc + n, "C is too short");
    (a_rs, a_cs, b_rs, b_cs)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(op_a: Op, op_b: Op, m: usize, k: usize, n: usize, a: &[f32], b: &[f32]) -> Vec<f32> {
        let at = |i: usize, p: usize| match op_a {
            Op::N => a[i * k + p],
            Op::T => a[p * m + i],
        };
        let bt = |p: usize, j: usize| match op_b {
            Op::N => b[p * n + j],
            Op::T => b[j * k + p],
        };
        let mut c = vec![0.0; m * n];
        for i in 0..m {
            for j in 0..n {
                c[i * n + j] = (0..k).map(|p| at(i, p) * bt(p, j)).sum();
            }
        }
        c
    }

    #[test]
    fn every_transpose_combination_matches_the_naive_product() {
        let (m, k, n) = (5, 7, 3);
        let a: Vec<f32> = (0..m * k).map(|i| (i as f32 * 0.37).sin()).collect();
        let b: Vec<f32> = (0..k * n).map(|i| (i as f32 * 0.11).cos()).collect();
        for op_a in [Op::N, Op::T] {
            for op_b in [Op::N, Op::T] {
                let lda = if op_a == Op::N { k } else { m };
                let ldb = if op_b == Op::N { n } else { k };
                let mut c = vec![1.0; m * n];
                matmul(op_a, op_b, m, k, n, &a, lda, &b, ldb, &mut c, n, false);
                let want = naive(op_a, op_b, m, k, n, &a, &b);
                for (x, y) in c.iter().zip(&want) {
                    assert!((x - y).abs() < 1e-5, "{op_a:?}{op_b:?}: {x} vs {y}");
                }
                matmul(op_a, op_b, m, k, n, &a, lda, &b, ldb, &mut c, n, true);
                for (x, y) in c.iter().zip(&want) {
                    assert!((x - 2.0 * y).abs() < 1e-5, "accumulate");
                }
            }
        }
    }

    #[test]
    fn leading_dimensions_select_submatrices() {
        // A is the left 2 columns of a 3 x 4 matrix; C is written into a 3 x 5 buffer.
        let a = [1.0, 2.0, 9.0, 9.0, 3.0, 4.0, 9.0, 9.0, 5.0, 6.0, 9.0, 9.0];
        let b = [1.0, 0.0, 0.0, 1.0];
        let mut c = [0.0f32; 15];
        matmul(Op::N, Op::N, 3, 2, 2, &a, 4, &b, 2, &mut c, 5, false);
        assert_eq!(&c[0..2], &[1.0, 2.0]);
        assert_eq!(&c[5..7], &[3.0, 4.0]);
        assert_eq!(&c[10..12], &[5.0, 6.0]);
        assert_eq!(c[2], 0.0);
    }
}
