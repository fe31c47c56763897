//! The grid pipeline: at every node of the spec's grid, trim (warm-started
//! along the last axis) -> exact linearization -> zero-order hold -> Riccati
//! -> checks; then the frozen-parameter check at every cell midpoint with the
//! interpolated gain.
//!
//! Nodes run in parallel (rayon), but every number depends only on the spec:
//! each line along the last axis is trimmed in order from the spec's initial
//! guess, whichever thread runs it, and everything after the trim is per node.
//! So the results are bit-identical for any thread count.

use crate::dense;
use crate::design::certify;
use crate::design::riccati::{self, RiccatiProblem, RiccatiSolution};
use crate::design::TimeDomain;
use crate::linearize::{linearize, zoh, zoh_exp, zoh_parts};
use crate::model::{self, Dynamics};
use crate::spec::{ModelSpec, Spec};
use crate::trim::{trim, TrimPoint, TrimSpec};
use faer::{Mat, MatRef};
use rayon::prelude::*;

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
    /// Cause (one line).
    pub cause: String,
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

pub(crate) fn label(spec: &Spec, values: &[f64]) -> String {
    spec.axes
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

struct Trimmed {
    /// The node's label (made once, for the trim's messages and the result).
    label: String,
    x: Vec<f64>,
    u: Vec<f64>,
    residual: f64,
    remaining: Vec<(String, f64)>,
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

fn trim_line(spec: &Spec, line: &[Vec<usize>]) -> Vec<Result<Trimmed, PointFailure>> {
    let mut out = Vec::with_capacity(line.len());
    let mut warm: Option<Vec<f64>> = None;
    let mut ts = spec.trim.clone();
    for idx in line {
        let values: Vec<f64> = spec
            .axes
            .iter()
            .zip(idx)
            .map(|(a, &i)| a.breakpoints[i])
            .collect();
        let lbl = label(spec, &values);
        let r = match &spec.model {
            ModelSpec::Nonlinear(model) => {
                set_scheduling(&mut ts, spec, &values);
                trim(model, &ts, &lbl, warm.as_deref())
                    .map(|tp: TrimPoint| {
                        warm = Some(tp.free_values.clone());
                        Trimmed {
                            label: lbl.clone(),
                            x: tp.x,
                            u: tp.u,
                            residual: tp.target_residual,
                            remaining: tp.remaining,
                        }
                    })
                    .map_err(|e| PointFailure {
                        label: lbl.clone(),
                        cause: format!("no trim: {e}"),
                    })
            }
            ModelSpec::Linear(_) => Ok(Trimmed {
                label: lbl,
                x: vec![0.0; spec.states.len()],
                u: vec![0.0; spec.inputs.len()],
                residual: 0.0,
                remaining: Vec::new(),
            }),
        };
        out.push(r);
    }
    out
}

fn jacobians_at(spec: &Spec, flat: usize, x: &[f64], u: &[f64]) -> (Mat<f64>, Mat<f64>) {
    match &spec.model {
        ModelSpec::Nonlinear(model) => {
            let l = linearize(model, x, u);
            (l.a, l.b)
        }
        ModelSpec::Linear(ms) => {
            let m = if ms.len() == 1 { &ms[0] } else { &ms[flat] };
            (m.a().clone(), m.b().clone())
        }
    }
}

fn design(
    spec: &Spec,
    weights: Option<&riccati::Weights>,
    a: &Mat<f64>,
    b: &Mat<f64>,
) -> Result<(Mat<f64>, Mat<f64>, RiccatiSolution), String> {
    let (domain, da, db) = match spec.rate_hz {
        None => (TimeDomain::Continuous, a.clone(), b.clone()),
        Some(hz) => {
            let (ad, bd) = zoh(a.as_ref(), b.as_ref(), hz).map_err(|e| e.to_string())?;
            (TimeDomain::Discrete, ad, bd)
        }
    };
    let sol = match weights {
        Some(w) => riccati::solve_weighted(domain, da.as_ref(), db.as_ref(), w),
        // weights that fail their checks: the plain solve reports why, at
        // every node, as it would without the shared check
        None => riccati::solve(&RiccatiProblem {
            domain,
            a: da.as_ref(),
            b: db.as_ref(),
            q: spec.q.as_ref(),
            r: spec.r.as_ref(),
            s: None,
        }),
    }
    .map_err(|e| e.to_string())?;
    Ok((da, db, sol))
}

fn check_trim_inside(spec: &Spec, u: &[f64]) -> Result<(), String> {
    let c = &spec.constraints;
    for i in 0..c.h.len() {
        let gu: f64 = (0..u.len()).map(|j| c.g[(i, j)] * u[j]).sum();
        if gu > c.h[i] + 1e-9 * (1.0 + c.h[i].abs()) {
            let shown: Vec<String> = spec
                .inputs
                .iter()
                .zip(u)
                .map(|(n, v)| format!("{n}={v:.4}"))
                .collect();
            return Err(format!(
                "trim input ({}) violates the input constraint {}",
                shown.join(", "),
                c.labels[i]
            ));
        }
    }
    Ok(())
}

/// Runs the pipeline over the whole grid. Lists every failing point.
pub fn run(spec: &Spec) -> Result<GridResult, GridError> {
    let dims: Vec<usize> = spec.axes.iter().map(|a| a.breakpoints.len()).collect();
    let indices = node_indices(&dims);
    let last = *dims.last().unwrap_or(&1);
    let lines: Vec<&[Vec<usize>]> = indices.chunks(last).collect();
    let trims: Vec<Result<Trimmed, PointFailure>> = lines
        .par_iter()
        .map(|line| trim_line(spec, line))
        .collect::<Vec<_>>()
        .into_iter()
        .flatten()
        .collect();
    let domain = if spec.rate_hz.is_some() {
        TimeDomain::Discrete
    } else {
        TimeDomain::Continuous
    };
    // Q and R are the same at every node: checked once
    let weights = riccati::Weights::new(spec.q.as_ref(), spec.r.as_ref(), None).ok();
    let results: Vec<Result<NodeResult, PointFailure>> = trims
        .into_par_iter()
        .zip(indices.par_iter())
        .enumerate()
        .map(|(flat, (t, idx))| {
            let t = t?;
            let values: Vec<f64> = spec
                .axes
                .iter()
                .zip(idx)
                .map(|(a, &i)| a.breakpoints[i])
                .collect();
            let lbl = t.label;
            let fail = |cause: String| PointFailure {
                label: lbl.clone(),
                cause,
            };
            check_trim_inside(spec, &t.u).map_err(fail)?;
            let (a, b) = jacobians_at(spec, flat, &t.x, &t.u);
            let (design_a, design_b, lqr) = design(spec, weights.as_ref(), &a, &b).map_err(fail)?;
            Ok(NodeResult {
                index: idx.clone(),
                values,
                label: lbl.clone(),
                x_trim: t.x,
                u_trim: t.u,
                trim_residual: t.residual,
                remaining: t.remaining,
                a,
                b,
                design_a,
                design_b,
                lqr,
            })
        })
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
        .map_init(|| spec.trim.clone(), |ts, cell| {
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
            let lbl = format!("midpoint {}", label(spec, &values));
            let fail = |cause: String| PointFailure {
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
                    let warm: Vec<f64> = avg(&|n: &NodeResult| {
                        free_values(spec, model, n)
                    });
                    let tp = trim(model, ts, &lbl, Some(&warm)).map_err(|e| fail(format!("no trim: {e}")))?;
                    (tp.x, tp.u)
                }
                ModelSpec::Linear(_) => (vec![0.0; spec.states.len()], vec![0.0; spec.inputs.len()]),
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
                return Err(fail(format!(
                    "the loop closed with the interpolated gain is unstable: {m} {margin:.6} (must be {bound}); refine the grid there"
                )));
            }
            Ok(MidpointCheck { label: lbl, margin })
        })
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
) -> Result<f64, String> {
    let n = a.nrows();
    let acl = match spec.rate_hz {
        None => dense::closed_loop(a, b, k),
        Some(hz) => {
            let e = zoh_exp(a, b, hz).map_err(|e| e.to_string())?;
            let (da, db) = zoh_parts(&e, n, b.ncols());
            let acl = dense::closed_loop(da, db, k);
            dense::pool::give(e);
            acl
        }
    };
    let eig = certify::eigenvalues(MatRef::from_column_major_slice(&acl, n, n));
    dense::pool::give(acl);
    let eig = eig.ok_or_else(|| "eigenvalues did not converge".to_string())?;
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
