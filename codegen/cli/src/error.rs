//! Why a `gainsched` command failed.
//!
//! As everywhere in the code base, every error's `Display` is one line that
//! already includes its causes, and `source()` exposes the typed cause; the
//! library's errors are wrapped, with the context the command adds (a spec
//! path, a model name) where it adds one. [`one_line`] renders the whole
//! chain for `main`.

use crate::lqr_file::LqrFileError;
use gainsched_codegen::design::lqr::DesignError;
use gainsched_codegen::design::mpc::json::SolveError;
use gainsched_codegen::design::mpc::MpcError;
use gainsched_codegen::design::riccati::RiccatiError;
use gainsched_codegen::generate::GenerateError;
use gainsched_codegen::sim::plot::PlotError;
use gainsched_codegen::sim::scenario::lookup::LookupError;
use gainsched_codegen::sim::scenario::ControllerKind;
use gainsched_codegen::sim::SimError;
use gainsched_codegen::spec::ReadError;
use std::path::PathBuf;

/// Why a command failed. `Display` is one line.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// `lqr` without a problem file or a model (clap normally refuses it).
    #[error("give a problem FILE or --model")]
    NoProblem,
    /// `mpc` without `--x0` or `--export-qp` (clap normally refuses it).
    #[error("give --x0 V1,...,Vn (the initial state) or --export-qp FILE")]
    NoInitialState,
    /// `--x0` has the wrong number of values.
    #[error(
        "--x0 has {given} values but the model has {expected} states ({})",
        states.join(", ")
    )]
    InitialStateLength {
        /// Values given.
        given: usize,
        /// Values needed.
        expected: usize,
        /// The model's states.
        states: Vec<String>,
    },
    /// A value of `--x0` is not a number.
    #[error("--x0: '{value}' (state {state}) is not a number")]
    InitialStateValue {
        /// The value as given.
        value: String,
        /// Its state.
        state: String,
    },
    /// `--horizon` out of range.
    #[error("--horizon and --blocks: 1 to {max} blocks, each of at least one tick")]
    Horizon {
        /// The largest horizon.
        max: usize,
    },
    /// `--samples 0`.
    #[error("--samples must be at least 1")]
    Samples,
    /// `--controller` names no controller.
    #[error(
        "unknown controller '{name}' (expected one of: {})",
        ControllerKind::ALL.map(ControllerKind::name).join(", ")
    )]
    UnknownController {
        /// The name given.
        name: String,
    },
    /// `generate --check`: the module on disk is not what the spec generates.
    #[error(
        "{} is out of date with {} (regenerate with `gainsched generate {} --out {}`)",
        target.display(),
        spec.display(),
        spec.display(),
        out.display()
    )]
    OutOfDate {
        /// The module file.
        target: PathBuf,
        /// The spec.
        spec: PathBuf,
        /// The output directory.
        out: PathBuf,
    },
    /// An output directory cannot be created.
    #[error("{}: cannot create: {source}", path.display())]
    CreateDir {
        /// The directory.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// The `lqr` problem file cannot be read.
    #[error(transparent)]
    LqrFile(#[from] LqrFileError),
    /// The `lqr` problem file's Riccati equation has no certified solution.
    #[error("{}: {source}", path.display())]
    Riccati {
        /// The problem file.
        path: PathBuf,
        /// Cause.
        #[source]
        source: RiccatiError,
    },
    /// The design of a built-in model failed.
    #[error("{model}: {source}")]
    Design {
        /// The model's name.
        model: &'static str,
        /// Cause.
        #[source]
        source: Box<DesignError>,
    },
    /// A spec cannot be read.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// Generation failed, or its output cannot be written.
    #[error(transparent)]
    Generate(Box<GenerateError>),
    /// The spec's MPC cannot be built.
    #[error("{}: {source}", path.display())]
    Mpc {
        /// The spec.
        path: PathBuf,
        /// Cause.
        #[source]
        source: Box<MpcError>,
    },
    /// A state could not be solved by Clarabel or the ADMM.
    #[error(transparent)]
    Solve(Box<SolveError>),
    /// A scenario cannot be found or read.
    #[error(transparent)]
    Scenario(#[from] LookupError),
    /// The simulation cannot be set up or a flight failed.
    #[error(transparent)]
    Sim(Box<SimError>),
    /// A plot or the report cannot be drawn or written.
    #[error(transparent)]
    Plot(#[from] PlotError),
}

/// `?` on the library's largest errors boxes them, so that every
/// `Result<_, CliError>` stays small.
macro_rules! boxed_from {
    ($($error:ty => $variant:ident),* $(,)?) => {$(
        impl From<$error> for CliError {
            fn from(e: $error) -> Self {
                Self::$variant(Box::new(e))
            }
        }
    )*};
}

boxed_from!(GenerateError => Generate, SolveError => Solve, SimError => Sim);

/// `e` on one line: its `Display`, then `: {cause}` for each cause of its
/// `source()` chain whose text the line does not already contain (the
/// errors of this code base embed their causes, so usually nothing is
/// added; a cause that is not embedded still shows).
pub fn one_line(e: &dyn std::error::Error) -> String {
    let mut line = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let text = c.to_string();
        if !line.contains(&text) {
            line.push_str(": ");
            line.push_str(&text);
        }
        cause = c.source();
    }
    line
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, thiserror::Error)]
    #[error("outer")]
    struct Outer(#[source] std::io::Error);

    #[test]
    fn embedded_causes_are_not_repeated() {
        let e = CliError::CreateDir {
            path: PathBuf::from("/x"),
            source: std::io::Error::other("denied"),
        };
        assert_eq!(one_line(&e), "/x: cannot create: denied");
    }

    #[test]
    fn causes_that_are_not_embedded_are_appended() {
        let e = Outer(std::io::Error::other("denied"));
        assert_eq!(one_line(&e), "outer: denied");
    }

    #[test]
    fn results_stay_small() {
        // below the 128 bytes of clippy's `result_large_err`
        let size = std::mem::size_of::<CliError>();
        assert!(size < 128, "CliError is {size} bytes");
    }

    #[test]
    fn usage_errors_have_no_cause() {
        assert_eq!(one_line(&CliError::Samples), "--samples must be at least 1");
        assert_eq!(
            one_line(&CliError::Horizon { max: 64 }),
            "--horizon and --blocks: 1 to 64 blocks, each of at least one tick"
        );
    }
}
