//! Energy and actuator checks on a test rig (torso fixed in the air, legs free): with zero
//! action a perturbed leg loses energy and settles, never swinging with growing amplitude; the
//! damping and the torque lag are the ones MATLAB specifies.

use rlfc_host_sim::plant::Env;
use rlfc_host_sim::plant::biped::{Biped, BipedOptions, InitialState, LegAngles};

fn rig(joint_damping: f32, gravity: f32) -> BipedOptions {
    BipedOptions {
        fixed_torso: true,
        joint_damping,
        gravity,
        // Long enough for the 20 s coast of the light-damping test.
        final_time: 20.0,
        ..BipedOptions::default()
    }
}

/// The right leg lifted back and bent (hip 0.7, knee 1.2, ankle 0.5 rad), the left at rest.
fn lifted() -> InitialState {
    let mut s = InitialState::rest();
    s.legs[0] = LegAngles {
        hip: 0.7,
        knee: 1.2,
        ankle: 0.5,
    };
    s
}

/// Energy after every step of a zero-action run of `steps` steps, and the joint speeds.
fn coast(options: BipedOptions, steps: usize) -> (Vec<f32>, Vec<[f32; 6]>) {
    let mut b = Biped::new(options).expect("build");
    let mut obs = vec![0.0; b.spec().obs_dim()];
    b.reset_to(&lifted(), 0, &mut obs).expect("valid start");
    let mut energy = vec![b.mechanical_energy()];
    let mut speeds = vec![b.state().joint_speed];
    for _ in 0..steps {
        b.step(&[0.0; 6], &mut obs).expect("step");
        energy.push(b.mechanical_energy());
        speeds.push(b.state().joint_speed);
    }
    (energy, speeds)
}

fn peak(speeds: &[[f32; 6]]) -> f32 {
    speeds.iter().flatten().fold(0.0_f32, |m, v| m.max(v.abs()))
}

#[test]
fn with_matlab_damping_a_lifted_leg_only_loses_energy() {
    let (energy, speeds) = coast(rig(1.0, 9.80665), 400);
    for (k, w) in energy.windows(2).enumerate() {
        assert!(
            w[1] <= w[0] + 1e-6,
            "energy rose at step {k}: {} -> {}",
            w[0],
            w[1]
        );
    }
    assert!(energy[400] < energy[0]);
    // Overdamped: the swing only slows down (gravity torques of ~0.03 N m against 1 N m s/rad).
    assert!(peak(&speeds[300..]) <= peak(&speeds[..100]));
}

#[test]
fn with_light_damping_a_swinging_leg_settles() {
    // 0.001 N m s/rad: the leg swings as a lightly damped triple pendulum; its energy must
    // drain away and its swing must shrink, never grow.
    let (energy, speeds) = coast(rig(0.001, 9.80665), 800);
    // The integrator is semi-implicit: energy wobbles by a few tenths of a millijoule from step
    // to step (a joint limit contact, the Coriolis term). What must never happen is growth: no
    // step may climb more than 1 % of the swing's energy above the lowest energy seen so far.
    let swing_energy = energy[0] - energy[800];
    assert!(swing_energy > 0.01, "the leg lost only {swing_energy} J");
    let mut lowest = energy[0];
    let mut worst_rise = 0.0_f32;
    for &e in &energy {
        worst_rise = worst_rise.max(e - lowest);
        lowest = lowest.min(e);
    }
    assert!(
        worst_rise < 0.01 * swing_energy,
        "energy rose {worst_rise} J above an earlier low (swing {swing_energy} J)"
    );
    // And per 2.5 s the highest energy falls.
    let highs: Vec<f32> = energy
        .chunks(100)
        .map(|c| c.iter().copied().fold(f32::MIN, f32::max))
        .collect();
    for w in highs.windows(2) {
        assert!(w[1] <= w[0], "energy peaks per 2.5 s rose: {highs:?}");
    }
    let swing: Vec<f32> = speeds.chunks(100).map(peak).collect();
    assert!(
        swing[7] < 0.5 * swing[0],
        "swing peaks per 2.5 s: {swing:?}"
    );
    for w in swing.windows(2) {
        assert!(w[1] <= w[0] * 1.05, "swing grew: {swing:?}");
    }
}

#[test]
fn without_damping_the_rig_never_gains_energy() {
    // No damping at all: the integrator and the joint limits may only dissipate.
    let (energy, _) = coast(rig(0.0, 9.80665), 400);
    let start = energy[0];
    let max = energy.iter().copied().fold(f32::MIN, f32::max);
    assert!(
        max <= start + 1e-4 * start.abs().max(1e-3),
        "energy {start} rose to {max}"
    );
}

#[test]
fn full_torque_against_the_joint_damping_gives_three_radians_per_second() {
    // Zero gravity, free leg: steady speed = torque / damping = 3 N m / (1 N m s/rad).
    let mut b = Biped::new(rig(1.0, 0.0)).expect("build");
    let mut obs = vec![0.0; b.spec().obs_dim()];
    b.reset(0, &mut obs).expect("reset");
    let mut action = [0.0; 6];
    action[2] = 1.0; // right hip, positive = swing back
    let q0 = b.state().joint_angle[2];
    // After one 25 ms step the lag has reached 1 - exp(-2.5) of the command.
    b.step(&action, &mut obs).expect("step");
    let lagged = b.report().torque[2];
    assert!(
        (lagged - 3.0 * (1.0 - (-2.5_f32).exp())).abs() < 1e-4,
        "{lagged}"
    );
    for _ in 0..5 {
        b.step(&action, &mut obs).expect("step");
    }
    let s = b.state();
    assert!(
        (s.joint_speed[2] - 3.0).abs() < 0.01,
        "{}",
        s.joint_speed[2]
    );
    assert!(
        s.joint_angle[2] > q0,
        "positive torque swings the thigh back"
    );
    assert_eq!(obs[6 + 2 * 2], s.joint_speed[2]);
}
