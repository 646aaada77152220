//! Plant options: what tests, users and domain randomization may vary.

use serde::{Deserialize, Serialize};

use super::model;
use crate::plant::EnvError;

/// When a push ([`BipedOptions::push_impulse`]) comes in an episode.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PushTime {
    /// At a time drawn at reset, uniform over [`PUSH_WINDOW`] times `final_time` (1 to 8 s of
    /// the 10 s episode), from a stream of the reset seed of its own: for one seed, the same
    /// time whatever the push size, and the other draws of the episode as without a push.
    Random,
    /// At this time after the reset, s (rounded down to a control period).
    At(f32),
}

/// The span of a random push time, as fractions of the episode length.
pub const PUSH_WINDOW: [f32; 2] = [0.1, 0.8];

/// Largest push magnitude the plant accepts, N s: 1 N s moves the 0.24 kg robot at 4 m/s.
pub const MAX_PUSH: f32 = 1.0;
/// Largest actuator delay the plant accepts, s (20 control periods).
pub const MAX_ACTUATOR_DELAY: f32 = 0.5;

/// Physical and numerical options of the biped. `Default` is MATLAB's robot
/// (`robotParametersRL.m`, see docs/biped.md) with the physics settings rlfc chose for rapier.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct BipedOptions {
    /// Torso mass, kg. MATLAB: brick 5 x 8 x 8 cm at `density` 500 kg/m^3 = 0.16 kg. The inertia
    /// scales with the mass (same shape).
    pub torso_mass: f32,
    /// Mass of each thigh, kg. MATLAB: cylinder 10 cm x r 0.75 cm at 500 kg/m^3 = 0.00884 kg.
    pub thigh_mass: f32,
    /// Mass of each shin, kg. MATLAB: as the thigh.
    pub shin_mass: f32,
    /// Mass of each foot, kg. MATLAB: brick 5 x 4 x 1 cm at `foot_density` 1000 kg/m^3 plus four
    /// 1 g contact spheres = 0.024 kg.
    pub foot_mass: f32,
    /// Foot-ground Coulomb friction coefficient, for sticking and sliding alike. MATLAB has
    /// `mu_s` = 0.9 (static) and `mu_k` = 0.7 (kinetic); rapier has one coefficient, and 0.8
    /// is within 0.1 of both regimes.
    pub friction: f32,
    /// Joint torque at action 1, N m. MATLAB: `max_torque` = 3.
    pub max_torque: f32,
    /// Time constant of the first-order lag from commanded to applied torque, s. MATLAB:
    /// `motion_time_constant` = 0.01 (the Simulink-PS input filter). 0 applies the command
    /// directly.
    pub torque_time_constant: f32,
    /// Viscous damping of every joint, N m s/rad. MATLAB: `joint_damping` = 1. Applied
    /// implicitly by rapier's multibody solver.
    pub joint_damping: f32,
    /// Translational damping of the torso against the world, N s/m. MATLAB: `world_damping` =
    /// 1e-3 (on the torso's 6-DOF joint).
    pub world_damping: f32,
    /// Rotational damping of the torso against the world, N m s/rad. MATLAB:
    /// `world_rot_damping` = 5e-2.
    pub world_rot_damping: f32,
    /// Gravitational acceleration, m/s^2. MATLAB: 9.80665.
    pub gravity: f32,
    /// Ground slope, rad; positive = uphill in +x. MATLAB: 0 (flat plane). Torso height is
    /// measured vertically above the ground under the torso.
    pub slope: f32,
    /// Standard deviation of Gaussian noise added to every measured observation element (not to
    /// the previous action nor the contact flags), in that element's unit. MATLAB: 0.
    pub obs_noise_std: f32,
    /// Sensor bias: every measured observation element (as for the noise) is off by this much,
    /// in its unit, for the whole episode; the sign of each element's offset is drawn at reset
    /// (+ or - with probability 1/2 each). MATLAB: 0.
    pub obs_bias: f32,
    /// Horizontal impulse on the torso, N s (positive = forward): a push, once per episode, as
    /// the constant force `push_impulse / Ts` through the control period that starts at
    /// [`Self::push_time`]. 0 = no push. MATLAB: none.
    pub push_impulse: f32,
    /// When the push comes.
    pub push_time: PushTime,
    /// Transport delay between the commanded and the applied torque, s (before the torque lag):
    /// the torque command of time `t` enters the lag at `t + delay`; over each physics step the
    /// lag sees the mean of the delayed command (zero before the episode's first command).
    /// MATLAB: 0.
    pub actuator_delay: f32,
    /// Append one contact flag per foot (1 = the foot carried load during the last step) to the
    /// observation. MATLAB: absent; on by default because gait learning benefits from it.
    pub contact_flags: bool,
    /// Randomize the initial state as MATLAB's `walkerResetFcn` (half the episodes from rest,
    /// half with random foot placement and, half of those, a random speed). Off: always the
    /// rest pose.
    pub randomize_reset: bool,
    /// Fix the torso in the air (a test rig): the legs swing freely. For actuator and energy
    /// tests; episodes never terminate on height or pitch.
    pub fixed_torso: bool,
    /// Episode length Tf, s. MATLAB: `Tf` = 10 (400 steps of Ts = 0.025 s). Also sets the
    /// per-step survival reward 25 Ts / Tf.
    pub final_time: f32,
    /// Physics steps per control step (Ts = 0.025 s). rlfc: 3, i.e. 8.33 ms physics steps: feet
    /// stay within 0.6 mm of the ground surface under random torques (1.1 mm at 2 substeps,
    /// 0.3 mm at 5), at 3/5 of the cost of 5; see docs/biped.md.
    pub substeps: u32,
    /// rapier's solver iterations (internal substeps) per physics step. rlfc: 1.
    pub solver_iterations: u32,
    /// rapier's length unit, m: scales its contact tolerances (allowed penetration 0.005 x unit,
    /// prediction distance 0.02 x unit) to the robot's size. rlfc: 0.1.
    pub length_unit: f32,
}

