//! The MPC scheduled over a sub-grid of the schedule (`[mpc.schedule]`):
//! one design per MPC node, the tables that vary stored per node, and the
//! check at the cells' midpoints against their own QP.
//!
//! # Design
//! - The law is the gain schedule's ([`LawTable`]): the scheduled MPC
//!   corrects the scheduled LQR, so without an active limit it is the
//!   scheduled LQR, and its weights are the schedule's.
//! - The centre node of the MPC grid is designed and tuned as a
//!   single-point MPC (the automatic `rho` and iteration count); its
//!   scalings `D`, `e` and `rho` are then used at every node, so that the
//!   scaled variables mean the same everywhere and the interpolated
//!   problem's variable is `c = D c~` with one `D`.
//! - Every node gets its own trim, exact linearization, DARE, prediction
//!   tables and automatic penalty of soft state rows (the multipliers grow
//!   as the trim nears a limit).
//! - One iteration count for all: every node must meet the ADMM's
//!   tolerances against Clarabel on its own sampled states with it; where
//!   one does not, the count doubles (up to `max_iterations`) and every
//!   node is checked again.
//!
//! # Midpoints
//! At each cell's midpoint the midpoint's own MPC (its trim, linearization,
//! DARE, penalty) is solved by Clarabel on sampled states, and compared
//! with the scheduled target at that point (the law and the tables
//! interpolated, the runtime's `f32` code): the error is what the
//! interpolation costs plus what the solver leaves. A midpoint whose worst
//! first-input error exceeds the tolerance is a generation error naming
//! its cell.

use super::admm::Splitting;
use super::joint;
pub use super::sched_runner::LawTable;
use super::sched_runner::{scheduled_runner, RunnerInput, ScheduledRunner};
use super::tune::{self, TuneInput};
use super::{operating_point, section, MpcDesign, MpcError};
use crate::limits::Limits;
use crate::spec::{MpcSchedule, Precision, Spec};
use faer::Mat;
use gainsched_runtime::Varies;
use rayon::prelude::*;

/// The errors at one cell's midpoint.
#[derive(Debug, Clone, PartialEq)]
pub struct Midpoint {
    /// Its label (scheduling values in the axes' units).
    pub label: String,
    /// Its scheduling values, SI.
    pub point: Vec<f64>,
    /// Sampled states compared.
    pub samples: usize,
    /// Of which Clarabel's solution has an active limit.
    pub active: usize,
    /// Worst first-input error (infinity norm, SI input units).
    pub worst: f64,
    /// Median first-input error.
    pub median: f64,
}

/// The scheduled MPC: its grid, one design per node, what is stored per
/// node, and the midpoint check.
#[derive(Debug, Clone)]
pub struct ScheduledMpcDesign {
    /// The MPC grid's breakpoints per axis, SI.
    pub axes: Vec<Vec<f64>>,
    /// The designs at the MPC nodes, node-major (last axis fastest).
    pub nodes: Vec<MpcDesign>,
    /// The centre node's index in `nodes` (the single-point variant).
    pub centre: usize,
    /// The law.
    pub law: LawTable,
    /// The tables stored per node.
    pub varies: Varies,
    /// Per table (in [`Varies`] order), the largest change over the nodes
    /// relative to its largest entry.
    pub spread: [f64; 7],
    /// The midpoints' errors.
    pub midpoints: Vec<Midpoint>,
    /// Their tolerance (SI input units).
    pub tolerance: f64,
}

/// The names of the tables, in [`Varies`] order.
pub const TABLE_NAMES: [&str; 7] = [
    "input_scale",
    "row_scale",
    "penalty",
    "signal_gain",
    "signal_state",
    "kkt_inverse",
    "hessian_factor",
];

/// The tables of `d`, in [`Varies`] order, as the runtime stores them.
pub fn tables_of(d: &MpcDesign) -> [Vec<f64>; 7] {
    let flat = |m: &Mat<f64>| -> Vec<f64> {
        (0..m.nrows())
            .flat_map(|i| (0..m.ncols()).map(move |j| m[(i, j)]))
            .collect()
    };
    [
        d.admm.input_scale.clone(),
        d.admm.row_scale.clone(),
        d.admm.penalty.clone(),
        d.admm.signal_gain_packed(&d.qp),
        flat(&d.qp.signal_x),
        flat(&d.admm.kkt_inverse),
        d.admm.hessian_factor.clone(),
    ]
}

