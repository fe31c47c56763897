//! The shipped scenarios (`schedules/scenarios/`) flown on the shipped
//! envelope schedule by the four controllers, against the paper's reported
//! flights (MODEL.md, "Experiments the paper reports") and the issue's
//! criteria. The references are the hardware numbers of the paper; the
//! simulator is noise-free unless the scenario says otherwise, so it must
//! do at least as well.

use gainsched_codegen::sim::flight::{Flight, Metrics};
use gainsched_codegen::sim::plant::idx;
use gainsched_codegen::sim::scenario::{ControllerKind, Scenario};
use gainsched_codegen::sim::Simulation;
use gainsched_codegen::spec::Spec;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ControllerKind::{HoverLqr, MpcAdmm, MpcClarabel, ScheduledLqr};

fn schedules() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../schedules")
}

fn simulation(file: &str) -> Simulation {
    let spec = Spec::read(&schedules().join(file)).unwrap_or_else(|e| panic!("{e}"));
    Simulation::new(spec, None).unwrap_or_else(|e| panic!("{e}"))
}

fn envelope() -> &'static Simulation {
    static SIM: OnceLock<Simulation> = OnceLock::new();
    SIM.get_or_init(|| simulation("robofly-envelope.toml"))
}

fn scenario(name: &str) -> Scenario {
    Scenario::read(&schedules().join(format!("scenarios/{name}.toml")))
        .unwrap_or_else(|e| panic!("{e}"))
}

fn fly(sim: &Simulation, s: &Scenario, k: ControllerKind) -> Flight {
    sim.fly(s, k, &mut |_| {})
        .unwrap_or_else(|e| panic!("{}: {e}", k.name()))
}

fn show(s: &Scenario, k: ControllerKind, m: &Metrics) {
    eprintln!(
        "{} {}: RMS {:.3} cm, x-y RMS {:.3} cm, max {:.3} cm, final {:.4} mm, settled {:?} at {:?} s, \
         tilt {:.1} deg, limit {:.1} %, raw violations {}, sent violations {}",
        s.name,
        k.name(),
        m.rms_position * 100.0,
        m.rms_xy * 100.0,
        m.max_position * 100.0,
        m.final_error * 1e3,
        m.settled,
        m.settling_time,
        m.max_tilt_deg,
        m.limit_active_share * 100.0,
        m.violations_before_projection,
        m.violations_sent
    );
}

#[test]
fn noise_free_hover_settles_below_1_mm_within_the_papers_2_s_flight() {
    let s = scenario("hover");
    assert_eq!(s.duration, 2.0);
    for k in [HoverLqr, ScheduledLqr, MpcAdmm, MpcClarabel] {
        let m = fly(envelope(), &s, k).metrics;
        show(&s, k, &m);
        assert!(m.final_error < 1e-3, "{}: {}", k.name(), m.final_error);
        assert!(m.settled, "{}: {:?}", k.name(), m.settling_time);
        assert_eq!(m.violations_sent, 0);
        assert_eq!(m.fallbacks, 0);
        // the envelope's tilt limit is far: never crossed, a margin left
        assert_eq!(m.time_beyond_state_limit, 0.0, "{}", k.name());
        let margin = m.max_state_limit_excess.unwrap();
        assert!(margin < 0.0, "{}: {margin}", k.name());
    }
}

#[test]
fn noise_free_circle_beats_the_papers_2_8_cm() {
    let s = scenario("circle");
    for k in [HoverLqr, ScheduledLqr, MpcAdmm] {
        let m = fly(envelope(), &s, k).metrics;
        show(&s, k, &m);
        assert!(m.rms_xy < 0.028, "{}: {}", k.name(), m.rms_xy);
    }
}

