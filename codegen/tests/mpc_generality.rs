//! The MPC on 30 random linear systems through the library API
//! (`LinearMpc`, `Constraints::input_box`, `StateLimits::boxes`,
//! `AdmmConfig::default()`, `f32` tables): the tuner must accept at least
//! 28, and on every accepted one the target's ADMM (the runtime's code,
//! through the host runner) must stay within the tuning's recorded
//! tolerance of the reference on fresh states, and inside the input limits.
//!
//! Reference: Clarabel (`design::mpc::host::HostSolver`), an interior-point
//! solver independent of the ADMM, at `1e-10`, on the same QP.
//!
//! Systems (deterministic, SplitMix64 from [`SEED`]): 3 to 26 states, 1 to
//! 5 inputs, horizons of 5 to 20 one-tick blocks; `A` a random matrix
//! scaled to a drawn spectral radius (a third open-loop unstable, up to
//! 1.15), `B` random; diagonal `Q`, `R` with random entries; asymmetric
//! input boxes around the trim (the origin); soft asymmetric box limits on
//! a third of the states, sized from the state at which the LQR alone would
//! reach the input limits, so that both kinds of limits bind.
//!
//! Fresh states are drawn as the tuner draws its candidates
//! (`predict::sample_states`: the LQR's predicted trajectory using 5 % to 20
//! times the slack of its worst row) with a seed the tuner never uses. The
//! tolerance holds where the tuning claims it (`design::mpc::tune`): states
//! from which Clarabel's plan holds the state limits and whose multipliers
//! are inside the automatic penalty's margin; the others are only checked
//! for feasible inputs. The share of checked states whose Clarabel solution
//! has an active limit, and the share where it differs from the clipped LQR
//! by more than the tolerance, are printed (`--nocapture`).

use faer::Mat;
use gainsched_codegen::design::certify::eigenvalues;
use gainsched_codegen::design::mpc::host::{HostSolver, HostStatus};
use gainsched_codegen::design::mpc::linear::LinearMpc;
use gainsched_codegen::design::mpc::predict::sample_states;
use gainsched_codegen::design::mpc::tune::VIOLATION_EPS;
use gainsched_codegen::design::mpc::{MpcDesign, PENALTY_MARGIN};
use gainsched_codegen::design::riccati::dare;
use gainsched_codegen::rng::SplitMix;
use gainsched_codegen::spec::{AdmmConfig, Constraints, StateLimits};
use rayon::prelude::*;

/// Seed of the systems.
const SEED: u64 = 0x6765_6e65_7261_6c31;
/// Seed of the fresh states (the tuner's are `tune::TUNING_SEED` and its
/// verification seed).
const FRESH_SEED: u64 = 0x6672_6573_6800_0001;
/// Systems the test command checks (the first 24 of the seed's sequence,
/// to keep CI under its time limit); `MPC_GENERALITY_SYSTEMS=30` runs the
/// 30 of the measurement below.
const SYSTEMS: usize = 24;
/// Least accepted: all but two.
const REFUSED: usize = 2;

