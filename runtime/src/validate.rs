//! A full check of a [`Schedule`]'s data, for start-up and host tests.

use core::fmt;

use crate::scalar::{all_finite, Scalar};
use crate::schedule::Schedule;
use crate::FORMAT_VERSION;

/// What is wrong with a schedule's data (from [`Schedule::validate`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ScheduleError {
    /// `format_version` differs from [`FORMAT_VERSION`].
    FormatVersion {
        /// The schedule's version.
        found: u32,
    },
    /// More than 4 scheduling axes.
    TooManyAxes,
    /// An axis has no breakpoint.
    EmptyAxis {
        /// Axis index.
        axis: usize,
    },
    /// Breakpoint `index` of `axis` is not finite or not greater than the
    /// one before it.
    AxisNotIncreasing {
        /// Axis index.
        axis: usize,
        /// Index of the offending breakpoint.
        index: usize,
    },
    /// The product of the axis lengths overflows `usize`.
    TooManyNodes,
    /// A table does not hold one entry per node.
    TableLength {
        /// `"k"`, `"x_trim"` or `"u_trim"`.
        table: &'static str,
        /// Number of nodes.
        expected: usize,
        /// Entries in the table.
        found: usize,
    },
    /// A table entry is NaN or infinite.
    NonFinite {
        /// `"k"`, `"x_trim"` or `"u_trim"`.
        table: &'static str,
        /// Node index.
        node: usize,
    },
    /// A constraint row or bound is NaN or infinite.
    NonFiniteConstraint {
        /// Row index.
        row: usize,
    },
    /// A node's trim input fails [`crate::InputConstraints::is_feasible`].
    TrimInfeasible {
        /// Node index.
        node: usize,
    },
}

impl fmt::Display for ScheduleError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            ScheduleError::FormatVersion { found } => write!(
                f,
                "table format version {found}, runtime expects {FORMAT_VERSION}"
            ),
            ScheduleError::TooManyAxes => f.write_str("more than 4 scheduling axes"),
            ScheduleError::EmptyAxis { axis } => write!(f, "axis {axis} has no breakpoint"),
            ScheduleError::AxisNotIncreasing { axis, index } => write!(
                f,
                "axis {axis}: breakpoint {index} is not finite or not strictly increasing"
            ),
            ScheduleError::TooManyNodes => f.write_str("the grid has more nodes than usize holds"),
            ScheduleError::TableLength {
                table,
                expected,
                found,
            } => write!(
                f,
                "table {table} has {found} entries, the grid {expected} nodes"
            ),
            ScheduleError::NonFinite { table, node } => {
                write!(f, "table {table}: node {node} is not finite")
            }
            ScheduleError::NonFiniteConstraint { row } => {
                write!(f, "constraint row {row} is not finite")
            }
            ScheduleError::TrimInfeasible { node } => {
                write!(f, "the trim input of node {node} violates the constraints")
            }
        }
    }
}

impl<T: Scalar, const NX: usize, const NU: usize, const NS: usize, const NC: usize>
    Schedule<T, NX, NU, NS, NC>
{
    /// Checks everything the control path relies on: [`Schedule::layout_ok`],
    /// strictly increasing finite breakpoints, finite tables and constraints,
    /// and feasible node trims. `O(nodes * NX * NU)`: call it once at
    /// start-up, not in the loop. Returns the first problem found.
    pub fn validate(&self) -> Result<(), ScheduleError> {
        if self.format_version != FORMAT_VERSION {
            return Err(ScheduleError::FormatVersion {
                found: self.format_version,
            });
        }
        if NS > 4 {
            return Err(ScheduleError::TooManyAxes);
        }
        for (axis, b) in self.axes.iter().enumerate() {
            if b.is_empty() {
                return Err(ScheduleError::EmptyAxis { axis });
            }
            let mut prev: Option<T> = None;
            for (index, x) in b.iter().enumerate() {
                let increasing = prev.is_none_or(|p| *x > p);
                if !x.is_finite() || !increasing {
                    return Err(ScheduleError::AxisNotIncreasing { axis, index });
                }
                prev = Some(*x);
            }
        }
        let nodes = self.node_count().ok_or(ScheduleError::TooManyNodes)?;
        let lengths = [
            ("k", self.k.len()),
            ("x_trim", self.x_trim.len()),
            ("u_trim", self.u_trim.len()),
        ];
        for (table, found) in lengths {
            if found != nodes {
                return Err(ScheduleError::TableLength {
                    table,
                    expected: nodes,
                    found,
                });
            }
        }
        for (row, (g, h)) in self
            .constraints
            .g
            .iter()
            .zip(self.constraints.h.iter())
            .enumerate()
        {
            if !all_finite(g) || !h.is_finite() {
                return Err(ScheduleError::NonFiniteConstraint { row });
            }
        }
        for (node, ((k, x), u)) in self
            .k
            .iter()
            .zip(self.x_trim.iter())
            .zip(self.u_trim.iter())
            .enumerate()
        {
            if !k.iter().all(|row| all_finite(row)) {
                return Err(ScheduleError::NonFinite { table: "k", node });
            }
            if !all_finite(x) {
                return Err(ScheduleError::NonFinite {
                    table: "x_trim",
                    node,
                });
            }
            if !all_finite(u) {
                return Err(ScheduleError::NonFinite {
                    table: "u_trim",
                    node,
                });
            }
            if !self.constraints.is_feasible(u) {
                return Err(ScheduleError::TrimInfeasible { node });
            }
        }
        Ok(())
    }
}
