//! The scheduled MPC's nodes: each node's QP and its references (Clarabel
//! on its sampled states), and one `rho` and iteration count chosen for all
//! nodes together (see [`super::schedule`]).
//!
//! # The choice
//! For every `rho` of the grid (or the spec's), the count doubles from 1
//! until the complete solves (iterations and polish) meet half the
//! tolerances on every node's samples, then the count and half as many
//! again must meet the full tolerances (the polish's outcome is not
//! monotone in the count); the fewest iterations win (on a tie, the
//! earlier `rho` of the grid): every `rho` is checked at a count before
//! any is checked at the next, and a node's check stops at its first
//! sample out of the tolerances, the last node to fail being checked
//! first. The centre's own best `rho` need not carry to the other nodes: on the
//! envelope's 3 x 3 sub-grid, `rho = 1` (the centre's, 3 iterations there)
//! needs 50 at (-0.5 m/s, -22.5 deg) while `rho = 10` needs at most 16 at
//! every node (issue 21's study).

use super::admm::{tables_scaled, AdmmTables, Splitting};
use super::linear::{condense, Condense};
use super::predict::{BlockedQp, RowKind};
use super::tune::{self, Reference, TuneInput, Tuning, MARGIN, RHO_GRID, TUNING_SEED};
use super::{operating_point, MpcDesign, MpcError};
use crate::design::point::OperatingPoint;
use crate::limits::Limits;
use crate::spec::{MpcConfig, Spec};

/// One node: its operating point, QP, references and tolerances.
pub(crate) struct NodeProblem {
    label: String,
    point: Vec<f64>,
    op: OperatingPoint,
    qp: BlockedQp,
    refs: Vec<Reference>,
    excluded: usize,
    tolerance: f64,
    state_tolerance: f64,
}

/// The scalings `(D, e)` and the splitting shared by the nodes.
#[derive(Clone, Copy)]
pub(crate) struct Shared<'a> {
    pub scale: (&'a [f64], &'a [f64]),
    pub split: Splitting,
}

fn limits(spec: &Spec) -> Limits<'_> {
    Limits {
        g: &spec.constraints.g,
        h: &spec.constraints.h,
    }
}

/// The node at `cfg.point`: trim, linearization, DARE, the QP with its
/// automatic penalty, and Clarabel's solutions of its sampled states.
pub(crate) fn node_problem(
    spec: &Spec,
    cfg: &MpcConfig,
    sh: Shared<'_>,
) -> Result<NodeProblem, MpcError> {
    let (label, op) = operating_point(spec, cfg)?;
    let lim = limits(spec);
    let qp = condense_at(spec, cfg, &op, None)?;

    let tolerance = cfg
        .admm
        .tolerance
        .unwrap_or_else(|| tune::default_tolerance(lim));
    let state_tolerance = cfg
        .admm
        .state_tolerance
        .unwrap_or_else(|| tune::default_state_tolerance(&qp));
    let (refs, excluded) = {
        let inp = input(spec, &op, &qp, sh);
        tune::samples(&inp, cfg.admm.samples, tolerance, TUNING_SEED)?
    };
    if refs.is_empty() {
        return Err(MpcError::Tuning(format!(
            "at MPC node {label}: all {excluded} sampled states were left out (beyond the \
             penalty's region)"
        )));
    }
    Ok(NodeProblem {
        label,
        point: cfg.point.clone(),
        op,
        qp,
        refs,
        excluded,
        tolerance,
        state_tolerance,
    })
}

/// The QP at the operating point `op` of `cfg` (its blocks, limits and
/// state limits), with the soft rows' penalty `penalty`, or the automatic
/// one.
pub(crate) fn condense_at(
    spec: &Spec,
    cfg: &MpcConfig,
    op: &OperatingPoint,
    penalty: Option<f64>,
) -> Result<BlockedQp, MpcError> {
    condense(&Condense {
        a_d: &op.design_a,
        b_d: &op.design_b,
        r: &cfg.r,
        lqr: &op.lqr,
        blocks: &cfg.blocks,
        limits: limits(spec),
        x_trim: &op.trim.x,
        u_trim: &op.trim.u,
        state_limits: cfg.state_limits.as_ref(),
        admm: &cfg.admm,
        precision: spec.precision,
        scale: None,
        penalty,
    })
}

fn input<'a>(
    spec: &'a Spec,
    op: &'a OperatingPoint,
    qp: &'a BlockedQp,
    sh: Shared<'a>,
) -> TuneInput<'a> {
    TuneInput {
        qp,
        p: &op.lqr.p,
        x_trim: &op.trim.x,
        u_trim: &op.trim.u,
        limits: limits(spec),
        precision: spec.precision,
        scale: Some(sh.scale),
    }
}

/// The per-sample errors of node `n` at `(rho, k)`, and its tables.
fn errors(
    spec: &Spec,
    n: &NodeProblem,
    sh: Shared<'_>,
    rho: f64,
    k: u32,
) -> Result<(Vec<(f64, f64)>, AdmmTables), MpcError> {
    let t = tables_scaled(&n.qp, rho, sh.split, k, Some(sh.scale))?;
    let e = tune::errors_at(&input(spec, &n.op, &n.qp, sh), &t, &n.refs)?;
    Ok((e, t))
}

