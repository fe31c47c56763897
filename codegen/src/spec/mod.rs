//! Schedule specs: the TOML a user writes, validated into a [`Spec`].
//!
//! ```toml
//! name = "robofly_envelope"        # module name of the generated file
//! rate = 1000.0                    # controller rate in Hz, or "continuous"
//!
//! [model]
//! kind = "robofly"                 # or "linear" (then A, B or points = [...])
//! params = { yaw_rate = 0.0 }      # overrides of the paper's Table 1
//!
//! [weights]                        # the units the numbers below are written in
//! state_units = ["mm", "mm", "mm", "mm/s", "mm/s", "mm/s", "deg", "deg", "deg/s", "deg/s"]
//! input_units = "si"
//! Q = { diag = [0.02, 0.02, 0.01, 0.1, 0.1, 0.1, 1, 1, 4, 4] }
//! R = { diag = [2, 1, 1] }         # or a full matrix, or { bryson = [max deviations] }
//!
//! [[axes]]                         # 1 to 4 scheduling variables
//! variable = "u"
//! breakpoints = [-0.5, 0.0, 0.5]
//! unit = "m/s"
//!
//! [trim]
//! free = ["A", "dA", "Vo"]         # solved for at every grid point
//! targets = ["w", "p", "q"]        # derivatives that must vanish, or model
//!                                  # outputs (RoboFly: "vertical_acceleration",
//!                                  # the world-frame Z'')
//! initial = { A = 129.0 }          # initial guesses / other fixed values
//!
//! [constraints]
//! box = { A = [0.0, 250.0] }
//! linear = [{ G = [[1, 1, 1]], h = [250] }]
//!
//! [output]
//! precision = "f32"                # or "f64"
//!
//! [mpc]                            # optional: condensed MPC, see [`mpc`]
//! horizon = 10
//! ```
//!
//! Unknown keys are rejected, and every error names the file, line and
//! column of the offending value.

pub mod mpc;
mod raw;
mod resolve;
pub mod units;

pub use mpc::{AdmmConfig, MpcConfig};
pub use resolve::{Axis, Constraints, ModelSpec, Precision, Spec};

use std::path::{Path, PathBuf};

/// A spec error located in its file. `Display` is one line:
/// `file:line:column: message`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}:{line}:{column}: {message}")]
pub struct SpecError {
    /// The spec file as given.
    pub file: PathBuf,
    /// 1-based line.
    pub line: usize,
    /// 1-based column.
    pub column: usize,
    /// What is wrong (one line).
    pub message: String,
}

/// Why a spec file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// I/O failure.
    #[error("{path}: cannot read: {source}")]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// Parse or validation failure.
    #[error(transparent)]
    Spec(#[from] SpecError),
}

pub(crate) fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

pub(crate) fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

impl Spec {
    /// Parses and validates spec `text`; `file` names it in errors and in the
    /// generated header.
    pub fn parse(file: &Path, text: &str) -> Result<Self, SpecError> {
        let raw: raw::RawSpec = toml::from_str(text).map_err(|e| {
            let (line, column) = e.span().map_or((1, 1), |s| line_col(text, s.start));
            SpecError {
                file: file.to_path_buf(),
                line,
                column,
                message: one_line(e.message()),
            }
        })?;
        resolve::resolve(file, text, raw)
    }

    /// Reads and validates a spec file.
    pub fn read(path: &Path) -> Result<Self, ReadError> {
        let text = std::fs::read_to_string(path).map_err(|source| ReadError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(Self::parse(path, &text)?)
    }
}
