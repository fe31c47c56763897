//! `InputConstraints::project` against brute-force enumeration of active
//! sets, with feasibility and the variational inequality (the optimality
//! condition of a projection) checked independently.

use gainsched_runtime::{InputConstraints, ProjectionOutcome};

use crate::support::{brute_force_projection, dot, rel_violation, robofly, robofly_g, Rng};

fn to_vecs<const NU: usize, const NC: usize>(
    c: &InputConstraints<f64, NU, NC>,
) -> (Vec<Vec<f64>>, Vec<f64>) {
    (c.g.iter().map(|r| r.to_vec()).collect(), c.h.to_vec())
}

/// Checks one f64 projection; returns its iteration count.
fn check_f64<const NU: usize, const NC: usize>(
    c: &InputConstraints<f64, NU, NC>,
    v: &[f64; NU],
    start: &[f64; NU],
    rng: &mut Rng,
) -> usize {
    let (g, h) = to_vecs(c);
    let mut u = [0.0; NU];
    let pr = c.project(v, start, &mut u);
    assert!(
        matches!(
            pr.outcome,
            ProjectionOutcome::Inside | ProjectionOutcome::Projected
        ),
        "{pr:?} for v {v:?}"
    );
    assert!(pr.iterations <= InputConstraints::<f64, NU, NC>::MAX_ITERATIONS);
    let want = brute_force_projection(&g, &h, v).expect("the polytope is not empty");
    let scale = 1.0 + v.iter().chain(start).fold(0.0f64, |m, x| m.max(x.abs()));
    let err = u
        .iter()
        .zip(&want)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    assert!(
        err <= 1e-8 * scale,
        "v {v:?}: runtime {u:?} vs brute force {want:?}"
    );
    assert!(rel_violation(&g, &h, &u) <= 1e-12, "infeasible {u:?}");
    assert!(c.is_feasible(&u));
    if pr.outcome == ProjectionOutcome::Inside {
        assert_eq!(&u, v);
    }
    // (v - u) . (w - u) <= 0 for every feasible w: probe with points on the
    // segments from the start (feasible) towards random targets.
    for _ in 0..8 {
        let target: Vec<f64> = (0..NU).map(|_| rng.range(-2.0, 2.0) * scale).collect();
        let mut w: Vec<f64> = start
            .iter()
            .zip(&target)
            .map(|(s, t)| s + (t - s))
            .collect();
        for _ in 0..60 {
            if rel_violation(&g, &h, &w) <= 0.0 {
                break;
            }
            w = w
                .iter()
                .zip(start)
                .map(|(a, s)| s + 0.7 * (a - s))
                .collect();
        }
        if rel_violation(&g, &h, &w) > 0.0 {
            continue;
        }
        let vi: f64 = (0..NU).map(|j| (v[j] - u[j]) * (w[j] - u[j])).sum();
        assert!(
            vi <= 1e-9 * scale * scale,
            "variational inequality {vi} at {u:?}"
        );
    }
    pr.iterations
}

#[test]
fn robofly_polytope_matches_brute_force_in_f64() {
    let c = robofly(|x| x);
    let mut rng = Rng(11);
    let start = [129.19, 0.0, 0.0];
    let mut max_it = 0;
    let mut projected = 0;
    for n in 0..2000 {
        let v: [f64; 3] = if n % 3 == 0 {
            // near the degenerate apex (250, 0, 0), where five rows meet
            [
                rng.range(200.0, 600.0),
                rng.range(-20.0, 20.0),
                rng.range(-20.0, 20.0),
            ]
        } else {
            std::array::from_fn(|_| rng.range(-600.0, 600.0))
        };
        let it = check_f64(&c, &v, &start, &mut rng);
        max_it = max_it.max(it);
        projected += usize::from(it > 0);
    }
    for v in [
        [400.0, 0.0, 0.0],
        [250.0, 0.0, 0.0],
        [-50.0, 0.0, 0.0],
        [-50.0, 400.0, 400.0],
        [300.0, 150.0, 0.0],
    ] {
        max_it = max_it.max(check_f64(&c, &v, &start, &mut rng));
    }
    assert!(projected > 1000);
    // 3 inputs, 10 rows: the bound NC + NU = 13 is far from reached
    assert!(max_it <= 3 + 10, "max iterations {max_it}");
    eprintln!("robofly f64: max iterations {max_it}");
}

