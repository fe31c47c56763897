//! Condensed MPC with input limits at one operating point of a spec.
//!
//! # Formulation
//! At the operating point (trim `x_trim`, `u_trim`; discrete model
//! `x+ = A x + B u` in deviations from the trim, from the exact Jacobians and
//! a zero-order hold at the spec's rate) the MPC over `N` stages is
//!
//! ```text
//! minimize   sum_{k=0}^{N-1} (x_k' Q x_k + du_k' R du_k) + x_N' P x_N
//! subject to x_{k+1} = A x_k + B du_k,   x_0 = dx0 = x - x_ref,
//!            G (u_trim + du_k) <= h      for k = 0 .. N-1,
//! ```
//!
//! with `P` the solution of the DARE for `(A, B, Q, R)`: the cost-to-go of
//! the LQR beyond the horizon, so that without active limits the MPC's first
//! input is exactly the LQR's `u_trim - K dx0` (Bellman's principle; tested).
//! Boxes are rows of `G` (a `[lo, hi]` bound is `u_j <= hi`, `-u_j <= -lo`).
//!
//! Condensing eliminates the states: with `X = [x_1; ...; x_N] = Phi dx0 +
//! Gamma U`, `Phi = [A; A^2; ...; A^N]`, `Gamma` block lower triangular with
//! blocks `Gamma_ij = A^(i-j) B` (`j <= i`), `Qbar = blkdiag(Q, ..., Q, P)`,
//! `Rbar = blkdiag(R, ..., R)`, half the cost is, up to a constant,
//!
//! ```text
//! 1/2 U' H U + q' U,    H = Gamma' Qbar Gamma + Rbar,    q = F dx0,    F = Gamma' Qbar Phi,
//! ```
//!
//! and the limits are `C U <= b` with `C = blkdiag(G, ..., G)` and `b` the
//! stage bound `h - G u_trim` repeated (`>= 0`, since the trim is feasible,
//! so `U = 0` is always feasible and the QP always has a solution). In the
//! issue's `l <= C U <= u` form every `l` is `-inf`. `H` is positive definite
//! because `R` is.
//!
//! # Solvers
//! - host: [`host::HostSolver`] (Clarabel, `f64`, tolerances `1e-10`);
//! - target: `gainsched_runtime::Mpc` (ADMM, fixed iterations, table
//!   precision) over [`admm::AdmmTables`], whose `rho` and iteration count
//!   [`tune::tune`] chooses offline against Clarabel.
//!
//! [`json`] compares the three answers (Clarabel, ADMM, LQR) for one state
//! and exports sampled instances for other solvers (`gainsched mpc`).

pub mod admm;
pub mod condense;
pub mod host;
pub mod json;
pub mod predict;
pub mod soft;
pub mod tune;

use crate::design::point::{
    design_point, OperatingPoint, Plant, PointError, PointRequest, Weights,
};
use crate::design::riccati::RiccatiSolution;
use crate::limits::Limits;
use crate::model::Model;
use crate::spec::{ModelSpec, MpcConfig, Precision, Spec};
use admm::{runner, AdmmRunner, AdmmTables};
use condense::{condense, CondensedQp, QpData};
use faer::Mat;
use host::{HostSolution, HostSolver, HostStatus};
use predict::{blocked, BlockedData, BlockedQp};
use soft::SoftSolver;
use tune::{tune, TuneInput, Tuning};