/// Whether every node meets `share` times its tolerances at `(rho, k)`,
/// trying `order[0]` first and moving the first failing node there.
fn all_pass(
    spec: &Spec,
    nodes: &[NodeProblem],
    order: &mut Vec<usize>,
    sh: Shared<'_>,
    (rho, k, share): (f64, u32, f64),
) -> Result<bool, MpcError> {
    for pos in 0..order.len() {
        let n = &nodes[order[pos]];
        let t = tables_scaled(&n.qp, rho, sh.split, k, Some(sh.scale))?;
        let inp = input(spec, &n.op, &n.qp, sh);
        let limit = (share * n.tolerance, share * n.state_tolerance);
        if !tune::all_within(&inp, &t, &n.refs, limit)? {
            let i = order.remove(pos);
            order.insert(0, i);
            return Ok(false);
        }
    }
    Ok(true)
}

/// The `rho` and iteration count for all nodes (see the module docs).
pub(crate) fn choose(
    spec: &Spec,
    cfg: &MpcConfig,
    nodes: &[NodeProblem],
    sh: Shared<'_>,
) -> Result<(f64, u32), MpcError> {
    let rhos: Vec<f64> = match cfg.admm.rho {
        Some(r) => vec![r],
        None => RHO_GRID.to_vec(),
    };
    let kmax = cfg.admm.iterations.unwrap_or(cfg.admm.max_iterations);
    let mut order: Vec<usize> = (0..nodes.len()).collect();
    // breadth first: every rho at a count before the next count, so that
    // the search stops at the first count some rho meets (the fewest on
    // the doubling sequence; on a tie the earlier rho of the grid)
    let mut best: Option<(u32, f64)> = None;
    let mut k = cfg.admm.iterations.unwrap_or(1);
    'count: loop {
        for &rho in &rhos {
            let ok = match cfg.admm.iterations {
                // a given count: the full tolerances at that count
                Some(_) => all_pass(spec, nodes, &mut order, sh, (rho, k, 1.0))?,
                None => {
                    all_pass(spec, nodes, &mut order, sh, (rho, k, 1.0 / MARGIN))? && {
                        let window = (k + k / 2).min(kmax);
                        let mut all = true;
                        for j in k..=window {
                            if !all_pass(spec, nodes, &mut order, sh, (rho, j, 1.0))? {
                                all = false;
                                break;
                            }
                        }
                        all
                    }
                }
            };
            if ok {
                best = Some((k, rho));
                break 'count;
            }
        }
        if k >= kmax || cfg.admm.iterations.is_some() {
            break;
        }
        k = (2 * k).min(kmax);
    }
    match best {
        Some((k, rho)) => {
            // the window was met: the count is its top, as the single-point
            // tuner raises its count by half
            let k = if cfg.admm.iterations.is_some() {
                k
            } else {
                (k + k / 2).min(kmax)
            };
            Ok((rho, k))
        }
        None => {
            let hardest = order
                .first()
                .map_or(String::new(), |&i| nodes[i].label.clone());
            Err(MpcError::Tuning(format!(
                "scheduled MPC: no rho meets the ADMM's tolerances at every node within {kmax} \
                 iterations (the last node to fail: {hardest}); raise mpc.admm.max_iterations \
                 or the tolerances"
            )))
        }
    }
}

/// Node `n`'s design at `(rho, k)`, with its errors at that count.
pub(crate) fn node_design(
    spec: &Spec,
    cfg: &MpcConfig,
    n: NodeProblem,
    sh: Shared<'_>,
    (rho, k): (f64, u32),
) -> Result<MpcDesign, MpcError> {
    let (e, mut t) = errors(spec, &n, sh, rho, k)?;
    let mut errs: Vec<f64> = e.iter().map(|p| p.0).collect();
    errs.sort_by(f64::total_cmp);
    let worst_error = errs.last().copied().unwrap_or(0.0);
    let worst_state_excess = e.iter().fold(0.0f64, |m, p| m.max(p.1));
    if worst_error > n.tolerance || worst_state_excess > n.state_tolerance {
        return Err(MpcError::Tuning(format!(
            "scheduled MPC, node {}: worst first-input error {worst_error:.3e} and excess state \
             violation {worst_state_excess:.3e} at rho = {rho}, {k} iterations, above the \
             tolerances {:.3e} and {:.3e}",
            n.label, n.tolerance, n.state_tolerance
        )));
    }
    t.infeasibility = if n.qp.hard {
        let e = (0..n.qp.nr())
            .filter(|&r| n.qp.kind(r) == RowKind::State)
            .fold(0.0f64, |m, r| m.max(t.row_scale[r]));
        MARGIN * e * n.state_tolerance.max(worst_state_excess)
    } else {
        0.0
    };
    let count = |f: &dyn Fn(&Reference) -> bool| n.refs.iter().filter(|r| f(r)).count();
    let tuning = Tuning {
        rho,
        iterations: k,
        auto_rho: cfg.admm.rho.is_none(),
        auto_iterations: cfg.admm.iterations.is_none(),
        tolerance: n.tolerance,
        state_tolerance: n.state_tolerance,
        worst_error,
        median_error: errs.get(errs.len() / 2).copied().unwrap_or(0.0),
        worst_state_excess,
        samples: n.refs.len(),
        active: count(&|r| r.active),
        state_active: count(&|r| r.state_active),
        hard: count(&|r| r.hard),
        excluded: n.excluded,
    };
    let c = &spec.constraints;
    Ok(MpcDesign {
        label: n.label,
        point: n.point,
        x_trim: n.op.trim.x,
        u_trim: n.op.trim.u,
        a_d: n.op.design_a,
        b_d: n.op.design_b,
        q: cfg.q.clone(),
        r: cfg.r.clone(),
        lqr: n.op.lqr,
        qp: n.qp,
        every: cfg.every,
        admm: t,
        tuning,
        precision: spec.precision,
        g: c.g.clone(),
        h: c.h.clone(),
    })
}
