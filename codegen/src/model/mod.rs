//! Continuous-time models `x' = f(x, u; params)` with named states and inputs,
//! and their exact Jacobians.

mod dual;
mod linear;
mod robofly;

pub use dual::{Dual, Real};
pub use linear::{Linear, LinearError};
pub use robofly::{Drag, Robofly, RoboflyParams};

use faer::Mat;

/// A continuous-time model. `eval` is generic over the scalar so that the same
/// code gives values (`f64`) and exact derivatives ([`Dual`]).
pub trait Dynamics {
    /// State names, in vector order.
    fn state_names(&self) -> &[String];
    /// Input names, in vector order.
    fn input_names(&self) -> &[String];
    /// Units of each state (for reports), in vector order.
    fn state_units(&self) -> &[String];
    /// Units of each input (for reports), in vector order.
    fn input_units(&self) -> &[String];
    /// Writes `f(x, u)` into `xdot`. Slices have the lengths of the names.
    fn eval<T: Real>(&self, x: &[T], u: &[T], xdot: &mut [T]);

    /// Names of derived quantities a trim may target besides the state
    /// derivatives (e.g. RoboFly's world-frame vertical acceleration).
    fn output_names(&self) -> &[String] {
        &[]
    }
    /// Writes the outputs at `(x, u)` into `out`, given `xdot = f(x, u)`.
    fn eval_outputs<T: Real>(&self, _x: &[T], _u: &[T], _xdot: &[T], _out: &mut [T]) {}

    /// Number of states.
    fn nx(&self) -> usize {
        self.state_names().len()
    }
    /// Number of inputs.
    fn nu(&self) -> usize {
        self.input_names().len()
    }
}

/// `f(x, u)` in `f64`.
pub fn derivative<M: Dynamics + ?Sized>(model: &M, x: &[f64], u: &[f64]) -> Vec<f64> {
    let mut xdot = vec![0.0; model.nx()];
    model.eval(x, u, &mut xdot);
    xdot
}

/// Exact Jacobians `A = df/dx` (nx x nx) and `B = df/du` (nx x nu) at `(x, u)`,
/// one forward-mode dual pass per column.
pub fn jacobians<M: Dynamics + ?Sized>(model: &M, x: &[f64], u: &[f64]) -> (Mat<f64>, Mat<f64>) {
    let (n, m) = (model.nx(), model.nu());
    let mut a = Mat::<f64>::zeros(n, n);
    let mut b = Mat::<f64>::zeros(n, m);
    let mut out = vec![Dual::cst(0.0); n];
    for j in 0..n + m {
        let xd: Vec<Dual> = x
            .iter()
            .enumerate()
            .map(|(i, &v)| Dual::new(v, if i == j { 1.0 } else { 0.0 }))
            .collect();
        let ud: Vec<Dual> = u
            .iter()
            .enumerate()
            .map(|(i, &v)| Dual::new(v, if n + i == j { 1.0 } else { 0.0 }))
            .collect();
        model.eval(&xd, &ud, &mut out);
        for (i, o) in out.iter().enumerate() {
            if j < n {
                a[(i, j)] = o.eps;
            } else {
                b[(i, j - n)] = o.eps;
            }
        }
    }
    (a, b)
}

/// `f(x, u)` followed by the model's outputs (see [`Dynamics::output_names`]).
pub fn extended_derivative<M: Dynamics + ?Sized>(model: &M, x: &[f64], u: &[f64]) -> Vec<f64> {
    let n = model.nx();
    let mut f = vec![0.0; n + model.output_names().len()];
    let (fx, fo) = f.split_at_mut(n);
    model.eval(x, u, fx);
    model.eval_outputs(x, u, fx, fo);
    f
}

/// Selected columns of the Jacobian of [`extended_derivative`] (the state
/// derivatives' rows, then the outputs'), exact by dual numbers; variable
/// `v < nx` is state `v`, otherwise input `v - nx`.
pub fn extended_jacobian_columns<M: Dynamics + ?Sized>(
    model: &M,
    x: &[f64],
    u: &[f64],
    vars: &[usize],
) -> Mat<f64> {
    let n = model.nx();
    let no = model.output_names().len();
    let mut j = Mat::<f64>::zeros(n + no, vars.len());
    let mut out = vec![Dual::cst(0.0); n];
    let mut outputs = vec![Dual::cst(0.0); no];
    let mut xd: Vec<Dual> = x.iter().map(|&v| Dual::cst(v)).collect();
    let mut ud: Vec<Dual> = u.iter().map(|&v| Dual::cst(v)).collect();
    for (c, &v) in vars.iter().enumerate() {
        let seed = |d: &mut Dual, on: bool| d.eps = if on { 1.0 } else { 0.0 };
        if v < n {
            seed(&mut xd[v], true);
        } else {
            seed(&mut ud[v - n], true);
        }
        model.eval(&xd, &ud, &mut out);
        model.eval_outputs(&xd, &ud, &out, &mut outputs);
        for (i, o) in out.iter().chain(outputs.iter()).enumerate() {
            j[(i, c)] = o.eps;
        }
        if v < n {
            seed(&mut xd[v], false);
        } else {
            seed(&mut ud[v - n], false);
        }
    }
    j
}

/// The built-in models.
#[derive(Debug, Clone)]
pub enum Model {
    /// The UW RoboFly (MODEL.md), on the paper's 10-state controller vector.
    Robofly(Robofly),
    /// `x' = A x + B u` with user matrices.
    Linear(Linear),
}

impl Dynamics for Model {
    fn state_names(&self) -> &[String] {
        match self {
            Model::Robofly(m) => m.state_names(),
            Model::Linear(m) => m.state_names(),
        }
    }
    fn input_names(&self) -> &[String] {
        match self {
            Model::Robofly(m) => m.input_names(),
            Model::Linear(m) => m.input_names(),
        }
    }
    fn state_units(&self) -> &[String] {
        match self {
            Model::Robofly(m) => m.state_units(),
            Model::Linear(m) => m.state_units(),
        }
    }
    fn input_units(&self) -> &[String] {
        match self {
            Model::Robofly(m) => m.input_units(),
            Model::Linear(m) => m.input_units(),
        }
    }
    fn eval<T: Real>(&self, x: &[T], u: &[T], xdot: &mut [T]) {
        match self {
            Model::Robofly(m) => m.eval(x, u, xdot),
            Model::Linear(m) => m.eval(x, u, xdot),
        }
    }
    fn output_names(&self) -> &[String] {
        match self {
            Model::Robofly(m) => m.output_names(),
            Model::Linear(m) => m.output_names(),
        }
    }
    fn eval_outputs<T: Real>(&self, x: &[T], u: &[T], xdot: &[T], out: &mut [T]) {
        match self {
            Model::Robofly(m) => m.eval_outputs(x, u, xdot, out),
            Model::Linear(m) => m.eval_outputs(x, u, xdot, out),
        }
    }
}
