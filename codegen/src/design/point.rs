//! One operating point, designed once: trim -> exact linearization ->
//! zero-order hold -> Riccati. The single-point LQR ([`super::lqr`]), every
//! node of the grid ([`crate::grid`]) and the MPC's operating point
//! ([`super::mpc`]) all go through [`design_point`], so they cannot drift
//! apart.

use super::riccati::{self, RiccatiError, RiccatiProblem, RiccatiSolution};
use super::TimeDomain;
use crate::linearize::{linearize, zoh, DiscretizeError};
use crate::model::{Dynamics, TrimSpec};
use crate::spec::Constraints;
use crate::trim::{trim, TrimError, TrimPoint};
use faer::{Mat, MatRef};
use serde_json::{json, Value};

/// Where the linear model of a point comes from.
#[derive(Debug, Clone)]
pub enum Plant<'a, M: ?Sized> {
    /// Trim the nonlinear `model` by `trim`, starting from `warm` (the free
    /// variables' values at a neighbouring point, in [`TrimSpec::free`]
    /// order) when given, and linearize it exactly there.
    Nonlinear {
        /// The model.
        model: &'a M,
        /// What to trim.
        trim: &'a TrimSpec,
        /// Warm start.
        warm: Option<&'a [f64]>,
    },
    /// The nonlinear `model` at a trim found beforehand (by [`trim`]):
    /// linearized exactly there. The grid trims each line along its last
    /// axis in order, for the warm starts, and designs the nodes in
    /// parallel after.
    Trimmed {
        /// The model.
        model: &'a M,
        /// Its trim.
        trim: TrimPoint,
    },
    /// A linear model: its continuous-time `(A, B)`, in deviations from a
    /// zero trim.
    Linear {
        /// `A`, `n x n`.
        a: &'a Mat<f64>,
        /// `B`, `n x m`.
        b: &'a Mat<f64>,
    },
}

/// The LQR weights of a point.
#[derive(Debug, Clone, Copy)]
pub enum Weights<'a> {
    /// Weights checked once for many points ([`riccati::Weights::new`]).
    Checked(&'a riccati::Weights),
    /// Weights checked by this point's solve (`S = 0`).
    Unchecked {
        /// `Q`, `n x n`.
        q: MatRef<'a, f64>,
        /// `R`, `m x m`.
        r: MatRef<'a, f64>,
    },
}

/// What to design at one point.
#[derive(Debug, Clone)]
pub struct PointRequest<'a, M: ?Sized> {
    /// The plant.
    pub plant: Plant<'a, M>,
    /// Label of the point for the trim's messages (e.g. `u=0.25 m/s,
    /// theta=-10 deg`).
    pub label: &'a str,
    /// Input limits that the trim input must satisfy, when given (checked
    /// before the design, with [`PointError::TrimOutsideLimits`]).
    pub limits: Option<TrimLimits<'a>>,
    /// `None`: a continuous-time design; else the controller rate in Hz and
    /// a design after zero-order hold.
    pub rate_hz: Option<f64>,
    /// The weights.
    pub weights: Weights<'a>,
}

/// Limits the trim input must satisfy.
#[derive(Debug, Clone, Copy)]
pub struct TrimLimits<'a> {
    /// `G u <= h`, with a label per row.
    pub constraints: &'a Constraints,
    /// The input names, for the message.
    pub inputs: &'a [String],
}

/// Everything computed at one operating point.
#[derive(Debug, Clone)]
pub struct OperatingPoint {
    /// The converged trim; for a linear plant the origin (zero state,
    /// input and derivative, no iterations).
    pub trim: TrimPoint,
    /// Continuous-time `df/dx` at the trim.
    pub a: Mat<f64>,
    /// Continuous-time `df/du` at the trim.
    pub b: Mat<f64>,
    /// The matrices the Riccati equation was solved for: `(A, B)` in
    /// continuous time, `(A_d, B_d)` after zero-order hold otherwise.
    pub design_a: Mat<f64>,
    /// See [`OperatingPoint::design_a`].
    pub design_b: Mat<f64>,
    /// `None` for a continuous-time design, else the rate in Hz.
    pub rate_hz: Option<f64>,
    /// The Riccati solution, gain and certificate.
    pub lqr: RiccatiSolution,
}

