//! `rlTable`: a fixed-capacity Q-table in f32 or Q16.16 fixed point.
//!
//! Memory: `MAX_STATES * MAX_ACTIONS` values inline (row-major, one row of `MAX_ACTIONS` per
//! state) plus two counts; only the first `n_states x n_actions` corner is used.
//!
//! Greedy tie rule: the **lowest action index** among the maximal values (MATLAB's `max` returns
//! the first maximum too). Deterministic on every target; f32 and Q16.16 compare exactly.

use super::error::MdpError;
use crate::fixed::I16F16;

/// A number a Q-table can hold: f32 or [`I16F16`]. The agent's update rules are written once
/// over these operations (f32 rounds as IEEE does; I16F16 rounds to nearest and saturates).
pub trait QValue: Copy + PartialOrd + core::fmt::Debug {
    /// 0.
    const ZERO: Self;
    /// Nearest value to `x`.
    fn from_f32(x: f32) -> Self;
    /// The value as f32.
    fn to_f32(self) -> f32;
    /// `self + rhs`.
    fn add(self, rhs: Self) -> Self;
    /// `self - rhs`.
    fn sub(self, rhs: Self) -> Self;
    /// `self * rhs`.
    fn mul(self, rhs: Self) -> Self;
}

impl QValue for f32 {
    const ZERO: Self = 0.0;
    fn from_f32(x: f32) -> Self {
        x
    }
    fn to_f32(self) -> f32 {
        self
    }
    fn add(self, rhs: Self) -> Self {
        self + rhs
    }
    fn sub(self, rhs: Self) -> Self {
        self - rhs
    }
    fn mul(self, rhs: Self) -> Self {
        self * rhs
    }
}

impl QValue for I16F16 {
    const ZERO: Self = I16F16::ZERO;
    fn from_f32(x: f32) -> Self {
        I16F16::from_f32(x)
    }
    fn to_f32(self) -> f32 {
        I16F16::to_f32(self)
    }
    fn add(self, rhs: Self) -> Self {
        self.saturating_add(rhs)
    }
    fn sub(self, rhs: Self) -> Self {
        self.saturating_sub(rhs)
    }
    fn mul(self, rhs: Self) -> Self {
        self.saturating_mul(rhs)
    }
}

/// A Q-table of `n_states x n_actions` values of type `V`, with capacity
/// `MAX_STATES x MAX_ACTIONS`. Indices are 0-based.
#[derive(Clone, Debug, PartialEq)]
pub struct QTable<const MAX_STATES: usize, const MAX_ACTIONS: usize, V = f32> {
    values: [[V; MAX_ACTIONS]; MAX_STATES],
    n_states: usize,
    n_actions: usize,
}

