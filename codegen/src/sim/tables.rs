//! The generated schedule tables rebuilt in memory, in `f32`, behind the
//! runtime's own `Schedule::control`: the simulator flies exactly the code
//! and the numbers the firmware uses.

use crate::schedule::GridResult;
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

struct Law<const NS: usize, const NC: usize>(Schedule<f32, NX, NU, NS, NC>);

impl<const NS: usize, const NC: usize> ScheduledLaw for Law<NS, NC> {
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

fn build<const NS: usize, const NC: usize>(
    spec: &Spec,
    grid: &GridResult,
) -> Box<dyn ScheduledLaw> {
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
    let c = &spec.constraints;
    let constraints: InputConstraints<f32, NU, NC> = InputConstraints {
        g: core::array::from_fn(|i| core::array::from_fn(|j| f(c.g[(i, j)]))),
        h: core::array::from_fn(|i| f(c.h[i])),
    };
    Box::new(Law::<NS, NC>(Schedule {
        format_version: gainsched_runtime::FORMAT_VERSION,
        state_names: [""; NX],
        input_names: [""; NU],
        axis_names: [""; NS],
        axes,
        k,
        x_trim,
        u_trim,
        constraints,
    }))
}

fn by_nc<const NS: usize>(
    spec: &Spec,
    grid: &GridResult,
) -> Result<Box<dyn ScheduledLaw>, TablesError> {
    macro_rules! arms {
        ($($nc:literal),*) => {
            match spec.constraints.h.len() {
                $($nc => Ok(build::<NS, $nc>(spec, grid)),)*
                n => Err(TablesError(format!("this one has {n} limit rows"))),
            }
        };
    }
    arms!(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10)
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
    match spec.axes.len() {
        1 => by_nc::<1>(spec, grid),
        2 => by_nc::<2>(spec, grid),
        3 => by_nc::<3>(spec, grid),
        4 => by_nc::<4>(spec, grid),
        n => Err(TablesError(format!("this one has {n} axes"))),
    }
}