/// Why the design at a point failed. `Display` is one line, without the
/// point's label: the caller says where.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PointError {
    /// The trim did not converge or its spec is wrong.
    #[error("no trim: {0}")]
    Trim(#[from] TrimError),
    /// The trim input lies outside the input limits.
    #[error("trim input ({inputs}) violates the input constraint {constraint}")]
    TrimOutsideLimits {
        /// The trim input, `name=value` pairs.
        inputs: String,
        /// The violated row's label.
        constraint: String,
    },
    /// The zero-order hold failed.
    #[error("{0}")]
    Discretize(#[from] DiscretizeError),
    /// The Riccati solve failed.
    #[error("{0}")]
    Riccati(#[from] RiccatiError),
}

/// Designs the LQR at one operating point: trim (nonlinear plants), exact
/// linearization, the limits check of the trim input, zero-order hold at
/// the rate if given, Riccati solve with its certificate.
pub fn design_point<M: Dynamics + ?Sized>(
    req: PointRequest<'_, M>,
) -> Result<OperatingPoint, PointError> {
    let (tp, a, b) = match req.plant {
        Plant::Nonlinear {
            model,
            trim: ts,
            warm,
        } => {
            let tp = trim(model, ts, req.label, warm)?;
            let lin = linearize(model, &tp.x, &tp.u);
            (tp, lin.a, lin.b)
        }
        Plant::Trimmed { model, trim: tp } => {
            let lin = linearize(model, &tp.x, &tp.u);
            (tp, lin.a, lin.b)
        }
        Plant::Linear { a, b } => (origin(a.nrows(), b.ncols()), a.clone(), b.clone()),
    };
    if let Some(limits) = req.limits {
        check_trim_inside(&limits, &tp.u)?;
    }
    let (domain, design_a, design_b) = match req.rate_hz {
        None => (TimeDomain::Continuous, a.clone(), b.clone()),
        Some(hz) => {
            let (ad, bd) = zoh(a.as_ref(), b.as_ref(), hz)?;
            (TimeDomain::Discrete, ad, bd)
        }
    };
    let lqr = match req.weights {
        Weights::Checked(w) => {
            riccati::solve_weighted(domain, design_a.as_ref(), design_b.as_ref(), w)
        }
        Weights::Unchecked { q, r } => riccati::solve(&RiccatiProblem {
            domain,
            a: design_a.as_ref(),
            b: design_b.as_ref(),
            q,
            r,
            s: None,
        }),
    }?;
    Ok(OperatingPoint {
        trim: tp,
        a,
        b,
        design_a,
        design_b,
        rate_hz: req.rate_hz,
        lqr,
    })
}

/// The trim of a linear plant: the origin.
fn origin(n: usize, m: usize) -> TrimPoint {
    TrimPoint {
        x: vec![0.0; n],
        u: vec![0.0; m],
        xdot: vec![0.0; n],
        free_values: Vec::new(),
        target_residual: 0.0,
        remaining: Vec::new(),
        iterations: 0,
    }
}

/// `G u <= h` at the trim input, to a relative `1e-9`.
fn check_trim_inside(limits: &TrimLimits<'_>, u: &[f64]) -> Result<(), PointError> {
    let c = limits.constraints;
    for i in 0..c.h.len() {
        let gu: f64 = (0..u.len()).map(|j| c.g[(i, j)] * u[j]).sum();
        if gu > c.h[i] + 1e-9 * (1.0 + c.h[i].abs()) {
            let shown: Vec<String> = limits
                .inputs
                .iter()
                .zip(u)
                .map(|(n, v)| format!("{n}={v:.4}"))
                .collect();
            return Err(PointError::TrimOutsideLimits {
                inputs: shown.join(", "),
                constraint: c.labels[i].clone(),
            });
        }
    }
    Ok(())
}

/// A matrix as a JSON array of rows.
fn rows(m: MatRef<'_, f64>) -> Value {
    json!(crate::linalg::dense::to_rows(m))
}

impl OperatingPoint {
    /// Continuous time without a rate, discrete time at one.
    pub fn domain(&self) -> TimeDomain {
        match self.rate_hz {
            None => TimeDomain::Continuous,
            Some(_) => TimeDomain::Discrete,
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
        let mut o = self.lqr.to_json(kind);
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
            json!(self.lqr.time_constants(kind, self.rate_hz)),
        );
        Value::Object(o)
    }
}
