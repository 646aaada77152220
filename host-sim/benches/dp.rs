//! Dynamic programming on a spec at the host's caps, 1024 states x 16 actions with 8
//! successors per row (release: `cargo bench --bench dp`): `rlfc mdp solve`'s value and policy
//! iteration on the sparse rows at discount 0.99, and one sweep on the dense rows beside it.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use rand::RngExt;
use rand_core::SeedableRng;
use rlfc_core::tabular::{DpOptions, Mdp, model_len, value_iteration};
use rlfc_host_sim::tabular::sparse::SparseMdp;
use rlfc_host_sim::tabular::{DpMethod, HostMdp, solve};

/// A random MDP: 4 terminal states, every other row 8 successors with random weights and
/// rewards in [-1, 1] (the same shape as the spec the solver's goal is stated on).
fn model() -> HostMdp {
    let (states, actions, successors) = (1024, 16, 8);
    let len = model_len(states, actions);
    let mut mdp = Mdp::new(states, actions, vec![0.0; len], vec![0.0; len]).unwrap();
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(7);
    for s in 0..4 {
        mdp.set_terminal(s, true).unwrap();
    }
    mdp.fill_r(-0.1);
    for s in 4..states {
        for a in 0..actions {
            let mut next = Vec::new();
            while next.len() < successors {
                let n = rng.random_range(0..states);
                if !next.contains(&n) {
                    next.push(n);
                }
            }
            let weights: Vec<f32> = (0..successors)
                .map(|_| rng.random_range(1.0..100.0))
                .collect();
            let total: f32 = weights.iter().sum();
            let mut left = 1.0f32;
            for (k, (&n, &w)) in next.iter().zip(&weights).enumerate() {
                let p = if k + 1 == successors { left } else { w / total };
                left -= p;
                mdp.set_t(s, n, a, p).unwrap();
                mdp.set_r(s, n, a, rng.random_range(-1.0..1.0)).unwrap();
            }
        }
    }
    mdp.validate().unwrap();
    mdp
}

fn dp(c: &mut Criterion) {
    let mdp = model();
    let mut group = c.benchmark_group("dp 1024x16x8");
    group.sample_size(10);
    for method in [DpMethod::Value, DpMethod::Policy] {
        group.bench_function(format!("{method:?} iteration, discount 0.99"), |b| {
            b.iter(|| {
                let solution = solve(&mdp, method, &DpOptions::new(0.99)).unwrap();
                black_box(solution.iterations)
            })
        });
    }
    group.bench_function("sparse rows (built once per solve)", |b| {
        b.iter(|| black_box(SparseMdp::new(&mdp).unwrap().entries()))
    });
    // One sweep each: the dense rows read every zero of T.
    let one_sweep = DpOptions {
        max_iterations: 1,
        ..DpOptions::new(0.99)
    };
    let sparse = SparseMdp::new(&mdp).unwrap();
    group.bench_function("one value-iteration sweep, sparse rows", |b| {
        b.iter(|| black_box(value_iteration(&sparse, &one_sweep).is_err()))
    });
    group.bench_function("one value-iteration sweep, dense rows", |b| {
        b.iter(|| black_box(value_iteration(&mdp, &one_sweep).is_err()))
    });
    group.finish();
}

criterion_group!(benches, dp);
criterion_main!(benches);
