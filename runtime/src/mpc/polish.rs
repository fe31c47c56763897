//! The polish: the exact solution for the active set the ADMM found.
//!
//! After the iterations, the rows whose `z` sits on its bound form the set
//! `W` (at most `NV` of them) and the soft rows beyond it the set `V`
//! (penalized at `mu~`). The QP restricted to them,
//!
//! ```text
//! minimize 1/2 x'H~x + mu~_V' A~_V x   subject to   A~_W x = u_W,
//! ```
//!
//! has the solution `x = -H~^-1 (g + A~_W' lambda)`, `g = A~_V' mu~_V`,
//! with `(A~_W H~^-1 A~_W') lambda = -(u_W + A~_W H~^-1 g)`. With `H~^-1 =
//! L L'` (block by block, [`super::Mpc::hessian_factor`]) and `B = A~_W
//! L`, the matrix is `B B'`, solved by an `L D L'` factorization. The result replaces the
//! ADMM's plan when it is the QP's solution: `lambda >= 0` on hard rows,
//! `0 <= lambda <= mu~` on soft ones, every other row within its bound,
//! every row of `V` still beyond it (to the scalar's feasibility
//! tolerance). This is OSQP's polish (Stellato et al. 2020, section 5.3),
//! which turns an iterate near the solution into the solution: the ADMM
//! finds the active set long before it converges, and the tail of slow
//! states near degenerate active sets is where it matters.
//!
//! Cost, when it runs: `|W|` rows of `A~` (`ny (j + 1) NU` each), `|W| NV
//! NU` for `B`, `|W|^2 NV / 2` for `B B'`, `|W|^3 / 6` for the factor, and
//! one row product of `A~` for the checks.

use super::kernels::{axpy, causal, causal_transposed, dot};
use super::{AdmmParts, Mpc, MpcDims};
use crate::scalar::Scalar;

/// Signals per block the polish handles (`ns + NU`); beyond, it does not
/// run.
pub(super) const MAX_SIGNALS: usize = 32;

