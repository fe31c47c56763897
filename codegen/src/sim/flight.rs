//! One simulated flight: a scenario flown by one controller, and its
//! metrics.
//!
//! Every control period (the spec's rate): the controller state is formed
//! from the exact or measured plant state (world position error rotated by
//! `-psi` into the yaw-aligned frame, body velocity, roll, pitch, body
//! rates), the reference's velocity and attitude feed-forward (the tilt
//! that produces the reference acceleration) are put in the same frame,
//! and the controller's input is held over the period while RK4 integrates
//! the nonlinear plant at the scenario's step.

use super::controller::{Controller, Decision};
use super::plant::{controller_state, idx, rotation, Plant, NX};
use super::reference::SetPoint;
use super::scenario::{ControllerKind, Scenario};
use super::sensor::{MocapSensor, Rng};
use super::tables::{NU, NX as NSIGMA};
use gainsched_runtime::Status;
use nalgebra::Vector3;
use std::collections::VecDeque;

/// One control period of a flight.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Record {
    /// Time at the start of the period, s.
    pub t: f64,
    /// True plant state at `t`.
    pub x: [f64; NX],
    /// The reference at `t` (world).
    pub reference: SetPoint,
    /// Controller state the controller saw (measured when mocap is on).
    pub sigma: [f64; 10],
    /// Its reference (velocity and attitude feed-forward).
    pub sigma_ref: [f64; 10],
    /// Input sent, V.
    pub u: [f64; NU],
    /// Controller input before the final projection, V.
    pub raw: [f64; NU],
    /// Runtime status.
    pub status: Status,
    /// Solver iterations.
    pub iterations: u32,
    /// External force acting at `t` (disturbance and pushes), N, world.
    pub force: [f64; 3],
}

impl Record {
    /// World position error (true position minus reference), m.
    pub fn error(&self) -> [f64; 3] {
        core::array::from_fn(|i| self.x[idx::X + i] - self.reference.position[i])
    }
}

/// Summary numbers of a flight.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Metrics {
    /// RMS of the 3-D position error, m.
    pub rms_position: f64,
    /// Largest 3-D position error, m.
    pub max_position: f64,
    /// RMS of the horizontal (x-y) position error, m.
    pub rms_xy: f64,
    /// Largest tilt of the thrust axis from vertical, deg: the largest
    /// `acos(cos(phi) cos(theta))` over the records.
    pub max_tilt_deg: f64,
    /// Largest `|phi|` (roll) over the records, deg.
    pub max_abs_phi_deg: f64,
    /// Largest `|theta|` (pitch) over the records, deg.
    pub max_abs_theta_deg: f64,
    /// Time beyond the spec's state limits, s: the number of records
    /// (control periods) whose state violates some row of
    /// `[mpc.state_limits]` by more than [`STATE_LIMIT_TOLERANCE`],
    /// `G_x x - h_x > 1e-9`, times the period. `x` is the state the rows
    /// are written over, taken from the true plant state at the period's
    /// start (not the measured one): the model's `[dx, dy, dz, u, v, w,
    /// phi, theta, p, q]`, SI, absolute (not relative to a trim), position
    /// as the error to the reference. 0 without state limits.
    pub time_beyond_state_limit: f64,
    /// Largest `G_x x - h_x` over the records and rows (same `x`), in the
    /// units of the row's bound (a `box` row: the state's SI unit; a
    /// `linear` row: its written unit, deg for the envelope's tilt octagon,
    /// whose rows have unit normals); negative: the flight kept that margin
    /// to every row. `None`: the spec has no state limits.
    pub max_state_limit_excess: Option<f64>,
    /// Share of control periods with an input on a limit (within 1 mV).
    pub limit_active_share: f64,
    /// Control periods whose input before the final projection violated a
    /// limit by more than 1 mV.
    pub violations_before_projection: usize,
    /// Largest such violation, V.
    pub max_violation_before_projection: f64,
    /// Control periods whose sent input violated a limit by more than 1 mV
    /// (must be 0).
    pub violations_sent: usize,
    /// Control periods with `FALLBACK` (safe output).
    pub fallbacks: usize,
    /// Share of control periods outside the schedule's grid (clamped).
    pub clamped_share: f64,
    /// Position error within the scenario's tolerance over its final window.
    pub settled: bool,
    /// First time from which the error stays within the tolerance, s
    /// (`None`: never).
    pub settling_time: Option<f64>,
    /// 3-D position error at the end, m.
    pub final_error: f64,
    /// Largest acceleration of the body (world frame, over one control
    /// period), in g.
    pub peak_acceleration_g: f64,
    /// Mean solver iterations per period.
    pub mean_iterations: f64,
}

