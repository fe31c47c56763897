//! The MPC of a discrete-time linear model given as matrices: the library
//! entry for a plant that is not a spec.
//!
//! ```no_run
//! use faer::Mat;
//! use gainsched_codegen::design::mpc::linear::LinearMpc;
//! use gainsched_codegen::spec::Constraints;
//!
//! // a double integrator at 100 Hz, force limited to [-0.5, 2] N
//! let dt = 0.01;
//! let a = Mat::from_fn(2, 2, |i, j| [[1.0, dt], [0.0, 1.0]][i][j]);
//! let b = Mat::from_fn(2, 1, |i, _| [0.5 * dt * dt, dt][i]);
//! let limits = Constraints::input_box(&[-0.5], &[2.0])?;
//! let mpc = LinearMpc::new(a, b, Mat::identity(2, 2), Mat::identity(1, 1), limits, 10);
//! let design = mpc.design()?;
//! println!("rho {} after {} iterations", design.tuning.rho, design.tuning.iterations);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! [`LinearMpc::design`] runs what [`super::design`] runs after the
//! operating point: the DARE of `(A_d, B_d, Q, R)`, the blocked QP
//! ([`super::predict::blocked`]), the automatic penalty of soft state rows
//! and the tuning of the target's ADMM ([`super::tune::tune`]), through
//! the same crate-internal function.

use super::admm::{AdmmTables, MAX_NC, MAX_NU};
use super::predict::{blocked, BlockedData, BlockedQp};
use super::tune::{tune, TuneInput, Tuning};
use super::{auto_penalty, MpcDesign, MpcError, MpcPointError};
use crate::design::point::PointError;
use crate::design::riccati::{dare, RiccatiSolution};
use crate::limits::Limits;
use crate::linalg::dense;
use crate::spec::{AdmmConfig, Constraints, Precision, StateLimits};
use faer::Mat;

/// A linear MPC problem: the control tick's model `x+ = A_d x + B_d u` in
/// deviations from a trim, the LQR weights (the MPC minimizes the LQR's
/// cost over the horizon, with the DARE solution as terminal cost; see
/// [`super::predict`]), the limits, move blocks, and the ADMM's settings.
/// Units are the model's (SI by convention).
#[derive(Debug, Clone)]
pub struct LinearMpc {
    /// Name of the operating point, for messages.
    pub label: String,
    /// `A_d`, `nx x nx`.
    pub a_d: Mat<f64>,
    /// `B_d`, `nx x nu`.
    pub b_d: Mat<f64>,
    /// Stage state weight `Q`, `nx x nx`, symmetric positive semidefinite.
    pub q: Mat<f64>,
    /// Stage input weight `R`, `nu x nu`, symmetric positive definite.
    pub r: Mat<f64>,
    /// Absolute input limits `G u <= h` (at least one row; at most
    /// [`MAX_NC`]), e.g. [`Constraints::input_box`].
    pub constraints: Constraints,
    /// Absolute state limits, if any, e.g. [`StateLimits::boxes`].
    pub state_limits: Option<StateLimits>,
    /// Trim state (the model's origin), `nx`.
    pub x_trim: Vec<f64>,
    /// Trim input, `nu`; it must satisfy the input limits.
    pub u_trim: Vec<f64>,
    /// Control ticks per move block (`N` entries, each `>= 1`).
    pub blocks: Vec<usize>,
    /// Control ticks between solves, `1 ..= blocks[0]`.
    pub every: usize,
    /// ADMM settings and tuning targets.
    pub admm: AdmmConfig,
    /// Table precision the target runs in (and the tuning runs the ADMM in).
    pub precision: Precision,
}

impl LinearMpc {
    /// The problem with the defaults: trim at the origin, `horizon` blocks
    /// of one tick solved every tick, no state limits,
    /// [`AdmmConfig::default`], `f32` tables. A `horizon` of 0 is reported
    /// by [`LinearMpc::design`].
    pub fn new(
        a_d: Mat<f64>,
        b_d: Mat<f64>,
        q: Mat<f64>,
        r: Mat<f64>,
        constraints: Constraints,
        horizon: usize,
    ) -> Self {
        let (nx, nu) = (a_d.nrows(), b_d.ncols());
        Self {
            label: "linear MPC".into(),
            a_d,
            b_d,
            q,
            r,
            constraints,
            state_limits: None,
            x_trim: vec![0.0; nx],
            u_trim: vec![0.0; nu],
            blocks: vec![1; horizon],
            every: 1,
            admm: AdmmConfig::default(),
            precision: Precision::F32,
        }
    }

