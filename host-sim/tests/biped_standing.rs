//! Under the standing PD posture controller the biped stays up for the whole 10 s episode, with
//! its joints together (< 1 mm) and its feet on, not in, the ground (< 2 mm) at every step.

use rlfc_host_sim::plant::Env;
use rlfc_host_sim::plant::biped::{Biped, BipedOptions, Controller, StandingPd};

/// Runs one PD episode; returns (steps, max joint separation, max foot penetration).
fn stand(biped: &mut Biped, seed: u64) -> (usize, f32, f32) {
    let mut obs = vec![0.0; biped.spec().obs_dim()];
    let mut action = [0.0; 6];
    let mut pd = StandingPd::default();
    biped.reset(seed, &mut obs).expect("reset");
    pd.reset(&obs);
    let (mut separation, mut penetration) = (0.0_f32, 0.0_f32);
    loop {
        pd.act(&obs, &mut action);
        let step = biped.step(&action, &mut obs).expect("step");
        let report = biped.report();
        assert!(
            report.joint_separation < 1e-3,
            "seed {seed} step {}: joints {} m apart",
            report.step,
            report.joint_separation
        );
        assert!(
            report.foot_penetration < 2e-3,
            "seed {seed} step {}: foot {} m into the ground",
            report.step,
            report.foot_penetration
        );
        separation = separation.max(report.joint_separation);
        penetration = penetration.max(report.foot_penetration);
        assert!(
            !step.terminated,
            "seed {seed}: fell at step {}: {:?}",
            report.step, report.termination
        );
        if step.done() {
            return (report.step, separation, penetration);
        }
    }
}

#[test]
fn pd_controller_stands_for_ten_seconds_from_every_kind_of_reset() {
    let mut biped = Biped::new(BipedOptions::default()).expect("default options build");
    let (mut separation, mut penetration) = (0.0_f32, 0.0_f32);
    // Seeds 0..12 cover all three walkerResetFcn branches (rest, split feet, split feet with a
    // speed); checked by the determinism test's draw count below.
    for seed in 0..12 {
        let (steps, s, p) = stand(&mut biped, seed);
        assert_eq!(steps, 400, "seed {seed}");
        separation = separation.max(s);
        penetration = penetration.max(p);
    }
    println!(
        "PD, 12 seeds x 400 steps: max joint separation {separation:.3e} m, max foot penetration {penetration:.3e} m"
    );
}

#[test]
fn standing_robot_carries_its_weight_on_its_feet() {
    let mut biped = Biped::new(BipedOptions {
        randomize_reset: false,
        ..BipedOptions::default()
    })
    .expect("default options build");
    let mut obs = vec![0.0; biped.spec().obs_dim()];
    let mut pd = StandingPd::default();
    biped.reset(0, &mut obs).expect("reset");
    pd.reset(&obs);
    let mut action = [0.0; 6];
    for _ in 0..80 {
        pd.act(&obs, &mut action);
        biped.step(&action, &mut obs).expect("step");
    }
    let o = biped.options();
    let weight = (o.torso_mass + 2.0 * (o.thigh_mass + o.shin_mass + o.foot_mass)) * o.gravity;
    let force: f32 = biped.report().foot_force.iter().sum();
    assert!(
        (force - weight).abs() < 0.01 * weight,
        "ground force {force} N, weight {weight} N"
    );
    assert!(biped.report().foot_contact.iter().all(|&c| c));
    // Both contact flags are in the observation.
    assert_eq!(&obs[23..25], &[1.0, 1.0]);
}

#[test]
fn pd_controller_stands_on_a_gentle_slope_and_with_heavier_bodies() {
    for options in [
        BipedOptions {
            slope: 0.05,
            ..BipedOptions::default()
        },
        BipedOptions {
            torso_mass: 0.32,
            ..BipedOptions::default()
        },
    ] {
        let mut biped = Biped::new(options).expect("options build");
        let (steps, _, _) = stand(&mut biped, 1);
        assert_eq!(steps, 400, "{options:?}");
    }
}
