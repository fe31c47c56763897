//! Continuous and discrete algebraic Riccati equations, and the LQR gain.
//!
//! With cost `x'Qx + u'Ru + 2x'Su`:
//!
//! ```text
//! CARE: A'P + PA - (PB + S) R^-1 (B'P + S') + Q = 0,        K = R^-1 (B'P + S')
//! DARE: A'PA - P - (A'PB + S)(R + B'PB)^-1 (B'PA + S') + Q = 0,
//!                                                          K = (R + B'PB)^-1 (B'PA + S')
//! ```
//!
//! and the control law `u = u_trim - K (x - x_ref)`.
//!
//! # Method, and why
//! SciPy and MATLAB use the Laub / Arnold-Laub Schur method: an ordered real
//! Schur (or QZ) form of the Hamiltonian (symplectic) pencil. No Rust crate
//! exposes Schur reordering, so we use the **structure-preserving doubling
//! algorithm** (SDA; Chu, Fan, Lin, Wang 2004 for the DARE; Chu, Fan, Lin 2005
//! for the CARE through a Cayley transform):
//!
//! * it needs only products and linear solves of `n x n` matrices (no
//!   eigenvectors, no reordering), so it runs on the deterministic kernels of
//!   [`crate::dense`] and gives bit-identical results on every machine;
//! * it converges quadratically and globally to the *stabilizing* solution
//!   whenever one exists (`(A, B)` stabilizable, no unobservable mode of
//!   `(A, Q)` on the stability boundary), even with singular `A` in the
//!   discrete case, and it keeps the symmetric iterates symmetric;
//! * unlike Newton-Kleinman alone it needs no stabilizing initial gain, and
//!   unlike the matrix sign function it works on `n x n` rather than
//!   `2n x 2n` matrices.
//!
//! Doubling can lose a few digits when the closed loop has poles very close
//! to the boundary, so the result is finished by up to three Newton steps
//! (Kleinman for CARE, Hewer for DARE; each a Lyapunov/Stein solve, see
//! [`super::lyapunov`], [`super::stein`]) whenever the relative residual is
//! above `1e-12`, each kept only if it lowers the residual.
//!
//! The problem is checked before solving (shapes, finiteness, symmetry,
//! `R > 0`, `Q - S R^-1 S' >= 0`) and the solution after it: the closed-loop
//! spectrum must be strictly inside the stability region by more than
//! rounding, and the relative residual at most [`MAX_RESIDUAL`]. A verified
//! stabilizing solution is itself the proof that `(A, B)` is stabilizable and
//! that no boundary mode escapes `Q`, so the Popov-Belevitch-Hautus tests
//! (an eigendecomposition plus one SVD per candidate mode, the most expensive
//! part of a solve) run only when the solve has failed, to name the cause:
//! [`RiccatiError::NotStabilizable`] or [`RiccatiError::NotDetectable`]
//! instead of a bare [`RiccatiError::NoConvergence`]. A non-stabilizing
//! solution is an error, never a silent result.
//!
//! The CARE is mapped to a symplectic pencil in standard form by the Cayley
//! transform with shift `gamma > 0` (`A_g = A - gamma I`,
//! `W = A_g' + H A_g^-1 G`):
//! `E_0 = I + 2 gamma W^-T`, `G_0 = 2 gamma A_g^-1 G W^-1`,
//! `H_0 = 2 gamma W^-1 H A_g^-1`, after which the same doubling applies.

use super::certify;
use super::doubling::doubling;
use super::refine;
use super::TimeDomain;
use crate::dense::{self, Lu};
use faer::{Mat, MatRef};

/// A Riccati problem. `S` is the optional state-input cross weight.
#[derive(Debug, Clone, Copy)]
pub struct RiccatiProblem<'a> {
    /// Continuous (CARE) or discrete (DARE).
    pub domain: TimeDomain,
    /// State matrix, `n x n`.
    pub a: MatRef<'a, f64>,
    /// Input matrix, `n x m`.
    pub b: MatRef<'a, f64>,
    /// State weight, `n x n`, symmetric positive semidefinite.
    pub q: MatRef<'a, f64>,
    /// Input weight, `m x m`, symmetric positive definite.
    pub r: MatRef<'a, f64>,
    /// Cross weight, `n x m`.
    pub s: Option<MatRef<'a, f64>>,
}