    /// Checks the problem, solves the DARE and builds the MPC: the blocked
    /// QP, the automatic penalty of soft state rows and the ADMM's tuning.
    /// Every failure is a typed error: a shape or a non-finite entry, a
    /// trim outside a limit, a DARE without a stabilizing solution (as
    /// [`MpcError::Design`]), dimensions beyond the host runner, settings,
    /// or an ADMM that cannot meet its tolerances.
    pub fn design(&self) -> Result<MpcDesign, MpcError> {
        self.check()?;
        let fail = |cause: PointError| MpcError::Design {
            point: self.label.clone(),
            cause: MpcPointError::Point(cause),
        };
        let lqr = dare(
            self.a_d.as_ref(),
            self.b_d.as_ref(),
            self.q.as_ref(),
            self.r.as_ref(),
        )
        .map_err(|e| fail(e.into()))?;
        let (qp, admm, tuning) = condense_and_tune(&Condense {
            a_d: &self.a_d,
            b_d: &self.b_d,
            r: &self.r,
            lqr: &lqr,
            blocks: &self.blocks,
            limits: Limits {
                g: &self.constraints.g,
                h: &self.constraints.h,
            },
            x_trim: &self.x_trim,
            u_trim: &self.u_trim,
            state_limits: self.state_limits.as_ref(),
            admm: &self.admm,
            precision: self.precision,
            scale: None,
            penalty: None,
        })?;
        Ok(MpcDesign {
            label: self.label.clone(),
            point: Vec::new(),
            x_trim: self.x_trim.clone(),
            u_trim: self.u_trim.clone(),
            a_d: self.a_d.clone(),
            b_d: self.b_d.clone(),
            q: self.q.clone(),
            r: self.r.clone(),
            lqr,
            qp,
            every: self.every,
            admm,
            tuning,
            precision: self.precision,
            g: self.constraints.g.clone(),
            h: self.constraints.h.clone(),
        })
    }

    /// What the DARE and the QP do not check themselves (or check only
    /// after the expensive parts): shapes, finiteness, the blocks, and the
    /// host runner's dimensions.
    fn check(&self) -> Result<(), MpcError> {
        let (nx, nu) = (self.a_d.nrows(), self.b_d.ncols());
        let c = &self.constraints;
        let nc = c.h.len();
        for (matrix, m, rows, cols) in [
            ("A_d", &self.a_d, nx, nx),
            ("B_d", &self.b_d, nx, nu),
            ("Q", &self.q, nx, nx),
            ("R", &self.r, nu, nu),
            ("G", &c.g, nc, nu),
        ] {
            if (m.nrows(), m.ncols()) != (rows, cols) {
                return Err(MpcError::Shape {
                    matrix,
                    expected: (rows, cols),
                    got: (m.nrows(), m.ncols()),
                });
            }
            if !dense::all_finite(m.as_ref()) {
                return Err(MpcError::NonFinite { matrix });
            }
        }
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if !finite(&c.h) {
            return Err(MpcError::NonFinite { matrix: "h" });
        }
        if self.x_trim.len() != nx || self.u_trim.len() != nu {
            return Err(MpcError::Shape {
                matrix: "trim (x, u)",
                expected: (nx, nu),
                got: (self.x_trim.len(), self.u_trim.len()),
            });
        }
        if !(finite(&self.x_trim) && finite(&self.u_trim)) {
            return Err(MpcError::NonFinite { matrix: "trim" });
        }
        if let Some(l) = &self.state_limits {
            if (l.g.nrows(), l.g.ncols()) != (l.h.len(), nx) {
                return Err(MpcError::Shape {
                    matrix: "G_x",
                    expected: (l.h.len(), nx),
                    got: (l.g.nrows(), l.g.ncols()),
                });
            }
            if !(dense::all_finite(l.g.as_ref()) && finite(&l.h)) {
                return Err(MpcError::NonFinite {
                    matrix: "state limits",
                });
            }
            if l.labels.len() != l.h.len() {
                return Err(MpcError::Shape {
                    matrix: "state limit labels",
                    expected: (l.h.len(), 1),
                    got: (l.labels.len(), 1),
                });
            }
            if l.penalty.is_some_and(|mu| !(mu.is_finite() && mu > 0.0)) {
                return Err(MpcError::Settings(
                    "the state limits' penalty must be finite and > 0".into(),
                ));
            }
        }
        if self.blocks.is_empty() || self.blocks.contains(&0) {
            return Err(MpcError::Horizon);
        }
        if !(1..=self.blocks[0]).contains(&self.every) {
            return Err(MpcError::Settings(format!(
                "every = {}: must be 1 to blocks[0] = {}",
                self.every, self.blocks[0]
            )));
        }
        if nc == 0 {
            return Err(MpcError::NoInputLimits);
        }
        if nu > MAX_NU || nc > MAX_NC || nx > 255 {
            return Err(MpcError::TooLarge { nx, nu, nc });
        }
        Ok(())
    }
}

