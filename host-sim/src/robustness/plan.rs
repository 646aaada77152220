//! What a robustness study measures: sweeps of one axis, pairs of axes, a full grid, and the
//! points (plant variations) they expand to.

use serde::{Deserialize, Serialize};

use crate::plant::biped::BipedOptions;
use crate::plant::variation::{MAX_POINTS, parse_range};
use crate::plant::{Axis, AxisRange, VariationError};

/// One axis swept over evenly spaced points.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sweep {
    /// The axis and its range.
    pub range: AxisRange,
    /// Points from `lo` to `hi`, both included.
    pub points: usize,
}

impl Sweep {
    /// Parses `AXIS=LO:HI:N` (or `AXIS=LO:HI` with the axis's default number of points) and
    /// checks it against the axis's allowed range for `base`.
    pub fn parse(text: &str, base: &BipedOptions) -> Result<Self, VariationError> {
        let (range, points) = parse_range(text, "AXIS=LO:HI or AXIS=LO:HI:N")?;
        let sweep = Sweep {
            range,
            points: points.unwrap_or_else(|| default_sweep(range.axis).points),
        };
        sweep.check(base)?;
        Ok(sweep)
    }

    /// Checks the range and the number of points.
    pub fn check(&self, base: &BipedOptions) -> Result<(), VariationError> {
        self.range.check(base)?;
        if !(1..=MAX_POINTS).contains(&self.points) {
            return Err(VariationError::Points {
                axis: self.range.axis,
                points: self.points,
            });
        }
        Ok(())
    }

    /// The swept values, in increasing order; the nominal value of `base` is added when it
    /// lies inside the range and is not one of them, so that every sweep measures the nominal
    /// plant.
    pub fn values(&self, base: &BipedOptions) -> Vec<f32> {
        let mut values = self.range.points(self.points);
        if let Some(nominal) = self.range.axis.value(base, base)
            && (self.range.lo..=self.range.hi).contains(&nominal)
            && !values
                .iter()
                .any(|v| (v - nominal).abs() <= 1e-6 * nominal.abs().max(1.0))
        {
            values.push(nominal);
            values.sort_by(f32::total_cmp);
        }
        values
    }

    /// The same range with `points` points.
    pub fn with_points(&self, points: usize) -> Self {
        Self { points, ..*self }
    }
}

/// The default sweep of each axis: from the nominal plant past where the committed TD3 policy
/// stops walking (docs/results/robustness/), in steps that keep a study of every axis within
/// a few minutes on 2 cores.
pub fn default_sweep(axis: Axis) -> Sweep {
    let (lo, hi, points) = match axis {
        Axis::Mass => (0.4, 2.0, 17),
        Axis::TorsoMass => (0.08, 0.48, 11),
        Axis::Friction => (0.1, 1.2, 12),
        Axis::Slope => (-16.0, 16.0, 17),
        Axis::Push => (-0.32, 0.16, 25),
        Axis::PushTime => (1.0, 8.0, 8),
        Axis::Noise => (0.0, 0.3, 11),
        Axis::Bias => (0.0, 0.3, 11),
        Axis::Delay => (0.0, 0.1, 13),
        Axis::Lag => (0.0, 0.12, 13),
        Axis::Strength => (0.3, 1.5, 13),
        Axis::Gravity => (5.0, 15.0, 11),
    };
    sweep(axis, lo, hi, points)
}

/// The default range of each axis in a pair's grid: coarser than its sweep, 7 or 8 points.
pub fn default_pair_sweep(axis: Axis) -> Sweep {
    let (lo, hi, points) = match axis {
        Axis::Mass => (0.4, 1.6, 7),
        Axis::Friction => (0.2, 1.4, 7),
        Axis::Push => (-0.3, 0.12, 8),
        Axis::PushTime => (1.0, 8.0, 8),
        Axis::Slope => (-12.0, 12.0, 7),
        _ => {
            let s = default_sweep(axis);
            return s.with_points(7);
        }
    };
    sweep(axis, lo, hi, points)
}

fn sweep(axis: Axis, lo: f32, hi: f32, points: usize) -> Sweep {
    Sweep {
        range: AxisRange { axis, lo, hi },
        points,
    }
}

/// The axes swept one at a time when none are chosen: all but the push time (which needs a
/// push; it is swept in the push x push-time pair).
pub fn default_axes() -> Vec<Axis> {
    Axis::ALL
        .into_iter()
        .filter(|a| *a != Axis::PushTime)
        .collect()
}

/// The axes of the robustness section of a Task 13 report (`rlfc task13 --robustness`): the
/// plant's mass, the floor, pushes and the sensing and actuation the board changes.
pub fn task13_axes() -> Vec<Axis> {
    vec![
        Axis::Mass,
        Axis::Friction,
        Axis::Slope,
        Axis::Push,
        Axis::Noise,
        Axis::Delay,
    ]
}

