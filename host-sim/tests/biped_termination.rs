//! Every way an episode ends: a fall by height, a fall by pitch, a physics fault (injected, and
//! from an absurd option), the time limit; and every way a call is refused.

use rlfc_host_sim::plant::biped::{
    Biped, BipedOptions, Controller, Fault, InitialState, LegAngles, StandingPd, Termination,
};
use rlfc_host_sim::plant::{Env, EnvError};

fn biped(options: BipedOptions) -> (Biped, Vec<f32>) {
    let b = Biped::new(options).expect("options build");
    let obs = vec![0.0; b.spec().obs_dim()];
    (b, obs)
}

fn rest_options() -> BipedOptions {
    BipedOptions {
        randomize_reset: false,
        ..BipedOptions::default()
    }
}

/// Steps `action` until the episode ends; returns the steps taken and the last report's
/// termination.
fn run(b: &mut Biped, obs: &mut [f32], action: [f32; 6]) -> (usize, Option<Termination>, bool) {
    for k in 1..=400 {
        let step = b.step(&action, obs).expect("step");
        if step.done() {
            assert!(!(step.terminated && step.truncated));
            return (k, b.report().termination, step.truncated);
        }
    }
    panic!("episode did not end within 400 steps");
}

#[test]
fn zero_torque_from_a_forward_lean_falls_by_pitch() {
    // The rest pose does not fall fast with zero torque: its centre of mass is over the feet and
    // 1 N m s/rad of joint damping makes the slow collapse take far longer than 10 s. Leaning
    // the whole robot forward on straight legs with the ankles flexed to keep the feet flat
    // (pitch 0.35 rad) puts the centre of mass about 6 cm ahead of the ankles, 2 cm past the
    // toes: nothing holds it, and it tips over the toes as one body.
    let (mut b, mut obs) = biped(rest_options());
    let lean = 0.35;
    let leg = LegAngles {
        hip: 0.0,
        knee: 0.0,
        ankle: -lean,
    };
    let start = InitialState {
        legs: [leg; 2],
        pitch: lean,
        ..InitialState::rest()
    };
    b.reset_to(&start, 0, &mut obs)
        .expect("a valid initial state");
    let (steps, termination, _) = run(&mut b, &mut obs, [0.0; 6]);
    assert_eq!(termination, Some(Termination::Pitch));
    assert!(steps < 80, "took {steps} steps to fall");
    assert!(b.state().pitch >= std::f32::consts::FRAC_PI_4);
}

#[test]
fn zero_torque_after_a_forward_push_falls_by_pitch() {
    // A 0.6 m/s forward push of the standing robot: friction stops the feet, the rest of the
    // robot (held in shape by the damped joints) rotates over the toes with more kinetic energy
    // than the 9 mJ needed to lift its centre of mass over them.
    let (mut b, mut obs) = biped(rest_options());
    b.reset(0, &mut obs).expect("reset");
    b.push(0.6, 0.0, 0.0).expect("a finite push");
    let (_, termination, _) = run(&mut b, &mut obs, [0.0; 6]);
    assert_eq!(termination, Some(Termination::Pitch));
}

#[test]
fn folding_the_knees_drops_the_torso_below_the_height_limit() {
    // Full knee torque folds both shins up behind the thighs (the knee's 0..pi range) and lifts
    // the feet; only the feet touch the ground (as in MATLAB), so the torso drops until the
    // folded legs' feet land near hip level: the torso centre passes 0.1 m before the pitch
    // reaches pi/4.
    let (mut b, mut obs) = biped(rest_options());
    b.reset(0, &mut obs).expect("reset");
    let (_, termination, _) = run(&mut b, &mut obs, [0.0, 1.0, 0.0, 0.0, 1.0, 0.0]);
    assert_eq!(termination, Some(Termination::Height));
    assert!(b.state().z < 0.1 && b.state().pitch.abs() < std::f32::consts::FRAC_PI_4);
}

#[test]
fn an_injected_non_finite_state_is_a_physics_fault_with_a_finite_observation() {
    let (mut b, mut obs) = biped(rest_options());
    b.reset(0, &mut obs).expect("reset");
    b.step(&[0.0; 6], &mut obs).expect("step");
    let before = obs.clone();
    b.inject_fault();
    let step = b
        .step(&[0.0; 6], &mut obs)
        .expect("a fault is a termination, not an error");
    assert!(step.terminated && !step.truncated);
    assert_eq!(step.reward, 0.0);
    assert!(
        matches!(b.report().termination, Some(Termination::PhysicsFault(_))),
        "{:?}",
        b.report().termination
    );
    // The learner never sees NaN: the last healthy observation stands.
    assert_eq!(obs, before);
    assert!(b.distance().is_finite());
    // The episode is over; a reset brings a healthy plant back.
    assert_eq!(b.step(&[0.0; 6], &mut obs), Err(EnvError::NotRunning));
    b.reset(0, &mut obs).expect("reset after a fault");
    assert!(!b.step(&[0.0; 6], &mut obs).expect("step").done());
}

