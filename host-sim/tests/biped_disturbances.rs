//! The biped's disturbances: a push changes the robot's momentum by its impulse at its time,
//! the actuator delay shifts the torques, the sensor bias offsets the measurements, and none of
//! them moves the other random draws of an episode. Variations rebuild the plant.

use rlfc_host_sim::plant::biped::model::mass_properties;
use rlfc_host_sim::plant::biped::{
    Biped, BipedOptions, Controller, N_JOINTS, PushTime, SAMPLE_TIME, StandingPd, StepReport,
    obs as idx,
};
use rlfc_host_sim::plant::pendulum::Pendulum;
use rlfc_host_sim::plant::{Axis, Env, EnvError};

/// Runs an episode with the action `action(step)` for `steps` steps (or to its end) and returns
/// every observation and the plant's report after each step.
fn rollout(
    biped: &mut Biped,
    seed: u64,
    steps: usize,
    action: impl Fn(usize) -> [f32; N_JOINTS],
) -> (Vec<Vec<f32>>, Vec<StepReport>) {
    controlled(biped, seed, steps, &mut |_, k, a| *a = action(k))
}

/// A feedback law `control(obs, step, action)`.
type Law<'a> = dyn FnMut(&[f32], usize, &mut [f32; N_JOINTS]) + 'a;

/// [`rollout`] with a feedback law.
fn controlled(
    biped: &mut Biped,
    seed: u64,
    steps: usize,
    control: &mut Law<'_>,
) -> (Vec<Vec<f32>>, Vec<StepReport>) {
    let mut obs = vec![0.0; biped.spec().obs_dim()];
    biped.reset(seed, &mut obs).expect("reset");
    let (mut seen, mut reports) = (vec![obs.clone()], Vec::new());
    let mut action = [0.0; N_JOINTS];
    for k in 0..steps {
        control(&obs, k, &mut action);
        let done = biped.step(&action, &mut obs).expect("step").done();
        seen.push(obs.clone());
        reports.push(*biped.report());
        if done {
            break;
        }
    }
    (seen, reports)
}

/// Horizontal position of the robot's centre of mass, m.
fn com_x(biped: &Biped) -> f64 {
    let [torso, thigh, shin, foot] = mass_properties(biped.options());
    let p = biped.poses();
    let mut sum = f64::from(torso.mass * p.torso.x);
    for leg in 0..2 {
        sum += f64::from(thigh.mass * p.thigh[leg].x);
        sum += f64::from(shin.mass * p.shin[leg].x);
        sum += f64::from(foot.mass * p.foot[leg].x);
    }
    let total = torso.mass + 2.0 * (thigh.mass + shin.mass + foot.mass);
    sum / f64::from(total)
}

/// Centre-of-mass speed over steps `from..to` of an episode from rest, zero torque.
fn com_speed(options: BipedOptions, from: usize, to: usize) -> f64 {
    let mut biped = Biped::new(options).expect("build");
    let mut obs = vec![0.0; biped.spec().obs_dim()];
    biped.reset(0, &mut obs).expect("reset");
    let mut x = [0.0; 2];
    for k in 0..to {
        if k == from {
            x[0] = com_x(&biped);
        }
        biped.step(&[0.0; N_JOINTS], &mut obs).expect("step");
    }
    x[1] = com_x(&biped);
    (x[1] - x[0]) / ((to - from) as f64 * f64::from(SAMPLE_TIME))
}

