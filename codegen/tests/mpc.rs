//! The MPC of the shipped envelope spec (30 deg tilt limit, move blocks)
//! against the plain LQR and against Clarabel, the runtime's guarantees
//! through the host runner, and typed errors for malformed problems and
//! specs.
//!
//! References: the LQR gain comes from our DARE (cross-checked against
//! SciPy in `tests/python/check_scipy.py`); with the DARE solution as
//! terminal cost and the LQR as the loop the MPC corrects, the MPC with no
//! active limit has exactly the LQR's first input (the corrections are
//! zero; `design::mpc::predict`). Clarabel (an interior-point method,
//! independent of the ADMM) is the reference for limited states; the tilt
//! is `acos(cos(phi) cos(theta))`, the cone the octagon is inscribed in.

use gainsched_codegen::design::mpc::predict::{blocked, sample_states, BlockedData, RowKind};
use gainsched_codegen::design::mpc::{self, tune, MpcDesign, MpcError};
use gainsched_codegen::spec::Spec;
use gainsched_runtime::Status;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

fn schedules() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../schedules")
}

fn envelope() -> &'static (Spec, MpcDesign) {
    static D: OnceLock<(Spec, MpcDesign)> = OnceLock::new();
    D.get_or_init(|| {
        let s = Spec::read(&schedules().join("robofly-envelope.toml")).unwrap();
        let d = mpc::design(&s, None).unwrap_or_else(|e| panic!("{e}"));
        (s, d)
    })
}

fn inf_norm(a: &[f64]) -> f64 {
    a.iter().fold(0.0, |m, v| m.max(v.abs()))
}

fn diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).fold(0.0, |m, (x, y)| m.max((x - y).abs()))
}

/// `G u <= h` with the runtime's f32 feasibility tolerance.
fn feasible(d: &MpcDesign, u: &[f64]) -> bool {
    (0..d.h.len()).all(|i| {
        let terms: Vec<f64> = (0..u.len()).map(|j| d.g[(i, j)] * u[j]).collect();
        let gu: f64 = terms.iter().sum();
        let mag: f64 = terms.iter().map(|t| t.abs()).sum();
        gu - d.h[i] <= 1e-5 * (1.0 + d.h[i].abs() + mag)
    })
}

/// The largest predicted tilt (deg) over the block ends of the plan `c`
/// (corrections, `N nu`) from `dx` (reference: the trim): `acos(cos(phi)
/// cos(theta))` of the predicted absolute angles.
fn predicted_tilt(d: &MpcDesign, c: &[f64], dx: &[f64]) -> f64 {
    let q = &d.qp;
    let (phi, theta) = (6, 7);
    let ny = q.ny();
    let at = |state: usize| q.limited.iter().position(|&i| i == state).unwrap();
    let (ip, it) = (at(phi), at(theta));
    let signal = |r: usize| -> f64 {
        (0..q.nv()).map(|j| q.signal_c[(r, j)] * c[j]).sum::<f64>()
            + (0..q.nx).map(|j| q.signal_x[(r, j)] * dx[j]).sum::<f64>()
    };
    (0..q.horizon())
        .map(|b| {
            let p = d.x_trim[phi] + signal(b * ny + ip);
            let t = d.x_trim[theta] + signal(b * ny + it);
            (p.cos() * t.cos()).clamp(-1.0, 1.0).acos().to_degrees()
        })
        .fold(0.0, f64::max)
}

/// States whose whole Clarabel plan keeps 1 % of every row's slack (clearly
/// inactive, so that no rounding can call a limit active).
fn inactive_states(d: &MpcDesign, count: usize) -> Vec<Vec<f64>> {
    let all = sample_states(&d.qp, &d.lqr.p, 8 * count, 11);
    let (a, e) = d.qp.rows();
    let b = d.qp.bounds(&d.x_trim);
    let out: Vec<Vec<f64>> = all
        .into_iter()
        .filter(|dx| {
            let c = d.host_solve(dx).unwrap().c;
            (0..d.qp.nr()).all(|r| {
                let v: f64 = (0..d.qp.nv()).map(|j| a[(r, j)] * c[j]).sum::<f64>()
                    + (0..d.qp.nx).map(|j| e[(r, j)] * dx[j]).sum::<f64>();
                b[r] - v >= 0.01 * b[r]
            })
        })
        .take(count)
        .collect();
    assert_eq!(out.len(), count);
    out
}

