//! Q16.16 fixed point with saturating arithmetic, for devices without an FPU (or to check that
//! a result does not depend on float rounding).
//!
//! A value `x` is stored as the `i32` `round(x * 65536)`:
//! - range `[-32768, 32767.9999847]` ([`I16F16::MIN`], [`I16F16::MAX`]); every operation
//!   saturates to it instead of wrapping;
//! - resolution `2^-16 = 1.53e-5`;
//! - `from_f32` and `mul` round to nearest (ties toward +infinity); NaN converts to zero.
//!
//! The same bits come out on every target: no float is involved after conversion.

use serde::{Deserialize, Serialize};

/// A Q16.16 fixed-point number: 16 integer bits (with sign) and 16 fraction bits.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
pub struct I16F16(i32);

/// Fraction bits.
const FRAC_BITS: u32 = 16;
/// `1.0` in raw units.
const ONE_RAW: i32 = 1 << FRAC_BITS;

impl I16F16 {
    /// 0.
    pub const ZERO: Self = Self(0);
    /// 1.
    pub const ONE: Self = Self(ONE_RAW);
    /// The smallest value, -32768.
    pub const MIN: Self = Self(i32::MIN);
    /// The largest value, 32768 - 2^-16.
    pub const MAX: Self = Self(i32::MAX);
    /// The step between neighbouring values, 2^-16.
    pub const RESOLUTION: f32 = 1.0 / ONE_RAW as f32;

    /// The value with raw bits `raw` (`raw / 65536`).
    pub const fn from_bits(raw: i32) -> Self {
        Self(raw)
    }

    /// The raw bits.
    pub const fn to_bits(self) -> i32 {
        self.0
    }

    /// Nearest Q16.16 value to `x`, saturating outside the range; NaN gives zero.
    pub fn from_f32(x: f32) -> Self {
        if x.is_nan() {
            return Self::ZERO;
        }
        // f64 holds every f32 times 2^16 exactly; floor(y + 0.5) rounds ties up.
        let scaled = libm::floor(f64::from(x) * f64::from(ONE_RAW) + 0.5);
        Self(saturate(scaled))
    }

    /// The value as f32 (exact for |x| < 256; rounded to f32's 24 bits above).
    pub fn to_f32(self) -> f32 {
        self.0 as f32 / ONE_RAW as f32
    }

    /// `self + rhs`, saturating.
    pub const fn saturating_add(self, rhs: Self) -> Self {
        Self(self.0.saturating_add(rhs.0))
    }

    /// `self - rhs`, saturating.
    pub const fn saturating_sub(self, rhs: Self) -> Self {
        Self(self.0.saturating_sub(rhs.0))
    }

    /// `self * rhs`, rounded to nearest (ties up) and saturating.
    pub const fn saturating_mul(self, rhs: Self) -> Self {
        // The 64-bit product has 32 fraction bits; the result keeps 16.
        let wide = (self.0 as i64) * (rhs.0 as i64) + (1i64 << (FRAC_BITS - 1));
        let shifted = wide >> FRAC_BITS;
        Self(if shifted > i32::MAX as i64 {
            i32::MAX
        } else if shifted < i32::MIN as i64 {
            i32::MIN
        } else {
            shifted as i32
        })
    }
}

fn saturate(raw: f64) -> i32 {
    if raw >= f64::from(i32::MAX) {
        i32::MAX
    } else if raw <= f64::from(i32::MIN) {
        i32::MIN
    } else {
        raw as i32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conversion_round_trips_representable_values() {
        for x in [0.0f32, 1.0, -1.0, 0.5, 10.0, -0.25, 1234.5, -32768.0] {
            assert_eq!(I16F16::from_f32(x).to_f32(), x);
        }
        assert_eq!(I16F16::from_f32(1.0), I16F16::ONE);
    }

    #[test]
    fn conversion_rounds_to_nearest_and_saturates() {
        let r = I16F16::RESOLUTION;
        assert_eq!(I16F16::from_f32(0.4 * r).to_bits(), 0);
        assert_eq!(I16F16::from_f32(0.6 * r).to_bits(), 1);
        assert_eq!(I16F16::from_f32(-0.6 * r).to_bits(), -1);
        assert_eq!(I16F16::from_f32(1e9), I16F16::MAX);
        assert_eq!(I16F16::from_f32(-1e9), I16F16::MIN);
        assert_eq!(I16F16::from_f32(f32::INFINITY), I16F16::MAX);
        assert_eq!(I16F16::from_f32(f32::NAN), I16F16::ZERO);
    }

    #[test]
    fn arithmetic_saturates_instead_of_wrapping() {
        let big = I16F16::from_f32(30000.0);
        assert_eq!(big.saturating_add(big), I16F16::MAX);
        assert_eq!(
            I16F16::ZERO.saturating_sub(big).saturating_sub(big),
            I16F16::MIN
        );
        assert_eq!(big.saturating_mul(big), I16F16::MAX);
        assert_eq!(big.saturating_mul(I16F16::from_f32(-2.0)), I16F16::MIN);
    }

    #[test]
    fn multiplication_matches_float_within_resolution() {
        for (a, b) in [
            (1.5f32, 2.25f32),
            (-3.0, 0.1),
            (0.9, 0.9),
            (10.0, -0.2),
            (123.0, 0.001),
        ] {
            let got = I16F16::from_f32(a)
                .saturating_mul(I16F16::from_f32(b))
                .to_f32();
            // Each input is off by at most half a step, the product by half a step more.
            let bound = I16F16::RESOLUTION * (0.5 * (a.abs() + b.abs()) + 1.0);
            assert!((got - a * b).abs() <= bound, "{a} * {b}: {got}");
        }
    }
}
