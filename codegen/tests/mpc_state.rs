//! The state-limited MPC on the host: the blocked, pre-stabilized QP
//! (`design::mpc::predict`) and its Clarabel solve with soft state rows
//! (`design::mpc::soft`).
//!
//! References: a tick-by-tick simulation of the linear model (the cost and
//! the predicted signals), the LQR gain of the same DARE (equivalence), the
//! hard QP solved by Clarabel (exactness of the penalty), and the closed
//! form `cos(phi) cos(theta) = cos(30 deg)` of the tilt cone.

use gainsched_codegen::design::mpc::host::HostSolver;
use gainsched_codegen::design::mpc::host::HostStatus;
use gainsched_codegen::design::mpc::predict::{sample_states, RowKind};
use gainsched_codegen::design::mpc::{design, MpcDesign, MpcError};
use gainsched_codegen::spec::Spec;
use std::path::{Path, PathBuf};

fn envelope_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../schedules/robofly-envelope.toml")
}

/// The 30 deg tilt cone as an inscribed octagon in (phi, theta), deg: the
/// vertices lie on `cos(phi) cos(theta) = cos(30 deg)` in the directions
/// `k 45 deg` (checked below).
const TILT: &str = r#"
[mpc.state_limits]
units = { phi = "deg", theta = "deg" }
linear = [{ states = ["phi", "theta"], G = [[0.929354, 0.369189], [0.369189, 0.929354], [-0.369189, 0.929354], [-0.929354, 0.369189], [-0.929354, -0.369189], [-0.369189, -0.929354], [0.369189, -0.929354], [0.929354, -0.369189]], h = [27.88, 27.88, 27.88, 27.88, 27.88, 27.88, 27.88, 27.88] }]
"#;

/// The shipped envelope spec with its `[mpc]` section replaced by `mpc`.
fn envelope_with(mpc: &str) -> Result<Spec, String> {
    let text = std::fs::read_to_string(envelope_path()).map_err(|e| e.to_string())?;
    let at = text.find("[mpc]").ok_or("no [mpc] in the envelope spec")?;
    let text = format!("{}{mpc}", &text[..at]);
    Spec::parse(&envelope_path(), &text).map_err(|e| e.to_string())
}

/// The design with a tilt limit over `blocks`; the target's tuning is
/// cheapened (fewer samples, a loose tolerance): these tests check the QP
/// and Clarabel.
fn tilt_mpc(blocks: &str) -> MpcDesign {
    let spec = envelope_with(&format!("[mpc]\nblocks = {blocks}\n{TILT}{CHEAP}")).unwrap();
    design(&spec, None).unwrap()
}

const CHEAP: &str = "[mpc.admm]\nsamples = 10\ntolerance = 1e3\nstate_tolerance = 1e3\n";

