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

mod ctx;
pub mod mpc;
mod raw;
mod resolve;
pub mod state_limits;
pub mod units;

use crate::model::{Linear, Model, TrimSpec};
use faer::Mat;
pub use mpc::{AdmmConfig, MpcConfig};
pub use state_limits::StateLimits;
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

/// Floating-point type of the generated tables.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Precision {
    /// `f32` (default; the Cortex-M4F has a single-precision FPU).
    F32,
    /// `f64`.
    F64,
}

/// One scheduling variable.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// State or input name.
    pub variable: String,
    /// Index in the state vector (`Some`) or `None` for an input.
    pub state_index: Option<usize>,
    /// Index in the input vector when the variable is an input.
    pub input_index: Option<usize>,
    /// Unit the breakpoints were written in.
    pub unit: String,
    /// SI value of one written unit.
    pub factor: f64,
    /// Breakpoints in SI units, strictly increasing.
    pub breakpoints: Vec<f64>,
}

/// Input constraints `G u <= h` (box bounds included as rows), SI units.
#[derive(Debug, Clone, PartialEq)]
pub struct Constraints {
    /// `nc x nu`.
    pub g: Mat<f64>,
    /// `nc`.
    pub h: Vec<f64>,
    /// Human-readable description of each row (e.g. `A <= 250`).
    pub labels: Vec<String>,
    /// The same set as lower bounds plus one coupled row, when it has that
    /// structure (RoboFly's does; see
    /// [`crate::limits::recognize_coupled`]): the scheduled law
    /// then projects in closed form (`gainsched_runtime::CoupledBox`).
    pub closed_form: Option<crate::limits::Coupled>,
}

impl Constraints {
    /// The constraints `g u <= h`, with their closed form when recognized.
    pub fn new(g: Mat<f64>, h: Vec<f64>, labels: Vec<String>) -> Self {
        let closed_form = crate::limits::recognize_coupled(&g, &h);
        Self {
            g,
            h,
            labels,
            closed_form,
        }
    }
}

/// The model of a spec.
#[derive(Debug, Clone)]
pub enum ModelSpec {
    /// A nonlinear model trimmed at every grid point.
    Nonlinear(Model),
    /// Linear models: one for every grid point, or one for all.
    Linear(Vec<Linear>),
}

/// A validated schedule spec, in SI units.
#[derive(Debug, Clone)]
pub struct Spec {
    /// The spec file as given (for messages and the generated header).
    pub file: PathBuf,
    /// SHA-256 of the spec text, lower-case hex.
    pub sha256: String,
    /// Module name of the generated file.
    pub name: String,
    /// Controller rate in Hz; `None` designs in continuous time.
    pub rate_hz: Option<f64>,
    /// Model.
    pub model: ModelSpec,
    /// State weight in SI units.
    pub q: Mat<f64>,
    /// Input weight in SI units.
    pub r: Mat<f64>,
    /// Scheduling axes.
    pub axes: Vec<Axis>,
    /// Trim definition (the axes' values are added per grid point).
    pub trim: TrimSpec,
    /// Input constraints.
    pub constraints: Constraints,
    /// Table precision.
    pub precision: Precision,
    /// The `[mpc]` section, if any.
    pub mpc: Option<MpcConfig>,
    /// State names.
    pub states: Vec<String>,
    /// Input names.
    pub inputs: Vec<String>,
    /// SI units of the states.
    pub state_units: Vec<String>,
    /// SI units of the inputs.
    pub input_units: Vec<String>,
}

impl Spec {
    /// Number of grid nodes.
    pub fn grid_size(&self) -> usize {
        self.axes.iter().map(|a| a.breakpoints.len()).product()
    }

    /// The label of the operating point at scheduling `values` (SI), for
    /// messages, in the spec's units: `u=0.25 m/s, theta=-10 deg`.
    pub fn label(&self, values: &[f64]) -> String {
        self.axes
            .iter()
            .zip(values)
            .map(|(ax, v)| {
                // rounded for reading; the tables keep the exact values
                let shown = ((v / ax.factor) * 1e6).round() / 1e6;
                if ax.unit == "si" {
                    format!("{}={shown}", ax.variable)
                } else {
                    format!("{}={shown} {}", ax.variable, ax.unit)
                }
            })
            .collect::<Vec<_>>()
            .join(", ")
    }
}
