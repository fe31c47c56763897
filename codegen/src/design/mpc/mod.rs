//! The MPC at one operating point of a spec: input limits, soft or hard
//! state limits, move blocks.
//!
//! # Formulation
//! At the operating point (trim `x_trim`, `u_trim`; the control tick's model
//! `x+ = A x + B du` in deviations from the trim, from the exact Jacobians
//! and a zero-order hold at the spec's rate), the MPC minimizes the LQR's
//! own cost over the horizon with the DARE solution `P` as terminal cost,
//! subject to the actuator limits and the state limits. It chooses
//! corrections to the LQR, `du = c - K x`, held over move blocks; the cost
//! is then `x0'P x0 + sum_j m_j c_j' W c_j` (see [`predict`] for the
//! derivation), so without an active limit `c = 0` and the first input is
//! exactly the LQR's `u_trim - K dx0`, whatever the blocks.
//!
//! # Solvers
//! - host: [`host::HostSolver`] (Clarabel, `f64`, tolerances `1e-10`, with
//!   soft rows as an exact penalty and an active-set polish);
//! - target: `gainsched_runtime::Mpc` (OSQP's ADMM, fixed iterations, table
//!   precision) over [`admm::AdmmTables`], whose `rho` and iteration count
//!   [`tune::tune`] chooses offline against Clarabel on states that test
//!   it.
//!
//! [`json`] compares the three answers (Clarabel, ADMM, LQR) for one state
//! and exports sampled instances for other solvers (`gainsched mpc`);
//! [`linear`] builds the same MPC from matrices instead of a spec.

pub mod admm;
pub mod host;
mod joint;
pub mod json;
pub mod linear;
pub mod predict;
pub mod sched_runner;
pub mod schedule;
pub mod tune;

use crate::design::point::{
    design_point, OperatingPoint, Plant, PointError, PointRequest, Weights,
};
use crate::design::riccati::RiccatiSolution;
use crate::limits::Limits;
use crate::model::Model;
use crate::spec::{ModelSpec, MpcConfig, Precision, Spec};
use admm::{runner, AdmmRunner, AdmmTables};
use faer::Mat;
use host::{HostSolution, HostSolver, HostStatus};
use predict::BlockedQp;
use tune::Tuning;

/// Why an MPC could not be built or solved. `Display` is one line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MpcError {
    /// The spec has no `[mpc]` section.
    #[error("{file}: no [mpc] section (add one with at least `horizon = N`)")]
    NoSection {
        /// Spec file.
        file: String,
    },
    /// The horizon is zero, or a block is.
    #[error("the MPC needs at least one block, each of at least one tick")]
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
    /// No input limits: without them the MPC is the LQR.
    #[error(
        "the MPC needs input limits (G u <= h with at least one row); without them it is the LQR"
    )]
    NoInputLimits,
    /// Dimensions beyond what the host runner is compiled for.
    #[error(
        "the host ADMM runner supports up to 255 states, {} inputs and {} actuator rows; \
         this MPC has {nx}, {nu}, {nc}",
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
    /// The stage state weight `Q` of the MPC (and of its LQR), SI.
    pub q: Mat<f64>,
    /// The stage input weight `R` of the MPC (and of its LQR), SI.
    pub r: Mat<f64>,
    /// The LQR for the MPC's weights (its `P` is the terminal weight).
    pub lqr: RiccatiSolution,
    /// The QP in the corrections of the pre-stabilized loop, with the state
    /// rows (see [`predict`]).
    pub qp: BlockedQp,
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

    /// Clarabel's solution for the initial deviation `dx0` (reference: the
    /// trim).
    pub fn host_solve(&self, dx0: &[f64]) -> Result<HostSolution, MpcError> {
        HostSolver::new(&self.qp).solve(dx0, &self.x_trim)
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

pub(crate) fn section(spec: &Spec) -> Result<&MpcConfig, MpcError> {
    spec.mpc.as_ref().ok_or_else(|| MpcError::NoSection {
        file: spec.file.display().to_string(),
    })
}

/// Builds the MPC of `spec` (its `[mpc]` section; `blocks` replaces the
/// spec's move blocks, solved every `blocks[0]` ticks): operating point,
/// exact linearization, zero-order hold, DARE, the blocked QP with the
/// automatic penalty of soft state rows, and the ADMM's tuning.
pub fn design(spec: &Spec, blocks: Option<&[usize]>) -> Result<MpcDesign, MpcError> {
    design_with(spec, section(spec)?, blocks, None)
}

/// [`design`] with the section `cfg` (its point, its ADMM settings) in
/// place of the spec's, and the scalings `(D, e)` given.
pub(crate) fn design_with(
    spec: &Spec,
    cfg: &MpcConfig,
    blocks: Option<&[usize]>,
    scale: Option<(&[f64], &[f64])>,
) -> Result<MpcDesign, MpcError> {
    let (blocks, every) = match blocks {
        Some(b) if b.is_empty() || b.contains(&0) => return Err(MpcError::Horizon),
        Some(b) => (b.to_vec(), b[0]),
        None => (cfg.blocks.clone(), cfg.every),
    };
    let (label, op) = operating_point(spec, cfg)?;
    let c = &spec.constraints;
    let (qp, admm, tuning) = linear::condense_and_tune(&linear::Condense {
        a_d: &op.design_a,
        b_d: &op.design_b,
        r: &cfg.r,
        lqr: &op.lqr,
        blocks: &blocks,
        limits: Limits { g: &c.g, h: &c.h },
        x_trim: &op.trim.x,
        u_trim: &op.trim.u,
        state_limits: cfg.state_limits.as_ref(),
        admm: &cfg.admm,
        precision: spec.precision,
        scale,
        penalty: None,
    })?;
    Ok(MpcDesign {
        label,
        point: cfg.point.clone(),
        x_trim: op.trim.x,
        u_trim: op.trim.u,
        a_d: op.design_a,
        b_d: op.design_b,
        q: cfg.q.clone(),
        r: cfg.r.clone(),
        lqr: op.lqr,
        qp,
        every,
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
pub(crate) fn auto_penalty(
    hard: &BlockedQp,
    lqr: &RiccatiSolution,
    x_trim: &[f64],
    samples: usize,
) -> Result<f64, MpcError> {
    let mut h = hard.clone();
    h.hard = true;
    let solver = HostSolver::new(&h);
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