#[test]
fn without_active_limits_clarabel_and_admm_give_the_lqr_input() {
    let (_, d) = envelope();
    let run = d.runner().unwrap();
    let mut worst_c: f64 = 0.0;
    let mut worst_a: f64 = 0.0;
    for dx in inactive_states(d, 40) {
        let lqr = d.lqr_input(&dx);
        let host = d.host_solve(&dx).unwrap();
        let u0 = d.first_input(&host);
        let x: Vec<f64> = d.x_trim.iter().zip(&dx).map(|(a, b)| a + b).collect();
        let mut mem = run.memory();
        let a = run.run(&x, &d.x_trim, &mut mem, None);
        assert!(
            !a.solve
                .status
                .intersects(Status::LIMITED | Status::STATE_LIMITED | Status::FALLBACK),
            "{:?} at dx {dx:?}",
            a.solve.status
        );
        worst_c = worst_c.max(diff(&u0, &lqr) / inf_norm(&lqr));
        worst_a = worst_a.max(diff(&a.u0, &lqr) / inf_norm(&lqr));
    }
    eprintln!("inactive: Clarabel vs LQR {worst_c:.3e}, ADMM vs LQR {worst_a:.3e} (relative)");
    assert!(worst_c <= 1e-8, "Clarabel vs LQR: {worst_c:.3e} relative");
    assert!(worst_a <= 1e-4, "ADMM vs LQR: {worst_a:.3e} relative");
}

/// What the ADMM does on 1,000 fresh states of the tuning's kind (a seed
/// the tuning never saw): worst first-input error against Clarabel, how
/// many are beyond the recorded tolerance, how many have an active state
/// limit, the worst excess of the plan's predicted tilt violation over
/// Clarabel's (deg). Asserts on the way that every input satisfies the
/// actuator limits with an ok status.
struct Fresh {
    worst: f64,
    beyond: usize,
    state_active: usize,
    worst_tilt: f64,
}

fn fresh_states() -> &'static Fresh {
    static F: OnceLock<Fresh> = OnceLock::new();
    F.get_or_init(|| {
        let (_, d) = envelope();
        let inp = tune::TuneInput {
            qp: &d.qp,
            p: &d.lqr.p,
            x_trim: &d.x_trim,
            u_trim: &d.u_trim,
            limits: d.limits(),
            precision: d.precision,
            scale: None,
        };
        let (refs, excluded) = tune::samples(&inp, 1000, d.tuning.tolerance, 2026).unwrap();
        assert_eq!(refs.len(), 1000);
        let run = d.runner().unwrap();
        let mut f = Fresh {
            worst: 0.0,
            beyond: 0,
            state_active: 0,
            worst_tilt: 0.0,
        };
        for r in &refs {
            let x: Vec<f64> = d.x_trim.iter().zip(&r.dx).map(|(a, b)| a + b).collect();
            let mut mem = run.memory();
            let a = run.run(&x, &d.x_trim, &mut mem, None);
            assert!(feasible(d, &a.u0), "ADMM input {:?} violates a limit", a.u0);
            assert!(a.solve.status.is_ok(), "{:?}", a.solve.status);
            let e = diff(&a.u0, &r.u0);
            f.worst = f.worst.max(e);
            f.beyond += usize::from(e > d.tuning.tolerance);
            f.state_active += usize::from(r.state_active);
            let host = d.host_solve(&r.dx).unwrap();
            let plan: Vec<f64> = a.plan.concat();
            let violation = |c: &[f64]| (predicted_tilt(d, c, &r.dx) - 30.0).max(0.0);
            f.worst_tilt = f.worst_tilt.max(violation(&plan) - violation(&host.c));
        }
        eprintln!(
            "1000 fresh states ({excluded} candidates left out): {} with an active state limit, \
             worst ADMM error {:.3e} V, {} beyond the tolerance {:.3e} V, worst excess tilt \
             {:.3} deg",
            f.state_active, f.worst, f.beyond, d.tuning.tolerance, f.worst_tilt
        );
        f
    })
}

/// On 1,000 fresh states, at least 30 % with an active state limit: the
/// ADMM's input satisfies the actuator limits (asserted in
/// [`fresh_states`]) and its plan's worst predicted tilt exceeds
/// Clarabel's by at most 0.5 deg (the criteria). The states from
/// which no plan holds the limits (left out of the tuning) still get a
/// feasible, finite input.
#[test]
fn on_1000_fresh_states_admm_keeps_the_limits_and_the_tilt() {
    let (_, d) = envelope();
    let f = fresh_states();
    assert!(
        f.state_active >= 300,
        "only {} with an active state limit",
        f.state_active
    );
    assert!(
        f.worst_tilt <= 0.5,
        "predicted tilt {} deg beyond Clarabel's",
        f.worst_tilt
    );
    let run = d.runner().unwrap();
    for dx in &sample_states(&d.qp, &d.lqr.p, 200, 77) {
        let x: Vec<f64> = d.x_trim.iter().zip(dx).map(|(a, b)| a + b).collect();
        let a = run.run(&x, &d.x_trim, &mut run.memory(), None);
        assert!(feasible(d, &a.u0) && a.u0.iter().all(|v| v.is_finite()));
    }
}

