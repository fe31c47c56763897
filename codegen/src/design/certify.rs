//! Checks that certify a design problem or its solution: definiteness,
//! stabilizability and detectability (Popov-Belevitch-Hautus tests) and
//! closed-loop spectra.
//!
//! The spectra come from [`crate::linalg::eig`] (a small deterministic Hessenberg QR),
//! the singular values and symmetric eigenvalues from faer. They decide
//! pass/fail and give the reported spectra; they never produce a number that
//! is emitted into a table (see [`crate::linalg::dense`] for why).

use crate::design::TimeDomain;
use faer::{c64, Mat, MatRef};

/// Eigenvalues of a square real matrix as `(re, im)`, sorted by real part then
/// imaginary part for a stable report order. `None` if the QR algorithm fails.
///
/// A matrix whose nonzero pattern splits into decoupled blocks (see
/// [`crate::linalg::blocks`]) is permutation-similar to a block-diagonal matrix, so
/// its spectrum is the union of the blocks' spectra: each block is solved on
/// its own (RoboFly's closed loop at zero roll is a 6 x 6 and a 4 x 4 block,
/// a third of the work of the 10 x 10 QR). The grouping comes from exact
/// zeros only, so nothing is approximated.
pub fn eigenvalues(a: MatRef<'_, f64>) -> Option<Vec<(f64, f64)>> {
    if a.nrows() == 0 {
        return Some(Vec::new());
    }
    let blocks = crate::linalg::blocks::of_matrix(a);
    let mut v: Vec<(f64, f64)> = Vec::with_capacity(a.nrows());
    if blocks.len() == 1 {
        v.extend(crate::linalg::eig::eigenvalues(a)?);
    } else {
        for b in &blocks {
            if let [i] = b[..] {
                if !a[(i, i)].is_finite() {
                    return None;
                }
                v.push((a[(i, i)], 0.0));
                continue;
            }
            let k = b.len();
            let mut block = crate::linalg::dense::pool::take(k * k);
            for (jj, &j) in b.iter().enumerate() {
                for (ii, &i) in b.iter().enumerate() {
                    block[jj * k + ii] = a[(i, j)];
                }
            }
            let eig =
                crate::linalg::eig::eigenvalues(MatRef::from_column_major_slice(&block, k, k));
            crate::linalg::dense::pool::give(block);
            v.extend(eig?);
        }
    }
    v.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.total_cmp(&y.1)));
    Some(v)
}

/// Smallest and largest eigenvalue of a symmetric matrix (block by block
/// when its pattern decouples, as for a diagonal weight).
pub fn symmetric_extremes(a: MatRef<'_, f64>) -> Option<(f64, f64)> {
    if a.nrows() == 0 {
        return Some((0.0, 0.0));
    }
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for b in crate::linalg::blocks::of_matrix(a) {
        if let [i] = b[..] {
            if !a[(i, i)].is_finite() {
                return None;
            }
            lo = lo.min(a[(i, i)]);
            hi = hi.max(a[(i, i)]);
            continue;
        }
        let ev = crate::linalg::blocks::sub(a, &b)
            .self_adjoint_eigenvalues(faer::Side::Lower)
            .ok()?;
        lo = ev.iter().copied().fold(lo, f64::min);
        hi = ev.iter().copied().fold(hi, f64::max);
    }
    Some((lo, hi))
}

/// Spectral abscissa (continuous) or spectral radius (discrete).
pub fn stability_margin(domain: TimeDomain, eig: &[(f64, f64)]) -> f64 {
    match domain {
        TimeDomain::Continuous => eig.iter().map(|e| e.0).fold(f64::NEG_INFINITY, f64::max),
        TimeDomain::Discrete => eig
            .iter()
            .map(|e| e.0.hypot(e.1))
            .fold(f64::NEG_INFINITY, f64::max),
    }
}

/// Smallest singular value of `[A - lambda I, B]` (`stack = false`) or of
/// `[A - lambda I; C]` (`stack = true`): zero exactly when the mode at
/// `lambda` is uncontrollable from `B` / unobservable through `C`.
fn pbh_sigma_min(
    a: MatRef<'_, f64>,
    other: MatRef<'_, f64>,
    lambda: (f64, f64),
    stack: bool,
) -> f64 {
    let n = a.nrows();
    let shifted = |i: usize, j: usize| -> c64 {
        let mut z = c64::new(a[(i, j)], 0.0);
        if i == j {
            z -= c64::new(lambda.0, lambda.1);
        }
        z
    };
    let m: Mat<c64> = if stack {
        Mat::from_fn(n + other.nrows(), n, |i, j| {
            if i < n {
                shifted(i, j)
            } else {
                c64::new(other[(i - n, j)], 0.0)
            }
        })
    } else {
        Mat::from_fn(n, n + other.ncols(), |i, j| {
            if j < n {
                shifted(i, j)
            } else {
                c64::new(other[(i, j - n)], 0.0)
            }
        })
    };
    match m.singular_values() {
        // singular values come sorted in non-increasing order; the test needs
        // the n-th one (rank n)
        Ok(s) => s.get(n - 1).copied().unwrap_or(0.0),
        Err(_) => 0.0,
    }
}

/// Relative tolerance of the rank decisions and of "on the boundary".
pub const RANK_TOL: f64 = 1e-9;

/// Is the mode `lambda` in the closed unstable region (within tolerance)?
fn is_unstable(domain: TimeDomain, l: (f64, f64), tol: f64) -> bool {
    match domain {
        TimeDomain::Continuous => l.0 >= -tol,
        TimeDomain::Discrete => l.0.hypot(l.1) >= 1.0 - tol,
    }
}

/// Is the mode `lambda` on the stability boundary (within tolerance)?
fn is_on_boundary(domain: TimeDomain, l: (f64, f64), tol: f64) -> bool {
    match domain {
        TimeDomain::Continuous => l.0.abs() <= tol,
        TimeDomain::Discrete => (l.0.hypot(l.1) - 1.0).abs() <= tol,
    }
}

/// First eigenvalue of `A` in the closed unstable region that is
/// uncontrollable from `B`, if any.
pub fn uncontrollable_unstable_mode(
    domain: TimeDomain,
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    eig_a: &[(f64, f64)],
) -> Option<(f64, f64)> {
    let scale = crate::linalg::dense::fro(a)
        .max(crate::linalg::dense::fro(b))
        .max(1.0);
    eig_a.iter().copied().find(|&l| {
        is_unstable(domain, l, RANK_TOL * scale)
            && pbh_sigma_min(a, b, l, false) <= RANK_TOL * scale
    })
}

/// First eigenvalue of `A` on the stability boundary that is unobservable
/// through `C` (any factor of the state weight), if any. Such a mode makes the
/// Hamiltonian/symplectic pencil have eigenvalues on the boundary, and no
/// stabilizing solution exists.
pub fn unobservable_boundary_mode(
    domain: TimeDomain,
    a: MatRef<'_, f64>,
    c: MatRef<'_, f64>,
    eig_a: &[(f64, f64)],
) -> Option<(f64, f64)> {
    let scale = crate::linalg::dense::fro(a)
        .max(crate::linalg::dense::fro(c))
        .max(1.0);
    eig_a.iter().copied().find(|&l| {
        is_on_boundary(domain, l, RANK_TOL * scale)
            && pbh_sigma_min(a, c, l, true) <= RANK_TOL * scale
    })
}
