//! Initial states: MATLAB's `walkerResetFcn` and the leg inverse kinematics behind it.

use rand_core::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;

use super::model::{HIP_HEIGHT, LegAngles, SHIN_LENGTH, THIGH_LENGTH};

/// Largest forward displacement of a foot from under the hip, m (`max_displacement_x`).
pub const MAX_FOOT_DISPLACEMENT: f32 = 0.05;
/// Largest initial forward speed, m/s (`max_speed_x`).
pub const MAX_INITIAL_SPEED: f32 = 0.05;

/// The state an episode starts from: joint angles (MATLAB sign), feet flat on the ground.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InitialState {
    /// Right and left leg angles, rad.
    pub legs: [LegAngles; 2],
    /// Torso pitch, rad (positive = leaning forward). MATLAB: always 0.
    pub pitch: f32,
    /// Initial forward velocity of the whole robot, m/s (`vx0`).
    pub vx: f32,
    /// Initial pitch rate of the torso, rad/s (MATLAB `wy0` = 0); the legs keep their angles.
    pub pitch_rate: f32,
}

impl InitialState {
    /// The rest pose: both feet under the hips, 18 cm below them, at rest.
    pub fn rest() -> Self {
        let leg = leg_inverse_kinematics(0.0, -HIP_HEIGHT).unwrap_or_default();
        Self {
            legs: [leg; 2],
            pitch: 0.0,
            vx: 0.0,
            pitch_rate: 0.0,
        }
    }

    /// The initial state [`Env::reset`](crate::plant::Env::reset) of a biped with
    /// `randomize_reset` draws from `seed`.
    pub fn of_seed(seed: u64) -> Self {
        Self::walker_reset(&mut Pcg64Mcg::seed_from_u64(seed))
    }

    /// MATLAB's `walkerResetFcn` in the plane: with probability 1/2 the rest pose; otherwise the
    /// left foot at `dx ~ U(-0.05, 0.05)` m ahead of the hip and the right foot at `-dx`, both
    /// 18 cm below it, and with probability 1/2 of that an initial speed `vx ~ U(-0.05, 0.05)`
    /// m/s. The lateral draws of the 3-D model (`vy0`, foot y) have no planar counterpart.
    pub fn walker_reset(rng: &mut impl Rng) -> Self {
        let mut state = Self::rest();
        if uniform01(rng) < 0.5 {
            if uniform01(rng) < 0.5 {
                state.vx = 2.0 * MAX_INITIAL_SPEED * (uniform01(rng) - 0.5);
            }
            let dx = 2.0 * MAX_FOOT_DISPLACEMENT * (uniform01(rng) - 0.5);
            // dx <= 5 cm keeps the foot within reach (|hip-ankle| <= 18.7 cm < 20 cm).
            let left = leg_inverse_kinematics(dx, -HIP_HEIGHT).unwrap_or_default();
            let right = leg_inverse_kinematics(-dx, -HIP_HEIGHT).unwrap_or_default();
            state.legs = [right, left];
        }
        state
    }
}

/// A uniform sample in [0, 1) from the top 24 bits of a `u32` (exact in `f32`).
pub(crate) fn uniform01(rng: &mut impl Rng) -> f32 {
    (rng.next_u32() >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
}

/// Hip, knee and ankle angles (MATLAB sign) that put the ankle at `(dx, dz)` from the hip
/// (m, x forward, z up) with the knee bent forward (`knee >= 0`) and the foot flat under a level
/// torso (`ankle = -(hip + knee)`); `None` when the point is out of reach. MATLAB's `legInvKin`
/// solves the same two-link problem (it takes `x = -dx` in its own sign).
///
/// With thigh and shin hanging at absolute angles `hip` and `hip + knee` (positive = rotated
/// back), the ankle is `-(L1 sin(hip) + L2 sin(hip + knee), L1 cos(hip) + L2 cos(hip + knee))`:
/// `cos(knee) = (d^2 - L1^2 - L2^2) / (2 L1 L2)` and `hip = psi - atan2(L2 sin knee, L1 + L2 cos
/// knee)`, with `psi = atan2(-dx, -dz)` the direction of the hip-ankle line.
pub fn leg_inverse_kinematics(dx: f32, dz: f32) -> Option<LegAngles> {
    let (l1, l2) = (THIGH_LENGTH, SHIN_LENGTH);
    let d2 = dx * dx + dz * dz;
    let cos_knee = (d2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2);
    if !(-1.0..=1.0).contains(&cos_knee) {
        return None;
    }
    let knee = cos_knee.acos();
    let psi = (-dx).atan2(-dz);
    let hip = psi - (l2 * knee.sin()).atan2(l1 + l2 * knee.cos());
    Some(LegAngles {
        hip,
        knee,
        ankle: -(hip + knee),
    })
}

/// The ankle position relative to the hip for given hip and knee angles (MATLAB sign), m.
pub fn leg_forward_kinematics(leg: &LegAngles) -> (f32, f32) {
    let (l1, l2) = (THIGH_LENGTH, SHIN_LENGTH);
    let shin = leg.hip + leg.knee;
    (
        -(l1 * leg.hip.sin() + l2 * shin.sin()),
        -(l1 * leg.hip.cos() + l2 * shin.cos()),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rest_pose_matches_matlab_leg_inv_kin() {
        // MATLAB: legInvKin(0.1, 0.1, 0, -0.18) -> the row with knee >= 0 is [-0.4513, 0.9028].
        let leg = InitialState::rest().legs[0];
        assert!((leg.hip + 0.4513).abs() < 1e-3, "{leg:?}");
        assert!((leg.knee - 0.9028).abs() < 1e-3, "{leg:?}");
        assert!((leg.ankle + leg.hip + leg.knee).abs() < 1e-6);
    }

    #[test]
    fn inverse_kinematics_reaches_the_target() {
        for dx in [-0.05, -0.02, 0.0, 0.013, 0.05] {
            let leg = leg_inverse_kinematics(dx, -HIP_HEIGHT).expect("in reach");
            let (x, z) = leg_forward_kinematics(&leg);
            assert!(
                (x - dx).abs() < 1e-5 && (z + HIP_HEIGHT).abs() < 1e-5,
                "{dx}: {x} {z}"
            );
            assert!(leg.knee >= 0.0);
        }
        assert!(leg_inverse_kinematics(0.0, -0.25).is_none());
    }

    #[test]
    fn walker_reset_draws_half_from_rest_and_mirrors_the_feet() {
        let mut rng = Pcg64Mcg::seed_from_u64(7);
        let (mut rest, mut moving) = (0, 0);
        for _ in 0..2000 {
            let s = InitialState::walker_reset(&mut rng);
            if s == InitialState::rest() {
                rest += 1;
                continue;
            }
            let (xr, _) = leg_forward_kinematics(&s.legs[0]);
            let (xl, _) = leg_forward_kinematics(&s.legs[1]);
            assert!((xr + xl).abs() < 1e-5 && xl.abs() <= MAX_FOOT_DISPLACEMENT + 1e-6);
            assert!(s.vx.abs() <= MAX_INITIAL_SPEED);
            if s.vx != 0.0 {
                moving += 1;
            }
        }
        assert!((900..1100).contains(&rest), "{rest} of 2000 from rest");
        assert!(
            (400..600).contains(&moving),
            "{moving} of 2000 with a speed"
        );
    }
}
