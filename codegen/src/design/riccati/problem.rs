//! The statement of a Riccati problem.

use crate::design::TimeDomain;
use faer::MatRef;

/// A Riccati problem. `S` is the optional state-input cross weight.
#[derive(Debug, Clone, Copy)]
pub struct RiccatiProblem<'a> {
    /// Continuous (CARE) or discrete (DARE).
    pub domain: TimeDomain,
    /// State matrix, `n x n`.
    pub a: MatRef<'a, f64>,
    /// Input matrix, `n x m`.
    pub b: MatRef<'a, f64>,
    /// State weight, `n x n`, symmetric positive semidefinite.
    pub q: MatRef<'a, f64>,
    /// Input weight, `m x m`, symmetric positive definite.
    pub r: MatRef<'a, f64>,
    /// Cross weight, `n x m`.
    pub s: Option<MatRef<'a, f64>>,
}
