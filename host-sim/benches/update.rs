//! One DDPG/TD3 gradient update on a filled replay buffer, for the named configurations of
//! `rlfc bench` (release: `cargo bench --bench update`). The throughput is in FLOP (2 per
//! multiply-accumulate of the update's products), so criterion prints the achieved FLOP/s.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rand::RngExt;
use rand_core::SeedableRng;
use rlfc_host_sim::agent::{Algorithm, Preset, Td3, Td3Options};
use rlfc_host_sim::replay::ReplayBuffer;
use rlfc_host_sim::train::RunRng;

fn configs() -> Vec<(&'static str, Td3Options, usize, usize)> {
    let small = |algorithm| {
        let mut o = Td3Options::preset(Preset::Sb3, algorithm);
        o.actor_hidden = vec![64, 64];
        o.critic_hidden = vec![64, 64];
        o.mini_batch_size = 128;
        o
    };
    vec![
        (
            "td3 sb3 400-300 b256",
            Td3Options::preset(Preset::Sb3, Algorithm::Td3),
            3,
            1,
        ),
        (
            "ddpg sb3 400-300 b256",
            Td3Options::preset(Preset::Sb3, Algorithm::Ddpg),
            3,
            1,
        ),
        ("td3 64-64 b128", small(Algorithm::Td3), 3, 1),
        (
            "td3 rltools 64-64 b100",
            Td3Options::preset(Preset::Rltools, Algorithm::Td3),
            3,
            1,
        ),
        (
            "td3 matlab-biped 29x6",
            Td3Options::preset(Preset::MatlabBiped, Algorithm::Td3),
            29,
            6,
        ),
    ]
}

fn update(c: &mut Criterion) {
    let mut group = c.benchmark_group("update");
    for (name, options, obs_dim, act_dim) in configs() {
        let mut rng = RunRng::seed_from_u64(0);
        let mut replay = ReplayBuffer::new(20_000, obs_dim, act_dim);
        let (mut o, mut o2, mut a) = (vec![0.0; obs_dim], vec![0.0; obs_dim], vec![0.0; act_dim]);
        for _ in 0..10_000 {
            o.iter_mut()
                .for_each(|x| *x = rng.random_range(-1.0f32..1.0));
            o2.iter_mut()
                .for_each(|x| *x = rng.random_range(-1.0f32..1.0));
            a.iter_mut()
                .for_each(|x| *x = rng.random_range(-1.0f32..1.0));
            replay.push(&o, &a, rng.random_range(-1.0f32..0.0), &o2, false);
        }
        let mut agent = Td3::new(options, obs_dim, act_dim, &mut rng);
        group.throughput(Throughput::Elements((2.0 * agent.macs_per_update()) as u64));
        group.bench_function(name, |b| {
            b.iter(|| black_box(agent.update(&replay, &mut rng).critic_loss))
        });
    }
    group.finish();
}

criterion_group!(benches, update);
criterion_main!(benches);