/// The cost `sum x'Qx + du'R du + x_T'P x_T` and the signals, by stepping
/// the linear model tick by tick with `du = -K x + c_j`.
#[test]
fn the_blocked_cost_and_signals_are_the_tick_by_tick_ones() {
    let spec = envelope_with(&format!("[mpc]\nblocks = [1, 3, 4, 9]\n{TILT}{CHEAP}")).unwrap();
    let host = design(&spec, None).unwrap();
    let qp = &host.qp;
    let cfg = spec.mpc.as_ref().unwrap();
    let (a, b) = (&host.a_d, &host.b_d);
    let (nx, nu, nv) = (qp.nx, qp.nu, qp.nv());
    let k = &host.lqr.k;
    let p = &host.lqr.p;
    let mut seed = 7u64;
    let mut rnd = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    for _ in 0..5 {
        let dx0: Vec<f64> = (0..nx).map(|_| 0.01 * rnd()).collect();
        let c: Vec<f64> = (0..nv).map(|_| 2.0 * rnd()).collect();
        // tick by tick
        let mut x = dx0.clone();
        let mut cost = 0.0;
        let mut signals = Vec::new();
        for (j, &m) in qp.blocks.iter().enumerate() {
            for t in 0..m {
                let du: Vec<f64> = (0..nu)
                    .map(|i| c[j * nu + i] - (0..nx).map(|l| k[(i, l)] * x[l]).sum::<f64>())
                    .collect();
                if t == 0 {
                    signals.push(("input", j, du.clone()));
                }
                let quad = |m: &faer::Mat<f64>, v: &[f64]| -> f64 {
                    (0..v.len())
                        .map(|i| v[i] * (0..v.len()).map(|l| m[(i, l)] * v[l]).sum::<f64>())
                        .sum()
                };
                cost += quad(&cfg.q, &x) + quad(&cfg.r, &du);
                x = (0..nx)
                    .map(|i| {
                        (0..nx).map(|l| a[(i, l)] * x[l]).sum::<f64>()
                            + (0..nu).map(|l| b[(i, l)] * du[l]).sum::<f64>()
                    })
                    .collect();
            }
            signals.push(("state", j, qp.limited.iter().map(|&i| x[i]).collect()));
        }
        let xpx: f64 = (0..nx)
            .map(|i| x[i] * (0..nx).map(|l| p[(i, l)] * x[l]).sum::<f64>())
            .sum();
        cost += xpx;
        let x0px0: f64 = (0..nx)
            .map(|i| dx0[i] * (0..nx).map(|l| p[(i, l)] * dx0[l]).sum::<f64>())
            .sum();
        let chc: f64 = (0..nv)
            .map(|i| c[i] * (0..nv).map(|l| qp.h[(i, l)] * c[l]).sum::<f64>())
            .sum();
        let blocked = x0px0 + 0.5 * chc;
        assert!(
            (blocked - cost).abs() <= 1e-9 * cost.abs(),
            "blocked cost {blocked} against the tick-by-tick {cost}"
        );
        // signals: y_j = S_j c + T_j dx0
        let ny = qp.ny();
        for (kind, j, want) in signals {
            let off = if kind == "state" { 0 } else { qp.ns() };
            for (i, w) in want.iter().enumerate() {
                let r = j * ny + off + i;
                let y: f64 = (0..nv).map(|l| qp.signal_c[(r, l)] * c[l]).sum::<f64>()
                    + (0..nx).map(|l| qp.signal_x[(r, l)] * dx0[l]).sum::<f64>();
                assert!(
                    (y - w).abs() <= 1e-9 * (1.0 + w.abs()),
                    "{kind} signal {i} of block {j}: {y} against {w}"
                );
            }
        }
    }
}

/// Without an active limit the solution is `c = 0` and the first input the
/// LQR's `-K dx0`, to 1e-8 relative (the blocks change nothing then).
#[test]
fn without_an_active_limit_the_first_input_is_the_lqr_one() {
    let host = tilt_mpc("[4, 8, 16, 32, 64, 128, 256]");
    let qp = &host.qp;
    let solver = HostSolver::new(qp);
    let states = sample_states(qp, &host.lqr.p, 64, 11);
    let mut checked = 0;
    for dx in &states {
        let sol = solver.solve(dx, &host.x_trim).unwrap();
        assert_eq!(
            sol.status,
            HostStatus::Solved,
            "{} after {} iterations at {dx:?}",
            sol.detail,
            sol.iterations
        );
        if !sol.active.is_empty() {
            continue;
        }
        checked += 1;
        for i in 0..qp.nu {
            let lqr: f64 = -(0..qp.nx).map(|j| host.lqr.k[(i, j)] * dx[j]).sum::<f64>();
            let scale = (0..qp.nu).fold(1e-12f64, |m, a| {
                m.max(
                    (0..qp.nx)
                        .map(|j| host.lqr.k[(a, j)] * dx[j])
                        .sum::<f64>()
                        .abs(),
                )
            });
            assert!(
                (sol.du0[i] - lqr).abs() <= 1e-8 * scale,
                "input {i}: MPC {} against LQR {lqr}",
                sol.du0[i]
            );
        }
    }
    assert!(
        checked >= 10,
        "only {checked} samples without an active limit"
    );
}

