//! The controllers the simulator flies, all behind one interface:
//! the runtime's `f32` code for the LQR laws and the ADMM, Clarabel in `f64`
//! for the host reference.

use super::scenario::ControllerKind;
use super::tables::{scheduled_law, ScheduledLaw, NU, NX};
use crate::design::mpc::admm::{AdmmRunner, HostMemory};
use crate::design::mpc::host::{HostSolver, HostStatus};
use crate::design::mpc::sched_runner::{ScheduledMemory, ScheduledRunner};
use crate::design::mpc::schedule::ScheduledMpcDesign;
use crate::design::mpc::MpcDesign;
use crate::grid::GridResult;
use crate::limits::padded_rows;
use crate::spec::{Constraints, Spec};
use faer::Mat;
use gainsched_runtime::{InputConstraints, ProjectionOutcome, Status};

/// One control decision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    /// The input sent to the robot, V.
    pub u: [f64; NU],
    /// The controller's input before the final projection onto the limits
    /// (the LQR law itself; the ADMM's first input; Clarabel's), V.
    pub raw: [f64; NU],
    /// The runtime's status (for Clarabel: `FALLBACK` when it failed,
    /// `LIMITED` when a limit is active).
    pub status: Status,
    /// Solver iterations (0 for the LQR laws).
    pub iterations: u32,
}

/// A controller: controller state and its reference in, input out.
pub trait Controller {
    /// The decision for controller state `x` and reference `x_ref` (model
    /// units, the 10 states of the paper).
    fn control(&mut self, x: &[f64; NX], x_ref: &[f64; NX]) -> Decision;
}

/// Why a controller cannot be built for a spec.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}: {kind}: {cause}")]
pub struct ControllerError {
    /// The spec.
    pub file: String,
    /// Controller name.
    pub kind: &'static str,
    /// Cause.
    pub cause: String,
}

/// What the controllers are built from: a generated spec.
pub struct Design<'a> {
    /// The spec.
    pub spec: &'a Spec,
    /// Its grid.
    pub grid: &'a GridResult,
    /// Its MPC, when it has an `[mpc]` section (a scheduled MPC's centre
    /// node).
    pub mpc: Option<&'a MpcDesign>,
    /// Its scheduled MPC, when it has `[mpc.schedule]`.
    pub scheduled: Option<&'a ScheduledMpcDesign>,
}

fn f32s(v: &[f64]) -> Vec<f32> {
    v.iter().map(|x| *x as f32).collect()
}

struct Lqr {
    law: Box<dyn ScheduledLaw>,
    unlimited: Box<dyn ScheduledLaw>,
    /// Scheduling variables: indices into the controller state, or fixed
    /// values (the single gain's own node).
    schedule: Schedule,
}

enum Schedule {
    States(Vec<usize>),
    Fixed(Vec<f32>),
}

impl Controller for Lqr {
    fn control(&mut self, x: &[f64; NX], x_ref: &[f64; NX]) -> Decision {
        let x32: [f32; NX] = core::array::from_fn(|i| x[i] as f32);
        let r32: [f32; NX] = core::array::from_fn(|i| x_ref[i] as f32);
        let s: Vec<f32> = match &self.schedule {
            Schedule::States(idx) => idx.iter().map(|&i| x32[i]).collect(),
            Schedule::Fixed(v) => v.clone(),
        };
        let (u, status) = self.law.control(&s, &x32, &r32);
        let (raw, _) = self.unlimited.control(&s, &x32, &r32);
        Decision {
            u: u.map(f64::from),
            raw: raw.map(f64::from),
            status,
            iterations: 0,
        }
    }
}

/// The node a single-gain controller uses: the one nearest hover (every
/// scheduling variable 0), ties to the lower index.
pub fn hover_node(d: &Design<'_>) -> usize {
    let dist = |n: &crate::grid::NodeResult| -> f64 {
        n.values
            .iter()
            .zip(&d.spec.axes)
            .map(|(v, a)| {
                // in units of the axis's own spacing, so that speed and tilt
                // count alike
                let span = a.breakpoints.last().unwrap_or(&0.0) - a.breakpoints[0];
                if span > 0.0 {
                    (v / span).powi(2)
                } else {
                    v * v
                }
            })
            .sum()
    };
    let mut best = 0;
    for (i, n) in d.grid.nodes.iter().enumerate() {
        if dist(n) < dist(&d.grid.nodes[best]) {
            best = i;
        }
    }
    best
}

