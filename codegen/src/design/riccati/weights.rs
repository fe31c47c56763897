//! The weights of a Riccati problem, checked once for many solves.

use super::checks::{check_finite, check_symmetric, check_weight_shapes};
use super::error::RiccatiError;
use crate::design::certify;
use crate::linalg::dense::{self, Lu};
use faer::{Mat, MatRef};

/// The weights of a Riccati problem, checked once (finite, symmetric,
/// `R > 0`, `Q - S R^-1 S' >= 0`) and reduced to what every solve with them
/// needs: a gain schedule solves hundreds of problems with one `Q` and `R`.
/// [`solve_weighted`] with these gives the result of [`solve`] with the
/// same matrices, bit for bit.
///
/// [`solve_weighted`]: super::solve::solve_weighted
/// [`solve`]: super::solve::solve
#[derive(Debug, Clone)]
pub struct Weights {
    pub(super) q: Mat<f64>,
    pub(super) r: Mat<f64>,
    pub(super) s: Option<Mat<f64>>,
    pub(super) checked: Checked,
}

/// The derived parts of checked weights.
#[derive(Debug, Clone)]
pub(super) struct Checked {
    /// `R`, symmetrized and factorized.
    pub(super) rlu: Lu,
    /// `H = Q - S R^-1 S'` (symmetrized).
    pub(super) h: Mat<f64>,
    /// `R^-1 S'` when there is a cross weight.
    pub(super) rinv_st: Option<Mat<f64>>,
}

impl Weights {
    /// Checks `Q` (`n x n`), `R` (`m x m`) and the optional cross weight `S`
    /// (`n x m`) as [`solve`] does.
    ///
    /// [`solve`]: super::solve::solve
    pub fn new(
        q: MatRef<'_, f64>,
        r: MatRef<'_, f64>,
        s: Option<MatRef<'_, f64>>,
    ) -> Result<Self, RiccatiError> {
        check_weight_shapes(q, r, s, q.nrows(), r.nrows())?;
        Ok(Self {
            q: q.to_owned(),
            r: r.to_owned(),
            s: s.map(|s| s.to_owned()),
            checked: Checked::new(q, r, s)?,
        })
    }
}

impl Checked {
    /// The weight checks of [`solve`], in its order, after the shapes and
    /// the finiteness of `A` and `B`.
    ///
    /// [`solve`]: super::solve::solve
    pub(super) fn new(
        q: MatRef<'_, f64>,
        r: MatRef<'_, f64>,
        s: Option<MatRef<'_, f64>>,
    ) -> Result<Self, RiccatiError> {
        let (n, m) = (q.nrows(), r.nrows());
        check_finite("Q", q)?;
        check_finite("R", r)?;
        if let Some(s) = s {
            check_finite("S", s)?;
        }
        check_symmetric("Q", q)?;
        check_symmetric("R", r)?;
        let r = dense::symmetrize(r);
        let q = dense::symmetrize(q);

        let (rmin, rmax) =
            certify::symmetric_extremes(r.as_ref()).ok_or(RiccatiError::Eigen { what: "R" })?;
        let r_floor = (m as f64) * f64::EPSILON * rmax.abs().max(f64::MIN_POSITIVE);
        if rmin.is_nan() || rmin <= r_floor {
            return Err(RiccatiError::RNotPositiveDefinite {
                min_eigenvalue: rmin,
            });
        }
        let rlu = Lu::new(r.as_ref()).map_err(|e| RiccatiError::Breakdown {
            what: "R",
            pivot_ratio: e.pivot_ratio,
        })?;
        let (h, rinv_st, what) = match s {
            None => (q, None, "Q"),
            Some(s) => {
                let rinv_st = rlu.solve(s.transpose());
                let h = dense::symmetrize((&q - &dense::mul(s, rinv_st.as_ref())).as_ref());
                (h, Some(rinv_st), "Q - S R^-1 S'")
            }
        };
        let (hmin, hmax) =
            certify::symmetric_extremes(h.as_ref()).ok_or(RiccatiError::Eigen { what: "Q" })?;
        if hmin < -1e-12 * hmax.abs().max(1e-300) * (n as f64) {
            return Err(RiccatiError::QNotPositiveSemidefinite {
                what,
                min_eigenvalue: hmin,
            });
        }
        Ok(Self { rlu, h, rinv_st })
    }
}