#[test]
fn a_push_changes_the_momentum_by_its_impulse() {
    // Without gravity and friction the ground pushes only vertically: after the push the
    // centre of mass drifts at impulse / total mass.
    let weightless = BipedOptions {
        gravity: 0.0,
        friction: 0.0,
        randomize_reset: false,
        ..BipedOptions::default()
    };
    let impulse = 0.02;
    let pushed = BipedOptions {
        push_impulse: impulse,
        push_time: PushTime::At(0.5),
        ..weightless
    };
    let [torso, thigh, shin, foot] = mass_properties(&weightless);
    let total = f64::from(torso.mass + 2.0 * (thigh.mass + shin.mass + foot.mass));
    let expected = f64::from(impulse) / total;
    let (before, after) = (com_speed(pushed, 5, 15), com_speed(pushed, 25, 35));
    let still = com_speed(weightless, 25, 35);
    assert!(
        before.abs() < 1e-6 && still.abs() < 1e-6,
        "{before} {still}"
    );
    let gain = (after - still) / expected;
    assert!(
        (gain - 1.0).abs() < 0.02,
        "{after} m/s, expected {expected}"
    );

    // The push acts through exactly one control period, the one starting at 0.5 s.
    let mut biped = Biped::new(pushed).expect("build");
    let (_, reports) = rollout(&mut biped, 0, 30, |_| [0.0; N_JOINTS]);
    let steps: Vec<usize> = reports
        .iter()
        .enumerate()
        .filter(|(_, r)| r.push != 0.0)
        .map(|(k, _)| k)
        .collect();
    assert_eq!(steps, vec![20]);
    assert_eq!(reports[20].push, impulse);
}

#[test]
fn a_random_push_time_leaves_the_other_draws_alone() {
    let noisy = BipedOptions {
        obs_noise_std: 0.01,
        ..BipedOptions::default()
    };
    // The standing PD stands 10 s from every reset (tests/biped_standing.rs).
    let stand = |biped: &mut Biped, seed| {
        let mut pd = StandingPd::default();
        controlled(biped, seed, 400, &mut |o, k, a| {
            if k == 0 {
                pd.reset(o);
            }
            pd.act(o, a);
        })
    };
    let mut times = Vec::new();
    for seed in 0..20 {
        let mut plain = Biped::new(noisy).expect("build");
        let (calm, _) = stand(&mut plain, seed);
        let step_of = |impulse: f32| {
            let mut b = Biped::new(BipedOptions {
                push_impulse: impulse,
                ..noisy
            })
            .expect("build");
            let (seen, reports) = stand(&mut b, seed);
            let k = reports.iter().position(|r| r.push != 0.0).expect("pushed");
            (k, seen)
        };
        let (k, seen) = step_of(0.05);
        // Before the push, the same reset draw and the same noise, bit for bit.
        assert_eq!(seen[..=k], calm[..=k], "seed {seed}");
        assert_ne!(seen[k + 1], calm[k + 1]);
        // A push of another size comes at the same time.
        assert_eq!(step_of(-0.01).0, k);
        times.push(k as f32 * SAMPLE_TIME);
    }
    // Uniform over 1..8 s of the 10 s episode.
    assert!(times.iter().all(|t| (1.0..8.0).contains(t)), "{times:?}");
    let spread = times.iter().cloned().fold(f32::MIN, f32::max)
        - times.iter().cloned().fold(f32::MAX, f32::min);
    assert!(spread > 3.0, "{times:?}");
}

#[test]
fn the_actuator_delay_shifts_the_torques() {
    // The torso held in a rig and an open-loop action sequence: the torques do not depend on
    // the motion, only on the commands and the delay.
    let rig = BipedOptions {
        fixed_torso: true,
        randomize_reset: false,
        ..BipedOptions::default()
    };
    let action =
        |k: usize| std::array::from_fn(|j| (((k * 7 + j * 3) % 11) as f32 / 5.0 - 1.0) * 0.8);
    let torques = |delay: f32| {
        let mut b = Biped::new(BipedOptions {
            actuator_delay: delay,
            ..rig
        })
        .expect("build");
        rollout(&mut b, 0, 40, action)
            .1
            .iter()
            .map(|r| r.torque)
            .collect::<Vec<_>>()
    };
    let now = torques(0.0);
    // A delay of one control period: the same torques one step later, bit for bit.
    let late = torques(SAMPLE_TIME);
    assert_eq!(late[0], [0.0; N_JOINTS]);
    assert_eq!(late[1..], now[..now.len() - 1]);
    // Two control periods.
    let later = torques(2.0 * SAMPLE_TIME);
    assert_eq!(later[2..], now[..now.len() - 2]);
    // Fractions of a physics step in between: the first step's torque falls with the delay.
    let physics_step = SAMPLE_TIME / 3.0;
    let first = |delay: f32| torques(delay)[0][0].abs();
    let ladder: Vec<f32> = [0.0, 1.0, 1.5, 2.0, 3.0]
        .iter()
        .map(|k| first(k * physics_step))
        .collect();
    assert!(ladder.windows(2).all(|w| w[0] > w[1]), "{ladder:?}");
    assert_eq!(ladder[4], 0.0);
}

