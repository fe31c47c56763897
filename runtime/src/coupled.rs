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

    /// [`CoupledBox::project`] of every stage of `v` into `out`, both stored
    /// input-major (`v[j n + k]` is input `j` at stage `k`, as the MPC's
    /// tables store them); returns `true` when it moved any stage. Stages
    /// are taken eight at a time, each operation applied to all of them
    /// in a row (a vector unit does them at once; the tables are read once
    /// per group), the rest one by one; every stage gets the same operations
    /// in the same order as [`CoupledBox::project`], so the same bits. Does
    /// nothing (and returns `false`) when `v` or `out` is shorter than
    /// `NU n`.
    ///
    /// Not inlined: `Mpc::solve` calls it twice (cold start and iteration),
    /// and one copy of the group code serves both.
    #[inline(never)]
    pub fn project_stages(&self, v: &[T], out: &mut [T], n: usize) -> bool {
        let Some(len) = n.checked_mul(NU) else {
            return false;
        };
        if v.len() < len || out.len() < len {
            return false;
        }
        let mut moved = false;
        let mut k = 0;
        while GROUPS && k + LANES <= n {
            moved |= self.project_lanes(v, out, n, k);
            k += LANES;
        }
        while k < n {
            let mut vk = [T::ZERO; NU];
            for (j, x) in vk.iter_mut().enumerate() {
                if let Some(y) = v.get(j * n + k) {
                    *x = *y;
                }
            }
            let mut zk = [T::ZERO; NU];
            moved |= self.project(&vk, &mut zk);
            for (j, z) in zk.iter().enumerate() {
                if let Some(o) = out.get_mut(j * n + k) {
                    *o = *z;
                }
            }
            k += 1;
        }
        moved
    }

    /// Stages `k .. k + LANES` of [`CoupledBox::project_stages`] (the
    /// caller checked the lengths).
    #[inline(always)]
    fn project_lanes(&self, v: &[T], out: &mut [T], n: usize, k: usize) -> bool {
        type Lanes<T> = [T; LANES];
        let column = |j: usize| -> Lanes<T> {
            match v
                .get(j * n + k..j * n + k + LANES)
                .map(<&Lanes<T>>::try_from)
            {
                Some(Ok(c)) => *c,
                _ => [T::ZERO; LANES],
            }
        };
        let mut vv = [[T::ZERO; LANES]; NU];
        let mut p = [[T::ZERO; LANES]; NU];
        let mut ap = [[T::ZERO; LANES]; NU];
        for (j, ((vj, pj), apj)) in vv.iter_mut().zip(&mut p).zip(&mut ap).enumerate() {
            *vj = column(j);
            let (r, m, a) = (
                self.reflected.get(j).copied().unwrap_or(false),
                self.centre.get(j).copied().unwrap_or(T::ZERO),
                self.weight.get(j).copied().unwrap_or(T::ZERO),
            );
            // branches per input, not per stage: the lane loops have none
            if r {
                for (pl, vl) in pj.iter_mut().zip(vj.iter()) {
                    *pl = (*vl - m).abs();
                }
            } else {
                *pj = *vj;
            }
            for (al, pl) in apj.iter_mut().zip(pj.iter()) {
                *al = a * *pl;
            }
        }
        let mut lambda = [T::ZERO; LANES];
        for piece in self.pieces {
            let mut s = [piece.constant; LANES];
            for (j, apj) in ap.iter().enumerate() {
                if piece.mask >> j & 1 == 1 {
                    for (sl, x) in s.iter_mut().zip(apj) {
                        *sl += *x;
                    }
                }
            }
            for (lam, sl) in lambda.iter_mut().zip(&s) {
                let root = *sl * piece.inv_weight;
                *lam = if root > *lam { root } else { *lam };
            }
        }
        let mut moved = [false; LANES];
        for (ml, lam) in moved.iter_mut().zip(&lambda) {
            *ml = *lam > T::ZERO;
        }
        for (j, (vj, pj)) in vv.iter().zip(&p).enumerate() {
            let (r, m, l, a) = (
                self.reflected.get(j).copied().unwrap_or(false),
                self.centre.get(j).copied().unwrap_or(T::ZERO),
                self.lower.get(j).copied().unwrap_or(T::ZERO),
                self.weight.get(j).copied().unwrap_or(T::ZERO),
            );
            let mut y = [T::ZERO; LANES];
            for (((yl, pl), lam), ml) in y.iter_mut().zip(pj).zip(&lambda).zip(moved.iter_mut()) {
                let free = *pl - *lam * a;
                let below = free < l;
                *yl = if below { l } else { free };
                *ml |= below & (*pl < l);
            }
            let Some(Ok(o)) = out
                .get_mut(j * n + k..j * n + k + LANES)
                .map(<&mut Lanes<T>>::try_from)
            else {
                continue;
            };
            if r {
                for ((ol, vl), yl) in o.iter_mut().zip(vj).zip(&y) {
                    *ol = if *vl < m { m - *yl } else { m + *yl };
                }
            } else {
                *o = y;
            }
        }
        moved.iter().any(|m| *m)
    }
}

