//! Condensing: the MPC over `N` stages as one dense QP in the inputs.

use super::MpcError;
use crate::linalg::dense;
use faer::Mat;

/// The condensed QP `min 1/2 U'HU + q'U  s.t.  C U <= b`, `q = F dx0`, over
/// the input deviations `U = [du_0; ...; du_{N-1}]` (see the module docs of
/// [`super`] for the derivation).
#[derive(Debug, Clone)]
pub struct CondensedQp {
    /// States.
    pub nx: usize,
    /// Inputs.
    pub nu: usize,
    /// Constraint rows per stage.
    pub nc: usize,
    /// Horizon `N`.
    pub horizon: usize,
    /// `H = Gamma' Qbar Gamma + Rbar`, `N nu x N nu`, symmetric positive
    /// definite.
    pub h: Mat<f64>,
    /// `F = Gamma' Qbar Phi`, `N nu x nx`: the linear term is `q = F dx0`.
    pub f: Mat<f64>,
    /// `C`: the stage rows `G` on the block diagonal, `N nc x N nu`.
    pub c: Mat<f64>,
    /// `b`: `h - G u_trim` for every stage, `N nc`.
    pub upper: Vec<f64>,
    /// The stage rows `G` (`nc x nu`).
    pub stage_g: Mat<f64>,
    /// The stage bounds `h - G u_trim` (`nc`, all `>= 0`).
    pub stage_upper: Vec<f64>,
}

impl CondensedQp {
    /// Number of decision variables `N nu`.
    pub fn nv(&self) -> usize {
        self.horizon * self.nu
    }

    /// Number of constraint rows `N nc`.
    pub fn nz(&self) -> usize {
        self.horizon * self.nc
    }

    /// The linear term `q = F dx0`.
    pub fn linear_term(&self, dx0: &[f64]) -> Vec<f64> {
        (0..self.nv())
            .map(|i| (0..self.nx).map(|j| self.f[(i, j)] * dx0[j]).sum())
            .collect()
    }
}

fn check(name: &'static str, m: &Mat<f64>, rows: usize, cols: usize) -> Result<(), MpcError> {
    if (m.nrows(), m.ncols()) != (rows, cols) {
        return Err(MpcError::Shape {
            matrix: name,
            expected: (rows, cols),
            got: (m.nrows(), m.ncols()),
        });
    }
    if !dense::all_finite(m.as_ref()) {
        return Err(MpcError::NonFinite { matrix: name });
    }
    Ok(())
}

/// The data the QP is built from (discrete model, weights, terminal cost,
/// limits and trim input; all in model units).
#[derive(Debug, Clone, Copy)]
pub struct QpData<'a> {
    /// `A_d`, `nx x nx`.
    pub a: &'a Mat<f64>,
    /// `B_d`, `nx x nu`.
    pub b: &'a Mat<f64>,
    /// Stage state weight `Q >= 0`.
    pub q: &'a Mat<f64>,
    /// Stage input weight `R > 0`.
    pub r: &'a Mat<f64>,
    /// Terminal weight `P` (the DARE solution for LQR equivalence).
    pub p: &'a Mat<f64>,
    /// Input constraint rows `G`, `nc x nu`.
    pub g: &'a Mat<f64>,
    /// Input constraint bounds `h`, `nc`.
    pub h: &'a [f64],
    /// Trim input (must satisfy `G u_trim <= h`).
    pub u_trim: &'a [f64],
}