/// Why an MPC could not be built or solved. `Display` is one line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MpcError {
    /// The spec has no `[mpc]` section.
    #[error("{file}: no [mpc] section (add one with at least `horizon = N`)")]
    NoSection {
        /// Spec file.
        file: String,
    },
    /// The horizon is zero.
    #[error("the MPC horizon must be at least 1")]
    Horizon,
    /// A matrix has the wrong shape.
    #[error("matrix {matrix} is {}x{} but must be {}x{}", got.0, got.1, expected.0, expected.1)]
    Shape {
        /// Which matrix.
        matrix: &'static str,
        /// Required shape.
        expected: (usize, usize),
        /// Given shape.
        got: (usize, usize),
    },
    /// A matrix holds NaN or infinity.
    #[error("matrix {matrix} has a non-finite entry")]
    NonFinite {
        /// Which matrix.
        matrix: &'static str,
    },
    /// The trim input violates a limit.
    #[error("the trim input violates input constraint row {row}: the MPC needs a feasible trim")]
    TrimInfeasible {
        /// Row of `G`.
        row: usize,
    },
    /// The target's solver cannot run this MPC yet.
    #[error(
        "the target's MPC solver handles input limits over one-tick stages only so far: a spec \
         with [mpc.state_limits], mpc.blocks or mpc.every flies on the host (gainsched simulate, \
         mpc-clarabel) and generates no MPC tables"
    )]
    TargetSolver,
    /// The trim state violates a state limit.
    #[error("the trim state at the MPC's operating point violates the state limit {row}")]
    TrimExcluded {
        /// The row's description, with its spec line.
        row: String,
    },
    /// `H` (or the ADMM matrix) is not positive definite.
    #[error("the condensed Hessian H is not positive definite (is R > 0?)")]
    NotPositiveDefinite,
    /// The design at the operating point failed.
    #[error("at the MPC operating point {point}: {cause}")]
    Design {
        /// Operating point label.
        point: String,
        /// Cause.
        #[source]
        cause: MpcPointError,
    },
    /// Clarabel refused the problem.
    #[error("{0}")]
    Solver(String),
    /// Clarabel did not solve a tuning sample.
    #[error("Clarabel did not solve tuning sample {sample}: {status}")]
    Reference {
        /// Sample index.
        sample: usize,
        /// Clarabel's status.
        status: String,
    },
    /// Bad ADMM settings.
    #[error("ADMM settings: {0}")]
    Settings(String),
    /// The ADMM cannot meet its tolerance.
    #[error("ADMM tuning: {0}")]
    Tuning(String),
    /// Dimensions beyond what the host runner is compiled for.
    #[error(
        "the host ADMM runner supports up to {} states, {} inputs and {} constraint rows; \
         this MPC has {nx}, {nu}, {nc}",
        admm::MAX_NX,
        admm::MAX_NU,
        admm::MAX_NC
    )]
    TooLarge {
        /// States.
        nx: usize,
        /// Inputs.
        nu: usize,
        /// Rows.
        nc: usize,
    },
}

/// Why the MPC's operating point could not be designed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MpcPointError {
    /// Trim, linearization, zero-order hold or Riccati failed.
    #[error(transparent)]
    Point(#[from] PointError),
    /// A linear model with several matrices, and no node named.
    #[error("a linear model needs a grid node")]
    NoNode,
    /// A continuous-time spec.
    #[error("the MPC needs a discrete rate")]
    NoRate,
}

/// The MPC of a spec: operating point, QP, ADMM tables and their tuning.
#[derive(Debug, Clone)]
pub struct MpcDesign {
    /// Operating point label (e.g. `u=0 m/s, theta=0 deg`).
    pub label: String,
    /// Scheduling values, SI.
    pub point: Vec<f64>,
    /// Trim state.
    pub x_trim: Vec<f64>,
    /// Trim input.
    pub u_trim: Vec<f64>,
    /// `A_d`.
    pub a_d: Mat<f64>,
    /// `B_d`.
    pub b_d: Mat<f64>,
    /// The LQR for the MPC's weights (its `P` is the terminal weight).
    pub lqr: RiccatiSolution,
    /// The condensed QP.
    pub qp: CondensedQp,
    /// The blocked QP in the corrections of the pre-stabilized loop, with
    /// the state rows (see [`predict`]).
    pub blocked: BlockedQp,
    /// Control ticks between solves.
    pub every: usize,
    /// The ADMM tables.
    pub admm: AdmmTables,
    /// How `rho` and the iteration count were chosen, and the errors.
    pub tuning: Tuning,
    /// Table precision.
    pub precision: Precision,
    /// Absolute limits `G`.
    pub g: Mat<f64>,
    /// Absolute limits `h`.
    pub h: Vec<f64>,
}

impl MpcDesign {
    /// The absolute limits.
    pub fn limits(&self) -> Limits<'_> {
        Limits {
            g: &self.g,
            h: &self.h,
        }
    }

    /// The runtime's ADMM over these tables, in the table precision.
    pub fn runner(&self) -> Result<Box<dyn AdmmRunner>, MpcError> {
        match self.precision {
            Precision::F32 => runner::<f32>(
                &self.qp,
                &self.admm,
                &self.x_trim,
                &self.u_trim,
                self.limits(),
            ),
            Precision::F64 => runner::<f64>(
                &self.qp,
                &self.admm,
                &self.x_trim,
                &self.u_trim,
                self.limits(),
            ),
        }
    }

    /// The plain LQR input `u_trim - K dx0` (unconstrained), model units.
    pub fn lqr_input(&self, dx0: &[f64]) -> Vec<f64> {
        let k = &self.lqr.k;
        (0..self.qp.nu)
            .map(|i| self.u_trim[i] - (0..self.qp.nx).map(|j| k[(i, j)] * dx0[j]).sum::<f64>())
            .collect()
    }

    /// Clarabel's solution for the initial deviation `dx0`.
    pub fn host_solve(&self, dx0: &[f64]) -> Result<HostSolution, MpcError> {
        HostSolver::new(&self.qp).solve(&self.qp.linear_term(dx0))
    }
}

