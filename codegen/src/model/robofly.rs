//! The UW RoboFly (Dhingra, Kaheman, Fuller; `shared/MODEL.md`) on the paper's
//! 10-state controller vector `[dx, dy, dz, u, v, w, phi, theta, p, q]` with
//! inputs `[A, dA, Vo]` in volts.
//!
//! Rigid-body equations (MODEL.md, paper eqs. 2-7, with the `v'` typo fixed:
//! `omega x V` gives `r u - p w`):
//!
//! ```text
//! u' =  g sin(theta)          + f_a1 - (q w - r v)
//! v' = -g cos(theta) sin(phi) + f_a2 - (r u - p w)
//! w' = -g cos(theta) cos(phi) + f_a3 - (p v - q u) + Gamma(A) / (m + m_M)
//! p' = L + tau_r(dA) / Jxx - (Jzz - Jyy) / Jxx * q r
//! q' = M + tau_p(Vo) / Jyy - (Jxx - Jzz) / Jyy * r p
//! phi'   = p + (q sin(phi) + r cos(phi)) tan(theta)
//! theta' = q cos(phi) - r sin(phi)
//! ```
//!
//! The yaw rate `r` is a constant parameter (yaw is not controlled). The
//! position error `d` is expressed in the yaw-aligned frame, as in the paper's
//! control loop, so exactly `d' = Ry(theta) Rx(phi) V_b - psi' e_z x d` with
//! `psi' = (q sin(phi) + r cos(phi)) / cos(theta)`. At hover with `r = 0` its
//! linearization is the paper's `d' = V_b`; away from hover (tilted trims of a
//! gain schedule) it stays correct where `d' = V_b` does not.
//!
//! Optional stroke-averaged drag (not in the paper's controller model):
//! `f_d = -b_w (V_b + omega_b x (r_w e_z))` in the stroke plane (x_b, y_b)
//! acting `r_w` above the centre of mass, torque `r_w e_z x f_d`.

use super::{Dynamics, Real};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Stroke-averaged wing drag.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Drag {
    /// Drag coefficient `b_w` in N s/m (published insect-robot value ~2e-4).
    pub b_w: f64,
    /// Height `r_w` of the stroke plane's centre of pressure above the centre
    /// of mass, in m (published value ~9e-3).
    pub r_w: f64,
}

/// RoboFly parameters; defaults are the paper's Table 1 (SI units).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RoboflyParams {
    /// Robot mass, kg.
    pub mass: f64,
    /// Motion-capture marker mass, kg.
    pub marker_mass: f64,
    /// Principal inertia about x_b, kg m^2.
    pub jxx: f64,
    /// Principal inertia about y_b, kg m^2.
    pub jyy: f64,
    /// Principal inertia about z_b, kg m^2.
    pub jzz: f64,
    /// Gravitational acceleration, m/s^2.
    pub g: f64,
    /// Thrust map slope, N/V: `Gamma = thrust_gain * A + thrust_offset`.
    pub thrust_gain: f64,
    /// Thrust map offset, N.
    pub thrust_offset: f64,
    /// Roll torque map, N m/V: `tau_r = roll_torque_gain * dA`.
    pub roll_torque_gain: f64,
    /// Pitch torque map, N m/V: `tau_p = pitch_torque_gain * Vo`.
    pub pitch_torque_gain: f64,
    /// Constant body yaw rate `r`, rad/s (manufacturing asymmetry).
    pub yaw_rate: f64,
    /// Optional wing drag; `None` is the paper's model.
    pub drag: Option<Drag>,
}

impl Default for RoboflyParams {
    fn default() -> Self {
        Self {
            mass: 150e-6,
            marker_mass: 36e-6,
            jxx: 3.12e-9,
            jyy: 2.97e-9,
            jzz: 0.55e-9,
            g: 9.81,
            thrust_gain: 3.27e-5,
            thrust_offset: -0.0024,
            roll_torque_gain: 0.48e-6,
            pitch_torque_gain: 0.11e-6,
            yaw_rate: 0.0,
            drag: None,
        }
    }
}

/// The RoboFly model.
#[derive(Debug, Clone)]
pub struct Robofly {
    /// Parameters.
    pub params: RoboflyParams,
    states: Vec<String>,
    inputs: Vec<String>,
    state_units: Vec<String>,
    input_units: Vec<String>,
}

