//! Shared helpers of the Benner-Laub-Mehrmann benchmark tests (`carex.rs`,
//! `darex.rs`): solving with every invariant checked, condition numbers and
//! forward-error bounds, small matrix constructors.

// Each test binary uses a different subset of these helpers.
#![allow(dead_code)]
pub use faer::linalg::solvers::DenseSolveCore;
pub use faer::prelude::*;
pub use faer::{Mat, MatRef, Side};
pub use gainsched_codegen::design::riccati::{
    solve, RiccatiError, RiccatiProblem, RiccatiSolution,
};
pub use gainsched_codegen::design::TimeDomain;
pub use gainsched_codegen::linalg::dense::from_rows;

/// The accuracy target of the solver: relative residual.
pub const RESIDUAL_TARGET: f64 = 1e-10;

// ---------------------------------------------------------------------------
// helpers

pub fn eye(n: usize) -> Mat<f64> {
    Mat::identity(n, n)
}

pub fn diag(v: &[f64]) -> Mat<f64> {
    Mat::from_fn(v.len(), v.len(), |i, j| if i == j { v[i] } else { 0.0 })
}

pub fn zeros(r: usize, c: usize) -> Mat<f64> {
    Mat::zeros(r, c)
}

pub fn fro(m: MatRef<'_, f64>) -> f64 {
    m.norm_l2()
}

pub fn rel_err(p: MatRef<'_, f64>, x: MatRef<'_, f64>) -> f64 {
    fro((p - x).as_ref()) / fro(x)
}

/// Transposed (`V'`).
pub fn t(m: &Mat<f64>) -> Mat<f64> {
    m.transpose().to_owned()
}

/// What a solved example measured.
#[derive(Debug)]
pub struct Report {
    pub residual: f64,
    pub residual_recomputed: f64,
    pub k_gap: f64,
    pub margin: f64,
    pub asym: f64,
    pub p_min_eig: f64,
    pub p_max_eig: f64,
}

/// Solves and checks every invariant of the stabilizing solution.
pub fn solve_checked(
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

pub fn care_checked(
    name: &str,
    a: &Mat<f64>,
    b: &Mat<f64>,
    q: &Mat<f64>,
    r: &Mat<f64>,
) -> (RiccatiSolution, Report) {
    solve_checked(name, TimeDomain::Continuous, a, b, q, r, None)
}

pub fn dare_checked(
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
pub fn operator(n: usize, f: impl Fn(&Mat<f64>) -> Mat<f64>) -> Mat<f64> {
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

pub fn norm2(m: &Mat<f64>) -> f64 {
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
pub fn condition(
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
pub fn forward_tolerance(kappa: f64) -> f64 {
    RESIDUAL_TARGET.max(100.0 * kappa * f64::EPSILON)
}

/// `kappa = None` where the condition number is not computed: then the bound
/// is the 1e-10 floor alone, which is at most as loose as the kappa-based one.
pub fn assert_close_to_exact(name: &str, p: &Mat<f64>, x: &Mat<f64>, kappa: Option<f64>) {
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
pub fn care_exact(
    name: &str,
    a: &Mat<f64>,
    b: &Mat<f64>,
    q: &Mat<f64>,
    r: &Mat<f64>,
    x: &Mat<f64>,
) {
    let (sol, _) = care_checked(name, a, b, q, r);
    let kappa = condition(TimeDomain::Continuous, a, b, q, r, x);
    assert_close_to_exact(name, &sol.p, x, Some(kappa));
}

/// Solves a DARE, checks the invariants and the error to the exact `x`.
pub fn dare_exact(
    name: &str,
    a: &Mat<f64>,
    b: &Mat<f64>,
    q: &Mat<f64>,
    r: &Mat<f64>,
    x: &Mat<f64>,
) {
    let (sol, _) = dare_checked(name, a, b, q, r, None);
    let kappa = condition(TimeDomain::Discrete, a, b, q, r, x);
    assert_close_to_exact(name, &sol.p, x, Some(kappa));
}

/// The refusal of an example outside the solver's scope.
pub fn refused(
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
