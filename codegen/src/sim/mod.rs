//! Closed-loop simulation: the nonlinear plant the generated controllers fly.

pub mod plant;
