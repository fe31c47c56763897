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
pub use mpc::{AdmmConfig, MpcConfig, MpcSchedule};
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

impl Constraints {
    /// The box `lower <= u <= upper` (SI input units, one entry per input):
    /// per input a lower row `-u_i <= -lower_i`, then an upper row `u_i <=
    /// upper_i`, as the spec's `box` writes them; an infinite side has no
    /// row (so that two infinite sides leave the input free, and an
    /// all-infinite box is no constraint). Labels read `u2 >= -0.5`.
    ///
    /// Fails when the slices differ in length, or when a bound is NaN,
    /// `lower_i >= upper_i`, `lower_i = +inf` or `upper_i = -inf`.
    pub fn input_box(lower: &[f64], upper: &[f64]) -> Result<Self, BoxError> {
        if lower.len() != upper.len() {
            return Err(BoxError::Lengths {
                lower: lower.len(),
                upper: upper.len(),
            });
        }
        let nu = lower.len();
        let bounds: Vec<(usize, f64, f64)> = (0..nu).map(|i| (i, lower[i], upper[i])).collect();
        let rows = box_rows(nu, &bounds, "u")?;
        Ok(Self::new(rows.g, rows.h, rows.labels))
    }
}

/// Why a box of limits could not be built. `Display` is one line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BoxError {
    /// The lower and upper bounds differ in length.
    #[error("{lower} lower bounds but {upper} upper bounds")]
    Lengths {
        /// Lower bounds given.
        lower: usize,
        /// Upper bounds given.
        upper: usize,
    },
    /// A bound is NaN, or the box is empty along one variable.
    #[error("bounds of {variable}: need lower < upper, got [{lower}, {upper}]")]
    Empty {
        /// The variable, e.g. `u1` or `x4`.
        variable: String,
        /// Its lower bound.
        lower: f64,
        /// Its upper bound.
        upper: f64,
    },
    /// A state index beyond the state count.
    #[error("state index {index} is out of range: the model has {states} states")]
    Index {
        /// The index given.
        index: usize,
        /// The number of states.
        states: usize,
    },
    /// A variable is bounded twice.
    #[error("{variable} is bounded twice")]
    Duplicate {
        /// The variable, e.g. `x4`.
        variable: String,
    },
    /// Every bound is infinite: no row (state limits need at least one).
    #[error("every bound is infinite: the state limits would have no row")]
    NoRows,
}

/// The rows `g x <= h` of a box, with a label per row.
pub(crate) struct BoxRows {
    /// `rows x n`.
    pub g: Mat<f64>,
    /// Bounds.
    pub h: Vec<f64>,
    /// Labels.
    pub labels: Vec<String>,
}

/// The rows of a box over `n` variables named `{prefix}{i}`: per bounded
/// variable a lower row then an upper row, infinite sides skipped.
pub(crate) fn box_rows(
    n: usize,
    bounds: &[(usize, f64, f64)],
    prefix: &str,
) -> Result<BoxRows, BoxError> {
    let (mut rows, mut h, mut labels) = (Vec::new(), Vec::new(), Vec::new());
    let mut seen = vec![false; n];
    for &(i, lo, hi) in bounds {
        let variable = format!("{prefix}{i}");
        let Some(s) = seen.get_mut(i) else {
            return Err(BoxError::Index {
                index: i,
                states: n,
            });
        };
        if *s {
            return Err(BoxError::Duplicate { variable });
        }
        *s = true;
        // also [inf, inf] and [-inf, -inf]
        if lo.is_nan() || hi.is_nan() || lo >= hi {
            return Err(BoxError::Empty {
                variable,
                lower: lo,
                upper: hi,
            });
        }
        for (sign, bound, op) in [(-1.0, lo, ">="), (1.0, hi, "<=")] {
            if bound.is_finite() {
                let mut row = vec![0.0; n];
                row[i] = sign;
                rows.push(row);
                // +0.0, never -0.0, for a bound at zero
                h.push(0.0 + sign * bound);
                labels.push(format!("{variable} {op} {bound}"));
            }
        }
    }
    Ok(BoxRows {
        g: Mat::from_fn(h.len(), n, |i, j| rows[i][j]),
        h,
        labels,
    })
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
