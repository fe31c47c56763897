//! Stein and Lyapunov solvers used for the Newton correction of a Riccati
//! solution (Kleinman for CARE, Hewer for DARE).
//!
//! Both reduce to the Stein equation `X = T^T X T + C` with `rho(T) < 1`,
//! solved by Smith's doubling `X <- X + T_k^T X T_k`, `T_{k+1} = T_k^2`
//! (quadratic convergence, products and one LU only, so deterministic with the
//! kernels of [`crate::linalg::dense`]). A stable Lyapunov equation is first mapped to
//! a Stein equation by the Cayley transform.

use crate::linalg::dense::{self, Lu};
use faer::{Mat, MatRef};

/// Solves `X = T^T X T + C` for `rho(T) < 1`; `None` if the doubling does not
/// settle within 64 steps (then `rho(T)` is not below 1 in practice).
pub fn stein(t: MatRef<'_, f64>, c: MatRef<'_, f64>) -> Option<Mat<f64>> {
    let mut x = dense::symmetrize(c);
    let mut tk = t.to_owned();
    for _ in 0..64 {
        let inc = dense::mul_tn(tk.as_ref(), dense::mul(x.as_ref(), tk.as_ref()).as_ref());
        let change = dense::fro(inc.as_ref());
        x = dense::symmetrize((&x + &inc).as_ref());
        if !change.is_finite() {
            return None;
        }
        if change <= 1e-17 * dense::fro(x.as_ref()).max(f64::MIN_POSITIVE) {
            return Some(x);
        }
        tk = dense::mul(tk.as_ref(), tk.as_ref());
    }
    None
}

/// Solves `F^T X + X F + C = 0` for a stable `F` (all eigenvalues in the open
/// left half plane) through the Cayley transform with shift `gamma > 0`:
/// with `G = (F - gamma I)^-1`, `T = I + 2 gamma G`, the equation is
/// `X = T^T X T + 2 gamma G^T C G`.
pub fn lyapunov(f: MatRef<'_, f64>, c: MatRef<'_, f64>) -> Option<Mat<f64>> {
    let n = f.nrows();
    let gamma = (dense::fro(f) / (n.max(1) as f64).sqrt()).max(1e-8);
    let lu = Lu::new(dense::add_diag(f, -gamma).as_ref()).ok()?;
    let g = lu.inverse();
    let t = dense::add_diag(dense::scale(g.as_ref(), 2.0 * gamma).as_ref(), 1.0);
    let cc = dense::scale(
        dense::mul_tn(g.as_ref(), dense::mul(c, g.as_ref()).as_ref()).as_ref(),
        2.0 * gamma,
    );
    stein(t.as_ref(), cc.as_ref())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::dense::from_rows;

    #[test]
    fn lyapunov_residual_is_small() {
        // stable: s^3 + 4.2 s^2 + 3.8 s + 1.6 passes Routh-Hurwitz (4.2 * 3.8 > 1.6)
        let f = from_rows(&[&[-1.0, 2.0, 0.0], &[0.0, -3.0, 1.0], &[-0.5, 0.0, -0.2]]);
        let c = from_rows(&[&[2.0, 1.0, 0.0], &[1.0, 3.0, 0.0], &[0.0, 0.0, 1.0]]);
        let x = lyapunov(f.as_ref(), c.as_ref()).unwrap();
        let r =
            &(&dense::mul_tn(f.as_ref(), x.as_ref()) + &dense::mul(x.as_ref(), f.as_ref())) + &c;
        assert!(dense::fro(r.as_ref()) < 1e-12 * dense::fro(x.as_ref()));
    }

    #[test]
    fn scalar_stein_closed_form() {
        // x = t^2 x + c  =>  x = c / (1 - t^2)
        let x = stein(from_rows(&[&[0.9]]).as_ref(), from_rows(&[&[1.0]]).as_ref()).unwrap();
        assert!((x[(0, 0)] - 1.0 / (1.0 - 0.81)).abs() < 1e-13);
        assert!(stein(from_rows(&[&[1.1]]).as_ref(), from_rows(&[&[1.0]]).as_ref()).is_none());
    }
}
