//! Continuous-time models `x' = f(x, u; params)` with named states and inputs,
//! and their exact Jacobians.

mod dual;
mod linear;
mod robofly;
mod trim_spec;

pub use dual::{Dual, DualN, Real};
pub use linear::{Linear, LinearError};
pub use robofly::{Drag, Robofly, RoboflyParams};
pub use trim_spec::TrimSpec;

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
/// by forward-mode dual numbers, [`LANES`] columns per evaluation.
pub fn jacobians<M: Dynamics + ?Sized>(model: &M, x: &[f64], u: &[f64]) -> (Mat<f64>, Mat<f64>) {
    let (n, m) = (model.nx(), model.nu());
    let mut a = Mat::<f64>::zeros(n, n);
    let mut b = Mat::<f64>::zeros(n, m);
    let vars: Vec<usize> = (0..n + m).collect();
    columns::<M, LANES>(model, x, u, &vars, false, |c, i, d| {
        if c < n {
            a[(i, c)] = d;
        } else {
            b[(i, c - n)] = d;
        }
    });
    (a, b)
}

/// [`jacobians`] into the column-major buffer `out` of `nx` rows: the
/// columns of `A`, then those of `B` (the same bits).
pub fn jacobians_into<M: Dynamics + ?Sized>(model: &M, x: &[f64], u: &[f64], out: &mut [f64]) {
    let (n, m) = (model.nx(), model.nu());
    let vars: Vec<usize> = (0..n + m).collect();
    columns::<M, LANES>(model, x, u, &vars, false, |c, i, d| out[c * n + i] = d);
}

/// `f(x, u)` followed by the model's outputs (see [`Dynamics::output_names`]).
pub fn extended_derivative<M: Dynamics + ?Sized>(model: &M, x: &[f64], u: &[f64]) -> Vec<f64> {
    let mut f = Vec::new();
    extended_derivative_into(model, x, u, &mut f);
    f
}

/// [`extended_derivative`] into `f` (resized to `nx` + outputs): the same
/// bits, without an allocation once `f` has the length.
pub fn extended_derivative_into<M: Dynamics + ?Sized>(
    model: &M,
    x: &[f64],
    u: &[f64],
    f: &mut Vec<f64>,
) {
    let n = model.nx();
    f.clear();
    f.resize(n + model.output_names().len(), 0.0);
    let (fx, fo) = f.split_at_mut(n);
    model.eval(x, u, fx);
    model.eval_outputs(x, u, fx, fo);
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
    let rows = model.nx() + model.output_names().len();
    let mut j = Mat::<f64>::zeros(rows, vars.len());
    columns::<M, LANES>(model, x, u, vars, true, |c, i, d| j[(i, c)] = d);
    j
}

/// [`extended_jacobian_columns`] into the column-major buffer `out` (one
/// column of `nx + outputs` rows per variable), for the trim's inner loop.
pub fn extended_jacobian_columns_into<M: Dynamics + ?Sized>(
    model: &M,
    x: &[f64],
    u: &[f64],
    vars: &[usize],
    out: &mut [f64],
) {
    let rows = model.nx() + model.output_names().len();
    columns::<M, LANES>(model, x, u, vars, true, |c, i, d| out[c * rows + i] = d);
}

/// Directions per dual evaluation: RoboFly's 13 Jacobian columns take four
/// evaluations instead of 13, its trims' three free variables one. Wider
/// lanes measured more instructions (2, 4, 8 lanes: 336, 329, 338 M for the
/// 21 x 21 envelope under callgrind; 333 M with one direction per pass).
pub const LANES: usize = 4;

