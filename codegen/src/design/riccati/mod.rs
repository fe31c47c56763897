//! Continuous and discrete algebraic Riccati equations, and the LQR gain.
//!
//! With cost `x'Qx + u'Ru + 2x'Su`:
//!
//! ```text
//! CARE: A'P + PA - (PB + S) R^-1 (B'P + S') + Q = 0,        K = R^-1 (B'P + S')
//! DARE: A'PA - P - (A'PB + S)(R + B'PB)^-1 (B'PA + S') + Q = 0,
//!                                                          K = (R + B'PB)^-1 (B'PA + S')
//! ```
//!
//! and the control law `u = u_trim - K (x - x_ref)`.
//!
//! # Method, and why
//! SciPy and MATLAB use the Laub / Arnold-Laub Schur method: an ordered real
//! Schur (or QZ) form of the Hamiltonian (symplectic) pencil. No Rust crate
//! exposes Schur reordering, so we use the **structure-preserving doubling
//! algorithm** (SDA; Chu, Fan, Lin, Wang 2004 for the DARE; Chu, Fan, Lin 2005
//! for the CARE through a Cayley transform):
//!
//! * it needs only products and linear solves of `n x n` matrices (no
//!   eigenvectors, no reordering), so it runs on the deterministic kernels of
//!   [`crate::linalg::dense`] and gives bit-identical results on every machine;
//! * it converges quadratically and globally to the *stabilizing* solution
//!   whenever one exists (`(A, B)` stabilizable, no unobservable mode of
//!   `(A, Q)` on the stability boundary), even with singular `A` in the
//!   discrete case, and it keeps the symmetric iterates symmetric;
//! * unlike Newton-Kleinman alone it needs no stabilizing initial gain, and
//!   unlike the matrix sign function it works on `n x n` rather than
//!   `2n x 2n` matrices.
//!
//! Doubling can lose a few digits when the closed loop has poles very close
//! to the boundary, so the result is finished by up to three Newton steps
//! (Kleinman for CARE, Hewer for DARE; each a Lyapunov/Stein solve, see
//! [`lyapunov`], [`stein`]) whenever the relative residual is
//! above `1e-12`, each kept only if it lowers the residual.
//!
//! The problem is checked before solving (shapes, finiteness, symmetry,
//! `R > 0`, `Q - S R^-1 S' >= 0`) and the solution after it: the closed-loop
//! spectrum must be strictly inside the stability region by more than
//! rounding, and the relative residual at most [`MAX_RESIDUAL`]. A verified
//! stabilizing solution is itself the proof that `(A, B)` is stabilizable and
//! that no boundary mode escapes `Q`, so the Popov-Belevitch-Hautus tests
//! (an eigendecomposition plus one SVD per candidate mode, the most expensive
//! part of a solve) run only when the solve has failed, to name the cause:
//! [`RiccatiError::NotStabilizable`] or [`RiccatiError::NotDetectable`]
//! instead of a bare [`RiccatiError::NoConvergence`]. A non-stabilizing
//! solution is an error, never a silent result.
//!
//! The CARE is mapped to a symplectic pencil in standard form by the Cayley
//! transform with shift `gamma > 0` (`A_g = A - gamma I`,
//! `W = A_g' + H A_g^-1 G`):
//! `E_0 = I + 2 gamma W^-T`, `G_0 = 2 gamma A_g^-1 G W^-1`,
//! `H_0 = 2 gamma W^-1 H A_g^-1`, after which the same doubling applies.

mod assess;
mod cayley;
mod checks;
mod diagnose;
mod doubling;
mod error;
mod json;
mod lyapunov;
mod newton;
mod problem;
mod reduce;
mod solution;
mod solve;
mod weights;

pub use error::{RiccatiError, MAX_RESIDUAL};
pub use lyapunov::{lyapunov, stein};
pub use problem::RiccatiProblem;
pub use solution::RiccatiSolution;
pub use solve::{care, dare, solve, solve_weighted, solve_with, SolveOptions};
pub use weights::Weights;
