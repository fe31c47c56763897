//! A fixed-cost exact Euclidean projection onto one family of input sets:
//! lower bounds plus one coupled row with absolute values,
//!
//! ```text
//! S = { v : v_j >= l_j (j linear),  sum_j a_j phi_j(v_j) <= c },
//! phi_j(v) = v (linear inputs)  or  |v - m_j| (reflected inputs),  a_j >= 0.
//! ```
//!
//! The RoboFly's stage limits are of this kind: `A >= 0` and the four rows
//! `A ± dA ± Vo <= 250` are `A + |dA| + |Vo| <= 250` (`A <= 250` is implied),
//! in the MPC's scaled coordinates `du = D v` with the centres `m` where the
//! absolute `dA` and `Vo` are zero.
//!
//! # The method
//! `S` is symmetric under reflecting `v_j` about `m_j` for every reflected
//! input, so its projection keeps each `sign(v_j - m_j)`; with
//! `p_j = |v_j - m_j|` (reflected, lower bound `l_j = 0`) or `p_j = v_j`
//! (linear), the set becomes `{y >= l, a'y <= c}` and its projection is
//! `y(lambda) = max(p - lambda a, l)` with the smallest `lambda >= 0` such
//! that `g(lambda) = a' y(lambda) <= c`. `g` is the largest of the affine
//! functions `g_F(lambda) = sum_{i in F} a_i (p_i - lambda a_i) + sum_{i not
//! in F} a_i l_i` over the subsets `F` of inputs (each term of `g` is the
//! larger of its two branches), so every root of a `g_F` lies at or below
//! the root of `g`, one of them on it:
//!
//! ```text
//! lambda = max(0, max_F (sum_{i in F} a_i p_i + k_F) w_F),
//! k_F = sum_{i not in F} a_i l_i - c,   w_F = 1 / sum_{i in F} a_i^2,
//! ```
//!
//! with `k_F`, `w_F` precomputed for every subset with `w_F` finite
//! ([`Piece`]). No division, no data-dependent loop: `2^NU - 1` pieces of
//! `NU` multiply-adds, then `NU` maxima.

use crate::scalar::Scalar;

/// One affine piece of the coupled row: the inputs in `mask` (bit `j` for
/// input `j`) are free of their lower bounds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Piece<T> {
    /// The free inputs `F`, bit `j` for input `j`.
    pub mask: u32,
    /// `k_F = sum_{i not in F} a_i l_i - c`.
    pub constant: T,
    /// `w_F = 1 / sum_{i in F} a_i^2`.
    pub inv_weight: T,
}

/// The set `S` of the module docs and its precomputed pieces.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CoupledBox<'a, T, const NU: usize> {
    /// `true` for the reflected inputs (`phi_j = |v - m_j|`).
    pub reflected: [bool; NU],
    /// `m_j` of the reflected inputs (ignored for the linear ones).
    pub centre: [T; NU],
    /// `l_j` of the linear inputs (`0` for the reflected ones).
    pub lower: [T; NU],
    /// `a_j >= 0`.
    pub weight: [T; NU],
    /// The pieces, one per non-empty subset with a positive weight sum.
    pub pieces: &'a [Piece<T>],
}

