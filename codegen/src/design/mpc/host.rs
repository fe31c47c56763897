//! The reference solve on the host: Clarabel (interior point, `f64`) on
//! the blocked QP, with soft state rows as an exact penalty.
//!
//! # The soft problem
//! With `A c + E dx0 <= b` the rows of [`BlockedQp::rows`], hard rows `H`
//! and soft rows `S` (the state rows unless the spec says `hard = true`):
//!
//! ```text
//! minimize   1/2 c'Hc + mu sum_(i in S) s_i
//! subject to a_i'c + e_i'dx0 <= b_i          (i in H)
//!            a_i'c + e_i'dx0 <= b_i + s_i,  s_i >= 0   (i in S)
//! ```
//!
//! This is the exact (l1) penalty: whenever the hard problem is feasible and
//! its multipliers satisfy `lambda_i < mu` on the soft rows, both problems
//! have the same solution (Fletcher, *Practical Methods of Optimization*,
//! Thm. 14.3.1); otherwise the soft one violates the rows as little as the
//! weight `mu` makes worthwhile. It is always feasible: the actuator rows
//! hold block by block (see [`super::predict`]). Its multipliers are those
//! of the hard problem, clipped to `[0, mu]` on the soft rows.

use super::predict::BlockedQp;
use super::MpcError;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use faer::Mat;

/// How a Clarabel solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HostStatus {
    /// Solved to the tolerances below.
    Solved,
    /// Solved to Clarabel's reduced tolerances only.
    AlmostSolved,
    /// Primal infeasible (only with hard state rows: the actuator rows
    /// alone are always feasible; see [`super::predict`]).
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

/// Clarabel's answer to one blocked QP.
#[derive(Debug, Clone)]
pub struct HostSolution {
    /// The corrections `c` (`N nu`), meaningful when solved.
    pub c: Vec<f64>,
    /// The first input deviation `du_0 = -K dx0 + c_0`.
    pub du0: Vec<f64>,
    /// Outcome (`Infeasible` only for hard state rows).
    pub status: HostStatus,
    /// Clarabel's own status.
    pub detail: String,
    /// Interior-point iterations.
    pub iterations: u32,
    /// The polish succeeded (see [`HostSolver::solve`]).
    pub polished: bool,
    /// `1/2 c'Hc + mu sum s`: the MPC's cost minus `dx0' P dx0`.
    pub objective: f64,
    /// One multiplier per row (`>= 0`; `<= mu` on soft rows).
    pub multipliers: Vec<f64>,
    /// The rows at or beyond their bound.
    pub active: Vec<usize>,
    /// Largest violation of a state row, in the row's (normalized SI)
    /// units; 0 when every state row holds.
    pub state_violation: f64,
}

/// Tolerances of the reference solve: Clarabel's defaults are `1e-8`; the
/// LQR-equivalence check asks for `1e-8` relative on the first input, so the
/// reference is solved two orders tighter.
const TOL: f64 = 1e-10;

/// The blocked QP set up for Clarabel; [`HostSolver::solve`] changes only
/// the bounds.
pub struct HostSolver {
    qp: BlockedQp,
    a: Mat<f64>,
    e: Mat<f64>,
    soft: Vec<usize>,
    scale: Vec<f64>,
    p_csc: CscMatrix<f64>,
    a_csc: CscMatrix<f64>,
}

