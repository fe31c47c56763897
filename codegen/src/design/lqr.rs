//! LQR of a nonlinear model at an operating point: trim, exact linearization,
//! optional zero-order hold, Riccati solve.

use super::riccati::{self, RiccatiError, RiccatiProblem, RiccatiSolution};
use super::TimeDomain;
use crate::linearize::{linearize, zoh, DiscretizeError};
use crate::model::Dynamics;
use crate::trim::{trim, TrimError, TrimPoint, TrimSpec};
use faer::Mat;

/// Everything computed for one operating point.
#[derive(Debug, Clone)]
pub struct PointDesign {
    /// The operating point.
    pub trim: TrimPoint,
    /// Continuous-time Jacobians at the trim.
    pub a: Mat<f64>,
    /// Continuous-time input Jacobian at the trim.
    pub b: Mat<f64>,
    /// The matrices the Riccati equation was solved for: `(A, B)` in
    /// continuous time, `(A_d, B_d)` after zero-order hold otherwise.
    pub design_a: Mat<f64>,
    /// See [`PointDesign::design_a`].
    pub design_b: Mat<f64>,
    /// `None` for the continuous design, else the rate in Hz.
    pub rate_hz: Option<f64>,
    /// Riccati solution and gain.
    pub solution: RiccatiSolution,
}

/// Why the design at a point failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DesignError {
    /// Trim failed.
    #[error(transparent)]
    Trim(#[from] TrimError),
    /// Discretization failed.
    #[error("at {point}: {source}")]
    Discretize {
        /// Operating point label.
        point: String,
        /// Cause.
        source: DiscretizeError,
    },
    /// The Riccati solve failed.
    #[error("at {point}: {source}")]
    Riccati {
        /// Operating point label.
        point: String,
        /// Cause.
        source: RiccatiError,
    },
}

/// Trims `model` by `spec`, linearizes exactly, discretizes at `rate_hz` if
/// given, and solves the LQR with weights `q`, `r` (in the model's units).
pub fn design_at<M: Dynamics + ?Sized>(
    model: &M,
    spec: &TrimSpec,
    point: &str,
    q: &Mat<f64>,
    r: &Mat<f64>,
    rate_hz: Option<f64>,
) -> Result<PointDesign, DesignError> {
    let tp = trim(model, spec, point, None)?;
    let lin = linearize(model, &tp.x, &tp.u);
    let (domain, da, db) = match rate_hz {
        None => (TimeDomain::Continuous, lin.a.clone(), lin.b.clone()),
        Some(hz) => {
            let (ad, bd) = zoh(lin.a.as_ref(), lin.b.as_ref(), hz).map_err(|source| {
                DesignError::Discretize {
                    point: point.to_string(),
                    source,
                }
            })?;
            (TimeDomain::Discrete, ad, bd)
        }
    };
    let solution = riccati::solve(&RiccatiProblem {
        domain,
        a: da.as_ref(),
        b: db.as_ref(),
        q: q.as_ref(),
        r: r.as_ref(),
        s: None,
    })
    .map_err(|source| DesignError::Riccati {
        point: point.to_string(),
        source,
    })?;
    Ok(PointDesign {
        trim: tp,
        a: lin.a,
        b: lin.b,
        design_a: da,
        design_b: db,
        rate_hz,
        solution,
    })
}
