//! `x' = A x + B u`: a model given by its matrices.

use super::{Dynamics, Real};
use faer::Mat;

/// A linear model with user-supplied matrices and generated names
/// (`x0, x1, ...`, `u0, u1, ...`) unless names are given.
#[derive(Debug, Clone)]
pub struct Linear {
    a: Mat<f64>,
    b: Mat<f64>,
    states: Vec<String>,
    inputs: Vec<String>,
    state_units: Vec<String>,
    input_units: Vec<String>,
}

/// Why a linear model could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LinearError {
    /// `A` is not square, or `B` has a different number of rows.
    #[error("linear model: A is {a_rows}x{a_cols} and B is {b_rows}x{b_cols}; A must be square and B must have as many rows as A")]
    Shape {
        /// Rows of A.
        a_rows: usize,
        /// Columns of A.
        a_cols: usize,
        /// Rows of B.
        b_rows: usize,
        /// Columns of B.
        b_cols: usize,
    },
    /// A name list has the wrong length.
    #[error("linear model: {what} has {found} names, expected {expected}")]
    Names {
        /// `states` or `inputs`.
        what: &'static str,
        /// Names given.
        found: usize,
        /// Names needed.
        expected: usize,
    },
    /// A matrix entry is NaN or infinite.
    #[error("linear model: {matrix}[{row}][{col}] is not finite")]
    NonFinite {
        /// `A` or `B`.
        matrix: &'static str,
        /// Row (0-based).
        row: usize,
        /// Column (0-based).
        col: usize,
    },
}

impl Linear {
    /// Builds the model; `names` optionally gives state and input names.
    pub fn new(
        a: Mat<f64>,
        b: Mat<f64>,
        names: Option<(Vec<String>, Vec<String>)>,
    ) -> Result<Self, LinearError> {
        if a.nrows() != a.ncols() || b.nrows() != a.nrows() {
            return Err(LinearError::Shape {
                a_rows: a.nrows(),
                a_cols: a.ncols(),
                b_rows: b.nrows(),
                b_cols: b.ncols(),
            });
        }
        for (name, m) in [("A", &a), ("B", &b)] {
            for j in 0..m.ncols() {
                for i in 0..m.nrows() {
                    if !m[(i, j)].is_finite() {
                        return Err(LinearError::NonFinite {
                            matrix: name,
                            row: i,
                            col: j,
                        });
                    }
                }
            }
        }
        let (n, m) = (a.nrows(), b.ncols());
        let (states, inputs) = match names {
            Some((s, i)) => {
                if s.len() != n {
                    return Err(LinearError::Names {
                        what: "states",
                        found: s.len(),
                        expected: n,
                    });
                }
                if i.len() != m {
                    return Err(LinearError::Names {
                        what: "inputs",
                        found: i.len(),
                        expected: m,
                    });
                }
                (s, i)
            }
            None => (
                (0..n).map(|i| format!("x{i}")).collect(),
                (0..m).map(|i| format!("u{i}")).collect(),
            ),
        };
        Ok(Self {
            a,
            b,
            states,
            inputs,
            state_units: vec![String::new(); n],
            input_units: vec![String::new(); m],
        })
    }

    /// The state matrix.
    pub fn a(&self) -> &Mat<f64> {
        &self.a
    }

    /// The input matrix.
    pub fn b(&self) -> &Mat<f64> {
        &self.b
    }
}

impl Dynamics for Linear {
    fn state_names(&self) -> &[String] {
        &self.states
    }
    fn input_names(&self) -> &[String] {
        &self.inputs
    }
    fn state_units(&self) -> &[String] {
        &self.state_units
    }
    fn input_units(&self) -> &[String] {
        &self.input_units
    }
    fn eval<T: Real>(&self, x: &[T], u: &[T], xdot: &mut [T]) {
        for (i, xd) in xdot.iter_mut().enumerate() {
            let mut s = T::cst(0.0);
            for (j, xj) in x.iter().enumerate() {
                s += T::cst(self.a[(i, j)]) * *xj;
            }
            for (j, uj) in u.iter().enumerate() {
                s += T::cst(self.b[(i, j)]) * *uj;
            }
            *xd = s;
        }
    }
}
