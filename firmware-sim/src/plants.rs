//! Small plants that need no physics engine: the cart (the board's own tests, `rlfc hil
//! --plant cart`) and a noise source of any size (timing a policy, `rlfc hil --plant noise`).

use rand_core::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;

use crate::plant::{Channel, Plant, PlantError, PlantStep};

/// A damped cart on a rail: `x'' = 4 u - 0.5 x'`, Ts = 20 ms, 200 steps. Observation
/// `[x (m), x' (m/s)]` (an encoder and an ADC), reward `1 - min(x^2, 1)` per step; it "falls"
/// beyond |x| = 3 m. Episode starts: x uniform in [-1, 1] from the seed.
#[derive(Debug, Default)]
pub struct Cart {
    x: f32,
    v: f32,
    steps: usize,
    travelled: f32,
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

/// A plant of any size whose observations are seeded noise in `[-1, 1]` and whose reward is
/// 0: it exercises a policy of that size for timing, nothing else.
#[derive(Debug)]
pub struct NoisePlant {
    obs: usize,
    act: usize,
    steps: usize,
    taken: usize,
    rng: Pcg64Mcg,
}

impl NoisePlant {
    /// `obs` observations, `act` actions, `steps` per episode.
    pub fn new(obs: usize, act: usize, steps: usize) -> Self {
        Self {
            obs,
            act,
            steps,
            taken: 0,
            rng: Pcg64Mcg::seed_from_u64(0),
        }
    }

    fn fill(&mut self, obs: &mut [f32]) {
        for o in obs {
            *o = (self.rng.next_u32() >> 8) as f32 / (1 << 23) as f32 - 1.0;
        }
    }
}

impl Plant for NoisePlant {
    fn name(&self) -> &str {
        "noise"
    }
    fn obs_dim(&self) -> usize {
        self.obs
    }
    fn act_dim(&self) -> usize {
        self.act
    }
    fn sample_time(&self) -> f32 {
        0.025
    }
    fn max_steps(&self) -> usize {
        self.steps
    }
    fn channels(&self) -> Vec<Channel> {
        vec![Channel::Exact; self.obs]
    }
    fn reset(&mut self, seed: u64, obs: &mut [f32]) -> Result<(), PlantError> {
        self.rng = Pcg64Mcg::seed_from_u64(seed);
        self.taken = 0;
        self.fill(obs);
        Ok(())
    }
    fn step(&mut self, _action: &[f32], obs: &mut [f32]) -> Result<PlantStep, PlantError> {
        self.taken += 1;
        self.fill(obs);
        Ok(PlantStep {
            reward: 0.0,
            terminated: false,
            truncated: self.taken >= self.steps,
        })
    }
}