fn systems() -> usize {
    std::env::var("MPC_GENERALITY_SYSTEMS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(SYSTEMS)
}
/// Fresh states checked against Clarabel per accepted system.
const FRESH: usize = 100;

/// Uniform in `[lo, hi)`.
fn uniform(rng: &mut SplitMix, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * 0.5 * (rng.symmetric() + 1.0)
}

/// Uniform integer in `lo..=hi`.
fn int(rng: &mut SplitMix, lo: usize, hi: usize) -> usize {
    lo + (rng.next_u64() % (hi - lo + 1) as u64) as usize
}

fn spectral_radius(a: &Mat<f64>) -> f64 {
    eigenvalues(a.as_ref())
        .expect("eigenvalues")
        .iter()
        .map(|(re, im)| re.hypot(*im))
        .fold(0.0, f64::max)
}

/// One random problem and its open-loop spectral radius.
fn system(rng: &mut SplitMix, index: usize) -> (LinearMpc, f64) {
    let nx = int(rng, 3, 26);
    let nu = int(rng, 1, 5.min(nx));
    let horizon = int(rng, 5, 20);
    let raw = Mat::from_fn(nx, nx, |_, _| rng.symmetric());
    let radius = if index.is_multiple_of(3) {
        uniform(rng, 1.01, 1.15)
    } else {
        uniform(rng, 0.5, 0.99)
    };
    let scale = radius / spectral_radius(&raw);
    let a = Mat::from_fn(nx, nx, |i, j| scale * raw[(i, j)]);
    let b = Mat::from_fn(nx, nu, |_, _| rng.symmetric());
    let q = Mat::from_fn(
        nx,
        nx,
        |i, j| if i == j { uniform(rng, 0.5, 2.0) } else { 0.0 },
    );
    let r = Mat::from_fn(
        nu,
        nu,
        |i, j| if i == j { uniform(rng, 0.05, 1.0) } else { 0.0 },
    );
    let lower: Vec<f64> = (0..nu).map(|_| -uniform(rng, 0.2, 1.0)).collect();
    let upper: Vec<f64> = (0..nu).map(|_| uniform(rng, 0.2, 1.0)).collect();
    let constraints = Constraints::input_box(&lower, &upper).expect("input box");
    // a third of the states, limited at 1 to 4 times the deviation at which
    // the LQR alone reaches the nearest input limit
    let lqr = dare(a.as_ref(), b.as_ref(), q.as_ref(), r.as_ref()).expect("stabilizable");
    let mut limited: Vec<usize> = (0..nx).collect();
    for i in (1..nx).rev() {
        limited.swap(i, int(rng, 0, i));
    }
    limited.truncate(nx.div_ceil(3));
    limited.sort_unstable();
    let bounds: Vec<(usize, f64, f64)> = limited
        .iter()
        .map(|&i| {
            let reach = (0..nu)
                .map(|j| {
                    let slack = upper[j].min(-lower[j]);
                    slack / lqr.k[(j, i)].abs().max(1e-12)
                })
                .fold(f64::INFINITY, f64::min);
            (
                i,
                -reach * uniform(rng, 1.0, 4.0),
                reach * uniform(rng, 1.0, 4.0),
            )
        })
        .collect();
    let mut mpc = LinearMpc::new(a, b, q, r, constraints, horizon);
    mpc.state_limits = Some(StateLimits::boxes(nx, &bounds).expect("state boxes"));
    mpc.admm = AdmmConfig::default();
    mpc.label = format!("system {index}");
    (mpc, radius)
}

/// `G u <= h` with the runtime's f32 feasibility tolerance (relative).
fn feasible(d: &MpcDesign, u: &[f64]) -> bool {
    (0..d.h.len()).all(|i| {
        let terms: Vec<f64> = (0..u.len()).map(|j| d.g[(i, j)] * u[j]).collect();
        let mag: f64 = terms.iter().map(|t| t.abs()).sum();
        terms.iter().sum::<f64>() - d.h[i] <= 1e-5 * (1.0 + d.h[i].abs() + mag)
    })
}

fn diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).fold(0.0, |m, (x, y)| m.max((x - y).abs()))
}

/// What the fresh states showed for one accepted system.
#[derive(Default)]
struct Fresh {
    checked: usize,
    active: usize,
    hard: usize,
    left_out: usize,
    worst: f64,
    beyond: usize,
    infeasible: usize,
}

/// One fresh state: `None` when it is outside the tolerance's region
/// (only feasibility counts), else (error, active, hard).
struct Outcome {
    feasible: bool,
    checked: Option<(f64, bool, bool)>,
}