#[test]
fn disturbance_above_2_5_g_is_recovered() {
    let s = scenario("disturbance");
    for k in [HoverLqr, ScheduledLqr, MpcAdmm] {
        let f = fly(envelope(), &s, k);
        let m = f.metrics;
        show(&s, k, &m);
        assert!(m.peak_acceleration_g > 2.5, "{}", m.peak_acceleration_g);
        // pushed several centimetres away, then back to within 1 mm of the
        // set point and staying there
        assert!(m.max_position > 0.03, "{}", m.max_position);
        assert!(m.settled, "{}: {:?}", k.name(), m.settling_time);
        assert!(m.final_error < 1e-3, "{}: {}", k.name(), m.final_error);
        assert_eq!(f.records.len(), 3000);
    }
}

#[test]
fn step_mpc_keeps_the_limits_and_tracks_like_projected_lqr() {
    let s = scenario("step");
    let lqr = fly(envelope(), &s, HoverLqr).metrics;
    show(&s, HoverLqr, &lqr);
    for k in [MpcAdmm, MpcClarabel] {
        let m = fly(envelope(), &s, k).metrics;
        show(&s, k, &m);
        assert_eq!(m.violations_sent, 0, "{}", k.name());
        assert_eq!(m.violations_before_projection, 0, "{}", k.name());
        assert!(
            m.rms_position <= 1.2 * lqr.rms_position,
            "{}: {} vs LQR {}",
            k.name(),
            m.rms_position,
            lqr.rms_position
        );
    }
    // Measured: with the weights that reproduce the paper's flights, a 20 cm
    // step peaks at Vo = 27 V of the ~121 V of torque authority left at
    // hover, so no limit becomes active and MPC equals LQR (README, "What the
    // simulator shows"). Pinned so that a change of weights or limits that
    // makes the step saturate is noticed and the scenario revisited.
    assert_eq!(lqr.limit_active_share, 0.0);
}

fn worst_height_error(f: &Flight) -> f64 {
    f.records
        .iter()
        .map(|r| (r.x[idx::Z] - r.reference.position[2]).abs())
        .fold(0.0, f64::max)
}

#[test]
fn dash_scheduled_beats_the_single_gain() {
    // The envelope's nodes are trimmed for level accelerating flight
    // (world vertical acceleration 0: thrust m g / cos(theta)), so in the
    // tilted phases the schedule feeds forward the thrust that holds the
    // height, which the hover gain's trim (m g) lacks.
    let s = scenario("dash");
    let hover = fly(envelope(), &s, HoverLqr);
    let sched = fly(envelope(), &s, ScheduledLqr);
    show(&s, HoverLqr, &hover.metrics);
    show(&s, ScheduledLqr, &sched.metrics);
    eprintln!(
        "dash: largest height error hover-lqr {:.2} mm, scheduled-lqr {:.2} mm",
        worst_height_error(&hover) * 1e3,
        worst_height_error(&sched) * 1e3
    );
    assert!(sched.metrics.max_tilt_deg > 25.0);
    assert!(
        sched.metrics.rms_position < hover.metrics.rms_position,
        "scheduled {} vs hover {}",
        sched.metrics.rms_position,
        hover.metrics.rms_position
    );
    assert!(worst_height_error(&sched) < worst_height_error(&hover));
    let thrust = |a: f64| 3.27e-5 * a - 0.0024;
    let grid = &envelope().generated.grid;
    let at = |th: f64| {
        grid.nodes
            .iter()
            .find(|n| n.values[0] == 0.0 && (n.values[1] - th.to_radians()).abs() < 1e-9)
            .map(|n| n.u_trim[0])
            .unwrap_or_else(|| panic!("node u=0 theta={th}"))
    };
    let ratio = thrust(at(30.0)) / thrust(at(0.0));
    assert!(
        (ratio - 1.0 / 30f64.to_radians().cos()).abs() < 1e-9,
        "{ratio}"
    );
}

