//! The bf16 tile products on a CPU architecture without AMX: never available (see `amx.rs`, the
//! x86-64 implementation).

use super::gemm::Op;

/// Always false here: `--precision bf16` is refused.
pub fn available() -> bool {
    false
}

/// Never called here ([`available`] is false); panics like the x86-64 version without AMX.
#[allow(clippy::too_many_arguments)]
pub fn matmul_bf16(
    _op_a: Op,
    _op_b: Op,
    _m: usize,
    _k: usize,
    _n: usize,
    _a: &[f32],
    _lda: usize,
    _b: &[f32],
    _ldb: usize,
    _c: &mut [f32],
    _ldc: usize,
    _accumulate: bool,
) {
    panic!("bf16 products need a CPU with AMX-BF16");
}