fn rounded(v: &[f64], p: Precision) -> Vec<u64> {
    v.iter()
        .map(|x| match p {
            Precision::F32 => u64::from((*x as f32).to_bits()),
            Precision::F64 => x.to_bits(),
        })
        .collect()
}

impl ScheduledMpcDesign {
    /// The centre node's design (the single-point MPC).
    pub fn centre(&self) -> &MpcDesign {
        &self.nodes[self.centre]
    }

    /// The tables stored per node.
    pub fn varies(&self) -> Varies {
        self.varies
    }

    /// Node `n`'s varying tables, one after the other.
    pub fn node_data(&self, n: &MpcDesign) -> Vec<f64> {
        tables_of(n)
            .into_iter()
            .enumerate()
            .filter(|(i, _)| self.varies.has(*i))
            .flat_map(|(_, t)| t)
            .collect()
    }

    /// The runtime's scheduled MPC over these tables, in the table
    /// precision.
    pub fn runner(&self) -> Result<Box<dyn ScheduledRunner>, MpcError> {
        let inp = RunnerInput {
            centre: self.centre(),
            varies: self.varies,
            axes: &self.axes,
            nodes: self.nodes.iter().flat_map(|n| self.node_data(n)).collect(),
            law: &self.law,
        };
        match self.centre().precision {
            Precision::F32 => scheduled_runner::<f32>(&inp),
            Precision::F64 => scheduled_runner::<f64>(&inp),
        }
    }

    /// The worst midpoint error.
    pub fn worst_midpoint(&self) -> Option<&Midpoint> {
        self.midpoints
            .iter()
            .max_by(|a, b| a.worst.total_cmp(&b.worst))
    }
}

/// Every combination of `picks` (per axis), last axis fastest.
fn combinations(picks: &[Vec<usize>]) -> Vec<Vec<usize>> {
    let mut out: Vec<Vec<usize>> = vec![vec![]];
    for p in picks {
        out = out
            .into_iter()
            .flat_map(|pre| {
                p.iter().map(move |&i| {
                    let mut v = pre.clone();
                    v.push(i);
                    v
                })
            })
            .collect();
    }
    out
}

