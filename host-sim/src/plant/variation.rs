//! Plant variations: the parameters that robustness sweeps and domain randomization move away
//! from the nominal plant ([`Axis`]), ranges of them ([`AxisRange`]) and the per-episode draw
//! of a randomized training run ([`Randomization`]).
//!
//! The axes are the biped's (the one plant that has them); a variation is a list of
//! `(axis, value)` pairs applied on top of the options a plant was built with
//! ([`crate::plant::Env::vary`]), in [`Axis::ALL`] order.

use std::fmt;
use std::str::FromStr;

use rand_core::SeedableRng;
use rand_pcg::Pcg64Mcg;
use serde::{Deserialize, Serialize};

use super::biped::{BipedOptions, PushTime};
use crate::bounds::{self, OptionError};

/// One parameter of the plant that a sweep or a randomization varies.
#[derive(
    Clone,
    Copy,
    Debug,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Hash,
    Serialize,
    Deserialize,
    clap::ValueEnum,
)]
#[serde(rename_all = "kebab-case")]
pub enum Axis {
    /// Every body's mass (and inertia) as a multiple of the nominal, x.
    Mass,
    /// The torso's mass, kg (MATLAB 0.16); applied after `mass`.
    TorsoMass,
    /// The foot-ground friction coefficient (rlfc 0.8).
    Friction,
    /// The ground slope, degrees (positive = uphill).
    Slope,
    /// A push: horizontal impulse on the torso, N s (positive = forward).
    Push,
    /// When the push comes, s after the reset (nominal: a random time).
    PushTime,
    /// Gaussian sensor noise, standard deviation in each observation's unit.
    Noise,
    /// Sensor bias, in each observation's unit (sign drawn per element).
    Bias,
    /// Actuator delay, s.
    Delay,
    /// Time constant of the torque lag, s (MATLAB 0.01).
    Lag,
    /// Actuator strength: the torque at action 1 as a multiple of the nominal 3 N m, x.
    Strength,
    /// Gravitational acceleration, m/s^2 (9.80665).
    Gravity,
}

impl Axis {
    /// Every axis, in the order a variation applies them.
    pub const ALL: [Axis; 12] = [
        Axis::Mass,
        Axis::TorsoMass,
        Axis::Friction,
        Axis::Slope,
        Axis::Push,
        Axis::PushTime,
        Axis::Noise,
        Axis::Bias,
        Axis::Delay,
        Axis::Lag,
        Axis::Strength,
        Axis::Gravity,
    ];

