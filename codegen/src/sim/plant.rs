//! The full nonlinear RoboFly rigid body for closed-loop simulation
//! (MODEL.md, paper eqs. 2-7 with the `v'` typo fixed), integrated with
//! classical RK4 at a fixed step.
//!
//! State (12): world position `[X, Y, Z]` (Z up), 3-2-1 Euler angles
//! `[phi, theta, psi]`, body velocity `[u, v, w]`, body rates `[p, q, r]`.
//! Inputs `[A, dA, Vo]` in volts.
//!
//! ```text
//! [X Y Z]' = Rz(psi) Ry(theta) Rx(phi) V_b
//! V_b'     = g_b + (Gamma(A) e_tilt + f_drag + R' f_ext) / (m + m_M) - omega x V_b
//! p'       = (tau_r(dA) + tau_drag,x) / Jxx - (Jzz - Jyy) / Jxx q r
//! q'       = (tau_p(Vo) + tau_drag,y) / Jyy - (Jxx - Jzz) / Jyy r p
//! r'       = 0    (r is the constant yaw-rate parameter, as in the paper)
//! ```
//!
//! Options beyond the paper's model, each neutral by default: multiplicative
//! errors on the thrust and torque maps, a thrust-vector tilt (the paper's
//! "body offset": the thrust acts along `e_tilt = Ry(t_y) Rx(t_x) e_z`), the
//! stroke-averaged drag of [`crate::model::Drag`], and an external force in
//! the world frame (disturbances).

use crate::model::RoboflyParams;
use nalgebra::{Matrix3, Vector3};

/// Number of plant states.
pub const NX: usize = 12;

/// Indices into the plant state.
pub mod idx {
    /// World X, m.
    pub const X: usize = 0;
    /// World Y, m.
    pub const Y: usize = 1;
    /// World Z (up), m.
    pub const Z: usize = 2;
    /// Roll, rad.
    pub const PHI: usize = 3;
    /// Pitch, rad.
    pub const THETA: usize = 4;
    /// Yaw, rad.
    pub const PSI: usize = 5;
    /// Body velocity x, m/s.
    pub const U: usize = 6;
    /// Body velocity y, m/s.
    pub const V: usize = 7;
    /// Body velocity z, m/s.
    pub const W: usize = 8;
    /// Roll rate, rad/s.
    pub const P: usize = 9;
    /// Pitch rate, rad/s.
    pub const Q: usize = 10;
    /// Yaw rate, rad/s.
    pub const R: usize = 11;
}

/// Plant parameters: the model's and the realism options.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plant {
    /// Rigid-body and actuator parameters (Table 1; drag and yaw rate too).
    pub params: RoboflyParams,
    /// Multiplies the thrust map (1 = nominal).
    pub thrust_scale: f64,
    /// Multiplies the roll torque map.
    pub roll_torque_scale: f64,
    /// Multiplies the pitch torque map.
    pub pitch_torque_scale: f64,
    /// Thrust-vector tilt `[about x_b, about y_b]`, rad.
    pub thrust_tilt: [f64; 2],
}

impl Plant {
    /// The nominal plant of `params` (no map errors, no tilt).
    pub fn new(params: RoboflyParams) -> Self {
        Self {
            params,
            thrust_scale: 1.0,
            roll_torque_scale: 1.0,
            pitch_torque_scale: 1.0,
            thrust_tilt: [0.0, 0.0],
        }
    }

