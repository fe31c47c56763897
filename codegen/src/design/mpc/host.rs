//! The reference solve on the host: Clarabel (interior point, `f64`) on the
//! condensed QP.

use super::condense::CondensedQp;
use super::MpcError;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

/// How a Clarabel solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HostStatus {
    /// Solved to the tolerances below.
    Solved,
    /// Solved to Clarabel's reduced tolerances only.
    AlmostSolved,
    /// Primal infeasible (cannot happen for a feasible trim: `U = 0` is
    /// feasible; reported if the data say otherwise).
    Infeasible,
    /// Anything else: iteration limit, numerical trouble, ...
    NotSolved,
}

impl HostStatus {
    /// Stable lower-case name (JSON and reports).
    pub fn name(self) -> &'static str {
        match self {
            HostStatus::Solved => "solved",
            HostStatus::AlmostSolved => "almost_solved",
            HostStatus::Infeasible => "infeasible",
            HostStatus::NotSolved => "not_solved",
        }
    }
}

/// Clarabel's answer.
#[derive(Debug, Clone)]
pub struct HostSolution {
    /// The input deviations `U` (`N nu`); meaningful for `Solved` and
    /// `AlmostSolved`.
    pub du: Vec<f64>,
    /// Outcome.
    pub status: HostStatus,
    /// Clarabel's own status, for messages.
    pub detail: String,
    /// Interior-point iterations.
    pub iterations: u32,
    /// The active-set polish succeeded: `du` solves the KKT system of the
    /// rows Clarabel found active, to rounding.
    pub polished: bool,
}

/// Tolerances of the reference solve: Clarabel's defaults are `1e-8`; the
/// LQR-equivalence check asks for `1e-8` relative on the first input, so the
/// reference is solved two orders tighter.
const TOL: f64 = 1e-10;

/// A Clarabel problem set up once for a QP; [`HostSolver::solve`] changes
/// only the linear term.
pub struct HostSolver {
    p: CscMatrix<f64>,
    a: CscMatrix<f64>,
    b: Vec<f64>,
    nz: usize,
    h: faer::Mat<f64>,
    c: faer::Mat<f64>,
}

fn csc(m: &faer::Mat<f64>, upper_only: bool) -> CscMatrix<f64> {
    let (rows, cols) = (m.nrows(), m.ncols());
    let mut colptr = Vec::with_capacity(cols + 1);
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    colptr.push(0);
    for j in 0..cols {
        let last = if upper_only { (j + 1).min(rows) } else { rows };
        for i in 0..last {
            let v = m[(i, j)];
            if v != 0.0 {
                rowval.push(i);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(rows, cols, colptr, rowval, nzval)
}

impl HostSolver {
    /// Prepares the sparse data of `qp` (upper triangle of `H`, the rows `C`).
    pub fn new(qp: &CondensedQp) -> Self {
        Self {
            p: csc(&qp.h, true),
            a: csc(&qp.c, false),
            b: qp.upper.clone(),
            nz: qp.nz(),
            h: qp.h.clone(),
            c: qp.c.clone(),
        }
    }

    /// Solves the QP for the linear term `q` (`N nu` entries).
    pub fn solve(&self, q: &[f64]) -> Result<HostSolution, MpcError> {
        if q.len() != self.p.n {
            return Err(MpcError::Shape {
                matrix: "q",
                expected: (self.p.n, 1),
                got: (q.len(), 1),
            });
        }
        if !q.iter().all(|v| v.is_finite()) {
            return Err(MpcError::NonFinite { matrix: "q" });
        }
        let settings = DefaultSettingsBuilder::<f64>::default()
            .verbose(false)
            .tol_gap_abs(TOL)
            .tol_gap_rel(TOL)
            .tol_feas(TOL)
            .tol_ktratio(1e-8)
            .max_iter(200)
            .max_threads(1)
            .build()
            .map_err(|e| MpcError::Solver(format!("Clarabel settings: {e}")))?;
        let cones = [SupportedConeT::NonnegativeConeT(self.nz)];
        let mut solver = DefaultSolver::new(&self.p, q, &self.a, &self.b, &cones, settings)
            .map_err(|e| MpcError::Solver(format!("Clarabel setup: {e}")))?;
        solver.solve();
        let s = &solver.solution;
        let status = match s.status {
            SolverStatus::Solved => HostStatus::Solved,
            SolverStatus::AlmostSolved => HostStatus::AlmostSolved,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                HostStatus::Infeasible
            }
            _ => HostStatus::NotSolved,
        };
        let polish = match status {
            HostStatus::Solved | HostStatus::AlmostSolved => self.polish(q, &s.z, &s.s),
            _ => None,
        };
        Ok(HostSolution {
            polished: polish.is_some(),
            du: polish.unwrap_or_else(|| s.x.clone()),
            status,
            detail: format!("{:?}", s.status),
            iterations: s.iterations,
        })
    }

    /// Interior-point solutions are accurate to the solver's tolerances
    /// relative to the data's norms (measured: 2e-5 relative on saturating
    /// RoboFly states). Polishing, as OSQP does: take the rows where the
    /// multiplier exceeds the slack as active, solve the equality-constrained
    /// KKT system `[H C_W'; C_W 0] [U; y] = [-q; b_W]` exactly (LU), and keep
    /// the result only if it is feasible and its multipliers are `>= 0`.
    fn polish(&self, q: &[f64], z: &[f64], slack: &[f64]) -> Option<Vec<f64>> {
        let n = q.len();
        let w: Vec<usize> = (0..self.nz).filter(|&i| z[i] > slack[i]).collect();
        let m = n + w.len();
        let kkt = faer::Mat::from_fn(m, m, |r, c| match (r < n, c < n) {
            (true, true) => self.h[(r, c)],
            (true, false) => self.c[(w[c - n], r)],
            (false, true) => self.c[(w[r - n], c)],
            (false, false) => 0.0,
        });
        let rhs = faer::Mat::from_fn(m, 1, |r, _| if r < n { -q[r] } else { self.b[w[r - n]] });
        let sol = crate::linalg::dense::Lu::new(kkt.as_ref())
            .ok()?
            .solve(rhs.as_ref());
        let x: Vec<f64> = (0..n).map(|i| sol[(i, 0)]).collect();
        let scale = 1.0 + q.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let dual_ok = (n..m).all(|r| sol[(r, 0)] >= -1e-9 * scale);
        let primal_ok = (0..self.nz).all(|i| {
            let cx: f64 = (0..n).map(|j| self.c[(i, j)] * x[j]).sum();
            cx <= self.b[i] + 1e-9 * (1.0 + self.b[i].abs())
        });
        (dual_ok && primal_ok && x.iter().all(|v| v.is_finite())).then_some(x)
    }
}
