//! The state-limited MPC of the shipped envelope spec flown on the
//! nonlinear plant, by the target's ADMM (f32, the runtime's code) and by
//! Clarabel: the 1 m step where the LQR flips, the same step along a
//! diagonal (`step-1m-diagonal`), and hover, where no limit is active and
//! the MPC must fly exactly like the LQR it corrects.

use gainsched_codegen::sim::flight::Flight;
use gainsched_codegen::sim::plant::{controller_state, idx};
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
        "{} {}: RMS {:.2} cm, final {:.3} mm, settled {:?} at {:?} s, tilt {:.1} deg, \
         max |phi| {:.1} deg, max |theta| {:.1} deg, {:.3} s beyond the state limits \
         (largest excess {:?})",
        s.name,
        k.name(),
        m.rms_position * 100.0,
        m.final_error * 1e3,
        m.settled,
        m.settling_time,
        m.max_tilt_deg,
        m.max_abs_phi_deg,
        m.max_abs_theta_deg,
        m.time_beyond_state_limit,
        m.max_state_limit_excess
    );
    check_state_limit_metrics(&f);
    f
}

/// The state-limit metrics recomputed from the records with the spec's
/// rows as parsed (`G_x`, `h_x` of `[mpc.state_limits]`, SI): periods
/// with some row above 1e-9 times the period, and the largest excess.
fn check_state_limit_metrics(f: &Flight) {
    let l = simulation().spec.mpc.as_ref().unwrap();
    let l = l.state_limits.as_ref().unwrap();
    let excess: Vec<f64> = f
        .records
        .iter()
        .map(|r| {
            let x = controller_state(&r.x, &r.reference.position);
            (0..l.rows())
                .map(|i| (0..10).map(|j| l.g[(i, j)] * x[j]).sum::<f64>() - l.h[i])
                .fold(f64::NEG_INFINITY, f64::max)
        })
        .collect();
    let beyond = excess.iter().filter(|e| **e > 1e-9).count();
    let m = &f.metrics;
    let time = beyond as f64 / f.rate_hz;
    assert!((m.time_beyond_state_limit - time).abs() <= 1e-12, "{time}");
    let worst = excess.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let got = m.max_state_limit_excess.unwrap();
    assert!(
        (got - worst).abs() <= 1e-9 * (1.0 + worst.abs()),
        "{got} vs {worst}"
    );
}

/// Roll and pitch against the tilt `acos(cos(phi) cos(theta))` when both
/// stay below 90 deg: each is at most the tilt at every record, so at
/// most the largest tilt; and no tilt exceeds that of the two largest
/// angles combined.
fn check_angles(f: &Flight) {
    let m = &f.metrics;
    let (phi, theta) = (m.max_abs_phi_deg, m.max_abs_theta_deg);
    assert!(phi < 90.0 && theta < 90.0, "{phi} {theta}");
    assert!(phi <= m.max_tilt_deg + 1e-9, "{phi} > {}", m.max_tilt_deg);
    assert!(
        theta <= m.max_tilt_deg + 1e-9,
        "{theta} > {}",
        m.max_tilt_deg
    );
    let bound = (phi.to_radians().cos() * theta.to_radians().cos())
        .acos()
        .to_degrees();
    assert!(
        m.max_tilt_deg <= bound + 1e-9,
        "{} > {bound}",
        m.max_tilt_deg
    );
}

/// The criterion: both MPCs keep the tilt at or below 32 deg and
/// settle to 1 cm within 3 s; the hover LQR exceeds 60 deg (it flips) and
/// so spends time beyond the state limits, far more than the MPCs (whose
/// soft rows, predicted at the blocks' ends, may be crossed slightly).
#[test]
fn the_1m_step_is_flown_within_the_tilt_limit() {
    let s = scenario("step-1m");
    let lqr = fly(&s, HoverLqr);
    let l = &lqr.metrics;
    assert!(l.max_tilt_deg > 60.0, "{}", l.max_tilt_deg);
    assert!(l.time_beyond_state_limit > 0.0);
    assert!(l.max_state_limit_excess.unwrap() > 30.0, "{l:?}");
    for k in [MpcAdmm, MpcClarabel] {
        let mpc = fly(&s, k);
        let m = &mpc.metrics;
        assert!(m.max_tilt_deg <= 32.0, "{}: {}", k.name(), m.max_tilt_deg);
        assert!(m.settled, "{}: did not settle", k.name());
        let t = m.settling_time.unwrap();
        assert!(
            t <= 3.0 + 0.1,
            "{}: settled at {t} s (step at 0.1 s)",
            k.name()
        );
        check_angles(&mpc);
        // a step along x: pitch, hardly any roll
        assert!(
            m.max_abs_theta_deg > 25.0 && m.max_abs_phi_deg < 1.0,
            "{m:?}"
        );
        assert!(m.time_beyond_state_limit < 0.5 * l.time_beyond_state_limit);
    }
}

/// The polygon covers every direction: the same step along the diagonal
/// of the x-y plane (`step-1m-diagonal`) stays at or below 33 deg.
#[test]
fn the_diagonal_step_stays_within_the_tilt_limit() {
    let s = scenario("step-1m-diagonal");
    let (Reference::Step { offset, at }, Reference::Step { offset: o1, at: a1 }) =
        (&s.reference, &scenario("step-1m").reference)
    else {
        panic!("step-1m and step-1m-diagonal must be steps");
    };
    // the step of step-1m, turned by 45 deg about the vertical
    let norm = |v: &[f64; 3]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    assert_eq!((offset[0], offset[2], at), (offset[1], o1[2], a1));
    assert!((norm(offset) - norm(o1)).abs() < 1e-12, "{offset:?}");
    for k in [MpcAdmm, MpcClarabel] {
        let mpc = fly(&s, k);
        let m = &mpc.metrics;
        assert!(m.max_tilt_deg <= 33.0, "{}: {}", k.name(), m.max_tilt_deg);
        assert!(m.settled, "{}: did not settle", k.name());
        check_angles(&mpc);
        // roll and pitch both take part, and the tilt they make together
        // is what is limited (a 30 deg box on each would allow 41 deg)
        assert!(
            m.max_abs_phi_deg > 15.0 && m.max_abs_theta_deg > 15.0,
            "{m:?}"
        );
        assert!(m.max_tilt_deg > m.max_abs_phi_deg.max(m.max_abs_theta_deg) + 1.0);
    }
}

/// Hover: no limit is active, so the MPC's corrections are zero and it
/// flies the hover LQR's trajectory (the runtime's f32 law; the ADMM in
/// f32, Clarabel in f64): at most 1e-5 m apart, and none of the three
/// comes near the state limits.
#[test]
fn without_an_active_limit_the_mpc_flies_like_the_lqr() {
    let s = scenario("hover");
    let lqr = fly(&s, HoverLqr);
    assert_eq!(lqr.metrics.time_beyond_state_limit, 0.0);
    for k in [MpcAdmm, MpcClarabel] {
        let mpc = fly(&s, k);
        assert_eq!(mpc.metrics.time_beyond_state_limit, 0.0, "{}", k.name());
        check_angles(&mpc);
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
