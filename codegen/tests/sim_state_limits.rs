//! The state-limited MPC of the shipped envelope spec flown on the
//! nonlinear plant, by the target's ADMM (f32, the runtime's code) and by
//! Clarabel: the 1 m step where the LQR flips, the same step along a
//! diagonal, and hover, where no limit is active and the MPC must fly
//! exactly like the LQR it corrects.

use gainsched_codegen::sim::flight::Flight;
use gainsched_codegen::sim::plant::idx;
use gainsched_codegen::sim::scenario::{ControllerKind, Reference, Scenario};
use gainsched_codegen::sim::Simulation;
use gainsched_codegen::spec::Spec;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ControllerKind::{HoverLqr, MpcAdmm, MpcClarabel};

fn schedules() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../schedules")
}

fn simulation() -> &'static Simulation {
    static SIM: OnceLock<Simulation> = OnceLock::new();
    SIM.get_or_init(|| {
        let spec = Spec::read(&schedules().join("robofly-envelope.toml")).unwrap();
        Simulation::new(spec, None).unwrap_or_else(|e| panic!("{e}"))
    })
}

fn scenario(name: &str) -> Scenario {
    Scenario::read(&schedules().join(format!("scenarios/{name}.toml")))
        .unwrap_or_else(|e| panic!("{e}"))
}

fn fly(s: &Scenario, k: ControllerKind) -> Flight {
    let f = simulation()
        .fly(s, k, &mut |_| {})
        .unwrap_or_else(|e| panic!("{}: {e}", k.name()));
    let m = &f.metrics;
    eprintln!(
        "{} {}: RMS {:.2} cm, final {:.3} mm, settled {:?} at {:?} s, tilt {:.1} deg",
        s.name,
        k.name(),
        m.rms_position * 100.0,
        m.final_error * 1e3,
        m.settled,
        m.settling_time,
        m.max_tilt_deg
    );
    f
}

/// The criterion: the MPC keeps the tilt at or below 32 deg and
/// settles to 1 cm within 3 s; the hover LQR exceeds 60 deg (it flips).
#[test]
fn the_1m_step_is_flown_within_the_tilt_limit() {
    let s = scenario("step-1m");
    let mpc = fly(&s, ControllerKind::MpcClarabel);
    assert!(
        mpc.metrics.max_tilt_deg <= 32.0,
        "{}",
        mpc.metrics.max_tilt_deg
    );
    assert!(mpc.metrics.settled, "the MPC did not settle");
    let t = mpc.metrics.settling_time.unwrap();
    assert!(t <= 3.0 + 0.1, "settled at {t} s (the step is at 0.1 s)");
    let lqr = fly(&s, ControllerKind::HoverLqr);
    assert!(
        lqr.metrics.max_tilt_deg > 60.0,
        "{}",
        lqr.metrics.max_tilt_deg
    );
}

/// The polygon covers every direction: the same step along the diagonal
/// of the x-y plane stays at or below 33 deg.
#[test]
fn the_diagonal_step_stays_within_the_tilt_limit() {
    let mut s = scenario("step-1m");
    let r = std::f64::consts::FRAC_1_SQRT_2;
    let Reference::Step { at, .. } = s.reference else {
        panic!("step-1m is not a step");
    };
    s.reference = Reference::Step {
        offset: [r, r, 0.0],
        at,
    };
    let mpc = fly(&s, ControllerKind::MpcClarabel);
    assert!(
        mpc.metrics.max_tilt_deg <= 33.0,
        "{}",
        mpc.metrics.max_tilt_deg
    );
    assert!(mpc.metrics.settled);
}

/// Hover: no limit is active, so the MPC's corrections are zero and it
/// flies the hover LQR's trajectory (the runtime's f32 law; the ADMM in
/// f32, Clarabel in f64): at most 1e-5 m apart.
#[test]
fn without_an_active_limit_the_mpc_flies_like_the_lqr() {
    let s = scenario("hover");
    let lqr = fly(&s, HoverLqr);
    for k in [MpcAdmm, MpcClarabel] {
        let mpc = fly(&s, k);
        assert_eq!(mpc.records.len(), lqr.records.len());
        let worst = mpc
            .records
            .iter()
            .zip(&lqr.records)
            .map(|(a, b)| {
                [idx::X, idx::Y, idx::Z]
                    .iter()
                    .fold(0.0f64, |m, &i| m.max((a.x[i] - b.x[i]).abs()))
            })
            .fold(0.0f64, f64::max);
        assert!(worst <= 1e-5, "{}: positions {worst} m apart", k.name());
    }
}