fn unlimited(spec: &Spec) -> Spec {
    let mut s = spec.clone();
    s.constraints = Constraints::new(Mat::zeros(0, spec.inputs.len()), Vec::new(), Vec::new());
    s
}

fn lqr(kind: ControllerKind, d: &Design<'_>) -> Result<Box<dyn Controller>, String> {
    let (spec, grid, schedule) = match kind {
        ControllerKind::HoverLqr => {
            let node = d.grid.nodes[hover_node(d)].clone();
            let mut spec = d.spec.clone();
            for (a, v) in spec.axes.iter_mut().zip(&node.values) {
                a.breakpoints = vec![*v];
            }
            let fixed = f32s(&node.values);
            let grid = GridResult {
                nodes: vec![node],
                midpoints: Vec::new(),
                domain: d.grid.domain,
            };
            (spec, grid, Schedule::Fixed(fixed))
        }
        _ => (
            d.spec.clone(),
            d.grid.clone(),
            Schedule::States(state_axes(d)?),
        ),
    };
    let law = scheduled_law(&spec, &grid).map_err(|e| e.to_string())?;
    let unlimited = scheduled_law(&unlimited(&spec), &grid).map_err(|e| e.to_string())?;
    Ok(Box::new(Lqr {
        law,
        unlimited,
        schedule,
    }))
}

/// The runtime's ADMM (table precision): solves every `every` ticks, and
/// in between applies the LQR with the plan's first correction
/// (`Mpc::apply`), as the firmware does.
struct Admm {
    runner: Box<dyn AdmmRunner>,
    mem: HostMemory,
    every: usize,
    tick: usize,
}

impl Controller for Admm {
    fn control(&mut self, x: &[f64; NX], x_ref: &[f64; NX]) -> Decision {
        let solve = self.tick.is_multiple_of(self.every.max(1));
        self.tick += 1;
        let run = if solve {
            self.runner.run(x, x_ref, &mut self.mem, None)
        } else {
            self.runner.apply(x, x_ref, &mut self.mem)
        };
        if run.solve.status.contains(Status::NON_FINITE_STATE) {
            // the plan was dropped: solve again at the next tick
            self.tick = 0;
        }
        let u: [f64; NU] = core::array::from_fn(|i| run.u0.get(i).copied().unwrap_or(f64::NAN));
        Decision {
            u,
            raw: u,
            status: run.solve.status,
            iterations: run.solve.iterations,
        }
    }
}

/// Clarabel on the blocked QP (the host reference of the MPC): solves
/// every `every` ticks; every tick applies `u_trim - K dx + c_0` (the LQR
/// plus the last solve's first correction), projected onto the actuator
/// limits, as the target's loop does.
struct Clarabel {
    design: MpcDesign,
    solver: HostSolver,
    limits: InputConstraints<f64, NU, MAX_ROWS>,
    tick: usize,
    correction: [f64; NU],
    status: Status,
}

/// Actuator rows the simulator's projection holds.
const MAX_ROWS: usize = 16;

impl Controller for Clarabel {
    fn control(&mut self, x: &[f64; NX], x_ref: &[f64; NX]) -> Decision {
        let d = &self.design;
        let trim: [f64; NU] = core::array::from_fn(|i| d.u_trim[i]);
        let dx: Vec<f64> = (0..NX).map(|i| x[i] - x_ref[i]).collect();
        if !dx.iter().all(|v| v.is_finite()) {
            self.tick = 0;
            self.correction = [0.0; NU];
            return Decision {
                u: trim,
                raw: trim,
                status: Status::NON_FINITE_STATE | Status::FALLBACK,
                iterations: 0,
            };
        }
        let solve_now = self.tick.is_multiple_of(d.every.max(1));
        self.tick += 1;
        let mut iterations = 0;
        if solve_now {
            match self.solver.solve(&dx, x_ref) {
                Ok(s) if matches!(s.status, HostStatus::Solved | HostStatus::AlmostSolved) => {
                    self.correction = core::array::from_fn(|i| s.c[i]);
                    iterations = s.iterations;
                    self.status = if s.active.is_empty() {
                        Status::EMPTY
                    } else {
                        Status::LIMITED
                    };
                }
                _ => {
                    // no plan: the LQR alone (projected below)
                    self.correction = [0.0; NU];
                    self.status = Status::FALLBACK;
                }
            }
        }
        corrected(
            &self.limits,
            (&d.qp.k, &trim),
            &self.correction,
            &dx,
            self.status,
            iterations,
        )
    }
}

