//! Operating points: solve `f_targets(x, u) = 0` for designated free variables.
//!
//! The scheduling variables (e.g. forward speed `u` and pitch `theta`) and
//! every other non-free variable are held at given values; the free variables
//! (states and/or inputs) are found by Levenberg-Marquardt on the designated
//! derivative components, with exact Jacobians from the model's dual-number
//! evaluation. With as many free variables as targets and a non-singular
//! Jacobian this is damped Newton (quadratic convergence); with more free
//! variables than targets it returns the solution closest to the start in the
//! Marquardt-scaled norm. Derivatives that are not targets are reported, not
//! hidden: a tilt held without drag leaves a steady acceleration `u' = g sin
//! theta` that no input can cancel, and the caller should see it.

use crate::linalg::dense::{self, Lu};
use crate::model::{
    extended_derivative, extended_derivative_into, extended_jacobian_columns_into, Dynamics,
};

pub use crate::model::TrimSpec;

/// A converged operating point.
#[derive(Debug, Clone, PartialEq)]
pub struct TrimPoint {
    /// Trim state.
    pub x: Vec<f64>,
    /// Trim input.
    pub u: Vec<f64>,
    /// `f(x, u)` at the trim.
    pub xdot: Vec<f64>,
    /// Values of the free variables, in [`TrimSpec::free`] order (warm start
    /// for a neighbouring point).
    pub free_values: Vec<f64>,
    /// `max |f_target|` at the solution.
    pub target_residual: f64,
    /// Non-target derivative components that do not vanish (`|value| >
    /// tolerance`), by state name: steady accelerations or drifts.
    pub remaining: Vec<(String, f64)>,
    /// Levenberg-Marquardt iterations used.
    pub iterations: usize,
}

/// Why a trim failed. Each variant names the operating point.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrimError {
    /// A name in the spec is not a state or input of the model.
    #[error("trim at {point}: unknown {role} '{name}' (model variables: {known})")]
    UnknownName {
        /// Operating point label.
        point: String,
        /// `variable` or `target state`.
        role: &'static str,
        /// The name.
        name: String,
        /// Valid names.
        known: String,
    },
    /// Nothing to solve or a variable listed twice.
    #[error("trim at {point}: {reason}")]
    BadSpec {
        /// Operating point label.
        point: String,
        /// What is wrong.
        reason: String,
    },
    /// A fixed value or a model evaluation is NaN or infinite.
    #[error("trim at {point}: the model is not finite at the start (derivative of '{state}')")]
    NonFinite {
        /// Operating point label.
        point: String,
        /// The first non-finite derivative component.
        state: String,
    },
    /// Levenberg-Marquardt did not reach the tolerance.
    #[error("trim at {point}: no convergence after {iterations} iterations solving for [{free}]; final residual max|f| = {residual:.3e} over [{targets}] (tolerance {tolerance:.1e})")]
    NoConvergence {
        /// Operating point label.
        point: String,
        /// Free variables.
        free: String,
        /// Target derivatives.
        targets: String,
        /// Final `max |f_target|`.
        residual: f64,
        /// Tolerance asked for.
        tolerance: f64,
        /// Iterations used.
        iterations: usize,
    },
}

#[derive(Clone, Copy)]
enum Var {
    State(usize),
    Input(usize),
}

fn index_of(names: &[String], name: &str) -> Option<usize> {
    names.iter().position(|n| n == name)
}

