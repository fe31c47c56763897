//! The grid pipeline: at every node of the spec's grid, trim (warm-started
//! along the last axis) -> exact linearization -> zero-order hold -> Riccati
//! -> checks; then the frozen-parameter check at every cell midpoint with the
//! interpolated gain.
//!
//! Nodes run in parallel (rayon), but every number depends only on the spec:
//! each line along the last axis is trimmed in order from the spec's initial
//! guess, whichever thread runs it, and everything after the trim is per node.
//! So the results are bit-identical for any thread count.

use crate::design::certify;
use crate::design::point::{
    design_point, OperatingPoint, Plant, PointError, PointRequest, TrimLimits, Weights,
};
use crate::design::riccati::{self, RiccatiSolution};
use crate::design::TimeDomain;
use crate::linalg::dense;
use crate::linearize::{zoh_exp, zoh_parts};
use crate::model::{self, Dynamics, Model, TrimSpec};
use crate::spec::{ModelSpec, Spec};
use crate::trim::trim;
use faer::{Mat, MatRef};
use rayon::prelude::*;
use serde_json::{json, Value};

/// Everything computed at one grid node.
#[derive(Debug, Clone)]
pub struct NodeResult {
    /// Multi-index of the node (one entry per axis).
    pub index: Vec<usize>,
    /// Scheduling values, SI.
    pub values: Vec<f64>,
    /// Label for messages, in the spec's units (e.g. `u=0.25 m/s, theta=-10 deg`).
    pub label: String,
    /// Trim state.
    pub x_trim: Vec<f64>,
    /// Trim input.
    pub u_trim: Vec<f64>,
    /// `max |f_target|` at the trim.
    pub trim_residual: f64,
    /// Non-vanishing non-target derivatives at the trim.
    pub remaining: Vec<(String, f64)>,
    /// Continuous-time Jacobians.
    pub a: Mat<f64>,
    /// Continuous-time input Jacobian.
    pub b: Mat<f64>,
    /// Matrices of the design (ZOH at the rate, or continuous).
    pub design_a: Mat<f64>,
    /// Input matrix of the design.
    pub design_b: Mat<f64>,
    /// Riccati solution.
    pub lqr: RiccatiSolution,
}

/// The frozen-parameter check at a cell midpoint.
#[derive(Debug, Clone)]
pub struct MidpointCheck {
    /// Label of the midpoint.
    pub label: String,
    /// Spectral abscissa (continuous) or radius (discrete) of the loop
    /// closed with the interpolated gain.
    pub margin: f64,
}

/// The pipeline's result.
#[derive(Debug, Clone)]
pub struct GridResult {
    /// Nodes in table order (last axis fastest).
    pub nodes: Vec<NodeResult>,
    /// One check per cell (empty when every axis has a single breakpoint).
    pub midpoints: Vec<MidpointCheck>,
    /// Continuous or discrete design.
    pub domain: TimeDomain,
}

/// A failure at one point.
#[derive(Debug, Clone, PartialEq)]
pub struct PointFailure {
    /// Label of the point.
    pub label: String,
    /// Cause.
    pub cause: NodeError,
}

/// Why a grid node or a cell midpoint failed. `Display` is one line,
/// without the point's label ([`PointFailure`] has it).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NodeError {
    /// The design at the point failed (trim, limits, discretization,
    /// Riccati).
    #[error(transparent)]
    Point(#[from] PointError),
    /// The closed loop's eigenvalues at a midpoint did not converge.
    #[error("eigenvalues did not converge")]
    Eigenvalues,
    /// The loop closed with the interpolated gain at a midpoint is unstable.
    #[error(
        "the loop closed with the interpolated gain is unstable: {measure} {margin:.6} \
         (must be {bound}); refine the grid there"
    )]
    Unstable {
        /// `spectral abscissa` or `spectral radius`.
        measure: &'static str,
        /// Its value.
        margin: f64,
        /// `< 0` or `< 1`.
        bound: &'static str,
    },
}

/// All failing points, listed at once.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}", self.describe())]
pub struct GridError {
    /// The spec file.
    pub file: String,
    /// Every failure.
    pub failures: Vec<PointFailure>,
}

