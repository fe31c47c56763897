//! The state-limited MPC flown on the nonlinear plant (host solver,
//! Clarabel): the 1 m step where the LQR flips, the same step along a
//! diagonal, and hover, where no limit is active and the MPC must fly
//! exactly like the LQR it corrects.
//!
//! The spec is the shipped envelope with its `[mpc]` section replaced by a
//! 30 deg tilt limit (an octagon inscribed in the cone, as in
//! `mpc_state.rs`) over move blocks of 4 to 256 ticks (508 ms), solved at
//! 250 Hz.

use gainsched_codegen::sim::flight::Flight;
use gainsched_codegen::sim::plant::idx;
use gainsched_codegen::sim::scenario::{ControllerKind, Reference, Scenario};
use gainsched_codegen::sim::Simulation;
use gainsched_codegen::spec::Spec;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

fn schedules() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../schedules")
}

const MPC: &str = r#"[mpc]
blocks = [4, 8, 16, 32, 64, 128, 256]
every = 4

[mpc.state_limits]
units = { phi = "deg", theta = "deg" }
linear = [{ states = ["phi", "theta"], G = [[0.929354, 0.369189], [0.369189, 0.929354], [-0.369189, 0.929354], [-0.929354, 0.369189], [-0.929354, -0.369189], [-0.369189, -0.929354], [0.369189, -0.929354], [0.929354, -0.369189]], h = [27.88, 27.88, 27.88, 27.88, 27.88, 27.88, 27.88, 27.88] }]
"#;

fn simulation() -> &'static Simulation {
    static SIM: OnceLock<Simulation> = OnceLock::new();
    SIM.get_or_init(|| {
        let path = schedules().join("robofly-envelope.toml");
        let text = std::fs::read_to_string(&path).unwrap();
        let at = text.find("[mpc]").unwrap();
        let spec = Spec::parse(&path, &format!("{}{MPC}", &text[..at])).unwrap();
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

/// The issue's criterion: the MPC keeps the tilt at or below 32 deg and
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
/// flies the hover LQR's trajectory (the runtime's f32 law there, f64
/// here): at most 1e-5 m apart.
#[test]
fn without_an_active_limit_the_mpc_flies_like_the_lqr() {
    let s = scenario("hover");
    let mpc = fly(&s, ControllerKind::MpcClarabel);
    let lqr = fly(&s, ControllerKind::HoverLqr);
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
    assert!(worst <= 1e-5, "positions {worst} m apart");
}
