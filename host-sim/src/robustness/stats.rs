//! Walk rates with confidence intervals, and margins read from a sweep.
//!
//! A point's walk rate is `k` walks out of `n` episodes, with the Wilson score interval at 95 %
//! ([`crate::study::eval::wilson_95`]; Wilson 1927; Brown, Cai and DasGupta 2001 recommend it
//! over the normal approximation for small `n` and rates near 0 or 1). A margin on one side of the nominal value is the largest
//! deviation up to which every swept point, from the nominal outwards, walks in at least
//! [`WALK_RATE_FLOOR`] of its episodes; its interval applies the same rule to the interval's
//! lower and upper bounds of each point's rate.

use serde::{Deserialize, Serialize};

/// The walk rate a margin asks for (the 90 %).
pub const WALK_RATE_FLOOR: f64 = 0.9;

/// `k` successes out of `n` trials: the rate and its Wilson score interval.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rate {
    /// Successes.
    pub k: usize,
    /// Trials.
    pub n: usize,
    /// `k / n` (0 without trials).
    pub rate: f64,
    /// Lower bound of the 95 % Wilson interval.
    pub lo: f64,
    /// Upper bound of the 95 % Wilson interval.
    pub hi: f64,
}

impl Rate {
    /// The rate of `k` out of `n`, `k <= n`.
    pub fn new(k: usize, n: usize) -> Self {
        let (lo, hi) = crate::study::eval::wilson_95(k, n);
        Self {
            k,
            n,
            rate: if n == 0 { 0.0 } else { k as f64 / n as f64 },
            lo,
            hi,
        }
    }
}

/// Which way from the nominal value.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Side {
    /// Values below the nominal (lighter, less friction, downhill, pushed backward).
    Below,
    /// Values above it.
    Above,
}

/// How far from the nominal value a policy keeps walking on one side of one axis.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Margin {
    /// The side.
    pub side: Side,
    /// Largest deviation from the nominal with every point up to it at a walk rate >= the
    /// floor; `None` when the point nearest the nominal already falls short.
    pub estimate: Option<f64>,
    /// The same with each point's interval lower bound: a margin the data support at 95 %.
    pub lower: Option<f64>,
    /// The same with the upper bounds.
    pub upper: Option<f64>,
    /// The largest deviation swept on this side: a margin equal to it means "at least this".
    pub swept: f64,
}

/// The margins of one sweep: `points` are `(value, rate)` in increasing value, `nominal` the
/// nominal value (one of the points, or between them). Sides without a swept point are left
/// out.
pub fn margins(points: &[(f64, Rate)], nominal: f64, floor: f64) -> Vec<Margin> {
    let mut out = Vec::new();
    for side in [Side::Below, Side::Above] {
        // Outwards from the nominal: the nominal point itself first when it was swept.
        let mut outward: Vec<(f64, Rate)> = points
            .iter()
            .filter(|(v, _)| match side {
                Side::Below => *v <= nominal,
                Side::Above => *v >= nominal,
            })
            .map(|&(v, r)| ((v - nominal).abs(), r))
            .collect();
        outward.sort_by(|a, b| a.0.total_cmp(&b.0));
        if outward.iter().all(|(d, _)| *d == 0.0) {
            continue;
        }
        let reach = |pick: fn(&Rate) -> f64| {
            let mut best = None;
            for (d, r) in &outward {
                if pick(r) < floor {
                    break;
                }
                best = Some(*d);
            }
            best
        };
        out.push(Margin {
            side,
            estimate: reach(|r| r.rate),
            lower: reach(|r| r.lo),
            upper: reach(|r| r.hi),
            swept: outward.last().map_or(0.0, |(d, _)| *d),
        });
    }
    out
}

/// The smallest deviation on `side` at which the walk rate is below `level` (e.g. 0.5, the
/// push size that makes a policy fall in half the episodes); `None` when no swept point is.
pub fn first_below(points: &[(f64, Rate)], nominal: f64, side: Side, level: f64) -> Option<f64> {
    points
        .iter()
        .filter(|(v, _)| match side {
            Side::Below => *v < nominal,
            Side::Above => *v > nominal,
        })
        .map(|&(v, r)| ((v - nominal).abs(), r))
        .filter(|(_, r)| r.rate < level)
        .map(|(d, _)| d)
        .min_by(f64::total_cmp)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn margins_stop_at_the_first_point_short_of_the_floor() {
        let r = |k| Rate::new(k, 20);
        // Nominal 1.0; below: 0.8 walks, 0.6 does not, 0.4 walks again (not counted).
        let points = [
            (0.4, r(20)),
            (0.6, r(10)),
            (0.8, r(19)),
            (1.0, r(20)),
            (1.2, r(20)),
            (1.4, r(20)),
        ];
        let m = margins(&points, 1.0, WALK_RATE_FLOOR);
        assert_eq!(m.len(), 2);
        let below = m[0];
        assert_eq!(below.side, Side::Below);
        assert!((below.estimate.unwrap() - 0.2).abs() < 1e-9);
        // 20 of 20 has a Wilson lower bound of 0.84 < 0.9: nothing is certain at 95 %; 10 of
        // 20 an upper bound of 0.70, so the margin is below 0.4 at 95 % too.
        assert_eq!(below.lower, None);
        assert!((below.upper.unwrap() - 0.2).abs() < 1e-9, "{below:?}");
        assert!((below.swept - 0.6).abs() < 1e-9);
        let above = m[1];
        assert!((above.estimate.unwrap() - 0.4).abs() < 1e-9);
        assert_eq!(above.estimate, Some(above.swept));
        // A policy short of the floor at the nominal has no margin.
        let weak = [(0.0, r(10)), (1.0, r(12))];
        assert_eq!(margins(&weak, 0.0, WALK_RATE_FLOOR)[0].estimate, None);
        assert_eq!(
            first_below(&points, 1.0, Side::Below, 0.9).map(|d| (d * 10.0).round()),
            Some(4.0)
        );
        assert_eq!(first_below(&points, 1.0, Side::Above, 0.5), None);
    }
}
