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

//!
//! This file: the continuous-time examples (CAREX); the helpers are in
//! `blm/mod.rs`, the discrete-time examples in `darex.rs`.

mod blm;
use blm::*;
use gainsched_codegen::design::riccati::care;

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
