//! A small plant and controller for the board's own tests (host-sim's plants are tested
//! against the board in tests/tests/hil_*.rs).

use rand_core::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use rlfc_core::control::Controller;
use rlfc_firmware_sim::{Channel, Plant, PlantError, PlantStep};

/// A damped cart on a rail: `x'' = 4 u - 0.5 x'`, Ts = 20 ms, 200 steps. Observation
/// `[x (m), x' (m/s)]`, reward `1 - min(x^2, 1)` per step; it "falls" beyond |x| = 3 m.
pub struct Cart {
    x: f32,
    v: f32,
    steps: usize,
    travelled: f32,
}

impl Cart {
    pub fn new() -> Self {
        Self {
            x: 0.0,
            v: 0.0,
            steps: 0,
            travelled: 0.0,
        }
    }
}

impl Plant for Cart {
    fn name(&self) -> &str {
        "cart"
    }
    fn obs_dim(&self) -> usize {
        2
    }
    fn act_dim(&self) -> usize {
        1
    }
    fn sample_time(&self) -> f32 {
        0.02
    }
    fn max_steps(&self) -> usize {
        200
    }
    fn channels(&self) -> Vec<Channel> {
        vec![Channel::Encoder, Channel::Adc { full_scale: 5.0 }]
    }
    fn reset(&mut self, seed: u64, obs: &mut [f32]) -> Result<(), PlantError> {
        let mut rng = Pcg64Mcg::seed_from_u64(seed);
        self.x = ((rng.next_u32() >> 8) as f32 / (1 << 24) as f32) * 2.0 - 1.0;
        self.v = 0.0;
        self.steps = 0;
        self.travelled = 0.0;
        obs.copy_from_slice(&[self.x, self.v]);
        Ok(())
    }
    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<PlantStep, PlantError> {
        let u = action[0];
        if !u.is_finite() {
            return Err(PlantError(format!("action {u} is not finite")));
        }
        let u = u.clamp(-1.0, 1.0);
        let dt = 0.02;
        self.v += dt * (4.0 * u - 0.5 * self.v);
        let x0 = self.x;
        self.x += dt * self.v;
        self.travelled += (self.x - x0).abs();
        self.steps += 1;
        obs.copy_from_slice(&[self.x, self.v]);
        let terminated = self.x.abs() > 3.0;
        Ok(PlantStep {
            reward: 1.0 - (self.x * self.x).min(1.0),
            terminated,
            truncated: !terminated && self.steps >= 200,
        })
    }
    fn distance(&self) -> f32 {
        self.travelled
    }
}

/// `u = -2 x - 1.2 x'`: brings the cart home.
pub struct Pd;

impl Controller<2, 1> for Pd {
    fn act(&mut self, obs: &[f32; 2], action: &mut [f32; 1]) {
        action[0] = -2.0 * obs[0] - 1.2 * obs[1];
    }
}
