//! Plant step speed: Pendulum-v1 with random actions (release: `cargo bench --bench env`).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use rlfc_host_sim::plant::Env;
use rlfc_host_sim::plant::pendulum::Pendulum;

fn pendulum(c: &mut Criterion) {
    let mut env = Pendulum::new();
    let mut obs = [0.0f32; 3];
    env.reset(0, &mut obs).unwrap();
    let mut k = 0u64;
    c.bench_function("pendulum step", |b| {
        b.iter(|| {
            k += 1;
            let a = [((k % 200) as f32 / 100.0) - 1.0];
            if env.step(black_box(&a), &mut obs).unwrap().done() {
                env.reset(k, &mut obs).unwrap();
            }
            black_box(obs[0])
        })
    });
}

criterion_group!(benches, pendulum);
criterion_main!(benches);
