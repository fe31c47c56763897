//! The certified stabilizing solution of a Riccati problem.

use faer::Mat;

/// The stabilizing solution and its certificate.
#[derive(Debug, Clone)]
pub struct RiccatiSolution {
    /// Stabilizing solution `P` (symmetric).
    pub p: Mat<f64>,
    /// Gain `K` (`m x n`) for `u = u_trim - K (x - x_ref)`.
    pub k: Mat<f64>,
    /// Relative residual `|Res(P)|_F / (sum of the Frobenius norms of its terms)`.
    pub residual: f64,
    /// Eigenvalues of `A - B K` as `(re, im)`.
    pub closed_loop_eigenvalues: Vec<(f64, f64)>,
    /// Spectral abscissa (continuous, `< 0`) or spectral radius (discrete, `< 1`)
    /// of the closed loop.
    pub stability_margin: f64,
    /// Doubling steps.
    pub iterations: usize,
    /// Newton correction steps kept.
    pub refinements: usize,
}