/// The pairs swept on a grid when none are chosen (the issue's: mass x friction, push size x
/// push time).
pub const DEFAULT_PAIRS: [(Axis, Axis); 2] =
    [(Axis::Mass, Axis::Friction), (Axis::Push, Axis::PushTime)];

/// Two axes swept together on a grid.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PairSweep {
    /// The horizontal axis of the heat map.
    pub x: Sweep,
    /// The vertical axis.
    pub y: Sweep,
}

/// Which part of a study a point belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Group {
    /// The base plant itself.
    Nominal,
    /// The sweep of one axis (index into the study's sweeps).
    Sweep(usize),
    /// A pair (index into the study's pairs).
    Pair(usize),
    /// The full grid.
    Grid,
}

impl Group {
    /// A short name for CSV files: `sweep:mass`, `pair:mass:friction`, `grid`.
    pub fn name(&self, plan: &Plan) -> String {
        match *self {
            Group::Nominal => "nominal".into(),
            Group::Sweep(i) => format!("sweep:{}", plan.sweeps[i].range.axis),
            Group::Pair(i) => format!(
                "pair:{}:{}",
                plan.pairs[i].x.range.axis, plan.pairs[i].y.range.axis
            ),
            Group::Grid => "grid".into(),
        }
    }
}

/// One plant of a study: a variation of the base plant.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// Where it belongs.
    pub group: Group,
    /// The varied axes and their values.
    pub variation: Vec<(Axis, f32)>,
}

impl Point {
    /// `mass=1.2;friction=0.8` (empty for the nominal plant).
    pub fn label(&self) -> String {
        self.variation
            .iter()
            .map(|(a, v)| format!("{a}={v}"))
            .collect::<Vec<_>>()
            .join(";")
    }
}

/// Everything a study sweeps.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// One-axis sweeps.
    pub sweeps: Vec<Sweep>,
    /// Two-axis grids.
    pub pairs: Vec<PairSweep>,
    /// A full factorial grid over these axes (empty: none), each over its sweep's values (the
    /// nominal value included): the floor of a study, e.g. mass x friction x slope x push.
    pub grid: Vec<Sweep>,
}

/// Most points of a whole study (about 4 hours of a 20-episode study on one core).
pub const MAX_STUDY_POINTS: usize = 20_000;

impl Plan {
    /// Checks every sweep, that no axis is swept twice alone, that a pair has two different
    /// axes and a grid distinct ones, that a push time is only varied with a push, and the
    /// study's size.
    pub fn check(&self, base: &BipedOptions) -> Result<(), PlanError> {
        let all = self
            .sweeps
            .iter()
            .chain(self.pairs.iter().flat_map(|p| [&p.x, &p.y]))
            .chain(&self.grid);
        for s in all {
            s.check(base)?;
        }
        let alone: Vec<Axis> = self.sweeps.iter().map(|s| s.range.axis).collect();
        let grid: Vec<Axis> = self.grid.iter().map(|s| s.range.axis).collect();
        if let Some(a) = first_repeat(&alone).or_else(|| first_repeat(&grid)) {
            return Err(VariationError::Repeated(a).into());
        }
        for p in &self.pairs {
            if p.x.range.axis == p.y.range.axis {
                return Err(PlanError::Pair(p.x.range.axis));
            }
        }
        let pushed = base.push_impulse != 0.0;
        let time_without_push = self.sweeps.iter().any(|s| s.range.axis == Axis::PushTime)
            && !pushed
            || self.pairs.iter().any(|p| {
                let axes = [p.x.range.axis, p.y.range.axis];
                axes.contains(&Axis::PushTime) && !axes.contains(&Axis::Push) && !pushed
            })
            || grid.contains(&Axis::PushTime) && !grid.contains(&Axis::Push) && !pushed;
        if time_without_push {
            return Err(PlanError::PushTimeWithoutPush);
        }
        let points = self.points(base).len();
        if points > MAX_STUDY_POINTS {
            return Err(PlanError::TooLarge(points));
        }
        Ok(())
    }