impl<T: Scalar, const NU: usize, const NC: usize> Mpc<'_, T, NU, NC> {
    /// Row `r` of `A~` (`NV` entries, zero past its block's prefix) into
    /// `out`.
    fn row_of(&self, r: usize, out: &mut [T], d: &MpcDims) {
        out.fill(T::ZERO);
        let (j, i) = (r / d.rpb, r % d.rpb);
        let ns = self.limited.len();
        let e = self.row_scale.get(r).copied().unwrap_or(T::ZERO);
        // the stage row over the block's signals
        let mut g = [T::ZERO; MAX_SIGNALS];
        if i < d.rs {
            for (gk, v) in g
                .iter_mut()
                .zip(self.state_rows.iter().skip(i * ns).take(ns))
            {
                *gk = e * *v;
            }
        } else if let Some(row) = self.constraints.g.get(i - d.rs) {
            for (gk, v) in g.iter_mut().skip(ns).zip(row.iter()) {
                *gk = e * *v;
            }
        }
        // S~ by columns: column c of block i <= j holds rows i ny .., so
        // block j's rows start (j - i) ny into it
        let gj = g.get(..d.ny).unwrap_or(&[]);
        let mut rest = self.signal_gain;
        for (c, o) in out.iter_mut().enumerate().take((j + 1) * NU) {
            let i = c / NU;
            let len = (self.horizon - i) * d.ny;
            let Some((col, tail)) = rest.split_at_checked(len) else {
                return;
            };
            rest = tail;
            if let Some(rows) = col.get((j - i) * d.ny..(j - i + 1) * d.ny) {
                *o = super::kernels::dot(gj, rows);
            }
        }
    }

    /// `out = L' v` block by block (`L` lower triangular, row-major per
    /// block): entry `c` adds `L_rc v_r` for `r = c, c + 1, ...` in order.
    fn factor_transposed(&self, v: &[T], out: &mut [T]) {
        for ((o, vb), l) in out
            .chunks_exact_mut(NU)
            .zip(v.chunks_exact(NU))
            .zip(self.hessian_factor.chunks_exact(NU * NU))
        {
            for oc in o.iter_mut() {
                *oc = T::ZERO;
            }
            for (r, (lrow, vr)) in l.chunks_exact(NU).zip(vb).enumerate() {
                for (oc, lrc) in o.iter_mut().zip(lrow).take(r + 1) {
                    *oc += *lrc * *vr;
                }
            }
        }
    }

    /// `out = L v` block by block.
    fn factor(&self, v: &[T], out: &mut [T]) {
        for ((o, vb), l) in out
            .chunks_exact_mut(NU)
            .zip(v.chunks_exact(NU))
            .zip(self.hessian_factor.chunks_exact(NU * NU))
        {
            for (r, (or, lrow)) in o.iter_mut().zip(l.chunks_exact(NU)).enumerate() {
                *or = dot(lrow.get(..=r).unwrap_or(&[]), vb);
            }
        }
    }

    /// Polishes the plan in `p.x` (see the module docs): writes the
    /// polished plan into `p.xt` and returns `true` when it is the QP's
    /// solution; otherwise `false` (`p.xt`, `p.rhs`, `p.zt`, `p.signals`
    /// and the polish buffers are scratch either way; `x`, `z`, `y` are not
    /// touched).
    ///
    /// When the guess is not the solution, up to [`REFINE`] steps of a
    /// dual active-set method follow, from the ADMM's guess and its
    /// multipliers `y` (Lawson and Hanson's NNLS on the dual, the scheme
    /// of DAQP, Arnstrom et al. 2022):
    /// - a violated row is appended to the set, with multiplier zero;
    /// - when the set's multipliers have negative entries, the last
    ///   dual-feasible ones (`p.dual`) move toward them until the first
    ///   reaches zero, and that row is released;
    /// - a row the others imply (a zero pivot of `B B'`: degenerate
    ///   vertices, such as the apex of RoboFly's `|dA| + |Vo|` diamond,
    ///   hold more rows than inputs) is exchanged by [`exchange`].
    ///
    /// Measured on 30 random systems (`codegen/tests/mpc_generality.rs`):
    /// releasing the most negative multiplier, or the dependent row itself,
    /// cycled between two sets on 7 of 1,891 states of one system, which
    /// the dual steps do not.
    pub(super) fn polish(&self, p: &mut AdmmParts<'_, T>, d: &MpcDims) -> bool {
        // rows are held as u16 indices: beyond, the polish does not run
        if self.hessian_factor.len() != self.horizon * NU * NU
            || d.ny > MAX_SIGNALS
            || d.nr > usize::from(u16::MAX)
        {
            return false;
        }
        let soft = !self.penalty.is_empty();
        // V: the soft rows beyond their bound, zt = mu~ on them; W: the
        // rows on their bound, with their rows b_k = L' a_k of B
        let nv = d.nv;
        let mut nw = 0usize;
        for r in 0..d.nr {
            let (Some(zr), Some(ur)) = (p.z.get(r).copied(), p.upper.get(r).copied()) else {
                return false;
            };
            let beyond = soft && r % d.rpb < d.rs && zr > ur;
            if let Some(w) = p.zt.get_mut(r) {
                *w = if beyond { self.mu(r, d) } else { T::ZERO };
            }
            if !beyond && zr >= ur {
                let Some(slot) = p.active.get_mut(nw) else {
                    return false;
                };
                *slot = r as u16;
                if !self.basis_row(r, nw, p, d) {
                    return false;
                }
                // the ADMM's multiplier, the dual step's first point
                if let (Some(o), Some(y)) = (p.dual.get_mut(nw), p.y.get(r)) {
                    *o = y.max_of(T::ZERO);
                }
                nw += 1;
            }
        }
        // g = A~_V' mu~ and s = L' g (into rhs, for every attempt)
        self.rows_transposed(p.zt, p.signals, d);
        p.xt.fill(T::ZERO);
        causal_transposed(self.signal_gain, p.signals, d.ny, NU, p.xt);
        self.factor_transposed(p.xt, p.rhs);
        for _ in 0..=REFINE {
            match self.attempt(p, d, nw) {
                Attempt::Solved => {
                    return true;
                }
                Attempt::Add(r) => {
                    // appended, so that a dependency it creates is
                    // found at it (see `exchange`); held rows are never
                    // added again (`attempt` sets them to their bound)
                    let (Some(o), Some(l)) = (p.active.get_mut(nw), p.dual.get_mut(nw)) else {
                        return false;
                    };
                    *o = r as u16;
                    *l = T::ZERO;
                    if !self.basis_row(r, nw, p, d) {
                        return false;
                    }
                    nw += 1;
                }
                Attempt::Drop(k) => {
                    for i in k..nw.saturating_sub(1) {
                        move_entry(p, nv, i + 1, i);
                    }
                    nw -= 1;
                }
                Attempt::Fail => return false,
            }
        }
        false
    }

    /// `mu~` of row `r` (zero for rows that are not soft state rows).
    fn mu(&self, r: usize, d: &MpcDims) -> T {
        let (j, i) = (r / d.rpb, r % d.rpb);
        if !self.penalty.is_empty() && i < d.rs {
            self.penalty.get(j * d.rs + i).copied().unwrap_or(T::ZERO)
        } else {
            T::ZERO
        }
    }

    /// `b_k = L' a_r` into row `k` of `p.basis` (`p.xt` is scratch).
    fn basis_row(&self, r: usize, k: usize, p: &mut AdmmParts<'_, T>, d: &MpcDims) -> bool {
        let nv = d.nv;
        self.row_of(r, p.xt, d);
        let Some(b_k) = p.basis.get_mut(k * nv..(k + 1) * nv) else {
            return false;
        };
        self.factor_transposed(p.xt, b_k);
        true
    }

    /// One polish with the rows `p.active[..nw]` held at their bound
    /// (`p.basis` holds their rows of `B`, `p.rhs` holds `s = L' g`): the
    /// multipliers from `(B B') lambda = -(u_W + B s)`, then `x = -L (s +
    /// B' lambda)`.
    fn attempt(&self, p: &mut AdmmParts<'_, T>, d: &MpcDims, nw: usize) -> Attempt {
        let tol = T::FEASIBILITY_TOL;
        let soft = !self.penalty.is_empty();
        let nv = d.nv;
        // the right-hand side -(u_k + b_k' s) and G = B B' (lower,
        // row-major nw x nw in gram), then its factors
        for k in 0..nw {
            let r = usize::from(p.active.get(k).copied().unwrap_or(0));
            let Some(bk) = row_of_matrix(p.basis, nv, k) else {
                return Attempt::Fail;
            };
            let u = p.upper.get(r).copied().unwrap_or(T::ZERO);
            if let Some(l) = p.lambda.get_mut(k) {
                *l = -(u + dot(bk, p.rhs));
            }
            for l in 0..=k {
                let Some(bl) = row_of_matrix(p.basis, nv, l) else {
                    return Attempt::Fail;
                };
                if let Some(g) = p.gram.get_mut(k * nw + l) {
                    *g = dot(bk, bl);
                }
            }
        }
        match ldl(p.gram, nw) {
            Ok(()) => {}
            // a row the others imply (the apex of RoboFly's |dA| + |Vo|
            // diamond holds four rows on three inputs): exchange it
            Err(Pivot::Dependent(j)) => return Attempt::Drop(exchange(p, nw, j)),
            Err(Pivot::NonFinite) => return Attempt::Fail,
        }
        solve_ldl(p.gram, nw, p.lambda);
        // x = -L (s + B' lambda)
        let (bt, _) = p.zt.split_at_mut(nv.min(p.zt.len()));
        bt.copy_from_slice(p.rhs.get(..bt.len()).unwrap_or(&[]));
        for k in 0..nw {
            let lk = p.lambda.get(k).copied().unwrap_or(T::ZERO);
            if let Some(bk) = row_of_matrix(p.basis, nv, k) {
                axpy(bk, lk, bt);
            }
        }
        self.factor(bt, p.xt);
        for x in p.xt.iter_mut() {
            *x = -*x;
        }
        // checks: multipliers, then every row
        let lmax = p
            .lambda
            .iter()
            .take(nw)
            .fold(T::ONE, |m, v| m.max_of(v.abs()));
        // the dual step: from the last dual-feasible multipliers toward
        // these, up to the first that reaches zero (Lawson and Hanson's
        // NNLS on the dual), which is released
        let mut step: Option<(usize, T)> = None;
        for k in 0..nw {
            let r = usize::from(p.active.get(k).copied().unwrap_or(0));
            let l = p.lambda.get(k).copied().unwrap_or(T::ZERO);
            if !l.is_finite() {
                return Attempt::Fail;
            }
            if l < -tol * lmax {
                let o = p.dual.get(k).copied().unwrap_or(T::ZERO);
                let a = o / (o - l);
                if step.is_none_or(|(_, b)| a < b) {
                    step = Some((k, a));
                }
            }
            if soft && r % d.rpb < d.rs && l > self.mu(r, d) * (T::ONE + tol) {
                return Attempt::Fail;
            }
        }
        for (o, l) in p.dual.iter_mut().zip(p.lambda.iter()).take(nw) {
            let next = match step {
                Some((_, a)) => *o + a * (*l - *o),
                None => *l,
            };
            *o = next.max_of(T::ZERO);
        }
        if let Some((k, _)) = step {
            return Attempt::Drop(k);
        }
        causal(self.signal_gain, p.xt, d.ny, NU, p.signals);
        self.rows(p.signals, p.zt, d);
        // the rows of W hold their bound (to rounding): not checked
        for a in p.active.iter().take(nw) {
            let r = usize::from(*a);
            if let (Some(v), Some(u)) = (p.zt.get_mut(r), p.upper.get(r)) {
                *v = *u;
            }
        }
        let mut worst: Option<(usize, T)> = None;
        for (r, (v, u)) in p.zt.iter().zip(p.upper.iter()).enumerate() {
            let slack = tol * (T::ONE + u.abs() + v.abs());
            let beyond = soft && r % d.rpb < d.rs && p.z.get(r).is_some_and(|z| *z > *u);
            if !v.is_finite() || (beyond && *v < *u - slack) {
                return Attempt::Fail;
            }
            let excess = (*v - *u) / (T::ONE + u.abs());
            if !beyond && *v > *u + slack && worst.is_none_or(|(_, w)| excess > w) {
                worst = Some((r, excess));
            }
        }
        match worst {
            Some((r, _)) => Attempt::Add(r),
            None => Attempt::Solved,
        }
    }
}