/// Solves the trim problem. `point` labels the operating point in errors
/// (e.g. `u=0.25, theta=0.1`). `warm` overrides the initial guesses of the
/// free variables (same order as `spec.free`).
pub fn trim<M: Dynamics + ?Sized>(
    model: &M,
    spec: &TrimSpec,
    point: &str,
    warm: Option<&[f64]>,
) -> Result<TrimPoint, TrimError> {
    let (n, m) = (model.nx(), model.nu());
    let states = model.state_names();
    let inputs = model.input_names();
    let known = || {
        states
            .iter()
            .chain(inputs.iter())
            .cloned()
            .collect::<Vec<_>>()
            .join(", ")
    };
    let lookup = |name: &str, role: &'static str| -> Result<Var, TrimError> {
        if let Some(i) = index_of(states, name) {
            Ok(Var::State(i))
        } else if let Some(i) = index_of(inputs, name) {
            Ok(Var::Input(i))
        } else {
            Err(TrimError::UnknownName {
                point: point.to_string(),
                role,
                name: name.to_string(),
                known: known(),
            })
        }
    };

    let mut x = vec![0.0; n];
    let mut u = vec![0.0; m];
    for (name, &v) in &spec.values {
        match lookup(name, "variable")? {
            Var::State(i) => x[i] = v,
            Var::Input(i) => u[i] = v,
        }
    }
    let free: Vec<Var> = spec
        .free
        .iter()
        .map(|s| lookup(s, "variable"))
        .collect::<Result<_, _>>()?;
    let outputs = model.output_names();
    let targets: Vec<usize> = spec
        .targets
        .iter()
        .map(|s| {
            index_of(states, s)
                .or_else(|| index_of(outputs, s).map(|k| n + k))
                .ok_or_else(|| TrimError::UnknownName {
                    point: point.to_string(),
                    role: "target state",
                    name: s.clone(),
                    known: states
                        .iter()
                        .chain(outputs)
                        .cloned()
                        .collect::<Vec<_>>()
                        .join(", "),
                })
        })
        .collect::<Result<_, _>>()?;
    let mut seen = std::collections::BTreeSet::new();
    for s in spec.free.iter() {
        if !seen.insert(s) {
            return Err(TrimError::BadSpec {
                point: point.to_string(),
                reason: format!("free variable '{s}' is listed twice"),
            });
        }
    }
    if free.is_empty() != targets.is_empty() {
        return Err(TrimError::BadSpec {
            point: point.to_string(),
            reason: "free variables and target derivatives must both be given or both be empty"
                .to_string(),
        });
    }
    if let Some(w) = warm {
        for (var, &v) in free.iter().zip(w) {
            match *var {
                Var::State(i) => x[i] = v,
                Var::Input(i) => u[i] = v,
            }
        }
    }

    let residual = |x: &[f64], u: &[f64]| -> (Vec<f64>, Vec<f64>) {
        let f = extended_derivative(model, x, u);
        (targets.iter().map(|&i| f[i]).collect(), f)
    };
    // the same into reused buffers, for the damped trials
    let residual_into = |x: &[f64], u: &[f64], r: &mut Vec<f64>, f: &mut Vec<f64>| {
        extended_derivative_into(model, x, u, f);
        r.clear();
        r.extend(targets.iter().map(|&i| f[i]));
    };
    let sq = |r: &[f64]| r.iter().map(|v| v * v).sum::<f64>();
    let inf = |r: &[f64]| r.iter().fold(0.0f64, |a, v| a.max(v.abs()));

    let (mut r, mut f) = residual(&x, &u);
    if let Some(i) = f.iter().position(|v| !v.is_finite()) {
        return Err(TrimError::NonFinite {
            point: point.to_string(),
            state: states
                .iter()
                .chain(outputs)
                .nth(i)
                .cloned()
                .unwrap_or_default(),
        });
    }
    let mut lambda = 1e-6;
    let mut iterations = 0;
    let nf = free.len();
    let free_cols: Vec<usize> = free
        .iter()
        .map(|v| match *v {
            Var::State(i) => i,
            Var::Input(i) => n + i,
        })
        .collect();
    // Once within tolerance, one more step polishes the point to rounding
    // level (from there a Newton step converges at once, and the trim feeds
    // every later stage).
    let mut polish = 0;
    // one factorization's buffers for every damped trial
    let mut lu = Lu::identity(nf);
    // a trial point and its residuals; swapped with the current ones when
    // the trial is taken
    let (mut xt, mut ut, mut rt, mut ft) = (x.clone(), u.clone(), r.clone(), f.clone());
    loop {
        if inf(&r) <= spec.tolerance {
            if polish == 1 || inf(&r) == 0.0 {
                break;
            }
            polish += 1;
        }
        if iterations >= spec.max_iterations {
            break;
        }
        iterations += 1;
        let rows = n + outputs.len();
        let mut cols = dense::pool::take(rows * nf);
        extended_jacobian_columns_into(model, &x, &u, &free_cols, &mut cols);
        // the normal equations J'J s = J'r on plain column-major buffers
        // (a handful of unknowns: faer's matrices would cost more than the
        // arithmetic); each sum is taken over the targets in order, as
        // `dense::mul_tn` does
        let nt = targets.len();
        // one pooled buffer for the iteration's work arrays
        let mut work = dense::pool::take(nt * nf + 2 * nf * nf + 4 * nf);
        let [jm, jtj, jtr, diag, lhs, scratch, step] =
            dense::raw::carve(&mut work, [nt * nf, nf * nf, nf, nf, nf * nf, nf, nf]);
        for (cj, col) in jm.chunks_exact_mut(nt.max(1)).enumerate() {
            for (v, &t) in col.iter_mut().zip(&targets) {
                *v = cols[cj * rows + t];
            }
        }
        dense::pool::give(cols);
        let jm = &*jm;
        let col = |c: usize| &jm[c * nt..(c + 1) * nt];
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).fold(0.0, |s, (x, y)| s + x * y);
        for (e, v) in jtj.iter_mut().enumerate() {
            *v = dot(col(e % nf), col(e / nf));
        }
        for (i, v) in jtr.iter_mut().enumerate() {
            *v = dot(col(i), &r);
        }
        for (i, v) in diag.iter_mut().enumerate() {
            *v = jtj[i * nf + i].max(1e-300);
        }
        let mut improved = false;
        // a polishing step at rounding level either helps at once or not at
        // all: do not spend damping trials on noise
        let trials = if polish > 0 { 1 } else { 30 };
        for _ in 0..trials {
            // J'J + lambda diag(J'J): `+ 0.0` off the diagonal as well (it
            // turns a -0 into +0), without a branch per entry
            for (v, j) in lhs.iter_mut().zip(jtj.iter()) {
                *v = j + 0.0;
            }
            for (i, d) in diag.iter().enumerate() {
                lhs[i * nf + i] = jtj[i * nf + i] + lambda * d;
            }
            if lu.refactor_raw(lhs).is_err() {
                lambda *= 10.0;
                continue;
            }
            step.copy_from_slice(jtr);
            lu.solve_raw(nf, step, scratch);
            xt.copy_from_slice(&x);
            ut.copy_from_slice(&u);
            for (k, var) in free.iter().enumerate() {
                match *var {
                    Var::State(i) => xt[i] -= step[k],
                    Var::Input(i) => ut[i] -= step[k],
                }
            }
            residual_into(&xt, &ut, &mut rt, &mut ft);
            if ft.iter().all(|v| v.is_finite()) && sq(&rt) < sq(&r) {
                std::mem::swap(&mut x, &mut xt);
                std::mem::swap(&mut u, &mut ut);
                std::mem::swap(&mut r, &mut rt);
                std::mem::swap(&mut f, &mut ft);
                lambda = (lambda / 3.0).max(1e-12);
                improved = true;
                break;
            }
            lambda *= 4.0;
        }
        dense::pool::give(work);
        if !improved {
            break;
        }
    }
    let target_residual = inf(&r);
    if target_residual.is_nan() || target_residual > spec.tolerance {
        return Err(TrimError::NoConvergence {
            point: point.to_string(),
            free: spec.free.join(", "),
            targets: spec.targets.join(", "),
            residual: target_residual,
            tolerance: spec.tolerance,
            iterations,
        });
    }
    let remaining = (0..n)
        .filter(|i| !targets.contains(i) && f[*i].abs() > spec.tolerance)
        .map(|i| (states[i].clone(), f[i]))
        .collect();
    let free_values = free
        .iter()
        .map(|v| match *v {
            Var::State(i) => x[i],
            Var::Input(i) => u[i],
        })
        .collect();
    f.truncate(n);
    Ok(TrimPoint {
        x,
        u,
        xdot: f,
        free_values,
        target_residual,
        remaining,
        iterations,
    })
}
