//! Every refusal of [`gainsched_codegen::design::riccati::solve`] on an
//! ill-posed problem: one test per failure, each checking the error variant,
//! its fields, and the key words of its message. And well-posed problems
//! that look suspicious but must be solved: a strictly unstable, controllable
//! mode that `Q` does not see, which a stabilizing solution still handles
//! (our deliberate choice; see the tests at the end).

use faer::Mat;
use gainsched_codegen::design::riccati::{
    solve, solve_weighted, RiccatiError, RiccatiProblem, RiccatiSolution, Weights,
};
use gainsched_codegen::design::TimeDomain;
use gainsched_codegen::linalg::dense::from_rows;

fn eye(n: usize) -> Mat<f64> {
    Mat::identity(n, n)
}

fn diag(v: &[f64]) -> Mat<f64> {
    Mat::from_fn(v.len(), v.len(), |i, j| if i == j { v[i] } else { 0.0 })
}

fn run(
    domain: TimeDomain,
    a: &Mat<f64>,
    b: &Mat<f64>,
    q: &Mat<f64>,
    r: &Mat<f64>,
    s: Option<&Mat<f64>>,
) -> Result<RiccatiSolution, RiccatiError> {
    let direct = solve(&RiccatiProblem {
        domain,
        a: a.as_ref(),
        b: b.as_ref(),
        q: q.as_ref(),
        r: r.as_ref(),
        s: s.map(|s| s.as_ref()),
    });
    // weights that pass their own checks: the schedule's path (checked
    // once, then solve_weighted) gives the same refusal or the same bits
    if let Ok(w) = Weights::new(q.as_ref(), r.as_ref(), s.map(|s| s.as_ref())) {
        match (&direct, solve_weighted(domain, a.as_ref(), b.as_ref(), &w)) {
            (Ok(x), Ok(y)) => {
                assert_eq!(x.p, y.p);
                assert_eq!(x.k, y.k);
            }
            // by message: a NaN in the error is not equal to itself
            (Err(x), Err(y)) => assert_eq!(x.to_string(), y.to_string()),
            (x, y) => panic!("solve gave {x:?}, solve_weighted {y:?}"),
        }
    }
    direct
}

/// The error of a problem that must be refused, with its message printed.
fn refused(
    domain: TimeDomain,
    a: &Mat<f64>,
    b: &Mat<f64>,
    q: &Mat<f64>,
    r: &Mat<f64>,
    s: Option<&Mat<f64>>,
) -> (RiccatiError, String) {
    match run(domain, a, b, q, r, s) {
        Ok(sol) => panic!(
            "an ill-posed problem was solved: residual {:.3e}, margin {}",
            sol.residual, sol.stability_margin
        ),
        Err(e) => {
            let msg = e.to_string();
            println!("{domain:?}: {msg}");
            (e, msg)
        }
    }
}

fn assert_words(msg: &str, words: &[&str]) {
    for w in words {
        assert!(msg.contains(w), "message {msg:?} lacks {w:?}");
    }
}

/// A well-posed 2-state, 1-input problem to corrupt one entry of.
fn base() -> (Mat<f64>, Mat<f64>, Mat<f64>, Mat<f64>) {
    let a = from_rows(&[&[0.0, 1.0], &[-2.0, -0.5]]);
    let b = from_rows(&[&[0.0], &[1.0]]);
    (a, b, eye(2), eye(1))
}

#[test]
fn well_posed_base_problem_is_solved() {
    // guards the tests below: each changes exactly one thing of this problem
    let (a, b, q, r) = base();
    for domain in [TimeDomain::Continuous, TimeDomain::Discrete] {
        let sol = run(domain, &a, &b, &q, &r, None).expect("base problem");
        assert!(sol.residual <= 1e-10, "{domain:?}: {}", sol.residual);
    }
}