/// What [`condense_and_tune`] builds the MPC from: the design after its
/// operating point.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Condense<'a> {
    /// The control tick's `A_d`.
    pub a_d: &'a Mat<f64>,
    /// The control tick's `B_d`.
    pub b_d: &'a Mat<f64>,
    /// `R`.
    pub r: &'a Mat<f64>,
    /// The DARE solution of `(A_d, B_d, Q, R)`.
    pub lqr: &'a RiccatiSolution,
    /// Ticks per block.
    pub blocks: &'a [usize],
    /// Absolute input limits.
    pub limits: Limits<'a>,
    /// Trim state.
    pub x_trim: &'a [f64],
    /// Trim input.
    pub u_trim: &'a [f64],
    /// State limits, if any.
    pub state_limits: Option<&'a StateLimits>,
    /// ADMM settings.
    pub admm: &'a AdmmConfig,
    /// Table precision.
    pub precision: Precision,
    /// The scalings `(D, e)` instead of the QP's own (see [`TuneInput`]).
    pub scale: Option<(&'a [f64], &'a [f64])>,
    /// The soft rows' penalty instead of the automatic one, if the limits
    /// give none.
    pub penalty: Option<f64>,
}

/// The blocked QP of `c`, with the automatic penalty of soft state rows
/// unless the limits or `c` give one.
pub(crate) fn condense(c: &Condense<'_>) -> Result<BlockedQp, MpcError> {
    let mut data = BlockedData {
        a: c.a_d,
        b: c.b_d,
        r: c.r,
        p: &c.lqr.p,
        k: &c.lqr.k,
        blocks: c.blocks,
        g: c.limits.g,
        h: c.limits.h,
        u_trim: c.u_trim,
        x_trim: c.x_trim,
        state_limits: c.state_limits,
        penalty: 1.0,
    };
    let mut qp = blocked(&data)?;
    if let Some(l) = c.state_limits.filter(|l| !l.hard) {
        data.penalty = match l.penalty.or(c.penalty) {
            Some(mu) => mu,
            None => auto_penalty(&qp, c.lqr, c.x_trim, c.admm.samples)?,
        };
        qp = blocked(&data)?;
    }
    Ok(qp)
}

/// The blocked QP (with the automatic penalty of soft state rows unless
/// the limits give one), and the ADMM's tables and tuning: the part of an
/// MPC design shared by specs and matrices.
pub(crate) fn condense_and_tune(
    c: &Condense<'_>,
) -> Result<(BlockedQp, AdmmTables, Tuning), MpcError> {
    let qp = condense(c)?;
    let (admm, tuning) = tune(
        &TuneInput {
            qp: &qp,
            p: &c.lqr.p,
            x_trim: c.x_trim,
            u_trim: c.u_trim,
            limits: c.limits,
            precision: c.precision,
            scale: c.scale,
        },
        c.admm,
    )?;
    Ok((qp, admm, tuning))
}
