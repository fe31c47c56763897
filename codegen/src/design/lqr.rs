//! LQR of a nonlinear model at an operating point: trim, exact linearization,
//! optional zero-order hold, Riccati solve.

use super::point::{design_point, OperatingPoint, Plant, PointError, PointRequest, Weights};
use super::riccati::RiccatiError;
use crate::linearize::DiscretizeError;
use crate::model::{Dynamics, TrimSpec};
use crate::trim::TrimError;
use faer::Mat;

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
    /// Any other failure of the point's design.
    #[error("at {point}: {source}")]
    Point {
        /// Operating point label.
        point: String,
        /// Cause.
        source: PointError,
    },
}

impl DesignError {
    /// The error of the point labelled `point`.
    fn at(point: &str, e: PointError) -> Self {
        let point = point.to_string();
        match e {
            PointError::Trim(e) => Self::Trim(e),
            PointError::Discretize(source) => Self::Discretize { point, source },
            PointError::Riccati(source) => Self::Riccati { point, source },
            // no limits are given to the point: it cannot arise here, but
            // it keeps its cause if it ever does
            PointError::TrimOutsideLimits { .. } => Self::Point { point, source: e },
        }
    }
}

/// Trims `model` by `spec`, linearizes exactly, discretizes at `rate_hz` if
/// given, and solves the LQR with weights `q`, `r` (in the model's units):
/// [`design_point`] at one point.
pub fn design_at<M: Dynamics + ?Sized>(
    model: &M,
    spec: &TrimSpec,
    point: &str,
    q: &Mat<f64>,
    r: &Mat<f64>,
    rate_hz: Option<f64>,
) -> Result<OperatingPoint, DesignError> {
    design_point(PointRequest {
        plant: Plant::Nonlinear {
            model,
            trim: spec,
            warm: None,
        },
        label: point,
        limits: None,
        rate_hz,
        weights: Weights::Unchecked {
            q: q.as_ref(),
            r: r.as_ref(),
        },
    })
    .map_err(|e| DesignError::at(point, e))
}