impl GridError {
    fn describe(&self) -> String {
        let list: Vec<String> = self
            .failures
            .iter()
            .map(|f| format!("at {}: {}", f.label, f.cause))
            .collect();
        format!(
            "{}: {} grid point(s) failed: {}",
            self.file,
            self.failures.len(),
            list.join("; ")
        )
    }
}

/// Multi-indices of the grid in table order (last axis fastest).
pub fn node_indices(dims: &[usize]) -> Vec<Vec<usize>> {
    let total: usize = dims.iter().product();
    (0..total)
        .map(|mut flat| {
            let mut idx = vec![0; dims.len()];
            for (d, &n) in dims.iter().enumerate().rev() {
                idx[d] = flat % n;
                flat /= n;
            }
            idx
        })
        .collect()
}

/// Sets the scheduling variables of `ts` to `values` (the keys are cloned
/// only the first time: every grid point reuses one spec).
fn set_scheduling(ts: &mut TrimSpec, spec: &Spec, values: &[f64]) {
    for (ax, &v) in spec.axes.iter().zip(values) {
        match ts.values.get_mut(&ax.variable) {
            Some(slot) => *slot = v,
            None => {
                ts.values.insert(ax.variable.clone(), v);
            }
        }
    }
}

/// A node after the first pass: its trim found (nonlinear models) or its
/// matrices picked (linear ones).
struct Trimmed<'a> {
    values: Vec<f64>,
    /// The node's label (made once, for the trim's messages and the result).
    label: String,
    /// [`Plant::Trimmed`] or [`Plant::Linear`].
    plant: Plant<'a, Model>,
}

/// The first pass over one line along the last axis, whose first node has
/// the flat index `first`: the trims in order, each starting from the
/// previous node's (the spec's initial guess for the first, and after a
/// failed trim), so a line's trims depend only on the spec, whichever
/// thread runs it.
fn trim_line<'a>(
    spec: &'a Spec,
    first: usize,
    line: &[Vec<usize>],
) -> Vec<Result<Trimmed<'a>, PointFailure>> {
    let mut out = Vec::with_capacity(line.len());
    let mut warm: Option<Vec<f64>> = None;
    let mut ts = spec.trim.clone();
    for (k, idx) in line.iter().enumerate() {
        let values: Vec<f64> = spec
            .axes
            .iter()
            .zip(idx)
            .map(|(a, &i)| a.breakpoints[i])
            .collect();
        let label = spec.label(&values);
        let plant = match &spec.model {
            ModelSpec::Nonlinear(model) => {
                set_scheduling(&mut ts, spec, &values);
                match trim(model, &ts, &label, warm.as_deref()) {
                    Ok(tp) => {
                        warm = Some(tp.free_values.clone());
                        Plant::Trimmed { model, trim: tp }
                    }
                    Err(e) => {
                        out.push(Err(PointFailure {
                            label,
                            cause: PointError::Trim(e).into(),
                        }));
                        continue;
                    }
                }
            }
            ModelSpec::Linear(ms) => {
                let m = if ms.len() == 1 {
                    &ms[0]
                } else {
                    &ms[first + k]
                };
                Plant::Linear { a: m.a(), b: m.b() }
            }
        };
        out.push(Ok(Trimmed {
            values,
            label,
            plant,
        }));
    }
    out
}

/// The rest of a node's design, from its first pass: [`design_point`].
fn design_trimmed(
    spec: &Spec,
    weights: Option<&riccati::Weights>,
    idx: &[usize],
    t: Trimmed<'_>,
) -> Result<NodeResult, PointFailure> {
    let op = design_node(spec, weights, &t.label, t.plant).map_err(|e| PointFailure {
        label: t.label.clone(),
        cause: e.into(),
    })?;
    Ok(NodeResult {
        index: idx.to_vec(),
        values: t.values,
        label: t.label,
        x_trim: op.trim.x,
        u_trim: op.trim.u,
        trim_residual: op.trim.target_residual,
        remaining: op.trim.remaining,
        a: op.a,
        b: op.b,
        design_a: op.design_a,
        design_b: op.design_b,
        lqr: op.lqr,
    })
}

