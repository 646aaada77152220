//! The biped's plant options as command-line flags: one set, shared by every command that builds
//! a biped (`rlfc eval`, `rlfc render`, `rlfc robustness`, `rlfc hil --plant biped`), validated
//! in one place.

use clap::Args;

use super::BipedOptions;
use super::options::MAX_FINAL_TIME;
use crate::bounds::{self, OptionError};
use crate::plant::{Axis, EnvError};

/// Biped plant flags; each overrides one [`BipedOptions`] field (defaults: MATLAB's robot).
#[derive(Clone, Debug, Default, PartialEq, Args)]
pub struct PlantFlags {
    /// Multiply every body's mass (and inertia) by this factor.
    #[arg(long, allow_hyphen_values = true)]
    pub mass_scale: Option<f32>,
    /// Torso mass, kg (MATLAB 0.16); applied after --mass-scale.
    #[arg(long, allow_hyphen_values = true)]
    pub torso_mass: Option<f32>,
    /// Foot-ground friction coefficient (rlfc 0.8; MATLAB static 0.9, kinetic 0.7).
    #[arg(long, allow_hyphen_values = true)]
    pub friction: Option<f32>,
    /// Ground slope, degrees (positive = uphill).
    #[arg(long, allow_hyphen_values = true)]
    pub slope_deg: Option<f32>,
    /// A push: horizontal impulse on the torso, N s (positive = forward), once per episode.
    #[arg(long, allow_hyphen_values = true)]
    pub push: Option<f32>,
    /// When the push comes, s after the reset (default: a random time from the reset seed,
    /// 1 to 8 s of the 10 s episode).
    #[arg(long, allow_hyphen_values = true)]
    pub push_time: Option<f32>,
    /// Gaussian sensor noise, standard deviation in each observation's unit.
    #[arg(long, allow_hyphen_values = true)]
    pub obs_noise: Option<f32>,
    /// Sensor bias in each observation's unit (each element's sign drawn at reset).
    #[arg(long, allow_hyphen_values = true)]
    pub obs_bias: Option<f32>,
    /// Actuator delay between command and torque, s.
    #[arg(long, allow_hyphen_values = true)]
    pub actuator_delay: Option<f32>,
    /// Torque lag time constant, s (MATLAB 0.01).
    #[arg(long, allow_hyphen_values = true)]
    pub torque_time_constant: Option<f32>,
    /// Actuator strength: torque at action 1 as a multiple of --max-torque.
    #[arg(long, allow_hyphen_values = true)]
    pub torque_scale: Option<f32>,
    /// Joint torque at action 1, N m (MATLAB 3).
    #[arg(long, allow_hyphen_values = true)]
    pub max_torque: Option<f32>,
    /// Joint damping, N m s/rad (MATLAB 1).
    #[arg(long, allow_hyphen_values = true)]
    pub joint_damping: Option<f32>,
    /// Gravitational acceleration, m/s^2 (9.80665).
    #[arg(long, allow_hyphen_values = true)]
    pub gravity: Option<f32>,
    /// Episode length, s (MATLAB Tf = 10).
    #[arg(long, allow_hyphen_values = true)]
    pub final_time: Option<f32>,
    /// Always start from the rest pose (no walkerResetFcn randomization).
    #[arg(long)]
    pub rest_start: bool,
    /// Leave the foot contact flags out of the observation (MATLAB's layout).
    #[arg(long)]
    pub no_contact_flags: bool,
    /// Physics steps per 25 ms control step (3).
    #[arg(long)]
    pub substeps: Option<u32>,
}

/// Largest joint damping the flags accept, N m s/rad (100 x MATLAB's).
pub const MAX_JOINT_DAMPING: f32 = 100.0;
/// Most physics steps per control step the flags accept (10 x rlfc's 3 is plenty).
pub const MAX_SUBSTEPS: u32 = 30;

