//! Why a Riccati problem could not be solved, and the residual bound a
//! solution must meet.

/// Why a Riccati problem could not be solved. Every message names the
/// condition that failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RiccatiError {
    /// A matrix has the wrong shape.
    #[error("{matrix} is {rows}x{cols} but must be {want_rows}x{want_cols} ({why})")]
    Dimension {
        /// Matrix name.
        matrix: &'static str,
        /// Rows found.
        rows: usize,
        /// Columns found.
        cols: usize,
        /// Rows needed.
        want_rows: usize,
        /// Columns needed.
        want_cols: usize,
        /// Which dimension fixes it.
        why: &'static str,
    },
    /// A matrix entry is NaN or infinite.
    #[error("{matrix}[{row}][{col}] is not finite ({value})")]
    NonFinite {
        /// Matrix name.
        matrix: &'static str,
        /// Row (0-based).
        row: usize,
        /// Column (0-based).
        col: usize,
        /// The value.
        value: f64,
    },
    /// A weight is not symmetric.
    #[error(
        "{matrix} is not symmetric: {matrix}[{row}][{col}] - {matrix}[{col}][{row}] = {gap:.3e}"
    )]
    NotSymmetric {
        /// Matrix name.
        matrix: &'static str,
        /// Row of the worst pair.
        row: usize,
        /// Column of the worst pair.
        col: usize,
        /// The asymmetry.
        gap: f64,
    },
    /// `R` is not positive definite.
    #[error("R is not positive definite: smallest eigenvalue {min_eigenvalue:.6e}")]
    RNotPositiveDefinite {
        /// Smallest eigenvalue of `R`.
        min_eigenvalue: f64,
    },
    /// `Q` (or `Q - S R^-1 S'` with a cross term) is not positive semidefinite.
    #[error("{what} is not positive semidefinite: smallest eigenvalue {min_eigenvalue:.6e}")]
    QNotPositiveSemidefinite {
        /// `Q` or `Q - S R^-1 S'`.
        what: &'static str,
        /// Its smallest eigenvalue.
        min_eigenvalue: f64,
    },
    /// An unstable or marginal mode cannot be moved by any input.
    #[error("(A, B) is not stabilizable: the mode at eigenvalue {re} {im:+}i is {where_} and uncontrollable")]
    NotStabilizable {
        /// Real part.
        re: f64,
        /// Imaginary part.
        im: f64,
        /// `unstable` or `on the stability boundary`.
        where_: &'static str,
    },
    /// A mode on the stability boundary is invisible to the state weight.
    #[error("(A, Q) is not detectable: the mode at eigenvalue {re} {im:+}i lies on the stability boundary and is unobservable through Q, so the Hamiltonian has eigenvalues on the boundary and no stabilizing solution exists; give that mode a weight in Q")]
    NotDetectable {
        /// Real part.
        re: f64,
        /// Imaginary part.
        im: f64,
    },
    /// The doubling iteration did not converge.
    #[error("no convergence: structure-preserving doubling stopped after {iterations} steps with relative change {change:.3e}")]
    NoConvergence {
        /// Steps taken.
        iterations: usize,
        /// Last relative change of the iterate.
        change: f64,
    },
    /// A matrix that must be inverted was singular.
    #[error("numerical breakdown: {what} is singular (pivot ratio {pivot_ratio:.3e})")]
    Breakdown {
        /// Which matrix.
        what: &'static str,
        /// Smallest over largest pivot.
        pivot_ratio: f64,
    },
    /// The computed solution does not stabilize the closed loop.
    #[error("the computed solution does not stabilize the closed loop: {measure} = {margin:.6e} (must be {bound}); relative residual {residual:.3e}")]
    NotStabilizing {
        /// `spectral abscissa` or `spectral radius`.
        measure: &'static str,
        /// Its value.
        margin: f64,
        /// The bound it violates.
        bound: &'static str,
        /// Relative residual of the returned `P`.
        residual: f64,
    },
    /// The iteration settled on a matrix that does not solve the equation.
    #[error("the computed solution is inaccurate: relative residual {residual:.3e} exceeds {max:.0e}", max = MAX_RESIDUAL)]
    Inaccurate {
        /// Relative residual.
        residual: f64,
    },
    /// An eigenvalue computation failed.
    #[error("eigenvalue computation of {what} did not converge")]
    Eigen {
        /// Which matrix.
        what: &'static str,
    },
}

/// Largest relative residual accepted as a solution.
pub const MAX_RESIDUAL: f64 = 1e-8;