fn fresh(d: &MpcDesign, lower: &[f64], upper: &[f64]) -> Fresh {
    let run = d.runner().expect("runner");
    let host = HostSolver::new(&d.qp);
    let tol = d.tuning.tolerance;
    let mut f = Fresh::default();
    for round in 0..10u64 {
        let states = sample_states(&d.qp, &d.lqr.p, FRESH, FRESH_SEED.wrapping_add(round));
        let outcomes: Vec<Outcome> = states
            .par_iter()
            .map(|dx| {
                let x: Vec<f64> = d.x_trim.iter().zip(dx).map(|(a, b)| a + b).collect();
                let a = run.run(&x, &d.x_trim, &mut run.memory(), None);
                let feasible = feasible(d, &a.u0) && a.u0.iter().all(|v| v.is_finite());
                let sol = host.solve(dx, &d.x_trim).expect("Clarabel");
                let solved = matches!(sol.status, HostStatus::Solved | HostStatus::AlmostSolved);
                assert!(solved, "Clarabel: {}", sol.detail);
                let multiplier = sol.multipliers.iter().fold(0.0f64, |m, v| m.max(*v));
                let beyond = !d.qp.hard
                    && !d.qp.state_h.is_empty()
                    && multiplier > d.qp.penalty / PENALTY_MARGIN;
                if sol.state_violation > VIOLATION_EPS || beyond {
                    return Outcome {
                        feasible,
                        checked: None,
                    };
                }
                let u0: Vec<f64> = (0..d.qp.nu).map(|j| d.u_trim[j] + sol.du0[j]).collect();
                let clipped: Vec<f64> = d
                    .lqr_input(dx)
                    .iter()
                    .enumerate()
                    .map(|(j, v)| v.clamp(lower[j], upper[j]))
                    .collect();
                Outcome {
                    feasible,
                    checked: Some((
                        diff(&a.u0, &u0),
                        !sol.active.is_empty(),
                        diff(&clipped, &u0) > tol,
                    )),
                }
            })
            .collect();
        for o in outcomes {
            f.infeasible += usize::from(!o.feasible);
            match o.checked {
                None => f.left_out += 1,
                Some((e, active, hard)) => {
                    f.checked += 1;
                    f.worst = f.worst.max(e);
                    f.beyond += usize::from(e > tol);
                    f.active += usize::from(active);
                    f.hard += usize::from(hard);
                }
            }
        }
        if f.checked >= FRESH {
            break;
        }
    }
    f
}