#[test]
fn non_finite_input() {
    let (a, b, q, r) = base();
    let c = TimeDomain::Continuous;

    let mut a_nan = a.clone();
    a_nan[(0, 1)] = f64::NAN;
    let (e, msg) = refused(c, &a_nan, &b, &q, &r, None);
    assert!(
        matches!(e, RiccatiError::NonFinite { matrix: "A", row: 0, col: 1, value } if value.is_nan()),
        "{e:?}"
    );
    assert_words(&msg, &["A[0][1]", "is not finite", "NaN"]);

    let mut b_inf = b.clone();
    b_inf[(1, 0)] = f64::INFINITY;
    let (e, msg) = refused(c, &a, &b_inf, &q, &r, None);
    assert!(
        matches!(e, RiccatiError::NonFinite { matrix: "B", row: 1, col: 0, value } if value == f64::INFINITY),
        "{e:?}"
    );
    assert_words(&msg, &["B[1][0]", "is not finite", "inf"]);

    let mut q_nan = q.clone();
    q_nan[(1, 1)] = f64::NAN;
    let (e, msg) = refused(c, &a, &b, &q_nan, &r, None);
    assert!(
        matches!(
            e,
            RiccatiError::NonFinite {
                matrix: "Q",
                row: 1,
                col: 1,
                ..
            }
        ),
        "{e:?}"
    );
    assert_words(&msg, &["Q[1][1]", "is not finite"]);

    let r_inf = from_rows(&[&[f64::INFINITY]]);
    let (e, msg) = refused(c, &a, &b, &q, &r_inf, None);
    assert!(
        matches!(
            e,
            RiccatiError::NonFinite {
                matrix: "R",
                row: 0,
                col: 0,
                ..
            }
        ),
        "{e:?}"
    );
    assert_words(&msg, &["R[0][0]", "is not finite"]);

    let s = from_rows(&[&[0.0], &[f64::NEG_INFINITY]]);
    let (e, msg) = refused(TimeDomain::Discrete, &a, &b, &q, &r, Some(&s));
    assert!(
        matches!(e, RiccatiError::NonFinite { matrix: "S", row: 1, col: 0, value } if value == f64::NEG_INFINITY),
        "{e:?}"
    );
    assert_words(&msg, &["S[1][0]", "is not finite", "-inf"]);
}

#[test]
fn mismatched_dimensions() {
    let (a, b, q, r) = base();
    let c = TimeDomain::Continuous;

    // A not square
    let a23 = Mat::<f64>::zeros(2, 3);
    let (e, msg) = refused(c, &a23, &b, &q, &r, None);
    assert!(
        matches!(
            e,
            RiccatiError::Dimension {
                matrix: "A",
                rows: 2,
                cols: 3,
                want_rows: 2,
                want_cols: 2,
                ..
            }
        ),
        "{e:?}"
    );
    assert_words(&msg, &["A is 2x3 but must be 2x2", "square"]);

    // B with a row too many
    let b31 = Mat::<f64>::zeros(3, 1);
    let (e, msg) = refused(c, &a, &b31, &q, &r, None);
    assert!(
        matches!(
            e,
            RiccatiError::Dimension {
                matrix: "B",
                rows: 3,
                cols: 1,
                want_rows: 2,
                want_cols: 1,
                ..
            }
        ),
        "{e:?}"
    );
    assert_words(&msg, &["B is 3x1 but must be 2x1", "one row per state"]);

    // Q of the wrong size
    let (e, msg) = refused(c, &a, &b, &eye(3), &r, None);
    assert!(
        matches!(
            e,
            RiccatiError::Dimension {
                matrix: "Q",
                rows: 3,
                cols: 3,
                ..
            }
        ),
        "{e:?}"
    );
    assert_words(&msg, &["Q is 3x3 but must be 2x2"]);

    // R of the wrong size for one input
    let (e, msg) = refused(c, &a, &b, &q, &eye(2), None);
    assert!(
        matches!(
            e,
            RiccatiError::Dimension {
                matrix: "R",
                rows: 2,
                cols: 2,
                ..
            }
        ),
        "{e:?}"
    );
    assert_words(&msg, &["R is 2x2 but must be 1x1", "per input"]);

    // S transposed
    let s12 = Mat::<f64>::zeros(1, 2);
    let (e, msg) = refused(TimeDomain::Discrete, &a, &b, &q, &r, Some(&s12));
    assert!(
        matches!(
            e,
            RiccatiError::Dimension {
                matrix: "S",
                rows: 1,
                cols: 2,
                ..
            }
        ),
        "{e:?}"
    );
    assert_words(&msg, &["S is 1x2 but must be 2x1"]);

    // no input at all
    let b20 = Mat::<f64>::zeros(2, 0);
    let r00 = Mat::<f64>::zeros(0, 0);
    let (e, msg) = refused(c, &a, &b20, &q, &r00, None);
    assert!(
        matches!(
            e,
            RiccatiError::Dimension {
                matrix: "B",
                cols: 0,
                ..
            }
        ),
        "{e:?}"
    );
    assert_words(&msg, &["at least one input"]);
}