/// Which row to release when row `j` of the set depends on the rows
/// before it (`p.gram` holds their factors and row `j` of `L`): `b_j =
/// sum c_k b_k` with `c = L^-T l_j`, so the multipliers can move along
/// `e_j - c` without changing `B' lambda`. Row `j` is the one appended
/// last (or, in the first attempt, the ADMM's), whose multiplier
/// grows; the others move until the first with `c_k > 0` reaches zero,
/// and that row is released (row `j` when none has: nothing then
/// bounds the step). This is the rule of the dual active-set methods
/// for a dependent row (Goldfarb and Idnani 1983; DAQP).
fn exchange<T: Scalar>(p: &mut AdmmParts<'_, T>, nw: usize, j: usize) -> usize {
    let at = |g: &[T], i: usize, k: usize| g.get(i * nw + k).copied().unwrap_or(T::ZERO);
    // c = L^-T l_j into lambda[..j]
    for k in (0..j).rev() {
        let mut c = at(p.gram, j, k);
        for m in k + 1..j {
            c -= at(p.gram, m, k) * p.lambda.get(m).copied().unwrap_or(T::ZERO);
        }
        if let Some(o) = p.lambda.get_mut(k) {
            *o = c;
        }
    }
    let mut best: Option<(usize, T)> = None;
    for (k, (c, o)) in p.lambda.iter().zip(p.dual.iter()).take(j).enumerate() {
        if *c > T::FEASIBILITY_TOL {
            let t = *o / *c;
            if best.is_none_or(|(_, b)| t < b) {
                best = Some((k, t));
            }
        }
    }
    let Some((release, t)) = best else {
        return j;
    };
    for (o, c) in p.dual.iter_mut().zip(p.lambda.iter()).take(j) {
        *o = (*o - t * *c).max_of(T::ZERO);
    }
    if let Some(o) = p.dual.get_mut(j) {
        *o += t;
    }
    release
}

