//! LQR of a nonlinear model at an operating point: trim, exact linearization,
//! optional zero-order hold, Riccati solve.

use super::point::{design_point, OperatingPoint, Plant, PointError, PointRequest, Weights};
use super::riccati::{RiccatiError, RiccatiSolution};
use super::TimeDomain;
use crate::linearize::DiscretizeError;
use crate::model::{Dynamics, TrimSpec};
use crate::trim::{TrimError, TrimPoint};
use faer::{Mat, MatRef};
use serde_json::{json, Value};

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
) -> Result<PointDesign, DesignError> {
    let op = design_point(&PointRequest {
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
    .map_err(|e| DesignError::at(point, e))?;
    let OperatingPoint {
        trim,
        a,
        b,
        design_a,
        design_b,
        lqr,
        ..
    } = op;
    Ok(PointDesign {
        trim,
        a,
        b,
        design_a,
        design_b,
        rate_hz,
        solution: lqr,
    })
}

/// A matrix as a JSON array of rows.
fn rows(m: MatRef<'_, f64>) -> Value {
    json!(crate::linalg::dense::to_rows(m))
}

impl PointDesign {
    /// Continuous time without a rate, discrete time at one.
    pub fn domain(&self) -> TimeDomain {
        if self.rate_hz.is_some() {
            TimeDomain::Discrete
        } else {
            TimeDomain::Continuous
        }
    }

    /// The design as one JSON object (`gainsched lqr --model NAME --json`):
    /// the solution's keys ([`RiccatiSolution::to_json`]) and `model`
    /// (`name`), `rate_hz`, the `model`'s `states` and `inputs`, `x_trim`,
    /// `u_trim`, `trim_residual`, the Jacobians `A` and `B`, at a rate the
    /// discrete `A_d` and `B_d`, the weights `Q` and `R` the design was made
    /// with, and the closed loop's `time_constants` (s, slowest first).
    pub fn to_json<M: Dynamics + ?Sized>(
        &self,
        name: &str,
        model: &M,
        q: &Mat<f64>,
        r: &Mat<f64>,
    ) -> Value {
        let kind = self.domain();
        let mut o = self.solution.to_json(kind);
        o.insert("model".into(), json!(name));
        o.insert("rate_hz".into(), json!(self.rate_hz));
        o.insert("states".into(), json!(model.state_names()));
        o.insert("inputs".into(), json!(model.input_names()));
        o.insert("x_trim".into(), json!(self.trim.x));
        o.insert("u_trim".into(), json!(self.trim.u));
        o.insert("trim_residual".into(), json!(self.trim.target_residual));
        o.insert("A".into(), rows(self.a.as_ref()));
        o.insert("B".into(), rows(self.b.as_ref()));
        if self.rate_hz.is_some() {
            o.insert("A_d".into(), rows(self.design_a.as_ref()));
            o.insert("B_d".into(), rows(self.design_b.as_ref()));
        }
        o.insert("Q".into(), rows(q.as_ref()));
        o.insert("R".into(), rows(r.as_ref()));
        o.insert(
            "time_constants".into(),
            json!(self.solution.time_constants(kind, self.rate_hz)),
        );
        Value::Object(o)
    }
}