/// A flown scenario.
#[derive(Debug, Clone)]
pub struct Flight {
    /// Who flew.
    pub controller: ControllerKind,
    /// Control rate, Hz.
    pub rate_hz: f64,
    /// One record per control period.
    pub records: Vec<Record>,
    /// The summary.
    pub metrics: Metrics,
}

/// Why a scenario cannot be flown.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct FlightError(pub String);

/// Linear rows `g v <= h` over an `N`-vector, for metrics.
#[derive(Debug, Clone, PartialEq)]
pub struct Rows<const N: usize> {
    /// Rows.
    pub g: Vec<[f64; N]>,
    /// Bounds.
    pub h: Vec<f64>,
}

impl<const N: usize> Rows<N> {
    /// Largest `g v - h` (negative inside; `-inf` without rows).
    pub fn excess(&self, v: &[f64; N]) -> f64 {
        self.g
            .iter()
            .zip(&self.h)
            .map(|(g, h)| g.iter().zip(v).map(|(a, b)| a * b).sum::<f64>() - h)
            .fold(f64::NEG_INFINITY, f64::max)
    }
}

/// The input limits, for metrics: rows `g u <= h`, V.
pub type Limits = Rows<NU>;

/// The spec's state limits (`[mpc.state_limits]`, as stored in
/// [`StateLimits`](crate::spec::StateLimits): SI states), for metrics: rows
/// `G_x x <= h_x` over the controller state `[dx, dy, dz, u, v, w, phi,
/// theta, p, q]`; no rows without state limits.
pub type StateRows = Rows<NSIGMA>;

/// A state row counts as violated when `G_x x - h_x` exceeds this, in the
/// row's units (strict: rounding only).
pub const STATE_LIMIT_TOLERANCE: f64 = 1e-9;

/// How to fly.
pub struct Setup<'a> {
    /// The plant without the scenario's realism options (they are applied
    /// on top).
    pub plant: Plant,
    /// Control rate, Hz.
    pub rate_hz: f64,
    /// Input limits.
    pub limits: &'a Limits,
    /// State limits (none: no rows).
    pub state_limits: &'a StateRows,
}

/// The controller state's reference: zero position error (the error is
/// already relative), the reference velocity in the body frame of the
/// feed-forward attitude, and that attitude, which tilts the thrust axis
/// along `g e_z + a_ref` (seen in the yaw-aligned frame of `psi`).
pub fn sigma_ref(r: &SetPoint, psi: f64, g: f64) -> [f64; 10] {
    let (s, c) = psi.sin_cos();
    let a = r.acceleration;
    let ax = c * a[0] + s * a[1];
    let ay = -s * a[0] + c * a[1];
    let az = g + a[2];
    let theta = ax.atan2(az);
    let phi = (-ay).atan2(ax.hypot(az));
    let rot = rotation(phi, theta, psi);
    let vb = rot.transpose() * Vector3::new(r.velocity[0], r.velocity[1], r.velocity[2]);
    [0.0, 0.0, 0.0, vb.x, vb.y, vb.z, phi, theta, 0.0, 0.0]
}

