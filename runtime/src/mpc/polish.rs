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
//! NU` for `B`, `|W|^2 NV / 2` for `B B'` and `|W|^3 / 6` for the factor
//! at the first attempt; then per step a row appended costs `|W| NV` for
//! its column of `B B'` and `|W|^2` for its row of the factor (both kept
//! from step to step, the factor from the first row that changed), and
//! every attempt one row product of `A~` for the checks.
//!
//! The sets are BVLS's (Stark and Parker 1995) on the dual of the exact
//! penalty: a soft row's multiplier is bounded by `mu~`, and the one that
//! reaches it first moves to `V` (`Attempt::ToV`); a row of `V` back
//! inside its bound returns to `W` with its multiplier at `mu~`
//! (`Attempt::FromV`).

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
            || d.nr >= usize::from(LEFT_V)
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
            // more rows on their bound than variables (a degenerate guess,
            // or an iterate between two active sets): the first `NV`; the
            // steps exchange the others in (`swap_in`)
            if !beyond && zr >= ur && nw < nv {
                let Some(slot) = p.active.get_mut(nw) else {
                    return false;
                };
                *slot = r as u16;
                if !self.basis_row(r, nw, p, d) {
                    return false;
                }
                gram_row(p, nv, nw);
                // the ADMM's multiplier, the dual step's first point
                // (a soft row's within [0, mu~])
                if let (Some(o), Some(y)) = (p.dual.get_mut(nw), p.y.get(r)) {
                    *o = self.dual_clamp(r, *y, d);
                }
                nw += 1;
            }
        }
        // g = A~_V' mu~ and s = L' g (into rhs, for every attempt)
        self.rows_transposed(p.zt, p.signals, d);
        p.xt.fill(T::ZERO);
        causal_transposed(self.signal_gain, p.signals, d.ny, NU, p.xt);
        self.factor_transposed(p.xt, p.rhs);
        // the changes to V made by the steps (see `in_v`): the top `nflip`
        // entries of `p.active`, below which W grows
        let mut nflip = 0usize;
        // rows of the set whose factors in `p.gram` are current: a row
        // appended keeps the others' (see `ldl`)
        let mut factored = 0usize;
        for _ in 0..=REFINE {
            match self.attempt(p, d, nw, nflip, &mut factored) {
                Attempt::Solved => {
                    return true;
                }
                Attempt::Add(r) => {
                    // appended, so that a dependency it creates is
                    // found at it (see `exchange`); held rows are never
                    // added again (`attempt` sets them to their bound)
                    if nw == nv && nflip == 0 {
                        // no room: the set's rows span every direction,
                        // so row r depends on them; exchange one for it
                        match self.swap_in(p, d, r) {
                            Some((k, t)) => {
                                drop_entry(p, nv, nw, k);
                                factored = factored.min(k);
                                if !self.append(p, d, nw - 1, r, t) {
                                    return false;
                                }
                            }
                            None => return false,
                        }
                    } else if nw + nflip >= nv || !self.append(p, d, nw, r, T::ZERO) {
                        return false;
                    } else {
                        nw += 1;
                    }
                }
                Attempt::Drop(k) => {
                    drop_entry(p, nv, nw, k);
                    factored = factored.min(k);
                    nw -= 1;
                }
                Attempt::ToV(k) => {
                    // its multiplier reached mu~: the row joins V, so g
                    // gains mu~ a_r and s = L' g gains mu~ b_k
                    let r = usize::from(p.active.get(k).copied().unwrap_or(0));
                    if let Some(bk) = row_of_matrix(p.basis, nv, k) {
                        axpy(bk, self.mu(r, d), p.rhs);
                    }
                    drop_entry(p, nv, nw, k);
                    factored = factored.min(k);
                    nw -= 1;
                    // back into V: the mark that it left goes, or the mark
                    // that it joined comes
                    let left = r as u16 | LEFT_V;
                    if !unmark(p.active, &mut nflip, left)
                        && !mark(p.active, &mut nflip, nw, r as u16)
                    {
                        return false;
                    }
                }
                Attempt::FromV(r) => {
                    // a row of V inside its bound: held at it, its
                    // multiplier from mu~ down (BVLS's release from the
                    // upper bound); g loses mu~ a_r
                    if nw + nflip + 1 >= nv {
                        return false;
                    }
                    if !unmark(p.active, &mut nflip, r as u16)
                        && !mark(p.active, &mut nflip, nw + 1, r as u16 | LEFT_V)
                    {
                        return false;
                    }
                    let mu = self.mu(r, d);
                    if !self.append(p, d, nw, r, mu) {
                        return false;
                    }
                    if let Some(bk) = row_of_matrix(p.basis, nv, nw) {
                        axpy(bk, -mu, p.rhs);
                    }
                    nw += 1;
                }
                Attempt::Fail => return false,
            }
        }
        false
    }

    /// Appends row `r` to the set as entry `k` with multiplier `dual`: its
    /// row of `B` and its column of `G`.
    fn append(&self, p: &mut AdmmParts<'_, T>, d: &MpcDims, k: usize, r: usize, dual: T) -> bool {
        let (Some(o), Some(l)) = (p.active.get_mut(k), p.dual.get_mut(k)) else {
            return false;
        };
        *o = r as u16;
        *l = dual;
        if !self.basis_row(r, k, p, d) {
            return false;
        }
        gram_row(p, d.nv, k);
        true
    }

    /// Whether row `r` is in `V` (soft, and beyond its bound in the ADMM's
    /// `z` unless marked as left, or marked as joined; see [`LEFT_V`]).
    fn in_v(&self, p: &AdmmParts<'_, T>, d: &MpcDims, nflip: usize, r: usize) -> bool {
        if self.penalty.is_empty() || r % d.rpb >= d.rs {
            return false;
        }
        let beyond = matches!((p.z.get(r), p.upper.get(r)), (Some(z), Some(u)) if *z > *u);
        let marks = p.active.iter().rev().take(nflip);
        if beyond {
            !marks.clone().any(|a| *a == r as u16 | LEFT_V)
        } else {
            marks.clone().any(|a| *a == r as u16)
        }
    }

    /// With the set full (`NV` rows, their `G` factored by the last
    /// attempt), row `r` to add: `b_r = B' c` with `G c = B b_r`, and the
    /// exchange rule of [`exchange`] for it. Returns the entry to release
    /// and row `r`'s multiplier (the duals of the others moved), or `None`
    /// when no entry bounds the step.
    fn swap_in(&self, p: &mut AdmmParts<'_, T>, d: &MpcDims, r: usize) -> Option<(usize, T)> {
        let nv = d.nv;
        self.row_of(r, p.xt, d);
        let br = p.zt.get_mut(..nv)?;
        self.factor_transposed(p.xt, br);
        for k in 0..nv {
            let v = dot(row_of_matrix(p.basis, nv, k)?, p.zt.get(..nv)?);
            *p.lambda.get_mut(k)? = v;
        }
        solve_ldl(p.gram, nv, nv, p.lambda);
        release_along(p, nv)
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

    /// `v` clamped to row `r`'s multiplier bounds: `[0, mu~]` on soft
    /// state rows, `[0, inf)` on the others.
    fn dual_clamp(&self, r: usize, v: T, d: &MpcDims) -> T {
        let v = v.max_of(T::ZERO);
        if !self.penalty.is_empty() && r % d.rpb < d.rs {
            let mu = self.mu(r, d);
            if v > mu {
                return mu;
            }
        }
        v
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
    fn attempt(
        &self,
        p: &mut AdmmParts<'_, T>,
        d: &MpcDims,
        nw: usize,
        nflip: usize,
        factored: &mut usize,
    ) -> Attempt {
        let tol = T::FEASIBILITY_TOL;
        let soft = !self.penalty.is_empty();
        let nv = d.nv;
        // the right-hand side -(u_k + b_k' s) and the diagonal of G = B B'
        // (its strict upper triangle is kept from step to step, see
        // `gram_row`), then its factors
        for k in 0..nw {
            let r = usize::from(p.active.get(k).copied().unwrap_or(0));
            let Some(bk) = row_of_matrix(p.basis, nv, k) else {
                return Attempt::Fail;
            };
            let u = p.upper.get(r).copied().unwrap_or(T::ZERO);
            if let Some(l) = p.lambda.get_mut(k) {
                *l = -(u + dot(bk, p.rhs));
            }
            if k >= *factored {
                if let Some(g) = p.gram.get_mut(k * nv + k) {
                    *g = dot(bk, bk);
                }
            }
        }
        let from = *factored;
        // (rows from `from` on: the rest are factored already)
        *factored = 0;
        match ldl(p.gram, nw, nv, from) {
            Ok(()) => *factored = nw,
            // a row the others imply (the apex of RoboFly's |dA| + |Vo|
            // diamond holds four rows on three inputs): exchange it
            Err(Pivot::Dependent(j)) => {
                *factored = j;
                return Attempt::Drop(exchange(p, nv, j));
            }
            Err(Pivot::NonFinite) => return Attempt::Fail,
        }
        solve_ldl(p.gram, nw, nv, p.lambda);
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
        // (a soft row's multiplier is bounded by mu~ too: the first to
        // reach it moves to V, as in BVLS, Stark and Parker 1995)
        let mut step: Option<(usize, T, bool)> = None;
        for k in 0..nw {
            let r = usize::from(p.active.get(k).copied().unwrap_or(0));
            let l = p.lambda.get(k).copied().unwrap_or(T::ZERO);
            if !l.is_finite() {
                return Attempt::Fail;
            }
            let o = p.dual.get(k).copied().unwrap_or(T::ZERO);
            if l < -tol * lmax {
                let a = o / (o - l);
                if step.is_none_or(|(_, b, _)| a < b) {
                    step = Some((k, a, false));
                }
            }
            if soft && r % d.rpb < d.rs {
                let mu = self.mu(r, d);
                if l > mu * (T::ONE + tol) {
                    let a = (mu - o).max_of(T::ZERO) / (l - o);
                    if step.is_none_or(|(_, b, _)| a < b) {
                        step = Some((k, a, true));
                    }
                }
            }
        }
        for (k, (o, l)) in p.dual.iter_mut().zip(p.lambda.iter()).take(nw).enumerate() {
            let next = match step {
                Some((_, a, _)) => *o + a * (*l - *o),
                None => *l,
            };
            let r = usize::from(p.active.get(k).copied().unwrap_or(0));
            *o = self.dual_clamp(r, next, d);
        }
        match step {
            Some((k, _, false)) => return Attempt::Drop(k),
            Some((k, _, true)) => return Attempt::ToV(k),
            None => {}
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
        // the worst row beyond its bound outside V (to add to W) or
        // inside it in V (to move from V to W)
        let mut worst: Option<(usize, T, bool)> = None;
        for (r, (v, u)) in p.zt.iter().zip(p.upper.iter()).enumerate() {
            if !v.is_finite() {
                return Attempt::Fail;
            }
            let slack = tol * (T::ONE + u.abs() + v.abs());
            let in_v = soft && self.in_v(p, d, nflip, r);
            let excess = (*v - *u) / (T::ONE + u.abs());
            let off = if in_v { -excess } else { excess };
            let out = if in_v {
                *v < *u - slack
            } else {
                *v > *u + slack
            };
            if out && worst.is_none_or(|(_, w, _)| off > w) {
                worst = Some((r, off, in_v));
            }
        }
        match worst {
            Some((r, _, false)) => Attempt::Add(r),
            Some((r, _, true)) => Attempt::FromV(r),
            None => Attempt::Solved,
        }
    }
}

/// Which row to release when row `j` of the set depends on the rows
/// before it (`p.gram` holds their factors and row `j` of `L`, row stride
/// `stride`): `b_j =
/// sum c_k b_k` with `c = L^-T l_j`, so the multipliers can move along
/// `e_j - c` without changing `B' lambda`. Row `j` is the one appended
/// last (or, in the first attempt, the ADMM's), whose multiplier
/// grows; the others move until the first with `c_k > 0` reaches zero,
/// and that row is released (row `j` when none has: nothing then
/// bounds the step). This is the rule of the dual active-set methods
/// for a dependent row (Goldfarb and Idnani 1983; DAQP).
fn exchange<T: Scalar>(p: &mut AdmmParts<'_, T>, stride: usize, j: usize) -> usize {
    let at = |g: &[T], i: usize, k: usize| g.get(i * stride + k).copied().unwrap_or(T::ZERO);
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
    let Some((release, t)) = release_along(p, j) else {
        return j;
    };
    if let Some(o) = p.dual.get_mut(j) {
        *o += t;
    }
    release
}

/// The step of [`exchange`] for a row that depends on the first `j`
/// entries of the set with coefficients `c` (in `p.lambda[..j]`): their
/// multipliers move by `-t c` until the first with `c_k > 0` reaches zero;
/// returns that entry and `t` (the dependent row's multiplier grows by
/// it), or `None` when no `c_k` is positive.
fn release_along<T: Scalar>(p: &mut AdmmParts<'_, T>, j: usize) -> Option<(usize, T)> {
    let mut best: Option<(usize, T)> = None;
    for (k, (c, o)) in p.lambda.iter().zip(p.dual.iter()).take(j).enumerate() {
        if *c > T::FEASIBILITY_TOL {
            let t = *o / *c;
            if best.is_none_or(|(_, b)| t < b) {
                best = Some((k, t));
            }
        }
    }
    let (release, t) = best?;
    for (o, c) in p.dual.iter_mut().zip(p.lambda.iter()).take(j) {
        *o = (*o - t * *c).max_of(T::ZERO);
    }
    Some((release, t))
}

/// The outcome of one polish.
enum Attempt {
    /// The QP's solution.
    Solved,
    /// Row `r` is violated: hold it too.
    Add(usize),
    /// Entry `k` of the set has a negative multiplier: release it.
    Drop(usize),
    /// Entry `k` of the set is a soft row whose multiplier reached its
    /// penalty `mu~`: move it to `V`.
    ToV(usize),
    /// Row `r` of `V` is inside its bound: hold it, its multiplier from
    /// `mu~`.
    FromV(usize),
    /// No solution from here (non-finite numbers, or no room left in the
    /// set's buffers).
    Fail,
}

/// The flag of a mark in the top entries of `active` for a row that left
/// `V` (beyond its bound in the ADMM's `z`, so in `V` at the start, then
/// held in `W`); a mark without it is a row that joined `V`. Rows are held
/// below it (the polish does not run with `2^15` rows or more).
const LEFT_V: u16 = 1 << 15;

/// Adds `mark` to the `nflip` top entries of `active`, which must stay
/// above the `nw` entries of the set; `false` when there is no room.
fn mark(active: &mut [u16], nflip: &mut usize, nw: usize, mark: u16) -> bool {
    let n = active.len();
    if nw + *nflip >= n {
        return false;
    }
    *nflip += 1;
    match active.get_mut(n - *nflip) {
        Some(slot) => {
            *slot = mark;
            true
        }
        None => false,
    }
}

/// Removes `mark` from the `nflip` top entries of `active` (the lowest one
/// takes its place); `false` when it is not there.
fn unmark(active: &mut [u16], nflip: &mut usize, mark: u16) -> bool {
    let n = active.len();
    let Some(i) = (n - *nflip..n).find(|&i| active.get(i) == Some(&mark)) else {
        return false;
    };
    let last = active.get(n - *nflip).copied().unwrap_or(0);
    if let Some(slot) = active.get_mut(i) {
        *slot = last;
    }
    *nflip -= 1;
    true
}

/// Row `k` of the row-major `nv`-column `m`.
fn row_of_matrix<T>(m: &[T], nv: usize, k: usize) -> Option<&[T]> {
    m.get(k * nv..(k + 1) * nv)
}

/// Column `k` of `G = B B'` above the diagonal, `G_lk = b_l' b_k` for `l <
/// k`, into the strict upper triangle of `p.gram` (row stride `nv`): a row
/// appended to the set costs `k` inner products, not the `k^2 / 2` of the
/// whole matrix again.
fn gram_row<T: Scalar>(p: &mut AdmmParts<'_, T>, nv: usize, k: usize) {
    let Some(bk) = row_of_matrix(p.basis, nv, k) else {
        return;
    };
    for l in 0..k {
        if let (Some(bl), Some(g)) = (row_of_matrix(p.basis, nv, l), p.gram.get_mut(l * nv + k)) {
            *g = dot(bl, bk);
        }
    }
}

/// Removes entry `k` of the `nw` in the set: its row, its multiplier, its
/// row of `B` and its row and column of `G`'s upper triangle.
fn drop_entry<T: Scalar>(p: &mut AdmmParts<'_, T>, nv: usize, nw: usize, k: usize) {
    for i in k..nw.saturating_sub(1) {
        move_entry(p, nv, i + 1, i);
    }
    // (i, j) of the new upper triangle from (i + [i >= k], j + [j >= k]):
    // in row-major order every source lies at or after its target and
    // after every earlier target, so nothing is read after it is written
    for i in 0..nw.saturating_sub(1) {
        for j in i + 1..nw.saturating_sub(1) {
            let (si, sj) = (i + usize::from(i >= k), j + usize::from(j >= k));
            if let Some(v) = p.gram.get(si * nv + sj).copied() {
                if let Some(o) = p.gram.get_mut(i * nv + j) {
                    *o = v;
                }
            }
        }
    }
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
/// envelope with the dual steps (before the bounded duals): with 10, the
/// tuner chose 21 iterations and 1 of the 1,000 fresh states of
/// `codegen/tests/mpc.rs` needed 12 steps (it was 2 V off); with 16 it
/// chose 24 (at `rho = 1`); with 24, 18 (at `rho = 2.15`). With the
/// bounded duals (2026-12-25) it chooses 3 at `rho = 2.15`. More steps let
/// fewer iterations do: the polish finishes what the ADMM starts. A step
/// costs up to about 30,000 instructions on a Cortex-M4F with many rows
/// held, so the worst case is `REFINE + 1` of them (BENCHMARKS.md, the
/// QEMU table).
pub(super) const REFINE: usize = 20;

/// Why [`ldl`] stopped.
enum Pivot {
    /// Row `j` depends on the rows before it (its pivot is not positive
    /// relative to its diagonal entry).
    Dependent(usize),
    /// A non-finite pivot.
    NonFinite,
}

/// `L D L'` factorization of the symmetric `n x n` `G` held in `g` (row
/// stride `stride`): `G_ij` (`i < j`) in the strict upper triangle, which
/// it leaves alone, `G_ii` on the diagonal, replaced by `D`; unit `L` goes
/// into the strict lower triangle. Row by row from row `from` (the rows
/// before it factored already: a row appended to the set costs `O(n^2)`,
/// not a factorization); every entry is the same expression as in a
/// column-by-column factorization, so the results do not depend on
/// `from`. No square root, so nothing beyond `core`.
fn ldl<T: Scalar>(g: &mut [T], n: usize, stride: usize, from: usize) -> Result<(), Pivot> {
    let at = |g: &[T], i: usize, j: usize| g.get(i * stride + j).copied().unwrap_or(T::ZERO);
    for i in from..n {
        for j in 0..i {
            // G_ij from the upper triangle
            let mut s = at(g, j, i);
            for k in 0..j {
                s -= at(g, i, k) * at(g, j, k) * at(g, k, k);
            }
            let l = s / at(g, j, j);
            if let Some(v) = g.get_mut(i * stride + j) {
                *v = l;
            }
        }
        let scale = at(g, i, i).abs();
        let mut d = at(g, i, i);
        for k in 0..i {
            let l = at(g, i, k);
            d -= l * l * at(g, k, k);
        }
        if !d.is_finite() {
            return Err(Pivot::NonFinite);
        }
        if d <= T::EPSILON * T::from_f32(64.0) * scale {
            return Err(Pivot::Dependent(i));
        }
        if let Some(v) = g.get_mut(i * stride + i) {
            *v = d;
        }
    }
    Ok(())
}

/// Solves `L D L' x = b` in place (`L`, `D` from [`ldl`]).
fn solve_ldl<T: Scalar>(f: &[T], n: usize, stride: usize, b: &mut [T]) {
    let at = |i: usize, j: usize| f.get(i * stride + j).copied().unwrap_or(T::ZERO);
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
