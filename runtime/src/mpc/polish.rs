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

use super::kernels::causal;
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
        // S~_j rows start after the earlier blocks' ny (k + 1) NU entries
        let width = (j + 1) * NU;
        let start = d.ny * NU * (j * (j + 1) / 2);
        let Some(block) = self.signal_gain.get(start..start + d.ny * width) else {
            return;
        };
        for (gk, srow) in g.iter().take(d.ny).zip(block.chunks_exact(width)) {
            for (o, sv) in out.iter_mut().zip(srow) {
                *o += *gk * *sv;
            }
        }
    }

    /// `out = L' v` block by block (`L` lower triangular, row-major per
    /// block).
    fn factor_transposed(&self, v: &[T], out: &mut [T]) {
        for ((o, vb), l) in out
            .chunks_exact_mut(NU)
            .zip(v.chunks_exact(NU))
            .zip(self.hessian_factor.chunks_exact(NU * NU))
        {
            for (c, oc) in o.iter_mut().enumerate() {
                let mut acc = T::ZERO;
                for (r, vr) in vb.iter().enumerate().skip(c) {
                    acc += l.get(r * NU + c).copied().unwrap_or(T::ZERO) * *vr;
                }
                *oc = acc;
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
            for (r, or) in o.iter_mut().enumerate() {
                let mut acc = T::ZERO;
                for (c, vc) in vb.iter().enumerate().take(r + 1) {
                    acc += l.get(r * NU + c).copied().unwrap_or(T::ZERO) * *vc;
                }
                *or = acc;
            }
        }
    }

    /// Polishes the plan in `p.x` (see the module docs): writes the
    /// polished plan into `p.xt` and returns `true` when it is the QP's
    /// solution; otherwise `false` (`p.xt`, `p.rhs`, `p.zt`, `p.signals`
    /// and the polish buffers are scratch either way; `x`, `z`, `y` are not
    /// touched). When the guess misses a row (it is violated) or holds one
    /// too many (a negative multiplier), the most violated row is added or
    /// the most negative dropped, up to [`REFINE`] times: a few steps of a
    /// primal-dual active-set method from the ADMM's guess.
    pub(super) fn polish(&self, p: &mut AdmmParts<'_, T>, d: &MpcDims) -> bool {
        // rows are held as u16 indices: beyond, the polish does not run
        if self.hessian_factor.len() != self.horizon * NU * NU
            || d.ny > MAX_SIGNALS
            || d.nr > usize::from(u16::MAX)
        {
            return false;
        }
        let soft = !self.penalty.is_empty();
        // W: the rows on their bound (the soft rows beyond it are V)
        let mut nw = 0usize;
        for (r, (zr, ur)) in p.z.iter().zip(p.upper.iter()).enumerate() {
            let beyond = soft && r % d.rpb < d.rs && *zr > *ur;
            if !beyond && *zr >= *ur {
                let Some(slot) = p.active.get_mut(nw) else {
                    return false;
                };
                *slot = r as u16;
                nw += 1;
            }
        }
        for _ in 0..=REFINE {
            match self.attempt(p, d, nw) {
                Attempt::Solved => {
                    return true;
                }
                Attempt::Add(r) => {
                    if nw >= p.active.len() {
                        return false;
                    }
                    // keep W sorted
                    let at = p
                        .active
                        .iter()
                        .take(nw)
                        .position(|a| usize::from(*a) > r)
                        .unwrap_or(nw);
                    for k in (at..nw).rev() {
                        let v = p.active.get(k).copied().unwrap_or(0);
                        if let Some(o) = p.active.get_mut(k + 1) {
                            *o = v;
                        }
                    }
                    if let Some(o) = p.active.get_mut(at) {
                        *o = r as u16;
                    }
                    nw += 1;
                }
                Attempt::Drop(k) => {
                    for i in k..nw.saturating_sub(1) {
                        let v = p.active.get(i + 1).copied().unwrap_or(0);
                        if let Some(o) = p.active.get_mut(i) {
                            *o = v;
                        }
                    }
                    nw -= 1;
                }
                Attempt::Fail => return false,
            }
        }
        false
    }

    /// One polish with the rows `p.active[..nw]` held at their bound.
    fn attempt(&self, p: &mut AdmmParts<'_, T>, d: &MpcDims, nw: usize) -> Attempt {
        let tol = T::FEASIBILITY_TOL;
        let soft = !self.penalty.is_empty();
        let mu = |r: usize| -> T {
            let (j, i) = (r / d.rpb, r % d.rpb);
            if soft && i < d.rs {
                self.penalty.get(j * d.rs + i).copied().unwrap_or(T::ZERO)
            } else {
                T::ZERO
            }
        };
        // zt = mu~ on V (for g)
        for (r, ((zr, ur), w)) in
            p.z.iter()
                .zip(p.upper.iter())
                .zip(p.zt.iter_mut())
                .enumerate()
        {
            let beyond = soft && r % d.rpb < d.rs && *zr > *ur;
            *w = if beyond { mu(r) } else { T::ZERO };
        }

        // g = A~_V' mu~ into rhs, t = H~^-1 g = L (L' g) into xt
        self.rows_transposed(p.zt, p.signals, d);
        p.rhs.fill(T::ZERO);
        super::kernels::causal_transposed(self.signal_gain, p.signals, d.ny, NU, p.rhs);
        self.factor_transposed(p.rhs, p.xt);
        self.factor(p.xt, p.rhs);
        // now rhs = t
        // B rows: b_k = L' a_k; lambda's right-hand side q_k = -(u_k + a_k t)
        let nv = d.nv;
        for k in 0..nw {
            let r = usize::from(p.active.get(k).copied().unwrap_or(0));
            let Some(b_k) = p.basis.get_mut(k * nv..(k + 1) * nv) else {
                return Attempt::Fail;
            };
            self.row_of(r, p.xt, d);
            let mut at = T::ZERO;
            for (a, t) in p.xt.iter().zip(p.rhs.iter()) {
                at += *a * *t;
            }
            let u = p.upper.get(r).copied().unwrap_or(T::ZERO);
            if let Some(l) = p.lambda.get_mut(k) {
                *l = -(u + at);
            }
            self.factor_transposed(p.xt, b_k);
        }
        // G = B B' (lower, row-major nw x nw in gram) and its Cholesky factor
        for k in 0..nw {
            for l in 0..=k {
                let mut acc = T::ZERO;
                let (Some(bk), Some(bl)) = (
                    p.basis.get(k * nv..(k + 1) * nv),
                    p.basis.get(l * nv..(l + 1) * nv),
                ) else {
                    return Attempt::Fail;
                };
                for (a, b) in bk.iter().zip(bl) {
                    acc += *a * *b;
                }
                if let Some(g) = p.gram.get_mut(k * nw + l) {
                    *g = acc;
                }
            }
        }
        if !ldl(p.gram, nw) {
            return Attempt::Fail;
        }
        solve_ldl(p.gram, nw, p.lambda);
        // x = -(t + L B' lambda)
        p.zt.fill(T::ZERO);
        let (bt, _) = p.zt.split_at_mut(nv.min(p.zt.len()));
        for k in 0..nw {
            let lk = p.lambda.get(k).copied().unwrap_or(T::ZERO);
            if let Some(bk) = p.basis.get(k * nv..(k + 1) * nv) {
                for (o, b) in bt.iter_mut().zip(bk) {
                    *o += *b * lk;
                }
            }
        }
        self.factor(bt, p.xt);
        for (x, t) in p.xt.iter_mut().zip(p.rhs.iter()) {
            *x = -(*x + *t);
        }
        // checks: multipliers, then every row
        let lmax = p
            .lambda
            .iter()
            .take(nw)
            .fold(T::ONE, |m, v| m.max_of(v.abs()));
        let mut most_negative: Option<(usize, T)> = None;
        for k in 0..nw {
            let r = usize::from(p.active.get(k).copied().unwrap_or(0));
            let l = p.lambda.get(k).copied().unwrap_or(T::ZERO);
            if !l.is_finite() {
                return Attempt::Fail;
            }
            if l < -tol * lmax && most_negative.is_none_or(|(_, m)| l < m) {
                most_negative = Some((k, l));
            }
            if soft && r % d.rpb < d.rs && l > mu(r) * (T::ONE + tol) {
                return Attempt::Fail;
            }
        }
        if let Some((k, _)) = most_negative {
            return Attempt::Drop(k);
        }
        causal(self.signal_gain, p.xt, d.ny, NU, p.signals);
        self.rows(p.signals, p.zt, d);
        let mut k = 0usize;
        let mut worst: Option<(usize, T)> = None;
        for (r, (v, u)) in p.zt.iter().zip(p.upper.iter()).enumerate() {
            let slack = tol * (T::ONE + u.abs() + v.abs());
            let in_w = k < nw && p.active.get(k).is_some_and(|a| usize::from(*a) == r);
            if in_w {
                k += 1;
                continue;
            }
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

/// Refinement steps of the polish's active set.
pub(super) const REFINE: usize = 8;

/// In-place `L D L'` factorization of the lower triangle of the row-major
/// `n x n` `g` (unit `L` below the diagonal, `D` on it; no square root, so
/// nothing beyond `core`); `false` when a pivot is not positive relative to
/// its diagonal entry.
fn ldl<T: Scalar>(g: &mut [T], n: usize) -> bool {
    let at = |g: &[T], i: usize, j: usize| g.get(i * n + j).copied().unwrap_or(T::ZERO);
    for j in 0..n {
        let scale = at(g, j, j).abs();
        let mut d = at(g, j, j);
        for k in 0..j {
            let l = at(g, j, k);
            d -= l * l * at(g, k, k);
        }
        if !(d.is_finite() && d > T::EPSILON * T::from_f32(64.0) * scale) {
            return false;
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
    true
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
