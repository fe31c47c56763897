//! The Cayley transform of the CARE to a symplectic pencil in standard form
//! (see [`super`] for the formulas), so that the doubling of the DARE applies.

use super::error::RiccatiError;
use crate::linalg::dense::{self, Lu};
use faer::{Mat, MatRef};

/// Cayley transform of the CARE to standard symplectic form (module docs).
/// `(E_0, G_0, H_0)` of a symplectic pencil in standard form.
type Sympl = (Mat<f64>, Mat<f64>, Mat<f64>);

pub(super) fn cayley(
    at: MatRef<'_, f64>,
    g: MatRef<'_, f64>,
    h: MatRef<'_, f64>,
) -> Result<Sympl, RiccatiError> {
    let n = at.nrows();
    let fa = dense::fro(at) / (n as f64).sqrt();
    let fgh = (dense::fro(g) * dense::fro(h)).sqrt() / (n as f64).sqrt();
    let mut gamma = fa.max(fgh).max(1e-6);
    let mut last = 0.0;
    for _ in 0..6 {
        let ag = dense::add_diag(at, -gamma);
        if let Ok(ag_lu) = Lu::new(ag.as_ref()) {
            if ag_lu.pivot_ratio > 1e-8 {
                let agi_g = ag_lu.solve(g);
                let w = &ag.transpose().to_owned() + &dense::mul(h, agi_g.as_ref());
                match Lu::new(w.as_ref()) {
                    Ok(w_lu) if w_lu.pivot_ratio > 1e-10 => {
                        let id = Mat::<f64>::identity(n, n);
                        let e0 = &id
                            + &dense::scale(
                                w_lu.solve_transpose(id.as_ref()).as_ref(),
                                2.0 * gamma,
                            );
                        // G0 = 2g A_g^-1 G W^-1 = 2g (W^-T (A_g^-1 G)^T)^T
                        let g0 = dense::symmetrize(
                            dense::scale(
                                w_lu.solve_transpose(agi_g.transpose()).transpose(),
                                2.0 * gamma,
                            )
                            .as_ref(),
                        );
                        // H0 = 2g W^-1 H A_g^-1 = 2g W^-1 (A_g^-T H)^T
                        let agt_h = ag_lu.solve_transpose(h);
                        let h0 = dense::symmetrize(
                            dense::scale(w_lu.solve(agt_h.transpose()).as_ref(), 2.0 * gamma)
                                .as_ref(),
                        );
                        return Ok((e0, g0, h0));
                    }
                    Ok(w_lu) => last = w_lu.pivot_ratio,
                    Err(e) => last = e.pivot_ratio,
                }
            } else {
                last = ag_lu.pivot_ratio;
            }
        }
        gamma *= 1.93;
    }
    Err(RiccatiError::Breakdown {
        what: "the Cayley transform (A - gamma I or W)",
        pivot_ratio: last,
    })
}
