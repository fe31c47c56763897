//! The final projection as a parameter of the solve.
//!
//! [`super::Mpc::solve`] and [`super::Mpc::apply`] end with the projection
//! of the first input onto the actuator limits,
//! [`InputConstraints::project`]. [`super::Mpc::solve_with`] and
//! [`super::Mpc::apply_with`] take it as a function instead, so that a
//! firmware image whose LQR step already instantiates the projection (at
//! its own opt-level, in its own crate) can hand the same code to the MPC
//! instead of compiling a second copy: measured in the QEMU image
//! (`examples/firmware`), sharing the LQR crate's projection saves about
//! 2 KB of flash. The function must keep the contract of
//! [`InputConstraints::project`] (a `u` that passes
//! [`InputConstraints::is_feasible`] unless the outcome is `Failed`, then
//! `u = start`): the solve's guarantees rest on it. Passing
//! `InputConstraints::project` itself gives exactly `solve` and `apply`.

use crate::constraints::InputConstraints;
use crate::projection::Projection;

/// A projection onto `G u <= h` with the contract of
/// [`InputConstraints::project`]: `(constraints, v, start, u)`.
pub type ProjectFn<T, const NU: usize, const NC: usize> =
    fn(&InputConstraints<T, NU, NC>, &[T; NU], &[T; NU], &mut [T; NU]) -> Projection;
