//! The GEMM candidates on the training engine's layer shapes (release:
//! `cargo bench --bench gemm --features gemm-candidates`; without the feature only the chosen
//! `gemm` crate runs). Each shape is one product of a layer's forward or backward pass,
//! single-threaded, row-major; the throughput is in FLOP (2 per multiply-accumulate).
#![allow(unsafe_code)]

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rlfc_host_sim::nn::gemm::{Op, matmul};

/// `(name, m, k, n)`: `C[m x n] = A[m x k] B[k x n]`.
const SHAPES: &[(&str, usize, usize, usize)] = &[
    ("fwd b256 400->300", 256, 400, 300),
    ("fwd b256 4->400", 256, 4, 400),
    ("dW 400x300 over b256", 400, 256, 300),
    ("dX b256 300->400", 256, 300, 400),
    ("fwd b100 64->64", 100, 64, 64),
    ("fwd b128 64->64", 128, 64, 64),
    ("fwd b1 400->300 (act)", 1, 400, 300),
];

fn data(len: usize, salt: usize) -> Vec<f32> {
    (0..len)
        .map(|i| (((i * 31 + salt) % 17) as f32 - 8.0) * 0.05)
        .collect()
}

fn candidates(c: &mut Criterion) {
    let mut group = c.benchmark_group("gemm");
    for &(name, m, k, n) in SHAPES {
        let (a, b) = (data(m * k, 1), data(k * n, 2));
        let mut out = vec![0.0f32; m * n];
        group.throughput(Throughput::Elements((2 * m * k * n) as u64));
        group.bench_function(format!("gemm {name}"), |bench| {
            bench.iter(|| {
                matmul(Op::N, Op::N, m, k, n, &a, k, &b, n, &mut out, n, false);
                black_box(out[0])
            })
        });
        #[cfg(feature = "gemm-candidates")]
        {
            group.bench_function(format!("matrixmultiply {name}"), |bench| {
                bench.iter(|| {
                    // SAFETY: a is m x k, b is k x n, out is m x n, all row-major and in bounds.
                    unsafe {
                        matrixmultiply::sgemm(
                            m,
                            k,
                            n,
                            1.0,
                            a.as_ptr(),
                            k as isize,
                            1,
                            b.as_ptr(),
                            n as isize,
                            1,
                            0.0,
                            out.as_mut_ptr(),
                            n as isize,
                            1,
                        )
                    };
                    black_box(out[0])
                })
            });
            group.bench_function(format!("faer {name}"), |bench| {
                let fa = faer::MatRef::from_row_major_slice(&a, m, k);
                let fb = faer::MatRef::from_row_major_slice(&b, k, n);
                let mut fc = faer::Mat::<f32>::zeros(m, n);
                bench.iter(|| {
                    faer::linalg::matmul::matmul(
                        fc.as_mut(),
                        faer::Accum::Replace,
                        fa,
                        fb,
                        1.0f32,
                        faer::Par::Seq,
                    );
                    black_box(fc[(0, 0)])
                })
            });
        }
        group.bench_function(format!("naive {name}"), |bench| {
            bench.iter(|| {
                for i in 0..m {
                    let row = &mut out[i * n..(i + 1) * n];
                    row.fill(0.0);
                    for p in 0..k {
                        let x = a[i * k + p];
                        row.iter_mut()
                            .zip(&b[p * n..(p + 1) * n])
                            .for_each(|(c, b)| *c += x * b);
                    }
                }
                black_box(out[0])
            })
        });
    }
    group.finish();
}

/// The three products of a 400-300 layer's training step, each in the transposition the
/// network uses, in f32 (`gemm`) and with bf16 operands on the AMX tile unit.
fn precisions(c: &mut Criterion) {
    let mut group = c.benchmark_group("precision");
    // (name, op_a, op_b, m, k, n)
    let shapes = [
        ("forward b256 400->300", Op::N, Op::N, 256, 400, 300),
        (
            "weight gradient 400x300 over b256",
            Op::T,
            Op::N,
            400,
            256,
            300,
        ),
        ("input gradient b256 300->400", Op::N, Op::T, 256, 300, 400),
    ];
    for (name, op_a, op_b, m, k, n) in shapes {
        let (a, b) = (data(m * k, 1), data(k * n, 2));
        let lda = if op_a == Op::N { k } else { m };
        let ldb = if op_b == Op::N { n } else { k };
        let mut out = vec![0.0f32; m * n];
        group.throughput(Throughput::Elements((2 * m * k * n) as u64));
        group.bench_function(format!("f32 {name}"), |bench| {
            bench.iter(|| {
                matmul(op_a, op_b, m, k, n, &a, lda, &b, ldb, &mut out, n, false);
                black_box(out[0])
            })
        });
        if rlfc_host_sim::nn::amx::available() {
            group.bench_function(format!("bf16 {name}"), |bench| {
                bench.iter(|| {
                    rlfc_host_sim::nn::amx::matmul_bf16(
                        op_a, op_b, m, k, n, &a, lda, &b, ldb, &mut out, n, false,
                    );
                    black_box(out[0])
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, candidates, precisions);
criterion_main!(benches);