/// The stabilizing solution and its certificate.
#[derive(Debug, Clone)]
pub struct RiccatiSolution {
    /// Stabilizing solution `P` (symmetric).
    pub p: Mat<f64>,
    /// Gain `K` (`m x n`) for `u = u_trim - K (x - x_ref)`.
    pub k: Mat<f64>,
    /// Relative residual `|Res(P)|_F / (sum of the Frobenius norms of its terms)`.
    pub residual: f64,
    /// Eigenvalues of `A - B K` as `(re, im)`.
    pub closed_loop_eigenvalues: Vec<(f64, f64)>,
    /// Spectral abscissa (continuous, `< 0`) or spectral radius (discrete, `< 1`)
    /// of the closed loop.
    pub stability_margin: f64,
    /// Doubling steps.
    pub iterations: usize,
    /// Newton correction steps kept.
    pub refinements: usize,
}

/// Why a Riccati problem could not be solved. Every message names the
/// condition that failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RiccatiError {
    /// A matrix has the wrong shape.
    #[error("{matrix} is {rows}x{cols} but must be {want_rows}x{want_cols} ({why})")]
    Dimension {
        /// Matrix name.
        matrix: &'static str,
        /// Rows found.
        rows: usize,
        /// Columns found.
        cols: usize,
        /// Rows needed.
        want_rows: usize,
        /// Columns needed.
        want_cols: usize,
        /// Which dimension fixes it.
        why: &'static str,
    },
    /// A matrix entry is NaN or infinite.
    #[error("{matrix}[{row}][{col}] is not finite ({value})")]
    NonFinite {
        /// Matrix name.
        matrix: &'static str,
        /// Row (0-based).
        row: usize,
        /// Column (0-based).
        col: usize,
        /// The value.
        value: f64,
    },
    /// A weight is not symmetric.
    #[error(
        "{matrix} is not symmetric: {matrix}[{row}][{col}] - {matrix}[{col}][{row}] = {gap:.3e}"
    )]
    NotSymmetric {
        /// Matrix name.
        matrix: &'static str,
        /// Row of the worst pair.
        row: usize,
        /// Column of the worst pair.
        col: usize,
        /// The asymmetry.
        gap: f64,
    },
    /// `R` is not positive definite.
    #[error("R is not positive definite: smallest eigenvalue {min_eigenvalue:.6e}")]
    RNotPositiveDefinite {
        /// Smallest eigenvalue of `R`.
        min_eigenvalue: f64,
    },
    /// `Q` (or `Q - S R^-1 S'` with a cross term) is not positive semidefinite.
    #[error("{what} is not positive semidefinite: smallest eigenvalue {min_eigenvalue:.6e}")]
    QNotPositiveSemidefinite {
        /// `Q` or `Q - S R^-1 S'`.
        what: &'static str,
        /// Its smallest eigenvalue.
        min_eigenvalue: f64,
    },
    /// An unstable or marginal mode cannot be moved by any input.
    #[error("(A, B) is not stabilizable: the mode at eigenvalue {re} {im:+}i is {where_} and uncontrollable")]
    NotStabilizable {
        /// Real part.
        re: f64,
        /// Imaginary part.
        im: f64,
        /// `unstable` or `on the stability boundary`.
        where_: &'static str,
    },
    /// A mode on the stability boundary is invisible to the state weight.
    #[error("(A, Q) is not detectable: the mode at eigenvalue {re} {im:+}i lies on the stability boundary and is unobservable through Q, so the Hamiltonian has eigenvalues on the boundary and no stabilizing solution exists; give that mode a weight in Q")]
    NotDetectable {
        /// Real part.
        re: f64,
        /// Imaginary part.
        im: f64,
    },
    /// The doubling iteration did not converge.
    #[error("no convergence: structure-preserving doubling stopped after {iterations} steps with relative change {change:.3e}")]
    NoConvergence {
        /// Steps taken.
        iterations: usize,
        /// Last relative change of the iterate.
        change: f64,
    },
    /// A matrix that must be inverted was singular.
    #[error("numerical breakdown: {what} is singular (pivot ratio {pivot_ratio:.3e})")]
    Breakdown {
        /// Which matrix.
        what: &'static str,
        /// Smallest over largest pivot.
        pivot_ratio: f64,
    },
    /// The computed solution does not stabilize the closed loop.
    #[error("the computed solution does not stabilize the closed loop: {measure} = {margin:.6e} (must be {bound}); relative residual {residual:.3e}")]
    NotStabilizing {
        /// `spectral abscissa` or `spectral radius`.
        measure: &'static str,
        /// Its value.
        margin: f64,
        /// The bound it violates.
        bound: &'static str,
        /// Relative residual of the returned `P`.
        residual: f64,
    },
    /// The iteration settled on a matrix that does not solve the equation.
    #[error("the computed solution is inaccurate: relative residual {residual:.3e} exceeds {max:.0e}", max = MAX_RESIDUAL)]
    Inaccurate {
        /// Relative residual.
        residual: f64,
    },
    /// An eigenvalue computation failed.
    #[error("eigenvalue computation of {what} did not converge")]
    Eigen {
        /// Which matrix.
        what: &'static str,
    },
}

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

