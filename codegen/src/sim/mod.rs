//! Closed-loop simulation: the nonlinear RoboFly plant flying the generated
//! controllers through the runtime's own `f32` code.
//!
//! - [`plant`]: the 12-state rigid body of MODEL.md, RK4;
//! - [`scenario`]: flights as data (TOML), [`reference`](mod@reference): their set points;
//! - [`sensor`]: exact state or motion capture;
//! - [`controller`]: `hover-lqr`, `scheduled-lqr`, `mpc-admm`, `mpc-clarabel`;
//! - [`flight`]: the loop and its metrics;
//! - [`output`]: the metrics table and JSON, a flight's CSV.

pub mod controller;
pub mod flight;
pub mod output;
pub mod plant;
pub mod plot;
pub mod reference;
pub mod scenario;
pub mod sensor;
pub mod tables;

use crate::generate::{generate, Generated};
use crate::model::Model;
use crate::spec::{ModelSpec, Spec};
use controller::{build, Design};
use flight::{fly, Flight, Limits, Setup, StateRows};
use plant::Plant;
use scenario::{ControllerKind, Scenario};

/// Control rate used for continuous-time designs (the paper's CARE gain),
/// Hz: the rate of the shipped discrete schedules.
pub const CONTINUOUS_DESIGN_RATE: f64 = 1000.0;

/// Why a simulation cannot run.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The spec does not generate.
    #[error(transparent)]
    Generate(#[from] crate::generate::GenerateError),
    /// The spec is not one the simulator can fly.
    #[error("{file}: {cause}")]
    Spec {
        /// The spec.
        file: String,
        /// Cause.
        cause: String,
    },
    /// A controller cannot be built.
    #[error(transparent)]
    Controller(#[from] controller::ControllerError),
    /// The flight failed.
    #[error(transparent)]
    Flight(#[from] flight::FlightError),
}

/// A generated spec ready to fly.
pub struct Simulation {
    /// The spec.
    pub spec: Spec,
    /// What `gainsched generate` makes of it (tables, MPC).
    pub generated: Generated,
    /// The nominal plant of the spec's model parameters.
    pub plant: Plant,
    /// Control rate, Hz.
    pub rate_hz: f64,
    /// The spec's input limits.
    pub limits: Limits,
    /// The spec's state limits (`[mpc.state_limits]`; no rows without).
    pub state_limits: StateRows,
}

impl Simulation {
    /// Generates `spec` and prepares its plant; `rate_hz` overrides the
    /// spec's rate (needed only for continuous designs, which otherwise fly
    /// at [`CONTINUOUS_DESIGN_RATE`]).
    pub fn new(spec: Spec, rate_hz: Option<f64>) -> Result<Self, SimError> {
        let file = spec.file.display().to_string();
        let ModelSpec::Nonlinear(Model::Robofly(model)) = &spec.model else {
            return Err(SimError::Spec {
                file,
                cause: "the simulator flies the robofly model only".into(),
            });
        };
        let plant = Plant::new(model.params);
        let rate_hz = match (rate_hz, spec.rate_hz) {
            (Some(r), _) if !(r.is_finite() && r > 0.0) => {
                return Err(SimError::Spec {
                    file,
                    cause: format!("control rate {r} Hz is not positive"),
                })
            }
            (Some(r), Some(s)) if (r - s).abs() > 1e-9 * s => {
                return Err(SimError::Spec {
                    file,
                    cause: format!(
                    "the tables are designed for {s} Hz; flying them at {r} Hz is not the design"
                ),
                })
            }
            (Some(r), _) => r,
            (None, Some(s)) => s,
            (None, None) => CONTINUOUS_DESIGN_RATE,
        };
        let c = &spec.constraints;
        let limits = Limits {
            g: (0..c.h.len())
                .map(|i| core::array::from_fn(|j| c.g[(i, j)]))
                .collect(),
            h: c.h.clone(),
        };
        let state_limits = match spec.mpc.as_ref().and_then(|m| m.state_limits.as_ref()) {
            None => StateRows {
                g: Vec::new(),
                h: Vec::new(),
            },
            Some(l) if l.g.ncols() != tables::NX => {
                return Err(SimError::Spec {
                    file,
                    cause: format!(
                        "[mpc.state_limits] has {} columns; the simulator's state has {}",
                        l.g.ncols(),
                        tables::NX
                    ),
                })
            }
            Some(l) => StateRows {
                g: (0..l.rows())
                    .map(|i| core::array::from_fn(|j| l.g[(i, j)]))
                    .collect(),
                h: l.h.clone(),
            },
        };
        let generated = generate(&spec)?;
        Ok(Self {
            spec,
            generated,
            plant,
            rate_hz,
            limits,
            state_limits,
        })
    }

    /// The controllers of `scenario` this spec can fly (the MPC ones need
    /// an `[mpc]` section), with the ones it cannot.
    pub fn available(
        &self,
        wanted: &[ControllerKind],
    ) -> (Vec<ControllerKind>, Vec<ControllerKind>) {
        wanted
            .iter()
            .partition(|k| !k.is_mpc() || self.generated.mpc.is_some())
    }

    /// Flies `scenario` with `kind`.
    pub fn fly(
        &self,
        scenario: &Scenario,
        kind: ControllerKind,
        progress: &mut dyn FnMut(f64),
    ) -> Result<Flight, SimError> {
        let design = Design {
            spec: &self.spec,
            grid: &self.generated.grid,
            mpc: self.generated.mpc.as_ref(),
            scheduled: self.generated.scheduled_mpc.as_ref(),
        };
        let mut c = build(kind, &design)?;
        let setup = Setup {
            plant: self.plant,
            rate_hz: self.rate_hz,
            limits: &self.limits,
            state_limits: &self.state_limits,
        };
        Ok(fly(&setup, scenario, kind, c.as_mut(), progress)?)
    }
}
