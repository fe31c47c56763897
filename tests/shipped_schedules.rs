//! The checked-in generated schedules compile against the runtime and fly
//! their own trim: at the trim state the runtime returns the trim input.

#[allow(dead_code)]
mod hover {
    include!("../schedules/robofly_hover.rs");
}
#[allow(dead_code)]
mod envelope {
    include!("../schedules/robofly_envelope.rs");
}

#[test]
fn hover_schedule_returns_trim_at_trim() {
    let x = hover::X_TRIM[0];
    let mut u = [0.0f32; 3];
    let status = hover::SCHEDULE.control(&[0.0], &x, &x, &mut u);
    assert!(status.is_ok(), "{status:?}");
    assert_eq!(u, hover::U_TRIM[0]);
    assert!((u[0] - 129.19).abs() < 5e-3);
}

#[test]
fn envelope_schedule_interpolates_and_clamps() {
    // at a node the interpolated trim is the node's trim, bit for bit
    let node = 80; // u = 0.5 m/s, theta = 30 deg (last axis fastest)
    let s = [0.5f32, 30f32.to_radians()];
    let x = envelope::X_TRIM[node];
    let mut u = [0.0f32; 3];
    let status = envelope::SCHEDULE.control(&s, &x, &x, &mut u);
    assert!(status.is_ok(), "{status:?}");
    assert_eq!(u, envelope::U_TRIM[node]);
    // outside the grid the runtime clamps and says so
    let status = envelope::SCHEDULE.control(&[0.9, 0.0], &x, &x, &mut u);
    assert!(
        status.contains(gainsched_runtime::Status::CLAMPED_AXIS_0),
        "{status:?}"
    );
}
