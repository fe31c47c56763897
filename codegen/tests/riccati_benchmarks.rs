//! Benchmark examples of the Benner-Laub-Mehrmann collections, solved with
//! [`gainsched_codegen::design::riccati::solve`].
//!
//! * CAREX: P. Benner, A. J. Laub, V. Mehrmann, "A collection of benchmark
//!   examples for the numerical solution of algebraic Riccati equations I:
//!   continuous-time case", TU Chemnitz-Zwickau, report SPC 95_22, 1995.
//! * DAREX: the same authors, "... II: discrete-time case", report SPC 95_23,
//!   1995.
//!
//! Example numbers are those of the 1995 reports (the numbering of the
//! authors' MATLAB generators `carex.m` / `darex.m` of 1995); the number in
//! the later version 2.0 of the collections (J. Abels, P. Benner, SLICOT
//! Working Notes 1999-14 and 1999-16), which the SLICOT benchmark generators
//! `BB01AD` (CAREX) and `BB02AD` (DAREX) implement, is given in brackets, e.g.
//! "CAREX 9 [2.3]". The matrices below are written from those published
//! definitions; the SLICOT data files `BB01103.dat` - `BB01105.dat` hold the
//! same numbers as the reports for the fixed-data examples.
//!
//! Both collections use our sign conventions: `0 = Q + A'X + XA - XGX` with
//! `G = B R^-1 B'` (CARE) and
//! `0 = A'XA - X - (A'XB + S)(R + B'XB)^-1(B'XA + S') + Q` (DARE).
//!
//! Every solved example is checked for the invariants of the stabilizing
//! solution (relative residual <= 1e-10 as reported by the solver *and* as
//! recomputed here with faer's own products, `K` consistent with `P`,
//! closed loop strictly stable, `P` symmetric and positive semidefinite).
//! Where the collection gives the exact solution `X` (or, for CAREX 17, one
//! exact entry), the forward error is checked too: `|P - X|_F / |X|_F <=
//! max(1e-10, 100 kappa u)` with `kappa` the problem's condition number
//! computed from the exact `X` (see `condition` below), i.e. 1e-10 unless the
//! problem itself does not determine `X` that well from rounded data.
//!
//! Parametrized examples are run over a range of parameters up to the
//! collection's default (the demanding end). Where our solver misses the
//! target, a `limitation_*` test holds it to what it does achieve (a
//! measured forward error, or a typed refusal instead of a wrong answer),
//! and the README lists the gap under "Known limitations". Examples outside the solver's
//! scope (indefinite `Q`, singular `R`) are checked to be refused with the
//! documented error. Comparisons with SciPy 1.17 (`solve_continuous_are`,
//! LAPACK Schur method) quoted in comments were made offline, not here.

use faer::linalg::solvers::DenseSolveCore;
use faer::prelude::*;
use faer::{Mat, MatRef, Side};
use gainsched_codegen::dense::from_rows;
use gainsched_codegen::design::riccati::{
    care, solve, RiccatiError, RiccatiProblem, RiccatiSolution,
};
use gainsched_codegen::design::TimeDomain;

/// The accuracy target of the solver: relative residual.
const RESIDUAL_TARGET: f64 = 1e-10;

// ---------------------------------------------------------------------------
// helpers

fn eye(n: usize) -> Mat<f64> {
    Mat::identity(n, n)
}

fn diag(v: &[f64]) -> Mat<f64> {
    Mat::from_fn(v.len(), v.len(), |i, j| if i == j { v[i] } else { 0.0 })
}

fn zeros(r: usize, c: usize) -> Mat<f64> {
    Mat::zeros(r, c)
}

fn fro(m: MatRef<'_, f64>) -> f64 {
    m.norm_l2()
}

fn rel_err(p: MatRef<'_, f64>, x: MatRef<'_, f64>) -> f64 {
    fro((p - x).as_ref()) / fro(x)
}

/// Transposed (`V'`).
fn t(m: &Mat<f64>) -> Mat<f64> {
    m.transpose().to_owned()
}

/// What a solved example measured.
#[derive(Debug)]
struct Report {
    residual: f64,
    residual_recomputed: f64,
    k_gap: f64,
    margin: f64,
    asym: f64,
    p_min_eig: f64,
    p_max_eig: f64,
}

/// Solves and checks every invariant of the stabilizing solution.
fn solve_checked(
    name: &str,
    domain: TimeDomain,
    a: &Mat<f64>,
    b: &Mat<f64>,
    q: &Mat<f64>,
    r: &Mat<f64>,
    s: Option<&Mat<f64>>,
) -> (RiccatiSolution, Report) {
    let pr = RiccatiProblem {
        domain,
        a: a.as_ref(),
        b: b.as_ref(),
        q: q.as_ref(),
        r: r.as_ref(),
        s: s.map(|s| s.as_ref()),
    };
    let t0 = std::time::Instant::now();
    let sol = solve(&pr).unwrap_or_else(|e| panic!("{name}: solver failed: {e}"));
    let t_solve = t0.elapsed();
    let n = a.nrows();
    let m = b.ncols();
    let p = &sol.p;
    assert_eq!((p.nrows(), p.ncols()), (n, n), "{name}: shape of P");
    assert_eq!((sol.k.nrows(), sol.k.ncols()), (m, n), "{name}: shape of K");

    // Residual and gain recomputed with faer's products and LU (independent
    // of the solver's deterministic kernels).
    let s_t = match s {
        Some(s) => t(s),
        None => zeros(m, n),
    };
    let (res, denom, k_ind) = match domain {
        TimeDomain::Continuous => {
            let rhs = b.transpose() * p + &s_t;
            let k = r.partial_piv_lu().solve(&rhs);
            let atp = a.transpose() * p;
            let pa = p * a;
            let quad = rhs.transpose() * &k;
            let res = &atp + &pa - &quad + q;
            let denom = fro(atp.as_ref()) + fro(pa.as_ref()) + fro(quad.as_ref()) + fro(q.as_ref());
            (res, denom, k)
        }
        TimeDomain::Discrete => {
            let lhs = r + b.transpose() * p * b;
            let rhs = b.transpose() * p * a + &s_t;
            let k = lhs.partial_piv_lu().solve(&rhs);
            let atpa = a.transpose() * p * a;
            let quad = rhs.transpose() * &k;
            let res = &atpa - p - &quad + q;
            let denom = fro(atpa.as_ref()) + fro(p.as_ref()) + fro(quad.as_ref()) + fro(q.as_ref());
            (res, denom, k)
        }
    };
    let residual_recomputed = fro(res.as_ref()) / denom;
    let k_gap = fro((&sol.k - &k_ind).as_ref()) / fro(k_ind.as_ref()).max(f64::MIN_POSITIVE);

    // Closed loop, recomputed.
    let acl = a - b * &sol.k;
    let eig = acl.eigenvalues().expect("closed-loop eigenvalues");
    let margin = match domain {
        TimeDomain::Continuous => eig.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max),
        TimeDomain::Discrete => eig
            .iter()
            .map(|z| z.norm())
            .fold(f64::NEG_INFINITY, f64::max),
    };

    // Symmetric, positive semidefinite.
    let mut asym = 0.0f64;
    for i in 0..n {
        for j in 0..i {
            asym = asym.max((p[(i, j)] - p[(j, i)]).abs());
        }
    }
    let asym = asym / fro(p.as_ref()).max(f64::MIN_POSITIVE);
    let ev = p.self_adjoint_eigenvalues(Side::Lower).expect("eig P");
    let (p_min_eig, p_max_eig) = (ev[0], ev[ev.len() - 1]);

    let report = Report {
        residual: sol.residual,
        residual_recomputed,
        k_gap,
        margin,
        asym,
        p_min_eig,
        p_max_eig,
    };
    println!(
        "{name}: n={n} m={m} residual {:.2e} (recomputed {:.2e}) margin {:.6e} \
         doubling {} newton {} |K-K'|/|K| {:.1e} asym {:.1e} eig(P) in [{:.2e}, {:.2e}] solve {:?}",
        report.residual,
        report.residual_recomputed,
        report.margin,
        sol.iterations,
        sol.refinements,
        report.k_gap,
        report.asym,
        report.p_min_eig,
        report.p_max_eig,
        t_solve
    );

    assert!(
        sol.residual <= RESIDUAL_TARGET,
        "{name}: reported relative residual {:.3e} > {RESIDUAL_TARGET:.0e}",
        sol.residual
    );
    assert!(
        residual_recomputed <= RESIDUAL_TARGET,
        "{name}: recomputed relative residual {residual_recomputed:.3e} > {RESIDUAL_TARGET:.0e}"
    );
    assert!(
        k_gap <= 1e-9,
        "{name}: K is not the gain of the returned P: relative gap {k_gap:.3e}"
    );
    match domain {
        TimeDomain::Continuous => assert!(margin < 0.0, "{name}: spectral abscissa {margin}"),
        TimeDomain::Discrete => assert!(margin < 1.0, "{name}: spectral radius {margin}"),
    }
    assert_eq!(
        sol.closed_loop_eigenvalues.len(),
        n,
        "{name}: eigenvalue count"
    );
    assert!(
        (sol.stability_margin - margin).abs() <= 1e-6 * margin.abs().max(1.0),
        "{name}: reported margin {} vs recomputed {margin}",
        sol.stability_margin
    );
    assert!(asym <= 1e-14, "{name}: P not symmetric ({asym:.2e})");
    assert!(
        p_min_eig >= -1e-12 * p_max_eig.abs().max(f64::MIN_POSITIVE),
        "{name}: P is not positive semidefinite: eigenvalues in [{p_min_eig:.3e}, {p_max_eig:.3e}]"
    );
    (sol, report)
}

