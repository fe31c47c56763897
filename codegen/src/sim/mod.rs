//! Closed-loop simulation: the nonlinear plant the generated controllers fly.

pub mod plant;
pub mod tables;

use crate::spec::Axis;
use gainsched_runtime::Status;
use plant::{controller_state, Plant};
use tables::{ScheduledLaw, TablesError};

/// One control period of a simulated flight.
#[derive(Debug, Clone, Copy)]
pub struct Sample {
    /// Time at the start of the period, s.
    pub t: f64,
    /// Plant state at `t`.
    pub x: [f64; plant::NX],
    /// Input applied over the period, V.
    pub u: [f64; 3],
    /// The runtime's status for that input.
    pub status: Status,
}

/// A hover flight: hold a fixed position set point.
#[derive(Debug, Clone, Copy)]
pub struct Hover {
    /// Controller rate, Hz.
    pub rate_hz: f64,
    /// RK4 steps per control period.
    pub substeps: usize,
    /// Flight time, s.
    pub duration: f64,
    /// World position set point, m (zero velocity and attitude).
    pub pos_ref: [f64; 3],
}

/// Flies `law` (input held over each control period) from plant state `x0`
/// as `flight` says. The scheduling variables are read from the controller
/// state, as on the robot; every axis must be a state.
pub fn hover(
    plant: &Plant,
    law: &dyn ScheduledLaw,
    axes: &[Axis],
    x0: &[f64; plant::NX],
    flight: &Hover,
) -> Result<Vec<Sample>, TablesError> {
    let Hover {
        rate_hz,
        substeps,
        duration,
        pos_ref,
    } = *flight;
    let idx: Vec<usize> = axes
        .iter()
        .map(|a| {
            a.state_index.ok_or_else(|| {
                TablesError(format!("axis '{}' is an input, not a state", a.variable))
            })
        })
        .collect::<Result<_, _>>()?;
    let period = 1.0 / rate_hz;
    let h = period / substeps.max(1) as f64;
    let steps = (duration * rate_hz).round() as usize;
    let mut x = *x0;
    let mut out = Vec::with_capacity(steps);
    for k in 0..steps {
        let sigma = controller_state(&x, &pos_ref);
        let sig32: [f32; 10] = core::array::from_fn(|i| sigma[i] as f32);
        let s: Vec<f32> = idx.iter().map(|&i| sig32[i]).collect();
        let (u32s, status) = law.control(&s, &sig32, &[0.0; 10]);
        let u = u32s.map(f64::from);
        out.push(Sample {
            t: k as f64 * period,
            x,
            u,
            status,
        });
        for _ in 0..substeps.max(1) {
            x = plant.rk4(&x, &u, &[0.0; 3], h);
        }
    }
    Ok(out)
}
