//! Seeded random stabilizable LQR problems, continuous and discrete, with and
//! without a cross term, for sizes up to `n = 30`, `m = 6`.
//!
//! Each problem is solved by [`gainsched_codegen::design::riccati::solve`]
//! and checked for
//!
//! * relative residual `<= 1e-10`, both as reported and as recomputed here
//!   with faer's own products (the solver uses its deterministic kernels);
//! * a strictly stable closed loop `A - BK` (eigenvalues recomputed here);
//! * agreement of `K` with an independent second method to `<= 1e-8`
//!   (relative, Frobenius): the classic eigenvector method (MacFarlane 1963,
//!   Potter 1966). The stable invariant subspace `[U1; U2]` of the
//!   Hamiltonian matrix `[A~, -G; -H, -A~']` (CARE) or of the symplectic
//!   matrix `[A~ + G A~^-T H, -G A~^-T; -A~^-T H, A~^-T]` (DARE, `A~`
//!   invertible) is taken from faer's complex eigendecomposition, and
//!   `X = Re(U2 U1^-1)` is solved in complex arithmetic; here
//!   `A~ = A - B R^-1 S'`, `G = B R^-1 B'`, `H = Q - S R^-1 S'`.
//!
//! Each is also solved through [`gainsched_codegen::design::riccati::Weights`]
//! and `solve_weighted` (the gain schedule's path, weights checked once),
//! which must return the same bits.
//!
//! The data come from a SplitMix64 generator (Steele, Lea, Flood 2014) and
//! Box-Muller normals, with moderately scaled entries: `A~` has entries
//! `N(0, 1/n)` (spectrum roughly in the unit disk), then shifted
//! (continuous) or scaled (discrete) to a prescribed spectral abscissa or
//! radius: unstable (0.3 / 1.2, and 2.0 for one strongly unstable problem)
//! for every problem but one deliberately stable one in each of the
//! `*_without_cross_term` tests; without cross term `A = A~` (its margin is
//! asserted). With a cross term
//! `A = A~ + B R^-1 S'` is not prescribed; how many of those are unstable is
//! printed (all of them, as measured);
//! `B` has `N(0, 1)` entries; the weights are `M M'` plus a multiple of the
//! identity (or a low-rank `C'C` for `Q`). No seed was selected for passing:
//! the seeds are `1, 2, 3, ...` in case order.

use faer::prelude::*;
use faer::{c64, Mat, MatRef};
use gainsched_codegen::design::riccati::{
    solve, solve_weighted, RiccatiProblem, RiccatiSolution, Weights,
};
use gainsched_codegen::design::TimeDomain;

const RESIDUAL_TARGET: f64 = 1e-10;
const AGREEMENT_TARGET: f64 = 1e-8;

/// SplitMix64 (Steele, Lea, Flood, "Fast splittable pseudorandom number
/// generators", OOPSLA 2014).
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in `(0, 1)`.
    fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    /// Standard normal (Box-Muller; the second value is discarded for
    /// simplicity).
    fn normal(&mut self) -> f64 {
        let (u1, u2) = (self.uniform(), self.uniform());
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }

    fn matrix(&mut self, r: usize, c: usize, scale: f64) -> Mat<f64> {
        // filled column by column, in a fixed order
        let mut m = Mat::zeros(r, c);
        for j in 0..c {
            for i in 0..r {
                m[(i, j)] = scale * self.normal();
            }
        }
        m
    }
}

fn fro(m: MatRef<'_, f64>) -> f64 {
    m.norm_l2()
}

fn eye(n: usize) -> Mat<f64> {
    Mat::identity(n, n)
}

fn sym(m: &Mat<f64>) -> Mat<f64> {
    Mat::from_fn(m.nrows(), m.ncols(), |i, j| 0.5 * (m[(i, j)] + m[(j, i)]))
}