#[test]
fn r_not_positive_definite() {
    let (a, _, q, _) = base();
    let b = eye(2);
    for domain in [TimeDomain::Continuous, TimeDomain::Discrete] {
        // indefinite
        let (e, msg) = refused(domain, &a, &b, &q, &diag(&[1.0, -1.0]), None);
        match e {
            RiccatiError::RNotPositiveDefinite { min_eigenvalue } => {
                assert!((min_eigenvalue + 1.0).abs() < 1e-12, "{min_eigenvalue}");
            }
            other => panic!("expected RNotPositiveDefinite, got {other:?}"),
        }
        assert_words(
            &msg,
            &["R is not positive definite", "smallest eigenvalue -1.0"],
        );
        // semidefinite (singular): also refused, R must be invertible
        let (e, msg) = refused(
            domain,
            &a,
            &b,
            &q,
            &from_rows(&[&[1.0, 1.0], &[1.0, 1.0]]),
            None,
        );
        assert!(
            matches!(e, RiccatiError::RNotPositiveDefinite { .. }),
            "{e:?}"
        );
        assert_words(&msg, &["R is not positive definite"]);
    }
}

#[test]
fn q_not_positive_semidefinite() {
    let (a, b, _, r) = base();
    for domain in [TimeDomain::Continuous, TimeDomain::Discrete] {
        let (e, msg) = refused(domain, &a, &b, &diag(&[1.0, -0.5]), &r, None);
        match e {
            RiccatiError::QNotPositiveSemidefinite {
                what,
                min_eigenvalue,
            } => {
                assert_eq!(what, "Q");
                assert!((min_eigenvalue + 0.5).abs() < 1e-12, "{min_eigenvalue}");
            }
            other => panic!("expected QNotPositiveSemidefinite, got {other:?}"),
        }
        assert_words(
            &msg,
            &["Q is not positive semidefinite", "smallest eigenvalue -5.0"],
        );
    }
}

#[test]
fn q_minus_s_r_inv_s_not_positive_semidefinite() {
    // Q = I and R = 1 are fine on their own, but with S = [2; 0] the cost
    // [Q S; S' R] is indefinite: Q - S R^-1 S' = diag(1 - 4, 1).
    let (a, b, q, r) = base();
    let s = from_rows(&[&[2.0], &[0.0]]);
    for domain in [TimeDomain::Continuous, TimeDomain::Discrete] {
        let (e, msg) = refused(domain, &a, &b, &q, &r, Some(&s));
        match e {
            RiccatiError::QNotPositiveSemidefinite {
                what,
                min_eigenvalue,
            } => {
                assert_eq!(what, "Q - S R^-1 S'");
                assert!((min_eigenvalue + 3.0).abs() < 1e-12, "{min_eigenvalue}");
            }
            other => panic!("expected QNotPositiveSemidefinite, got {other:?}"),
        }
        assert_words(
            &msg,
            &["Q - S R^-1 S' is not positive semidefinite", "-3.0"],
        );
    }
}

