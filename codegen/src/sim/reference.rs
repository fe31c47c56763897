//! Reference trajectories: position, velocity and acceleration set points
//! in the world frame, smooth where the scenario asks for motion.

use super::scenario::Reference;

/// The set point at one instant, world frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SetPoint {
    /// m.
    pub position: [f64; 3],
    /// m/s.
    pub velocity: [f64; 3],
    /// m/s^2 (feeds the attitude feed-forward).
    pub acceleration: [f64; 3],
}

/// A `sin^2` acceleration pulse of peak `a` and length `len`, from rest:
/// `(distance, speed, acceleration)` after time `tau` (clamped to the pulse).
/// Speed gained: `a len / 2`; acceleration and jerk start and end at zero.
fn pulse(a: f64, len: f64, tau: f64) -> (f64, f64, f64) {
    let tau = tau.clamp(0.0, len);
    let w = 2.0 * std::f64::consts::PI / len;
    let acc = a * (0.5 - 0.5 * (w * tau).cos());
    let vel = 0.5 * a * (tau - (w * tau).sin() / w);
    let pos = 0.5 * a * (0.5 * tau * tau + ((w * tau).cos() - 1.0) / (w * w));
    (pos, vel, acc)
}

/// Distance, speed and acceleration along a path that ramps from rest to
/// `v` over `ramp` seconds (a [`pulse`]) and then holds `v`.
fn ramped(v: f64, ramp: f64, t: f64) -> (f64, f64, f64) {
    if ramp <= 0.0 {
        return (v * t, v, 0.0);
    }
    let a = 2.0 * v / ramp;
    let (p, s, acc) = pulse(a, ramp, t);
    if t <= ramp {
        (p, s, acc)
    } else {
        (p + v * (t - ramp), v, 0.0)
    }
}

impl Reference {
    /// The set point at time `t` (s), with `g` the gravity (for the dash's
    /// tilt-limited acceleration).
    pub fn at(&self, t: f64, g: f64) -> SetPoint {
        match *self {
            Reference::Hold { position } => SetPoint {
                position,
                ..SetPoint::default()
            },
            Reference::Step { offset, at } => SetPoint {
                position: if t >= at { offset } else { [0.0; 3] },
                ..SetPoint::default()
            },
            Reference::Circle {
                radius,
                speed,
                center,
                ramp,
            } => {
                let (s, v, a) = ramped(speed, ramp, t);
                let phi = s / radius;
                let (sn, cs) = phi.sin_cos();
                let w = v / radius;
                SetPoint {
                    position: [center[0] + radius * cs, center[1] + radius * sn, center[2]],
                    velocity: [-v * sn, v * cs, 0.0],
                    acceleration: [
                        -a * sn - radius * w * w * cs,
                        a * cs - radius * w * w * sn,
                        0.0,
                    ],
                }
            }
            Reference::Dash {
                speed,
                max_tilt,
                hold,
                start,
                direction,
            } => {
                let a = g * max_tilt.tan();
                let len = 2.0 * speed / a;
                let tau = t - start;
                let (p1, v1, a1) = pulse(a, len, tau);
                let (p2, v2, a2) = pulse(a, len, tau - len - hold);
                let cruise = (tau - len).clamp(0.0, hold);
                // braking mirrors the acceleration: the distance covered
                // while braking is speed * tau_b - p2
                let tau_b = (tau - len - hold).clamp(0.0, len);
                let s = p1 + speed * cruise + speed * tau_b - p2;
                let v = v1 - v2;
                let acc = a1 - a2;
                SetPoint {
                    position: [direction[0] * s, direction[1] * s, 0.0],
                    velocity: [direction[0] * v, direction[1] * v, 0.0],
                    acceleration: [direction[0] * acc, direction[1] * acc, 0.0],
                }
            }
        }
    }

    /// When the reference stops moving (for the settling check), s.
    pub fn rest_time(&self, g: f64) -> f64 {
        match *self {
            Reference::Hold { .. } => 0.0,
            Reference::Step { at, .. } => at,
            Reference::Circle { .. } => f64::INFINITY,
            Reference::Dash {
                speed,
                max_tilt,
                hold,
                start,
                ..
            } => start + 4.0 * speed / (g * max_tilt.tan()) + hold,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Finite differences of the position give the velocity, and of the
    /// velocity the acceleration (central, step 1e-5 s: error ~1e-8).
    fn consistent(r: &Reference, times: &[f64]) {
        let g = 9.81;
        let h = 1e-5;
        for &t in times {
            let (m, c, p) = (r.at(t - h, g), r.at(t, g), r.at(t + h, g));
            for i in 0..3 {
                let v = (p.position[i] - m.position[i]) / (2.0 * h);
                let a = (p.velocity[i] - m.velocity[i]) / (2.0 * h);
                assert!(
                    (v - c.velocity[i]).abs() < 1e-6,
                    "t={t} v{i}: {v} vs {}",
                    c.velocity[i]
                );
                assert!(
                    (a - c.acceleration[i]).abs() < 1e-4,
                    "t={t} a{i}: {a} vs {}",
                    c.acceleration[i]
                );
            }
        }
    }

    #[test]
    fn circle_is_consistent_and_round() {
        let r = Reference::Circle {
            radius: 0.1,
            speed: 0.25,
            center: [0.0, 0.0, 0.1],
            ramp: 0.5,
        };
        consistent(&r, &[0.1, 0.25, 0.49, 0.7, 2.0, 4.4]);
        for t in [0.0, 0.3, 1.0, 3.0] {
            let p = r.at(t, 9.81).position;
            assert!((p[0].hypot(p[1]) - 0.1).abs() < 1e-15);
            assert_eq!(p[2], 0.1);
        }
        let s = r.at(2.0, 9.81);
        assert!((s.velocity[0].hypot(s.velocity[1]) - 0.25).abs() < 1e-12);
        // centripetal acceleration v^2 / r once at speed
        let a = s.acceleration[0].hypot(s.acceleration[1]);
        assert!((a - 0.625).abs() < 1e-12, "{a}");
    }

    #[test]
    fn dash_reaches_speed_at_the_tilt_limit_and_stops() {
        let g = 9.81;
        let tilt = 30f64.to_radians();
        let r = Reference::Dash {
            speed: 0.5,
            max_tilt: tilt,
            hold: 0.4,
            start: 0.2,
            direction: [0.6, 0.8],
        };
        let a = g * tilt.tan();
        let len = 1.0 / a;
        consistent(
            &r,
            &[
                0.25,
                0.2 + len / 2.0,
                0.2 + len + 0.1,
                0.2 + 1.5 * len + 0.4,
                1.5,
            ],
        );
        let peak = r.at(0.2 + len / 2.0, g);
        let pa = peak.acceleration[0].hypot(peak.acceleration[1]);
        assert!((pa - a).abs() < 1e-12, "peak {pa} vs {a}");
        let cruise = r.at(0.2 + len + 0.2, g);
        assert!((cruise.velocity[0].hypot(cruise.velocity[1]) - 0.5).abs() < 1e-12);
        let end = r.at(r.rest_time(g) + 0.1, g);
        assert!(end.velocity.iter().all(|v| v.abs() < 1e-12));
        // distance: two pulses (speed * len / 2 each) and the cruise
        let d = end.position[0].hypot(end.position[1]);
        assert!((d - (0.5 * len + 0.5 * 0.4)).abs() < 1e-12, "{d}");
    }
}
