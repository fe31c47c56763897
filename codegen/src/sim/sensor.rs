//! What the controller sees: the exact state, or motion capture (pose at a
//! fixed rate with Gaussian noise, velocities and body rates by finite
//! differences of consecutive samples, as on the paper's robot).

use super::plant::{idx, NX};
use super::scenario::Mocap;
use crate::rng::SplitMix;

/// Deterministic random numbers: the generator's SplitMix64 with
/// Box-Muller normals.
#[derive(Debug, Clone)]
pub struct Rng {
    mix: SplitMix,
    spare: Option<f64>,
}

impl Rng {
    /// Seeded generator; `stream` separates independent uses of one seed.
    pub fn new(seed: u64, stream: u64) -> Self {
        let mut mix = SplitMix::new(seed ^ stream.wrapping_mul(0xd1b5_4a32_d192_ed03));
        mix.next_u64();
        Self { mix, spare: None }
    }

    /// Uniform in `(0, 1]`.
    fn uniform(&mut self) -> f64 {
        ((self.mix.next_u64() >> 11) as f64 + 1.0) / (1u64 << 53) as f64
    }

    /// Standard normal.
    pub fn normal(&mut self) -> f64 {
        if let Some(s) = self.spare.take() {
            return s;
        }
        let r = (-2.0 * self.uniform().ln()).sqrt();
        let a = 2.0 * std::f64::consts::PI * self.uniform();
        self.spare = Some(r * a.sin());
        r * a.cos()
    }
}

/// A measured pose.
#[derive(Debug, Clone, Copy)]
struct Pose {
    t: f64,
    position: [f64; 3],
    attitude: [f64; 3],
}

/// Motion capture between the plant and the controller.
#[derive(Debug, Clone)]
pub struct MocapSensor {
    cfg: Mocap,
    rng: Rng,
    next: f64,
    last: Option<Pose>,
    estimate: [f64; NX],
}

fn wrap(a: f64) -> f64 {
    let tau = 2.0 * std::f64::consts::PI;
    a - tau * (a / tau).round()
}

impl MocapSensor {
    /// A sensor sampling at `cfg.rate` from `t = 0`, seeded.
    pub fn new(cfg: Mocap, seed: u64) -> Self {
        Self {
            cfg,
            rng: Rng::new(seed, 1),
            next: 0.0,
            last: None,
            estimate: [0.0; NX],
        }
    }

    /// Offers the true state at time `t`; takes a sample when one is due
    /// (the first at `t = 0`, then every `1/rate`).
    pub fn offer(&mut self, t: f64, x: &[f64; NX]) {
        if t + 1e-12 < self.next {
            return;
        }
        self.next += 1.0 / self.cfg.rate;
        let (pn, an) = (self.cfg.position_noise, self.cfg.attitude_noise);
        let pose = Pose {
            t,
            position: core::array::from_fn(|i| x[idx::X + i] + pn * self.rng.normal()),
            attitude: core::array::from_fn(|i| x[idx::PHI + i] + an * self.rng.normal()),
        };
        let mut e = [0.0; NX];
        e[idx::X..idx::X + 3].copy_from_slice(&pose.position);
        e[idx::PHI..idx::PHI + 3].copy_from_slice(&pose.attitude);
        if let Some(prev) = self.last {
            let dt = pose.t - prev.t;
            let vw: [f64; 3] = core::array::from_fn(|i| (pose.position[i] - prev.position[i]) / dt);
            let de: [f64; 3] =
                core::array::from_fn(|i| wrap(pose.attitude[i] - prev.attitude[i]) / dt);
            let [phi, theta, psi] = pose.attitude;
            let r = super::plant::rotation(phi, theta, psi);
            let vb = r.transpose() * nalgebra::Vector3::new(vw[0], vw[1], vw[2]);
            e[idx::U] = vb.x;
            e[idx::V] = vb.y;
            e[idx::W] = vb.z;
            // Euler rates to body rates (3-2-1)
            let (sphi, cphi) = phi.sin_cos();
            let (sth, cth) = theta.sin_cos();
            e[idx::P] = de[0] - de[2] * sth;
            e[idx::Q] = de[1] * cphi + de[2] * sphi * cth;
            e[idx::R] = -de[1] * sphi + de[2] * cphi * cth;
        }
        self.last = Some(pose);
        self.estimate = e;
    }

    /// The latest estimate of the plant state (zero velocity and rates
    /// until the second sample).
    pub fn estimate(&self) -> [f64; NX] {
        self.estimate
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normals_have_unit_variance_and_are_reproducible() {
        let mut a = Rng::new(7, 1);
        let mut b = Rng::new(7, 1);
        let n = 200_000;
        let (mut s, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let v = a.normal();
            assert_eq!(v.to_bits(), b.normal().to_bits());
            s += v;
            s2 += v * v;
        }
        let mean = s / n as f64;
        let var = s2 / n as f64 - mean * mean;
        // 5 sigma bounds of the sample mean and variance for n = 2e5
        assert!(mean.abs() < 5.0 / (n as f64).sqrt(), "{mean}");
        assert!((var - 1.0).abs() < 5.0 * (2.0 / n as f64).sqrt(), "{var}");
        assert_ne!(Rng::new(7, 2).normal(), Rng::new(7, 1).normal());
    }

    #[test]
    fn noise_free_mocap_differences_a_constant_velocity_exactly() {
        let cfg = Mocap {
            rate: 240.0,
            position_noise: 0.0,
            attitude_noise: 0.0,
        };
        let mut m = MocapSensor::new(cfg, 1);
        let mut x = [0.0; NX];
        x[idx::PSI] = 0.5;
        let v = [0.2, -0.1, 0.05];
        for k in 0..100 {
            let t = k as f64 * 1e-3;
            for i in 0..3 {
                x[idx::X + i] = v[i] * t;
            }
            m.offer(t, &x);
        }
        let e = m.estimate();
        // world velocity seen in the body frame rotated by yaw 0.5
        let (s, c) = 0.5f64.sin_cos();
        assert!((e[idx::U] - (c * v[0] + s * v[1])).abs() < 1e-9, "{e:?}");
        assert!((e[idx::V] - (-s * v[0] + c * v[1])).abs() < 1e-9);
        assert!((e[idx::W] - v[2]).abs() < 1e-9);
        // held between samples: the last sample was at t = 0.096 (23/240 s)
        assert!((e[idx::X] - v[0] * 0.096).abs() < 1e-12, "{}", e[idx::X]);
    }
}