/// [`design_point`] at one node, with the spec's limits, rate and weights.
fn design_node<M: Dynamics + ?Sized>(
    spec: &Spec,
    weights: Option<&riccati::Weights>,
    label: &str,
    plant: Plant<'_, M>,
) -> Result<OperatingPoint, PointError> {
    design_point(PointRequest {
        plant,
        label,
        limits: Some(TrimLimits {
            constraints: &spec.constraints,
            inputs: &spec.inputs,
        }),
        rate_hz: spec.rate_hz,
        weights: match weights {
            Some(w) => Weights::Checked(w),
            // weights that fail their checks: the plain solve reports why,
            // at every node, as it would without the shared check
            None => Weights::Unchecked {
                q: spec.q.as_ref(),
                r: spec.r.as_ref(),
            },
        },
    })
}

/// Runs the pipeline over the whole grid. Lists every failing point.
pub fn run(spec: &Spec) -> Result<GridResult, GridError> {
    let dims: Vec<usize> = spec.axes.iter().map(|a| a.breakpoints.len()).collect();
    let indices = node_indices(&dims);
    let last = *dims.last().unwrap_or(&1);
    let lines: Vec<&[Vec<usize>]> = indices.chunks(last).collect();
    let domain = if spec.rate_hz.is_some() {
        TimeDomain::Discrete
    } else {
        TimeDomain::Continuous
    };
    // Q and R are the same at every node: checked once
    let weights = riccati::Weights::new(spec.q.as_ref(), spec.r.as_ref(), None).ok();
    // the trims along each line in order (lines in parallel), then every
    // node's design in parallel
    let trims: Vec<Result<Trimmed<'_>, PointFailure>> = lines
        .par_iter()
        .enumerate()
        .map(|(l, line)| trim_line(spec, l * last, line))
        .collect::<Vec<_>>()
        .into_iter()
        .flatten()
        .collect();
    let results: Vec<Result<NodeResult, PointFailure>> = trims
        .into_par_iter()
        .zip(indices.par_iter())
        .map(|(t, idx)| design_trimmed(spec, weights.as_ref(), idx, t?))
        .collect();
    let file = spec.file.display().to_string();
    let failures: Vec<PointFailure> = results
        .iter()
        .filter_map(|r| r.as_ref().err().cloned())
        .collect();
    if !failures.is_empty() {
        return Err(GridError { file, failures });
    }
    let nodes: Vec<NodeResult> = results.into_iter().filter_map(Result::ok).collect();
    let midpoints = midpoint_checks(spec, &dims, &nodes, domain)?;
    Ok(GridResult {
        nodes,
        midpoints,
        domain,
    })
}

