//! Linear input constraints `G u <= h` and the feasibility test the whole
//! crate uses.

use crate::scalar::Scalar;

/// The input polytope `{u : G u <= h}`: `NC` rows over `NU` inputs. Boxes are
/// rows too (`u_j <= hi` is `e_j`, `-u_j <= -lo` is `-e_j`).
///
/// For the RoboFly (inputs `[A, dA, Vo]` in volts) the derived limits are the
/// four rows `A ± dA ± Vo <= 250` and `-A <= 0` (see `MODEL.md`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InputConstraints<T, const NU: usize, const NC: usize> {
    /// Row `i` holds the coefficients of constraint `i` (per input unit, e.g.
    /// 1/V; any positive row scaling describes the same constraint).
    pub g: [[T; NU]; NC],
    /// Right-hand sides, in the units of `g` times the input units (e.g. V).
    pub h: [T; NC],
}

impl<T: Scalar, const NU: usize, const NC: usize> InputConstraints<T, NU, NC> {
    /// `true` when `u` is finite and every row satisfies the crate's
    /// feasibility tolerance:
    /// `G_i u - h_i <= T::FEASIBILITY_TOL * (1 + |h_i| + sum_j |G_ij u_j|)`.
    ///
    /// The residual is computed in `T` and accepted at a quarter of that
    /// tolerance, so that its own rounding (at most `(NU + 1)` units of
    /// roundoff of the same sum, for `NU <= 6`) cannot hide a violation: a
    /// `u` accepted here satisfies the bound in exact arithmetic. A NaN
    /// anywhere (in `u`, `G` or `h`), or a sum that overflows, makes the
    /// test fail.
    pub fn is_feasible(&self, u: &[T; NU]) -> bool {
        if !u.iter().all(|x| x.is_finite()) {
            return false;
        }
        let tol = T::FEASIBILITY_TOL * T::from_f32(0.25);
        self.g.iter().zip(self.h.iter()).all(|(row, hi)| {
            let mut gu = T::ZERO;
            let mut mag = T::ZERO;
            for (gij, uj) in row.iter().zip(u.iter()) {
                let term = *gij * *uj;
                gu += term;
                mag += term.abs();
            }
            // An overflowing sum would make the bound infinite: reject it.
            let r = gu - *hi;
            r.is_finite() && mag.is_finite() && r <= tol * (T::ONE + hi.abs() + mag)
        })
    }

    /// `true` when `u` is finite and `G u - h <= 0` as computed in `T`, with
    /// no tolerance: such a `u` is returned unchanged by the projection.
    pub(crate) fn contains_strictly(&self, u: &[T; NU]) -> bool {
        u.iter().all(|x| x.is_finite())
            && self.g.iter().zip(self.h.iter()).all(|(row, hi)| {
                let mut gu = T::ZERO;
                for (gij, uj) in row.iter().zip(u.iter()) {
                    gu += *gij * *uj;
                }
                gu - *hi <= T::ZERO
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn robofly() -> InputConstraints<f32, 3, 5> {
        InputConstraints {
            g: [
                [1.0, 1.0, 1.0],
                [1.0, 1.0, -1.0],
                [1.0, -1.0, 1.0],
                [1.0, -1.0, -1.0],
                [-1.0, 0.0, 0.0],
            ],
            h: [250.0, 250.0, 250.0, 250.0, 0.0],
        }
    }

    #[test]
    fn feasibility_has_a_relative_tolerance_and_rejects_nan() {
        let c = robofly();
        assert!(c.is_feasible(&[129.0, 0.0, 0.0]));
        assert!(c.contains_strictly(&[125.0, 125.0, 0.0]));
        // 1e-3 V over 250 V is inside the accepted f32 tolerance (1.25e-3 V here) ...
        assert!(c.is_feasible(&[125.0, 125.001, 0.0]));
        assert!(!c.contains_strictly(&[125.0, 125.001, 0.0]));
        // ... 0.1 V is not, nor is a negative amplitude beyond rounding
        assert!(!c.is_feasible(&[125.0, 125.1, 0.0]));
        assert!(!c.is_feasible(&[-0.01, 0.0, 0.0]));
        assert!(!c.is_feasible(&[f32::NAN, 0.0, 0.0]));
        assert!(!c.contains_strictly(&[f32::INFINITY, 0.0, 0.0]));
        // |G u| overflows: the infinite bound must not accept it
        assert!(!c.is_feasible(&[3e38, 3e38, -3e38]));
    }
}
