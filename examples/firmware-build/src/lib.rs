//! A firmware component built from a spec at compile time: the scheduled LQR
//! step and the constrained MPC step of the RoboFly envelope, `no_std`, no
//! allocation.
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

/// One MPC step at the spec's operating point (hover): the MPC with the
/// actuator and tilt limits, by the fixed-iteration ADMM and its polish;
/// `ws` (keep one per controller) holds the plan for
/// `schedule::MPC.apply` on the `schedule::MPC_EVERY - 1` ticks between
/// solves. Returns the first input, in volts, which always satisfies the
/// limits.
pub fn mpc_step(
    x: &[f32; schedule::NX],
    x_ref: &[f32; schedule::NX],
    ws: &mut schedule::MpcWorkspace,
    u: &mut [f32; schedule::NU],
) -> Status {
    schedule::MPC.solve(x, x_ref, ws, u).status
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mpc_saturates_within_the_limits_and_matches_the_lqr_when_inactive() {
        let x_ref = schedule::MPC_X_TRIM;
        let mut ws = schedule::MpcWorkspace::new();
        let mut u = [0.0f32; schedule::NU];
        // small deviation: no limit binds, the MPC is the LQR at hover
        let mut x = x_ref;
        x[2] = 0.05;
        let status = mpc_step(&x, &x_ref, &mut ws, &mut u);
        assert!(
            status.is_ok() && !status.contains(Status::LIMITED),
            "{status:?}"
        );
        let mut lqr = [0.0f32; schedule::NU];
        let node = schedule::NODES / 2;
        gainsched_runtime::lqr_law(
            &schedule::K[node],
            &schedule::U_TRIM[node],
            &x,
            &x_ref,
            &mut lqr,
        );
        for (a, b) in u.iter().zip(&lqr) {
            assert!((a - b).abs() <= 1e-4 * 130.0, "{u:?} vs {lqr:?}");
        }
        // 1 m low, sinking at 2 m/s, rolled 0.3 rad: the LQR would ask for
        // 256 V; the MPC stays inside
        x[2] = -1.0;
        x[5] = -2.0;
        x[6] = 0.3;
        let status = mpc_step(&x, &x_ref, &mut ws, &mut u);
        assert!(status.contains(Status::LIMITED), "{status:?}");
        assert!(schedule::MPC.constraints.is_feasible(&u), "{u:?}");
        x[0] = f32::NAN;
        let status = mpc_step(&x, &x_ref, &mut ws, &mut u);
        assert!(status.contains(Status::FALLBACK), "{status:?}");
        assert_eq!(u, schedule::MPC.u_trim);
    }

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