#[test]
fn not_stabilizable_continuous() {
    // the mode at +1 is not moved by B = [0; 1]
    let a = diag(&[1.0, -1.0]);
    let b = from_rows(&[&[0.0], &[1.0]]);
    let (e, msg) = refused(TimeDomain::Continuous, &a, &b, &eye(2), &eye(1), None);
    match e {
        RiccatiError::NotStabilizable { re, im, where_ } => {
            assert!((re - 1.0).abs() < 1e-12 && im == 0.0, "{re} {im}");
            assert_eq!(where_, "unstable");
        }
        other => panic!("expected NotStabilizable, got {other:?}"),
    }
    assert_words(
        &msg,
        &[
            "(A, B) is not stabilizable",
            "eigenvalue 1",
            "unstable and uncontrollable",
        ],
    );

    // an uncontrollable integrator (eigenvalue 0, on the boundary)
    let a = diag(&[0.0, -1.0]);
    let (e, msg) = refused(TimeDomain::Continuous, &a, &b, &eye(2), &eye(1), None);
    match e {
        RiccatiError::NotStabilizable { re, where_, .. } => {
            assert!(re.abs() < 1e-12, "{re}");
            assert_eq!(where_, "on the stability boundary");
        }
        other => panic!("expected NotStabilizable, got {other:?}"),
    }
    assert_words(
        &msg,
        &[
            "(A, B) is not stabilizable",
            "on the stability boundary and uncontrollable",
        ],
    );
}

#[test]
fn not_stabilizable_discrete() {
    // the mode at 2 is not moved by B = [0; 1]
    let a = diag(&[2.0, 0.5]);
    let b = from_rows(&[&[0.0], &[1.0]]);
    let (e, msg) = refused(TimeDomain::Discrete, &a, &b, &eye(2), &eye(1), None);
    match e {
        RiccatiError::NotStabilizable { re, im, where_ } => {
            assert!((re - 2.0).abs() < 1e-12 && im == 0.0, "{re} {im}");
            assert_eq!(where_, "unstable");
        }
        other => panic!("expected NotStabilizable, got {other:?}"),
    }
    assert_words(
        &msg,
        &[
            "(A, B) is not stabilizable",
            "eigenvalue 2",
            "unstable and uncontrollable",
        ],
    );

    // an uncontrollable mode at -1 (on the unit circle)
    let a = diag(&[-1.0, 0.5]);
    let (e, msg) = refused(TimeDomain::Discrete, &a, &b, &eye(2), &eye(1), None);
    match e {
        RiccatiError::NotStabilizable { re, where_, .. } => {
            assert!((re + 1.0).abs() < 1e-12, "{re}");
            assert_eq!(where_, "on the stability boundary");
        }
        other => panic!("expected NotStabilizable, got {other:?}"),
    }
    assert_words(
        &msg,
        &[
            "(A, B) is not stabilizable",
            "on the stability boundary and uncontrollable",
        ],
    );
}

#[test]
fn not_detectable_on_the_boundary_continuous() {
    // An undamped oscillator (eigenvalues +-i), controllable, with Q = 0 on
    // it: the Hamiltonian has eigenvalues +-i, no stabilizing solution.
    let a = from_rows(&[&[0.0, 1.0], &[-1.0, 0.0]]);
    let b = from_rows(&[&[0.0], &[1.0]]);
    let q = Mat::<f64>::zeros(2, 2);
    let (e, msg) = refused(TimeDomain::Continuous, &a, &b, &q, &eye(1), None);
    match e {
        RiccatiError::NotDetectable { re, im } => {
            assert!(
                re.abs() < 1e-12 && (im.abs() - 1.0).abs() < 1e-12,
                "{re} {im}"
            );
        }
        other => panic!("expected NotDetectable, got {other:?}"),
    }
    assert_words(
        &msg,
        &[
            "(A, Q) is not detectable",
            "on the stability boundary",
            "unobservable through Q",
        ],
    );

    // A controllable integrator chain whose first state, the integrator of
    // the boundary mode, is unweighted: A = [0 1; 0 -1], Q = diag(0, 1).
    let a = from_rows(&[&[0.0, 1.0], &[0.0, -1.0]]);
    let (e, msg) = refused(
        TimeDomain::Continuous,
        &a,
        &b,
        &diag(&[0.0, 1.0]),
        &eye(1),
        None,
    );
    match e {
        RiccatiError::NotDetectable { re, im } => {
            assert!(re.abs() < 1e-12 && im == 0.0, "{re} {im}")
        }
        other => panic!("expected NotDetectable, got {other:?}"),
    }
    assert_words(
        &msg,
        &["(A, Q) is not detectable", "unobservable through Q"],
    );
}

