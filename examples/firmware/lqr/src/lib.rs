//! The scheduled LQR step over the envelope tables, as one non-generic
//! function (and the projection, [`project`]): the runtime's generic code is instantiated here, in this crate,
//! so that it is compiled at this crate's opt-level (3; see
//! `examples/firmware/Cargo.toml`), whoever calls it.
#![no_std]

use gainsched_firmware_tables::schedule::{self, NC, NS, NU, NX};
use gainsched_runtime::{InputConstraints, Projection, Status};

/// `SCHEDULE.control(s, x, x_ref, u)`: the scheduled LQR step.
#[inline(never)]
pub fn control(s: &[f32; NS], x: &[f32; NX], x_ref: &[f32; NX], u: &mut [f32; NU]) -> Status {
    schedule::SCHEDULE.control(s, x, x_ref, u)
}

/// `c.project(v, start, u)`, the projection onto the actuator limits, for
/// the MPC crate too (`Mpc::solve_with`): one copy in the image, compiled
/// here.
#[inline(never)]
pub fn project(
    c: &InputConstraints<f32, NU, NC>,
    v: &[f32; NU],
    start: &[f32; NU],
    u: &mut [f32; NU],
) -> Projection {
    c.project(v, start, u)
}