/// The accuracy criterion on the same states: every first input
/// within the recorded tolerance of Clarabel's. Before the polish, 1 of the
/// 1000 (body rates of 77 and 19 rad/s, 12 active rows of 21 variables) was
/// 2.4 V off after 124 iterations.
#[test]
fn on_1000_fresh_states_admm_is_within_the_recorded_tolerance() {
    let (_, d) = envelope();
    let f = fresh_states();
    assert!(
        f.beyond == 0,
        "{} states beyond the recorded tolerance {:.3e} V (worst {:.3e} V)",
        f.beyond,
        d.tuning.tolerance,
        f.worst
    );
}

#[test]
fn warm_start_follows_a_closed_loop_and_keeps_the_limits() {
    let (_, d) = envelope();
    let run = d.runner().unwrap();
    let mut mem = run.memory();
    // a saturating state, then the plant moving along the MPC's prediction
    let dx0 = sample_states(&d.qp, &d.lqr.p, 16, 5).pop().unwrap();
    let mut dx = dx0.clone();
    for _ in 0..20 {
        let x: Vec<f64> = d.x_trim.iter().zip(&dx).map(|(a, b)| a + b).collect();
        let a = run.run(&x, &d.x_trim, &mut mem, None);
        let host = d.host_solve(&dx).unwrap();
        let u_ref = d.first_input(&host);
        assert!(feasible(d, &a.u0));
        assert!(diff(&a.u0, &u_ref) <= d.tuning.tolerance);
        let du: Vec<f64> = a.u0.iter().zip(&d.u_trim).map(|(u, t)| u - t).collect();
        dx = (0..d.qp.nx)
            .map(|i| {
                (0..d.qp.nx).map(|j| d.a_d[(i, j)] * dx[j]).sum::<f64>()
                    + (0..3).map(|j| d.b_d[(i, j)] * du[j]).sum::<f64>()
            })
            .collect();
    }
}

#[test]
fn nan_and_huge_states_give_a_safe_input_and_a_flag() {
    let (_, d) = envelope();
    let run = d.runner().unwrap();
    let mut mem = run.memory();
    let mut x = d.x_trim.clone();
    x[0] = f64::NAN;
    let a = run.run(&x, &d.x_trim, &mut mem, None);
    assert_eq!(
        a.u0,
        d.u_trim
            .iter()
            .map(|v| *v as f32 as f64)
            .collect::<Vec<_>>()
    );
    assert!(a
        .solve
        .status
        .contains(Status::NON_FINITE_STATE | Status::FALLBACK));
    for big in [1e30, -3e38, 1e38] {
        let x: Vec<f64> = d.x_trim.iter().map(|v| v + big).collect();
        let a = run.run(&x, &d.x_trim, &mut mem, None);
        assert!(feasible(d, &a.u0), "{big}: {:?}", a.u0);
        assert!(a.u0.iter().all(|v| v.is_finite()));
    }
}

#[test]
fn tables_are_bit_identical_for_any_thread_count() {
    let (s, d) = envelope();
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| mpc::design(s, None).unwrap());
    let bits = |m: &faer::Mat<f64>| -> Vec<u64> {
        (0..m.nrows())
            .flat_map(|i| (0..m.ncols()).map(move |j| m[(i, j)].to_bits()))
            .collect()
    };
    assert_eq!(bits(&one.admm.kkt_inverse), bits(&d.admm.kkt_inverse));
    assert_eq!(bits(&one.admm.signal_gain), bits(&d.admm.signal_gain));
    assert_eq!(bits(&one.qp.signal_x), bits(&d.qp.signal_x));
    assert_eq!(one.qp.penalty.to_bits(), d.qp.penalty.to_bits());
    assert_eq!(one.tuning, d.tuning);
}