/// Jacobian columns `vars` (variable `v < nx` is state `v`, else input `v -
/// nx`), `L` per evaluation: `put(column, row, derivative)` for the state
/// derivatives' rows, then the outputs' when `outputs` is set. Every column
/// is the same bits as a one-direction [`Dual`] pass (see [`DualN`]).
fn columns<M: Dynamics + ?Sized, const L: usize>(
    model: &M,
    x: &[f64],
    u: &[f64],
    vars: &[usize],
    outputs: bool,
    mut put: impl FnMut(usize, usize, f64),
) {
    let n = model.nx();
    let no = if outputs {
        model.output_names().len()
    } else {
        0
    };
    // the dual states, inputs and derivatives in one buffer, on the stack
    // at the sizes of the built-in models (this runs at every trim iteration
    // and grid node)
    const STACK: usize = 32;
    let len = x.len() + u.len() + n + no;
    let mut stack = [DualN::<L>::cst(0.0); STACK];
    let mut heap = Vec::new();
    let buf: &mut [DualN<L>] = if len <= STACK {
        &mut stack[..len]
    } else {
        heap.resize(len, DualN::<L>::cst(0.0));
        &mut heap
    };
    let (xd, rest) = buf.split_at_mut(x.len());
    let (ud, out) = rest.split_at_mut(u.len());
    for (d, &v) in xd.iter_mut().zip(x).chain(ud.iter_mut().zip(u)) {
        *d = DualN::cst(v);
    }
    // the direction of lane `lane` along variable `v`: 1 to seed, 0 to clear
    fn seed<const L: usize>(
        xd: &mut [DualN<L>],
        ud: &mut [DualN<L>],
        v: usize,
        lane: usize,
        d: f64,
    ) {
        let n = xd.len();
        let var = if v < n { &mut xd[v] } else { &mut ud[v - n] };
        var.eps[lane] = d;
    }
    for (chunk_no, chunk) in vars.chunks(L).enumerate() {
        for (lane, &v) in chunk.iter().enumerate() {
            seed(xd, ud, v, lane, 1.0);
        }
        let (fx, fo) = out.split_at_mut(n);
        model.eval(xd, ud, fx);
        if outputs {
            model.eval_outputs(xd, ud, fx, fo);
        }
        for (lane, &v) in chunk.iter().enumerate() {
            for (i, o) in out.iter().enumerate() {
                put(chunk_no * L + lane, i, o.eps[lane]);
            }
            seed(xd, ud, v, lane, 0.0);
        }
    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix;

    /// One [`Dual`] pass per column: the reference the lanes must match.
    fn one_direction(model: &Robofly, x: &[f64], u: &[f64], v: usize) -> Vec<f64> {
        let n = model.nx();
        let seed = |i: usize, w: f64| Dual::new(w, if i == v { 1.0 } else { 0.0 });
        let xd: Vec<Dual> = x.iter().enumerate().map(|(i, &w)| seed(i, w)).collect();
        let ud: Vec<Dual> = u.iter().enumerate().map(|(i, &w)| seed(n + i, w)).collect();
        let mut out = vec![Dual::cst(0.0); n];
        let mut outputs = vec![Dual::cst(0.0); model.output_names().len()];
        model.eval(&xd, &ud, &mut out);
        model.eval_outputs(&xd, &ud, &out, &mut outputs);
        out.iter().chain(&outputs).map(|d| d.eps).collect()
    }

    #[test]
    fn lanes_give_the_bits_of_one_direction_passes() {
        let model = Robofly::default();
        let (n, m) = (model.nx(), model.nu());
        let mut rng = SplitMix::new(7);
        for _ in 0..50 {
            let x: Vec<f64> = (0..n).map(|_| 0.5 * rng.symmetric()).collect();
            let u: Vec<f64> = (0..m).map(|_| 100.0 + 100.0 * rng.symmetric()).collect();
            // every column, a subset in a scrambled order, and one column
            let all: Vec<usize> = (0..n + m).collect();
            for vars in [all, vec![12, 3, 7, 0, 11], vec![5]] {
                let j = extended_jacobian_columns(&model, &x, &u, &vars);
                for (c, &v) in vars.iter().enumerate() {
                    let want = one_direction(&model, &x, &u, v);
                    for (i, w) in want.iter().enumerate() {
                        assert_eq!(j[(i, c)].to_bits(), w.to_bits(), "row {i}, variable {v}");
                    }
                }
            }
            let (a, b) = jacobians(&model, &x, &u);
            for v in 0..n + m {
                let want = one_direction(&model, &x, &u, v);
                for i in 0..n {
                    let got = if v < n { a[(i, v)] } else { b[(i, v - n)] };
                    assert_eq!(got.to_bits(), want[i].to_bits(), "row {i}, variable {v}");
                }
            }
        }
    }
}
