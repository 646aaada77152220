//! Q-learning updates per second on the host: one `observe` = target, update, epsilon decay and
//! the next epsilon-greedy action. The environment step is measured alone as the baseline, so
//! the figures can be read as ratios on a noisy machine.
//!
//! `cargo bench -p rlfc-core --bench q_learning`

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rand_core::SeedableRng;
use rand_pcg::Pcg32;
use rlfc_core::fixed::I16F16;
use rlfc_core::tabular::{
    AgentOptions, FiniteEnv, MdpEnv, QValue, TabularAgent, UpdateRule, homework_mdp,
};

const STEPS: u64 = 10_000;

fn run_updates<V: QValue>(options: AgentOptions, c: &mut Criterion, name: &str) {
    let Ok(mdp) = homework_mdp() else { return };
    let Ok(mut env) = MdpEnv::new(&mdp) else {
        return;
    };
    let Ok(mut agent) = TabularAgent::<8, 2, V>::new(8, 2, options) else {
        return;
    };
    let mut rng = Pcg32::seed_from_u64(1);
    // Record a fixed stream of transitions once, then time only the agent on it.
    let mut transitions = Vec::new();
    let mut state = env.reset(&mut rng).unwrap_or(1);
    while transitions.len() < STEPS as usize {
        let action = (transitions.len() * 7 + state) % 2;
        match env.step(action, &mut rng) {
            Ok(t) if t.done => {
                transitions.push(t);
                state = env.reset(&mut rng).unwrap_or(1);
            }
            Ok(t) => {
                transitions.push(t);
                state = t.next;
            }
            Err(_) => return,
        }
    }
    let mut group = c.benchmark_group("q_learning");
    group.throughput(Throughput::Elements(STEPS));
    group.bench_function(name, |b| {
        b.iter(|| {
            let mut started = false;
            for t in &transitions {
                if !started {
                    let _ = agent.start(1, &mut rng);
                    started = true;
                }
                if let Ok(None) = agent.observe(t.reward, t.next, t.done, &mut rng) {
                    started = false;
                }
            }
            black_box(agent.q().get(1, 0).ok())
        })
    });
    group.finish();
}

fn env_steps(c: &mut Criterion) {
    let Ok(mdp) = homework_mdp() else { return };
    let Ok(mut env) = MdpEnv::new(&mdp) else {
        return;
    };
    let mut rng = Pcg32::seed_from_u64(2);
    let mut group = c.benchmark_group("q_learning");
    group.throughput(Throughput::Elements(STEPS));
    group.bench_function("baseline_env_step", |b| {
        b.iter(|| {
            let _ = env.reset(&mut rng);
            for i in 0..STEPS {
                match env.step((i % 2) as usize, &mut rng) {
                    Ok(t) if t.done => {
                        let _ = env.reset(&mut rng);
                    }
                    _ => {}
                }
            }
            black_box(env.state())
        })
    });
    group.finish();
}

fn updates(c: &mut Criterion) {
    let textbook = AgentOptions {
        rule: UpdateRule::Textbook,
        learn_rate: 0.5,
        ..AgentOptions::homework()
    };
    run_updates::<f32>(textbook, c, "textbook_f32_8x2");
    run_updates::<I16F16>(textbook, c, "textbook_q16_8x2");
    let sgdm = AgentOptions {
        learn_rate: 0.01,
        ..AgentOptions::homework()
    };
    run_updates::<f32>(sgdm, c, "sgdm_f32_8x2");
}

criterion_group!(benches, env_steps, updates);
criterion_main!(benches);