/// The host reference's input: `u_trim - K dx + c_0` (the law plus the
/// last solve's first correction), projected onto the limits.
fn corrected(
    limits: &InputConstraints<f64, NU, MAX_ROWS>,
    (k, trim): (&Mat<f64>, &[f64; NU]),
    correction: &[f64; NU],
    dx: &[f64],
    mut status: Status,
    iterations: u32,
) -> Decision {
    let raw: [f64; NU] = core::array::from_fn(|i| {
        trim[i] + correction[i] - (0..NX).map(|j| k[(i, j)] * dx[j]).sum::<f64>()
    });
    let mut u = *trim;
    match limits.project(&raw, trim, &mut u).outcome {
        ProjectionOutcome::Inside => {}
        ProjectionOutcome::Projected | ProjectionOutcome::IterationLimit => {
            status |= Status::LIMITED
        }
        ProjectionOutcome::Failed => {
            u = *trim;
            status |= Status::FALLBACK;
        }
    }
    Decision {
        u,
        raw,
        status,
        iterations,
    }
}

/// The runtime's scheduled MPC (table precision), its scheduling variables
/// read from the state: solves every `every` ticks, applies the scheduled
/// LQR plus the plan's first correction in between.
struct ScheduledAdmm {
    runner: Box<dyn ScheduledRunner>,
    mem: ScheduledMemory,
    axes: Vec<usize>,
    every: usize,
    tick: usize,
}

impl Controller for ScheduledAdmm {
    fn control(&mut self, x: &[f64; NX], x_ref: &[f64; NX]) -> Decision {
        // the scheduling variables as the firmware sees them (f32 state)
        let s: Vec<f64> = self.axes.iter().map(|&i| f64::from(x[i] as f32)).collect();
        let solve = self.tick.is_multiple_of(self.every.max(1));
        self.tick += 1;
        let run = if solve {
            self.runner.run(&s, x, x_ref, &mut self.mem)
        } else {
            self.runner.apply(&s, x, x_ref, &mut self.mem)
        };
        if run
            .solve
            .status
            .intersects(Status::NON_FINITE_STATE | Status::NON_FINITE_SCHEDULE)
        {
            self.tick = 0;
        }
        let u: [f64; NU] = core::array::from_fn(|i| run.u0.get(i).copied().unwrap_or(f64::NAN));
        Decision {
            u,
            raw: u,
            status: run.solve.status,
            iterations: run.solve.iterations,
        }
    }
}

/// Clarabel on the scheduled MPC's host QP at the scheduling point
/// (`ScheduledMpcDesign::qp_at`), solved every `every` ticks; every tick
/// applies the scheduled law there plus the last solve's first correction,
/// projected.
struct ScheduledClarabel {
    design: ScheduledMpcDesign,
    axes: Vec<usize>,
    limits: InputConstraints<f64, NU, MAX_ROWS>,
    tick: usize,
    correction: [f64; NU],
    status: Status,
}