#[test]
fn an_absurd_torque_limit_blows_up_into_a_reported_fault() {
    // 1e30 N m on 10-gram links overflows the contact impulses to infinity in the first step.
    let (mut b, mut obs) = biped(BipedOptions {
        max_torque: 1e30,
        ..rest_options()
    });
    b.reset(0, &mut obs).expect("reset");
    let step = b
        .step(&[1.0; 6], &mut obs)
        .expect("a fault is a termination");
    assert!(step.terminated);
    assert!(
        matches!(
            b.report().termination,
            Some(Termination::PhysicsFault(
                Fault::NonFinite | Fault::Quarantined
            ))
        ),
        "{:?}",
        b.report().termination
    );
    assert!(obs.iter().all(|v| v.is_finite()));
    // 1e6 N m stays finite but tears the joints past their limits: also a fault, not a pitch.
    let (mut b, mut obs) = biped(BipedOptions {
        max_torque: 1e6,
        ..rest_options()
    });
    b.reset(0, &mut obs).expect("reset");
    b.step(&[1.0; 6], &mut obs)
        .expect("a fault is a termination");
    assert_eq!(
        b.report().termination,
        Some(Termination::PhysicsFault(Fault::Unphysical))
    );
}

#[test]
fn the_time_limit_truncates_at_400_steps() {
    let (mut b, mut obs) = biped(BipedOptions::default());
    assert_eq!(b.spec().max_steps, 400);
    b.reset(2, &mut obs).expect("reset");
    let mut pd = StandingPd::default();
    pd.reset(&obs);
    let mut action = [0.0; 6];
    for k in 1..=400 {
        pd.act(&obs, &mut action);
        let step = b.step(&action, &mut obs).expect("step");
        assert!(!step.terminated);
        assert_eq!(step.truncated, k == 400, "step {k}");
        // The survival bonus 25 Ts/Tf = 0.0625 dominates a still robot's reward.
        assert!(
            (step.reward - 0.0625).abs() < 0.01,
            "step {k}: {}",
            step.reward
        );
    }
    assert!(b.report().truncated && b.report().termination.is_none());
    assert_eq!(b.step(&action, &mut obs), Err(EnvError::NotRunning));
}

#[test]
fn a_nan_action_is_a_clear_error_and_loses_nothing() {
    let (mut b, mut obs) = biped(rest_options());
    b.reset(0, &mut obs).expect("reset");
    b.step(&[0.1; 6], &mut obs).expect("step");
    let state = b.state();
    let kept = obs.clone();
    let err = b
        .step(&[0.0, 0.0, f32::NAN, 0.0, 0.0, 0.0], &mut obs)
        .expect_err("NaN refused");
    assert!(
        matches!(err, EnvError::NonFiniteAction { index: 2, .. }),
        "{err}"
    );
    assert!(err.to_string().contains("element 2"), "{err}");
    let err = b
        .step(&[f32::INFINITY; 6], &mut obs)
        .expect_err("inf refused");
    assert!(matches!(err, EnvError::NonFiniteAction { index: 0, .. }));
    // Nothing moved and the episode goes on.
    assert_eq!(b.state(), state);
    assert_eq!(obs, kept);
    assert_eq!(b.report().step, 1);
    assert!(
        !b.step(&[0.1; 6], &mut obs)
            .expect("a valid step after the error")
            .done()
    );
}

#[test]
fn malformed_calls_are_refused_with_their_reason() {
    let (mut b, mut obs) = biped(rest_options());
    assert_eq!(b.step(&[0.0; 6], &mut obs), Err(EnvError::NotRunning));
    assert!(matches!(
        b.reset(0, &mut [0.0; 3]),
        Err(EnvError::ObsDims {
            expected: 25,
            got: 3
        })
    ));
    b.reset(0, &mut obs).expect("reset");
    assert!(matches!(
        b.step(&[0.0; 5], &mut obs),
        Err(EnvError::ActionDims {
            expected: 6,
            got: 5
        })
    ));
    // Out-of-range actions are clamped, not refused.
    b.step(&[5.0, -5.0, 0.0, 0.0, 0.0, 0.0], &mut obs)
        .expect("clamped");
    assert_eq!(&b.report().action[..2], &[1.0, -1.0]);
    // Bad options and initial states name what is wrong.
    let err = Biped::new(BipedOptions {
        friction: -1.0,
        ..BipedOptions::default()
    })
    .err()
    .expect("refused");
    assert!(err.to_string().contains("friction"), "{err}");
    let mut start = InitialState::rest();
    start.legs[1].knee = -0.5;
    let err = b
        .reset_to(&start, 0, &mut obs)
        .expect_err("knee past its limit refused");
    assert!(err.to_string().contains("left_knee"), "{err}");
    assert!(b.push(f32::NAN, 0.0, 0.0).is_err());
}