impl PlantFlags {
    /// No flag given: the default plant.
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }

    /// The options these flags describe, on top of the defaults; a value outside its allowed
    /// range is refused naming the flag, the value and the range ([`crate::bounds`]).
    pub fn options(&self) -> Result<BipedOptions, EnvError> {
        let mut o = BipedOptions::default();
        if let Some(t) = self.final_time {
            if !(t > 0.0 && t <= MAX_FINAL_TIME) {
                return Err(OptionError::new(
                    "--final-time",
                    bounds::show(t),
                    format!("a number in (0, {MAX_FINAL_TIME}] s"),
                )
                .into());
            }
            o.final_time = t;
        }
        if let Some(t) = self.max_torque {
            // No cap: a huge torque ends the episode in a reported physics fault.
            bounds::non_negative("--max-torque", t)?;
            o.max_torque = t;
        }
        if let Some(d) = self.joint_damping {
            check("--joint-damping", d, [0.0, MAX_JOINT_DAMPING], " N m s/rad")?;
            o.joint_damping = d;
        }
        if let Some(n) = self.substeps {
            bounds::count("--substeps", n as usize, 1, MAX_SUBSTEPS as usize)?;
            o.substeps = n;
        }
        o.randomize_reset = !self.rest_start;
        o.contact_flags = !self.no_contact_flags;
        // The axes vary this base: mass and strength as multiples of it.
        let base = o;
        for (flag, axis, value) in self.axis_values() {
            let [lo, hi] = axis.allowed(&base);
            check(flag, value, [lo, hi], &axis.unit_suffix())?;
            axis.apply(&mut o, &base, value);
        }
        o.validate()?;
        Ok(o)
    }

    /// The flags that are variation axes, with their values, in [`Axis::ALL`] order.
    fn axis_values(&self) -> Vec<(&'static str, Axis, f32)> {
        [
            ("--mass-scale", Axis::Mass, self.mass_scale),
            ("--torso-mass", Axis::TorsoMass, self.torso_mass),
            ("--friction", Axis::Friction, self.friction),
            ("--slope-deg", Axis::Slope, self.slope_deg),
            ("--push", Axis::Push, self.push),
            ("--push-time", Axis::PushTime, self.push_time),
            ("--obs-noise", Axis::Noise, self.obs_noise),
            ("--obs-bias", Axis::Bias, self.obs_bias),
            ("--actuator-delay", Axis::Delay, self.actuator_delay),
            (
                "--torque-time-constant",
                Axis::Lag,
                self.torque_time_constant,
            ),
            ("--torque-scale", Axis::Strength, self.torque_scale),
            ("--gravity", Axis::Gravity, self.gravity),
        ]
        .into_iter()
        .filter_map(|(flag, axis, v)| v.map(|v| (flag, axis, v)))
        .collect()
    }
}

/// `value` in `[lo, hi]`, or the error naming the flag, the value and the range.
fn check(flag: &str, value: f32, [lo, hi]: [f32; 2], unit: &str) -> Result<(), OptionError> {
    if value.is_finite() && (lo..=hi).contains(&value) {
        return Ok(());
    }
    Err(OptionError::new(
        flag,
        bounds::show(value),
        format!("a number in [{lo}, {hi}]{unit}"),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::biped::PushTime;

    #[test]
    fn flags_set_their_fields_and_bad_values_name_flag_value_and_range() {
        let flags = PlantFlags {
            mass_scale: Some(1.2),
            push: Some(-0.05),
            push_time: Some(3.0),
            torque_scale: Some(0.5),
            actuator_delay: Some(0.02),
            ..PlantFlags::default()
        };
        let o = flags.options().unwrap();
        let d = BipedOptions::default();
        assert_eq!(o.foot_mass, 1.2 * d.foot_mass);
        assert_eq!((o.push_impulse, o.push_time), (-0.05, PushTime::At(3.0)));
        assert_eq!(o.max_torque, 1.5);
        assert_eq!(o.actuator_delay, 0.02);
        assert!(PlantFlags::default().is_default());
        assert_eq!(PlantFlags::default().options().unwrap(), d);

        let cases: [(PlantFlags, &str, &str); 6] = [
            (
                PlantFlags {
                    friction: Some(-0.1),
                    ..PlantFlags::default()
                },
                "--friction",
                "--friction = -0.1 is out of range: a number in [0, 5]",
            ),
            (
                PlantFlags {
                    max_torque: Some(-1.0),
                    ..PlantFlags::default()
                },
                "--max-torque",
                "-1 is out of range: a finite number >= 0",
            ),
            (
                PlantFlags {
                    gravity: Some(f32::NAN),
                    ..PlantFlags::default()
                },
                "--gravity",
                "NaN is out of range",
            ),
            (
                PlantFlags {
                    final_time: Some(0.0),
                    ..PlantFlags::default()
                },
                "--final-time",
                "(0, 3600] s",
            ),
            (
                PlantFlags {
                    push_time: Some(12.0),
                    ..PlantFlags::default()
                },
                "--push-time",
                "[0, 9.975] s",
            ),
            (
                PlantFlags {
                    substeps: Some(0),
                    ..PlantFlags::default()
                },
                "--substeps",
                "1..=30",
            ),
        ];
        for (flags, name, text) in cases {
            let err = flags.options().unwrap_err();
            let msg = err.to_string();
            assert!(
                matches!(&err, EnvError::Option(e) if e.option == name),
                "{msg}"
            );
            assert!(msg.contains(text), "{msg}");
        }
    }
}