/// Frozen-parameter check: at every cell midpoint, trim and linearize the
/// model there and close the loop with the multilinearly interpolated gain
/// (the average of the cell's corner gains, as the runtime computes it).
fn midpoint_checks(
    spec: &Spec,
    dims: &[usize],
    nodes: &[NodeResult],
    domain: TimeDomain,
) -> Result<Vec<MidpointCheck>, GridError> {
    let cell_dims: Vec<usize> = dims.iter().map(|&d| d.saturating_sub(1).max(1)).collect();
    if dims.iter().all(|&d| d == 1) {
        return Ok(Vec::new());
    }
    let strides: Vec<usize> = (0..dims.len())
        .map(|d| dims[d + 1..].iter().product())
        .collect();
    let cells = node_indices(&cell_dims);
    let results: Vec<Result<MidpointCheck, PointFailure>> = cells
        .par_iter()
        .map_init(
            || spec.trim.clone(),
            |ts, cell| {
                // corners of the cell (axes with one breakpoint contribute one)
                let mut corners = vec![0usize];
                for (d, &c) in cell.iter().enumerate() {
                    let step = if dims[d] > 1 { 1 } else { 0 };
                    corners = corners
                        .iter()
                        .flat_map(|&base| {
                            let lo = base + c * strides[d];
                            if step == 0 {
                                vec![lo]
                            } else {
                                vec![lo, lo + strides[d]]
                            }
                        })
                        .collect();
                }
                let w = 1.0 / corners.len() as f64;
                let values: Vec<f64> = spec
                    .axes
                    .iter()
                    .zip(cell)
                    .map(|(a, &c)| {
                        if a.breakpoints.len() > 1 {
                            0.5 * (a.breakpoints[c] + a.breakpoints[c + 1])
                        } else {
                            a.breakpoints[0]
                        }
                    })
                    .collect();
                let lbl = format!("midpoint {}", spec.label(&values));
                let fail = |cause: NodeError| PointFailure {
                    label: lbl.clone(),
                    cause,
                };
                let avg = |get: &dyn Fn(&NodeResult) -> Vec<f64>| -> Vec<f64> {
                    let mut acc = vec![0.0; get(&nodes[corners[0]]).len()];
                    for &c in &corners {
                        for (a, v) in acc.iter_mut().zip(get(&nodes[c])) {
                            *a += w * v;
                        }
                    }
                    acc
                };
                let (x, u) = match &spec.model {
                    ModelSpec::Nonlinear(model) => {
                        set_scheduling(ts, spec, &values);
                        let warm: Vec<f64> = avg(&|n: &NodeResult| free_values(spec, model, n));
                        let tp = trim(model, ts, &lbl, Some(&warm))
                            .map_err(|e| fail(PointError::Trim(e).into()))?;
                        (tp.x, tp.u)
                    }
                    ModelSpec::Linear(_) => {
                        (vec![0.0; spec.states.len()], vec![0.0; spec.inputs.len()])
                    }
                };
                // the corners' gains averaged entry by entry, in corner order
                let (ns, ni) = (spec.states.len(), spec.inputs.len());
                let mut k = dense::pool::take(ni * ns);
                for &c in &corners {
                    let kc = nodes[c].lqr.k.as_ref();
                    for (j, col) in k.chunks_exact_mut(ni.max(1)).enumerate() {
                        for (i, x) in col.iter_mut().enumerate() {
                            *x += w * kc[(i, j)];
                        }
                    }
                }
                let kr = MatRef::from_column_major_slice(&k, ni, ns);
                let margin = match &spec.model {
                    ModelSpec::Nonlinear(model) => {
                        let mut jac = dense::pool::take(ns * (ns + ni));
                        model::jacobians_into(model, &x, &u, &mut jac);
                        let a = MatRef::from_column_major_slice(&jac[..ns * ns], ns, ns);
                        let b = MatRef::from_column_major_slice(&jac[ns * ns..], ns, ni);
                        let margin = frozen_margin(spec, domain, a, b, kr);
                        dense::pool::give(jac);
                        margin
                    }
                    ModelSpec::Linear(ms) if ms.len() == 1 => {
                        frozen_margin(spec, domain, ms[0].a().as_ref(), ms[0].b().as_ref(), kr)
                    }
                    ModelSpec::Linear(ms) => {
                        // interpolate the user's matrices like the gain
                        let mut a = Mat::<f64>::zeros(ns, ns);
                        let mut b = Mat::<f64>::zeros(ns, ni);
                        for &c in &corners {
                            a = dense::axpy(a.as_ref(), w, ms[c].a().as_ref());
                            b = dense::axpy(b.as_ref(), w, ms[c].b().as_ref());
                        }
                        frozen_margin(spec, domain, a.as_ref(), b.as_ref(), kr)
                    }
                };
                dense::pool::give(k);
                let margin = margin.map_err(fail)?;
                let stable = match domain {
                    TimeDomain::Continuous => margin < 0.0,
                    TimeDomain::Discrete => margin < 1.0,
                };
                if !stable {
                    let (m, bound) = match domain {
                        TimeDomain::Continuous => ("spectral abscissa", "< 0"),
                        TimeDomain::Discrete => ("spectral radius", "< 1"),
                    };
                    return Err(fail(NodeError::Unstable {
                        measure: m,
                        margin,
                        bound,
                    }));
                }
                Ok(MidpointCheck { label: lbl, margin })
            },
        )
        .collect();
    let failures: Vec<PointFailure> = results
        .iter()
        .filter_map(|r| r.as_ref().err().cloned())
        .collect();
    if !failures.is_empty() {
        return Err(GridError {
            file: spec.file.display().to_string(),
            failures,
        });
    }
    Ok(results.into_iter().filter_map(Result::ok).collect())
}

