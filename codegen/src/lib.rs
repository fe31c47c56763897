//! `gainsched-codegen`: turns a flying robot's nonlinear model into
//! firmware-ready controllers.
//!
//! Data and dependencies flow one way, bottom to top:
//!
//! - shared kernels: [`rng`] (SplitMix64), [`linalg`] (the deterministic
//!   dense kernels, the small eigenvalue routine, block patterns) and
//!   [`limits`] (the input polytope and its closed form);
//! - [`model`] (dynamics with exact Jacobians) and [`spec`] (the TOML spec);
//! - [`trim`] -> [`linearize`] -> [`design`] (Riccati, the LQR at one
//!   operating point, the condensed MPC) -> [`grid`] (every node of the
//!   spec's grid) -> [`emit`] -> [`generate`];
//! - behind features: `sim` (the closed-loop simulator, feature `sim`)
//!   and `report` (the HTML report, feature `report`).
//!
//! No module uses one above it (`tests/architecture.rs` checks). Every
//! number that can reach a generated table is computed with the
//! deterministic kernels of [`linalg::dense`], so output is bit-identical on
//! every machine and for any thread count. The default features are what a
//! firmware `build.rs` needs ([`generate::build_rs`]); the `gainsched`
//! command line is the crate `gainsched-cli`.

pub mod design;
pub mod emit;
pub mod generate;
pub mod grid;
pub mod limits;
pub mod linalg;
pub mod linearize;
pub mod model;
#[cfg(feature = "report")]
pub mod report;
pub mod rng;
#[cfg(feature = "sim")]
pub mod sim;
pub mod spec;
pub mod trim;
