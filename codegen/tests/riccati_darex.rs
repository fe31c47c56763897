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
//! This file: the discrete-time examples (DAREX); the helpers are in
//! `blm/mod.rs`, the continuous-time examples in `carex.rs`.

mod blm;
use blm::*;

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