    /// `x'` for state `x`, input `u` (V) and external world-frame force
    /// `f_ext` (N).
    pub fn derivative(&self, x: &[f64; NX], u: &[f64; 3], f_ext: &[f64; 3]) -> [f64; NX] {
        let p = &self.params;
        let mtot = p.mass + p.marker_mass;
        let (phi, theta, psi) = (x[idx::PHI], x[idx::THETA], x[idx::PSI]);
        let vb = Vector3::new(x[idx::U], x[idx::V], x[idx::W]);
        let omega = Vector3::new(x[idx::P], x[idx::Q], x[idx::R]);
        let rot = rotation(phi, theta, psi);

        let (sphi, cphi) = phi.sin_cos();
        let (sth, cth) = theta.sin_cos();
        let gravity = Vector3::new(sth, -cth * sphi, -cth * cphi) * p.g;
        let thrust = self.thrust_scale * (p.thrust_gain * u[0] + p.thrust_offset);
        let tilt = rotation(self.thrust_tilt[0], self.thrust_tilt[1], 0.0) * Vector3::z();
        let mut force =
            tilt * thrust + rot.transpose() * Vector3::new(f_ext[0], f_ext[1], f_ext[2]);
        let mut torque = Vector3::new(
            self.roll_torque_scale * p.roll_torque_gain * u[1],
            self.pitch_torque_scale * p.pitch_torque_gain * u[2],
            0.0,
        );
        if let Some(d) = p.drag {
            let lever = Vector3::new(0.0, 0.0, d.r_w);
            let vp = vb + omega.cross(&lever);
            let fd = Vector3::new(vp.x, vp.y, 0.0) * -d.b_w;
            force += fd;
            torque += lever.cross(&fd);
        }
        let vdot = gravity + force / mtot - omega.cross(&vb);
        let (pr, qr, rr) = (omega.x, omega.y, omega.z);
        let pdot = torque.x / p.jxx - (p.jzz - p.jyy) / p.jxx * qr * rr;
        let qdot = torque.y / p.jyy - (p.jxx - p.jzz) / p.jyy * rr * pr;
        let pos_dot = rot * vb;
        [
            pos_dot.x,
            pos_dot.y,
            pos_dot.z,
            pr + (qr * sphi + rr * cphi) * theta.tan(),
            qr * cphi - rr * sphi,
            (qr * sphi + rr * cphi) / cth,
            vdot.x,
            vdot.y,
            vdot.z,
            pdot,
            qdot,
            0.0,
        ]
    }

