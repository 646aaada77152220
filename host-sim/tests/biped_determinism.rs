//! Same seed, same episode, bit for bit: across two runs, after other episodes (the
//! clone-restore reset), and against a freshly built plant.

use rlfc_host_sim::plant::Env;
use rlfc_host_sim::plant::biped::{
    Biped, BipedOptions, Controller, InitialState, RandomController,
};

/// The whole episode's observations and rewards as bits, under seeded random actions.
fn episode_bits(biped: &mut Biped, seed: u64) -> Vec<u32> {
    let mut obs = vec![0.0; biped.spec().obs_dim()];
    let mut action = [0.0; 6];
    let mut random = RandomController::new(seed ^ 0x5eed);
    biped.reset(seed, &mut obs).expect("reset");
    let mut bits: Vec<u32> = obs.iter().map(|v| v.to_bits()).collect();
    loop {
        random.act(&obs, &mut action);
        let step = biped.step(&action, &mut obs).expect("step");
        bits.extend(obs.iter().map(|v| v.to_bits()));
        bits.push(step.reward.to_bits());
        bits.push(biped.distance().to_bits());
        if step.done() {
            return bits;
        }
    }
}

fn options() -> BipedOptions {
    BipedOptions {
        obs_noise_std: 0.01,
        ..BipedOptions::default()
    }
}

#[test]
fn an_episode_is_bit_identical_for_one_seed() {
    let mut a = Biped::new(options()).expect("build");
    let first = episode_bits(&mut a, 11);
    let again = episode_bits(&mut a, 11);
    assert_eq!(first, again);
    assert!(
        first.len() > 10 * 25,
        "episode too short to mean much: {}",
        first.len()
    );
}

#[test]
fn clone_reset_equals_a_fresh_build() {
    let mut used = Biped::new(options()).expect("build");
    // Dirty the plant with other episodes first.
    for seed in 0..5 {
        episode_bits(&mut used, seed);
    }
    let after_reuse = episode_bits(&mut used, 42);
    let mut fresh = Biped::new(options()).expect("build");
    assert_eq!(after_reuse, episode_bits(&mut fresh, 42));
}

#[test]
fn different_seeds_give_different_starts() {
    // walkerResetFcn: half the seeds start from rest, the others with split feet.
    let mut b = Biped::new(BipedOptions::default()).expect("build");
    let mut obs = vec![0.0; b.spec().obs_dim()];
    let mut starts = Vec::new();
    for seed in 0..12 {
        b.reset(seed, &mut obs).expect("reset");
        starts.push((b.state().joint_angle[2], b.state().vx));
    }
    let rest_hip = InitialState::rest().legs[0].hip;
    let rest = starts
        .iter()
        .filter(|s| s.0 == rest_hip && s.1 == 0.0)
        .count();
    let moving = starts.iter().filter(|s| s.1 != 0.0).count();
    let mut distinct = starts.clone();
    distinct.sort_by(|a, b| a.partial_cmp(b).expect("finite"));
    distinct.dedup();
    assert!(distinct.len() >= 5, "{starts:?}");
    assert!(
        (1..12).contains(&rest) && moving >= 1,
        "seeds 0..12 must cover rest and moving starts: {starts:?}"
    );
}