impl<const MAX_STATES: usize, const MAX_ACTIONS: usize, V: QValue>
    QTable<MAX_STATES, MAX_ACTIONS, V>
{
    /// A table with every entry `initial` (MATLAB's `rlTable` starts at 0; the reference repo
    /// sets 5).
    pub fn new(n_states: usize, n_actions: usize, initial: V) -> Result<Self, MdpError> {
        let check = |what, n, capacity| {
            if n == 0 {
                Err(MdpError::Empty { what })
            } else if n > capacity {
                Err(MdpError::OverCapacity {
                    what,
                    requested: n,
                    capacity,
                })
            } else {
                Ok(())
            }
        };
        check(super::Item::State, n_states, MAX_STATES)?;
        check(super::Item::Action, n_actions, MAX_ACTIONS)?;
        Ok(Self {
            values: [[initial; MAX_ACTIONS]; MAX_STATES],
            n_states,
            n_actions,
        })
    }

    /// Number of states.
    pub fn n_states(&self) -> usize {
        self.n_states
    }

    /// Number of actions.
    pub fn n_actions(&self) -> usize {
        self.n_actions
    }

    /// `Q(s, a)`.
    pub fn get(&self, s: usize, a: usize) -> Result<V, MdpError> {
        self.check(s, Some(a))?;
        Ok(self.at(s, a))
    }

    /// Sets `Q(s, a)`.
    pub fn set(&mut self, s: usize, a: usize, value: V) -> Result<(), MdpError> {
        self.check(s, Some(a))?;
        *self.at_mut(s, a) = value;
        Ok(())
    }

    /// Sets every entry to `value`.
    pub fn fill(&mut self, value: V) {
        for row in self.values.iter_mut() {
            row.fill(value);
        }
    }

    /// The row `Q(s, :)` (`n_actions` values).
    pub fn row(&self, s: usize) -> Result<&[V], MdpError> {
        self.check(s, None)?;
        Ok(self.row_unchecked(s))
    }

    /// The greedy action `argmax_a Q(s, a)`; ties go to the lowest index.
    pub fn greedy(&self, s: usize) -> Result<usize, MdpError> {
        self.check(s, None)?;
        Ok(self.greedy_unchecked(s))
    }

    /// `max_a Q(s, a)`.
    pub fn max(&self, s: usize) -> Result<V, MdpError> {
        self.check(s, None)?;
        Ok(self.at(s, self.greedy_unchecked(s)))
    }

    /// The same table with every entry converted (e.g. f32 to Q16.16: round to nearest,
    /// saturate).
    pub fn convert<W: QValue>(&self) -> QTable<MAX_STATES, MAX_ACTIONS, W> {
        let mut out = QTable {
            values: [[W::ZERO; MAX_ACTIONS]; MAX_STATES],
            n_states: self.n_states,
            n_actions: self.n_actions,
        };
        for (dst, src) in out.values.iter_mut().zip(&self.values) {
            for (d, &s) in dst.iter_mut().zip(src) {
                *d = W::from_f32(s.to_f32());
            }
        }
        out
    }

    /// Calls `f(s, a, Q(s, a))` for every used entry, row by row.
    pub fn for_each(&self, mut f: impl FnMut(usize, usize, V)) {
        for s in 0..self.n_states {
            for (a, &v) in self.row_unchecked(s).iter().enumerate() {
                f(s, a, v);
            }
        }
    }

    pub(crate) fn check(&self, s: usize, a: Option<usize>) -> Result<(), MdpError> {
        if s >= self.n_states {
            return Err(MdpError::StateOutOfRange {
                state: s,
                n_states: self.n_states,
            });
        }
        match a {
            Some(a) if a >= self.n_actions => Err(MdpError::ActionOutOfRange {
                action: a,
                n_actions: self.n_actions,
            }),
            _ => Ok(()),
        }
    }

    // The unchecked accessors below are for indices the caller has checked with `check`;
    // out of range they read the initial corner instead of panicking.

    pub(crate) fn at(&self, s: usize, a: usize) -> V {
        self.values
            .get(s)
            .and_then(|row| row.get(a))
            .copied()
            .unwrap_or(V::ZERO)
    }

    pub(crate) fn at_mut(&mut self, s: usize, a: usize) -> &mut V {
        let (s, a) = if s < MAX_STATES && a < MAX_ACTIONS {
            (s, a)
        } else {
            (0, 0)
        };
        &mut self.values[s][a]
    }

    pub(crate) fn row_unchecked(&self, s: usize) -> &[V] {
        self.values
            .get(s)
            .and_then(|row| row.get(..self.n_actions))
            .unwrap_or(&[])
    }

    pub(crate) fn greedy_unchecked(&self, s: usize) -> usize {
        let row = self.row_unchecked(s);
        let mut best = 0;
        for (a, v) in row.iter().enumerate().skip(1) {
            // Strictly greater: the first maximum wins.
            if row.get(best).is_some_and(|b| v > b) {
                best = a;
            }
        }
        best
    }

    /// Every used entry, mutably (for the sgdm step that touches the whole table).
    pub(crate) fn used_mut(&mut self) -> impl Iterator<Item = &mut V> {
        let (n_states, n_actions) = (self.n_states, self.n_actions);
        self.values
            .iter_mut()
            .take(n_states)
            .flat_map(move |row| row.iter_mut().take(n_actions))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn greedy_ties_go_to_the_lowest_action() -> Result<(), MdpError> {
        let mut q = QTable::<3, 3, f32>::new(3, 3, 5.0)?;
        assert_eq!(q.greedy(0)?, 0);
        q.set(1, 1, 7.0)?;
        q.set(1, 2, 7.0)?;
        assert_eq!(q.greedy(1)?, 1);
        assert_eq!(q.max(1)?, 7.0);
        q.set(2, 2, 8.0)?;
        assert_eq!(q.greedy(2)?, 2);
        Ok(())
    }

    #[test]
    fn entries_out_of_range_are_errors() -> Result<(), MdpError> {
        let mut q = QTable::<4, 2, f32>::new(3, 2, 0.0)?;
        assert_eq!(
            q.get(3, 0),
            Err(MdpError::StateOutOfRange {
                state: 3,
                n_states: 3
            })
        );
        assert_eq!(
            q.set(0, 2, 1.0),
            Err(MdpError::ActionOutOfRange {
                action: 2,
                n_actions: 2
            })
        );
        assert!(q.greedy(9).is_err());
        assert!(QTable::<4, 2, f32>::new(5, 2, 0.0).is_err());
        assert!(QTable::<4, 2, f32>::new(4, 0, 0.0).is_err());
        Ok(())
    }

    #[test]
    fn conversion_to_fixed_point_keeps_values_within_resolution() -> Result<(), MdpError> {
        let mut q = QTable::<2, 2, f32>::new(2, 2, 0.0)?;
        q.set(0, 1, 9.123_456)?;
        q.set(1, 0, -3.5)?;
        let fixed: QTable<2, 2, I16F16> = q.convert();
        let mut worst = 0.0f32;
        q.for_each(|s, a, v| {
            let back = fixed.at(s, a).to_f32();
            worst = worst.max((back - v).abs());
        });
        assert!(worst <= I16F16::RESOLUTION / 2.0, "{worst}");
        assert_eq!(fixed.greedy(0)?, 1);
        Ok(())
    }
}
