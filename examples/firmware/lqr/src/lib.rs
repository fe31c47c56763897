//! The scheduled LQR step over the envelope tables, as one non-generic
//! function: the runtime's generic code is instantiated here, in this crate,
//! so that it is compiled at this crate's opt-level (3; see
//! `examples/firmware/Cargo.toml`), whoever calls it.
#![no_std]

use gainsched_firmware_tables::schedule::{self, NS, NU, NX};
use gainsched_runtime::Status;

/// `SCHEDULE.control(s, x, x_ref, u)`: the scheduled LQR step.
#[inline(never)]
pub fn control(s: &[f32; NS], x: &[f32; NX], x_ref: &[f32; NX], u: &mut [f32; NU]) -> Status {
    schedule::SCHEDULE.control(s, x, x_ref, u)
}