/// Measured on 2026-12-25 with `MPC_GENERALITY_SYSTEMS=30`: 30 of 30 accepted, every fresh state within
/// tolerance; 624 s on 2 cores. With the polish before its bounded duals
/// (2026-12-24) system 6 was refused (it did not settle within 200
/// iterations at any rho), and system 15 once held more rows at their bound
/// than it has variables and was 2.4e-3 off on 1 of 173 fresh states. Before the polish released a
/// dependent row by the dual exchange rule, system 26 cycled and was 0.33
/// off on 1 of 194 fresh states.
#[test]
fn the_tuner_accepts_random_systems_and_the_admm_meets_its_tolerance() {
    let mut rng = SplitMix::new(SEED);
    let count = systems();
    let systems: Vec<(LinearMpc, f64)> = (0..count).map(|i| system(&mut rng, i)).collect();
    println!(
        "reference: Clarabel (interior point, 1e-10); target: the runtime's ADMM, f32 tables, \
         AdmmConfig::default()"
    );
    println!(
        "{:>3} {:>3} {:>3} {:>3} {:>6} {:>8} {:>5} {:>9} {:>9} {:>9} {:>7} {:>7} {:>6} {:>5}",
        "#",
        "nx",
        "nu",
        "N",
        "|eig|",
        "rho",
        "iter",
        "tol",
        "tuned",
        "worst",
        "checked",
        "active",
        "hard",
        "left"
    );
    let mut accepted = 0;
    let mut failures = Vec::new();
    let mut problems: Vec<String> = Vec::new();
    for (i, (mpc, radius)) in systems.iter().enumerate() {
        let (nx, nu, n) = (mpc.a_d.nrows(), mpc.b_d.ncols(), mpc.blocks.len());
        let lower: Vec<f64> = (0..nu).map(|j| -mpc.constraints.h[2 * j]).collect();
        let upper: Vec<f64> = (0..nu).map(|j| mpc.constraints.h[2 * j + 1]).collect();
        match mpc.design() {
            Err(e) => {
                println!("{i:>3} {nx:>3} {nu:>3} {n:>3} {radius:>6.3} refused: {e}");
                failures.push(format!("system {i}: {e}"));
            }
            Ok(d) => {
                accepted += 1;
                let t = &d.tuning;
                let f = fresh(&d, &lower, &upper);
                let share = |k: usize| 100.0 * k as f64 / f.checked.max(1) as f64;
                println!(
                    "{i:>3} {nx:>3} {nu:>3} {n:>3} {radius:>6.3} {:>8.3e} {:>5} {:>9.2e} {:>9.2e} \
                     {:>9.2e} {:>7} {:>6.0}% {:>5.0}% {:>5}",
                    t.rho,
                    t.iterations,
                    t.tolerance,
                    t.worst_error,
                    f.worst,
                    f.checked,
                    share(f.active),
                    share(f.hard),
                    f.left_out
                );
                if f.checked < FRESH {
                    problems.push(format!(
                        "system {i}: only {} fresh states checked",
                        f.checked
                    ));
                }
                if f.infeasible > 0 {
                    problems.push(format!(
                        "system {i}: {} inputs outside the limits",
                        f.infeasible
                    ));
                }
                if f.beyond > 0 {
                    problems.push(format!(
                        "system {i}: {} of {} fresh states beyond the tolerance {:.3e} (worst \
                         {:.3e})",
                        f.beyond, f.checked, t.tolerance, f.worst
                    ));
                }
            }
        }
    }
    println!("accepted {accepted} of {count}");
    assert!(
        accepted + REFUSED >= count,
        "the tuner accepted {accepted} of {count}: {failures:#?}"
    );
    assert!(problems.is_empty(), "{problems:#?}");
}

/// The spec parser's `[mpc.admm]` defaults are `AdmmConfig::default()`, and
/// the default tolerance is 0.1 % of the narrowest input range: RoboFly's
/// 250 V range of `A` gives the 0.25 V its spec writes out.
#[test]
fn the_spec_defaults_are_the_library_defaults() {
    use gainsched_codegen::design::mpc::tune::default_tolerance;
    use gainsched_codegen::limits::Limits;
    use gainsched_codegen::spec::Spec;
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../schedules/robofly-envelope.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let at = text
        .find("[mpc.admm]")
        .expect("the envelope has [mpc.admm]");
    let spec = Spec::parse(&path, &text[..at]).unwrap();
    let cfg = spec.mpc.as_ref().unwrap();
    assert_eq!(cfg.admm, AdmmConfig::default());
    let c = &spec.constraints;
    assert_eq!(default_tolerance(Limits { g: &c.g, h: &c.h }), 0.25);
    // an input box: the narrowest range, 0.3 + 0.2
    let b = Constraints::input_box(&[-0.3, -1.0], &[0.2, 4.0]).unwrap();
    assert_eq!(default_tolerance(Limits { g: &b.g, h: &b.h }), 5e-4);
}

