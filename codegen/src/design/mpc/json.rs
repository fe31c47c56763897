//! The documents of `gainsched mpc`: one initial state solved three ways
//! ([`MpcDesign::compare`], [`Comparison::to_json`]) and sampled QP
//! instances with both solutions for other solvers
//! ([`MpcDesign::export_qp`], format [`QP_FORMAT`]).

use super::admm::AdmmRun;
use super::host::{HostSolution, HostSolver};
use super::predict::RowKind;
use super::tune;
use super::{MpcDesign, MpcError};
use crate::spec::Spec;
use serde_json::{json, Value};

/// The `format` of [`MpcDesign::export_qp`]'s document (read by
/// `tests/python/check_osqp.py`). Format 3 is format 2 plus the key
/// `plant`: the one-tick prediction model and weights the QP is condensed
/// from (for solvers that take a plant instead of a condensed QP, such as
/// TinyMPC in `tests/python/bench_tinympc.py`).
pub const QP_FORMAT: &str = "gainsched-mpc-qp/3";

/// Seed of the exported instances (differs from the tuning seed, so the
/// export tests states the tuning never saw).
const EXPORT_SEED: u64 = 0x6578_706f_7274_2d31;

/// Why a state could not be solved. `Display` is one line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SolveError {
    /// Clarabel failed on the QP.
    #[error("Clarabel: {0}")]
    Clarabel(#[source] MpcError),
    /// The runtime's ADMM cannot run these tables on the host.
    #[error(transparent)]
    Runner(MpcError),
}

/// One initial state solved by Clarabel, by the runtime's ADMM and by the
/// plain LQR.
#[derive(Debug, Clone)]
pub struct Comparison<'a> {
    /// The design solved.
    pub design: &'a MpcDesign,
    /// Initial state, model units.
    pub x0: Vec<f64>,
    /// Reference state (the trim).
    pub x_ref: Vec<f64>,
    /// Clarabel's solution.
    pub host: HostSolution,
    /// Clarabel's corrections, one row per block.
    pub clarabel: Vec<Vec<f64>>,
    /// The runtime's ADMM solve.
    pub admm: AdmmRun,
    /// The unconstrained LQR input `u_trim - K dx0`.
    pub lqr: Vec<f64>,
    /// Whether the LQR input satisfies the limits.
    pub lqr_within_limits: bool,
}

/// A matrix as an array of rows.
fn rows(m: &faer::Mat<f64>) -> Vec<Vec<f64>> {
    crate::linalg::dense::to_rows(m.as_ref())
}

impl MpcDesign {
    /// Whether the absolute input `u` satisfies the limits `G u <= h` (to
    /// `1e-9` relative).
    pub fn within_limits(&self, u: &[f64]) -> bool {
        (0..self.h.len()).all(|i| {
            let gu: f64 = (0..u.len()).map(|j| self.g[(i, j)] * u[j]).sum();
            gu <= self.h[i] + 1e-9 * (1.0 + self.h[i].abs())
        })
    }

    /// Clarabel's first input for `dx0`, absolute.
    pub fn first_input(&self, host: &HostSolution) -> Vec<f64> {
        (0..self.qp.nu)
            .map(|j| self.u_trim[j] + host.du0[j])
            .collect()
    }