/// The host's MPC of a spec: the operating point and the blocked QP with
/// its state rows, solved by Clarabel ([`soft::SoftSolver`]).
#[derive(Debug, Clone)]
pub struct HostMpc {
    /// Operating point label.
    pub label: String,
    /// Trim state.
    pub x_trim: Vec<f64>,
    /// Trim input.
    pub u_trim: Vec<f64>,
    /// The control tick's `A_d` (deviations from the trim).
    pub a_d: Mat<f64>,
    /// The control tick's `B_d`.
    pub b_d: Mat<f64>,
    /// The LQR of the MPC's weights at the control rate: the loop the MPC
    /// corrects, and what it reduces to without an active limit.
    pub lqr: RiccatiSolution,
    /// The QP.
    pub blocked: BlockedQp,
    /// Control ticks between solves.
    pub every: usize,
    /// Absolute actuator limits `G`.
    pub g: Mat<f64>,
    /// Absolute actuator limits `h`.
    pub h: Vec<f64>,
}

impl HostMpc {
    /// `true` when the target's ADMM solves this MPC: no state limits,
    /// blocks of one tick, a solve every tick (the target's solver for
    /// state rows and move blocks is not built yet).
    pub fn target_ready(&self) -> bool {
        self.blocked.state_h.is_empty()
            && self.blocked.blocks.iter().all(|m| *m == 1)
            && self.every == 1
    }
}

/// The operating point of `cfg`: label, trim, exact linearization, ZOH and
/// the LQR of the MPC's weights.
fn operating_point(spec: &Spec, cfg: &MpcConfig) -> Result<(String, OperatingPoint), MpcError> {
    let label = spec.label(&cfg.point);
    let fail = |cause: MpcPointError| MpcError::Design {
        point: label.clone(),
        cause,
    };
    let hz = spec.rate_hz.ok_or_else(|| fail(MpcPointError::NoRate))?;
    let weights = Weights::Unchecked {
        q: cfg.q.as_ref(),
        r: cfg.r.as_ref(),
    };
    let op = match &spec.model {
        ModelSpec::Nonlinear(model) => {
            let mut ts = spec.trim.clone();
            for (ax, v) in spec.axes.iter().zip(&cfg.point) {
                ts.values.insert(ax.variable.clone(), *v);
            }
            design_point(PointRequest {
                plant: Plant::Nonlinear {
                    model,
                    trim: &ts,
                    warm: None,
                },
                label: &label,
                limits: None,
                rate_hz: Some(hz),
                weights,
            })
        }
        ModelSpec::Linear(ms) => {
            let node = cfg.node.ok_or_else(|| fail(MpcPointError::NoNode))?;
            let m = if ms.len() == 1 { &ms[0] } else { &ms[node] };
            design_point::<Model>(PointRequest {
                plant: Plant::Linear { a: m.a(), b: m.b() },
                label: &label,
                limits: None,
                rate_hz: Some(hz),
                weights,
            })
        }
    }
    .map_err(|e| fail(e.into()))?;
    Ok((label, op))
}

fn section(spec: &Spec) -> Result<&MpcConfig, MpcError> {
    spec.mpc.as_ref().ok_or_else(|| MpcError::NoSection {
        file: spec.file.display().to_string(),
    })
}

/// The host's MPC of `spec` (its `[mpc]` section; `horizon` replaces the
/// blocks by that many one-tick blocks solved every tick): operating point,
/// LQR, blocked QP, and the automatic penalty of soft state rows.
pub fn design_host(spec: &Spec, horizon: Option<usize>) -> Result<HostMpc, MpcError> {
    let cfg = section(spec)?;
    let (label, op) = operating_point(spec, cfg)?;
    host_of(spec, cfg, horizon, label, &op)
}