/// Flies `scenario` with `controller` (of kind `kind`) on `setup`;
/// `progress(fraction)` is called now and then.
pub fn fly(
    setup: &Setup<'_>,
    scenario: &Scenario,
    kind: ControllerKind,
    controller: &mut dyn Controller,
    progress: &mut dyn FnMut(f64),
) -> Result<Flight, FlightError> {
    let real = &scenario.realism;
    let mut plant = setup.plant;
    plant.params.drag = real.drag;
    plant.params.yaw_rate = real.yaw_rate;
    plant.thrust_scale = real.thrust_scale;
    plant.roll_torque_scale = real.roll_torque_scale;
    plant.pitch_torque_scale = real.pitch_torque_scale;
    plant.thrust_tilt = real.tilt;
    let g = plant.params.g;

    let period = 1.0 / setup.rate_hz;
    let substeps = (period / scenario.step).round().max(1.0);
    if ((substeps * scenario.step) - period).abs() > 1e-9 * period {
        return Err(FlightError(format!(
            "{}: step {} s does not divide the control period {} s ({} Hz)",
            scenario.file.display(),
            scenario.step,
            period,
            setup.rate_hz
        )));
    }
    let substeps = substeps as usize;
    let h = period / substeps as f64;
    let steps = (scenario.duration * setup.rate_hz).round() as usize;
    let delay_steps = (real.delay / h).round() as usize;

    // initial state: the reference at t = 0 plus the scenario's offset
    let r0 = scenario.reference.at(0.0, g);
    let st = &scenario.start;
    let mut x = [0.0; NX];
    for i in 0..3 {
        x[idx::X + i] = r0.position[i] + st.position[i];
    }
    x[idx::PHI] = st.attitude[0];
    x[idx::THETA] = st.attitude[1];
    x[idx::PSI] = st.attitude[2];
    let rot = rotation(st.attitude[0], st.attitude[1], st.attitude[2]);
    let vb0 = rot.transpose() * Vector3::new(r0.velocity[0], r0.velocity[1], r0.velocity[2]);
    x[idx::U] = vb0.x + st.velocity[0];
    x[idx::V] = vb0.y + st.velocity[1];
    x[idx::W] = vb0.z + st.velocity[2];
    x[idx::P] = st.rates[0];
    x[idx::Q] = st.rates[1];
    x[idx::R] = real.yaw_rate;

    let mut mocap = real.mocap.map(|m| MocapSensor::new(m, real.seed));
    let mut rng = Rng::new(real.seed, 2);
    let mut random_force = [0.0; 3];
    if let Some(d) = real.disturbance {
        random_force = core::array::from_fn(|_| d.force * rng.normal());
    }
    // inputs in flight: (first RK4 step index at which it applies, input)
    let mut queue: VecDeque<(usize, [f64; NU])> = VecDeque::new();
    let mut applied: Option<[f64; NU]> = None;
    let mut records = Vec::with_capacity(steps);
    let report_every = (steps / 20).max(1);

    for k in 0..steps {
        let t = k as f64 * period;
        if k % report_every == 0 {
            progress(k as f64 / steps as f64);
        }
        let reference = scenario.reference.at(t, g);
        if let Some(m) = mocap.as_mut() {
            m.offer(t, &x);
        }
        let seen = mocap.as_ref().map_or(x, |m| m.estimate());
        let sigma = controller_state(&seen, &reference.position);
        let sref = sigma_ref(&reference, seen[idx::PSI], g);
        let Decision {
            u,
            raw,
            status,
            iterations,
        } = controller.control(&sigma, &sref);
        let force = external(real, t, &random_force);
        records.push(Record {
            t,
            x,
            reference,
            sigma,
            sigma_ref: sref,
            u,
            raw,
            status,
            iterations,
            force,
        });
        queue.push_back((k * substeps + delay_steps, u));
        for j in 0..substeps {
            let n = k * substeps + j;
            while queue.front().is_some_and(|(at, _)| *at <= n) {
                applied = queue.pop_front().map(|(_, u)| u);
            }
            // before the first (delayed) input arrives, the first one is held
            let u_now = applied.unwrap_or(u);
            let tj = n as f64 * h;
            if j > 0 {
                if let Some(m) = mocap.as_mut() {
                    m.offer(tj, &x);
                }
            }
            let f = external(real, tj, &random_force);
            x = plant.rk4(&x, &u_now, &f, h);
            if let Some(d) = real.disturbance {
                let a = (-h / d.correlation).exp();
                let s = d.force * (1.0 - a * a).sqrt();
                for v in random_force.iter_mut() {
                    *v = a * *v + s * rng.normal();
                }
            }
        }
        if !x.iter().all(|v| v.is_finite()) {
            return Err(FlightError(format!(
                "{}: {}: the plant state became non-finite at t = {:.4} s",
                scenario.name,
                kind.name(),
                t + period
            )));
        }
    }
    progress(1.0);
    let metrics = metrics(&records, scenario, setup, period, g);
    Ok(Flight {
        controller: kind,
        rate_hz: setup.rate_hz,
        records,
        metrics,
    })
}

