//! `gainsched-codegen`: turns a flying robot's nonlinear model into
//! firmware-ready controllers.
//!
//! Data flows one way: model -> [`trim`] -> [`linearize`] -> [`design`]
//! (Riccati, LQR, condensed MPC) -> [`emit`]. Every number that can reach a generated table is computed
//! with the deterministic kernels of [`dense`], so output is bit-identical on
//! every machine.

pub mod dense;
pub mod design;
pub mod emit;
pub mod emit_mpc;
pub mod generate;
pub mod linearize;
pub mod lqr_file;
pub mod model;
pub mod report;
pub mod schedule;
pub mod sim;
pub mod spec;
pub mod trim;