fn host_of(
    spec: &Spec,
    cfg: &MpcConfig,
    horizon: Option<usize>,
    label: String,
    op: &OperatingPoint,
) -> Result<HostMpc, MpcError> {
    let (blocks, every) = match horizon {
        Some(n) => (vec![1; n], 1),
        None => (cfg.blocks.clone(), cfg.every),
    };
    let c = &spec.constraints;
    let mut data = BlockedData {
        a: &op.design_a,
        b: &op.design_b,
        r: &cfg.r,
        p: &op.lqr.p,
        k: &op.lqr.k,
        blocks: &blocks,
        g: &c.g,
        h: &c.h,
        u_trim: &op.trim.u,
        x_trim: &op.trim.x,
        state_limits: cfg.state_limits.as_ref(),
        penalty: 1.0,
    };
    let mut qp = blocked(&data)?;
    if let Some(l) = cfg.state_limits.as_ref().filter(|l| !l.hard) {
        data.penalty = match l.penalty {
            Some(mu) => mu,
            None => auto_penalty(&qp, &op.lqr, &op.trim.x, cfg.admm.samples)?,
        };
        qp = blocked(&data)?;
    }
    Ok(HostMpc {
        label,
        x_trim: op.trim.x.clone(),
        u_trim: op.trim.u.clone(),
        a_d: op.design_a.clone(),
        b_d: op.design_b.clone(),
        lqr: op.lqr.clone(),
        blocked: qp,
        every,
        g: c.g.clone(),
        h: c.h.clone(),
    })
}

/// Builds the MPC of `spec` (its `[mpc]` section), with the horizon
/// replaced by `horizon` when given: operating point, exact linearization,
/// zero-order hold, DARE for the terminal weight, condensing, ADMM tuning.
/// Specs with state limits or move blocks fail with
/// [`MpcError::TargetSolver`]: they fly on the host only
/// ([`design_host`]).
pub fn design(spec: &Spec, horizon: Option<usize>) -> Result<MpcDesign, MpcError> {
    let cfg = section(spec)?;
    let (label, op) = operating_point(spec, cfg)?;
    let host = host_of(spec, cfg, horizon, label.clone(), &op)?;
    if !host.target_ready() {
        return Err(MpcError::TargetSolver);
    }
    let horizon = host.blocked.horizon();
    let (x_trim, u_trim, a_d, b_d, lqr) = (op.trim.x, op.trim.u, op.design_a, op.design_b, op.lqr);
    let c = &spec.constraints;
    let qp = condense(
        &QpData {
            a: &a_d,
            b: &b_d,
            q: &cfg.q,
            r: &cfg.r,
            p: &lqr.p,
            g: &c.g,
            h: &c.h,
            u_trim: &u_trim,
        },
        horizon,
    )?;
    let (admm, tuning) = tune(
        &TuneInput {
            qp: &qp,
            k: &lqr.k,
            p: &lqr.p,
            x_trim: &x_trim,
            u_trim: &u_trim,
            limits: Limits { g: &c.g, h: &c.h },
            precision: spec.precision,
        },
        &cfg.admm,
    )?;
    Ok(MpcDesign {
        label,
        point: cfg.point.clone(),
        x_trim,
        u_trim,
        a_d,
        b_d,
        lqr,
        qp,
        blocked: host.blocked,
        every: host.every,
        admm,
        tuning,
        precision: spec.precision,
        g: c.g.clone(),
        h: c.h.clone(),
    })
}

/// The margin of the automatic exact penalty over the largest multiplier
/// seen on the sampled states.
pub const PENALTY_MARGIN: f64 = 10.0;

/// The automatic penalty `mu` of soft state rows: [`PENALTY_MARGIN`] times
/// the largest multiplier of any row of the hard problem over the tuning
/// samples (the states the solver is checked on), so that on every sampled
/// state whose hard problem is feasible the soft solution is the hard one
/// (the l1 penalty is exact for `mu` above the multipliers). The
/// multipliers grow with the distance from the reference; states farther
/// out than the samples may see a soft solution that violates a limit the
/// hard problem could have held, by as little as `mu` makes worthwhile.
fn auto_penalty(
    hard: &BlockedQp,
    lqr: &RiccatiSolution,
    x_trim: &[f64],
    samples: usize,
) -> Result<f64, MpcError> {
    let mut h = hard.clone();
    h.hard = true;
    let solver = SoftSolver::new(&h);
    let states = predict::sample_states(hard, &lqr.p, samples, tune::TUNING_SEED);
    let mut worst: f64 = 0.0;
    for dx in &states {
        let sol = solver.solve(dx, x_trim)?;
        if sol.status == HostStatus::Solved {
            let m = sol.multipliers.iter().fold(0.0f64, |a, v| a.max(*v));
            worst = worst.max(m);
        }
    }
    if worst > 0.0 && worst.is_finite() {
        Ok(PENALTY_MARGIN * worst)
    } else {
        Err(MpcError::Tuning(
            "no sampled state activates a limit: give mpc.state_limits.penalty".into(),
        ))
    }
}