const STATES: [&str; 10] = ["dx", "dy", "dz", "u", "v", "w", "phi", "theta", "p", "q"];
const STATE_UNITS: [&str; 10] = [
    "m", "m", "m", "m/s", "m/s", "m/s", "rad", "rad", "rad/s", "rad/s",
];
const INPUTS: [&str; 3] = ["A", "dA", "Vo"];

/// The trim output "world-frame vertical acceleration" `Z'' = d(dz')/dt`
/// (m/s^2, up): a trim that cancels it instead of `w'` balances the weight
/// in accelerating flight at a tilt (thrust `m g / cos(theta)`), where
/// `w' = 0` balances only its body-z component (thrust `m g cos(theta)`).
pub const VERTICAL_ACCELERATION: &str = "vertical_acceleration";

fn owned(names: &[&str]) -> Vec<String> {
    names.iter().map(|s| s.to_string()).collect()
}

impl Robofly {
    /// A RoboFly with the given parameters.
    pub fn new(params: RoboflyParams) -> Self {
        Self {
            params,
            states: owned(&STATES),
            inputs: owned(&INPUTS),
            state_units: owned(&STATE_UNITS),
            input_units: owned(&["V", "V", "V"]),
        }
    }

    /// Total flying mass `m + m_M`, kg.
    pub fn total_mass(&self) -> f64 {
        self.params.mass + self.params.marker_mass
    }

    /// The amplitude that balances gravity in level hover, V.
    pub fn hover_amplitude(&self) -> f64 {
        let p = &self.params;
        (self.total_mass() * p.g - p.thrust_offset) / p.thrust_gain
    }
}

impl Default for Robofly {
    fn default() -> Self {
        Self::new(RoboflyParams::default())
    }
}

fn c<T: Real>(v: f64) -> T {
    T::cst(v)
}

impl Dynamics for Robofly {
    fn state_names(&self) -> &[String] {
        &self.states
    }
    fn input_names(&self) -> &[String] {
        &self.inputs
    }
    fn state_units(&self) -> &[String] {
        &self.state_units
    }
    fn input_units(&self) -> &[String] {
        &self.input_units
    }

    fn eval<T: Real>(&self, x: &[T], u: &[T], xdot: &mut [T]) {
        let p = &self.params;
        let d = Vector3::new(x[0], x[1], x[2]);
        let vb = Vector3::new(x[3], x[4], x[5]);
        let (phi, theta) = (x[6], x[7]);
        let omega = Vector3::new(x[8], x[9], c::<T>(p.yaw_rate));
        let (amp, d_amp, v_off) = (u[0], u[1], u[2]);
        let mtot = p.mass + p.marker_mass;

        let (sphi, cphi) = (phi.sin(), phi.cos());
        let (sth, cth) = (theta.sin(), theta.cos());
        let zero = c::<T>(0.0);

        // Forces per unit mass in the body frame.
        let gravity = Vector3::new(sth, -cth * sphi, -cth * cphi) * c::<T>(p.g);
        let thrust = (c::<T>(p.thrust_gain) * amp + c::<T>(p.thrust_offset)) / c::<T>(mtot);
        let mut force = gravity + Vector3::new(zero, zero, thrust);
        let mut torque_accel = Vector3::new(
            c::<T>(p.roll_torque_gain / p.jxx) * d_amp,
            c::<T>(p.pitch_torque_gain / p.jyy) * v_off,
            zero,
        );
        if let Some(drag) = p.drag {
            let lever = Vector3::new(zero, zero, c::<T>(drag.r_w));
            let vp = vb + omega.cross(&lever);
            let fd = Vector3::new(vp.x, vp.y, zero) * c::<T>(-drag.b_w);
            force += fd / c::<T>(mtot);
            let td = lever.cross(&fd);
            torque_accel += Vector3::new(td.x / c::<T>(p.jxx), td.y / c::<T>(p.jyy), zero);
        }
        let vdot = force - omega.cross(&vb);

        // Euler (gyroscopic) terms; r' is not propagated (r is a parameter).
        let (pr, qr, rr) = (omega.x, omega.y, omega.z);
        let pdot = torque_accel.x - c::<T>((p.jzz - p.jyy) / p.jxx) * qr * rr;
        let qdot = torque_accel.y - c::<T>((p.jxx - p.jzz) / p.jyy) * rr * pr;

        let phidot = pr + (qr * sphi + rr * cphi) * theta.tan();
        let thetadot = qr * cphi - rr * sphi;
        let psidot = (qr * sphi + rr * cphi) / cth;

        // Yaw-aligned position error: d' = Ry(theta) Rx(phi) V_b - psi' e_z x d,
        // with e_z x d = (-d_y, d_x, 0). `M = Ry Rx` has the entries
        //   [ cth   sth sphi   sth cphi ]
        //   [ 0     cphi      -sphi     ]
        //   [ -sth  cth sphi   cth cphi ]
        // and `M V_b` is summed over the columns in order, as a matrix
        // product does; the terms left out are exact zeros, so this is the
        // value of the matrix expression (the dropped products by 0 and 1
        // could only change the sign of an exact zero) at a tenth of its
        // operations.
        let (vx, vy, vz) = (vb.x, vb.y, vb.z);
        let ddot = [
            cth * vx + sth * sphi * vy + sth * cphi * vz + d.y * psidot,
            cphi * vy - sphi * vz - d.x * psidot,
            -sth * vx + cth * sphi * vy + cth * cphi * vz,
        ];

        let out = [
            ddot[0], ddot[1], ddot[2], vdot.x, vdot.y, vdot.z, phidot, thetadot, pdot, qdot,
        ];
        xdot.copy_from_slice(&out);
    }