/// Designs the scheduled MPC of `spec` (its `[mpc.schedule]`) correcting
/// `law`.
pub fn design_scheduled(spec: &Spec, law: LawTable) -> Result<ScheduledMpcDesign, MpcError> {
    let cfg = section(spec)?;
    let sc: &MpcSchedule = cfg
        .schedule
        .as_ref()
        .ok_or_else(|| MpcError::Settings("the spec has no [mpc.schedule]".into()))?;
    let idx = combinations(&sc.nodes);
    let flat = |ix: &[usize]| {
        spec.axes
            .iter()
            .zip(ix)
            .fold(0, |acc, (a, &i)| acc * a.breakpoints.len() + i)
    };
    let centre_ix: Vec<usize> = sc.nodes.iter().map(|n| n[(n.len() - 1) / 2]).collect();
    let centre = idx.iter().position(|ix| *ix == centre_ix).unwrap_or(0);
    let node_cfg = |ix: &[usize]| {
        let mut c = cfg.clone();
        c.point = spec
            .axes
            .iter()
            .zip(ix)
            .map(|(a, &i)| a.breakpoints[i])
            .collect();
        c.node = Some(flat(ix));
        c
    };
    // the centre's scalings D, e (they depend on H and the rows, not on
    // the penalty), for every node
    let split = Splitting {
        sigma: cfg.admm.sigma,
        alpha: cfg.admm.alpha,
    };
    let scale = {
        let cc = node_cfg(&centre_ix);
        let (_, op) = operating_point(spec, &cc)?;
        let qp = joint::condense_at(spec, &cc, &op, Some(1.0))?;

        let t = super::admm::tables(&qp, 1.0, split, 1)?;
        (t.input_scale, t.row_scale)
    };
    let sh = joint::Shared {
        scale: (&scale.0, &scale.1),
        split,
    };
    let problems = idx
        .iter()
        .map(|ix| joint::node_problem(spec, &node_cfg(ix), sh))
        .collect::<Result<Vec<_>, _>>()?;
    let chosen = joint::choose(spec, cfg, &problems, sh)?;
    let nodes = problems
        .into_iter()
        .map(|n| joint::node_design(spec, cfg, n, sh, chosen))
        .collect::<Result<Vec<_>, _>>()?;
    // what varies
    let tabs: Vec<[Vec<f64>; 7]> = nodes.iter().map(tables_of).collect();
    let mut varies = Varies::NONE;
    let mut spread = [0.0f64; 7];
    for i in 0..7 {
        let base = &tabs[centre][i];
        let same = tabs
            .iter()
            .all(|t| rounded(&t[i], spec.precision) == rounded(base, spec.precision));
        if !same {
            varies = varies.union(Varies(1 << i));
        }
        for t in &tabs {
            let scale = t[i]
                .iter()
                .chain(base.iter())
                .fold(0.0f64, |m, v| m.max(v.abs()))
                .max(f64::MIN_POSITIVE);
            let change = t[i]
                .iter()
                .zip(base)
                .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
            spread[i] = spread[i].max(change / scale);
        }
    }
    let tolerance = sc.tolerance.unwrap_or_else(|| {
        let c = &spec.constraints;
        MpcSchedule::DEFAULT_SHARE * tune::default_tolerance(Limits { g: &c.g, h: &c.h }) / 1e-3
    });
    let axes: Vec<Vec<f64>> = spec
        .axes
        .iter()
        .zip(&sc.nodes)
        .map(|(a, n)| n.iter().map(|&i| a.breakpoints[i]).collect())
        .collect();
    let mut d = ScheduledMpcDesign {
        axes,
        nodes,
        centre,
        law,
        varies,
        spread,
        midpoints: Vec::new(),
        tolerance,
    };
    d.midpoints = midpoints(spec, &d)?;
    if let Some(m) = d.worst_midpoint() {
        if m.worst > tolerance {
            return Err(MpcError::Tuning(format!(
                "scheduled MPC, midpoint of the cell at {}: the worst first-input error is \
                 {:.3e} against its own QP, above the tolerance {:.3e} (mpc.schedule.tolerance, \
                 {}); add MPC nodes or raise the tolerance",
                m.label, m.worst, tolerance, sc.at
            )));
        }
    }
    Ok(d)
}

/// The midpoint check (see the module docs).
fn midpoints(spec: &Spec, d: &ScheduledMpcDesign) -> Result<Vec<Midpoint>, MpcError> {
    let cfg = section(spec)?;
    if matches!(spec.model, crate::spec::ModelSpec::Linear(_)) {
        // matrices are given at the nodes only: there is no midpoint model
        return Ok(Vec::new());
    }
    let runner = d.runner()?;
    let cells: Vec<Vec<usize>> = combinations(
        &d.axes
            .iter()
            .map(|a| (0..a.len().saturating_sub(1).max(1)).collect())
            .collect::<Vec<_>>(),
    );
    let c = &spec.constraints;
    let limits = Limits { g: &c.g, h: &c.h };
    let tolerance = d.centre().tuning.tolerance;
    let mut out = Vec::new();
    for cell in cells {
        let point: Vec<f64> = d
            .axes
            .iter()
            .zip(&cell)
            .map(|(a, &i)| match (a.get(i), a.get(i + 1)) {
                (Some(lo), Some(hi)) => 0.5 * (lo + hi),
                (Some(v), None) => *v,
                _ => 0.0,
            })
            .collect();
        let mut mc = cfg.clone();
        mc.point = point.clone();
        mc.node = None;
        let (label, op) = operating_point(spec, &mc)?;
        let qp = joint::condense_at(spec, &mc, &op, None)?;
        let inp = TuneInput {
            qp: &qp,
            p: &op.lqr.p,
            x_trim: &op.trim.x,
            u_trim: &op.trim.u,
            limits,
            precision: spec.precision,
            scale: None,
        };
        let (refs, _) = tune::samples(
            &inp,
            mc.admm.samples,
            tolerance,
            tune::TUNING_SEED ^ 0x6d69_6470,
        )?;
        let xt = &op.trim.x;
        let mut errs: Vec<f64> = refs
            .par_iter()
            .map(|r| {
                let mut mem = runner.memory();
                let x: Vec<f64> = xt.iter().zip(&r.dx).map(|(a, b)| a + b).collect();
                let run = runner.run(&point, &x, xt, &mut mem);
                run.u0.iter().zip(&r.u0).fold(0.0f64, |m, (a, b)| {
                    let e = (a - b).abs();
                    if e.is_finite() {
                        m.max(e)
                    } else {
                        f64::INFINITY
                    }
                })
            })
            .collect();
        errs.sort_by(f64::total_cmp);
        out.push(Midpoint {
            label,
            point,
            samples: refs.len(),
            active: refs.iter().filter(|r| r.active).count(),
            worst: errs.last().copied().unwrap_or(0.0),
            median: errs.get(errs.len() / 2).copied().unwrap_or(0.0),
        });
    }
    Ok(out)
}

