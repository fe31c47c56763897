//! The design stage: Riccati solvers, their certificates, and LQR at an
//! operating point.

pub mod blocks;
pub mod certify;
mod doubling;
pub mod eig;
pub mod lqr;
pub mod mpc;
mod refine;
pub mod riccati;

pub use refine::{lyapunov, stein};

use serde::{Deserialize, Serialize};

/// Continuous time (CARE, `x' = A x + B u`) or discrete time (DARE,
/// `x+ = A x + B u`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TimeDomain {
    /// Continuous time.
    Continuous,
    /// Discrete time.
    Discrete,
}