impl Default for BipedOptions {
    fn default() -> Self {
        Self {
            torso_mass: model::torso_mass_matlab(),
            thigh_mass: model::segment_mass_matlab(),
            shin_mass: model::segment_mass_matlab(),
            foot_mass: model::foot_mass_matlab(),
            friction: 0.8,
            max_torque: 3.0,
            torque_time_constant: 0.01,
            joint_damping: 1.0,
            world_damping: 1e-3,
            world_rot_damping: 5e-2,
            gravity: 9.80665,
            slope: 0.0,
            obs_noise_std: 0.0,
            obs_bias: 0.0,
            push_impulse: 0.0,
            push_time: PushTime::Random,
            actuator_delay: 0.0,
            contact_flags: true,
            randomize_reset: true,
            fixed_torso: false,
            final_time: 10.0,
            substeps: 3,
            solver_iterations: 1,
            length_unit: 0.1,
        }
    }
}

/// Largest gravitational acceleration in magnitude, m/s^2: about 10 g.
pub const MAX_GRAVITY: f32 = 100.0;
/// Longest episode, s: an hour, 144,000 control steps, every one of them recorded by a render.
pub const MAX_FINAL_TIME: f32 = 3600.0;

impl BipedOptions {
    /// Refuses options the plant cannot simulate meaningfully, naming the first bad field.
    pub fn validate(&self) -> Result<(), EnvError> {
        let positive = [
            ("torso_mass", self.torso_mass),
            ("thigh_mass", self.thigh_mass),
            ("shin_mass", self.shin_mass),
            ("foot_mass", self.foot_mass),
            ("final_time", self.final_time),
            ("length_unit", self.length_unit),
        ];
        for (name, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(invalid(name, format!("{value} is not a positive number")));
            }
        }
        let non_negative = [
            ("friction", self.friction),
            ("torque_time_constant", self.torque_time_constant),
            ("joint_damping", self.joint_damping),
            ("world_damping", self.world_damping),
            ("world_rot_damping", self.world_rot_damping),
            ("obs_noise_std", self.obs_noise_std),
            ("obs_bias", self.obs_bias),
        ];
        for (name, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(invalid(name, format!("{value} is not a number >= 0")));
            }
        }
        // Caps far beyond the robot's range (MATLAB: 9.81 m/s^2, 10 s). A huge torque stays
        // allowed: it ends in a reported physics fault (tests/biped_termination.rs), and the
        // drawing of a robot flung far caps its ground marks.
        let capped = [
            ("max_torque", self.max_torque, 0.0, f32::MAX),
            ("gravity", self.gravity, -MAX_GRAVITY, MAX_GRAVITY),
            ("final_time", self.final_time, 0.0, MAX_FINAL_TIME),
        ];
        for (name, value, min, max) in capped {
            if !(value.is_finite() && (min..=max).contains(&value)) {
                return Err(invalid(
                    name,
                    format!("{value:?} is outside [{min}, {max}]"),
                ));
            }
        }
        if !(self.slope.is_finite() && self.slope.abs() < 0.5) {
            return Err(invalid(
                "slope",
                format!("{} rad is outside (-0.5, 0.5)", self.slope),
            ));
        }
        if !(self.push_impulse.is_finite() && self.push_impulse.abs() <= MAX_PUSH) {
            return Err(invalid(
                "push_impulse",
                format!(
                    "{} N s is outside [-{MAX_PUSH}, {MAX_PUSH}]",
                    self.push_impulse
                ),
            ));
        }
        if let PushTime::At(t) = self.push_time
            && !(t.is_finite() && (0.0..self.final_time).contains(&t))
        {
            return Err(invalid(
                "push_time",
                format!("{t} s is outside [0, {}) (the episode)", self.final_time),
            ));
        }
        if !(self.actuator_delay.is_finite()
            && (0.0..=MAX_ACTUATOR_DELAY).contains(&self.actuator_delay))
        {
            return Err(invalid(
                "actuator_delay",
                format!(
                    "{} s is outside [0, {MAX_ACTUATOR_DELAY}]",
                    self.actuator_delay
                ),
            ));
        }
        if !(1..=1000).contains(&self.substeps) {
            return Err(invalid(
                "substeps",
                format!("{} is not in 1..=1000", self.substeps),
            ));
        }
        if !(1..=100).contains(&self.solver_iterations) {
            return Err(invalid(
                "solver_iterations",
                format!("{} is not in 1..=100", self.solver_iterations),
            ));
        }
        Ok(())
    }
}

fn invalid(name: &'static str, reason: String) -> EnvError {
    EnvError::InvalidOption { name, reason }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid() {
        assert_eq!(BipedOptions::default().validate(), Ok(()));
    }

    #[test]
    fn a_bad_field_is_named() {
        let options = BipedOptions {
            friction: f32::NAN,
            ..BipedOptions::default()
        };
        match options.validate() {
            Err(EnvError::InvalidOption { name, .. }) => assert_eq!(name, "friction"),
            other => panic!("expected InvalidOption, got {other:?}"),
        }
        let options = BipedOptions {
            substeps: 0,
            ..BipedOptions::default()
        };
        assert!(matches!(
            options.validate(),
            Err(EnvError::InvalidOption {
                name: "substeps",
                ..
            })
        ));
    }
}