    /// Every point of the study: the nominal plant, the sweeps', then the pairs' (row by row
    /// of the y axis), then the grid's (the last axis fastest).
    pub fn points(&self, base: &BipedOptions) -> Vec<Point> {
        let mut points = vec![Point {
            group: Group::Nominal,
            variation: Vec::new(),
        }];
        for (i, s) in self.sweeps.iter().enumerate() {
            for v in s.values(base) {
                points.push(Point {
                    group: Group::Sweep(i),
                    variation: vec![(s.range.axis, v)],
                });
            }
        }
        for (i, p) in self.pairs.iter().enumerate() {
            for y in p.y.values(base) {
                for x in p.x.values(base) {
                    points.push(Point {
                        group: Group::Pair(i),
                        variation: vec![(p.x.range.axis, x), (p.y.range.axis, y)],
                    });
                }
            }
        }
        if !self.grid.is_empty() {
            let axes: Vec<(Axis, Vec<f32>)> = self
                .grid
                .iter()
                .map(|s| (s.range.axis, s.values(base)))
                .collect();
            // Product sizes are bounded by MAX_POINTS per axis; `check` bounds the total.
            let total: usize = axes.iter().map(|(_, v)| v.len()).product();
            for mut index in 0..total.min(MAX_STUDY_POINTS + 1) {
                let mut variation = vec![(Axis::Mass, 0.0); axes.len()];
                for (slot, (axis, values)) in variation.iter_mut().zip(&axes).rev() {
                    *slot = (*axis, values[index % values.len()]);
                    index /= values.len();
                }
                points.push(Point {
                    group: Group::Grid,
                    variation,
                });
            }
        }
        points
    }
}

/// The first axis that appears a second time in `axes`.
fn first_repeat(axes: &[Axis]) -> Option<Axis> {
    axes.iter()
        .enumerate()
        .find_map(|(i, a)| axes[..i].contains(a).then_some(*a))
}

/// A study's plan is unusable.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PlanError {
    /// A range, a number of points or an axis is wrong.
    #[error(transparent)]
    Variation(#[from] VariationError),
    /// A pair of one axis with itself.
    #[error("the pair {0}:{0} has the same axis twice")]
    Pair(Axis),
    /// The push time varies without a push.
    #[error(
        "push-time varies when the push comes: sweep it together with push (--pairs push:push-time) or give --push"
    )]
    PushTimeWithoutPush,
    /// Too many points.
    #[error(
        "the study has {0} points; at most {MAX_STUDY_POINTS} are allowed (fewer points per axis)"
    )]
    TooLarge(usize),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sweeps_include_the_nominal_point_and_parse_with_default_points() {
        let base = BipedOptions::default();
        let s = Sweep::parse("friction=0.1:1.1:3", &base).unwrap();
        assert_eq!(s.values(&base), vec![0.1, 0.6, 0.8, 1.1]);
        let s = Sweep::parse("slope=-10:10", &base).unwrap();
        assert_eq!(s.points, default_sweep(Axis::Slope).points);
        assert!(s.values(&base).contains(&0.0));
        let err = Sweep::parse("mass=0.5:2:0", &base).unwrap_err().to_string();
        assert!(
            err.contains("0 points") && err.contains("[1, 101]"),
            "{err}"
        );
        for axis in Axis::ALL {
            assert_eq!(default_sweep(axis).check(&base), Ok(()), "{axis}");
            assert_eq!(default_pair_sweep(axis).check(&base), Ok(()), "{axis}");
        }
    }

    #[test]
    fn a_plan_expands_to_its_points_and_refuses_what_cannot_run() {
        let base = BipedOptions::default();
        let plan = Plan {
            sweeps: vec![Sweep::parse("mass=0.5:1.5:3", &base).unwrap()],
            pairs: vec![PairSweep {
                x: Sweep::parse("push=-0.1:0.1:3", &base).unwrap(),
                y: Sweep::parse("push-time=1:8:2", &base).unwrap(),
            }],
            grid: vec![
                Sweep::parse("mass=0.7:1.3:2", &base).unwrap(),
                Sweep::parse("slope=-5:5:3", &base).unwrap(),
            ],
        };
        assert_eq!(plan.check(&base), Ok(()));
        let points = plan.points(&base);
        // The nominal plant, 3 mass, 3 x 2 pair, 3 x 3 grid (the nominal mass added).
        assert_eq!(points.len(), 1 + 3 + 6 + 9);
        assert_eq!(points[0].label(), "");
        assert_eq!(points[4].label(), "push=-0.1;push-time=1");
        assert_eq!(
            points[10].variation,
            vec![(Axis::Mass, 0.7), (Axis::Slope, -5.0)]
        );
        assert_eq!(
            points[11].variation,
            vec![(Axis::Mass, 0.7), (Axis::Slope, 0.0)]
        );
        assert_eq!(
            points[13].variation,
            vec![(Axis::Mass, 1.0), (Axis::Slope, -5.0)]
        );

        let alone = Plan {
            sweeps: vec![Sweep::parse("push-time=1:8:2", &base).unwrap()],
            pairs: Vec::new(),
            grid: Vec::new(),
        };
        assert_eq!(alone.check(&base), Err(PlanError::PushTimeWithoutPush));
        let pushed = BipedOptions {
            push_impulse: 0.05,
            ..base
        };
        assert_eq!(alone.check(&pushed), Ok(()));
        let twice = Plan {
            sweeps: vec![plan.sweeps[0], plan.sweeps[0]],
            ..alone
        };
        assert!(matches!(
            twice.check(&pushed),
            Err(PlanError::Variation(VariationError::Repeated(Axis::Mass)))
        ));
    }
}