    /// The name on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            Axis::Mass => "mass",
            Axis::TorsoMass => "torso-mass",
            Axis::Friction => "friction",
            Axis::Slope => "slope",
            Axis::Push => "push",
            Axis::PushTime => "push-time",
            Axis::Noise => "noise",
            Axis::Bias => "bias",
            Axis::Delay => "delay",
            Axis::Lag => "lag",
            Axis::Strength => "strength",
            Axis::Gravity => "gravity",
        }
    }

    /// The unit of the axis's values.
    pub fn unit(self) -> &'static str {
        match self {
            Axis::Mass | Axis::Strength => "x nominal",
            Axis::TorsoMass => "kg",
            Axis::Friction => "-",
            Axis::Slope => "deg",
            Axis::Push => "N s",
            Axis::PushTime | Axis::Delay | Axis::Lag => "s",
            Axis::Noise | Axis::Bias => "obs. unit",
            Axis::Gravity => "m/s^2",
        }
    }

    /// The unit after a number in a message: ` kg`, or nothing for a dimensionless axis.
    pub fn unit_suffix(self) -> String {
        match self.unit() {
            "-" => String::new(),
            u => format!(" {u}"),
        }
    }

    /// The values the axis accepts, `[lo, hi]`, for the base options `base` (a push time must
    /// fall inside the episode). The plant could simulate some values outside (a heavier
    /// robot); these bounds keep a sweep or a randomization within a sensible plant.
    pub fn allowed(self, base: &BipedOptions) -> [f32; 2] {
        match self {
            Axis::Mass => [0.1, 10.0],
            Axis::TorsoMass => [0.01, 2.0],
            Axis::Friction => [0.0, 5.0],
            Axis::Slope => [-25.0, 25.0],
            Axis::Push => [
                -super::biped::options::MAX_PUSH,
                super::biped::options::MAX_PUSH,
            ],
            // The last control period of the episode is the latest a push can act in.
            Axis::PushTime => [0.0, base.final_time - super::biped::SAMPLE_TIME],
            Axis::Noise | Axis::Bias => [0.0, 1.0],
            Axis::Delay => [0.0, super::biped::options::MAX_ACTUATOR_DELAY],
            Axis::Lag => [0.0, 0.5],
            Axis::Strength => [0.0, 10.0],
            Axis::Gravity => [0.0, 30.0],
        }
    }

    /// The value of the axis in `options` measured against `base` (mass and strength as
    /// multiples of the base's); `None` for a push time drawn at random.
    pub fn value(self, options: &BipedOptions, base: &BipedOptions) -> Option<f32> {
        Some(match self {
            Axis::Mass => options.thigh_mass / base.thigh_mass,
            Axis::TorsoMass => options.torso_mass,
            Axis::Friction => options.friction,
            Axis::Slope => options.slope.to_degrees(),
            Axis::Push => options.push_impulse,
            Axis::PushTime => match options.push_time {
                PushTime::Random => return None,
                PushTime::At(t) => t,
            },
            Axis::Noise => options.obs_noise_std,
            Axis::Bias => options.obs_bias,
            Axis::Delay => options.actuator_delay,
            Axis::Lag => options.torque_time_constant,
            Axis::Strength => options.max_torque / base.max_torque,
            Axis::Gravity => options.gravity,
        })
    }

    /// Sets the axis to `value` in `options`, whose unvaried values are `base`'s.
    pub fn apply(self, options: &mut BipedOptions, base: &BipedOptions, value: f32) {
        match self {
            Axis::Mass => {
                options.torso_mass = base.torso_mass * value;
                options.thigh_mass = base.thigh_mass * value;
                options.shin_mass = base.shin_mass * value;
                options.foot_mass = base.foot_mass * value;
            }
            Axis::TorsoMass => options.torso_mass = value,
            Axis::Friction => options.friction = value,
            Axis::Slope => options.slope = value.to_radians(),
            Axis::Push => options.push_impulse = value,
            Axis::PushTime => options.push_time = PushTime::At(value),
            Axis::Noise => options.obs_noise_std = value,
            Axis::Bias => options.obs_bias = value,
            Axis::Delay => options.actuator_delay = value,
            Axis::Lag => options.torque_time_constant = value,
            Axis::Strength => options.max_torque = base.max_torque * value,
            Axis::Gravity => options.gravity = value,
        }
    }

    /// Checks `value` against [`Axis::allowed`]; the error names the axis, the value and the
    /// range.
    pub fn check(self, value: f32, base: &BipedOptions) -> Result<(), VariationError> {
        let [lo, hi] = self.allowed(base);
        if value.is_finite() && (lo..=hi).contains(&value) {
            Ok(())
        } else {
            Err(VariationError::OutOfRange {
                axis: self,
                value,
                lo,
                hi,
            })
        }
    }
}

impl VariationError {
    /// The error as an out-of-range `option` given as `given` ([`crate::bounds`]'s one line):
    /// a value outside an axis's range names the axis after the option (`randomize mass = 20
    /// is out of range: a number in [0.1, 10] x nominal`), other errors give their own reason.
    pub fn option_error(&self, option: &str, given: impl fmt::Display) -> OptionError {
        match *self {
            VariationError::OutOfRange {
                axis,
                value,
                lo,
                hi,
            } => OptionError::new(
                format!("{option} {axis}"),
                bounds::show(value),
                format!("a number in [{lo}, {hi}]{}", axis.unit_suffix()),
            ),
            ref other => OptionError::new(option, given, other.to_string()),
        }
    }
}

impl fmt::Display for Axis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Axis {
    type Err = VariationError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Axis::ALL
            .into_iter()
            .find(|a| a.name() == s.trim())
            .ok_or_else(|| VariationError::UnknownAxis(s.trim().to_string()))
    }
}

/// Options of the base plant that the variation of `variation` turns into, in
/// [`Axis::ALL`] order. The values are not checked here (see [`Axis::check`]); the plant
/// validates the result when it is built.
pub fn apply(base: &BipedOptions, variation: &[(Axis, f32)]) -> BipedOptions {
    let mut options = *base;
    for axis in Axis::ALL {
        for &(_, value) in variation.iter().filter(|(a, _)| *a == axis) {
            axis.apply(&mut options, base, value);
        }
    }
    options
}

