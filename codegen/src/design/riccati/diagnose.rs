//! The cause of a failed solve, from the Popov-Belevitch-Hautus tests.

use super::error::RiccatiError;
use super::problem::RiccatiProblem;
use super::reduce::Reduced;
use crate::design::certify;
use crate::design::TimeDomain;

/// Explains a failed solve: the PBH tests for an unstable or marginal mode
/// that no input moves, or a boundary mode that `Q` does not see. They cost
/// one eigendecomposition plus a singular-value decomposition per candidate
/// mode, so they run only when the solve has already failed: a verified
/// stabilizing solution is itself the certificate of stabilizability and
/// detectability.
pub(super) fn diagnose(pr: &RiccatiProblem<'_>, red: &Reduced<'_>) -> Option<RiccatiError> {
    let at = red.at(pr);
    let eig_a = certify::eigenvalues(at)?;
    if let Some(l) = certify::uncontrollable_unstable_mode(pr.domain, at, pr.b, &eig_a) {
        let boundary = match pr.domain {
            TimeDomain::Continuous => l.0.abs() <= 1e-8,
            TimeDomain::Discrete => (l.0.hypot(l.1) - 1.0).abs() <= 1e-8,
        };
        return Some(RiccatiError::NotStabilizable {
            re: l.0,
            im: l.1,
            where_: if boundary {
                "on the stability boundary"
            } else {
                "unstable"
            },
        });
    }
    certify::unobservable_boundary_mode(pr.domain, at, red.h, &eig_a)
        .map(|l| RiccatiError::NotDetectable { re: l.0, im: l.1 })
}