#[test]
fn robofly_polytope_in_f32_is_feasible_and_close_to_the_f64_projection() {
    let c32 = robofly(|x| x as f32);
    let (g, h) = robofly_g();
    let g: Vec<Vec<f64>> = g.iter().map(|r| r.to_vec()).collect();
    let mut rng = Rng(12);
    let start = [129.19f32, 0.0, 0.0];
    let mut worst = 0.0f64;
    for _ in 0..2000 {
        let v: [f32; 3] = std::array::from_fn(|_| rng.range(-800.0, 800.0) as f32);
        let mut u = [0.0f32; 3];
        let pr = c32.project(&v, &start, &mut u);
        assert!(
            matches!(
                pr.outcome,
                ProjectionOutcome::Inside | ProjectionOutcome::Projected
            ),
            "{pr:?}"
        );
        let u64: Vec<f64> = u.iter().map(|x| f64::from(*x)).collect();
        let v64: Vec<f64> = v.iter().map(|x| f64::from(*x)).collect();
        let want = brute_force_projection(&g, &h, &v64).expect("non-empty");
        let err = u64
            .iter()
            .zip(&want)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        worst = worst.max(err);
        assert!(err <= 1e-3, "v {v:?}: {u:?} vs {want:?}");
        assert!(rel_violation(&g, &h, &u64) <= 1e-5);
        // the brief's form: G u - h <= 1e-4 (1 + |h|) per row
        for (row, hi) in g.iter().zip(&h) {
            assert!(
                dot(row, &u64) - hi <= 1e-4 * (1.0 + hi.abs()),
                "row {row:?} at {u:?}"
            );
        }
    }
    eprintln!("robofly f32: worst distance to the f64 projection {worst:e} V");
}

/// Random polytope with a known interior (or boundary) point `c`: random
/// rows of mixed scale, some duplicated or scaled duplicates, a fraction
/// `tight` of them active at `c`. Above `tight = 0.2` a third of the rows
/// have entries in {-1, 0, 1} (parallel and dependent rows), so `c` is a
/// highly degenerate vertex.
fn random_polytope_tight<const NU: usize, const NC: usize>(
    rng: &mut Rng,
    tight: f64,
) -> (InputConstraints<f64, NU, NC>, [f64; NU]) {
    let c: [f64; NU] = std::array::from_fn(|_| rng.range(-10.0, 10.0));
    let mut g = [[0.0; NU]; NC];
    let mut h = [0.0; NC];
    for i in 0..NC {
        if i > 0 && rng.unit() < 0.1 {
            let j = rng.index(i);
            let f = if rng.unit() < 0.5 {
                1.0
            } else {
                rng.range(0.5, 3.0)
            };
            g[i] = g[j].map(|x| x * f);
            h[i] = h[j] * f;
            continue;
        }
        let s = rng.range(0.1, 10.0);
        g[i] = if tight > 0.2 && rng.unit() < 0.3 {
            std::array::from_fn(|_| (rng.unit() * 3.0).floor() - 1.0)
        } else {
            std::array::from_fn(|_| rng.range(-1.0, 1.0) * s)
        };
        let slack = if rng.unit() < tight {
            0.0
        } else {
            rng.range(0.1, 5.0) * s
        };
        h[i] = dot(&g[i], &c) + slack;
    }
    (InputConstraints { g, h }, c)
}

fn check_random<const NU: usize, const NC: usize>(
    seed: u64,
    polytopes: usize,
    points: usize,
) -> usize {
    check_random_tight::<NU, NC>(seed, polytopes, points, 0.2)
}