#[test]
fn malformed_problems_get_typed_errors_naming_the_matrix() {
    let (s, d) = envelope();
    let r = faer::Mat::<f64>::identity(3, 3);
    let limits = s.mpc.as_ref().unwrap().state_limits.as_ref();
    let blocks = [8, 8, 16];
    let base = BlockedData {
        a: &d.a_d,
        b: &d.b_d,
        r: &r,
        p: &d.lqr.p,
        k: &d.lqr.k,
        blocks: &blocks,
        g: &d.g,
        h: &d.h,
        u_trim: &d.u_trim,
        x_trim: &d.x_trim,
        state_limits: limits,
        penalty: 1.0,
    };
    let short = faer::Mat::<f64>::identity(9, 9);
    let e = blocked(&BlockedData { p: &short, ..base }).unwrap_err();
    assert!(matches!(e, MpcError::Shape { matrix: "P", .. }), "{e}");
    let mut nan = d.b_d.clone();
    nan[(2, 0)] = f64::NAN;
    let e = blocked(&BlockedData { b: &nan, ..base }).unwrap_err();
    assert_eq!(e, MpcError::NonFinite { matrix: "B_d" });
    let outside = [300.0, 0.0, 0.0];
    let e = blocked(&BlockedData {
        u_trim: &outside,
        ..base
    })
    .unwrap_err();
    assert!(matches!(e, MpcError::TrimInfeasible { .. }), "{e}");
    let tilted: Vec<f64> = d
        .x_trim
        .iter()
        .enumerate()
        .map(|(i, v)| if i == 7 { 0.6 } else { *v })
        .collect();
    let e = blocked(&BlockedData {
        x_trim: &tilted,
        ..base
    })
    .unwrap_err();
    assert!(matches!(e, MpcError::TrimExcluded { .. }), "{e}");
    assert!(e.to_string().contains("(line "), "{e}");
    for bad in [&[][..], &[4, 0, 8][..]] {
        let e = blocked(&BlockedData {
            blocks: bad,
            ..base
        })
        .unwrap_err();
        assert_eq!(e, MpcError::Horizon);
    }
    let q = blocked(&base).unwrap();
    assert_eq!((q.nv(), q.nr()), (9, 3 * 14));
    assert!((0..q.nr()).filter(|&r| q.kind(r) == RowKind::State).count() == 24);
}

/// The envelope spec with its `[mpc]` section replaced by `extra`.
fn spec_error(extra: &str) -> String {
    let text = std::fs::read_to_string(schedules().join("robofly-envelope.toml")).unwrap();
    let base = text.split("\n[mpc]").next().unwrap();
    let text = format!("{base}\n{extra}\n");
    match Spec::parse(Path::new("bad.toml"), &text) {
        Ok(_) => panic!("accepted: {extra}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn bad_mpc_sections_name_file_line_and_column() {
    let e = spec_error("[mpc]\nhorizon = 0");
    assert!(
        e.starts_with("bad.toml:") && e.contains("mpc.horizon = 0"),
        "{e}"
    );
    let e = spec_error("[mpc]\nhorizon = 10\nweird = 1");
    assert!(e.contains("unknown field `weird`"), "{e}");
    let e = spec_error("[mpc]\nhorizon = 10\n[mpc.admm]\nrho = -1");
    assert!(e.contains("mpc.admm.rho"), "{e}");
    let e = spec_error("[mpc]\nhorizon = 10\n[mpc.admm]\nalpha = 2.5");
    assert!(e.contains("mpc.admm.alpha"), "{e}");
    let e = spec_error("[mpc]\nhorizon = 10\n[mpc.admm]\nsigma = 0");
    assert!(e.contains("mpc.admm.sigma = 0: must be > 0"), "{e}");
    let e = spec_error("[mpc]\nhorizon = 10\n[mpc.admm]\nmomentum = 0.1");
    assert!(
        e.contains("unknown field `momentum`"),
        "the former momentum is an unknown key: {e}"
    );
    let e = spec_error("[mpc]\nhorizon = 10\npoint = { w = 1.0 }");
    assert!(e.contains("not a scheduling variable"), "{e}");
    let e = spec_error("[mpc]\nhorizon = 10\npoint = { u = 0.0, theta = 45.0 }");
    assert!(e.contains("outside the grid"), "{e}");
    let e = spec_error("[mpc]\nhorizon = 10\n[mpc.admm]\niterations = \"many\"");
    assert!(e.contains("mpc.admm.iterations"), "{e}");
}

#[test]
fn an_unreachable_tolerance_is_an_error_not_a_silent_table() {
    let text = std::fs::read_to_string(schedules().join("robofly-envelope.toml")).unwrap();
    let text = text
        .replace("tolerance = 0.25", "tolerance = 1e-9\nsamples = 20")
        .replace("max_iterations = 200", "max_iterations = 5");
    assert!(text.contains("tolerance = 1e-9") && text.contains("max_iterations = 5"));
    let s = Spec::parse(Path::new("tight.toml"), &text).unwrap();
    let e = mpc::design(&s, None).unwrap_err();
    assert!(matches!(e, MpcError::Tuning(_)), "{e}");
    assert!(e.to_string().contains("max_iterations = 5"), "{e}");
}
