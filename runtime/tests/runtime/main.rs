//! Integration tests of `gainsched-runtime` (host, std): interpolation,
//! projection, the control law and property tests of its guarantees.

mod control;
mod interp;
mod mpc;
mod project;
mod props;
mod scheduled;
mod support;