/// One random problem.
struct Case {
    domain: TimeDomain,
    n: usize,
    m: usize,
    /// Cross term S, with `[Q S; S' R] >= 0`.
    cross: bool,
    /// Rank of the state weight factor (`Q = C'C`-like), `n` for full rank.
    q_rank: usize,
    /// Prescribed spectral abscissa (continuous) or spectral radius
    /// (discrete) of `A~`: `> 0` / `> 1` makes the open loop unstable.
    open_loop: f64,
}

struct Data {
    a: Mat<f64>,
    b: Mat<f64>,
    q: Mat<f64>,
    r: Mat<f64>,
    s: Option<Mat<f64>>,
}

fn generate(case: &Case, seed: u64) -> Data {
    let (n, m) = (case.n, case.m);
    let mut g = SplitMix64(seed);
    // A~ (the state matrix after removing the cross term): a random matrix
    // with N(0, 1/n) entries (spectrum roughly in the unit disk), shifted
    // (continuous) or scaled (discrete) to the prescribed spectral abscissa
    // or radius.
    let mut at = g.matrix(n, n, 1.0 / (n as f64).sqrt());
    let m0 = spectral_margin(case.domain, &at);
    match case.domain {
        TimeDomain::Continuous => {
            for i in 0..n {
                at[(i, i)] += case.open_loop - m0;
            }
        }
        TimeDomain::Discrete => at = &at * (case.open_loop / m0),
    }
    let b = g.matrix(n, m, 1.0);
    let (q, r, s) = if case.cross {
        // [Q S; S' R] = M M' + diag(0, I/2): positive semidefinite, R >= I/2,
        // and Q - S R^-1 S' >= 0 as a Schur complement; full rank generically.
        let k = n + m;
        let mm = g.matrix(k, k, 1.0 / (k as f64).sqrt());
        let w = &mm * mm.transpose();
        let q = sym(&Mat::from_fn(n, n, |i, j| w[(i, j)]));
        let s = Mat::from_fn(n, m, |i, j| w[(i, n + j)]);
        let r = sym(&Mat::from_fn(m, m, |i, j| {
            w[(n + i, n + j)] + if i == j { 0.5 } else { 0.0 }
        }));
        (q, r, Some(s))
    } else {
        let c = g.matrix(case.q_rank, n, 1.0 / (n as f64).sqrt());
        let q = sym(&(c.transpose() * &c));
        let l = g.matrix(m, m, 1.0 / (m as f64).sqrt());
        let r = sym(&(&l * l.transpose() + eye(m) * 0.5));
        (q, r, None)
    };
    // A = A~ + B R^-1 S', so that A - B R^-1 S' is exactly the A~ drawn above
    // (invertible, as the symplectic method needs).
    let a = match &s {
        Some(s) => &at + &b * r.partial_piv_lu().solve(s.transpose()),
        None => at,
    };
    Data { a, b, q, r, s }
}

/// Solves `M X = Y` in complex arithmetic (faer's LU with partial pivoting).
fn complex_solve(m: MatRef<'_, c64>, y: MatRef<'_, c64>) -> Mat<c64> {
    m.partial_piv_lu().solve(y)
}