#[test]
fn not_detectable_on_the_boundary_discrete() {
    // a rotation by 0.3 rad (eigenvalues on the unit circle), Q = 0
    let (c, s) = (0.3f64.cos(), 0.3f64.sin());
    let a = from_rows(&[&[c, -s], &[s, c]]);
    let b = from_rows(&[&[0.0], &[1.0]]);
    let q = Mat::<f64>::zeros(2, 2);
    let (e, msg) = refused(TimeDomain::Discrete, &a, &b, &q, &eye(1), None);
    match e {
        RiccatiError::NotDetectable { re, im } => {
            assert!((re.hypot(im) - 1.0).abs() < 1e-12, "{re} {im}");
            assert!((im.abs() - s).abs() < 1e-12, "{re} {im}");
        }
        other => panic!("expected NotDetectable, got {other:?}"),
    }
    assert_words(
        &msg,
        &[
            "(A, Q) is not detectable",
            "on the stability boundary",
            "unobservable through Q",
        ],
    );

    // a discrete integrator (eigenvalue 1) with no weight on it
    let a = from_rows(&[&[1.0, 1.0], &[0.0, 0.5]]);
    let (e, msg) = refused(
        TimeDomain::Discrete,
        &a,
        &b,
        &diag(&[0.0, 1.0]),
        &eye(1),
        None,
    );
    match e {
        RiccatiError::NotDetectable { re, im } => {
            assert!((re - 1.0).abs() < 1e-12 && im == 0.0, "{re} {im}");
        }
        other => panic!("expected NotDetectable, got {other:?}"),
    }
    assert_words(
        &msg,
        &["(A, Q) is not detectable", "unobservable through Q"],
    );
}

#[test]
fn not_symmetric() {
    let (a, b, _, r) = base();
    let q = from_rows(&[&[1.0, 0.25], &[0.0, 1.0]]);
    let (e, msg) = refused(TimeDomain::Continuous, &a, &b, &q, &r, None);
    match e {
        RiccatiError::NotSymmetric {
            matrix,
            row,
            col,
            gap,
        } => {
            assert_eq!((matrix, row, col), ("Q", 0, 1));
            assert!((gap - 0.25).abs() < 1e-15, "{gap}");
        }
        other => panic!("expected NotSymmetric, got {other:?}"),
    }
    assert_words(
        &msg,
        &["Q is not symmetric", "Q[0][1] - Q[1][0] = 2.500e-1"],
    );

    let r2 = from_rows(&[&[2.0, 1.0], &[1.1, 2.0]]);
    let (e, msg) = refused(TimeDomain::Discrete, &a, &eye(2), &eye(2), &r2, None);
    assert!(
        matches!(
            e,
            RiccatiError::NotSymmetric {
                matrix: "R",
                row: 0,
                col: 1,
                ..
            }
        ),
        "{e:?}"
    );
    assert_words(&msg, &["R is not symmetric", "R[0][1] - R[1][0]"]);
}

// Deliberate choice: a strictly unstable mode that `Q` does not see is not a
// detectability failure we refuse. If it is controllable, a stabilizing
// solution exists (it is not the minimal positive semidefinite solution,
// which would leave the mode alone), and that is what `solve` must return.
//
// The doubling iteration alone cannot find it (Q x = 0 and A x = l x give
// H_k x = 0 for every iterate, so it converges to the minimal solution);
// the solver then restarts from the regularized problem Q + delta I and runs
// Newton on the original one, which reaches the stabilizing solution.