/// The stability margin of the loop `(A, B)` (continuous; discretized at the
/// spec's rate) closed with the gain `k`.
fn frozen_margin(
    spec: &Spec,
    domain: TimeDomain,
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    k: MatRef<'_, f64>,
) -> Result<f64, NodeError> {
    let n = a.nrows();
    let acl = match spec.rate_hz {
        None => dense::closed_loop(a, b, k),
        Some(hz) => {
            let e = zoh_exp(a, b, hz).map_err(PointError::Discretize)?;
            let (da, db) = zoh_parts(&e, n, b.ncols());
            let acl = dense::closed_loop(da, db, k);
            dense::pool::give(e);
            acl
        }
    };
    let eig = certify::eigenvalues(MatRef::from_column_major_slice(&acl, n, n));
    dense::pool::give(acl);
    let eig = eig.ok_or(NodeError::Eigenvalues)?;
    Ok(certify::stability_margin(domain, &eig))
}

/// The free trim variables' values at a node, in `spec.trim.free` order.
fn free_values<M: Dynamics>(spec: &Spec, model: &M, n: &NodeResult) -> Vec<f64> {
    spec.trim
        .free
        .iter()
        .map(|name| {
            if let Some(i) = model.state_names().iter().position(|s| s == name) {
                n.x_trim[i]
            } else if let Some(i) = model.input_names().iter().position(|s| s == name) {
                n.u_trim[i]
            } else {
                0.0
            }
        })
        .collect()
}

// --json

/// A matrix as a JSON array of rows.
fn rows(m: MatRef<'_, f64>) -> Value {
    json!(crate::linalg::dense::to_rows(m))
}

impl NodeResult {
    /// The node as one JSON object (an entry of `gainsched generate
    /// --json`'s `nodes`): `label`, `index`, `scheduling_values`, the trim
    /// (`x_trim`, `u_trim`, `trim_residual`, and `trim_remaining` as
    /// `{state, derivative}` objects), the matrices `A`, `B`, `A_design`,
    /// `B_design`, `K` and `P` (arrays of rows), `closed_loop_eigenvalues`
    /// (`[re, im]` pairs) and `riccati_residual`.
    pub fn to_json(&self) -> Value {
        json!({
            "label": self.label,
            "index": self.index,
            "scheduling_values": self.values,
            "x_trim": self.x_trim,
            "u_trim": self.u_trim,
            "trim_residual": self.trim_residual,
            "trim_remaining": self
                .remaining
                .iter()
                .map(|(s, v)| json!({"state": s, "derivative": v}))
                .collect::<Vec<_>>(),
            "A": rows(self.a.as_ref()),
            "B": rows(self.b.as_ref()),
            "A_design": rows(self.design_a.as_ref()),
            "B_design": rows(self.design_b.as_ref()),
            "K": rows(self.lqr.k.as_ref()),
            "P": rows(self.lqr.p.as_ref()),
            "closed_loop_eigenvalues": self
                .lqr
                .closed_loop_eigenvalues
                .iter()
                .map(|e| [e.0, e.1])
                .collect::<Vec<_>>(),
            "riccati_residual": self.lqr.residual,
        })
    }
}

impl GridResult {
    /// The whole grid as one JSON object (`gainsched generate --json`):
    /// `spec` (the spec file, as given), `domain`, `nodes`
    /// ([`NodeResult::to_json`], in table order) and `midpoints` as
    /// `{label, margin}` objects.
    pub fn to_json(&self, spec: &str) -> Value {
        json!({
            "spec": spec,
            "domain": self.domain,
            "nodes": self.nodes.iter().map(NodeResult::to_json).collect::<Vec<_>>(),
            "midpoints": self
                .midpoints
                .iter()
                .map(|m| json!({"label": m.label, "margin": m.margin}))
                .collect::<Vec<_>>(),
        })
    }
}