    fn output_names(&self) -> &[String] {
        static OUTPUTS: std::sync::OnceLock<[String; 1]> = std::sync::OnceLock::new();
        OUTPUTS.get_or_init(|| [VERTICAL_ACCELERATION.to_string()])
    }

    /// `Z'' = d/dt (r3' V_b)` with `r3 = (-sin theta, cos theta sin phi,
    /// cos theta cos phi)` the vertical row of `Ry(theta) Rx(phi)` (yaw does
    /// not move the vertical).
    fn eval_outputs<T: Real>(&self, x: &[T], _u: &[T], xdot: &[T], out: &mut [T]) {
        let (phi, theta) = (x[6], x[7]);
        let (phid, thetad) = (xdot[6], xdot[7]);
        let (sphi, cphi) = (phi.sin(), phi.cos());
        let (sth, cth) = (theta.sin(), theta.cos());
        let r3 = [-sth, cth * sphi, cth * cphi];
        let r3d = [
            -cth * thetad,
            -sth * thetad * sphi + cth * cphi * phid,
            -sth * thetad * cphi - cth * sphi * phid,
        ];
        let mut acc = T::cst(0.0);
        for i in 0..3 {
            acc += r3d[i] * x[3 + i] + r3[i] * xdot[3 + i];
        }
        if let Some(o) = out.first_mut() {
            *o = acc;
        }
    }
}

impl Robofly {
    /// The paper's weights `Q = diag(0.02, 0.02, 0.01, 0.1, 0.1, 0.1, 1, 1, 4, 4)`
    /// as printed; the paper states no units, here they are read in SI units
    /// (m, m/s, rad, rad/s), which gives a slow (~12 s) position loop.
    pub fn paper_q() -> faer::Mat<f64> {
        let d = [0.02, 0.02, 0.01, 0.1, 0.1, 0.1, 1.0, 1.0, 4.0, 4.0];
        faer::Mat::from_fn(10, 10, |i, j| if i == j { d[i] } else { 0.0 })
    }

    /// The paper's `R = diag(2, 1, 1)` on `[A, dA, Vo]`, read per volt squared.
    pub fn paper_r() -> faer::Mat<f64> {
        let d = [2.0, 1.0, 1.0];
        faer::Mat::from_fn(3, 3, |i, j| if i == j { d[i] } else { 0.0 })
    }

    /// Level hover at the origin: every state 0, inputs `[A, dA, Vo]` free
    /// (initial guess `A = 120 V`) so that `w' = p' = q' = 0`.
    pub fn hover_trim_spec() -> super::TrimSpec {
        let mut values = std::collections::BTreeMap::new();
        values.insert("A".to_string(), 120.0);
        super::TrimSpec::new(values, &["A", "dA", "Vo"], &["w", "p", "q"])
    }
}