    /// Solves the MPC from the initial state `x0` (model units; reference:
    /// the trim) with Clarabel and with the runtime's ADMM, and computes
    /// the LQR's input.
    pub fn compare(&self, x0: &[f64]) -> Result<Comparison<'_>, SolveError> {
        let x_ref = self.x_trim.clone();
        let dx0: Vec<f64> = x0.iter().zip(&x_ref).map(|(a, b)| a - b).collect();
        let host = self.host_solve(&dx0).map_err(SolveError::Clarabel)?;
        let clarabel = host.c.chunks(self.qp.nu).map(<[f64]>::to_vec).collect();
        let run = self.runner().map_err(SolveError::Runner)?;
        let mut mem = run.memory();
        let admm = run.run(x0, &x_ref, &mut mem, None);
        let lqr = self.lqr_input(&dx0);
        Ok(Comparison {
            design: self,
            x0: x0.to_vec(),
            x_ref,
            host,
            clarabel,
            admm,
            lqr_within_limits: self.within_limits(&lqr),
            lqr,
        })
    }

    /// `samples` QP instances for other solvers, as one JSON document of
    /// format [`QP_FORMAT`]: the QP `minimize 1/2 c'Hc + penalty sum_(r in
    /// soft) max(0, A_r c - b_r)` subject to `A_r c <= b_r` on the other
    /// rows, with `b = bounds - E dx0` per instance; the first input is
    /// `u_trim + c_0 - K dx0`. With the design's trim, limits, LQR gain and
    /// ADMM settings, and per instance the initial state, `b`, and
    /// Clarabel's and the ADMM's answers. The states are the tuning's kind
    /// (hard and easy ones, [`tune::samples`]) with a seed of their own.
    ///
    /// `plant` holds what the QP is condensed from, in the model's units
    /// (SI) and in deviations from the trim (`x_ref`, `u_trim`): the control
    /// tick's `A_d` (`nx x nx`) and `B_d` (`nx x nu`) of `x+ = A_d x + B_d
    /// du`, the stage weights `Q` (`nx x nx`) and `R` (`nu x nu`), and the
    /// DARE solution `P` (`nx x nx`) of `(A_d, B_d, Q, R)`, the terminal
    /// weight; the DARE's gain is the top-level `K`. With one-tick blocks
    /// the QP's cost `x0'P x0 + sum_t c_t'(R + B_d'P B_d) c_t` is then the
    /// standard `sum_(t<N) (x_t'Q x_t + du_t'R du_t) + x_N'P x_N` with `du_t
    /// = c_t - K x_t` (see [`super::predict`]).
    pub fn export_qp(&self, spec: &Spec, samples: usize) -> Result<Value, SolveError> {
        let inp = tune::TuneInput {
            qp: &self.qp,
            p: &self.lqr.p,
            x_trim: &self.x_trim,
            u_trim: &self.u_trim,
            limits: self.limits(),
            precision: self.precision,
            scale: None,
        };
        let (refs, _) = tune::samples(&inp, samples, self.tuning.tolerance, EXPORT_SEED)
            .map_err(SolveError::Clarabel)?;
        let run = self.runner().map_err(SolveError::Runner)?;
        let host = HostSolver::new(&self.qp);
        let (a, e) = self.qp.rows();
        let mut instances = Vec::with_capacity(refs.len());
        for r in &refs {
            let dx0 = &r.dx;
            let x0: Vec<f64> = self.x_trim.iter().zip(dx0).map(|(a, b)| a + b).collect();
            let sol = host
                .solve(dx0, &self.x_trim)
                .map_err(SolveError::Clarabel)?;
            let mut mem = run.memory();
            let admm = run.run(&x0, &self.x_trim, &mut mem, None);
            let state_active = sol
                .active
                .iter()
                .any(|&row| self.qp.kind(row) == RowKind::State);
            instances.push(json!({
                "x0": x0,
                "dx0": dx0,
                "b": host.rhs(dx0, &self.x_trim),
                "state_active": state_active,
                "clarabel": {
                    "status": sol.detail,
                    "c": sol.c,
                    "u0": self.first_input(&sol),
                    "objective": sol.objective,
                    "state_violation": sol.state_violation,
                },
                "admm": {
                    "u0": admm.u0,
                    "plan": admm.plan,
                    "iterations": admm.solve.iterations,
                    "status": format!("{:?}", admm.solve.status),
                },
            }));
        }
        let soft: Vec<usize> = (0..self.qp.nr()).filter(|&r| self.qp.soft(r)).collect();
        let state_rows: Vec<usize> = (0..self.qp.nr())
            .filter(|&r| self.qp.kind(r) == RowKind::State)
            .collect();
        let t = &self.tuning;
        Ok(json!({
            "format": QP_FORMAT,
            "spec": spec.file.display().to_string(),
            "point": self.label,
            "blocks": self.qp.blocks,
            "every": self.every,
            "nx": self.qp.nx,
            "nu": self.qp.nu,
            "states": spec.states,
            "inputs": spec.inputs,
            "H": rows(&self.qp.h),
            "A": rows(&a),
            "E": rows(&e),
            "K": rows(&self.lqr.k),
            "soft": soft,
            "state_rows": state_rows,
            "penalty": self.qp.penalty,
            "x_ref": self.x_trim,
            "u_trim": self.u_trim,
            "plant": {
                "A_d": rows(&self.a_d),
                "B_d": rows(&self.b_d),
                "Q": rows(&self.q),
                "R": rows(&self.r),
                "P": rows(&self.lqr.p),
            },
            "input_constraints": { "G": rows(&self.g), "h": self.h },
            "admm": {
                "rho": t.rho,
                "sigma": self.admm.sigma,
                "alpha": self.admm.alpha,
                "iterations": t.iterations,
                "tolerance": t.tolerance,
                "state_tolerance": t.state_tolerance,
                "worst_error": t.worst_error,
                "median_error": t.median_error,
                "worst_state_excess": t.worst_state_excess,
                "hard_share": t.hard as f64 / t.samples.max(1) as f64,
                "precision": format!("{:?}", self.precision).to_lowercase(),
            },
            "instances": instances,
        }))
    }
}

impl Comparison<'_> {
    /// The comparison as one JSON object (`gainsched mpc --json`): `spec`
    /// (its file, as given), `point`, `blocks`, `inputs`, `x0`, `x_ref`,
    /// and per solver (`clarabel`, `admm`, `lqr`) the first input `u0`,
    /// with the solvers' plans `C` (corrections, one row per block), status
    /// and iterations, the ADMM's `rho` and `tolerance`, and whether the
    /// LQR's input is `within_limits`.
    pub fn to_json(&self, spec: &Spec) -> Value {
        let d = self.design;
        let t = &d.tuning;
        json!({
            "spec": spec.file.display().to_string(),
            "point": d.label,
            "blocks": d.qp.blocks,
            "inputs": spec.inputs,
            "x0": self.x0,
            "x_ref": self.x_ref,
            "clarabel": {
                "u0": d.first_input(&self.host),
                "C": self.clarabel,
                "status": self.host.status.name(),
                "iterations": self.host.iterations,
                "objective": self.host.objective,
                "state_violation": self.host.state_violation,
            },
            "admm": {
                "u0": self.admm.u0,
                "C": self.admm.plan,
                "iterations": self.admm.solve.iterations,
                "status": format!("{:?}", self.admm.solve.status),
                "rho": t.rho,
                "tolerance": t.tolerance,
            },
            "lqr": {
                "u0": self.lqr,
                "within_limits": self.lqr_within_limits,
            },
        })
    }
}
