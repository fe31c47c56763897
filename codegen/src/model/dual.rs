//! Forward-mode dual numbers: exact first derivatives for the Jacobians.
//!
//! A [`Dual`] carries a value and one directional derivative; evaluating the
//! dynamics once per seeded variable gives one exact Jacobian column (no
//! truncation error, unlike finite differences). The models are written once,
//! generic over [`Real`], and run on `f64` for simulation and on [`Dual`] for
//! linearization ([`DualN`] carries several directions through one
//! evaluation).

use std::fmt::Debug;
use std::ops::{Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Sub, SubAssign};

/// The scalar operations the models use: implemented by `f64`, [`Dual`] and
/// [`DualN`].
///
/// `sin`, `cos` and `tan` of the value come from the `libm` crate (a Rust
/// port of musl's, in plain arithmetic), not from the platform's C library:
/// glibc, musl and macOS give different last bits on some arguments, and
/// glibc chooses an FMA variant at run time on CPUs with FMA, so a trim (and
/// every table after it) could depend on the machine that generated it.
///
/// The arithmetic and `num_traits` bounds are those nalgebra needs to build
/// `Vector3<T>`/`Matrix3<T>` expressions over the scalar.
pub trait Real:
    Copy
    + Debug
    + PartialEq
    + 'static
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + DivAssign
    + num_traits::Zero
    + num_traits::One
{
    /// A constant (zero derivative).
    fn cst(v: f64) -> Self;
    /// The value part.
    fn value(self) -> f64;
    /// Sine.
    fn sin(self) -> Self;
    /// Cosine.
    fn cos(self) -> Self;
    /// Tangent.
    fn tan(self) -> Self;
}

impl Real for f64 {
    fn cst(v: f64) -> Self {
        v
    }
    fn value(self) -> f64 {
        self
    }
    fn sin(self) -> Self {
        libm::sin(self)
    }
    fn cos(self) -> Self {
        libm::cos(self)
    }
    fn tan(self) -> Self {
        libm::tan(self)
    }
}

/// `d(a b) = a db + da b`, the one formula both dual types use.
#[inline(always)]
fn product_rule(a: f64, da: f64, b: f64, db: f64) -> f64 {
    a * db + da * b
}

/// `re + eps * e`, with `e^2 = 0`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dual {
    /// Value.
    pub re: f64,
    /// Derivative along the seeded direction.
    pub eps: f64,
}

impl Dual {
    /// A variable seeded with derivative `eps`.
    pub fn new(re: f64, eps: f64) -> Self {
        Self { re, eps }
    }
}

impl Add for Dual {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self::new(self.re + o.re, self.eps + o.eps)
    }
}
impl Sub for Dual {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        Self::new(self.re - o.re, self.eps - o.eps)
    }
}
impl Mul for Dual {
    type Output = Self;
    fn mul(self, o: Self) -> Self {
        Self::new(self.re * o.re, product_rule(self.re, self.eps, o.re, o.eps))
    }
}
impl Div for Dual {
    type Output = Self;
    fn div(self, o: Self) -> Self {
        let inv = 1.0 / o.re;
        Self::new(
            self.re * inv,
            (self.eps * o.re - self.re * o.eps) * inv * inv,
        )
    }
}
impl Neg for Dual {
    type Output = Self;
    fn neg(self) -> Self {
        Self::new(-self.re, -self.eps)
    }
}
impl AddAssign for Dual {
    fn add_assign(&mut self, o: Self) {
        *self = *self + o;
    }
}
impl SubAssign for Dual {
    fn sub_assign(&mut self, o: Self) {
        *self = *self - o;
    }
}
impl MulAssign for Dual {
    fn mul_assign(&mut self, o: Self) {
        *self = *self * o;
    }
}
impl DivAssign for Dual {
    fn div_assign(&mut self, o: Self) {
        *self = *self / o;
    }
}
impl num_traits::Zero for Dual {
    fn zero() -> Self {
        Self::new(0.0, 0.0)
    }
    fn is_zero(&self) -> bool {
        self.re == 0.0 && self.eps == 0.0
    }
}
impl num_traits::One for Dual {
    fn one() -> Self {
        Self::new(1.0, 0.0)
    }
}

impl Real for Dual {
    fn cst(v: f64) -> Self {
        Self::new(v, 0.0)
    }
    fn value(self) -> f64 {
        self.re
    }
    fn sin(self) -> Self {
        Self::new(libm::sin(self.re), self.eps * libm::cos(self.re))
    }
    fn cos(self) -> Self {
        Self::new(libm::cos(self.re), -self.eps * libm::sin(self.re))
    }
    fn tan(self) -> Self {
        let t = libm::tan(self.re);
        Self::new(t, self.eps * (1.0 + t * t))
    }
}