/// The soft problem's solution is the hard one wherever the hard problem is
/// feasible (the automatic penalty is above the multipliers there).
#[test]
fn the_soft_solution_is_the_hard_one_where_that_is_feasible() {
    let host = tilt_mpc("[4, 8, 16, 32, 64]");
    let soft = &host.qp;
    assert!(!soft.hard && soft.penalty > 0.0);
    let mut hard = soft.clone();
    hard.hard = true;
    let (s_solver, h_solver) = (HostSolver::new(soft), HostSolver::new(&hard));
    let states = sample_states(soft, &host.lqr.p, 80, 5);
    let (mut state_active, mut beyond) = (0, 0);
    for dx in &states {
        let h = h_solver.solve(dx, &host.x_trim).unwrap();
        let s = s_solver.solve(dx, &host.x_trim).unwrap();
        assert!(matches!(
            s.status,
            HostStatus::Solved | HostStatus::AlmostSolved
        ));
        // the exact penalty's theorem: equal where the hard problem is
        // feasible and its multipliers are below the penalty
        let biggest = h.multipliers.iter().fold(0.0f64, |m, v| m.max(*v));
        if h.status != HostStatus::Solved || biggest >= soft.penalty {
            beyond += usize::from(h.status == HostStatus::Solved);
            continue;
        }
        if h.active.iter().any(|&r| soft.kind(r) == RowKind::State) {
            state_active += 1;
        }
        let scale = 1.0 + h.du0.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for i in 0..soft.nu {
            assert!(
                (s.du0[i] - h.du0[i]).abs() <= 1e-7 * scale,
                "input {i}: soft {} against hard {}",
                s.du0[i],
                h.du0[i]
            );
        }
        assert!(s.state_violation <= 1e-7, "{}", s.state_violation);
    }
    assert!(
        state_active >= 10,
        "only {state_active} samples with an active state row"
    );
    eprintln!("{beyond} feasible samples with a multiplier above the penalty (not compared)");
}

/// The octagon's vertices (intersections of consecutive rows) lie on the
/// 30 deg cone: `cos(phi) cos(theta) = cos(30 deg)` to the rounding of the
/// written rows, and every vertex is inside it.
#[test]
fn the_tilt_octagon_is_inscribed_in_the_30_degree_cone() {
    let spec = envelope_with(&format!("[mpc]\nhorizon = 4\n{TILT}")).unwrap();
    let l = spec.mpc.as_ref().unwrap().state_limits.as_ref().unwrap();
    let (phi, theta) = (6, 7);
    assert_eq!(l.rows(), 8);
    for r in 0..8 {
        let s = (r + 1) % 8;
        let (a1, b1, h1) = (l.g[(r, phi)], l.g[(r, theta)], l.h[r]);
        let (a2, b2, h2) = (l.g[(s, phi)], l.g[(s, theta)], l.h[s]);
        let det = a1 * b2 - a2 * b1;
        let x = (h1 * b2 - h2 * b1) / det;
        let y = (a1 * h2 - a2 * h1) / det;
        let c = x.cos() * y.cos();
        let tilt = c.acos().to_degrees();
        assert!(
            (29.99..=30.0).contains(&tilt),
            "vertex {r}: tilt {tilt} deg"
        );
    }
}

#[test]
fn spec_errors_are_located() {
    let cases = [
        (
            "[mpc]\nhorizon = 4\n[mpc.state_limits]\nbox = { psi = [-1, 1] }\n",
            "unknown state 'psi'",
        ),
        (
            "[mpc]\nhorizon = 4\n[mpc.state_limits]\nbox = { p = [1, 1] }\n",
            "need lower < upper",
        ),
        (
            "[mpc]\nhorizon = 4\nblocks = [1, 2]\n",
            "either horizon",
        ),
        ("[mpc]\nblocks = [2, 2]\nevery = 3\n", "mpc.every = 3"),
        (
            "[mpc]\nhorizon = 4\n[mpc.state_limits]\nunits = { p = \"deg\" }\nbox = { p = [-1, 1] }\n",
            "does not fit 'p'",
        ),
        (
            "[mpc]\nhorizon = 4\n[mpc.state_limits]\nlinear = [{ states = [\"phi\", \"phi\"], G = [[1, 1]], h = [1] }]\n",
            "names 'phi' twice",
        ),
    ];
    for (mpc, want) in cases {
        let e = envelope_with(mpc).unwrap_err();
        assert!(e.contains(want), "{e}");
        assert!(e.contains("robofly-envelope.toml:"), "{e}");
    }
}

/// A limit that excludes the trim at the operating point (hover: theta = 0)
/// fails the design and names the row with its line.
#[test]
fn a_limit_that_excludes_the_trim_is_an_error() {
    let mpc = "[mpc]\nhorizon = 4\n[mpc.state_limits]\nunits = { theta = \"deg\" }\nbox = { theta = [1, 5] }\n";
    let spec = envelope_with(mpc).unwrap();
    let e = design(&spec, None).unwrap_err();
    assert!(matches!(e, MpcError::TrimExcluded { .. }), "{e:?}");
    let msg = e.to_string();
    assert!(msg.contains("theta >= 1 deg (line"), "{msg}");
}
