//! Controllers: observation in, action in `[-1, 1]` out. Scripted baselines here; a trained
//! policy implements the same trait.

use rand_core::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;

use super::{N_JOINTS, obs};

/// Maps an observation to an action in `[-1, 1]` per element.
pub trait Controller {
    /// A short name for file names and figure titles.
    fn name(&self) -> &str;

    /// Called with the first observation of every episode, before the first [`Self::act`].
    fn reset(&mut self, _obs: &[f32]) {}

    /// Writes the action for `obs` into `action`.
    fn act(&mut self, obs: &[f32], action: &mut [f32]);

    /// Why the controller could not act, if it failed (a policy file that would not run); it
    /// then writes NaN actions, which the plant refuses.
    fn failure(&self) -> Option<String> {
        None
    }
}

/// Zero torque at every joint: the robot collapses under gravity, slowed by the joint damping.
#[derive(Clone, Copy, Debug, Default)]
pub struct ZeroTorque;

impl Controller for ZeroTorque {
    fn name(&self) -> &str {
        "zero"
    }

    fn act(&mut self, _obs: &[f32], action: &mut [f32]) {
        action.fill(0.0);
    }
}

/// Uniform random actions in `[-1, 1]`, from a seeded generator.
#[derive(Clone, Debug)]
pub struct RandomController {
    rng: Pcg64Mcg,
}

impl RandomController {
    /// A random controller whose whole sequence of actions follows from `seed`.
    pub fn new(seed: u64) -> Self {
        Self {
            rng: Pcg64Mcg::seed_from_u64(seed),
        }
    }
}

impl Controller for RandomController {
    fn name(&self) -> &str {
        "random"
    }

    fn act(&mut self, _obs: &[f32], action: &mut [f32]) {
        for a in action {
            // 24 random bits -> [0, 1) exactly, then [-1, 1).
            let u = (self.rng.next_u32() >> 8) as f32 / (1u32 << 24) as f32;
            *a = 2.0 * u - 1.0;
        }
    }
}

/// Proportional-derivative posture control: holds every joint at the angle it had at the reset,
/// `a_j = clamp(kp (q_ref_j - q_j) - kd qd_j, -1, 1)`. With 1 N m s/rad of joint damping and
/// 3 N m per unit action the joints act nearly as velocity sources (`qd ~ 3 a` rad/s), so the
/// loop is first order with rate `3 kp` per second; `kp` = 4 /rad gives 12 /s, well inside the
/// 40 Hz control rate and the 0.01 s torque lag. A sanity baseline: it stands, it does not walk.
#[derive(Clone, Copy, Debug)]
pub struct StandingPd {
    /// Proportional gain, action per rad.
    pub kp: f32,
    /// Derivative gain, action per rad/s.
    pub kd: f32,
    /// Gain from torso pitch to both ankles, action per rad: a forward lean (positive pitch)
    /// turns the toes down (positive ankle) to push the torso back.
    pub k_pitch: f32,
    reference: [f32; N_JOINTS],
}

impl Default for StandingPd {
    fn default() -> Self {
        Self {
            kp: 4.0,
            kd: 0.05,
            k_pitch: 0.0,
            reference: [0.0; N_JOINTS],
        }
    }
}

impl Controller for StandingPd {
    fn name(&self) -> &str {
        "stand"
    }

    fn reset(&mut self, obs: &[f32]) {
        for (j, r) in self.reference.iter_mut().enumerate() {
            *r = obs.get(obs::joint_angle(j)).copied().unwrap_or(0.0);
        }
    }

    fn act(&mut self, obs: &[f32], action: &mut [f32]) {
        let pitch = obs.get(obs::PITCH).copied().unwrap_or(0.0);
        for (j, a) in action.iter_mut().enumerate().take(N_JOINTS) {
            let q = obs.get(obs::joint_angle(j)).copied().unwrap_or(0.0);
            let qd = obs.get(obs::joint_speed(j)).copied().unwrap_or(0.0);
            let mut u = self.kp * (self.reference[j] - q) - self.kd * qd;
            if j % 3 == 0 {
                u += self.k_pitch * pitch;
            }
            *a = u.clamp(-1.0, 1.0);
        }
    }
}

/// A controller by its CLI name: `stand`, `zero` or `random` (seeded with `seed`).
pub fn by_name(name: &str, seed: u64) -> Option<Box<dyn Controller>> {
    match name {
        "stand" | "pd" => Some(Box::new(StandingPd::default())),
        "zero" => Some(Box::new(ZeroTorque)),
        "random" => Some(Box::new(RandomController::new(seed))),
        _ => None,
    }
}

/// The names [`by_name`] knows.
pub const NAMES: [&str; 3] = ["stand", "zero", "random"];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_actions_are_in_range_and_reproducible() {
        let (mut a, mut b) = (RandomController::new(3), RandomController::new(3));
        let (mut x, mut y) = ([0.0; 6], [0.0; 6]);
        for _ in 0..100 {
            a.act(&[], &mut x);
            b.act(&[], &mut y);
            assert_eq!(x, y);
            assert!(x.iter().all(|v| (-1.0..1.0).contains(v)));
        }
    }

    #[test]
    fn pd_pushes_back_towards_the_reference() {
        let mut pd = StandingPd::default();
        let mut o = vec![0.0; obs::LEN];
        pd.reset(&o);
        o[obs::joint_angle(1)] = 0.1;
        let mut a = [0.0; 6];
        pd.act(&o, &mut a);
        assert!(a[1] < 0.0 && a[0] == 0.0, "{a:?}");
    }

    #[test]
    fn names_resolve() {
        for n in NAMES {
            assert_eq!(
                by_name(n, 0).map(|c| c.name().to_string()),
                Some(n.to_string())
            );
        }
        assert!(by_name("walk", 0).is_none());
    }
}
