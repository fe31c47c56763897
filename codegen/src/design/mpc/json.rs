//! The documents of `gainsched mpc`: one initial state solved three ways
//! ([`MpcDesign::compare`], [`Comparison::to_json`]) and sampled QP
//! instances with both solutions for other solvers
//! ([`MpcDesign::export_qp`], format [`QP_FORMAT`]).

use super::admm::AdmmRun;
use super::host::HostSolution;
use super::tune;
use super::{MpcDesign, MpcError};
use crate::spec::Spec;
use serde_json::{json, Value};

/// The `format` of [`MpcDesign::export_qp`]'s document (read by
/// `tests/python/check_osqp.py`).
pub const QP_FORMAT: &str = "gainsched-mpc-qp/1";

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
    /// Clarabel's input sequence, absolute, one row per stage.
    pub clarabel: Vec<Vec<f64>>,
    /// The runtime's ADMM solve.
    pub admm: AdmmRun,
    /// The unconstrained LQR input `u_trim - K dx0`.
    pub lqr: Vec<f64>,
    /// Whether the LQR input satisfies the limits.
    pub lqr_within_limits: bool,
}

/// Deviations `flat` (`N nu`) as absolute stages of `nu` inputs.
fn stages(flat: &[f64], u_trim: &[f64]) -> Vec<Vec<f64>> {
    flat.chunks(u_trim.len())
        .map(|c| c.iter().zip(u_trim).map(|(d, t)| d + t).collect())
        .collect()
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

    /// Solves the MPC from the initial state `x0` (model units; reference:
    /// the trim) with Clarabel and with the runtime's ADMM, and computes
    /// the LQR's input.
    pub fn compare(&self, x0: &[f64]) -> Result<Comparison<'_>, SolveError> {
        let x_ref = self.x_trim.clone();
        let dx0: Vec<f64> = x0.iter().zip(&x_ref).map(|(a, b)| a - b).collect();
        let host = self.host_solve(&dx0).map_err(SolveError::Clarabel)?;
        let clarabel = stages(&host.du, &self.u_trim);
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
    /// format [`QP_FORMAT`]: the QP `1/2 U'HU + q'U`, `l <= CU <= u`
    /// (every `l` is null: `-inf`), the design's trim, limits and ADMM
    /// settings, and per instance the initial state, its linear term `q`,
    /// and Clarabel's and the ADMM's solutions. The states are sampled
    /// deterministically ([`tune::sample_states`]) with a seed of their own.
    pub fn export_qp(&self, spec: &Spec, samples: usize) -> Result<Value, SolveError> {
        let states = tune::sample_states(&self.qp, &self.lqr.k, &self.lqr.p, samples, EXPORT_SEED);
        let run = self.runner().map_err(SolveError::Runner)?;
        let mut instances = Vec::with_capacity(states.len());
        for dx0 in &states {
            let x0: Vec<f64> = self.x_trim.iter().zip(dx0).map(|(a, b)| a + b).collect();
            let q = self.qp.linear_term(dx0);
            let host = self.host_solve(dx0).map_err(SolveError::Clarabel)?;
            let mut mem = run.memory();
            let admm = run.run(&x0, &self.x_trim, &mut mem, None);
            let admm_du: Vec<f64> = admm
                .sequence
                .iter()
                .flat_map(|s| s.iter().zip(&self.u_trim).map(|(u, t)| u - t))
                .collect();
            instances.push(json!({
                "x0": x0,
                "dx0": dx0,
                "q": q,
                "clarabel": {
                    "status": host.detail,
                    "dU": host.du,
                    "u0": (0..self.qp.nu).map(|j| self.u_trim[j] + host.du[j]).collect::<Vec<_>>(),
                },
                "admm": {
                    "dU": admm_du,
                    "u0": admm.u0,
                    "iterations": admm.solve.iterations,
                    "status": format!("{:?}", admm.solve.status),
                },
            }));
        }
        let t = &self.tuning;
        Ok(json!({
            "format": QP_FORMAT,
            "spec": spec.file.display().to_string(),
            "point": self.label,
            "horizon": self.qp.horizon,
            "nx": self.qp.nx,
            "nu": self.qp.nu,
            "nc": self.qp.nc,
            "states": spec.states,
            "inputs": spec.inputs,
            "H": rows(&self.qp.h),
            "C": rows(&self.qp.c),
            "l": vec![Value::Null; self.qp.nz()],
            "u": self.qp.upper,
            "x_ref": self.x_trim,
            "u_trim": self.u_trim,
            "input_constraints": { "G": rows(&self.g), "h": self.h },
            "admm": {
                "rho": t.rho,
                "momentum": self.admm.momentum,
                "start": self.admm.start,
                "alpha": self.admm.alpha,
                "iterations": t.iterations,
                "tolerance": t.tolerance,
                "worst_error": t.worst_error,
                "median_error": t.median_error,
                "precision": format!("{:?}", self.precision).to_lowercase(),
            },
            "instances": instances,
        }))
    }
}

impl Comparison<'_> {
    /// The comparison as one JSON object (`gainsched mpc --json`): `spec`
    /// (its file, as given), `point`, `horizon`, `inputs`, `x0`, `x_ref`,
    /// and per solver (`clarabel`, `admm`, `lqr`) the first input `u0`,
    /// with the solvers' sequences `U` (one row per stage), status and
    /// iterations, the ADMM's `rho` and `tolerance`, and whether the LQR's
    /// input is `within_limits`.
    pub fn to_json(&self, spec: &Spec) -> Value {
        let d = self.design;
        let t = &d.tuning;
        json!({
            "spec": spec.file.display().to_string(),
            "point": d.label,
            "horizon": d.qp.horizon,
            "inputs": spec.inputs,
            "x0": self.x0,
            "x_ref": self.x_ref,
            "clarabel": {
                "u0": self.clarabel.first(),
                "U": self.clarabel,
                "status": self.host.status.name(),
                "iterations": self.host.iterations,
            },
            "admm": {
                "u0": self.admm.u0,
                "U": self.admm.sequence,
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