/// The outcome of one polish.
enum Attempt {
    /// The QP's solution.
    Solved,
    /// Row `r` is violated: hold it too.
    Add(usize),
    /// Entry `k` of the set has a negative multiplier: release it.
    Drop(usize),
    /// No solution from here (singular, non-finite, a soft row's
    /// multiplier above its penalty).
    Fail,
}

/// Row `k` of the row-major `nv`-column `m`.
fn row_of_matrix<T>(m: &[T], nv: usize, k: usize) -> Option<&[T]> {
    m.get(k * nv..(k + 1) * nv)
}

/// Moves entry `from` of the set (its row, its multiplier and its row of
/// `B`, `nv` wide) onto entry `to`.
fn move_entry<T: Scalar>(p: &mut AdmmParts<'_, T>, nv: usize, from: usize, to: usize) {
    move_row(p.active, 1, from, to);
    move_row(p.dual, 1, from, to);
    move_row(p.basis, nv, from, to);
}

/// Moves row `from` of the row-major `width`-column `m` onto row `to`.
fn move_row<E: Copy>(m: &mut [E], width: usize, from: usize, to: usize) {
    for c in 0..width {
        if let Some(v) = m.get(from * width + c).copied() {
            if let Some(o) = m.get_mut(to * width + c) {
                *o = v;
            }
        }
    }
}