#[test]
fn a_body_z_trim_family_loses_height_in_the_dash() {
    // The same grid trimmed to cancel w' (the body-z acceleration) instead:
    // thrust m g cos(theta), less than at hover. Measured when this was the
    // shipped envelope: RMS 2.66 cm against the hover gain's 1.55 cm, the
    // height error twice as large; kept so that the reason for the shipped
    // trim stays checked.
    let path = schedules().join("robofly-envelope.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let body = text.replace(
        "targets = [\"vertical_acceleration\", \"p\", \"q\"]",
        "targets = [\"w\", \"p\", \"q\"]",
    );
    assert_ne!(body, text);
    let spec = Spec::parse(&path, &body).unwrap_or_else(|e| panic!("{e}"));
    let sim = Simulation::new(spec, None).unwrap_or_else(|e| panic!("{e}"));
    let s = scenario("dash");
    let hover = fly(&sim, &s, HoverLqr);
    let sched = fly(&sim, &s, ScheduledLqr);
    show(&s, ScheduledLqr, &sched.metrics);
    assert!(sched.metrics.rms_position > hover.metrics.rms_position);
    assert!(worst_height_error(&sched) > 1.5 * worst_height_error(&hover));
}

#[test]
fn the_literal_si_weights_do_not_settle_in_2_s_and_the_mm_reading_does() {
    let s = scenario("hover");
    let si = fly(&simulation("robofly-hover-si.toml"), &s, HoverLqr).metrics;
    let mm = fly(&simulation("robofly-hover.toml"), &s, HoverLqr).metrics;
    show(&s, HoverLqr, &si);
    show(&s, HoverLqr, &mm);
    // neither spec has [mpc.state_limits]: nothing to be beyond
    for m in [&si, &mm] {
        assert_eq!(m.max_state_limit_excess, None);
        assert_eq!(m.time_beyond_state_limit, 0.0);
    }
    // SI: a 12.3 s slowest mode; after 2 s most of the 5 cm remains
    assert!(!si.settled && si.final_error > 0.02, "{}", si.final_error);
    // positions in mm: 0.40 s slowest mode, settled to 1 mm inside 2 s
    assert!(mm.settled && mm.final_error < 1e-3, "{}", mm.final_error);
}

#[test]
fn flights_are_deterministic_for_a_seed_and_differ_across_seeds() {
    let s = scenario("hover-mocap");
    assert!(s.realism.mocap.is_some() && s.realism.disturbance.is_some());
    let a = fly(envelope(), &s, ScheduledLqr);
    let b = fly(envelope(), &s, ScheduledLqr);
    assert_eq!(a.records, b.records);
    let mut other = s.clone();
    other.realism.seed += 1;
    let c = fly(envelope(), &other, ScheduledLqr);
    assert_ne!(a.records, c.records);
    show(&s, ScheduledLqr, &a.metrics);
    // noisy, delayed, mis-mapped and pushed around: still flying, within
    // centimetres (hardware: 4.17 cm RMS)
    assert!(a.metrics.rms_position < 0.05, "{}", a.metrics.rms_position);
    assert_eq!(a.metrics.violations_sent, 0);
}

#[test]
fn mpc_without_active_limits_flies_exactly_like_the_lqr_of_its_point() {
    // the MPC's terminal cost is the DARE solution at the hover node, so the
    // unconstrained MPC is that node's LQR: same flight, up to the ADMM's
    // f32 arithmetic and Clarabel's tolerance
    let s = scenario("hover");
    let lqr = fly(envelope(), &s, HoverLqr);
    for k in [MpcAdmm, MpcClarabel] {
        let m = fly(envelope(), &s, k);
        let worst = lqr
            .records
            .iter()
            .zip(&m.records)
            .map(|(a, b)| (0..3).map(|i| (a.x[i] - b.x[i]).abs()).fold(0.0, f64::max))
            .fold(0.0, f64::max);
        eprintln!(
            "{}: largest position difference to hover-lqr {worst:.3e} m",
            k.name()
        );
        assert!(worst < 1e-5, "{}: {worst}", k.name());
    }
}
