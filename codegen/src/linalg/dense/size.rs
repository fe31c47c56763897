//! The dimension of the design loops as a type: [`Size`], known at compile
//! time ([`Fixed`]) or at run time ([`Dyn`]), and `by_size!`, which picks one.

use super::lu::{Lu, Singular};
use super::sq;

/// A matrix dimension, known at compile time ([`Fixed`]) or not ([`Dyn`]).
///
/// The design loops are written once, generic over `Size`; `by_size!`
/// picks a [`Fixed`] instance for `n <= 16`, whose kernels work on arrays
/// that the compiler unrolls and vectorizes, and [`Dyn`] otherwise. Both
/// perform the same operations in the same order, so the result does not
/// depend on which instance ran.
pub trait Size: Copy {
    /// The dimension.
    fn get(self) -> usize;
    /// `c = a * b` (square, column-major).
    fn mul(self, a: &[f64], b: &[f64], c: &mut [f64]);
    /// `x <- A^-1 x` with the factorization of `A`.
    fn solve(self, lu: &Lu, x: &mut [f64], scratch: &mut [f64]);
    /// Refactorizes `lu` with the column-major matrix `a`.
    fn factor(self, lu: &mut Lu, a: &[f64]) -> Result<(), Singular>;
    /// `out = a^T`.
    fn transpose(self, a: &[f64], out: &mut [f64]);
    /// [`sq::sym_sum`].
    fn sym_sum(self, a: &[f64], b: &[f64], out: &mut [f64]) -> f64;
    /// [`sq::sym_norm2`].
    fn sym_norm2(self, d: &[f64]) -> f64;
}
/// A dimension known at compile time.
#[derive(Clone, Copy)]
pub struct Fixed<const N: usize>;
impl<const N: usize> Size for Fixed<N> {
    #[inline(always)]
    fn get(self) -> usize {
        N
    }
    fn mul(self, a: &[f64], b: &[f64], c: &mut [f64]) {
        sq::mul_fixed::<N>(a, b, c);
    }
    fn solve(self, lu: &Lu, x: &mut [f64], _scratch: &mut [f64]) {
        lu.solve_fixed::<N>(x);
    }
    fn factor(self, lu: &mut Lu, a: &[f64]) -> Result<(), Singular> {
        lu.refactor_fixed::<N>(a)
    }
    fn transpose(self, a: &[f64], out: &mut [f64]) {
        sq::transpose_fixed::<N>(a, out);
    }
    fn sym_sum(self, a: &[f64], b: &[f64], out: &mut [f64]) -> f64 {
        sq::sym_sum_fixed::<N>(a, b, out)
    }
    fn sym_norm2(self, d: &[f64]) -> f64 {
        sq::sym_norm2_fixed::<N>(d)
    }
}
/// A dimension known at run time.
#[derive(Clone, Copy)]
pub struct Dyn(pub usize);
impl Size for Dyn {
    #[inline(always)]
    fn get(self) -> usize {
        self.0
    }
    fn mul(self, a: &[f64], b: &[f64], c: &mut [f64]) {
        sq::mul(self.0, a, b, c);
    }
    fn solve(self, lu: &Lu, x: &mut [f64], scratch: &mut [f64]) {
        lu.solve_raw(self.0, x, scratch);
    }
    fn factor(self, lu: &mut Lu, a: &[f64]) -> Result<(), Singular> {
        lu.refactor_raw(a)
    }
    fn transpose(self, a: &[f64], out: &mut [f64]) {
        sq::transpose(self.0, a, out);
    }
    fn sym_sum(self, a: &[f64], b: &[f64], out: &mut [f64]) -> f64 {
        sq::sym_sum(self.0, a, b, out)
    }
    fn sym_norm2(self, d: &[f64]) -> f64 {
        sq::sym_norm2(self.0, d)
    }
}

/// Calls `f(size, args...)` with a [`Fixed`] size for `n <= 16`, else [`Dyn`].
macro_rules! by_size {
    ($n:expr, $f:ident($($arg:expr),* $(,)?)) => {{
        use $crate::linalg::dense::{Dyn, Fixed};
        match $n {
            1 => $f(Fixed::<1>, $($arg),*),
            2 => $f(Fixed::<2>, $($arg),*),
            3 => $f(Fixed::<3>, $($arg),*),
            4 => $f(Fixed::<4>, $($arg),*),
            5 => $f(Fixed::<5>, $($arg),*),
            6 => $f(Fixed::<6>, $($arg),*),
            7 => $f(Fixed::<7>, $($arg),*),
            8 => $f(Fixed::<8>, $($arg),*),
            9 => $f(Fixed::<9>, $($arg),*),
            10 => $f(Fixed::<10>, $($arg),*),
            11 => $f(Fixed::<11>, $($arg),*),
            12 => $f(Fixed::<12>, $($arg),*),
            13 => $f(Fixed::<13>, $($arg),*),
            14 => $f(Fixed::<14>, $($arg),*),
            15 => $f(Fixed::<15>, $($arg),*),
            16 => $f(Fixed::<16>, $($arg),*),
            n => $f(Dyn(n), $($arg),*),
        }
    }};
}
pub(crate) use by_size;