fn check_shape(
    matrix: &'static str,
    m: MatRef<'_, f64>,
    want: (usize, usize),
    why: &'static str,
) -> Result<(), RiccatiError> {
    if (m.nrows(), m.ncols()) != want {
        return Err(RiccatiError::Dimension {
            matrix,
            rows: m.nrows(),
            cols: m.ncols(),
            want_rows: want.0,
            want_cols: want.1,
            why,
        });
    }
    Ok(())
}

fn check_finite(matrix: &'static str, m: MatRef<'_, f64>) -> Result<(), RiccatiError> {
    for i in 0..m.nrows() {
        for j in 0..m.ncols() {
            let value = m[(i, j)];
            if !value.is_finite() {
                return Err(RiccatiError::NonFinite {
                    matrix,
                    row: i,
                    col: j,
                    value,
                });
            }
        }
    }
    Ok(())
}

fn check_symmetric(matrix: &'static str, m: MatRef<'_, f64>) -> Result<(), RiccatiError> {
    let scale = (0..m.ncols())
        .flat_map(|j| (0..m.nrows()).map(move |i| (i, j)))
        .fold(0.0f64, |s, (i, j)| s.max(m[(i, j)].abs()));
    let mut worst = (0.0, 0, 0);
    for i in 0..m.nrows() {
        for j in i + 1..m.ncols() {
            let gap = m[(i, j)] - m[(j, i)];
            if gap.abs() > worst.0 {
                worst = (gap.abs(), i, j);
            }
        }
    }
    if worst.0 > 1e-12 * scale.max(f64::MIN_POSITIVE) {
        let (i, j) = (worst.1, worst.2);
        return Err(RiccatiError::NotSymmetric {
            matrix,
            row: i,
            col: j,
            gap: m[(i, j)] - m[(j, i)],
        });
    }
    Ok(())
}

/// The weights of a Riccati problem, checked once (finite, symmetric,
/// `R > 0`, `Q - S R^-1 S' >= 0`) and reduced to what every solve with them
/// needs: a gain schedule solves hundreds of problems with one `Q` and `R`.
/// [`solve_weighted`] with these gives the result of [`solve`] with the
/// same matrices, bit for bit.
#[derive(Debug, Clone)]
pub struct Weights {
    q: Mat<f64>,
    r: Mat<f64>,
    s: Option<Mat<f64>>,
    checked: Checked,
}

/// The derived parts of checked weights.
#[derive(Debug, Clone)]
struct Checked {
    /// `R`, symmetrized and factorized.
    rlu: Lu,
    /// `H = Q - S R^-1 S'` (symmetrized).
    h: Mat<f64>,
    /// `R^-1 S'` when there is a cross weight.
    rinv_st: Option<Mat<f64>>,
}

