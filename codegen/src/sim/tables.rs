//! The generated schedule tables rebuilt in memory, in `f32`, behind the
//! runtime's own `Schedule::control`: the simulator flies exactly the code
//! and the numbers the firmware uses.

use crate::grid::GridResult;
use crate::limits::padded_rows;
use crate::spec::Spec;
use gainsched_runtime::{InputConstraints, Schedule, Status};

/// RoboFly controller state count.
pub const NX: usize = 10;
/// RoboFly input count.
pub const NU: usize = 3;

/// The scheduled LQR law of a generated schedule, sized at run time.
pub trait ScheduledLaw: Send + Sync {
    /// `u = u_trim(s) - K(s) (x - x_ref)` projected onto the limits, by the
    /// runtime in `f32`; `s` holds one value per axis.
    fn control(&self, s: &[f32], x: &[f32; NX], x_ref: &[f32; NX]) -> ([f32; NU], Status);
}

/// Most limit rows the simulator flies (fewer are padded to this many).
const MAX_ROWS: usize = 10;

struct Law<const NS: usize>(Schedule<f32, NX, NU, NS, MAX_ROWS>);

impl<const NS: usize> ScheduledLaw for Law<NS> {
    fn control(&self, s: &[f32], x: &[f32; NX], x_ref: &[f32; NX]) -> ([f32; NU], Status) {
        let mut sv = [0.0f32; NS];
        for (o, v) in sv.iter_mut().zip(s) {
            *o = *v;
        }
        let mut u = [0.0f32; NU];
        let status = self.0.control(&sv, x, x_ref, &mut u);
        (u, status)
    }
}

/// Why the tables cannot be flown.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "the simulator flies RoboFly schedules (10 states, 3 inputs, 1-4 axes, 0-10 limit rows); {0}"
)]
pub struct TablesError(pub String);

fn leak<T>(v: Vec<T>) -> &'static [T] {
    Box::leak(v.into_boxed_slice())
}

fn build<const NS: usize>(spec: &Spec, grid: &GridResult) -> Box<dyn ScheduledLaw> {
    let f = |v: f64| v as f32;
    let axes: [&'static [f32]; NS] =
        core::array::from_fn(|i| leak(spec.axes[i].breakpoints.iter().map(|v| f(*v)).collect()));
    let k = leak(
        grid.nodes
            .iter()
            .map(|n| core::array::from_fn(|i| core::array::from_fn(|j| f(n.lqr.k[(i, j)]))))
            .collect(),
    );
    let x_trim = leak(
        grid.nodes
            .iter()
            .map(|n| core::array::from_fn(|j| f(n.x_trim[j])))
            .collect(),
    );
    let u_trim = leak(
        grid.nodes
            .iter()
            .map(|n| core::array::from_fn(|j| f(n.u_trim[j])))
            .collect(),
    );
    // rows padded to MAX_ROWS: the same operations on the real rows as the
    // firmware's exact row count (see `padded_rows`)
    let c = &spec.constraints;
    let constraints: InputConstraints<f32, NU, MAX_ROWS> = padded_rows(&c.g, &c.h);
    let coupled = c
        .closed_form
        .as_ref()
        .map(|cf| gainsched_runtime::CoupledBox {
            reflected: core::array::from_fn(|j| cf.reflected[j]),
            centre: core::array::from_fn(|j| f(cf.centre[j])),
            lower: core::array::from_fn(|j| f(cf.lower[j])),
            weight: core::array::from_fn(|j| f(cf.weight[j])),
            pieces: leak(cf.pieces_in()),
        });
    Box::new(Law::<NS>(Schedule {
        format_version: gainsched_runtime::FORMAT_VERSION,
        state_names: [""; NX],
        input_names: [""; NU],
        axis_names: [""; NS],
        axes,
        k,
        x_trim,
        u_trim,
        constraints,
        coupled,
    }))
}

/// The `f32` runtime law over `grid` (the tables of `spec`, rounded exactly
/// as the emitted module rounds them). The tables live for the rest of the
/// process (a simulator builds a handful).
pub fn scheduled_law(spec: &Spec, grid: &GridResult) -> Result<Box<dyn ScheduledLaw>, TablesError> {
    if (spec.states.len(), spec.inputs.len()) != (NX, NU) {
        return Err(TablesError(format!(
            "this one has {} states and {} inputs",
            spec.states.len(),
            spec.inputs.len()
        )));
    }
    let rows = spec.constraints.h.len();
    if rows > MAX_ROWS {
        return Err(TablesError(format!("this one has {rows} limit rows")));
    }
    match spec.axes.len() {
        1 => Ok(build::<1>(spec, grid)),
        2 => Ok(build::<2>(spec, grid)),
        3 => Ok(build::<3>(spec, grid)),
        4 => Ok(build::<4>(spec, grid)),
        n => Err(TablesError(format!("this one has {n} axes"))),
    }
}
