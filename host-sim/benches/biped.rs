//! Biped plant speed: control steps per second under random actions (single thread), and the
//! cost of a reset (clone-restore) next to a full rebuild of the world.
//!
//! `cargo bench -p rlfc-host-sim --bench biped`

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rlfc_host_sim::plant::Env;
use rlfc_host_sim::plant::biped::{Biped, BipedOptions, Controller, RandomController};

fn step_random(c: &mut Criterion) {
    let mut group = c.benchmark_group("biped");
    group.throughput(Throughput::Elements(1));
    // The default (3 physics steps per control step) next to 5, measured in the same run.
    for substeps in [3, 5] {
        let options = BipedOptions {
            substeps,
            ..BipedOptions::default()
        };
        let mut biped = Biped::new(options).expect("options build");
        let mut random = RandomController::new(1);
        let mut obs = vec![0.0; biped.spec().obs_dim()];
        let mut action = [0.0; 6];
        let mut seed = 0;
        biped.reset(seed, &mut obs).expect("reset");
        group.bench_function(format!("step_random_action_substeps{substeps}"), |b| {
            b.iter(|| {
                random.act(&obs, &mut action);
                let step = biped.step(black_box(&action), &mut obs).expect("step");
                if step.done() {
                    seed += 1;
                    biped.reset(seed, &mut obs).expect("reset");
                }
                black_box(step.reward)
            })
        });
    }
    let mut biped = Biped::new(BipedOptions::default()).expect("default options build");
    let mut obs = vec![0.0; biped.spec().obs_dim()];
    let mut seed = 0;
    group.bench_function("reset", |b| {
        b.iter(|| {
            seed += 1;
            biped.reset(black_box(seed), &mut obs).expect("reset");
            black_box(obs[0])
        })
    });
    group.bench_function("rebuild_world", |b| {
        b.iter(|| {
            let mut fresh = Biped::new(BipedOptions::default()).expect("default options build");
            fresh.reset(black_box(3), &mut obs).expect("reset");
            black_box(obs[0])
        })
    });
    group.finish();
}

criterion_group!(benches, step_random);
criterion_main!(benches);