/// Stages per group of [`CoupledBox::project_stages`].
const LANES: usize = 8;

/// Whether [`CoupledBox::project_stages`] takes stages in groups: on targets
/// with a vector unit the group's operations run as vector instructions; on
/// the others (the Cortex-M4F's FPU is scalar) the group's code is only
/// larger (3.4 KB of flash) and no faster: 35,770 against 35,066 QEMU
/// instructions per MPC solve one stage at a time (measured before the
/// panel product). The results are the same bits either way.
const GROUPS: bool = cfg!(any(
    target_arch = "x86_64",
    target_arch = "x86",
    target_arch = "aarch64"
));

// Test code: indexing and panics are how a failed check reports.
#[cfg(test)]
#[allow(clippy::indexing_slicing, clippy::panic)]
mod tests {
    use super::*;
    use crate::constraints::InputConstraints;
    use crate::projection::ProjectionOutcome;

    /// A fixed stream in `[-1, 1)` (SplitMix64).
    fn uniform(seed: u64) -> impl FnMut() -> f64 {
        let mut state = seed;
        move || {
            state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        }
    }

    /// Storage for [`robofly`]'s pieces.
    const NO_PIECES: [Piece<f64>; 7] = [Piece {
        mask: 0,
        constant: 0.0,
        inv_weight: 0.0,
    }; 7];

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
        let mut pieces = NO_PIECES;
        let (rows, fast) = robofly(&mut pieces);
        // a fixed sequence of points at many scales
        let mut next = uniform(0x1234_5678);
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

    /// Reference: `project` itself, stage by stage; the grouped form must
    /// give the same bits and the same moved flag for every horizon (groups
    /// of `LANES` and the single stages after them).
    #[test]
    fn all_stages_at_once_give_the_bits_of_one_at_a_time() {
        let mut pieces = NO_PIECES;
        let (_, fast) = robofly(&mut pieces);
        let mut next = uniform(0x9e37);
        let mut flags = [0usize; 2];
        for n in 0..=2 * LANES + 3 {
            for sample in 0..50 {
                // even samples inside the set (A in [0, 80], |dA|, |Vo| <= 80),
                // odd ones mostly outside
                let mut v = [0.0; 3 * (2 * LANES + 3)];
                for (i, x) in v.iter_mut().take(3 * n).enumerate() {
                    *x = match (sample % 2, i < n) {
                        (0, true) => 80.0 * next().abs(),
                        (0, false) => 80.0 * next(),
                        _ => 300.0 * next(),
                    };
                }
                let mut out = [f64::NAN; 3 * (2 * LANES + 3)];
                let moved = fast.project_stages(&v[..3 * n], &mut out[..3 * n], n);
                let mut any = false;
                for k in 0..n {
                    let vk = [v[k], v[n + k], v[2 * n + k]];
                    let mut zk = [0.0; 3];
                    any |= fast.project(&vk, &mut zk);
                    let got = [out[k], out[n + k], out[2 * n + k]];
                    assert_eq!(
                        got.map(f64::to_bits),
                        zk.map(f64::to_bits),
                        "n {n}, stage {k}"
                    );
                }
                assert_eq!(moved, any, "n {n}");
                flags[usize::from(moved)] += 1;
            }
        }
        assert!(flags[0] > 50 && flags[1] > 50, "{flags:?}");
        // too short: nothing written
        let mut out = [7.0; 5];
        assert!(!fast.project_stages(&[1e9; 6], &mut out, 2));
        assert_eq!(out, [7.0; 5]);
        assert!(!fast.project_stages(&[], &mut [], usize::MAX));
    }

    #[test]
    fn non_finite_points_give_non_finite_output() {
        let mut pieces = NO_PIECES;
        let (_, fast) = robofly(&mut pieces);
        let mut out = [0.0; 3];
        fast.project(&[f64::NAN, 1.0, 2.0], &mut out);
        assert!(out.iter().any(|x| !x.is_finite()));
    }
}