impl<T: Scalar, const NU: usize> CoupledBox<'_, T, NU> {
    /// Writes the projection of `v` into `out`; returns `true` when it moved
    /// `v` (a bound or the coupled row is active). A non-finite `v` gives a
    /// non-finite `out` (the caller tests for it).
    #[inline(always)]
    pub fn project(&self, v: &[T; NU], out: &mut [T; NU]) -> bool {
        let mut p = [T::ZERO; NU];
        for ((pj, vj), (r, m)) in p
            .iter_mut()
            .zip(v)
            .zip(self.reflected.iter().zip(&self.centre))
        {
            *pj = if *r { (*vj - *m).abs() } else { *vj };
        }
        let mut ap = [T::ZERO; NU];
        for ((o, pj), a) in ap.iter_mut().zip(&p).zip(&self.weight) {
            *o = *a * *pj;
        }
        let mut lambda = T::ZERO;
        for piece in self.pieces {
            let mut s = piece.constant;
            for (j, x) in ap.iter().enumerate() {
                if piece.mask >> j & 1 == 1 {
                    s += *x;
                }
            }
            let root = s * piece.inv_weight;
            if root > lambda {
                lambda = root;
            }
        }
        let mut moved = lambda > T::ZERO;
        for (((o, vj), pj), ((r, m), (l, a))) in out.iter_mut().zip(v).zip(&p).zip(
            self.reflected
                .iter()
                .zip(&self.centre)
                .zip(self.lower.iter().zip(&self.weight)),
        ) {
            let mut y = *pj - lambda * *a;
            if y < *l {
                y = *l;
                moved |= *pj < *l;
            }
            *o = if *r {
                if *vj < *m {
                    *m - y
                } else {
                    *m + y
                }
            } else {
                y
            };
        }
        moved
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::constraints::InputConstraints;
    use crate::project::ProjectionOutcome;

    /// The RoboFly set in volts (`A >= 0`, `A ± dA ± Vo <= 250`, and the
    /// implied `A <= 250`) as rows, and as a `CoupledBox` with its pieces
    /// computed here from the module's formulas.
    fn robofly(
        pieces: &mut [Piece<f64>; 7],
    ) -> (InputConstraints<f64, 3, 6>, CoupledBox<'_, f64, 3>) {
        let rows = InputConstraints {
            g: [
                [-1.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [1.0, 1.0, 1.0],
                [1.0, 1.0, -1.0],
                [1.0, -1.0, 1.0],
                [1.0, -1.0, -1.0],
            ],
            h: [0.0, 250.0, 250.0, 250.0, 250.0, 250.0],
        };
        for (n, piece) in pieces.iter_mut().enumerate() {
            let mask = n as u32 + 1;
            let size = f64::from(mask.count_ones());
            // a = 1, l = 0: k_F = -c, w_F = 1 / |F|
            *piece = Piece {
                mask,
                constant: -250.0,
                inv_weight: 1.0 / size,
            };
        }
        let fast = CoupledBox {
            reflected: [false, true, true],
            centre: [0.0; 3],
            lower: [0.0; 3],
            weight: [1.0; 3],
            pieces,
        };
        (rows, fast)
    }

    #[test]
    fn the_closed_form_is_the_exact_projection() {
        let mut pieces = [Piece {
            mask: 0,
            constant: 0.0,
            inv_weight: 0.0,
        }; 7];
        let (rows, fast) = robofly(&mut pieces);
        // a fixed sequence of points at many scales (SplitMix64)
        let mut state = 0x1234_5678_u64;
        let mut next = || {
            state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let (mut moved, mut inside) = (0, 0);
        for size in [10.0, 200.0, 1e3, 1e5].into_iter().cycle().take(20_000) {
            let v = [size * next(), size * next(), size * next()];
            let (mut a, mut b) = ([0.0; 3], [0.0; 3]);
            let m = fast.project(&v, &mut a);
            let outcome = rows.project(&v, &[100.0, 0.0, 0.0], &mut b).outcome;
            assert_ne!(outcome, ProjectionOutcome::Failed);
            let err = a
                .iter()
                .zip(&b)
                .fold(0.0f64, |e, (x, y)| e.max((x - y).abs()));
            assert!(err <= 1e-9 * size, "{v:?}: {a:?} vs {b:?}");
            assert_eq!(m, outcome != ProjectionOutcome::Inside, "{v:?}");
            assert!(rows.is_feasible(&a));
            if m {
                moved += 1;
            } else {
                inside += 1;
            }
        }
        assert!(
            moved > 1000 && inside > 1000,
            "moved {moved}, inside {inside}"
        );
    }

    #[test]
    fn non_finite_points_give_non_finite_output() {
        let mut pieces = [Piece {
            mask: 0,
            constant: 0.0,
            inv_weight: 0.0,
        }; 7];
        let (_, fast) = robofly(&mut pieces);
        let mut out = [0.0; 3];
        fast.project(&[f64::NAN, 1.0, 2.0], &mut out);
        assert!(out.iter().any(|x| !x.is_finite()));
    }
}