impl Weights {
    /// Checks `Q` (`n x n`), `R` (`m x m`) and the optional cross weight `S`
    /// (`n x m`) as [`solve`] does.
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
    fn new(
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

/// `Q` must be `n x n`, `R` `m x m` and `S` `n x m`.
fn check_weight_shapes(
    q: MatRef<'_, f64>,
    r: MatRef<'_, f64>,
    s: Option<MatRef<'_, f64>>,
    n: usize,
    m: usize,
) -> Result<(), RiccatiError> {
    check_shape("Q", q, (n, n), "one row and column per state")?;
    check_shape("R", r, (m, m), "one row and column per input")?;
    if let Some(s) = s {
        check_shape("S", s, (n, m), "one row per state, one column per input")?;
    }
    Ok(())
}

/// The shapes of the problem and the finiteness of `A` and `B`: the checks
/// of [`solve`] that come before the weights'.
fn check_problem(pr: &RiccatiProblem<'_>) -> Result<(), RiccatiError> {
    let n = pr.a.nrows();
    check_shape("A", pr.a, (n, n), "A must be square")?;
    let m = pr.b.ncols();
    check_shape("B", pr.b, (n, m), "B needs one row per state")?;
    check_weight_shapes(pr.q, pr.r, pr.s, n, m)?;
    if m == 0 {
        return Err(RiccatiError::Dimension {
            matrix: "B",
            rows: n,
            cols: 0,
            want_rows: n,
            want_cols: 1,
            why: "at least one input is needed",
        });
    }
    check_finite("A", pr.a)?;
    check_finite("B", pr.b)
}

/// Reduced form: `A~ = A - B R^-1 S'`, `G = B R^-1 B'`, `H = Q - S R^-1 S'`
/// (symmetric).
struct Reduced<'w> {
    /// `A~`, or `None` when it is `A` (no cross weight).
    at: Option<Mat<f64>>,
    /// `G`, column-major `n x n`.
    g: Vec<f64>,
    h: MatRef<'w, f64>,
}

impl Drop for Reduced<'_> {
    fn drop(&mut self) {
        dense::pool::give(std::mem::take(&mut self.g));
    }
}

impl Reduced<'_> {
    fn at<'s>(&'s self, pr: &RiccatiProblem<'s>) -> MatRef<'s, f64> {
        self.at.as_ref().map_or(pr.a, |a| a.as_ref())
    }

    fn g(&self) -> MatRef<'_, f64> {
        let n = self.h.nrows();
        MatRef::from_column_major_slice(&self.g, n, n)
    }
}

fn reduce<'w>(pr: &RiccatiProblem<'_>, w: &'w Checked) -> Reduced<'w> {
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

/// Explains a failed solve: the PBH tests for an unstable or marginal mode
/// that no input moves, or a boundary mode that `Q` does not see. They cost
/// one eigendecomposition plus a singular-value decomposition per candidate
/// mode, so they run only when the solve has already failed: a verified
/// stabilizing solution is itself the certificate of stabilizability and
/// detectability.
fn diagnose(pr: &RiccatiProblem<'_>, red: &Reduced<'_>) -> Option<RiccatiError> {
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

/// Cayley transform of the CARE to standard symplectic form (module docs).
/// `(E_0, G_0, H_0)` of a symplectic pencil in standard form.
type Sympl = (Mat<f64>, Mat<f64>, Mat<f64>);

fn cayley(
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

/// Residual (column-major `n x n`), relative residual and gain of `P` for
/// the original problem.
fn assess(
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
/// symmetrization in the order of the [`crate::dense`] matrix functions, so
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

/// Largest relative residual accepted as a solution.
pub const MAX_RESIDUAL: f64 = 1e-8;
/// Relative residual above which Newton steps polish the doubling result.
const REFINE_ABOVE: f64 = 1e-14;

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

/// How many Newton steps to take after the doubling.
#[derive(Clone, Copy, PartialEq)]
enum Newton {
    /// A few steps, each kept only if it lowers the residual, and only when
    /// the residual is above [`REFINE_ABOVE`].
    Polish,
    /// Iterate from a stabilizing (not yet accurate) start until the update
    /// stalls.
    FromStabilizing,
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

/// Newton steps on the original equation, then the certificate.
fn finish(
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
            TimeDomain::Continuous => refine::lyapunov(acl, res_m),
            TimeDomain::Discrete => refine::stein(acl, res_m),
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