/// Refinement steps of the polish's active set. Measured on the shipped
/// envelope with the dual steps: with 10, the tuner chose 21 iterations
/// and 1 of the 1,000 fresh states of `codegen/tests/mpc.rs` needed 12
/// steps (it was 2 V off); with 16 it chose 24 (at `rho = 1`); with 24 it
/// chooses 18 (at `rho = 2.15`), and 32 or 64 do not go lower. More steps
/// let fewer iterations do: the polish finishes what the ADMM starts. In
/// QEMU (2026-12-24) the worst cold solve with a limit active went from
/// 555,030 instructions (16) to 492,120 (24), the unconstrained one from
/// 303,768 to 240,798. A step costs about 30,000 instructions on a
/// Cortex-M4F with many rows held, so the worst case is `REFINE + 1` of
/// them.
pub(super) const REFINE: usize = 24;

/// Why [`ldl`] stopped.
enum Pivot {
    /// Row `j` depends on the rows before it (its pivot is not positive
    /// relative to its diagonal entry).
    Dependent(usize),
    /// A non-finite pivot.
    NonFinite,
}

/// In-place `L D L'` factorization of the lower triangle of the row-major
/// `n x n` `g` (unit `L` below the diagonal, `D` on it; no square root, so
/// nothing beyond `core`).
fn ldl<T: Scalar>(g: &mut [T], n: usize) -> Result<(), Pivot> {
    let at = |g: &[T], i: usize, j: usize| g.get(i * n + j).copied().unwrap_or(T::ZERO);
    for j in 0..n {
        let scale = at(g, j, j).abs();
        let mut d = at(g, j, j);
        for k in 0..j {
            let l = at(g, j, k);
            d -= l * l * at(g, k, k);
        }
        if !d.is_finite() {
            return Err(Pivot::NonFinite);
        }
        if d <= T::EPSILON * T::from_f32(64.0) * scale {
            return Err(Pivot::Dependent(j));
        }
        if let Some(v) = g.get_mut(j * n + j) {
            *v = d;
        }
        for i in j + 1..n {
            let mut s = at(g, i, j);
            for k in 0..j {
                s -= at(g, i, k) * at(g, j, k) * at(g, k, k);
            }
            if let Some(v) = g.get_mut(i * n + j) {
                *v = s / d;
            }
        }
    }
    Ok(())
}

/// Solves `L D L' x = b` in place (`L`, `D` from [`ldl`]).
fn solve_ldl<T: Scalar>(f: &[T], n: usize, b: &mut [T]) {
    let at = |i: usize, j: usize| f.get(i * n + j).copied().unwrap_or(T::ZERO);
    for i in 0..n {
        let mut s = b.get(i).copied().unwrap_or(T::ZERO);
        for k in 0..i {
            s -= at(i, k) * b.get(k).copied().unwrap_or(T::ZERO);
        }
        if let Some(v) = b.get_mut(i) {
            *v = s;
        }
    }
    for i in 0..n {
        if let Some(v) = b.get_mut(i) {
            *v = *v / at(i, i);
        }
    }
    for i in (0..n).rev() {
        let mut s = b.get(i).copied().unwrap_or(T::ZERO);
        for k in i + 1..n {
            s -= at(k, i) * b.get(k).copied().unwrap_or(T::ZERO);
        }
        if let Some(v) = b.get_mut(i) {
            *v = s;
        }
    }
}
