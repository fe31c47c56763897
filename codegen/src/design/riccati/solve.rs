//! The entry points of the Riccati solver: doubling, then Newton, then the
//! certificate, with a regularized retry when the direct attempt fails.

use super::cayley::cayley;
use super::checks::check_problem;
use super::diagnose::diagnose;
use super::doubling::doubling;
use super::error::RiccatiError;
use super::newton::{finish, Newton};
use super::problem::RiccatiProblem;
use super::reduce::{reduce, Reduced};
use super::solution::RiccatiSolution;
use super::weights::{Checked, Weights};
use crate::design::TimeDomain;
use crate::linalg::dense;
use faer::{Mat, MatRef};

/// Solves the CARE.
pub fn care(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    q: MatRef<'_, f64>,
    r: MatRef<'_, f64>,
) -> Result<RiccatiSolution, RiccatiError> {
    solve(&RiccatiProblem {
        domain: TimeDomain::Continuous,
        a,
        b,
        q,
        r,
        s: None,
    })
}

/// Solves the DARE.
pub fn dare(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    q: MatRef<'_, f64>,
    r: MatRef<'_, f64>,
) -> Result<RiccatiSolution, RiccatiError> {
    solve(&RiccatiProblem {
        domain: TimeDomain::Discrete,
        a,
        b,
        q,
        r,
        s: None,
    })
}

/// Solver limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveOptions {
    /// Doubling steps before [`RiccatiError::NoConvergence`]. Each step squares
    /// the contraction factor, so 80 covers closed-loop contraction factors
    /// within `1e-20` of 1 in exact arithmetic; the default needs no tuning.
    pub max_doubling_steps: usize,
}

impl Default for SolveOptions {
    fn default() -> Self {
        Self {
            max_doubling_steps: 80,
        }
    }
}

/// Solves a CARE or DARE, certifies the result, and returns `P`, `K` and the
/// closed-loop spectrum.
pub fn solve(pr: &RiccatiProblem<'_>) -> Result<RiccatiSolution, RiccatiError> {
    solve_with(pr, &SolveOptions::default())
}

/// [`solve`] with explicit limits.
pub fn solve_with(
    pr: &RiccatiProblem<'_>,
    options: &SolveOptions,
) -> Result<RiccatiSolution, RiccatiError> {
    check_problem(pr)?;
    let w = Checked::new(pr.q, pr.r, pr.s)?;
    let red = reduce(pr, &w);
    attempt(pr, &red, options)
}

/// [`solve`] for the state and input matrices `a`, `b` with weights checked
/// once: the same checks of `a` and `b`, the same result.
pub fn solve_weighted(
    domain: TimeDomain,
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    w: &Weights,
) -> Result<RiccatiSolution, RiccatiError> {
    let pr = RiccatiProblem {
        domain,
        a,
        b,
        q: w.q.as_ref(),
        r: w.r.as_ref(),
        s: w.s.as_ref().map(|s| s.as_ref()),
    };
    check_problem(&pr)?;
    attempt(&pr, &reduce(&pr, &w.checked), &SolveOptions::default())
}

fn attempt(
    pr: &RiccatiProblem<'_>,
    red: &Reduced<'_>,
    options: &SolveOptions,
) -> Result<RiccatiSolution, RiccatiError> {
    let direct =
        doubled(pr, red, red.h, options).and_then(|(p, it)| finish(pr, p, it, Newton::Polish));
    match direct {
        Ok(sol) => Ok(sol),
        Err(first) => {
            // Name the cause when the PBH tests find one: then no
            // stabilizing solution exists and nothing more is tried.
            if let Some(cause) = diagnose(pr, red) {
                return Err(cause);
            }
            // The doubling iterates keep every mode that `Q` does not see at
            // zero cost (`H_k x = 0` whenever `Q x = 0` and `A x = l x`), so
            // with an unstable mode invisible to `Q` they converge to the
            // minimal, not the stabilizing, solution; badly scaled data can
            // also break the doubling down. Then solve the regularized
            // problem `Q + delta I` (detectable) for a stabilizing start and
            // run Newton (Kleinman / Hewer) on the original problem: from any
            // stabilizing start it converges to the stabilizing solution.
            let n = red.h.nrows() as f64;
            let delta = (1e-3 * dense::fro(red.h) / n.sqrt()).max(1e-6);
            let h_reg = dense::add_diag(red.h, delta);
            let Ok((p0, it)) = doubled(pr, red, h_reg.as_ref(), options) else {
                return Err(first);
            };
            finish(pr, p0, it, Newton::FromStabilizing).map_err(|_| first)
        }
    }
}

/// The doubling solution for state weight `h` (the reduced `H`, or a
/// regularized copy).
fn doubled(
    pr: &RiccatiProblem<'_>,
    red: &Reduced<'_>,
    h: MatRef<'_, f64>,
    options: &SolveOptions,
) -> Result<(Mat<f64>, usize), RiccatiError> {
    match pr.domain {
        TimeDomain::Discrete => doubling(red.at(pr), red.g(), h, options.max_doubling_steps),
        TimeDomain::Continuous => {
            let (e0, g0, h0) = cayley(red.at(pr), red.g(), h)?;
            doubling(
                e0.as_ref(),
                g0.as_ref(),
                h0.as_ref(),
                options.max_doubling_steps,
            )
        }
    }
}
