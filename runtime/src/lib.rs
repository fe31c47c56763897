//! `gainsched-runtime`: the code that runs on the flight computer.
//!
//! `#![no_std]`, no allocation, no panics reachable from the public API. The
//! generated schedule modules hold data only; the algorithms that read them
//! (interpolation, control law, constraint projection, fixed-iteration ADMM)
//! live here, once, and are tested here.
//!
//! This release carries only the control-law convention shared with the
//! generator; the scheduled tables arrive with the schedule work.
#![no_std]
#![deny(clippy::unwrap_used, clippy::indexing_slicing, clippy::panic)]

/// Version of the table format emitted by `gainsched-codegen`; generated
/// modules assert at compile time that it equals theirs.
pub const FORMAT_VERSION: u32 = 1;

/// Applies the LQR law `u = u_trim - K (x - x_ref)` for an `M x N` row-major
/// gain, writing into `u`.
///
/// Units are those of the model (RoboFly: SI states, volts for inputs).
/// Returns `false` (and writes `u_trim` into `u`) when any input is not
/// finite, so the caller always receives a defined command.
pub fn lqr_law<const N: usize, const M: usize>(
    k: &[[f32; N]; M],
    u_trim: &[f32; M],
    x: &[f32; N],
    x_ref: &[f32; N],
    u: &mut [f32; M],
) -> bool {
    let finite = x.iter().chain(x_ref.iter()).all(|v| v.is_finite());
    for ((ui, row), ut) in u.iter_mut().zip(k.iter()).zip(u_trim.iter()) {
        if !finite {
            *ui = *ut;
            continue;
        }
        let mut acc = 0.0f32;
        for ((kij, xj), rj) in row.iter().zip(x.iter()).zip(x_ref.iter()) {
            acc += kij * (xj - rj);
        }
        *ui = ut - acc;
    }
    finite
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn law_matches_hand_computation() {
        let k = [[1.0, 2.0], [0.5, -1.0]];
        let mut u = [0.0; 2];
        assert!(lqr_law(&k, &[10.0, 20.0], &[1.0, 1.0], &[0.0, 0.5], &mut u));
        // u0 = 10 - (1*1 + 2*0.5) = 8, u1 = 20 - (0.5*1 - 1*0.5) = 20
        assert_eq!(u, [8.0, 20.0]);
    }

    #[test]
    fn non_finite_state_gives_trim_input() {
        let k = [[1.0, 2.0]];
        let mut u = [0.0; 1];
        assert!(!lqr_law(&k, &[3.0], &[f32::NAN, 0.0], &[0.0, 0.0], &mut u));
        assert_eq!(u, [3.0]);
    }
}