fn care_checked(
    name: &str,
    a: &Mat<f64>,
    b: &Mat<f64>,
    q: &Mat<f64>,
    r: &Mat<f64>,
) -> (RiccatiSolution, Report) {
    solve_checked(name, TimeDomain::Continuous, a, b, q, r, None)
}

fn dare_checked(
    name: &str,
    a: &Mat<f64>,
    b: &Mat<f64>,
    q: &Mat<f64>,
    r: &Mat<f64>,
    s: Option<&Mat<f64>>,
) -> (RiccatiSolution, Report) {
    solve_checked(name, TimeDomain::Discrete, a, b, q, r, s)
}

/// The `n^2 x n^2` matrix of the linear map `f` on `n x n` matrices
/// (column-major `vec`).
fn operator(n: usize, f: impl Fn(&Mat<f64>) -> Mat<f64>) -> Mat<f64> {
    let mut op = zeros(n * n, n * n);
    for c in 0..n {
        for r in 0..n {
            let e = Mat::from_fn(n, n, |i, j| f64::from(u8::from(i == r && j == c)));
            let y = f(&e);
            for jj in 0..n {
                for ii in 0..n {
                    op[(jj * n + ii, c * n + r)] = y[(ii, jj)];
                }
            }
        }
    }
    op
}

fn norm2(m: &Mat<f64>) -> f64 {
    m.singular_values().expect("svd")[0]
}

/// Relative condition number of the Riccati equation at its exact solution
/// `x` with respect to perturbations of `(A, G, Q)`, `G = B R^-1 B'`, in the
/// Frobenius norm: `kappa = (|O^-1| |Q| + |T| |A| + |P| |G|) / |X|`, from the
/// first-order perturbation of the equation at `X` (the form of Byers 1985
/// and Kenney/Hewer 1990, which CAREX uses for its condition bounds, and of
/// Gudmundsson/Kenney/Laub 1992, which DAREX uses):
///
/// * CARE, `Ac = A - GX`: `O(dX) = Ac'dX + dX Ac = -(dQ + dA'X + X dA - X dG X)`,
///   so `O(Z) = Ac'Z + Z Ac`, `T(Z) = O^-1(Z'X + XZ)`, `P(Z) = O^-1(XZX)`;
/// * DARE, `X = A'X(I + GX)^-1 A + Q`, `Ac = (I + GX)^-1 A`:
///   `dX - Ac'dX Ac = dQ + dA'X Ac + Ac'X dA - Ac'X dG X Ac`, so
///   `O(Z) = Z - Ac'Z Ac`, `T(Z) = O^-1(Z'X Ac + Ac'X Z)`,
///   `P(Z) = O^-1(Ac'X Z X Ac)`.
///
/// Data rounded to double precision already move `X` by about `kappa * u`
/// relative, so no solver can be held to much less. Computed from the exact
/// solution only: a property of the problem, not of our solver.
fn condition(
    domain: TimeDomain,
    a: &Mat<f64>,
    b: &Mat<f64>,
    q: &Mat<f64>,
    r: &Mat<f64>,
    x: &Mat<f64>,
) -> f64 {
    let n = a.nrows();
    let g = b * r.partial_piv_lu().solve(b.transpose());
    let (omega, theta, pi) = match domain {
        TimeDomain::Continuous => {
            let ac = a - &g * x;
            (
                operator(n, |z| ac.transpose() * z + z * &ac),
                operator(n, |z| z.transpose() * x + x * z),
                operator(n, |z| x * z * x),
            )
        }
        TimeDomain::Discrete => {
            let ac = (eye(n) + &g * x).partial_piv_lu().solve(a);
            let xa = x * &ac;
            (
                operator(n, |z| z - ac.transpose() * z * &ac),
                operator(n, |z| z.transpose() * &xa + xa.transpose() * z),
                operator(n, |z| xa.transpose() * z * &xa),
            )
        }
    };
    let oinv = omega.partial_piv_lu().inverse();
    (norm2(&oinv) * fro(q.as_ref())
        + norm2(&(&oinv * &theta)) * fro(a.as_ref())
        + norm2(&(&oinv * &pi)) * fro(g.as_ref()))
        / fro(x.as_ref())
}

/// Relative forward error required against an exact solution: the same
/// `1e-10` as the residual target, relaxed only where the problem's own
/// condition number makes that unattainable from data rounded to double
/// precision, i.e. `max(1e-10, 100 kappa u)`. Never tuned to the solver.
fn forward_tolerance(kappa: f64) -> f64 {
    RESIDUAL_TARGET.max(100.0 * kappa * f64::EPSILON)
}

/// `kappa = None` where the condition number is not computed: then the bound
/// is the 1e-10 floor alone, which is at most as loose as the kappa-based one.
fn assert_close_to_exact(name: &str, p: &Mat<f64>, x: &Mat<f64>, kappa: Option<f64>) {
    let e = rel_err(p.as_ref(), x.as_ref());
    let tol = forward_tolerance(kappa.unwrap_or(0.0));
    match kappa {
        Some(k) => {
            println!("{name}: |P - X|_F / |X|_F = {e:.3e} (kappa = {k:.2e}, bound {tol:.2e})")
        }
        None => {
            println!("{name}: |P - X|_F / |X|_F = {e:.3e} (kappa not computed, bound {tol:.2e})")
        }
    }
    assert!(
        e <= tol,
        "{name}: relative error to the exact solution {e:.3e} > max(1e-10, 100 kappa u) = {tol:.3e}"
    );
}

// ---------------------------------------------------------------------------
// CAREX (continuous time)

/// Solves a CARE, checks the invariants and the error to the exact `x`.
fn care_exact(name: &str, a: &Mat<f64>, b: &Mat<f64>, q: &Mat<f64>, r: &Mat<f64>, x: &Mat<f64>) {
    let (sol, _) = care_checked(name, a, b, q, r);
    let kappa = condition(TimeDomain::Continuous, a, b, q, r, x);
    assert_close_to_exact(name, &sol.p, x, Some(kappa));
}

/// Solves a DARE, checks the invariants and the error to the exact `x`.
fn dare_exact(name: &str, a: &Mat<f64>, b: &Mat<f64>, q: &Mat<f64>, r: &Mat<f64>, x: &Mat<f64>) {
    let (sol, _) = dare_checked(name, a, b, q, r, None);
    let kappa = condition(TimeDomain::Discrete, a, b, q, r, x);
    assert_close_to_exact(name, &sol.p, x, Some(kappa));
}

/// The refusal of an example outside the solver's scope.
fn refused(
    domain: TimeDomain,
    a: &Mat<f64>,
    b: &Mat<f64>,
    q: &Mat<f64>,
    r: &Mat<f64>,
    s: Option<&Mat<f64>>,
) -> RiccatiError {
    solve(&RiccatiProblem {
        domain,
        a: a.as_ref(),
        b: b.as_ref(),
        q: q.as_ref(),
        r: r.as_ref(),
        s: s.map(|s| s.as_ref()),
    })
    .expect_err("an out-of-scope example was solved")
}

#[test]
fn carex_01_double_integrator() {
    // CAREX 1 [1.1] (Laub 1979, Ex. 1). Exact X = [2 1; 1 2] from the
    // collection.
    let a = from_rows(&[&[0.0, 1.0], &[0.0, 0.0]]);
    let b = from_rows(&[&[0.0], &[1.0]]);
    let q = diag(&[1.0, 2.0]);
    let x = from_rows(&[&[2.0, 1.0], &[1.0, 2.0]]);
    care_exact("CAREX 1", &a, &b, &q, &eye(1), &x);
}