/// The multilinear weights of `s` on `axes` (SI), node-major (last axis
/// fastest): `(node, weight)` with the weights summing to 1; clamped
/// outside the grid.
pub fn weights(axes: &[Vec<f64>], s: &[f64]) -> Vec<(usize, f64)> {
    let mut out = vec![(0usize, 1.0f64)];
    for (a, v) in axes.iter().zip(s) {
        let n = a.len();
        let (lo, t) = if n < 2 || !v.is_finite() || *v <= a[0] {
            (0, 0.0)
        } else if *v >= a[n - 1] {
            (n - 1, 0.0)
        } else {
            let lo = a.partition_point(|b| b <= v).saturating_sub(1).min(n - 2);
            (lo, (v - a[lo]) / (a[lo + 1] - a[lo]))
        };
        out = out
            .into_iter()
            .flat_map(|(i, w)| {
                let mut v = vec![(i * n + lo, w * (1.0 - t))];
                if t > 0.0 {
                    v.push((i * n + lo + 1, w * t));
                }
                v
            })
            .collect();
    }
    out
}

impl ScheduledMpcDesign {
    /// The law at `s` in `f64`: `K(s)` and `u_trim(s)`, interpolated on the
    /// schedule's grid.
    pub fn law_at(&self, s: &[f64]) -> (Mat<f64>, Vec<f64>) {
        let w = weights(&self.law.axes, s);
        let k0 = &self.law.gain[0];
        let mut k = Mat::zeros(k0.nrows(), k0.ncols());
        let mut u = vec![0.0; self.law.u_trim[0].len()];
        for (n, wn) in w {
            k += &self.law.gain[n] * faer::Scale(wn);
            for (o, v) in u.iter_mut().zip(&self.law.u_trim[n]) {
                *o += wn * v;
            }
        }
        (k, u)
    }

    /// The host reference's QP at `s`: the node QPs interpolated entry by
    /// entry (`H`, the predictions `S` and `T`, the penalty), with the
    /// law's `K` and the actuator slacks of its trim.
    pub fn qp_at(&self, s: &[f64]) -> (super::predict::BlockedQp, Vec<f64>) {
        let w = weights(&self.axes, s);
        let mut qp = self.centre().qp.clone();
        qp.h.fill(0.0);
        qp.signal_c.fill(0.0);
        qp.signal_x.fill(0.0);
        qp.penalty = 0.0;
        for (n, wn) in w {
            let q = &self.nodes[n].qp;
            qp.h += &q.h * faer::Scale(wn);
            qp.signal_c += &q.signal_c * faer::Scale(wn);
            qp.signal_x += &q.signal_x * faer::Scale(wn);
            qp.penalty += wn * q.penalty;
        }
        let (k, u) = self.law_at(s);
        let c = self.centre();
        qp.input_b = (0..c.h.len())
            .map(|i| c.h[i] - (0..u.len()).map(|j| c.g[(i, j)] * u[j]).sum::<f64>())
            .collect();
        qp.k = k;
        (qp, u)
    }
}