/// The eigenvector method: the stabilizing solution `X` from the stable
/// invariant subspace of the Hamiltonian (CARE) or symplectic (DARE) matrix.
fn eigenvector_method(domain: TimeDomain, d: &Data) -> Mat<f64> {
    let n = d.a.nrows();
    let rlu = d.r.partial_piv_lu();
    let g = sym(&(&d.b * rlu.solve(d.b.transpose())));
    let (at, h) = match &d.s {
        Some(s) => (
            &d.a - &d.b * rlu.solve(s.transpose()),
            sym(&(&d.q - s * rlu.solve(s.transpose()))),
        ),
        None => (d.a.clone(), d.q.clone()),
    };
    let z = match domain {
        TimeDomain::Continuous => Mat::from_fn(2 * n, 2 * n, |i, j| match (i < n, j < n) {
            (true, true) => at[(i, j)],
            (true, false) => -g[(i, j - n)],
            (false, true) => -h[(i - n, j)],
            (false, false) => -at[(j - n, i - n)],
        }),
        TimeDomain::Discrete => {
            // A~^-T, then [A~ + G A~^-T H, -G A~^-T; -A~^-T H, A~^-T]
            let ait = at.transpose().to_owned().partial_piv_lu().solve(eye(n));
            let z11 = &at + &g * &ait * &h;
            let z12 = -(&g * &ait);
            let z21 = -(&ait * &h);
            Mat::from_fn(2 * n, 2 * n, |i, j| match (i < n, j < n) {
                (true, true) => z11[(i, j)],
                (true, false) => z12[(i, j - n)],
                (false, true) => z21[(i - n, j)],
                (false, false) => ait[(i - n, j - n)],
            })
        }
    };
    let evd = z
        .eigen()
        .expect("eigendecomposition of the Hamiltonian/symplectic matrix");
    let lambda = evd.S().column_vector();
    let u = evd.U();
    let stable: Vec<usize> = (0..2 * n)
        .filter(|&k| match domain {
            TimeDomain::Continuous => lambda[k].re < 0.0,
            TimeDomain::Discrete => lambda[k].norm() < 1.0,
        })
        .collect();
    assert_eq!(
        stable.len(),
        n,
        "the pencil has eigenvalues on the boundary"
    );
    let u1 = Mat::from_fn(n, n, |i, j| u[(i, stable[j])]);
    let u2 = Mat::from_fn(n, n, |i, j| u[(n + i, stable[j])]);
    // X U1 = U2  <=>  U1' X' = U2'  (plain transposes, no conjugation)
    let xt = complex_solve(u1.transpose(), u2.transpose());
    let xc = xt.transpose();
    let im = (0..n)
        .flat_map(|i| (0..n).map(move |j| (i, j)))
        .fold(0.0f64, |s, (i, j)| s.max(xc[(i, j)].im.abs()));
    let x = Mat::from_fn(n, n, |i, j| xc[(i, j)].re);
    assert!(
        im <= 1e-6 * fro(x.as_ref()),
        "eigenvector method: imaginary part {im:e} is not negligible"
    );
    sym(&x)
}

/// The LQR gain of `x` for the problem `d`.
fn gain(domain: TimeDomain, d: &Data, x: &Mat<f64>) -> Mat<f64> {
    let (n, m) = (d.a.nrows(), d.b.ncols());
    let st = match &d.s {
        Some(s) => s.transpose().to_owned(),
        None => Mat::zeros(m, n),
    };
    match domain {
        TimeDomain::Continuous => d.r.partial_piv_lu().solve(d.b.transpose() * x + st),
        TimeDomain::Discrete => (&d.r + d.b.transpose() * x * &d.b)
            .partial_piv_lu()
            .solve(d.b.transpose() * x * &d.a + st),
    }
}

/// Relative residual of `p`, as defined by the solver (residual over the sum
/// of the Frobenius norms of its terms), computed with faer's products.
fn relative_residual(domain: TimeDomain, d: &Data, p: &Mat<f64>) -> f64 {
    let (n, m) = (d.a.nrows(), d.b.ncols());
    let st = match &d.s {
        Some(s) => s.transpose().to_owned(),
        None => Mat::zeros(m, n),
    };
    match domain {
        TimeDomain::Continuous => {
            let rhs = d.b.transpose() * p + &st;
            let k = d.r.partial_piv_lu().solve(&rhs);
            let atp = d.a.transpose() * p;
            let pa = p * &d.a;
            let quad = rhs.transpose() * &k;
            let res = &atp + &pa - &quad + &d.q;
            fro(res.as_ref())
                / (fro(atp.as_ref()) + fro(pa.as_ref()) + fro(quad.as_ref()) + fro(d.q.as_ref()))
        }
        TimeDomain::Discrete => {
            let lhs = &d.r + d.b.transpose() * p * &d.b;
            let rhs = d.b.transpose() * p * &d.a + &st;
            let k = lhs.partial_piv_lu().solve(&rhs);
            let atpa = d.a.transpose() * p * &d.a;
            let quad = rhs.transpose() * &k;
            let res = &atpa - p - &quad + &d.q;
            fro(res.as_ref())
                / (fro(atpa.as_ref()) + fro(p.as_ref()) + fro(quad.as_ref()) + fro(d.q.as_ref()))
        }
    }
}

