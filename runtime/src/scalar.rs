//! The floating-point types the runtime computes in.
//!
//! Everything the algorithms need is here, and only that: the four field
//! operations, comparisons, `is_finite`, `abs` and a few constants. `core`
//! has all of it for `f32` and `f64` (`abs` is done on the bit pattern), so
//! the runtime needs no `libm`.

use core::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

mod sealed {
    pub trait Sealed {}
    impl Sealed for f32 {}
    impl Sealed for f64 {}
}

/// A floating-point scalar: implemented for `f32` (the default on the
/// Cortex-M4F, which has a single-precision FPU) and `f64` (host tools, or a
/// target with a double-precision FPU).
///
/// The trait is sealed: the no-panic and feasibility guarantees of this crate
/// are argued for IEEE 754 binary32 and binary64 arithmetic only.
pub trait Scalar:
    Copy
    + PartialOrd
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + sealed::Sealed
    + 'static
{
    /// `0`.
    const ZERO: Self;
    /// `1`.
    const ONE: Self;
    /// `1/2`.
    const HALF: Self;
    /// Machine epsilon: the distance from 1 to the next larger value.
    const EPSILON: Self;
    /// Relative feasibility tolerance that [`crate::InputConstraints::is_feasible`]
    /// guarantees for every input this crate returns: row `i` satisfies
    /// `G_i u - h_i <= FEASIBILITY_TOL * (1 + |h_i| + sum_j |G_ij u_j|)` in exact
    /// arithmetic (`1e-5` for `f32`, `1e-12` for `f64`; about 80 and 4500 units
    /// in the last place).
    const FEASIBILITY_TOL: Self;

    /// `true` unless the value is NaN or infinite.
    fn is_finite(self) -> bool;
    /// Absolute value (clears the sign bit, so `abs(-0.0) == +0.0`).
    fn abs(self) -> Self;
    /// Converts an `f32`, exactly (`f64`) or as is (`f32`).
    fn from_f32(v: f32) -> Self;
    /// Converts to `f64`, exactly.
    fn to_f64(self) -> f64;

    /// The larger of `self` and `other`; `self` when they compare unordered
    /// (a NaN `other` is ignored).
    #[inline]
    fn max_of(self, other: Self) -> Self {
        if other > self {
            other
        } else {
            self
        }
    }
}

impl Scalar for f32 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    const HALF: Self = 0.5;
    const EPSILON: Self = f32::EPSILON;
    const FEASIBILITY_TOL: Self = 1e-5;

    #[inline]
    fn is_finite(self) -> bool {
        f32::is_finite(self)
    }
    #[inline]
    fn abs(self) -> Self {
        f32::from_bits(self.to_bits() & 0x7fff_ffff)
    }
    #[inline]
    fn from_f32(v: f32) -> Self {
        v
    }
    #[inline]
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
}

impl Scalar for f64 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    const HALF: Self = 0.5;
    const EPSILON: Self = f64::EPSILON;
    const FEASIBILITY_TOL: Self = 1e-12;

    #[inline]
    fn is_finite(self) -> bool {
        f64::is_finite(self)
    }
    #[inline]
    fn abs(self) -> Self {
        f64::from_bits(self.to_bits() & 0x7fff_ffff_ffff_ffff)
    }
    #[inline]
    fn from_f32(v: f32) -> Self {
        f64::from(v)
    }
    #[inline]
    fn to_f64(self) -> f64 {
        self
    }
}

/// `sum_j a_j b_j`, in index order (deterministic).
#[inline]
pub(crate) fn dot<T: Scalar, const N: usize>(a: &[T; N], b: &[T; N]) -> T {
    let mut acc = T::ZERO;
    for (x, y) in a.iter().zip(b.iter()) {
        acc += *x * *y;
    }
    acc
}

/// `max_j |a_j|`; NaN entries are ignored.
#[inline]
pub(crate) fn norm_inf<T: Scalar, const N: usize>(a: &[T; N]) -> T {
    a.iter().fold(T::ZERO, |m, x| m.max_of(x.abs()))
}

/// `true` when every entry is finite.
#[inline]
pub(crate) fn all_finite<T: Scalar>(a: &[T]) -> bool {
    a.iter().all(|x| x.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn abs_clears_the_sign_bit() {
        assert_eq!(Scalar::abs(-0.0f32).to_bits(), 0.0f32.to_bits());
        assert_eq!(Scalar::abs(-2.5f64), 2.5);
        assert!(Scalar::abs(f32::NEG_INFINITY) == f32::INFINITY);
        assert!(Scalar::abs(f64::NAN).is_nan());
    }

    #[test]
    fn max_of_ignores_a_nan_argument() {
        assert_eq!(1.0f32.max_of(f32::NAN), 1.0);
        assert_eq!(1.0f64.max_of(3.0), 3.0);
        assert_eq!(norm_inf(&[1.0f32, -4.0, f32::NAN]), 4.0);
    }
}