fn external(real: &super::scenario::Realism, t: f64, random: &[f64; 3]) -> [f64; 3] {
    let mut f = *random;
    for p in &real.pushes {
        if t >= p.start && t < p.start + p.duration {
            for (fi, pi) in f.iter_mut().zip(&p.force) {
                *fi += pi;
            }
        }
    }
    f
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

fn metrics(
    records: &[Record],
    scenario: &Scenario,
    setup: &Setup<'_>,
    period: f64,
    g: f64,
) -> Metrics {
    let limits = setup.limits;
    let n = records.len().max(1) as f64;
    let errors: Vec<f64> = records.iter().map(|r| norm(&r.error())).collect();
    let xy: Vec<f64> = records.iter().map(|r| norm(&r.error()[..2])).collect();
    let rms = |v: &[f64]| (v.iter().map(|e| e * e).sum::<f64>() / n).sqrt();
    let tol = scenario.settle.tolerance;
    let last_bad = errors.iter().rposition(|e| *e > tol);
    let settling_time = match last_bad {
        None => Some(0.0),
        Some(i) if i + 1 < records.len() => Some(records[i + 1].t),
        Some(_) => None,
    };
    let end = records.last().map_or(0.0, |r| r.t + period);
    let settled = settling_time.is_some_and(|t| t <= end - scenario.settle.window);
    const MV: f64 = 1e-3;
    let excess_raw: Vec<f64> = records.iter().map(|r| limits.excess(&r.raw)).collect();
    let world_velocity = |r: &Record| {
        let rot = rotation(r.x[idx::PHI], r.x[idx::THETA], r.x[idx::PSI]);
        rot * Vector3::new(r.x[idx::U], r.x[idx::V], r.x[idx::W])
    };
    let peak_acceleration_g = records
        .windows(2)
        .map(|w| (world_velocity(&w[1]) - world_velocity(&w[0])).norm() / period / g)
        .fold(0.0, f64::max);
    let max_abs_deg = |i: usize| {
        records
            .iter()
            .map(|r| r.x[i].abs().to_degrees())
            .fold(0.0, f64::max)
    };
    let rows = setup.state_limits;
    let state_excess: Vec<f64> = records
        .iter()
        .map(|r| rows.excess(&controller_state(&r.x, &r.reference.position)))
        .collect();
    Metrics {
        rms_position: rms(&errors),
        max_position: errors.iter().copied().fold(0.0, f64::max),
        rms_xy: rms(&xy),
        max_tilt_deg: records
            .iter()
            .map(|r| {
                (r.x[idx::PHI].cos() * r.x[idx::THETA].cos())
                    .clamp(-1.0, 1.0)
                    .acos()
                    .to_degrees()
            })
            .fold(0.0, f64::max),
        max_abs_phi_deg: max_abs_deg(idx::PHI),
        max_abs_theta_deg: max_abs_deg(idx::THETA),
        time_beyond_state_limit: state_excess
            .iter()
            .filter(|e| **e > STATE_LIMIT_TOLERANCE)
            .count() as f64
            * period,
        max_state_limit_excess: (!rows.h.is_empty()).then(|| {
            state_excess
                .iter()
                .copied()
                .fold(f64::NEG_INFINITY, f64::max)
        }),
        limit_active_share: records
            .iter()
            .filter(|r| limits.excess(&r.u) >= -MV)
            .count() as f64
            / n,
        violations_before_projection: excess_raw.iter().filter(|e| **e > MV).count(),
        max_violation_before_projection: excess_raw.iter().copied().fold(0.0, f64::max),
        violations_sent: records.iter().filter(|r| limits.excess(&r.u) > MV).count(),
        fallbacks: records
            .iter()
            .filter(|r| r.status.contains(Status::FALLBACK))
            .count(),
        clamped_share: records
            .iter()
            .filter(|r| r.status.intersects(Status::CLAMPED))
            .count() as f64
            / n,
        settled,
        settling_time,
        final_error: errors.last().copied().unwrap_or(0.0),
        peak_acceleration_g,
        mean_iterations: records.iter().map(|r| r.iterations as f64).sum::<f64>() / n,
    }
}