impl Controller for ScheduledClarabel {
    fn control(&mut self, x: &[f64; NX], x_ref: &[f64; NX]) -> Decision {
        let s: Vec<f64> = self.axes.iter().map(|&i| x[i]).collect();
        let (k, ut) = self.design.law_at(&s);
        let trim: [f64; NU] = core::array::from_fn(|i| ut[i]);
        let dx: Vec<f64> = (0..NX).map(|i| x[i] - x_ref[i]).collect();
        if !dx.iter().chain(&s).all(|v| v.is_finite()) {
            self.tick = 0;
            self.correction = [0.0; NU];
            return Decision {
                u: trim,
                raw: trim,
                status: Status::NON_FINITE_STATE | Status::FALLBACK,
                iterations: 0,
            };
        }
        let mut iterations = 0;
        if self.tick.is_multiple_of(self.design.centre().every.max(1)) {
            let (qp, _) = self.design.qp_at(&s);
            match HostSolver::new(&qp).solve(&dx, x_ref) {
                Ok(sol) if matches!(sol.status, HostStatus::Solved | HostStatus::AlmostSolved) => {
                    self.correction = core::array::from_fn(|i| sol.c[i]);
                    iterations = sol.iterations;
                    self.status = if sol.active.is_empty() {
                        Status::EMPTY
                    } else {
                        Status::LIMITED
                    };
                }
                _ => {
                    self.correction = [0.0; NU];
                    self.status = Status::FALLBACK;
                }
            }
        }
        self.tick += 1;
        corrected(
            &self.limits,
            (&k, &trim),
            &self.correction,
            &dx,
            self.status,
            iterations,
        )
    }
}

fn state_axes(d: &Design<'_>) -> Result<Vec<usize>, String> {
    d.spec
        .axes
        .iter()
        .map(|a| {
            a.state_index.ok_or_else(|| {
                format!(
                    "axis '{}' is an input; the simulator reads the scheduling variables from \
                     the state",
                    a.variable
                )
            })
        })
        .collect()
}

fn scheduled(
    kind: ControllerKind,
    d: &Design<'_>,
    s: &ScheduledMpcDesign,
) -> Result<Box<dyn Controller>, String> {
    let axes = state_axes(d)?;
    let every = s.centre().every;
    if kind == ControllerKind::MpcAdmm {
        let runner = s.runner().map_err(|e| e.to_string())?;
        let mem = runner.memory();
        Ok(Box::new(ScheduledAdmm {
            runner,
            mem,
            axes,
            every,
            tick: 0,
        }))
    } else {
        let c = s.centre();
        if c.h.len() > MAX_ROWS {
            return Err(format!(
                "{} actuator rows: the simulator's projection holds {MAX_ROWS}",
                c.h.len()
            ));
        }
        Ok(Box::new(ScheduledClarabel {
            design: s.clone(),
            axes,
            limits: padded_rows(&c.g, &c.h),
            tick: 0,
            correction: [0.0; NU],
            status: Status::EMPTY,
        }))
    }
}

/// Builds controller `kind` for design `d`.
pub fn build(kind: ControllerKind, d: &Design<'_>) -> Result<Box<dyn Controller>, ControllerError> {
    let err = |cause: String| ControllerError {
        file: d.spec.file.display().to_string(),
        kind: kind.name(),
        cause,
    };
    if (d.spec.states.len(), d.spec.inputs.len()) != (NX, NU) {
        return Err(err(format!(
            "the simulator flies RoboFly specs (10 states, 3 inputs); this one has {} and {}",
            d.spec.states.len(),
            d.spec.inputs.len()
        )));
    }
    match kind {
        ControllerKind::HoverLqr | ControllerKind::ScheduledLqr => lqr(kind, d).map_err(err),
        ControllerKind::MpcAdmm | ControllerKind::MpcClarabel if d.scheduled.is_some() => {
            let s = d
                .scheduled
                .ok_or_else(|| err("no scheduled MPC".to_string()))?;
            scheduled(kind, d, s).map_err(err)
        }
        ControllerKind::MpcAdmm | ControllerKind::MpcClarabel | ControllerKind::MpcAdmmPoint => {
            let m = d
                .mpc
                .ok_or_else(|| err("the spec has no [mpc] section".to_string()))?;
            if kind != ControllerKind::MpcClarabel {
                let runner = m.runner().map_err(|e| err(e.to_string()))?;
                let mem = runner.memory();
                Ok(Box::new(Admm {
                    runner,
                    mem,
                    every: m.every,
                    tick: 0,
                }))
            } else {
                if m.h.len() > MAX_ROWS {
                    return Err(err(format!(
                        "{} actuator rows: the simulator's projection holds {MAX_ROWS}",
                        m.h.len()
                    )));
                }
                Ok(Box::new(Clarabel {
                    design: m.clone(),
                    solver: HostSolver::new(&m.qp),
                    limits: padded_rows(&m.g, &m.h),
                    tick: 0,
                    correction: [0.0; NU],
                    status: Status::EMPTY,
                }))
            }
        }
    }
}