/// A variation, a range or a randomization is unusable.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum VariationError {
    /// The axis name is not one of [`Axis::ALL`].
    #[error("unknown axis `{0}`: choose one of {names}", names = axis_names())]
    UnknownAxis(String),
    /// The text is not `AXIS=LO:HI` (or `AXIS=LO:HI:N` where points are allowed).
    #[error("`{text}` is not {expected}")]
    Syntax {
        /// What was given.
        text: String,
        /// The form expected.
        expected: &'static str,
    },
    /// A value is outside the axis's allowed range.
    #[error("{axis} = {value} is outside the allowed range [{lo}, {hi}]{unit}", unit = axis.unit_suffix())]
    OutOfRange {
        /// The axis.
        axis: Axis,
        /// The value given.
        value: f32,
        /// Smallest allowed.
        lo: f32,
        /// Largest allowed.
        hi: f32,
    },
    /// The range's bounds are in the wrong order.
    #[error("{axis} = {lo}:{hi}: the lower bound is above the upper one")]
    Reversed {
        /// The axis.
        axis: Axis,
        /// Lower bound given.
        lo: f32,
        /// Upper bound given.
        hi: f32,
    },
    /// The same axis was given twice.
    #[error("{0} is given twice")]
    Repeated(Axis),
    /// A sweep's number of points is out of range.
    #[error("{axis}: {points} points is outside the allowed range [1, {MAX_POINTS}]")]
    Points {
        /// The axis.
        axis: Axis,
        /// Points given.
        points: usize,
    },
}

fn axis_names() -> String {
    Axis::ALL.map(Axis::name).join(", ")
}

/// Most points of one swept axis (a pair of axes is the square of it).
pub const MAX_POINTS: usize = 101;

/// A closed range of one axis, `lo <= hi`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AxisRange {
    /// The axis.
    pub axis: Axis,
    /// Lower bound, in the axis's unit.
    pub lo: f32,
    /// Upper bound, in the axis's unit.
    pub hi: f32,
}

impl AxisRange {
    /// Parses `AXIS=LO:HI` and checks it against the axis's allowed range for `base`.
    pub fn parse(text: &str, base: &BipedOptions) -> Result<Self, VariationError> {
        let (range, points) = parse_range(text, "AXIS=LO:HI")?;
        if points.is_some() {
            return Err(VariationError::Syntax {
                text: text.to_string(),
                expected: "AXIS=LO:HI",
            });
        }
        range.check(base)?;
        Ok(range)
    }

    /// Checks the bounds against the axis's allowed range and each other.
    pub fn check(&self, base: &BipedOptions) -> Result<(), VariationError> {
        self.axis.check(self.lo, base)?;
        self.axis.check(self.hi, base)?;
        if self.lo > self.hi {
            return Err(VariationError::Reversed {
                axis: self.axis,
                lo: self.lo,
                hi: self.hi,
            });
        }
        Ok(())
    }

    /// `points` evenly spaced values from `lo` to `hi` (both included; `lo` alone for 1).
    pub fn points(&self, points: usize) -> Vec<f32> {
        if points <= 1 {
            return vec![self.lo];
        }
        let (lo, hi) = (f64::from(self.lo), f64::from(self.hi));
        (0..points)
            .map(|i| (lo + (hi - lo) * i as f64 / (points - 1) as f64) as f32)
            .collect()
    }
}

impl fmt::Display for AxisRange {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}={}:{}", self.axis, self.lo, self.hi)
    }
}

/// Parses `AXIS=LO:HI` or `AXIS=LO:HI:N`, without range checks.
pub(crate) fn parse_range(
    text: &str,
    expected: &'static str,
) -> Result<(AxisRange, Option<usize>), VariationError> {
    let syntax = || VariationError::Syntax {
        text: text.to_string(),
        expected,
    };
    let (name, bounds) = text.split_once('=').ok_or_else(syntax)?;
    let axis: Axis = name.parse()?;
    let parts: Vec<&str> = bounds.split(':').map(str::trim).collect();
    let number = |s: &str| s.parse::<f32>().map_err(|_| syntax());
    let (lo, hi, points) = match parts.as_slice() {
        [lo, hi] => (number(lo)?, number(hi)?, None),
        [lo, hi, n] => (
            number(lo)?,
            number(hi)?,
            Some(n.parse::<usize>().map_err(|_| syntax())?),
        ),
        _ => return Err(syntax()),
    };
    Ok((AxisRange { axis, lo, hi }, points))
}

/// Domain randomization of a training run: per episode, every listed axis takes a value drawn
/// uniformly from its range, independently of the others. Empty: the nominal plant.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Randomization {
    /// The randomized axes, each once.
    pub ranges: Vec<AxisRange>,
}

impl Randomization {
    /// Parses `AXIS=LO:HI,AXIS=LO:HI,...` (an empty text is no randomization) and checks it.
    pub fn parse(text: &str, base: &BipedOptions) -> Result<Self, VariationError> {
        let ranges = text
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(|s| AxisRange::parse(s, base))
            .collect::<Result<Vec<_>, _>>()?;
        let r = Self { ranges };
        r.check(base)?;
        Ok(r)
    }

