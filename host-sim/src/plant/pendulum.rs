//! Pendulum-v1 with Gymnasium's exact dynamics (`gymnasium/envs/classic_control/pendulum.py`):
//! the validation plant of the training engine.
//!
//! State `(th, thdot)`, th = 0 upright. Per step, with `u = 2 a` (max torque 2 N m):
//! `cost = angle_normalize(th)^2 + 0.1 thdot^2 + 0.001 u^2` (from the state before the step),
//! `thdot' = clip(thdot + (3 g / (2 l) sin th + 3 / (m l^2) u) dt, -8, 8)`, `th' = th + thdot' dt`,
//! reward `-cost`. g = 10, m = 1, l = 1, dt = 0.05. Observation `[cos th, sin th, thdot]`.
//! Reset: `th ~ U(-pi, pi)`, `thdot ~ U(-1, 1)`. Never terminates; truncated after 200 steps
//! (Gymnasium's `TimeLimit`). The state is kept in f64 as numpy does; observations are f32.

use rand::RngExt;
use rand_core::SeedableRng;

use super::{Env, EnvError, EnvSpec, Step, check_step_args};

/// Gravity, m/s^2 (Gymnasium's default `g=10.0`).
pub const GRAVITY: f64 = 10.0;
/// Maximum angular speed, rad/s.
pub const MAX_SPEED: f64 = 8.0;
/// Torque at action 1, N m.
pub const MAX_TORQUE: f64 = 2.0;
/// Time step, s.
pub const DT: f64 = 0.05;
/// Episode length (Gymnasium's `max_episode_steps`).
pub const MAX_STEPS: usize = 200;

/// The Pendulum-v1 plant.
#[derive(Clone, Debug)]
pub struct Pendulum {
    spec: EnvSpec,
    th: f64,
    thdot: f64,
    steps: usize,
    running: bool,
}

impl Default for Pendulum {
    fn default() -> Self {
        Self::new()
    }
}

/// `((x + pi) mod 2 pi) - pi`, with Python's floored modulo.
fn angle_normalize(x: f64) -> f64 {
    (x + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI
}

impl Pendulum {
    /// A pendulum waiting for its first `reset`.
    pub fn new() -> Self {
        Self {
            spec: EnvSpec {
                name: "pendulum".into(),
                observations: vec![
                    "cos(theta)".into(),
                    "sin(theta)".into(),
                    "theta_dot (rad/s)".into(),
                ],
                actions: vec!["torque (x 2 N m)".into()],
                sample_time: DT as f32,
                max_steps: MAX_STEPS,
            },
            th: 0.0,
            thdot: 0.0,
            steps: 0,
            running: false,
        }
    }

    /// Starts an episode from a given state (Gymnasium's `options` `x_init`/`y_init` analogue).
    pub fn reset_to(&mut self, th: f64, thdot: f64, obs: &mut [f32]) -> Result<(), EnvError> {
        if obs.len() != 3 {
            return Err(EnvError::ObsDims {
                expected: 3,
                got: obs.len(),
            });
        }
        self.th = th;
        self.thdot = thdot;
        self.steps = 0;
        self.running = true;
        self.observe(obs);
        Ok(())
    }

    fn observe(&self, obs: &mut [f32]) {
        obs[0] = self.th.cos() as f32;
        obs[1] = self.th.sin() as f32;
        obs[2] = self.thdot as f32;
    }
}

impl Env for Pendulum {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: u64, obs: &mut [f32]) -> Result<(), EnvError> {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
        let th = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        let thdot = rng.random_range(-1.0..1.0);
        self.reset_to(th, thdot, obs)
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<Step, EnvError> {
        check_step_args(&self.spec, action, obs)?;
        if !self.running {
            return Err(EnvError::NotRunning);
        }
        let u = (f64::from(action[0].clamp(-1.0, 1.0)) * MAX_TORQUE).clamp(-MAX_TORQUE, MAX_TORQUE);
        let th_n = angle_normalize(self.th);
        let cost = th_n * th_n + 0.1 * self.thdot * self.thdot + 0.001 * u * u;
        let thdot = (self.thdot + (3.0 * GRAVITY / 2.0 * self.th.sin() + 3.0 * u) * DT)
            .clamp(-MAX_SPEED, MAX_SPEED);
        self.th += thdot * DT;
        self.thdot = thdot;
        self.steps += 1;
        self.observe(obs);
        let truncated = self.steps >= MAX_STEPS;
        if truncated {
            self.running = false;
        }
        Ok(Step {
            reward: -cost as f32,
            terminated: false,
            truncated,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_step_matches_gymnasiums_formula() {
        let mut env = Pendulum::new();
        let mut obs = [0.0f32; 3];
        env.reset_to(1.0, 0.5, &mut obs).unwrap();
        let step = env.step(&[0.5], &mut obs).unwrap();
        // u = 1; cost = 1 + 0.1 * 0.25 + 0.001 = 1.026
        assert!((step.reward + 1.026).abs() < 1e-6);
        let thdot = 0.5 + (15.0 * 1f64.sin() + 3.0) * 0.05;
        let th = 1.0 + thdot * 0.05;
        assert!((obs[2] as f64 - thdot).abs() < 1e-6);
        assert!((obs[0] as f64 - th.cos()).abs() < 1e-6);
        assert!((obs[1] as f64 - th.sin()).abs() < 1e-6);
    }

    #[test]
    fn episodes_truncate_after_200_steps_and_never_terminate() {
        let mut env = Pendulum::new();
        let mut obs = [0.0f32; 3];
        env.reset(3, &mut obs).unwrap();
        for i in 0..MAX_STEPS {
            let step = env.step(&[1.0], &mut obs).unwrap();
            assert!(!step.terminated);
            assert_eq!(step.truncated, i + 1 == MAX_STEPS);
        }
        assert_eq!(env.step(&[0.0], &mut obs), Err(EnvError::NotRunning));
    }

    #[test]
    fn speed_is_clipped_and_angle_cost_uses_the_normalized_angle() {
        let mut env = Pendulum::new();
        let mut obs = [0.0f32; 3];
        env.reset_to(std::f64::consts::PI + 0.1, 8.0, &mut obs)
            .unwrap();
        let step = env.step(&[1.0], &mut obs).unwrap();
        assert!(obs[2] <= 8.0);
        let th_n: f64 = -std::f64::consts::PI + 0.1;
        assert!((step.reward as f64 + (th_n * th_n + 6.4 + 0.004)).abs() < 1e-5);
    }

    #[test]
    fn bad_actions_are_errors() {
        let mut env = Pendulum::new();
        let mut obs = [0.0f32; 3];
        env.reset(0, &mut obs).unwrap();
        assert!(matches!(
            env.step(&[f32::NAN], &mut obs),
            Err(EnvError::NonFiniteAction { .. })
        ));
        assert!(matches!(
            env.step(&[0.0, 0.0], &mut obs),
            Err(EnvError::ActionDims { .. })
        ));
    }

    #[test]
    fn same_seed_same_start() {
        let mut env = Pendulum::new();
        let (mut a, mut b) = ([0.0f32; 3], [0.0f32; 3]);
        env.reset(42, &mut a).unwrap();
        env.reset(42, &mut b).unwrap();
        assert_eq!(a, b);
        env.reset(43, &mut b).unwrap();
        assert_ne!(a, b);
    }
}