/// The box constructors: rows per finite side, typed errors otherwise.
#[test]
fn box_constructors_skip_infinite_sides_and_reject_empty_boxes() {
    use gainsched_codegen::spec::BoxError;
    let c = Constraints::input_box(&[-1.0, f64::NEG_INFINITY], &[2.0, 0.5]).unwrap();
    assert_eq!((c.g.nrows(), c.h.clone()), (3, vec![1.0, 2.0, 0.5]));
    assert_eq!(c.labels, ["u0 >= -1", "u0 <= 2", "u1 <= 0.5"]);
    let free = Constraints::input_box(&[f64::NEG_INFINITY], &[f64::INFINITY]).unwrap();
    assert_eq!(free.h.len(), 0);
    assert!(matches!(
        Constraints::input_box(&[0.0], &[1.0, 2.0]),
        Err(BoxError::Lengths { lower: 1, upper: 2 })
    ));
    for (lo, hi) in [
        (1.0, 1.0),
        (2.0, 1.0),
        (f64::NAN, 1.0),
        (f64::INFINITY, f64::INFINITY),
    ] {
        assert!(matches!(
            Constraints::input_box(&[lo], &[hi]),
            Err(BoxError::Empty { .. })
        ));
    }
    let l = StateLimits::boxes(4, &[(3, -0.5, f64::INFINITY), (1, -1.0, 1.0)]).unwrap();
    assert_eq!(
        (l.rows(), l.involved(), l.hard, l.penalty),
        (3, vec![1, 3], false, None)
    );
    assert_eq!(l.labels, ["x3 >= -0.5", "x1 >= -1", "x1 <= 1"]);
    assert!(matches!(
        StateLimits::boxes(4, &[(4, 0.0, 1.0)]),
        Err(BoxError::Index {
            index: 4,
            states: 4
        })
    ));
    assert!(matches!(
        StateLimits::boxes(4, &[(1, 0.0, 1.0), (1, -1.0, 2.0)]),
        Err(BoxError::Duplicate { .. })
    ));
    assert!(matches!(
        StateLimits::boxes(4, &[(1, f64::NEG_INFINITY, f64::INFINITY)]),
        Err(BoxError::NoRows)
    ));
}

/// `LinearMpc::design` reports malformed problems as typed errors, before
/// any expensive step.
#[test]
fn a_malformed_linear_mpc_is_a_typed_error() {
    use gainsched_codegen::design::mpc::MpcError;
    let boxed = Constraints::input_box(&[-1.0], &[1.0]).unwrap();
    let good = || {
        let a = Mat::from_fn(2, 2, |i, j| [[1.0, 0.1], [0.0, 1.0]][i][j]);
        let b = Mat::from_fn(2, 1, |i, _| [0.005, 0.1][i]);
        LinearMpc::new(
            a,
            b,
            Mat::identity(2, 2),
            Mat::identity(1, 1),
            boxed.clone(),
            5,
        )
    };
    let mut m = good();
    m.blocks.clear();
    assert!(matches!(m.design(), Err(MpcError::Horizon)));
    let mut m = good();
    m.q = Mat::identity(3, 3);
    assert!(matches!(
        m.design(),
        Err(MpcError::Shape { matrix: "Q", .. })
    ));
    let mut m = good();
    m.constraints = Constraints::input_box(&[f64::NEG_INFINITY], &[f64::INFINITY]).unwrap();
    assert!(matches!(m.design(), Err(MpcError::NoInputLimits)));
    let mut m = good();
    m.u_trim = vec![2.0];
    assert!(matches!(
        m.design(),
        Err(MpcError::TrimInfeasible { row: 1 })
    ));
    let mut m = good();
    m.every = 2;
    assert!(matches!(m.design(), Err(MpcError::Settings(_))));
    let mut m = good();
    m.admm.samples = 0;
    assert!(matches!(m.design(), Err(MpcError::Settings(_))));
    // an unstable mode the input cannot reach: no stabilizing DARE solution
    let mut m = good();
    m.a_d = Mat::from_fn(2, 2, |i, j| [[1.2, 0.0], [0.0, 0.5]][i][j]);
    m.b_d = Mat::from_fn(2, 1, |i, _| [0.0, 1.0][i]);
    assert!(matches!(m.design(), Err(MpcError::Design { .. })));
}
