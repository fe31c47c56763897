//! `gainsched-runtime`: the code that runs on the flight computer.
//!
//! `#![no_std]`, no allocation, no panics reachable from the public API. The
//! generated schedule modules hold data only, typed by [`Schedule`]; the
//! algorithms that read them live here, once, and are tested here:
//!
//! - [`Schedule::lookup`]: multilinear interpolation of gains and trims on a
//!   rectilinear grid (binary search per axis, exact at the nodes, clamped
//!   outside);
//! - [`Schedule::control`]: the law `u = u_trim(s) - K(s) (x - x_ref)`
//!   followed by the exact Euclidean projection onto the input polytope
//!   `G u <= h`: in closed form ([`CoupledBox`]) when the generator
//!   recognized the limits as lower bounds plus one coupled row (the
//!   RoboFly's are), else, and as the fallback, by
//!   [`InputConstraints::project`] (a dual active-set method, with a bounded
//!   primal active-set method as its certified fallback);
//! - [`Mpc::solve`]: the MPC with actuator and (soft or hard) state limits,
//!   as corrections to the LQR over move blocks, by OSQP's ADMM with a
//!   fixed iteration count over generator-made tables, warm-started, its
//!   first input projected onto the limits;
//! - [`Status`]: what happened, as a bit set.
//!
//! # Numbers that are not finite
//! Non-finite values never panic and never reach the output:
//! - a NaN or infinite scheduling value `s[j]` is replaced by axis `j`'s centre
//!   breakpoint, index `(len - 1) / 2` (the node half way along the axis,
//!   the lower of the two middle ones for an even count); the other axes are
//!   interpolated as usual. A node, not an interpolated point, so that the
//!   values used are stored, checked ones. [`Schedule::lookup`] returns the
//!   tables there; [`Schedule::control`] returns the trim input there (no
//!   feedback: a controller whose scheduling variable is garbage should not
//!   trust the state either);
//! - a NaN or infinite state or reference, or a law that overflows, gives the
//!   trim input at the (clamped) scheduling point.
//!
//! The corresponding [`Status`] bits are set in every case.
//!
//! # The constraint guarantee
//! Every `u` that [`Schedule::control`] returns without
//! [`Status::INVALID_TABLE`] is finite and satisfies, in exact arithmetic,
//! `G_i u - h_i <= T::FEASIBILITY_TOL * (1 + |h_i| + sum_j |G_ij u_j|)` for
//! every row (`1e-5` relative for `f32`): rounding level, whatever the inputs.
#![no_std]
#![deny(clippy::unwrap_used, clippy::indexing_slicing, clippy::panic)]

mod constraints;
mod coupled;
mod interp;
mod law;
mod mpc;
mod projection;
mod scalar;
mod schedule;
mod status;
mod validate;

pub use constraints::InputConstraints;
pub use coupled::{CoupledBox, Piece};
pub use interp::interpolate;
pub use law::lqr_law;
pub use mpc::{
    AdmmMemory, AdmmParts, AdmmSettings, AdmmWorkspace, Law, Mpc, MpcDims, MpcSolve, Observer,
    ProjectFn, ScheduledMpc, Varies,
};
pub use projection::{Projection, ProjectionOutcome};
pub use scalar::Scalar;
pub use schedule::Schedule;
pub use status::Status;
pub use validate::ScheduleError;

/// Version of the table format emitted by `gainsched-codegen`; generated
/// modules assert at compile time that it equals theirs. Format 3: the MPC
/// is a QP in the corrections to the LQR over move blocks, with state rows
/// (see [`Mpc`]). Format 4: its signal gain `S~` is stored by columns.
pub const FORMAT_VERSION: u32 = 4;