fn csc(m: &Mat<f64>, upper_only: bool) -> CscMatrix<f64> {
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
    /// Prepares the sparse data of `qp`.
    pub fn new(qp: &BlockedQp) -> Self {
        let (a, e) = qp.rows();
        let (nv, nr) = (qp.nv(), qp.nr());
        let soft: Vec<usize> = (0..nr).filter(|&r| qp.soft(r)).collect();
        let ns = soft.len();
        // variables [c; s], rows [A -S; 0 -I]
        let p = Mat::from_fn(nv + ns, nv + ns, |r, c| {
            if r < nv && c < nv {
                qp.h[(r, c)]
            } else {
                0.0
            }
        });
        // Each row scaled to a largest coefficient of 1 (the state rows'
        // are ~1e-3 rad per V of correction); a soft row's slack is in the
        // scaled row's units, so its penalty is mu / scale.
        let scale: Vec<f64> = (0..nr)
            .map(|r| {
                let m = (0..nv).fold(0.0f64, |m, c| m.max(a[(r, c)].abs()));
                if m > 0.0 && m.is_finite() {
                    1.0 / m
                } else {
                    1.0
                }
            })
            .collect();
        let big = Mat::from_fn(nr + ns, nv + ns, |r, c| match (r < nr, c < nv) {
            (true, true) => scale[r] * a[(r, c)],
            (true, false) => {
                if soft[c - nv] == r {
                    -1.0
                } else {
                    0.0
                }
            }
            (false, true) => 0.0,
            (false, false) => {
                if r - nr == c - nv {
                    -1.0
                } else {
                    0.0
                }
            }
        });
        Self {
            qp: qp.clone(),
            scale,
            p_csc: csc(&p, true),
            a_csc: csc(&big, false),
            a,
            e,
            soft,
        }
    }

    /// The QP.
    pub fn qp(&self) -> &BlockedQp {
        &self.qp
    }

    /// The row bounds `b - E dx0` for deviation `dx0` and reference `x_ref`.
    pub fn rhs(&self, dx0: &[f64], x_ref: &[f64]) -> Vec<f64> {
        let b = self.qp.bounds(x_ref);
        (0..self.qp.nr())
            .map(|r| {
                b[r] - (0..self.qp.nx)
                    .map(|c| self.e[(r, c)] * dx0[c])
                    .sum::<f64>()
            })
            .collect()
    }

    /// Solves for the deviation `dx0 = x - x_ref` and the absolute
    /// reference `x_ref`. The interior-point answer is polished as OSQP
    /// does: with the rows Clarabel found active and the soft rows it found
    /// violated (their multiplier is `mu`), the KKT system is solved exactly
    /// and kept only when its multipliers and rows are consistent.
    pub fn solve(&self, dx0: &[f64], x_ref: &[f64]) -> Result<HostSolution, MpcError> {
        let (nv, nr, ns) = (self.qp.nv(), self.qp.nr(), self.soft.len());
        if dx0.len() != self.qp.nx || x_ref.len() != self.qp.nx {
            return Err(MpcError::Shape {
                matrix: "dx0 / x_ref",
                expected: (self.qp.nx, 1),
                got: (dx0.len(), x_ref.len()),
            });
        }
        if !dx0.iter().chain(x_ref).all(|v| v.is_finite()) {
            return Err(MpcError::NonFinite {
                matrix: "dx0 / x_ref",
            });
        }
        let rhs = self.rhs(dx0, x_ref);
        let mu = self.qp.penalty;
        let q: Vec<f64> = (0..nv + ns)
            .map(|i| {
                if i < nv {
                    0.0
                } else {
                    mu / self.scale[self.soft[i - nv]]
                }
            })
            .collect();
        let b: Vec<f64> = rhs
            .iter()
            .zip(&self.scale)
            .map(|(v, s)| v * s)
            .chain((0..ns).map(|_| 0.0))
            .collect();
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
        let cones = [SupportedConeT::NonnegativeConeT(nr + ns)];
        let mut solver = DefaultSolver::new(&self.p_csc, &q, &self.a_csc, &b, &cones, settings)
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
        let solved = matches!(status, HostStatus::Solved | HostStatus::AlmostSolved);
        let ipm_c: Vec<f64> = s.x[..nv].to_vec();
        // multipliers and slacks of the original rows
        let ipm_y: Vec<f64> = (0..nr).map(|r| s.z[r] * self.scale[r]).collect();
        let ipm_slack: Vec<f64> = (0..nr).map(|r| s.s[r] / self.scale[r]).collect();
        let polish = if solved {
            self.polish(&rhs, &ipm_c, &ipm_y, &ipm_slack)
        } else {
            None
        };
        let polished = polish.is_some();
        let (c, multipliers) =
            polish.unwrap_or((ipm_c, ipm_y.iter().map(|v| v.max(0.0)).collect()));
        Ok(self.finish(dx0, &rhs, c, multipliers, status, s, polished))
    }

    #[allow(clippy::too_many_arguments)]
    fn finish(
        &self,
        dx0: &[f64],
        rhs: &[f64],
        c: Vec<f64>,
        multipliers: Vec<f64>,
        status: HostStatus,
        s: &clarabel::solver::DefaultSolution<f64>,
        polished: bool,
    ) -> HostSolution {
        let qp = &self.qp;
        let (nv, nr, nu) = (qp.nv(), qp.nr(), qp.nu);
        let ac: Vec<f64> = (0..nr)
            .map(|r| (0..nv).map(|j| self.a[(r, j)] * c[j]).sum())
            .collect();
        let tol = |r: usize| 1e-7 * (1.0 + rhs[r].abs());
        let active: Vec<usize> = (0..nr).filter(|&r| ac[r] >= rhs[r] - tol(r)).collect();
        let mut state_violation: f64 = 0.0;
        let mut penalty = 0.0;
        for r in 0..nr {
            if qp.kind(r) == super::predict::RowKind::State {
                let v = (ac[r] - rhs[r]).max(0.0);
                state_violation = state_violation.max(v);
                if qp.soft(r) {
                    penalty += qp.penalty * v;
                }
            }
        }
        let hc: f64 = (0..nv)
            .map(|i| c[i] * (0..nv).map(|j| qp.h[(i, j)] * c[j]).sum::<f64>())
            .sum();
        let du0 = (0..nu)
            .map(|a| c[a] - (0..qp.nx).map(|j| qp.k[(a, j)] * dx0[j]).sum::<f64>())
            .collect();
        HostSolution {
            du0,
            status,
            detail: format!("{:?}", s.status),
            iterations: s.iterations,
            polished,
            objective: 0.5 * hc + penalty,
            multipliers,
            active,
            state_violation,
            c,
        }
    }

    /// The active-set polish: rows with a multiplier above their slack are
    /// held at their bound (`W`), soft rows whose multiplier is at `mu` and
    /// that are violated are penalized at `mu` (`V`); solves
    /// `[H A_W'; A_W 0] [c; y] = [-mu A_V' 1; rhs_W]` and returns `(c, y)`
    /// if `0 <= y <= mu` (soft) / `y >= 0` (hard), every other hard row
    /// holds, and every row in `V` is still violated.
    fn polish(
        &self,
        rhs: &[f64],
        c: &[f64],
        y: &[f64],
        slack: &[f64],
    ) -> Option<(Vec<f64>, Vec<f64>)> {
        let qp = &self.qp;
        let (nv, nr) = (qp.nv(), qp.nr());
        let mu = qp.penalty;
        let ac: Vec<f64> = (0..nr)
            .map(|r| (0..nv).map(|j| self.a[(r, j)] * c[j]).sum())
            .collect();
        let scale = |r: usize| 1e-6 * (1.0 + rhs[r].abs());
        let violated: Vec<usize> = (0..nr)
            .filter(|&r| qp.soft(r) && ac[r] > rhs[r] + scale(r) && y[r] > 0.5 * mu)
            .collect();
        let held: Vec<usize> = (0..nr)
            .filter(|&r| !violated.contains(&r) && y[r] > slack[r])
            .collect();
        let m = nv + held.len();
        let kkt = Mat::from_fn(m, m, |r, col| match (r < nv, col < nv) {
            (true, true) => qp.h[(r, col)],
            (true, false) => self.a[(held[col - nv], r)],
            (false, true) => self.a[(held[r - nv], col)],
            (false, false) => 0.0,
        });
        let rhs_k = Mat::from_fn(m, 1, |r, _| {
            if r < nv {
                -mu * violated.iter().map(|&v| self.a[(v, r)]).sum::<f64>()
            } else {
                rhs[held[r - nv]]
            }
        });
        let sol = crate::linalg::dense::Lu::new(kkt.as_ref())
            .ok()?
            .solve(rhs_k.as_ref());
        let x: Vec<f64> = (0..nv).map(|i| sol[(i, 0)]).collect();
        let big = 1.0 + rhs.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let mut mult = vec![0.0; nr];
        for (i, &r) in held.iter().enumerate() {
            let v = sol[(nv + i, 0)];
            if v < -1e-9 * big.max(mu) || (qp.soft(r) && v > mu * (1.0 + 1e-9)) {
                return None;
            }
            mult[r] = v.max(0.0);
        }
        for &r in &violated {
            mult[r] = mu;
        }
        let ax: Vec<f64> = (0..nr)
            .map(|r| (0..nv).map(|j| self.a[(r, j)] * x[j]).sum())
            .collect();
        for r in 0..nr {
            let tol = 1e-9 * (1.0 + rhs[r].abs());
            if violated.contains(&r) {
                if ax[r] < rhs[r] - tol {
                    return None;
                }
            } else if ax[r] > rhs[r] + tol {
                return None;
            }
        }
        x.iter().all(|v| v.is_finite()).then_some((x, mult))
    }
}
