//! The condensed MPC of the shipped envelope spec against the plain LQR and
//! against Clarabel, the runtime's guarantees through the host runner, and
//! typed errors for malformed problems and specs.
//!
//! References: the LQR gain comes from our DARE (cross-checked against
//! SciPy in `tests/python/check_scipy.py`); by Bellman's principle the MPC
//! with the DARE solution as terminal cost and no active limit has exactly
//! the LQR's first input. Clarabel (an interior-point method, independent of
//! the ADMM) is the reference for constrained states.

use gainsched_codegen::design::mpc::condense::{condense, QpData};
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

/// States whose whole Clarabel plan keeps 1 % of every row's slack (clearly
/// inactive, so that no rounding can call a limit active).
fn inactive_states(d: &MpcDesign, count: usize) -> Vec<Vec<f64>> {
    let all = tune::sample_states(&d.qp, &d.lqr.k, &d.lqr.p, 8 * count, 11);
    let out: Vec<Vec<f64>> = all
        .into_iter()
        .filter(|dx| {
            let du = d.host_solve(dx).unwrap().du;
            (0..d.qp.nz()).all(|r| {
                let cu: f64 = (0..d.qp.nv()).map(|c| d.qp.c[(r, c)] * du[c]).sum();
                cu <= 0.99 * d.qp.upper[r]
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
        let u0: Vec<f64> = (0..3).map(|j| d.u_trim[j] + host.du[j]).collect();
        let x: Vec<f64> = d.x_trim.iter().zip(&dx).map(|(a, b)| a + b).collect();
        let mut mem = run.memory();
        let a = run.run(&x, &d.x_trim, &mut mem, None);
        assert!(
            !a.solve
                .status
                .intersects(Status::LIMITED | Status::FALLBACK),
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

#[test]
fn on_1000_random_states_admm_is_within_the_recorded_tolerance_and_feasible() {
    let (_, d) = envelope();
    // a seed the tuning never saw
    let states = tune::sample_states(&d.qp, &d.lqr.k, &d.lqr.p, 1000, 2026);
    let refs = tune::references(&d.qp, &d.u_trim, &states).unwrap();
    let run = d.runner().unwrap();
    let mut worst: f64 = 0.0;
    let mut saturating = 0;
    for (dx, (u_ref, active)) in states.iter().zip(&refs) {
        let x: Vec<f64> = d.x_trim.iter().zip(dx).map(|(a, b)| a + b).collect();
        let mut mem = run.memory();
        let a = run.run(&x, &d.x_trim, &mut mem, None);
        assert!(feasible(d, &a.u0), "ADMM input {:?} violates a limit", a.u0);
        assert!(
            feasible(d, u_ref),
            "Clarabel input {u_ref:?} violates a limit"
        );
        assert!(a.solve.status.is_ok(), "{:?}", a.solve.status);
        worst = worst.max(diff(&a.u0, u_ref));
        saturating += usize::from(!feasible(d, &d.lqr_input(dx)) && *active);
    }
    eprintln!("1000 states: {saturating} saturating, worst ADMM error {worst:.3e} V");
    assert!(
        saturating >= 300,
        "only {saturating} of 1000 states saturate the LQR input"
    );
    assert!(
        worst <= d.tuning.tolerance,
        "worst ADMM error {worst:.3e} V above the recorded tolerance {:.3e} V",
        d.tuning.tolerance
    );
}

#[test]
fn warm_start_follows_a_closed_loop_and_keeps_the_limits() {
    let (_, d) = envelope();
    let run = d.runner().unwrap();
    let mut mem = run.memory();
    // a saturating state, then the plant moving along the MPC's prediction
    let dx0 = tune::sample_states(&d.qp, &d.lqr.k, &d.lqr.p, 16, 5)
        .pop()
        .unwrap();
    let mut dx = dx0.clone();
    for _ in 0..20 {
        let x: Vec<f64> = d.x_trim.iter().zip(&dx).map(|(a, b)| a + b).collect();
        let a = run.run(&x, &d.x_trim, &mut mem, None);
        let host = d.host_solve(&dx).unwrap();
        let u_ref: Vec<f64> = (0..3).map(|j| d.u_trim[j] + host.du[j]).collect();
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
    assert_eq!(bits(&one.admm.state_gain), bits(&d.admm.state_gain));
    assert_eq!(one.tuning, d.tuning);
}

#[test]
fn malformed_problems_get_typed_errors_naming_the_matrix() {
    let (_, d) = envelope();
    let q = faer::Mat::<f64>::identity(10, 10);
    let r = faer::Mat::<f64>::identity(3, 3);
    let base = QpData {
        a: &d.a_d,
        b: &d.b_d,
        q: &q,
        r: &r,
        p: &d.lqr.p,
        g: &d.g,
        h: &d.h,
        u_trim: &d.u_trim,
    };
    let short = faer::Mat::<f64>::identity(9, 9);
    let e = condense(&QpData { q: &short, ..base }, 10).unwrap_err();
    assert!(matches!(e, MpcError::Shape { matrix: "Q", .. }), "{e}");
    let mut nan = d.b_d.clone();
    nan[(2, 0)] = f64::NAN;
    let e = condense(&QpData { b: &nan, ..base }, 10).unwrap_err();
    assert_eq!(e, MpcError::NonFinite { matrix: "B_d" });
    // no input weight and no state weight: H = 0
    let (zr, zq) = (
        faer::Mat::<f64>::zeros(3, 3),
        faer::Mat::<f64>::zeros(10, 10),
    );
    let e = condense(
        &QpData {
            r: &zr,
            q: &zq,
            p: &zq,
            ..base
        },
        10,
    )
    .unwrap_err();
    assert_eq!(e, MpcError::NotPositiveDefinite);
    let outside = [300.0, 0.0, 0.0];
    let e = condense(
        &QpData {
            u_trim: &outside,
            ..base
        },
        10,
    )
    .unwrap_err();
    assert!(matches!(e, MpcError::TrimInfeasible { .. }), "{e}");
    assert_eq!(condense(&base, 0).unwrap_err(), MpcError::Horizon);
    assert!(condense(&base, 10).is_ok());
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
    let e = spec_error("[mpc]\nhorizon = 10\n[mpc.admm]\nmomentum = 1.0");
    assert!(
        e.contains("mpc.admm.momentum = 1: must be in [0, 1)"),
        "{e}"
    );
    let e = spec_error("[mpc]\nhorizon = 10\n[mpc.admm]\nsigma = 1e-6");
    assert!(
        e.contains("sigma"),
        "the former proximal weight is an unknown key: {e}"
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
    let text = text.replace(
        "tolerance = 0.05",
        "tolerance = 1e-9\nmax_iterations = 5\nsamples = 20",
    );
    assert!(text.contains("tolerance = 1e-9"));
    let s = Spec::parse(Path::new("tight.toml"), &text).unwrap();
    let e = mpc::design(&s, None).unwrap_err();
    assert!(matches!(e, MpcError::Tuning(_)), "{e}");
    assert!(e.to_string().contains("max_iterations = 5"), "{e}");
}

/// The envelope's limits (`A >= 0`, `A ± dA ± Vo <= 250`, `A <= 250`) are
/// recognized as lower bounds plus one coupled row, so the target projects
/// each stage in closed form; limits without that structure are not (and
/// use the exact active-set projection). Reference: the structure of
/// MODEL.md's limits; the closed form itself is checked against the
/// active-set projection inside `recognize_coupled` and in the runtime.
#[test]
fn the_envelope_limits_have_the_closed_form_projection() {
    use gainsched_codegen::limits::recognize_coupled;
    let (_, d) = envelope();
    let c = d.admm.coupled.as_ref().expect("recognized");
    assert_eq!(
        c.reflected,
        [false, true, true],
        "A linear, dA and Vo reflected"
    );
    assert_eq!(c.pieces.len(), 7);
    // a polytope that is not of the form (the generic rows of the runtime's
    // coupled test QP), and a box
    let generic = faer::Mat::from_fn(4, 2, |i, j| {
        [[1.0, 1.0], [1.0, -1.0], [-1.0, 0.3], [-0.2, -1.0]][i][j]
    });
    assert_eq!(recognize_coupled(&generic, &[2.0, 2.0, 1.5, 1.8]), None);
    let boxes = faer::Mat::from_fn(4, 2, |i, j| {
        [[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]][i][j]
    });
    assert_eq!(recognize_coupled(&boxes, &[1.0; 4]), None);
    // the same diamond with one row's bound changed is no longer symmetric
    let rows = &d.admm.stage_rows;
    let mut bounds = d.admm.stage_bounds.clone();
    assert!(recognize_coupled(rows, &bounds).is_some());
    bounds[3] *= 0.9;
    assert_eq!(recognize_coupled(rows, &bounds), None);
}

/// At the envelope's MPC point (hover) `M` does not couple the three
/// inputs, so the runtime multiplies three `N x N` blocks. Reference: the
/// full stage-major `M` of the design; the blocks must hold exactly its
/// entries (input-major), every entry left out must be an exact zero, and a
/// coupled matrix must stay one block.
#[test]
fn the_kkt_inverse_splits_into_exact_input_blocks() {
    use gainsched_codegen::design::mpc::admm::input_blocks;
    let (_, d) = envelope();
    let t = &d.admm;
    let (nu, n) = (d.qp.nu, d.qp.horizon);
    assert_eq!(t.input_blocks, [1, 1, 1]);
    assert_eq!(t.macs_per_iteration(), 3 * n * n);
    let blocks = t.kkt_blocks();
    assert_eq!(blocks.len(), 3 * n * n);
    let mut zeros = 0;
    for r in 0..d.qp.nv() {
        for c in 0..d.qp.nv() {
            let ((kr, jr), (kc, jc)) = ((r / nu, r % nu), (c / nu, c % nu));
            let m = t.kkt_inverse[(r, c)];
            if jr == jc {
                // block jr (side n), row kr in the panel of four rows that
                // starts at 4 (kr / 4), stored column by column
                let (p0, q) = (4 * (kr / 4), kr % 4);
                let rows = 4.min(n - p0);
                let at = jr * n * n + p0 * n + kc * rows + q;
                assert_eq!(blocks[at].to_bits(), m.to_bits(), "({r}, {c})");
            } else {
                assert_eq!(m, 0.0, "M({r}, {c}) couples inputs {jr} and {jc}");
                zeros += 1;
            }
        }
    }
    assert_eq!(zeros, 6 * n * n);
    // the gains' rows in input-major order
    let rows = t.input_major_rows(&t.state_gain);
    assert_eq!(rows[(2 * n + 3, 5)], t.state_gain[(3 * nu + 2, 5)]);
    // one coupling entry (either side) merges the inputs it joins, and
    // blocks stay consecutive: coupling inputs 0 and 2 makes one block
    let mut m = t.kkt_inverse.clone();
    m[(nu + 1, 2 * nu + 2)] = 1e-300;
    assert_eq!(input_blocks(&m, nu), [1, 2]);
    let mut m = t.kkt_inverse.clone();
    m[(2, 4 * nu)] = -1.0;
    assert_eq!(input_blocks(&m, nu), [3]);
}