/// CARE, `A = diag(1, -1)`, `B = R = I`, `Q = diag(0, 1)`, decoupled:
/// mode 1: `2p - p^2 = 0`, stabilizing root `p = 2` (closed loop -1; the
/// root 0 would leave it at +1); mode 2: `-2p - p^2 + 1 = 0`,
/// `p = sqrt 2 - 1` (closed loop `-sqrt 2`).
#[test]
fn unstable_mode_unobservable_through_q_care() {
    let sol = run(
        TimeDomain::Continuous,
        &diag(&[1.0, -1.0]),
        &eye(2),
        &diag(&[0.0, 1.0]),
        &eye(2),
        None,
    )
    .expect("stabilizing solution exists");
    let want = diag(&[2.0, 2f64.sqrt() - 1.0]);
    let err = (&sol.p - &want).norm_l2() / want.norm_l2();
    println!(
        "CARE: P = {:?}, error {err:.2e}, margin {}",
        sol.p, sol.stability_margin
    );
    assert!(err <= 1e-12, "{err}");
    assert!(
        (sol.stability_margin + 1.0).abs() <= 1e-12,
        "{}",
        sol.stability_margin
    );
    assert!(sol.residual <= 1e-10);
}

/// DARE, `A = diag(2, 0.5)`, `B = R = I`, `Q = diag(0, 1)`, decoupled:
/// mode 1: `a^2 p - p - a^2 p^2/(1 + p) = 0`, stabilizing root
/// `p = a^2 - 1 = 3` (closed loop `a/(1 + p) = 0.5`); mode 2:
/// `p^2 - p/4 - 1 = 0`, `p = (1 + sqrt 65)/8` (closed loop `0.5/(1 + p)`).
#[test]
fn unstable_mode_unobservable_through_q_dare() {
    let sol = run(
        TimeDomain::Discrete,
        &diag(&[2.0, 0.5]),
        &eye(2),
        &diag(&[0.0, 1.0]),
        &eye(2),
        None,
    )
    .expect("stabilizing solution exists");
    let want = diag(&[3.0, (1.0 + 65f64.sqrt()) / 8.0]);
    let err = (&sol.p - &want).norm_l2() / want.norm_l2();
    println!(
        "DARE: P = {:?}, error {err:.2e}, margin {}",
        sol.p, sol.stability_margin
    );
    assert!(err <= 1e-12, "{err}");
    assert!(
        (sol.stability_margin - 0.5).abs() <= 1e-12,
        "{}",
        sol.stability_margin
    );
    assert!(sol.residual <= 1e-10);
}

/// The same with coupling, single input: `A = [1 1; 0 -1]`, `B = [1; 1]`,
/// `Q = diag(0, 1)`: the mode at +1 (eigenvector `e1`, `Q e1 = 0`) is
/// controllable (`w'B = 3/2` for its left eigenvector `w = [1 1/2]`).
/// Reference: invariants only (residual, strictly stable closed loop).
#[test]
fn unstable_mode_unobservable_through_q_coupled() {
    let a = from_rows(&[&[1.0, 1.0], &[0.0, -1.0]]);
    let b = from_rows(&[&[1.0], &[1.0]]);
    let sol = run(
        TimeDomain::Continuous,
        &a,
        &b,
        &diag(&[0.0, 1.0]),
        &eye(1),
        None,
    )
    .expect("stabilizing solution exists");
    println!("coupled: P = {:?}, margin {}", sol.p, sol.stability_margin);
    assert!(sol.residual <= 1e-10, "{}", sol.residual);
    assert!(sol.stability_margin < 0.0, "{}", sol.stability_margin);
}

/// Contrast: an unstable mode that `Q` sees only through the dynamics
/// (`A = [0.5 0; 1 -1]`, `Q = diag(0, 1)`: the +0.5 mode's eigenvector is
/// not in the kernel of `Q`) is detectable and solved.
#[test]
fn unstable_mode_observable_through_coupling_is_solved() {
    let a = from_rows(&[&[0.5, 0.0], &[1.0, -1.0]]);
    let b = from_rows(&[&[1.0], &[1.0]]);
    let sol = run(
        TimeDomain::Continuous,
        &a,
        &b,
        &diag(&[0.0, 1.0]),
        &eye(1),
        None,
    )
    .expect("detectable and stabilizable");
    assert!(sol.residual <= 1e-10, "{}", sol.residual);
    assert!(sol.stability_margin < 0.0, "{}", sol.stability_margin);
}
