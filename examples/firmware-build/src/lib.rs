//! A firmware component built from a spec at compile time: the scheduled LQR
//! step of the RoboFly envelope, `no_std`, no allocation.
#![cfg_attr(not(test), no_std)]
#![deny(clippy::unwrap_used, clippy::indexing_slicing, clippy::panic)]

/// The generated tables (data only).
pub mod schedule {
    include!(concat!(env!("OUT_DIR"), "/robofly_envelope.rs"));
}

pub use gainsched_runtime::Status;

/// One control step: scheduling variables from the state (forward speed `u`
/// and pitch `theta`), then `u = u_trim(s) - K(s) (x - x_ref)` projected onto
/// the actuator limits. Inputs in SI units (m, m/s, rad, rad/s); output in
/// volts `[A, dA, Vo]`.
pub fn control_step(
    x: &[f32; schedule::NX],
    x_ref: &[f32; schedule::NX],
    u: &mut [f32; schedule::NU],
) -> Status {
    let s = [x[3], x[7]];
    schedule::SCHEDULE.control(&s, x, x_ref, u)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trim_state_gives_trim_input_and_nan_gives_a_safe_one() {
        let node = schedule::NODES / 2; // u = 0, theta = 0: hover
        let x = schedule::X_TRIM[node];
        let mut u = [0.0f32; schedule::NU];
        let status = control_step(&x, &x, &mut u);
        assert!(status.is_ok(), "{status:?}");
        assert_eq!(u, schedule::U_TRIM[node]);
        let mut bad = x;
        bad[0] = f32::NAN;
        let status = control_step(&bad, &x, &mut u);
        assert!(status.contains(Status::FALLBACK), "{status:?}");
        assert!(schedule::SCHEDULE.constraints.is_feasible(&u));
    }
}