fn check_random_tight<const NU: usize, const NC: usize>(
    seed: u64,
    polytopes: usize,
    points: usize,
    tight: f64,
) -> usize {
    let mut rng = Rng(seed);
    let mut max_it = 0;
    for _ in 0..polytopes {
        let (c, start) = random_polytope_tight::<NU, NC>(&mut rng, tight);
        for _ in 0..points {
            let r = rng.range(0.0, 40.0);
            let v: [f64; NU] = std::array::from_fn(|j| start[j] + r * rng.range(-1.0, 1.0));
            max_it = max_it.max(check_f64(&c, &v, &start, &mut rng));
        }
    }
    eprintln!("random NU={NU} NC={NC} tight {tight}: max iterations {max_it}");
    max_it
}

#[test]
fn random_polytopes_match_brute_force() {
    assert!(check_random::<2, 6>(21, 60, 30) <= 2 + 6);
    assert!(check_random::<3, 10>(22, 40, 20) <= 3 + 10);
    assert!(check_random::<4, 12>(23, 15, 10) <= 4 + 12);
    assert!(check_random::<6, 16>(24, 3, 4) <= 6 + 16);
}

#[test]
fn degenerate_vertices_match_brute_force() {
    // Starting at a vertex where most rows are tight takes zero steps, so
    // NC + NU iterations are not always enough; MAX_ITERATIONS is.
    check_random_tight::<2, 8>(26, 60, 20, 0.6);
    check_random_tight::<3, 10>(27, 40, 15, 0.7);
    check_random_tight::<3, 16>(28, 15, 10, 0.8);
    check_random_tight::<6, 12>(29, 3, 4, 0.8);
}

#[test]
fn highly_degenerate_vertices_converge_within_the_limit() {
    // 90% of the rows tight at the start: many zero steps. Checked for
    // convergence and feasibility on many instances, against brute force on
    // a few (which is slow for 6 inputs and 16 rows).
    let mut rng = Rng(30);
    let mut max_it = 0;
    for n in 0..400 {
        let (c, start) = random_polytope_tight::<6, 16>(&mut rng, 0.9);
        for m in 0..8 {
            let v: [f64; 6] = std::array::from_fn(|j| start[j] + rng.range(-30.0, 30.0));
            if n % 100 == 0 && m == 0 {
                max_it = max_it.max(check_f64(&c, &v, &start, &mut rng));
                continue;
            }
            let mut u = [0.0; 6];
            let pr = c.project(&v, &start, &mut u);
            assert!(
                matches!(
                    pr.outcome,
                    ProjectionOutcome::Inside | ProjectionOutcome::Projected
                ),
                "{pr:?}"
            );
            assert!(c.is_feasible(&u));
            max_it = max_it.max(pr.iterations);
        }
    }
    eprintln!(
        "degenerate NU=6 NC=16: max iterations {max_it} of {}",
        InputConstraints::<f64, 6, 16>::MAX_ITERATIONS
    );
}

#[test]
fn random_polytopes_in_f32_stay_feasible() {
    let mut rng = Rng(25);
    for n in 0..200 {
        let tight = if n % 2 == 0 { 0.2 } else { 0.7 };
        let (c, start) = random_polytope_tight::<4, 12>(&mut rng, tight);
        let c32 = InputConstraints {
            g: c.g.map(|r| r.map(|x| x as f32)),
            h: c.h.map(|x| x as f32),
        };
        let (g, h) = (
            c32.g
                .iter()
                .map(|r| r.iter().map(|x| f64::from(*x)).collect::<Vec<_>>())
                .collect::<Vec<_>>(),
            c32.h.iter().map(|x| f64::from(*x)).collect::<Vec<_>>(),
        );
        let s32 = start.map(|x| x as f32);
        for _ in 0..20 {
            let v: [f32; 4] = std::array::from_fn(|j| (start[j] + rng.range(-40.0, 40.0)) as f32);
            let mut u = [0.0f32; 4];
            let pr = c32.project(&v, &s32, &mut u);
            if pr.outcome == ProjectionOutcome::Failed {
                // only allowed when the rounded start is no longer feasible
                assert!(!c32.is_feasible(&s32));
                continue;
            }
            let u64: Vec<f64> = u.iter().map(|x| f64::from(*x)).collect();
            assert!(rel_violation(&g, &h, &u64) <= 1e-5, "{pr:?} {u:?}");
        }
    }
}