    /// One classical Runge-Kutta step of length `h` (s) with the input and
    /// the external force held over the step (zero-order hold).
    pub fn rk4(&self, x: &[f64; NX], u: &[f64; 3], f_ext: &[f64; 3], h: f64) -> [f64; NX] {
        let add = |a: &[f64; NX], k: &[f64; NX], s: f64| -> [f64; NX] {
            core::array::from_fn(|i| a[i] + s * k[i])
        };
        let k1 = self.derivative(x, u, f_ext);
        let k2 = self.derivative(&add(x, &k1, h / 2.0), u, f_ext);
        let k3 = self.derivative(&add(x, &k2, h / 2.0), u, f_ext);
        let k4 = self.derivative(&add(x, &k3, h), u, f_ext);
        core::array::from_fn(|i| x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
    }
}

/// `R = Rz(psi) Ry(theta) Rx(phi)`: body to world.
pub fn rotation(phi: f64, theta: f64, psi: f64) -> Matrix3<f64> {
    let (sphi, cphi) = phi.sin_cos();
    let (sth, cth) = theta.sin_cos();
    let (sps, cps) = psi.sin_cos();
    let rz = Matrix3::new(cps, -sps, 0.0, sps, cps, 0.0, 0.0, 0.0, 1.0);
    let ry = Matrix3::new(cth, 0.0, sth, 0.0, 1.0, 0.0, -sth, 0.0, cth);
    let rx = Matrix3::new(1.0, 0.0, 0.0, 0.0, cphi, -sphi, 0.0, sphi, cphi);
    rz * ry * rx
}

/// The paper's controller state `[dx, dy, dz, u, v, w, phi, theta, p, q]`
/// for plant state `x` and a world-frame position reference `pos_ref`: the
/// position error `pos - pos_ref` rotated by `-psi` into the yaw-aligned
/// frame (as in the paper's control loop).
pub fn controller_state(x: &[f64; NX], pos_ref: &[f64; 3]) -> [f64; 10] {
    let (sps, cps) = x[idx::PSI].sin_cos();
    let e = [x[0] - pos_ref[0], x[1] - pos_ref[1], x[2] - pos_ref[2]];
    [
        cps * e[0] + sps * e[1],
        -sps * e[0] + cps * e[1],
        e[2],
        x[idx::U],
        x[idx::V],
        x[idx::W],
        x[idx::PHI],
        x[idx::THETA],
        x[idx::P],
        x[idx::Q],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{derivative, Robofly};

    fn hover(params: RoboflyParams) -> (Plant, [f64; 3]) {
        let m = Robofly::new(params);
        (Plant::new(params), [m.hover_amplitude(), 0.0, 0.0])
    }

    #[test]
    fn hover_is_an_equilibrium() {
        let (plant, u) = hover(RoboflyParams::default());
        let mut x = [0.0; NX];
        for _ in 0..10_000 {
            x = plant.rk4(&x, &u, &[0.0; 3], 1e-4);
        }
        assert!(x.iter().all(|v| v.abs() < 1e-12), "{x:?}");
    }

    #[test]
    fn zero_thrust_is_free_fall_exact_under_rk4() {
        // Gamma(A) = 0 at A = -offset/gain; Z = -g t^2 / 2 is a polynomial
        // of degree 2, which RK4 integrates exactly
        let p = RoboflyParams::default();
        let plant = Plant::new(p);
        let a0 = -p.thrust_offset / p.thrust_gain;
        let mut x = [0.0; NX];
        for _ in 0..1000 {
            x = plant.rk4(&x, &[a0, 0.0, 0.0], &[0.0; 3], 1e-3);
        }
        assert!((x[idx::Z] + 0.5 * p.g).abs() < 1e-12, "{}", x[idx::Z]);
        assert!((x[idx::W] + p.g).abs() < 1e-12);
    }

    #[test]
    fn body_equations_agree_with_the_controller_model() {
        // with psi = 0 and the position at the reference, the 12-state plant
        // and the 10-state design model share u', v', w', phi', theta', p', q'
        // (and d' = X' when psi' = 0)
        let mut params = RoboflyParams {
            yaw_rate: 0.3,
            ..RoboflyParams::default()
        };
        params.drag = Some(crate::model::Drag {
            b_w: 2e-4,
            r_w: 9e-3,
        });
        let plant = Plant::new(params);
        let model = Robofly::new(params);
        let x = [
            0.0, 0.0, 0.0, 0.1, -0.2, 0.0, 0.3, -0.1, 0.05, 0.2, -0.4, 0.3,
        ];
        let u = [140.0, 10.0, -5.0];
        let f = plant.derivative(&x, &u, &[0.0; 3]);
        let sigma = controller_state(&x, &[0.0; 3]);
        let g = derivative(&model, &sigma, &u);
        let pairs = [
            (idx::U, 3),
            (idx::V, 4),
            (idx::W, 5),
            (idx::PHI, 6),
            (idx::THETA, 7),
            (idx::P, 8),
            (idx::Q, 9),
            (idx::X, 0),
            (idx::Y, 1),
            (idx::Z, 2),
        ];
        for (i, j) in pairs {
            assert!(
                (f[i] - g[j]).abs() < 1e-12 * (1.0 + g[j].abs()),
                "{i}: {} vs {}",
                f[i],
                g[j]
            );
        }
    }

    #[test]
    fn external_force_accelerates_the_body_by_f_over_m() {
        let (plant, u) = hover(RoboflyParams::default());
        let p = plant.params;
        let x = [0.0, 0.0, 0.0, 0.0, 0.0, 0.7, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let f = plant.derivative(&x, &u, &[1e-3, 0.0, 0.0]);
        // yawed by 0.7 rad: the world-x force appears rotated in the body frame
        let a = 1e-3 / (p.mass + p.marker_mass);
        assert!((f[idx::U] - a * 0.7f64.cos()).abs() < 1e-9);
        assert!((f[idx::V] + a * 0.7f64.sin()).abs() < 1e-9);
    }

    #[test]
    fn yaw_rotates_the_position_error_into_the_yaw_aligned_frame() {
        let mut x = [0.0; NX];
        x[idx::X] = 1.0;
        x[idx::PSI] = std::f64::consts::FRAC_PI_2;
        let s = controller_state(&x, &[0.0; 3]);
        assert!(s[0].abs() < 1e-15 && (s[1] + 1.0).abs() < 1e-15, "{s:?}");
    }
}