#[test]
fn carex_02_uncontrollable_unobservable_mode() {
    // CAREX 2 [1.2] (Laub 1979, Ex. 2). A has eigenvalues 1 and -0.5; the
    // stable mode -0.5 is both uncontrollable and unobservable. Exact
    // X = (1 + sqrt 2) [9 6; 6 4] from the collection.
    let a = from_rows(&[&[4.0, 3.0], &[-4.5, -3.5]]);
    let b = from_rows(&[&[1.0], &[-1.0]]);
    let q = from_rows(&[&[9.0, 6.0], &[6.0, 4.0]]);
    let x = &q * (1.0 + 2f64.sqrt());
    care_exact("CAREX 2", &a, &b, &q, &eye(1), &x);
}

#[test]
fn carex_03_l1011_aircraft_has_indefinite_q_and_is_refused() {
    // CAREX 3 [1.3] (Beale/Shafai 1989: L-1011 aircraft), n = 4, m = 2,
    // R = I. The collection's Q, as printed (3 decimals), is slightly
    // INDEFINITE: its smallest eigenvalue is -5.13e-4 (also found with
    // LAPACK's dsyevd). Our solver accepts only Q - S R^-1 S' >= 0 (an LQR
    // cost), so the example is outside its scope and must be refused with the
    // documented error.
    let a = from_rows(&[
        &[0.0, 1.0, 0.0, 0.0],
        &[0.0, -1.89, 0.39, -5.53],
        &[0.0, -0.034, -2.98, 2.43],
        &[0.034, -0.0011, -0.99, -0.21],
    ]);
    let b = from_rows(&[&[0.0, 0.0], &[0.36, -1.6], &[-0.95, -0.032], &[0.03, 0.0]]);
    let q = from_rows(&[
        &[2.313, 2.727, 0.688, 0.023],
        &[2.727, 4.271, 1.148, 0.323],
        &[0.688, 1.148, 0.313, 0.102],
        &[0.023, 0.323, 0.102, 0.083],
    ]);
    let qmin = q.self_adjoint_eigenvalues(Side::Lower).unwrap()[0];
    assert!(qmin < -5e-4, "the collection's Q is indefinite ({qmin})");
    let err = refused(TimeDomain::Continuous, &a, &b, &q, &eye(2), None);
    println!("CAREX 3: {err}");
    match err {
        RiccatiError::QNotPositiveSemidefinite {
            what,
            min_eigenvalue,
        } => {
            assert_eq!(what, "Q");
            assert!(
                (min_eigenvalue - qmin).abs() <= 1e-12,
                "{min_eigenvalue} vs {qmin}"
            );
        }
        other => panic!("CAREX 3: expected QNotPositiveSemidefinite, got {other:?}"),
    }
}

