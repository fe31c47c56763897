//! The design stage: Riccati solvers, their certificates, and LQR at an
//! operating point.

pub mod certify;
pub mod lqr;
pub mod mpc;
pub mod point;
pub mod riccati;

pub use riccati::{lyapunov, stein};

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