/// Builds the condensed QP over `horizon` stages. Fails with a typed error
/// naming the matrix when a dimension is wrong or a value is not finite, when
/// the trim input violates a limit, or when `H` is not positive definite.
pub fn condense(d: &QpData<'_>, horizon: usize) -> Result<CondensedQp, MpcError> {
    let (nx, nu, nc) = (d.a.nrows(), d.b.ncols(), d.g.nrows());
    if horizon == 0 {
        return Err(MpcError::Horizon);
    }
    check("A_d", d.a, nx, nx)?;
    check("B_d", d.b, nx, nu)?;
    check("Q", d.q, nx, nx)?;
    check("R", d.r, nu, nu)?;
    check("P", d.p, nx, nx)?;
    check("G", d.g, nc, nu)?;
    for (name, v, n) in [("h", d.h, nc), ("u_trim", d.u_trim, nu)] {
        if v.len() != n {
            return Err(MpcError::Shape {
                matrix: name,
                expected: (n, 1),
                got: (v.len(), 1),
            });
        }
    }
    if !d.h.iter().chain(d.u_trim).all(|v| v.is_finite()) {
        return Err(MpcError::NonFinite {
            matrix: "h / u_trim",
        });
    }
    let stage_upper: Vec<f64> = (0..nc)
        .map(|i| d.h[i] - (0..nu).map(|j| d.g[(i, j)] * d.u_trim[j]).sum::<f64>())
        .collect();
    if let Some(i) = (0..nc).find(|&i| stage_upper[i] < -1e-9 * (1.0 + d.h[i].abs())) {
        return Err(MpcError::TrimInfeasible { row: i });
    }
    // Rounding may leave the trim a hair outside; the QP needs U = 0 feasible.
    let stage_upper: Vec<f64> = stage_upper.into_iter().map(|s| s.max(0.0)).collect();

    let (nv, ns) = (horizon * nu, horizon * nx);
    // powers[k] = A^k for k = 0..=N; gamma block (i, j) = A^(i-j) B for the
    // state x_{i+1} and input du_j, j <= i.
    let mut powers = vec![Mat::<f64>::identity(nx, nx)];
    for k in 1..=horizon {
        powers.push(dense::mul(d.a.as_ref(), powers[k - 1].as_ref()));
    }
    let apb: Vec<Mat<f64>> = (0..horizon)
        .map(|k| dense::mul(powers[k].as_ref(), d.b.as_ref()))
        .collect();
    let gamma = Mat::from_fn(ns, nv, |r, c| {
        let (i, a) = (r / nx, r % nx);
        let (j, b) = (c / nu, c % nu);
        if j <= i {
            apb[i - j][(a, b)]
        } else {
            0.0
        }
    });
    let phi = Mat::from_fn(ns, nx, |r, c| powers[r / nx + 1][(r % nx, c)]);
    // Qbar = blkdiag(Q, ..., Q, P) over x_1..x_N.
    let qbar_gamma = Mat::from_fn(ns, nv, |r, c| {
        let (i, a) = (r / nx, r % nx);
        let w = if i + 1 == horizon { d.p } else { d.q };
        (0..nx).map(|k| w[(a, k)] * gamma[(i * nx + k, c)]).sum()
    });
    let mut h = dense::mul_tn(gamma.as_ref(), qbar_gamma.as_ref());
    for k in 0..horizon {
        for a in 0..nu {
            for b in 0..nu {
                h[(k * nu + a, k * nu + b)] += d.r[(a, b)];
            }
        }
    }
    let h = dense::symmetrize(h.as_ref());
    let f = dense::mul_tn(qbar_gamma.as_ref(), phi.as_ref());
    if !positive_definite(&h) {
        return Err(MpcError::NotPositiveDefinite);
    }
    let c = Mat::from_fn(horizon * nc, nv, |r, col| {
        let (i, a) = (r / nc, r % nc);
        let (j, b) = (col / nu, col % nu);
        if i == j {
            d.g[(a, b)]
        } else {
            0.0
        }
    });
    let upper = (0..horizon)
        .flat_map(|_| stage_upper.iter().copied())
        .collect();
    Ok(CondensedQp {
        nx,
        nu,
        nc,
        horizon,
        h,
        f,
        c,
        upper,
        stage_g: d.g.clone(),
        stage_upper,
    })
}

/// `true` when the symmetric `h` has a Cholesky factor with positive pivots
/// (relative to its diagonal, so that rounding-level pivots count as zero).
fn positive_definite(h: &Mat<f64>) -> bool {
    let n = h.nrows();
    let mut l = Mat::<f64>::zeros(n, n);
    for j in 0..n {
        let mut d = h[(j, j)];
        for k in 0..j {
            d -= l[(j, k)] * l[(j, k)];
        }
        if d.is_nan() || d <= 1e-13 * h[(j, j)].abs() || !d.is_finite() {
            return false;
        }
        let dj = d.sqrt();
        l[(j, j)] = dj;
        for i in j + 1..n {
            let mut s = h[(i, j)];
            for k in 0..j {
                s -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = s / dj;
        }
    }
    true
}
