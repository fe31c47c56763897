//! Emission of a schedule as a `no_std` Rust module: data only, typed by
//! `gainsched-runtime` structs, built with `quote!` and formatted with
//! prettyplease.
//!
//! The module is written to be `include!`d (inside a `mod`) or used as a
//! module file: it has no inner attributes and refers to the runtime by full
//! path. Every float is printed in its shortest round-trip form for the
//! table's precision, so parsing the literal gives back exactly the value
//! that was rounded from the design; nothing in the output depends on the
//! machine, the time or the thread count.

mod schedule;
mod tokens;

pub mod mpc;

pub use schedule::{header, module, table_bytes, GENERATOR_VERSION};

/// Emission failed: our own output did not parse (an internal error).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("internal error: the generated module for '{module}' does not parse: {cause}")]
pub struct EmitError {
    /// Module name.
    pub module: String,
    /// Parser message.
    pub cause: String,
}
