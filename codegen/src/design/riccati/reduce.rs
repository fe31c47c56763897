//! The reduced form of a Riccati problem, on which the doubling runs.

use super::problem::RiccatiProblem;
use super::weights::Checked;
use crate::linalg::dense;
use faer::{Mat, MatRef};

/// Reduced form: `A~ = A - B R^-1 S'`, `G = B R^-1 B'`, `H = Q - S R^-1 S'`
/// (symmetric).
pub(super) struct Reduced<'w> {
    /// `A~`, or `None` when it is `A` (no cross weight).
    at: Option<Mat<f64>>,
    /// `G`, column-major `n x n`.
    g: Vec<f64>,
    pub(super) h: MatRef<'w, f64>,
}

impl Drop for Reduced<'_> {
    fn drop(&mut self) {
        dense::pool::give(std::mem::take(&mut self.g));
    }
}

impl Reduced<'_> {
    pub(super) fn at<'s>(&'s self, pr: &RiccatiProblem<'s>) -> MatRef<'s, f64> {
        self.at.as_ref().map_or(pr.a, |a| a.as_ref())
    }

    pub(super) fn g(&self) -> MatRef<'_, f64> {
        let n = self.h.nrows();
        MatRef::from_column_major_slice(&self.g, n, n)
    }
}

pub(super) fn reduce<'w>(pr: &RiccatiProblem<'_>, w: &'w Checked) -> Reduced<'w> {
    let (n, m) = (pr.a.nrows(), pr.b.ncols());
    // G = sym(B (R^-1 B')), on buffers: the bits of the matrix expression
    let mut buf = dense::pool::take(2 * n * m + m);
    let [bc, rinv_bt, scratch] = dense::raw::carve(&mut buf, [n * m, m * n, m]);
    dense::raw::copy(pr.b, bc);
    dense::raw::transpose(n, m, bc, rinv_bt);
    w.rlu.solve_raw(m, rinv_bt, scratch);
    let mut g = dense::pool::take(n * n);
    dense::raw::mul(n, m, bc, rinv_bt, &mut g);
    dense::raw::symmetrize(n, &mut g);
    dense::pool::give(buf);
    let at = w
        .rinv_st
        .as_ref()
        .map(|rinv_st| &pr.a.to_owned() - &dense::mul(pr.b, rinv_st.as_ref()));
    Reduced {
        at,
        g,
        h: w.h.as_ref(),
    }
}