/// `re + sum_k eps[k] e_k` with every `e_j e_k = 0`: `L` directional
/// derivatives carried through one evaluation, so the value part (the sines
/// and cosines of the attitude, say) is computed once per `L` Jacobian
/// columns instead of once per column.
///
/// Each lane performs exactly the operations of a [`Dual`] seeded with that
/// lane's direction, in the same order (the lanes never mix), so a column
/// comes out as the same bits as from a one-direction pass.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DualN<const L: usize> {
    /// Value.
    pub re: f64,
    /// Derivatives along the `L` seeded directions.
    pub eps: [f64; L],
}

impl<const L: usize> DualN<L> {
    fn lanes(re: f64, eps: impl FnMut(usize) -> f64) -> Self {
        Self {
            re,
            eps: std::array::from_fn(eps),
        }
    }
}

impl<const L: usize> Add for DualN<L> {
    type Output = Self;
    #[inline]
    fn add(self, o: Self) -> Self {
        Self::lanes(self.re + o.re, |k| self.eps[k] + o.eps[k])
    }
}
impl<const L: usize> Sub for DualN<L> {
    type Output = Self;
    #[inline]
    fn sub(self, o: Self) -> Self {
        Self::lanes(self.re - o.re, |k| self.eps[k] - o.eps[k])
    }
}
impl<const L: usize> Mul for DualN<L> {
    type Output = Self;
    #[inline]
    fn mul(self, o: Self) -> Self {
        Self::lanes(self.re * o.re, |k| {
            product_rule(self.re, self.eps[k], o.re, o.eps[k])
        })
    }
}
impl<const L: usize> Div for DualN<L> {
    type Output = Self;
    #[inline]
    fn div(self, o: Self) -> Self {
        let inv = 1.0 / o.re;
        Self::lanes(self.re * inv, |k| {
            (self.eps[k] * o.re - self.re * o.eps[k]) * inv * inv
        })
    }
}
impl<const L: usize> Neg for DualN<L> {
    type Output = Self;
    #[inline]
    fn neg(self) -> Self {
        Self::lanes(-self.re, |k| -self.eps[k])
    }
}
impl<const L: usize> AddAssign for DualN<L> {
    fn add_assign(&mut self, o: Self) {
        *self = *self + o;
    }
}
impl<const L: usize> SubAssign for DualN<L> {
    fn sub_assign(&mut self, o: Self) {
        *self = *self - o;
    }
}
impl<const L: usize> MulAssign for DualN<L> {
    fn mul_assign(&mut self, o: Self) {
        *self = *self * o;
    }
}
impl<const L: usize> DivAssign for DualN<L> {
    fn div_assign(&mut self, o: Self) {
        *self = *self / o;
    }
}
impl<const L: usize> num_traits::Zero for DualN<L> {
    fn zero() -> Self {
        Self::cst(0.0)
    }
    fn is_zero(&self) -> bool {
        self.re == 0.0 && self.eps.iter().all(|&e| e == 0.0)
    }
}
impl<const L: usize> num_traits::One for DualN<L> {
    fn one() -> Self {
        Self::cst(1.0)
    }
}

impl<const L: usize> Real for DualN<L> {
    fn cst(v: f64) -> Self {
        Self {
            re: v,
            eps: [0.0; L],
        }
    }
    fn value(self) -> f64 {
        self.re
    }
    fn sin(self) -> Self {
        let c = libm::cos(self.re);
        Self::lanes(libm::sin(self.re), |k| self.eps[k] * c)
    }
    fn cos(self) -> Self {
        let s = libm::sin(self.re);
        Self::lanes(libm::cos(self.re), |k| -self.eps[k] * s)
    }
    fn tan(self) -> Self {
        let t = libm::tan(self.re);
        let d = 1.0 + t * t;
        Self::lanes(t, |k| self.eps[k] * d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_of_elementary_functions() {
        let x = Dual::new(0.7, 1.0);
        let f = x.sin() * x.cos() / (x + Dual::cst(2.0)) + x.tan();
        // d/dx [sin x cos x / (x+2) + tan x], closed form
        let (s, c, t) = (0.7f64.sin(), 0.7f64.cos(), 0.7f64.tan());
        let d = ((c * c - s * s) * 2.7 - s * c) / (2.7 * 2.7) + 1.0 + t * t;
        assert!((f.eps - d).abs() < 1e-15);
    }
}
