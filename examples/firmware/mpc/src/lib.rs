//! The MPC over the envelope tables, as non-generic functions: the
//! runtime's generic code is instantiated here, in this crate, so that it is
//! compiled at this crate's opt-level (`"s"`; see
//! `examples/firmware/Cargo.toml`), whoever calls it. The final projection
//! onto the actuator limits is the LQR crate's
//! ([`gainsched_firmware_lqr::project`], `Mpc::solve_with`): one copy of
//! that code in the image instead of two, about 2 KB of flash.
#![no_std]

use gainsched_firmware_tables::schedule::{self, MpcWorkspace, NU, NX};
use gainsched_runtime::{MpcSolve, Status};

/// `MPC.solve(x, x_ref, ws, u)`: one (cold) solve; `ws` keeps the plan.
#[inline(never)]
pub fn solve(
    x: &[f32; NX],
    x_ref: &[f32; NX],
    ws: &mut MpcWorkspace,
    u: &mut [f32; NU],
) -> MpcSolve {
    schedule::MPC.solve_with(x, x_ref, ws, u, gainsched_firmware_lqr::project)
}

/// `MPC.apply(x, x_ref, ws, u)`: the LQR plus the plan's first correction,
/// on the ticks between two solves.
#[inline(never)]
pub fn apply(x: &[f32; NX], x_ref: &[f32; NX], ws: &mut MpcWorkspace, u: &mut [f32; NU]) -> Status {
    schedule::MPC.apply_with(x, x_ref, ws, u, gainsched_firmware_lqr::project)
}

/// `MPC.planned_correction(ws, j)`: block `j`'s planned correction.
#[inline(never)]
pub fn planned_correction(ws: &mut MpcWorkspace, j: usize) -> Option<[f32; NU]> {
    schedule::MPC.planned_correction(ws, j)
}