    /// No axis is randomized.
    pub fn is_empty(&self) -> bool {
        self.ranges.is_empty()
    }

    /// Checks every range and that no axis appears twice.
    pub fn check(&self, base: &BipedOptions) -> Result<(), VariationError> {
        for (i, r) in self.ranges.iter().enumerate() {
            r.check(base)?;
            if self.ranges[..i].iter().any(|o| o.axis == r.axis) {
                return Err(VariationError::Repeated(r.axis));
            }
        }
        Ok(())
    }

    /// The variation of one episode, drawn from a generator seeded with `seed`: one uniform
    /// value per range, in the order given. The draw depends on `seed` alone, so a resumed
    /// run draws what the uninterrupted one would have.
    pub fn draw(&self, seed: u64) -> Vec<(Axis, f32)> {
        let mut rng = Pcg64Mcg::seed_from_u64(seed);
        self.ranges
            .iter()
            .map(|r| {
                let u = super::biped::reset::uniform01(&mut rng);
                (r.axis, r.lo + (r.hi - r.lo) * u)
            })
            .collect()
    }
}

impl FromStr for Randomization {
    type Err = VariationError;

    /// [`Randomization::parse`] against the default biped (a command-line value).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::parse(s, &BipedOptions::default())
    }
}

impl fmt::Display for Randomization {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let parts: Vec<String> = self.ranges.iter().map(ToString::to_string).collect();
        f.write_str(&parts.join(","))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axes_parse_by_name_and_apply_against_the_base() {
        let base = BipedOptions::default();
        for axis in Axis::ALL {
            assert_eq!(axis.name().parse::<Axis>(), Ok(axis));
        }
        let err = "weight".parse::<Axis>().unwrap_err().to_string();
        assert!(
            err.contains("weight") && err.contains("torso-mass"),
            "{err}"
        );
        let o = apply(&base, &[(Axis::Mass, 2.0), (Axis::Slope, 3.0)]);
        assert_eq!(o.foot_mass, 2.0 * base.foot_mass);
        assert!((Axis::Slope.value(&o, &base).unwrap() - 3.0).abs() < 1e-5);
        assert_eq!(Axis::Mass.value(&o, &base), Some(2.0));
        // The torso mass is applied after the mass scale, whatever the order given.
        let o = apply(&base, &[(Axis::TorsoMass, 0.3), (Axis::Mass, 2.0)]);
        assert_eq!(o.torso_mass, 0.3);
        assert_eq!(Axis::PushTime.value(&base, &base), None);
    }

    #[test]
    fn ranges_are_checked_with_the_axis_value_and_bounds_in_the_message() {
        let base = BipedOptions::default();
        let r = AxisRange::parse("mass=0.7:1.3", &base).unwrap();
        assert_eq!((r.axis, r.lo, r.hi), (Axis::Mass, 0.7, 1.3));
        let err = AxisRange::parse("friction=-1:1", &base)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("friction = -1") && err.contains("[0, 5]"),
            "{err}"
        );
        let err = AxisRange::parse("push-time=0:10", &base)
            .unwrap_err()
            .to_string();
        assert!(err.contains("[0, 9.975]"), "{err}");
        for bad in ["mass", "mass=1", "mass=a:b", "mass=1:2:3", "mass=NaN:1"] {
            assert!(AxisRange::parse(bad, &base).is_err(), "{bad}");
        }
        assert!(matches!(
            AxisRange::parse("slope=5:-5", &base),
            Err(VariationError::Reversed { .. })
        ));
        assert_eq!(
            AxisRange::parse("slope=-5:5", &base).unwrap().points(3),
            vec![-5.0, 0.0, 5.0]
        );
    }

    #[test]
    fn a_randomization_draws_each_axis_within_its_range_from_the_seed_alone() {
        let base = BipedOptions::default();
        let r = Randomization::parse("mass=0.7:1.3, slope=-5:5", &base).unwrap();
        assert_eq!(r.to_string(), "mass=0.7:1.3,slope=-5:5");
        assert_eq!(r.draw(9), r.draw(9));
        assert_ne!(r.draw(9), r.draw(10));
        for seed in 0..200 {
            let v = r.draw(seed);
            assert!((0.7..=1.3).contains(&v[0].1) && (-5.0..=5.0).contains(&v[1].1));
        }
        assert!(Randomization::parse("", &base).unwrap().is_empty());
        assert_eq!(
            Randomization::parse("mass=1:1,mass=1:2", &base),
            Err(VariationError::Repeated(Axis::Mass))
        );
    }
}