#[test]
fn carex_04_distillation_column_has_indefinite_q_and_is_refused() {
    // CAREX 4 [1.4] (Bhattacharyya et al. 1983: binary distillation column),
    // n = 8, m = 2, R = I. The collection's Q = [I, Z; Z', 0.1 I] is
    // INDEFINITE (the principal submatrix on states 3 and 6 is
    // [1 0.5; 0.5 0.1], determinant -0.15), so this example too is outside
    // the solver's scope and must be refused.
    let a = from_rows(&[
        &[-0.991, 0.529, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        &[0.522, -1.051, 0.596, 0.0, 0.0, 0.0, 0.0, 0.0],
        &[0.0, 0.522, -1.118, 0.596, 0.0, 0.0, 0.0, 0.0],
        &[0.0, 0.0, 0.522, -1.548, 0.718, 0.0, 0.0, 0.0],
        &[0.0, 0.0, 0.0, 0.922, -1.64, 0.799, 0.0, 0.0],
        &[0.0, 0.0, 0.0, 0.0, 0.922, -1.721, 0.901, 0.0],
        &[0.0, 0.0, 0.0, 0.0, 0.0, 0.922, -1.823, 1.021],
        &[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.922, -1.943],
    ]);
    let b = &from_rows(&[
        &[3.84, -2.88],
        &[4.00, -3.04],
        &[37.60, -2.80],
        &[3.08, -2.32],
        &[2.36, -3.32],
        &[2.88, -3.82],
        &[3.08, -4.12],
        &[3.00, -3.96],
    ]) * 1e-3;
    let z = from_rows(&[
        &[0.5, 0.0, 0.0, 0.1],
        &[0.1, 0.0, 0.0, 0.0],
        &[0.0, 0.5, 0.0, 0.0],
        &[0.0, 0.0, 0.0, 0.0],
    ]);
    let q = Mat::from_fn(8, 8, |i, j| match (i < 4, j < 4) {
        (true, true) => f64::from(u8::from(i == j)),
        (true, false) => z[(i, j - 4)],
        (false, true) => z[(j, i - 4)],
        (false, false) => 0.1 * f64::from(u8::from(i == j)),
    });
    let qmin = q.self_adjoint_eigenvalues(Side::Lower).unwrap()[0];
    assert!(qmin < -0.1, "the collection's Q is indefinite ({qmin})");
    let err = refused(TimeDomain::Continuous, &a, &b, &q, &eye(2), None);
    println!("CAREX 4: {err}");
    match err {
        RiccatiError::QNotPositiveSemidefinite {
            what,
            min_eigenvalue,
        } => {
            assert_eq!(what, "Q");
            assert!(
                (min_eigenvalue - qmin).abs() <= 1e-12,
                "{min_eigenvalue} vs {qmin}"
            );
        }
        other => panic!("CAREX 4: expected QNotPositiveSemidefinite, got {other:?}"),
    }
}

#[test]
fn carex_05_ammonia_reactor() {
    // CAREX 5 [1.5] (Patnaik et al. 1980: tubular ammonia reactor), n = 9,
    // m = 3, Q = I, R = I. No exact solution in the collection: invariants.
    let a = from_rows(&[
        &[-4.019, 5.12, 0.0, 0.0, -2.082, 0.0, 0.0, 0.0, 0.87],
        &[-0.346, 0.986, 0.0, 0.0, -2.34, 0.0, 0.0, 0.0, 0.97],
        &[-7.909, 15.407, -4.069, 0.0, -6.45, 0.0, 0.0, 0.0, 2.68],
        &[-21.816, 35.606, -0.339, -3.87, -17.8, 0.0, 0.0, 0.0, 7.39],
        &[-60.196, 98.188, -7.907, 0.34, -53.008, 0.0, 0.0, 0.0, 20.4],
        &[0.0, 0.0, 0.0, 0.0, 94.0, -147.2, 0.0, 53.2, 0.0],
        &[0.0, 0.0, 0.0, 0.0, 0.0, 94.0, -147.2, 0.0, 0.0],
        &[0.0, 0.0, 0.0, 0.0, 0.0, 12.8, 0.0, -31.6, 0.0],
        &[0.0, 0.0, 0.0, 0.0, 12.8, 0.0, 0.0, 18.8, -31.6],
    ]);
    let b = from_rows(&[
        &[0.010, -0.011, -0.151],
        &[0.003, -0.021, 0.0],
        &[0.009, -0.059, 0.0],
        &[0.024, -0.162, 0.0],
        &[0.068, -0.445, 0.0],
        &[0.0, 0.0, 0.0],
        &[0.0, 0.0, 0.0],
        &[0.0, 0.0, 0.0],
        &[0.0, 0.0, 0.0],
    ]);
    care_checked("CAREX 5", &a, &b, &eye(9), &eye(3));
}

/// CAREX 7 [2.1] (Arnold/Laub 1984, Ex. 1): `A = diag(1, -2)`,
/// `B = [eps; 0]`, `C = [1 1]`, `R = 1`, and the exact solution from the
/// collection, `s = sqrt(1 + eps^2)`:
/// `X = [(1+s)/eps^2, 1/(2+s); 1/(2+s), (1 - eps^2/(2+s)^2)/4]`.
fn carex_07(eps: f64) -> [Mat<f64>; 4] {
    let a = diag(&[1.0, -2.0]);
    let b = from_rows(&[&[eps], &[0.0]]);
    let q = from_rows(&[&[1.0, 1.0], &[1.0, 1.0]]);
    let s = (1.0 + eps * eps).sqrt();
    let x12 = 1.0 / (2.0 + s);
    let x = from_rows(&[
        &[(1.0 + s) / (eps * eps), x12],
        &[x12, (1.0 - (eps * x12) * (eps * x12)) / 4.0],
    ]);
    [a, b, q, x]
}

#[test]
fn carex_07_nearly_unstabilizable() {
    // (A, B) becomes unstabilizable as eps -> 0; the collection's default is
    // eps = 1e-6 (|X| ~ 2e12).
    for eps in [1.0, 1e-2, 1e-4, 1e-6] {
        let [a, b, q, x] = carex_07(eps);
        care_exact(&format!("CAREX 7 eps={eps:e}"), &a, &b, &q, &eye(1), &x);
    }
}

#[test]
fn carex_08_nearly_singular_r() {
    // CAREX 8 [2.2] (Arnold/Laub 1984, Ex. 3): R = [1+eps 1; 1 1] becomes
    // singular as eps -> 0; default eps = 1e-8 (cond R ~ 4e8). No exact
    // solution in the collection: invariants.
    let a = diag(&[-0.1, -0.02]);
    let b = from_rows(&[&[0.1, 0.0], &[0.001, 0.01]]);
    let c = from_rows(&[&[10.0, 100.0]]);
    let q = c.transpose() * &c;
    for eps in [1.0, 1e-4, 1e-8] {
        let r = from_rows(&[&[1.0 + eps, 1.0], &[1.0, 1.0]]);
        care_checked(&format!("CAREX 8 eps={eps:e}"), &a, &b, &q, &r);
    }
}

#[test]
fn carex_09_ill_conditioned_for_large_eps() {
    // CAREX 9 [2.3] (Kenney/Laub/Wette 1989, Ex. 2): A = [0 eps; 0 0],
    // B = [0; 1], Q = I, R = 1; ill conditioned as eps -> oo (default 1e6 in
    // SPC 95_22, 1e7 in version 2.0). Exact solution from the collection:
    // X = [s/eps 1; 1 s], s = sqrt(1 + 2 eps).
    for eps in [1.0, 1e2, 1e4, 1e6, 1e7] {
        let a = from_rows(&[&[0.0, eps], &[0.0, 0.0]]);
        let b = from_rows(&[&[0.0], &[1.0]]);
        let s = (1.0 + 2.0 * eps).sqrt();
        let x = from_rows(&[&[s / eps, 1.0], &[1.0, s]]);
        care_exact(
            &format!("CAREX 9 eps={eps:e}"),
            &a,
            &b,
            &eye(2),
            &eye(1),
            &x,
        );
    }
}

/// CAREX 10 [2.4] (Bai/Qian 1994): `A = [1+eps 1; 1 1+eps]`, `B = R = I`,
/// `Q = eps^2 I`; the Hamiltonian's eigenvalues `+-sqrt(2) eps` approach the
/// imaginary axis as `eps -> 0` (default `eps = 1e-7` in SPC 95_22, `1e-6`
/// in version 2.0). Exact solution from the collection, `d = 1 + eps`:
/// `x1 = (2d + sqrt(2 d^2 + 2) + sqrt(2) eps) / 2`, `x2 = x1 / (x1 - d)`,
/// `X = [x1 x2; x2 x1]`.
fn carex_10(eps: f64) {
    let d = 1.0 + eps;
    let a = from_rows(&[&[d, 1.0], &[1.0, d]]);
    let q = &eye(2) * (eps * eps);
    let x1 = (2.0 * d + (2.0 * d * d + 2.0).sqrt() + 2f64.sqrt() * eps) / 2.0;
    let x2 = x1 / (x1 - d);
    let x = from_rows(&[&[x1, x2], &[x2, x1]]);
    care_exact(
        &format!("CAREX 10 eps={eps:e}"),
        &a,
        &eye(2),
        &q,
        &eye(2),
        &x,
    );
}

#[test]
fn carex_10_ill_conditioned_hamiltonian() {
    // eps = 1e-4 and both defaults (1e-6, 1e-7) are separate tests below.
    for eps in [1.0, 1e-1, 1e-2, 1e-3] {
        carex_10(eps);
    }
}

/// CAREX 10 at `eps = 1e-4`: the Newton polish (residual above 1e-14)
/// brings the forward error to ~1e-12.
#[test]
fn carex_10_eps_1e_4() {
    carex_10(1e-4);
}

/// CAREX 10 at the version 2.0 default `eps = 1e-6`: see `carex_10_limited`.
#[test]
fn limitation_carex_10_eps_1e_6_forward_error() {
    carex_10_limited(1e-6, 1.469e-9);
}

/// CAREX 10 at the SPC 95_22 default `eps = 1e-7`: see `carex_10_limited`.
#[test]
fn limitation_carex_10_eps_1e_7_forward_error() {
    carex_10_limited(1e-7, 8.0e-9);
}

/// DOCUMENTED LIMITATION (README, "Known limitations"): with the
/// Hamiltonian's eigenvalues at `+-sqrt(2) eps` the closed loop has a pole
/// at `-sqrt(2) eps`, and the forward error of the doubling + Newton result
/// grows like `u / eps` although the residual is at rounding level (SciPy's
/// ordered-Schur solver does better here: 2.0e-12 at 1e-6, 5.4e-11 at 1e-7).
/// This test holds the solver to what it achieves (`measured`, printed by
/// the run that set it, with a factor 2 of slack for other platforms' libm),
/// so that a regression fails, and to a small residual.
fn carex_10_limited(eps: f64, measured: f64) {
    let d = 1.0 + eps;
    let a = from_rows(&[&[d, 1.0], &[1.0, d]]);
    let q = &eye(2) * (eps * eps);
    let x1 = (2.0 * d + (2.0 * d * d + 2.0).sqrt() + 2f64.sqrt() * eps) / 2.0;
    let x2 = x1 / (x1 - d);
    let x = from_rows(&[&[x1, x2], &[x2, x1]]);
    let sol = care(a.as_ref(), eye(2).as_ref(), q.as_ref(), eye(2).as_ref())
        .unwrap_or_else(|e| panic!("CAREX 10 eps={eps:e}: {e}"));
    let err = rel_err(sol.p.as_ref(), x.as_ref());
    eprintln!(
        "CAREX 10 eps={eps:e}: forward error {err:.3e}, residual {:.2e}",
        sol.residual
    );
    assert!(sol.residual <= 1e-14, "residual {:.3e}", sol.residual);
    assert!(
        err <= 2.0 * measured,
        "forward error {err:.3e} > 2 x {measured:.3e}"
    );
}

#[test]
fn carex_11_eigenvalues_near_the_axis() {
    // CAREX 11 [2.5] (Laub 1992, H-infinity problem): A = [3-eps 1; 4 2-eps],
    // B = [1; 1], R = 1, Q = [4eps-11 2eps-5; 2eps-5 2eps-2]; the Hamiltonian
    // has eigenvalues +-eps +-i. Exact solution X = [2 1; 1 1] for every eps
    // (the closed loop is A - BB'X = [-eps -1; 1 -eps]). Q >= 0 only for
    // eps >= (10 + sqrt 148)/8 = 2.7707, so only that range is an LQR
    // problem; its lower end is the demanding case (Q nearly singular).
    for eps in [2.771, 3.0, 10.0, 100.0] {
        let a = from_rows(&[&[3.0 - eps, 1.0], &[4.0, 2.0 - eps]]);
        let b = from_rows(&[&[1.0], &[1.0]]);
        let q = from_rows(&[
            &[4.0 * eps - 11.0, 2.0 * eps - 5.0],
            &[2.0 * eps - 5.0, 2.0 * eps - 2.0],
        ]);
        let x = from_rows(&[&[2.0, 1.0], &[1.0, 1.0]]);
        care_exact(&format!("CAREX 11 eps={eps}"), &a, &b, &q, &eye(1), &x);
    }
}

#[test]
fn carex_11_default_parameter_is_refused() {
    // CAREX 11 [2.5] at the collection's default eps = 0: Q is indefinite
    // and the Hamiltonian has eigenvalues +-i on the imaginary axis, so no
    // stabilizing LQR solution exists. It must be refused, not "solved".
    let a = from_rows(&[&[3.0, 1.0], &[4.0, 2.0]]);
    let b = from_rows(&[&[1.0], &[1.0]]);
    let q = from_rows(&[&[-11.0, -5.0], &[-5.0, -2.0]]);
    let err = refused(TimeDomain::Continuous, &a, &b, &q, &eye(1), None);
    println!("CAREX 11 eps=0: {err}");
    assert!(
        matches!(
            err,
            RiccatiError::QNotPositiveSemidefinite { what: "Q", .. }
        ),
        "{err:?}"
    );
}

/// CAREX 12 [2.6] (Petkov et al. 1987): `V = I - (2/3) 11'` (orthogonal and
/// symmetric), `A = eps V diag(1,2,3) V`, `B = I`, `R = eps I` (`G = I/eps`),
/// `Q = V diag(1/eps, 1, eps) V`; increasingly badly scaled as `eps -> oo`
/// (default `1e6` in SPC 95_22, `1e7` in version 2.0). Exact solution from
/// the collection: `X = V diag(x1, x2, x3) V` with
/// `x1 = eps^2 + sqrt(eps^4 + 1)`, `x2 = 2 eps^2 + sqrt(4 eps^4 + eps)`,
/// `x3 = 3 eps^2 + eps sqrt(9 eps^2 + 1)`.
fn carex_12(eps: f64) {
    let v = Mat::from_fn(3, 3, |i, j| f64::from(u8::from(i == j)) - 2.0 / 3.0);
    let e2 = eps * eps;
    let a = &v * diag(&[eps, 2.0 * eps, 3.0 * eps]) * &v;
    let q = &v * diag(&[1.0 / eps, 1.0, eps]) * &v;
    let q = Mat::from_fn(3, 3, |i, j| 0.5 * (q[(i, j)] + q[(j, i)]));
    let x =
        &v * diag(&[
            e2 + (e2 * e2 + 1.0).sqrt(),
            2.0 * e2 + (4.0 * e2 * e2 + eps).sqrt(),
            3.0 * e2 + eps * (9.0 * e2 + 1.0).sqrt(),
        ]) * &v;
    care_exact(
        &format!("CAREX 12 eps={eps:e}"),
        &a,
        &eye(3),
        &q,
        &(&eye(3) * eps),
        &x,
    );
}

#[test]
fn carex_12_badly_scaled() {
    // From eps = 5e4 on (including both defaults) the solver refuses the
    // problem, see the limitation tests below.
    for eps in [1.0, 1e2, 1e4, 2e4] {
        carex_12(eps);
    }
}

/// CAREX 12 at the SPC 95_22 default `eps = 1e6`: see `carex_12_refused`.
#[test]
fn limitation_carex_12_eps_1e6_refused() {
    carex_12_refused(1e6);
}

/// CAREX 12 at the version 2.0 default `eps = 1e7`: see `carex_12_refused`.
#[test]
fn limitation_carex_12_eps_1e7_refused() {
    carex_12_refused(1e7);
}

/// DOCUMENTED LIMITATION (README, "Known limitations"): from `eps ~ 5e4` the
/// doubling breaks down on this badly scaled example (`A ~ eps`, `Q` spread
/// over `1/eps .. eps`) and the regularized restart does not recover it. The
/// property that matters is kept: a typed error, never a wrong solution.
/// (SciPy returns a solution with forward error 8.6e-4 at `eps = 1e6`.)
fn carex_12_refused(eps: f64) {
    let v = Mat::from_fn(3, 3, |i, j| if i == j { 1.0 / 3.0 } else { -2.0 / 3.0 });
    let a = &(&v * &diag(&[eps, 2.0 * eps, 3.0 * eps])) * &v;
    let q = &(&v * &diag(&[1.0 / eps, 1.0, eps])) * &v;
    let r = &eye(3) * eps;
    let res = care(a.as_ref(), eye(3).as_ref(), q.as_ref(), r.as_ref());
    assert!(
        res.is_err(),
        "CAREX 12 eps={eps:e} now solves: promote it to an exact-solution test"
    );
}

#[test]
fn carex_13_magnetic_tape_stiff() {
    // CAREX 13 [2.7] (Chow/Kokotovic 1976: magnetic tape control), a
    // singularly perturbed system, stiff as eps -> 0 (default 1e-6).
    // Invariants only.
    for eps in [1e-2, 1e-4, 1e-6] {
        let a = from_rows(&[
            &[0.0, 0.4, 0.0, 0.0],
            &[0.0, 0.0, 0.345, 0.0],
            &[0.0, -0.524 / eps, -0.465 / eps, 0.262 / eps],
            &[0.0, 0.0, 0.0, -1.0 / eps],
        ]);
        let b = from_rows(&[&[0.0], &[0.0], &[0.0], &[1.0 / eps]]);
        let q = diag(&[1.0, 0.0, 1.0, 0.0]);
        care_checked(&format!("CAREX 13 eps={eps:e}"), &a, &b, &q, &eye(1));
    }
}

/// CAREX 14 [2.8] (Arnold/Laub 1984, Ex. 2): `A` has eigenvalues
/// `-eps +- i` and `eps +- i`, `B = [1 1 1 1]'`, `C = [1 1 1 1]`, `R = 1`;
/// the closed-loop spectrum is poorly separated as `eps -> 0` (default
/// `1e-6`): the stabilizing solution exists for every `eps > 0` and its
/// closed-loop spectral abscissa is `-eps^2/2` (measured: -5.0004e-5,
/// -5.0000e-9 at eps = 1e-2, 1e-4). Invariants only.
fn carex_14(eps: f64) {
    let a = from_rows(&[
        &[-eps, 1.0, 0.0, 0.0],
        &[-1.0, -eps, 0.0, 0.0],
        &[0.0, 0.0, eps, 1.0],
        &[0.0, 0.0, -1.0, eps],
    ]);
    let b = Mat::from_fn(4, 1, |_, _| 1.0);
    let q = Mat::from_fn(4, 4, |_, _| 1.0);
    care_checked(&format!("CAREX 14 eps={eps:e}"), &a, &b, &q, &eye(1));
}

#[test]
fn carex_14_poorly_separated_spectrum() {
    // Up to the default eps = 1e-6, below.
    for eps in [1e-1, 1e-2, 1e-3, 1e-4] {
        carex_14(eps);
    }
}

/// CAREX 14 at the collection's default `eps = 1e-6`: the true closed-loop
/// abscissa is `-eps^2/2 = -5e-13`, still strictly stable beyond rounding.
#[test]
fn carex_14_eps_1e_6() {
    carex_14(1e-6);
}

#[test]
fn carex_15_string_of_vehicles() {
    // CAREX 15 [3.1] (Laub 1979, Ex. 4: string of high-speed vehicles) with
    // l vehicles: n = 2l - 1, m = l, Q = 10 C'C, R = I (default l = 20).
    // Invariants only.
    for l in [5, 20] {
        let n = 2 * l - 1;
        let mut a = zeros(n, n);
        let mut b = zeros(n, l);
        let mut c = zeros(l - 1, n);
        for i in 0..n {
            if i % 2 == 0 {
                // velocity of vehicle i/2
                a[(i, i)] = -1.0;
                b[(i, i / 2)] = 1.0;
            } else {
                // distance between vehicles (i-1)/2 and (i+1)/2
                a[(i, i - 1)] = 1.0;
                a[(i, i + 1)] = -1.0;
                c[(i / 2, i)] = 1.0;
            }
        }
        let q = c.transpose() * &c * 10.0;
        care_checked(&format!("CAREX 15 l={l}"), &a, &b, &q, &eye(l));
    }
}

#[test]
fn carex_16_circulant() {
    // CAREX 16 [3.2] (Laub 1979, Ex. 5: circulant matrices), default n = 64:
    // A = circulant tridiag(1, -2, 1), B = R = Q = I. A is diagonalized by
    // the Fourier basis with eigenvalues l_k = -2 + 2 cos(2 pi k / n), so the
    // exact X (from the collection) is circulant with eigenvalues
    // x_k = l_k + sqrt(l_k^2 + 1) = -2 + 2c + sqrt(5 - 8c + 4c^2), c = cos(.),
    // i.e. X[i][j] = (1/n) sum_k x_k cos(2 pi k (i - j) / n).
    let n = 64;
    let a = Mat::from_fn(n, n, |i, j| {
        let d = (i + n - j) % n;
        if d == 0 {
            -2.0
        } else if d == 1 || d == n - 1 {
            1.0
        } else {
            0.0
        }
    });
    let th = 2.0 * std::f64::consts::PI / n as f64;
    let xk: Vec<f64> = (0..n)
        .map(|k| {
            let c = (th * k as f64).cos();
            -2.0 + 2.0 * c + (5.0 - 8.0 * c + 4.0 * c * c).sqrt()
        })
        .collect();
    let x = Mat::from_fn(n, n, |i, j| {
        let d = (i + n - j) % n;
        xk.iter()
            .enumerate()
            .map(|(k, x)| x * (th * (k * d) as f64).cos())
            .sum::<f64>()
            / n as f64
    });
    let (sol, _) = care_checked("CAREX 16", &a, &eye(n), &eye(n), &eye(n));
    // The n^2 x n^2 operators of `condition` are too big here; bound kappa
    // instead. A, X and A - X are symmetric and commute, A - X has the
    // eigenvalues -sqrt(l_k^2 + 1) <= -1, so |O^-1|_2 = 1/2 and
    // |T| <= |O^-1| 2 |X|_2, |P| <= |O^-1| |X|_2^2 (G = Q = I).
    let x2 = xk.iter().copied().fold(0.0, f64::max);
    let kappa =
        (0.5 * fro(eye(n).as_ref()) + x2 * fro(a.as_ref()) + 0.5 * x2 * x2 * fro(eye(n).as_ref()))
            / fro(x.as_ref());
    assert_close_to_exact("CAREX 16", &sol.p, &x, Some(kappa));
}

/// CAREX 17 [4.1] (Laub 1979, Ex. 6; "ill-conditioned Riccati equation"):
/// `A` = shift (ones on the superdiagonal), `B = e_n`, `C = e_1'`, `Q0 = q`,
/// `R = r`; default `n = 21`, `q = r = 1`. The collection's only exact
/// information is `X[1][n] = X[n][1] = sqrt(q r)`: the `(1,1)` entry of the
/// CARE reads `0 + 0 - (XB)_1^2 / r + q = 0` because the first column of `A`
/// is zero, and `X[1][n] > 0` for the stabilizing solution.
fn carex_17(n: usize, q0: f64, r: f64) {
    let a = Mat::from_fn(n, n, |i, j| f64::from(u8::from(j == i + 1)));
    let b = Mat::from_fn(n, 1, |i, _| f64::from(u8::from(i == n - 1)));
    let q = Mat::from_fn(n, n, |i, j| if i == 0 && j == 0 { q0 } else { 0.0 });
    let name = format!("CAREX 17 n={n} q={q0} r={r}");
    let (sol, _) = care_checked(&name, &a, &b, &q, &(&eye(1) * r));
    let want = (q0 * r).sqrt();
    let got = sol.p[(0, n - 1)];
    println!("{name}: X[1][n] = {got} (exact {want})");
    assert!(
        (got - want).abs() <= 1e-10 * want,
        "{name}: X[1][n] = {got}, exact {want}"
    );
}

#[test]
fn carex_17_chain_of_integrators() {
    // Smaller sizes; n = 20 and the default n = 21 are separate tests,
    // see below.
    for n in [2, 5, 10, 15, 19] {
        carex_17(n, 1.0, 1.0);
    }
    carex_17(10, 100.0, 0.01);
}

/// CAREX 17 at the collection's default `n = 21` (SciPy's Schur method
/// reaches a residual of 9.7e-8 here; Newton after the doubling gets ~1e-16).
#[test]
fn carex_17_n21_residual() {
    carex_17(21, 1.0, 1.0);
}

/// CAREX 17 at `n = 20` (SciPy: residual 1.8e-9).
#[test]
fn carex_17_n20_residual() {
    carex_17(20, 1.0, 1.0);
}

#[test]
fn carex_18_heat_flow() {
    // CAREX 18 [4.2] (Rosen/Wang 1992: LQ control of 1-D heat flow), the
    // hat-function finite-element discretization of order n with the
    // collection's parameters alpha = 0.01, beta = gamma = 1 and control and
    // observation on [0.2, 0.3]: M = tridiag(1, 4, 1) / (6(n+1)) (Gram
    // matrix), A = M^-1 alpha (n+1) tridiag(1, -2, 1), B = M^-1 b, Q = c'c,
    // R = 1, with b_i, c_i the integrals of the i-th hat function over
    // [0.2, 0.3], at the collection's default order n = 100. Invariants
    // only.
    let n = 100;
    let np1 = (n + 1) as f64;
    let alpha = 0.01;
    let tri = |d: f64, o: f64| {
        Mat::from_fn(n, n, |i, j| {
            if i == j {
                d
            } else if i + 1 == j || j + 1 == i {
                o
            } else {
                0.0
            }
        })
    };
    let gram = &tri(4.0, 1.0) * (1.0 / (6.0 * np1));
    let stiff = &tri(-2.0, 1.0) * (alpha * np1);
    let hat = |i: usize, lo: f64, hi: f64| -> f64 {
        // integral over [lo, hi] of the hat function centred at i/(n+1)
        let fi = i as f64;
        let b1 = ((fi - 1.0) / np1).max(lo);
        let b2 = ((fi + 1.0) / np1).min(hi);
        if b1 >= b2 {
            return 0.0;
        }
        let mut v = b2 - b1;
        let t1 = b2.min(fi / np1);
        if b1 < t1 {
            v += np1 * (t1 * t1 - b1 * b1) / 2.0 + fi * (b1 - t1);
        }
        let t2 = b1.max(fi / np1);
        if t2 < b2 {
            v -= np1 * (b2 * b2 - t2 * t2) / 2.0 + fi * (t2 - b2);
        }
        v
    };
    let bvec = Mat::from_fn(n, 1, |i, _| hat(i + 1, 0.2, 0.3));
    let c = Mat::from_fn(1, n, |_, j| hat(j + 1, 0.2, 0.3));
    let lu = gram.partial_piv_lu();
    let a = lu.solve(&stiff);
    let b = lu.solve(&bvec);
    let q = c.transpose() * &c;
    care_checked("CAREX 18", &a, &b, &q, &eye(1));
}

#[test]
fn carex_19_coupled_springs() {
    // CAREX 19 [4.3] (Hench et al. 1995: coupled springs, dashpots and
    // masses) with l masses (n = 2l), mu = 4, delta = 4, kappa = 1 (the
    // collection's defaults): A = [0 I; -kappa/mu T, -delta/mu I] with T the
    // path-graph Laplacian, B = [0; e_1/mu, -e_l/mu], Q = I, R = I, at the
    // collection's default l = 30 (n = 60). Invariants only.
    let l = 30;
    let (mu, delta, kappa) = (4.0, 4.0, 1.0);
    let n = 2 * l;
    let mut a = zeros(n, n);
    for i in 0..l {
        a[(i, l + i)] = 1.0;
        a[(l + i, l + i)] = -delta / mu;
        let deg = if i == 0 || i == l - 1 { 1.0 } else { 2.0 };
        a[(l + i, i)] = -kappa / mu * deg;
        if i > 0 {
            a[(l + i, i - 1)] = kappa / mu;
        }
        if i + 1 < l {
            a[(l + i, i + 1)] = kappa / mu;
        }
    }
    let mut b = zeros(n, 2);
    b[(l, 0)] = 1.0 / mu;
    b[(n - 1, 1)] = -1.0 / mu;
    care_checked("CAREX 19", &a, &b, &eye(n), &eye(2));
}

// ---------------------------------------------------------------------------
// DAREX (discrete time)

/// DAREX 1 (SPC 95_23; = [2.1] of version 2.0 with r = 1) (Laub 1979,
/// Ex. 2): `A = [4 3; -4.5 -3.5]`, `B = [1; -1]`, `Q = vv'` with `v = [3 2]`,
/// `R = r`. `v'A = v'` and `v'B = 1`, so with the ansatz `X = t vv'`:
/// `A'XA = X`, `B'XB = t`, `B'XA = t v'`, and the DARE reduces to
/// `-t^2/(r + t) + 1 = 0`, i.e. `t = (1 + sqrt(1 + 4r)) / 2` (the
/// collection's exact solution); the closed-loop pole on `v` is `1 - 1/t`,
/// which approaches the unit circle as `r` grows (version 2.0 default
/// `r = 1e6`). The stable mode -0.5 is uncontrollable and unobservable.
#[test]
fn darex_01_uncontrollable_unobservable_mode() {
    let a = from_rows(&[&[4.0, 3.0], &[-4.5, -3.5]]);
    let b = from_rows(&[&[1.0], &[-1.0]]);
    let q = from_rows(&[&[9.0, 6.0], &[6.0, 4.0]]);
    for r in [1.0f64, 1e2, 1e4, 1e6] {
        let tt = (1.0 + (1.0 + 4.0 * r).sqrt()) / 2.0;
        let x = &q * tt;
        dare_exact(&format!("DAREX 1 r={r:e}"), &a, &b, &q, &(&eye(1) * r), &x);
    }
}

#[test]
fn darex_02_ill_conditioned_r() {
    // DAREX 2 (= [2.2] with eps = 1) (Laub 1979, Ex. 3): A = diag(0.9512,
    // 0.9048), B = [4.877 4.877; -1.1895 3.569], R = diag(1/(3 eps), 3 eps),
    // Q = diag(0.005, 0.02); R is increasingly ill conditioned as eps grows
    // (version 2.0 default eps = 1e6, cond R = 9e12). Invariants only.
    let a = diag(&[0.9512, 0.9048]);
    let b = from_rows(&[&[4.877, 4.877], &[-1.1895, 3.569]]);
    let q = diag(&[0.005, 0.02]);
    for eps in [1.0, 1e2, 1e4, 1e6] {
        let r = diag(&[1.0 / (3.0 * eps), 3.0 * eps]);
        dare_checked(&format!("DAREX 2 eps={eps:e}"), &a, &b, &q, &r, None);
    }
}

#[test]
fn darex_03_and_04_singular_r_are_refused() {
    // DAREX 3 [1.1] (Van Dooren 1981, Ex. II) has R = 0, and DAREX 4 [1.2]
    // (Ionescu/Weiss 1992) has the singular R = [9 3; 3 1] (and an indefinite
    // Q). Both need the extended-pencil formulation; our solver requires
    // R > 0 and must refuse them with RNotPositiveDefinite.
    let a3 = from_rows(&[&[2.0, -1.0], &[1.0, 0.0]]);
    let b3 = from_rows(&[&[1.0], &[0.0]]);
    let q3 = diag(&[0.0, 1.0]);
    let err = refused(TimeDomain::Discrete, &a3, &b3, &q3, &zeros(1, 1), None);
    println!("DAREX 3: {err}");
    assert!(
        matches!(err, RiccatiError::RNotPositiveDefinite { .. }),
        "{err:?}"
    );

    let a4 = from_rows(&[&[0.0, 1.0], &[0.0, -1.0]]);
    let b4 = from_rows(&[&[1.0, 0.0], &[2.0, 1.0]]);
    let r4 = from_rows(&[&[9.0, 3.0], &[3.0, 1.0]]);
    let d = -4.0 / 11.0;
    let q4 = from_rows(&[&[d, d], &[d, 7.0 / 11.0]]);
    let s4 = from_rows(&[&[3.0, 1.0], &[-1.0, 7.0]]);
    let err = refused(TimeDomain::Discrete, &a4, &b4, &q4, &r4, Some(&s4));
    println!("DAREX 4: {err}");
    assert!(
        matches!(err, RiccatiError::RNotPositiveDefinite { .. }),
        "{err:?}"
    );
}

#[test]
fn darex_05_controllable_no_negative_solution() {
    // DAREX 5 [1.3] (Jonckheere 1981): A = [0 1; 0 0], B = [0; 1], R = 1,
    // Q = [1 2; 2 4]. Exact X = [1 2; 2 2+sqrt 5] from the collection.
    let a = from_rows(&[&[0.0, 1.0], &[0.0, 0.0]]);
    let b = from_rows(&[&[0.0], &[1.0]]);
    let q = from_rows(&[&[1.0, 2.0], &[2.0, 4.0]]);
    let x = from_rows(&[&[1.0, 2.0], &[2.0, 2.0 + 5f64.sqrt()]]);
    dare_exact("DAREX 5", &a, &b, &q, &eye(1), &x);
}

#[test]
fn darex_06_satellite() {
    // DAREX 6 [1.5] (Ackerson/Fu 1970: satellite control), n = 4, m = 2,
    // R = I; A = 0.998 I plus two small rotations (eigenvalues just inside
    // the unit circle). Invariants only.
    let mut a = &eye(4) * 0.998;
    a[(0, 1)] = 0.067;
    a[(1, 0)] = -0.067;
    a[(2, 3)] = 0.153;
    a[(3, 2)] = -0.153;
    let b = from_rows(&[
        &[0.0033, 0.02],
        &[0.1, -0.0007],
        &[0.04, 0.0073],
        &[-0.0028, 0.1],
    ]);
    let q = from_rows(&[
        &[1.87, 0.0, 0.0, -0.244],
        &[0.0, 0.744, 0.205, 0.0],
        &[0.0, 0.205, 0.589, 0.0],
        &[-0.244, 0.0, 0.0, 1.048],
    ]);
    dare_checked("DAREX 6", &a, &b, &q, &eye(2), None);
}

#[test]
fn darex_07_slow_and_fast_modes() {
    // DAREX 7 [1.6] (Litkouhi 1983: system with slow and fast modes), n = 4,
    // m = 2, R = I, Q = 0.01 I. Invariants only.
    let a = from_rows(&[
        &[0.98475, -0.079903, 0.0009054, -0.0010765],
        &[0.041588, 0.99899, -0.035855, 0.012684],
        &[-0.54662, 0.044916, -0.32991, 0.19318],
        &[2.6624, -0.10045, -0.92455, -0.26325],
    ]);
    let b = from_rows(&[
        &[0.0037112, 0.0007361],
        &[-0.087051, 9.3411e-6],
        &[-1.19844, -4.1378e-4],
        &[-3.1927, 9.2535e-4],
    ]);
    dare_checked("DAREX 7", &a, &b, &(&eye(4) * 0.01), &eye(2), None);
}

#[test]
fn darex_08_lu_lin() {
    // DAREX 8 [1.7] (Lu/Lin 1993, Ex. 4.3), n = m = 4, R = I:
    // B8 = 2I - triu(ones), C8 = triu(ones) + e1 e3' + e2 e4' + 3 e1 e4',
    // Q0 = tridiag(-1, 2, -1) on the first 3 states, Q = C8' Q0 C8,
    // A = B8 L C8 with L lower bidiagonal, diagonal (0.4, 0.6, 0.8, -0.999982).
    // Invariants only.
    let b8 = Mat::from_fn(4, 4, |i, j| match i.cmp(&j) {
        std::cmp::Ordering::Equal => 1.0,
        std::cmp::Ordering::Less => -1.0,
        std::cmp::Ordering::Greater => 0.0,
    });
    let c8 = from_rows(&[
        &[1.0, 1.0, 2.0, 4.0],
        &[0.0, 1.0, 1.0, 2.0],
        &[0.0, 0.0, 1.0, 1.0],
        &[0.0, 0.0, 0.0, 1.0],
    ]);
    let q0 = from_rows(&[
        &[2.0, -1.0, 0.0, 0.0],
        &[-1.0, 2.0, -1.0, 0.0],
        &[0.0, -1.0, 2.0, 0.0],
        &[0.0, 0.0, 0.0, 0.0],
    ]);
    let l = from_rows(&[
        &[0.4, 0.0, 0.0, 0.0],
        &[1.0, 0.6, 0.0, 0.0],
        &[0.0, 1.0, 0.8, 0.0],
        &[0.0, 0.0, 0.0, -0.999982],
    ]);
    let a = &b8 * &l * &c8;
    let q = c8.transpose() * &q0 * &c8;
    dare_checked("DAREX 8", &a, &b8, &q, &eye(4), None);
}

#[test]
fn darex_09_chemical_plant() {
    // DAREX 9 [1.8] (Gajic/Shen 1993, Sec. 2.7.4: chemical plant), n = 5,
    // m = 2, Q = I, R = I. Invariants only.
    let a = &from_rows(&[
        &[95.407, 1.9643, 0.3597, 0.0673, 0.019],
        &[40.849, 41.317, 16.084, 4.4679, 1.1971],
        &[12.217, 26.326, 36.149, 15.93, 12.383],
        &[4.1118, 12.858, 27.209, 21.442, 40.976],
        &[0.1305, 0.5808, 1.875, 3.6162, 94.28],
    ]) * 0.01;
    let b = &from_rows(&[
        &[0.0434, -0.0122],
        &[2.6606, -1.0453],
        &[3.753, -5.51],
        &[3.6076, -6.6],
        &[0.4617, -0.9148],
    ]) * 0.01;
    dare_checked("DAREX 9", &a, &b, &eye(5), &eye(2), None);
}

#[test]
fn darex_10_cross_term() {
    // DAREX 10 [1.9] (Davison/Wang 1974: nonzero S), n = 6, m = 2: two
    // chains of three delays, A = I_2 (x) shift_3, B = [e3 e6], output
    // C = [1 1 0 0 0 0; 0 0 0 1 -1 0], feedthrough D = [1 0; 1 0], and the
    // weights of |y|^2 + |u|^2 with y = Cx + Du: Q = C'C, S = C'D,
    // R = I + D'D. [Q S; S' R] = [C D]'[C D] + diag(0, I) >= 0 by
    // construction. Invariants only.
    let mut a = zeros(6, 6);
    for (i, j) in [(0, 1), (1, 2), (3, 4), (4, 5)] {
        a[(i, j)] = 1.0;
    }
    let mut b = zeros(6, 2);
    b[(2, 0)] = 1.0;
    b[(5, 1)] = 1.0;
    let c = from_rows(&[
        &[1.0, 1.0, 0.0, 0.0, 0.0, 0.0],
        &[0.0, 0.0, 0.0, 1.0, -1.0, 0.0],
    ]);
    let d = from_rows(&[&[1.0, 0.0], &[1.0, 0.0]]);
    let q = c.transpose() * &c;
    let s = c.transpose() * &d;
    let r = eye(2) + d.transpose() * &d;
    dare_checked("DAREX 10", &a, &b, &q, &r, Some(&s));
}

#[test]
fn darex_11_ammonia_reactor() {
    // DAREX 11 [1.10] (Patnaik et al. 1980: tubular ammonia reactor,
    // discretized), n = 9, m = 3, R = I, Q = C' 50 I C with C selecting
    // states 1 and 5. Invariants only.
    let a = &from_rows(&[
        &[
            870.1, 135.0, 11.59, 0.5014, -37.22, 0.3484, 0.0, 4.242, 7.249,
        ],
        &[
            76.55, 897.4, 12.72, 0.5504, -40.16, 0.3743, 0.0, 4.53, 7.499,
        ],
        &[
            -127.2, 357.5, 817.0, 1.455, -102.8, 0.987, 0.0, 11.85, 18.72,
        ],
        &[
            -363.5, 633.9, 74.91, 796.6, -273.5, 2.653, 0.0, 31.72, 48.82,
        ],
        &[
            -960.0, 1645.9, -128.9, -5.597, 71.42, 7.108, 0.0, 84.52, 125.9,
        ],
        &[
            -664.4, 112.96, -88.89, -3.854, 84.47, 13.6, 0.0, 144.3, 101.6,
        ],
        &[
            -410.2, 693.0, -54.71, -2.371, 66.49, 12.49, 0.1063, 99.97, 69.67,
        ],
        &[
            -179.9, 301.7, -23.93, -1.035, 60.59, 22.16, 0.0, 213.9, 35.54,
        ],
        &[
            -345.1, 580.4, -45.96, -1.989, 105.6, 19.86, 0.0, 219.1, 215.2,
        ],
    ]) * 1e-3;
    let b = &from_rows(&[
        &[4.76, -0.5701, -83.68],
        &[0.879, -4.773, -2.73],
        &[1.482, -13.12, 8.876],
        &[3.892, -35.13, 24.8],
        &[10.34, -92.75, 66.8],
        &[7.203, -61.59, 38.34],
        &[4.454, -36.83, 20.29],
        &[1.971, -15.54, 6.937],
        &[3.773, -30.28, 14.69],
    ]) * 1e-4;
    let q = diag(&[50.0, 0.0, 0.0, 0.0, 50.0, 0.0, 0.0, 0.0, 0.0]);
    dare_checked("DAREX 11", &a, &b, &q, &eye(3), None);
}

#[test]
fn darex_12_badly_scaled() {
    // DAREX 12 [2.3]: A = [0 eps; 0 0], B = [0; 1], Q = I, R = 1;
    // increasingly badly scaled as eps -> oo (default 1e6). Exact
    // X = diag(1, 1 + eps^2) from the collection (B'XA = 0, so K = 0 and the
    // DARE reduces to A'XA - X + I = 0).
    for eps in [1.0, 1e2, 1e4, 1e6] {
        let a = from_rows(&[&[0.0, eps], &[0.0, 0.0]]);
        let b = from_rows(&[&[0.0], &[1.0]]);
        let x = diag(&[1.0, 1.0 + eps * eps]);
        dare_exact(
            &format!("DAREX 12 eps={eps:e}"),
            &a,
            &b,
            &eye(2),
            &eye(1),
            &x,
        );
    }
}

#[test]
fn darex_13_petkov_scaling() {
    // DAREX 13 [2.4] (Petkov et al. 1989): U = I - (2/3) 11',
    // A = U diag(0, 1, 3) U, B = I, R = Q = eps I; increasingly bad scaling as
    // eps -> oo (default 1e6). Exact X = eps U diag(1, (1+sqrt 5)/2,
    // (9+sqrt 85)/2) U from the collection: each decoupled mode a satisfies
    // a^2 y - y^2 + 1 = 0 for X = eps y.
    let u = Mat::from_fn(3, 3, |i, j| f64::from(u8::from(i == j)) - 2.0 / 3.0);
    let a = &u * diag(&[0.0, 1.0, 3.0]) * &u;
    for eps in [1.0, 1e2, 1e4, 1e6] {
        let x = &u * diag(&[1.0, (1.0 + 5f64.sqrt()) / 2.0, (9.0 + 85f64.sqrt()) / 2.0]) * &u * eps;
        let w = &eye(3) * eps;
        dare_exact(&format!("DAREX 13 eps={eps:e}"), &a, &eye(3), &w, &w, &x);
    }
}

#[test]
fn darex_14_paper_machine() {
    // DAREX 14 [2.5] (Pappas et al. 1980: process control of a paper
    // machine): alpha = 1 - D/tau, beta = K D / tau,
    // i.e. A[0][0] = alpha and ones on the subdiagonal, B = beta e1,
    // Q = e4 e4', R = r; defaults D = K = 1, r = 0.25, tau = 1e8 (a pole at
    // 1 - 1e-8, almost uncontrollable). Exact X = diag(x, 1, 1, 1) from the
    // collection, where substituting into the DARE leaves the scalar equation
    // beta^2 x^2 - (r (alpha^2 - 1) + beta^2) x - r = 0, written without
    // dividing small numbers as x = dd d / 2 + 1/2 + sqrt((dd d + 1)^2 / 4 + dd)
    // with d = alpha^2 - 1, dd = r / beta^2.
    let (big_d, k, r) = (1.0, 1.0, 0.25);
    for tau in [1e2, 1e4, 1e6, 1e8] {
        let alpha = 1.0 - big_d / tau;
        let beta = k * big_d / tau;
        let mut a = zeros(4, 4);
        a[(0, 0)] = alpha;
        for i in 1..4 {
            a[(i, i - 1)] = 1.0;
        }
        let mut b = zeros(4, 1);
        b[(0, 0)] = beta;
        let q = diag(&[0.0, 0.0, 0.0, 1.0]);
        let d = (alpha + 1.0) * (alpha - 1.0);
        let dd = (r * tau / k / big_d) * tau / k / big_d;
        let x11 = dd * d / 2.0 + 0.5 + (0.25 * (dd * d + 1.0) * (dd * d + 1.0) + dd).sqrt();
        let x = diag(&[x11, 1.0, 1.0, 1.0]);
        dare_exact(
            &format!("DAREX 14 tau={tau:e}"),
            &a,
            &b,
            &q,
            &(&eye(1) * r),
            &x,
        );
    }
}

#[test]
fn darex_15_shift() {
    // DAREX 15 [4.1] (Pappas et al. 1980, Ex. 3): A = shift (ones on the
    // superdiagonal), B = e_n, Q = I, R = r; exact X = diag(1, 2, ..., n)
    // from the collection (B'XA = n e_n'A = 0, so K = 0 and A'XA - X + I =
    // diag(0, 1, ..., n-1) - diag(1, ..., n) + I = 0).
    let shift = |n: usize| {
        let a = Mat::from_fn(n, n, |i, j| f64::from(u8::from(j == i + 1)));
        let b = Mat::from_fn(n, 1, |i, _| f64::from(u8::from(i == n - 1)));
        let x = Mat::from_fn(n, n, |i, j| if i == j { (i + 1) as f64 } else { 0.0 });
        (a, b, x)
    };
    for (n, r) in [(5, 1.0), (12, 1.0), (12, 1e-6), (12, 1e6)] {
        let (a, b, x) = shift(n);
        let name = format!("DAREX 15 n={n} r={r:e}");
        dare_exact(&name, &a, &b, &eye(n), &(&eye(1) * r), &x);
    }
    // The collection's default n = 100, r = 1: the n^2 x n^2 operators of
    // `condition` are too big here, so the bound is the 1e-10 floor.
    let (a, b, x) = shift(100);
    let (sol, _) = dare_checked("DAREX 15 n=100 r=1", &a, &b, &eye(100), &eye(1), None);
    assert_close_to_exact("DAREX 15 n=100 r=1", &sol.p, &x, None);
}