fn spectral_margin(domain: TimeDomain, m: &Mat<f64>) -> f64 {
    let eig = m.eigenvalues().expect("eigenvalues");
    match domain {
        TimeDomain::Continuous => eig.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max),
        TimeDomain::Discrete => eig
            .iter()
            .map(|z| z.norm())
            .fold(f64::NEG_INFINITY, f64::max),
    }
}

/// Worst values over a batch, for the report.
#[derive(Default)]
struct Worst {
    residual: f64,
    residual_recomputed: f64,
    agreement: f64,
    margin: f64,
}

fn run(cases: &[Case]) {
    let mut worst = Worst {
        margin: f64::NEG_INFINITY,
        ..Worst::default()
    };
    let mut open_loop_unstable = 0;
    for (idx, case) in cases.iter().enumerate() {
        let seed = idx as u64 + 1;
        let d = generate(case, seed);
        let name = format!(
            "{:?} n={} m={} cross={} rank(Q)={} seed={seed}",
            case.domain, case.n, case.m, case.cross, case.q_rank
        );
        let open = spectral_margin(case.domain, &d.a);
        let unstable = match case.domain {
            TimeDomain::Continuous => open > 0.0,
            TimeDomain::Discrete => open > 1.0,
        };
        open_loop_unstable += usize::from(unstable);
        if !case.cross {
            // A = A~ here, whose margin was prescribed
            assert!(
                (open - case.open_loop).abs() <= 1e-9,
                "{name}: margin {open}"
            );
        }
        let sol: RiccatiSolution = solve(&RiccatiProblem {
            domain: case.domain,
            a: d.a.as_ref(),
            b: d.b.as_ref(),
            q: d.q.as_ref(),
            r: d.r.as_ref(),
            s: d.s.as_ref().map(|s| s.as_ref()),
        })
        .unwrap_or_else(|e| panic!("{name}: solver failed: {e}"));
        // the schedule's path: weights checked once, then solve_weighted;
        // it must give the same bits
        let w = Weights::new(d.q.as_ref(), d.r.as_ref(), d.s.as_ref().map(|s| s.as_ref()))
            .unwrap_or_else(|e| panic!("{name}: weights refused: {e}"));
        let again = solve_weighted(case.domain, d.a.as_ref(), d.b.as_ref(), &w)
            .unwrap_or_else(|e| panic!("{name}: solve_weighted failed: {e}"));
        assert_eq!(again.p, sol.p, "{name}: P of solve_weighted");
        assert_eq!(again.k, sol.k, "{name}: K of solve_weighted");
        assert_eq!(again.residual.to_bits(), sol.residual.to_bits(), "{name}");
        assert_eq!(
            again.closed_loop_eigenvalues, sol.closed_loop_eigenvalues,
            "{name}"
        );
        let res = relative_residual(case.domain, &d, &sol.p);
        let acl = &d.a - &d.b * &sol.k;
        let margin = spectral_margin(case.domain, &acl);
        let x = eigenvector_method(case.domain, &d);
        let k2 = gain(case.domain, &d, &x);
        let agree = fro((&sol.k - &k2).as_ref()) / fro(k2.as_ref());
        println!(
            "{name}: open-loop margin {open:.3} residual {:.2e} (recomputed {res:.2e}) \
             closed-loop margin {margin:.4} |K - K_eig|/|K_eig| {agree:.2e} \
             (eigenvector-method residual {:.2e})",
            sol.residual,
            relative_residual(case.domain, &d, &x)
        );
        assert!(
            sol.residual <= RESIDUAL_TARGET,
            "{name}: reported residual {:.3e}",
            sol.residual
        );
        assert!(
            res <= RESIDUAL_TARGET,
            "{name}: recomputed residual {res:.3e}"
        );
        match case.domain {
            TimeDomain::Continuous => {
                assert!(margin < 0.0, "{name}: closed-loop abscissa {margin}")
            }
            TimeDomain::Discrete => assert!(margin < 1.0, "{name}: closed-loop radius {margin}"),
        }
        assert!(
            agree <= AGREEMENT_TARGET,
            "{name}: K differs from the eigenvector method by {agree:.3e}"
        );
        worst.residual = worst.residual.max(sol.residual);
        worst.residual_recomputed = worst.residual_recomputed.max(res);
        worst.agreement = worst.agreement.max(agree);
        worst.margin = worst.margin.max(margin);
    }
    println!(
        "{open_loop_unstable} of {} problems open-loop unstable; worst: residual {:.2e}, recomputed {:.2e}, agreement {:.2e}, closed-loop margin {:.4}",
        cases.len(),
        worst.residual,
        worst.residual_recomputed,
        worst.agreement,
        worst.margin
    );
}

