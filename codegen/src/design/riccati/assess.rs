//! The residual, relative residual and gain of a candidate solution.

use super::error::RiccatiError;
use super::problem::RiccatiProblem;
use crate::design::TimeDomain;
use crate::linalg::dense::{self, Lu};
use faer::{Mat, MatRef};

/// Residual (column-major `n x n`), relative residual and gain of `P` for
/// the original problem.
pub(super) fn assess(
    pr: &RiccatiProblem<'_>,
    p: MatRef<'_, f64>,
) -> Result<(Vec<f64>, f64, Mat<f64>), RiccatiError> {
    let (a, b) = (pr.a, pr.b);
    match pr.domain {
        TimeDomain::Continuous => {
            let pb = dense::mul(p, b);
            // K = R^-1 (B'P + S')
            let mut bt_p = pb.transpose().to_owned();
            if let Some(s) = pr.s {
                bt_p = &bt_p + &s.transpose().to_owned();
            }
            let rlu = Lu::new(pr.r).map_err(|e| RiccatiError::Breakdown {
                what: "R",
                pivot_ratio: e.pivot_ratio,
            })?;
            let k = rlu.solve(bt_p.as_ref());
            let at_p = dense::mul_tn(a, p);
            let quad = dense::mul_tn(bt_p.as_ref(), k.as_ref());
            let res = dense::symmetrize(
                (&(&(&at_p + at_p.transpose()) - &quad) + &pr.q.to_owned()).as_ref(),
            );
            let denom =
                2.0 * dense::fro(at_p.as_ref()) + dense::fro(quad.as_ref()) + dense::fro(pr.q);
            let n = res.nrows();
            let mut out = vec![0.0; n * n];
            dense::raw::copy(res.as_ref(), &mut out);
            Ok((
                out,
                dense::fro(res.as_ref()) / denom.max(f64::MIN_POSITIVE),
                k,
            ))
        }
        TimeDomain::Discrete => discrete_assess(pr, p),
    }
}

/// The DARE's [`assess`] on contiguous buffers: `K = (R + B'PB)^-1 (B'PA +
/// S')` and `Res = A'PA - P - (B'PA + S')' K + Q`, each product, sum and
/// symmetrization in the order of the [`crate::linalg::dense`] matrix functions, so
/// the bits of the matrix expressions, with one allocation for all the
/// temporaries instead of one per term (this runs at every grid node).
fn discrete_assess(
    pr: &RiccatiProblem<'_>,
    p: MatRef<'_, f64>,
) -> Result<(Vec<f64>, f64, Mat<f64>), RiccatiError> {
    dense::by_size!(pr.a.nrows(), discrete_assess_sized(pr, p))
}

/// [`discrete_assess`] for the state dimension `size` (see [`dense::Size`]:
/// with `n` a compile-time constant the kernels unroll; same operations in
/// the same order, so the same bits for every instance).
fn discrete_assess_sized<S: dense::Size>(
    size: S,
    pr: &RiccatiProblem<'_>,
    p: MatRef<'_, f64>,
) -> Result<(Vec<f64>, f64, Mat<f64>), RiccatiError> {
    use dense::raw;
    let (n, m) = (size.get(), pr.b.ncols());
    let (nn, nm, mm) = (n * n, n * m, m * m);
    let mut buf = dense::pool::take(5 * nn + 6 * nm + mm + m);
    let [ac, at, pc, pa, atpa, bc, bt, pb, pbt, rhs, rhst, btpb, scratch] = raw::carve(
        &mut buf,
        [nn, nn, nn, nn, nn, nm, nm, nm, nm, nm, nm, mm, m],
    );
    raw::copy(pr.a, ac);
    raw::copy(pr.b, bc);
    raw::copy(p, pc);
    // B'PB + R, symmetrized
    raw::mul(n, n, pc, bc, pb);
    raw::transpose(n, m, bc, bt);
    raw::mul(m, n, bt, pb, btpb);
    for (j, col) in btpb.chunks_exact_mut(m.max(1)).enumerate() {
        for (i, x) in col.iter_mut().enumerate() {
            // R + B'PB: addition commutes bit for bit
            *x += pr.r[(i, j)];
        }
    }
    raw::symmetrize(m, btpb);
    // B'PA + S'
    raw::transpose(n, m, pb, pbt);
    raw::mul(m, n, pbt, ac, rhs);
    if let Some(s) = pr.s {
        for (j, col) in rhs.chunks_exact_mut(m).enumerate() {
            for (i, x) in col.iter_mut().enumerate() {
                *x += s[(j, i)];
            }
        }
    }
    let lu = match Lu::new(MatRef::from_column_major_slice(btpb, m, m)) {
        Ok(lu) => lu,
        Err(e) => {
            dense::pool::give(buf);
            return Err(RiccatiError::Breakdown {
                what: "R + B'PB",
                pivot_ratio: e.pivot_ratio,
            });
        }
    };
    raw::transpose(m, n, rhs, rhst);
    // rhs becomes K
    lu.solve_raw(m, rhs, scratch);
    let k = rhs;
    // A'PA, and rhs' K into pa (free after A'PA)
    size.mul(pc, ac, pa);
    size.transpose(ac, at);
    size.mul(at, pa, atpa);
    let quad = pa;
    raw::mul(n, m, rhst, k, quad);
    let mut res = dense::pool::take(nn);
    for (j, col) in res.chunks_exact_mut(n).enumerate() {
        for (i, x) in col.iter_mut().enumerate() {
            let ij = j * n + i;
            *x = ((atpa[ij] - pc[ij]) - quad[ij]) + pr.q[(i, j)];
        }
    }
    raw::symmetrize(n, &mut res);
    let denom = raw::fro(atpa) + raw::fro(pc) + raw::fro(quad) + dense::fro(pr.q);
    let rel = raw::fro(&res) / denom.max(f64::MIN_POSITIVE);
    let k = Mat::from_fn(m, n, |i, j| k[j * m + i]);
    dense::pool::give(buf);
    Ok((res, rel, k))
}