#[test]
fn the_sensor_bias_offsets_every_measurement_by_its_size() {
    let rig = BipedOptions {
        fixed_torso: true,
        randomize_reset: false,
        ..BipedOptions::default()
    };
    let bias = 0.05;
    let mut plain = Biped::new(rig).expect("build");
    let mut biased = Biped::new(BipedOptions {
        obs_bias: bias,
        ..rig
    })
    .expect("build");
    let (clean, _) = rollout(&mut plain, 3, 20, |_| [0.2; N_JOINTS]);
    let (off, _) = rollout(&mut biased, 3, 20, |_| [0.2; N_JOINTS]);
    let first: Vec<f32> = (0..idx::PREV_ACTION)
        .map(|i| off[0][i] - clean[0][i])
        .collect();
    for (c, o) in clean.iter().zip(&off) {
        for i in 0..idx::PREV_ACTION {
            let d = o[i] - c[i];
            assert!((d.abs() - bias).abs() < 1e-5, "element {i}: {d}");
            // The same sign all episode.
            assert_eq!(d.signum(), first[i].signum());
        }
        assert_eq!(o[idx::PREV_ACTION..], c[idx::PREV_ACTION..]);
    }
    assert!(first.iter().any(|d| *d > 0.0) && first.iter().any(|d| *d < 0.0));
}

#[test]
fn a_variation_rebuilds_the_plant_and_an_empty_one_restores_it() {
    let base = BipedOptions {
        friction: 0.6,
        ..BipedOptions::default()
    };
    let mut biped = Biped::new(base).expect("build");
    biped
        .vary(&[(Axis::Mass, 2.0), (Axis::Slope, 4.0), (Axis::Push, 0.03)])
        .expect("vary");
    let o = *biped.options();
    assert_eq!(o.torso_mass, 2.0 * base.torso_mass);
    assert!((o.slope - 4f32.to_radians()).abs() < 1e-7);
    assert_eq!((o.push_impulse, o.friction), (0.03, 0.6));
    // Varied twice: from the base, not from the last variation.
    biped.vary(&[(Axis::Mass, 2.0)]).expect("vary");
    assert_eq!(biped.options().torso_mass, 2.0 * base.torso_mass);
    let mut obs = vec![0.0; biped.spec().obs_dim()];
    assert_eq!(
        biped.step(&[0.0; N_JOINTS], &mut obs),
        Err(EnvError::NotRunning),
        "a variation ends the episode"
    );
    biped.vary(&[]).expect("restore");
    assert_eq!(*biped.options(), base);
    // The restored plant runs the episodes of a fresh one.
    let mut fresh = Biped::new(base).expect("build");
    assert_eq!(
        rollout(&mut biped, 5, 50, |_| [0.1; N_JOINTS]).0,
        rollout(&mut fresh, 5, 50, |_| [0.1; N_JOINTS]).0
    );

    let err = biped.vary(&[(Axis::Friction, -1.0)]).unwrap_err();
    assert!(err.to_string().contains("friction = -1"), "{err}");
    assert_eq!(
        *biped.options(),
        base,
        "a refused variation changes nothing"
    );
    let err = Pendulum::new().vary(&[(Axis::Mass, 1.1)]).unwrap_err();
    assert!(matches!(err, EnvError::NotVariable(_)), "{err}");
}