/// A problem with full-rank `Q` whose `A~` has spectral abscissa 0.3
/// (continuous) or spectral radius 1.2 (discrete): unstable open loop.
fn case(domain: TimeDomain, n: usize, m: usize, cross: bool) -> Case {
    Case {
        domain,
        n,
        m,
        cross,
        q_rank: n,
        open_loop: match domain {
            TimeDomain::Continuous => 0.3,
            TimeDomain::Discrete => 1.2,
        },
    }
}

#[test]
fn random_care_without_cross_term() {
    let c = TimeDomain::Continuous;
    run(&[
        case(c, 1, 1, false),
        case(c, 2, 1, false),
        case(c, 3, 2, false),
        case(c, 5, 2, false),
        case(c, 10, 3, false),
        case(c, 10, 3, false),
        // rank-2 state weight (detectable generically)
        Case {
            q_rank: 2,
            ..case(c, 10, 3, false)
        },
        // strongly unstable, and open-loop stable
        Case {
            open_loop: 2.0,
            ..case(c, 10, 3, false)
        },
        Case {
            open_loop: -0.2,
            ..case(c, 10, 3, false)
        },
        case(c, 20, 4, false),
        case(c, 30, 6, false),
    ]);
}

#[test]
fn random_care_with_cross_term() {
    let c = TimeDomain::Continuous;
    run(&[
        case(c, 2, 1, true),
        case(c, 4, 2, true),
        case(c, 10, 3, true),
        case(c, 10, 3, true),
        case(c, 20, 4, true),
        case(c, 30, 6, true),
    ]);
}

#[test]
fn random_dare_without_cross_term() {
    let d = TimeDomain::Discrete;
    run(&[
        case(d, 1, 1, false),
        case(d, 2, 1, false),
        case(d, 3, 2, false),
        case(d, 5, 2, false),
        case(d, 10, 3, false),
        case(d, 10, 3, false),
        Case {
            q_rank: 2,
            ..case(d, 10, 3, false)
        },
        Case {
            open_loop: 2.0,
            ..case(d, 10, 3, false)
        },
        Case {
            open_loop: 0.9,
            ..case(d, 10, 3, false)
        },
        case(d, 20, 4, false),
        case(d, 30, 6, false),
    ]);
}

#[test]
fn random_dare_with_cross_term() {
    let d = TimeDomain::Discrete;
    run(&[
        case(d, 2, 1, true),
        case(d, 4, 2, true),
        case(d, 10, 3, true),
        case(d, 10, 3, true),
        case(d, 20, 4, true),
        case(d, 30, 6, true),
    ]);
}

/// Assorted sizes, cross term on every other problem.
fn sweep(domain: TimeDomain) -> Vec<Case> {
    [
        (6, 1),
        (7, 3),
        (8, 2),
        (12, 4),
        (15, 5),
        (18, 3),
        (25, 5),
        (30, 6),
    ]
    .iter()
    .enumerate()
    .map(|(i, &(n, m))| case(domain, n, m, i % 2 == 1))
    .collect()
}

#[test]
fn random_care_sweep() {
    run(&sweep(TimeDomain::Continuous));
}

#[test]
fn random_dare_sweep() {
    run(&sweep(TimeDomain::Discrete));
}