#[test]
fn degenerate_and_bad_inputs_are_handled() {
    let c = robofly(|x| x);
    let start = [129.19, 0.0, 0.0];
    let mut u = [0.0; 3];
    // infeasible start: Failed, u = start
    let pr = c.project(&[400.0, 0.0, 0.0], &[300.0, 0.0, 0.0], &mut u);
    assert_eq!(pr.outcome, ProjectionOutcome::Failed);
    assert_eq!(u, [300.0, 0.0, 0.0]);
    // non-finite v
    let pr = c.project(&[f64::NAN, 0.0, 0.0], &start, &mut u);
    assert_eq!(pr.outcome, ProjectionOutcome::Failed);
    assert_eq!(u, start);
    // a start on the boundary, and v straight through the apex
    let mut rng = Rng(31);
    check_f64(&c, &[1000.0, 0.0, 0.0], &[250.0, 0.0, 0.0], &mut rng);
    check_f64(&c, &[1000.0, 1e-9, -1e-9], &[0.0, 0.0, 0.0], &mut rng);
    // all rows identical: the projection onto one half-space
    let same = InputConstraints {
        g: [[1.0, 1.0]; 4],
        h: [1.0; 4],
    };
    check_f64(&same, &[3.0, 2.0], &[0.0, 0.0], &mut rng);
    // zero rows are ignored when 0 <= h
    let zero = InputConstraints {
        g: [[0.0, 0.0], [1.0, 0.0]],
        h: [0.0, 1.0],
    };
    check_f64(&zero, &[3.0, 2.0], &[0.0, 0.0], &mut rng);
    // no rows at all
    let none: InputConstraints<f64, 2, 0> = InputConstraints { g: [], h: [] };
    let pr = none.project(&[1e300, -1e300], &[0.0, 0.0], &mut [0.0; 2]);
    assert_eq!(pr.outcome, ProjectionOutcome::Inside);
    // f32 near its largest value: Failed or feasible, never a non-finite answer
    let c32 = robofly(|x| x as f32);
    for v in [[3e38f32, -3e38, 3e38], [1e30, 0.0, 0.0], [-1e20, 1e20, 0.0]] {
        let mut u = [0.0f32; 3];
        let pr = c32.project(&v, &[129.19, 0.0, 0.0], &mut u);
        assert!(u.iter().all(|x| x.is_finite()));
        assert!(c32.is_feasible(&u), "{pr:?} {u:?}");
    }
}

#[test]
fn far_outside_points_are_projected_in_f32() {
    // |v| >> the polytope: the dual method's u = v - G_W^T lambda cancels
    // in f32 and its answer fails the final check; the primal fallback,
    // started from the feasible trim, still returns the projection. The
    // reference is the f64 projection (the brute force's tolerances scale
    // with |v| and are too loose here), checked for its KKT conditions.
    let c32 = robofly(|x| x as f32);
    let c64 = robofly(|x| x);
    let (g, h) = robofly_g();
    let g: Vec<Vec<f64>> = g.iter().map(|r| r.to_vec()).collect();
    for v in [[1e12f32, -1e12, 3e11], [-1e9, 2e9, -5e8], [3e7, 1e3, -2e7]] {
        let mut u = [0.0f32; 3];
        let pr = c32.project(&v, &[129.19, 0.0, 0.0], &mut u);
        assert_eq!(pr.outcome, ProjectionOutcome::Projected, "{v:?}");
        assert!(c32.is_feasible(&u));
        let v64 = v.map(f64::from);
        let mut want = [0.0f64; 3];
        let pr = c64.project(&v64, &[129.19, 0.0, 0.0], &mut want);
        assert_eq!(pr.outcome, ProjectionOutcome::Projected);
        assert!(rel_violation(&g, &h, &want) <= 1e-12);
        let err = u
            .iter()
            .zip(&want)
            .fold(0.0f64, |m, (a, b)| m.max((f64::from(*a) - b).abs()));
        assert!(err <= 1e-3, "{v:?}: {u:?} vs {want:?}");
    }
}
