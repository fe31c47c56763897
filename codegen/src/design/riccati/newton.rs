//! The Newton correction (Kleinman for CARE, Hewer for DARE) of a doubling
//! result, and the certificate of the final solution.

use super::assess::assess;
use super::error::{RiccatiError, MAX_RESIDUAL};
use super::lyapunov;
use super::problem::RiccatiProblem;
use super::solution::RiccatiSolution;
use crate::design::certify;
use crate::design::TimeDomain;
use crate::linalg::dense;
use faer::{Mat, MatRef};

/// Relative residual above which Newton steps polish the doubling result.
const REFINE_ABOVE: f64 = 1e-14;

/// How many Newton steps to take after the doubling.
#[derive(Clone, Copy, PartialEq)]
pub(super) enum Newton {
    /// A few steps, each kept only if it lowers the residual, and only when
    /// the residual is above [`REFINE_ABOVE`].
    Polish,
    /// Iterate from a stabilizing (not yet accurate) start until the update
    /// stalls.
    FromStabilizing,
}

/// Newton steps on the original equation, then the certificate.
pub(super) fn finish(
    pr: &RiccatiProblem<'_>,
    mut p: Mat<f64>,
    iterations: usize,
    mode: Newton,
) -> Result<RiccatiSolution, RiccatiError> {
    let (mut res, mut rel, mut k) = assess(pr, p.as_ref())?;
    let n = pr.a.nrows();
    let mut refinements = 0;
    let max_steps = match mode {
        Newton::Polish => 8,
        Newton::FromStabilizing => 60,
    };
    for _ in 0..max_steps {
        if mode == Newton::Polish && rel <= REFINE_ABOVE {
            break;
        }
        let acl_buf = dense::closed_loop(pr.a, pr.b, k.as_ref());
        let acl = MatRef::from_column_major_slice(&acl_buf, n, n);
        let res_m = MatRef::from_column_major_slice(&res, n, n);
        let delta = match pr.domain {
            TimeDomain::Continuous => lyapunov::lyapunov(acl, res_m),
            TimeDomain::Discrete => lyapunov::stein(acl, res_m),
        };
        dense::pool::give(acl_buf);
        let Some(delta) = delta else { break };
        let p_new = dense::symmetrize((&p + &delta).as_ref());
        let (res_new, rel_new, k_new) = assess(pr, p_new.as_ref())?;
        if !rel_new.is_finite() || (mode == Newton::Polish && rel_new >= 0.5 * rel) {
            if rel_new < rel {
                (p, rel, k) = (p_new, rel_new, k_new);
                refinements += 1;
            }
            break;
        }
        let step = dense::fro(delta.as_ref()) / dense::fro(p_new.as_ref()).max(f64::MIN_POSITIVE);
        (p, res, rel, k) = (p_new, res_new, rel_new, k_new);
        refinements += 1;
        if mode == Newton::FromStabilizing && (step <= 1e-15 || rel <= 1e-15) {
            break;
        }
    }
    dense::pool::give(res);
    let acl_buf = dense::closed_loop(pr.a, pr.b, k.as_ref());
    let acl = MatRef::from_column_major_slice(&acl_buf, n, n);
    let eig = certify::eigenvalues(acl);
    let acl_norm = dense::fro(acl);
    dense::pool::give(acl_buf);
    let eig = eig.ok_or(RiccatiError::Eigen {
        what: "the closed loop A - B K",
    })?;
    let margin = certify::stability_margin(pr.domain, &eig);
    // strictly inside, by more than rounding: an undamped mode computed at
    // -1e-17 is on the boundary, not stable
    let stable = match pr.domain {
        TimeDomain::Continuous => margin < -64.0 * f64::EPSILON * acl_norm,
        TimeDomain::Discrete => margin < 1.0 - 64.0 * f64::EPSILON,
    };
    if !stable || !rel.is_finite() {
        let (measure, bound) = match pr.domain {
            TimeDomain::Continuous => ("spectral abscissa", "< 0"),
            TimeDomain::Discrete => ("spectral radius", "< 1"),
        };
        return Err(RiccatiError::NotStabilizing {
            measure,
            margin,
            bound,
            residual: rel,
        });
    }
    if rel > MAX_RESIDUAL {
        return Err(RiccatiError::Inaccurate { residual: rel });
    }
    Ok(RiccatiSolution {
        p,
        k,
        residual: rel,
        closed_loop_eigenvalues: eig,
        stability_margin: margin,
        iterations,
        refinements,
    })
}
