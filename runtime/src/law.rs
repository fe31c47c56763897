//! The LQR law `u = u_trim - K (x - x_ref)`.

use crate::scalar::Scalar;

/// Applies the LQR law `u = u_trim - K (x - x_ref)` for an `M x N` row-major
/// gain, writing into `u`.
///
/// Units are those of the model (RoboFly: SI states, volts for inputs).
/// Returns `false` (and writes `u_trim` into `u`) when any of `x`, `x_ref`
/// is not finite or the result overflowed, so the caller always receives a
/// defined command. Unconstrained; [`crate::Schedule::control`] adds the
/// schedule and the input limits.
pub fn lqr_law<T: Scalar, const N: usize, const M: usize>(
    k: &[[T; N]; M],
    u_trim: &[T; M],
    x: &[T; N],
    x_ref: &[T; N],
    u: &mut [T; M],
) -> bool {
    let ok = feedback(k, u_trim, x, x_ref, u);
    if !ok {
        *u = *u_trim;
    }
    ok
}

/// `u = u_trim - K (x - x_ref)`; `false` when an input or the result is not
/// finite (then `u` is unspecified).
pub(crate) fn feedback<T: Scalar, const N: usize, const M: usize>(
    k: &[[T; N]; M],
    u_trim: &[T; M],
    x: &[T; N],
    x_ref: &[T; N],
    u: &mut [T; M],
) -> bool {
    // A NaN or infinite `x_j - x_ref_j` (a non-finite input, or a
    // difference that overflows) makes every `acc` NaN or infinite (`0 inf`
    // is NaN), so the test of the result below catches it: no separate test
    // of the 2 N inputs, except without inputs to catch it in.
    if M == 0 && !x.iter().chain(x_ref.iter()).all(|v| v.is_finite()) {
        return false;
    }
    let mut dx = [T::ZERO; N];
    for ((d, xi), ri) in dx.iter_mut().zip(x.iter()).zip(x_ref.iter()) {
        *d = *xi - *ri;
    }
    for ((ui, row), ut) in u.iter_mut().zip(k.iter()).zip(u_trim.iter()) {
        let mut acc = T::ZERO;
        for (kij, dj) in row.iter().zip(dx.iter()) {
            acc += *kij * *dj;
        }
        *ui = *ut - acc;
    }
    u.iter().all(|v| v.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn law_matches_hand_computation() {
        let k = [[1.0f32, 2.0], [0.5, -1.0]];
        let mut u = [0.0; 2];
        assert!(lqr_law(&k, &[10.0, 20.0], &[1.0, 1.0], &[0.0, 0.5], &mut u));
        // u0 = 10 - (1*1 + 2*0.5) = 8, u1 = 20 - (0.5*1 - 1*0.5) = 20
        assert_eq!(u, [8.0, 20.0]);
    }

    #[test]
    fn non_finite_state_gives_trim_input() {
        let k = [[1.0f32, 2.0]];
        let mut u = [0.0; 1];
        assert!(!lqr_law(&k, &[3.0], &[f32::NAN, 0.0], &[0.0, 0.0], &mut u));
        assert_eq!(u, [3.0]);
    }

    #[test]
    fn any_non_finite_entry_is_caught_by_the_result_test() {
        // a zero gain column: the NaN or infinity enters as 0 * inf = NaN
        let k = [[0.0f32, 2.0], [0.0, -1.0]];
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            let mut u = [0.0; 2];
            assert!(!lqr_law(&k, &[3.0, 4.0], &[bad, 0.0], &[0.0, 0.0], &mut u));
            assert_eq!(u, [3.0, 4.0]);
            assert!(!lqr_law(&k, &[3.0, 4.0], &[0.0, 0.0], &[0.0, bad], &mut u));
            // inf - inf in the difference
            assert!(!lqr_law(&k, &[3.0, 4.0], &[bad, bad], &[bad, bad], &mut u));
        }
        // finite inputs whose difference overflows
        assert!(!lqr_law(
            &k,
            &[3.0, 4.0],
            &[0.0, 3e38],
            &[0.0, -3e38],
            &mut [0.0; 2]
        ));
        // no inputs: the explicit test
        let none: [[f32; 2]; 0] = [];
        assert!(!lqr_law(&none, &[], &[f32::NAN, 0.0], &[0.0, 0.0], &mut []));
        assert!(lqr_law(&none, &[], &[1.0, 0.0], &[0.0, 0.0], &mut []));
    }

    #[test]
    fn overflow_gives_trim_input() {
        let k = [[1e30f32, 1e30]];
        let mut u = [0.0; 1];
        assert!(!lqr_law(&k, &[3.0], &[1e30, 1e30], &[0.0, 0.0], &mut u));
        assert_eq!(u, [3.0]);
    }
}
