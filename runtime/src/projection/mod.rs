//! Exact Euclidean projection onto `{u : G u <= h}` by a dual active-set
//! method (Goldfarb and Idnani 1983, with the identity as Hessian).
//!
//! The problem is `min |u - v|^2 subject to G u <= h` for small `NU` and
//! `NC`. The method starts at the unconstrained minimizer `u = v` and keeps
//! `u = v - G_W^T lambda` with multipliers `lambda >= 0` on a working set `W`
//! of linearly independent rows that `u` satisfies with equality: `u` is the
//! projection of `v` onto the face `W`, always closer to `v` than the answer
//! is. One step:
//!
//! 1. pick the most violated row `p` outside `W` (beyond a rounding
//!    threshold); if there is none, the KKT conditions hold and `u` is the
//!    projection;
//! 2. split the normal `g_p = G_W^T r + z`, `z` orthogonal to the rows of
//!    `W` (a `|W| x |W|` Gram system, solved by `L D L^T`; no square root);
//! 3. move `u -= t z`, `lambda_W -= t r`, `lambda_p += t`: the rows of `W`
//!    stay tight, row `p`'s violation falls, every multiplier stays `>= 0`.
//!    The full step `t = violation / |z|^2` makes `p` tight and adds it; if a
//!    multiplier of `W` reaches 0 first, that row is dropped instead and the
//!    step repeats with the same `p`. If `g_p` is in the span of `W` (`z = 0`),
//!    only the multipliers move; if none of them can (`r <= 0`), no `u`
//!    satisfies the rows: the constraints are infeasible.
//!
//! Every step either adds a row or drops one, at most `NU` rows are in `W`,
//! and the distance `|u - v|` never decreases; for the RoboFly polytope
//! (3 inputs) a projection takes at most 3 or 4 steps. For `NU = 3` this is
//! the enumeration of active sets of at most 3 rows that a KKT check would
//! do, visited in the order the violations dictate, so only a few are tried.
//!
//! The rows of `W` are then put exactly on their boundaries (one
//! minimum-norm correction), and the result is accepted only if
//! [`InputConstraints::is_feasible`] holds. The dual iterates are infeasible
//! until the end, so when rounding defeats the method (`|v|` so far outside
//! that `v - G_W^T lambda` cancels, or a badly conditioned degenerate
//! vertex), [`InputConstraints::project`] falls back to a primal active-set
//! method started from the feasible `start`, whose iterates all stay
//! feasible. Neither changes the metric: both project in the Euclidean norm
//! of the input units (volts for the RoboFly), unweighted.

use crate::constraints::InputConstraints;
use crate::scalar::{all_finite, dot, norm_inf, Scalar};

/// How [`InputConstraints::project`] ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ProjectionOutcome {
    /// `v` satisfied `G v <= h` as computed; `u = v`.
    Inside,
    /// `u` is the projection of `v` (KKT conditions met to rounding); at least
    /// one constraint is active.
    Projected,
    /// The step limit was reached (degenerate data, never seen in the
    /// tests): `u` satisfies the constraints and is no farther from `v` than
    /// `start` (it is `start`, or the last iterate if that is feasible), but
    /// it is not the projection.
    IterationLimit,
    /// No answer: `v` is not finite, `start` is not feasible, the
    /// constraints have no common point, a row is not finite, or rounding
    /// broke the method (typically for `|v|` near the largest finite value).
    /// `u = start`.
    Failed,
}

/// What [`InputConstraints::project`] did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Projection {
    /// How it ended.
    pub outcome: ProjectionOutcome,
    /// Steps of the dual active-set method (0 for
    /// [`ProjectionOutcome::Inside`]).
    pub iterations: usize,
}

/// The dual method's working set `W`: the active rows (copied, in the order
/// they were added), their multipliers, and `G_W^T = Q R` by Gram-Schmidt
/// (`q[k]` orthogonal, not normalized, `inv_dq[k] = 1 / |q_k|^2`; `R` unit
/// upper triangular, `r[k][j]` for `k < j`). Adding a row extends the
/// factorization by the split that decided to add it; dropping one
/// refactors the rest.
struct Active<T, const NU: usize> {
    idx: [usize; NU],
    rows: [[T; NU]; NU],
    lam: [T; NU],
    q: [[T; NU]; NU],
    inv_dq: [T; NU],
    r: [[T; NU]; NU],
    len: usize,
}

/// `a = G_W^T r + z` with `z` orthogonal to the rows of `W`; `c` are the
/// coordinates of `a - z` on the `q` vectors (the new column of `R` if `a`
/// is added).
struct Split<T, const NU: usize> {
    c: [T; NU],
    r: [T; NU],
    z: [T; NU],
}

impl<T: Scalar, const NU: usize> Active<T, NU> {
    fn new() -> Self {
        Active {
            idx: [0; NU],
            rows: [[T::ZERO; NU]; NU],
            lam: [T::ZERO; NU],
            q: [[T::ZERO; NU]; NU],
            inv_dq: [T::ZERO; NU],
            r: [[T::ZERO; NU]; NU],
            len: 0,
        }
    }

    /// Splits `a` against the first `len` rows (one Gram-Schmidt pass).
    fn split(&self, a: &[T; NU], len: usize) -> Split<T, NU> {
        let mut c = [T::ZERO; NU];
        let mut z = *a;
        for ((qk, w), ck) in self
            .q
            .iter()
            .zip(self.inv_dq.iter())
            .zip(c.iter_mut())
            .take(len)
        {
            *ck = dot(qk, a) * *w;
            for (zj, qj) in z.iter_mut().zip(qk.iter()) {
                *zj -= *ck * *qj;
            }
        }
        // R r = c, back substitution (unit diagonal)
        let mut r = c;
        for k in (0..len.min(NU)).rev() {
            if let Some(rk) = self.r.get(k) {
                let mut acc = r.get(k).copied().unwrap_or(T::ZERO);
                for (rkj, rj) in rk.iter().zip(r.iter()).take(len).skip(k + 1) {
                    acc -= *rkj * *rj;
                }
                if let Some(x) = r.get_mut(k) {
                    *x = acc;
                }
            }
        }
        Split { c, r, z }
    }

    /// Appends row `i` (`a = g_i`, split `sp` against the current rows,
    /// `zz = |sp.z|^2 > 0`) with multiplier `lam`.
    fn push(&mut self, i: usize, a: &[T; NU], sp: &Split<T, NU>, zz: T, lam: T) {
        let k = self.len;
        if let (Some(ix), Some(row), Some(l), Some(q), Some(w)) = (
            self.idx.get_mut(k),
            self.rows.get_mut(k),
            self.lam.get_mut(k),
            self.q.get_mut(k),
            self.inv_dq.get_mut(k),
        ) {
            *ix = i;
            *row = *a;
            *l = lam;
            *q = sp.z;
            *w = T::ONE / zz;
            for (rk, ck) in self.r.iter_mut().zip(sp.c.iter()).take(k) {
                if let Some(x) = rk.get_mut(k) {
                    *x = *ck;
                }
            }
            self.len += 1;
        }
    }

    /// Removes entry `k` and refactors the rest; `false` if a remaining row
    /// turns out numerically dependent (a rounding breakdown).
    fn remove(&mut self, k: usize) -> bool {
        if k >= self.len {
            return false;
        }
        if let (Some(i), Some(r), Some(l)) = (
            self.idx.get_mut(k..self.len),
            self.rows.get_mut(k..self.len),
            self.lam.get_mut(k..self.len),
        ) {
            shift_out_first(i);
            shift_out_first(r);
            shift_out_first(l);
        }
        self.len -= 1;
        for j in k..self.len {
            let Some(a) = self.rows.get(j).copied() else {
                return false;
            };
            let sp = self.split(&a, j);
            let zz = dot(&sp.z, &sp.z);
            let independent = zz > T::EPSILON * dot(&a, &a); // false for NaN
            if !independent {
                return false;
            }
            if let (Some(q), Some(w)) = (self.q.get_mut(j), self.inv_dq.get_mut(j)) {
                *q = sp.z;
                *w = T::ONE / zz;
            }
            for (rk, ck) in self.r.iter_mut().zip(sp.c.iter()).take(j) {
                if let Some(x) = rk.get_mut(j) {
                    *x = *ck;
                }
            }
        }
        true
    }

    /// The minimum-norm `delta` with `G_W delta = res` (`res[k]` for the
    /// `k`-th row of `W`): `delta = sum_k y_k / |q_k|^2 q_k` with
    /// `R^T y = res`.
    fn min_norm(&self, res: &[T; NU]) -> [T; NU] {
        let mut y = [T::ZERO; NU];
        for k in 0..self.len.min(NU) {
            let mut acc = res.get(k).copied().unwrap_or(T::ZERO);
            for (rj, yj) in self.r.iter().zip(y.iter()).take(k) {
                acc -= rj.get(k).copied().unwrap_or(T::ZERO) * *yj;
            }
            if let Some(yk) = y.get_mut(k) {
                *yk = acc;
            }
        }
        let mut delta = [T::ZERO; NU];
        for ((qk, w), yk) in self
            .q
            .iter()
            .zip(self.inv_dq.iter())
            .zip(y.iter())
            .take(self.len)
        {
            let f = *yk * *w;
            for (d, qj) in delta.iter_mut().zip(qk.iter()) {
                *d += f * *qj;
            }
        }
        delta
    }
}

/// The primal method's working set: indices of the active rows, in the
/// order they were added.
struct PrimalSet<const NU: usize> {
    idx: [usize; NU],
    len: usize,
}

impl<const NU: usize> PrimalSet<NU> {
    fn rows(&self) -> &[usize] {
        self.idx.get(..self.len).unwrap_or(&[])
    }
    fn contains(&self, i: usize) -> bool {
        self.rows().contains(&i)
    }
    fn push(&mut self, i: usize) {
        if let Some(slot) = self.idx.get_mut(self.len) {
            *slot = i;
            self.len += 1;
        }
    }
    fn remove(&mut self, k: usize) {
        if k < self.len {
            if let Some(tail) = self.idx.get_mut(k..self.len) {
                shift_out_first(tail);
            }
            self.len -= 1;
        }
    }
}

/// Moves the first entry of `s` to its end and the rest one place forward
/// (`rotate_left(1)` by swaps: `rotate_left` calls `memmove`, 1.5 KB of
/// code in a Cortex-M image that needs nothing else of it).
fn shift_out_first<E>(s: &mut [E]) {
    for j in 1..s.len() {
        s.swap(j - 1, j);
    }
}

/// `G_W^T = Q R`: `q[k]` orthogonal (not normalized, `dq[k] = |q_k|^2`), `R`
/// unit upper triangular with `r[k][j]` for `k < j`.
struct Factor<T, const NU: usize> {
    q: [[T; NU]; NU],
    r: [[T; NU]; NU],
    dq: [T; NU],
    len: usize,
}

impl<T: Scalar, const NU: usize> Factor<T, NU> {
    /// Factors the rows `ws` of `g`; `None` if one is numerically in the span
    /// of the previous ones (the ratio test never adds such a row, so this is
    /// a rounding breakdown).
    fn new<const NC: usize>(g: &[[T; NU]; NC], ws: &PrimalSet<NU>) -> Option<Self> {
        let mut f = Factor {
            q: [[T::ZERO; NU]; NU],
            r: [[T::ZERO; NU]; NU],
            dq: [T::ONE; NU],
            len: 0,
        };
        for (j, &row) in ws.rows().iter().enumerate() {
            let a = g.get(row)?;
            let mut qj = *a;
            let mut rj = [T::ZERO; NU];
            for _pass in 0..2 {
                for ((qk, dqk), rkj) in f.q.iter().zip(f.dq.iter()).zip(rj.iter_mut()).take(j) {
                    let c = dot(qk, &qj) / *dqk;
                    for (x, y) in qj.iter_mut().zip(qk.iter()) {
                        *x -= c * *y;
                    }
                    *rkj += c;
                }
            }
            let d = dot(&qj, &qj);
            let independent = d > T::EPSILON * T::EPSILON * dot(a, a); // false for NaN
            if !independent {
                return None;
            }
            *f.q.get_mut(j)? = qj;
            *f.dq.get_mut(j)? = d;
            for (rrow, c) in f.r.iter_mut().zip(rj.iter()).take(j) {
                *rrow.get_mut(j)? = *c;
            }
            f.len = j + 1;
        }
        Some(f)
    }

    /// Splits `d = p + G_W^T mu` with `G_W p = 0`; returns `(p, mu)`.
    fn split(&self, d: &[T; NU]) -> ([T; NU], [T; NU]) {
        let mut p = *d;
        let mut c = [T::ZERO; NU];
        for _pass in 0..2 {
            for ((qk, dqk), ck) in self
                .q
                .iter()
                .zip(self.dq.iter())
                .zip(c.iter_mut())
                .take(self.len)
            {
                let a = dot(qk, &p) / *dqk;
                for (x, y) in p.iter_mut().zip(qk.iter()) {
                    *x -= a * *y;
                }
                *ck += a;
            }
        }
        // R mu = c, back substitution (unit diagonal)
        let mut mu = [T::ZERO; NU];
        for k in (0..self.len).rev() {
            let mut acc = c.get(k).copied().unwrap_or(T::ZERO);
            if let Some(rk) = self.r.get(k) {
                for (rkj, muj) in rk.iter().zip(mu.iter()).take(self.len).skip(k + 1) {
                    acc -= *rkj * *muj;
                }
            }
            if let Some(m) = mu.get_mut(k) {
                *m = acc;
            }
        }
        (p, mu)
    }

    /// The minimum-norm `delta` with `G_W delta = res`:
    /// `delta = Q D^-1 z` where `R^T z = res`.
    fn min_norm(&self, res: &[T; NU]) -> [T; NU] {
        let mut z = [T::ZERO; NU];
        for k in 0..self.len {
            let mut acc = res.get(k).copied().unwrap_or(T::ZERO);
            for (rj, zj) in self.r.iter().zip(z.iter()).take(k) {
                acc -= rj.get(k).copied().unwrap_or(T::ZERO) * *zj;
            }
            if let Some(zk) = z.get_mut(k) {
                *zk = acc;
            }
        }
        let mut delta = [T::ZERO; NU];
        for ((qk, dqk), zk) in self
            .q
            .iter()
            .zip(self.dq.iter())
            .zip(z.iter())
            .take(self.len)
        {
            let w = *zk / *dqk;
            for (x, y) in delta.iter_mut().zip(qk.iter()) {
                *x += w * *y;
            }
        }
        delta
    }
}

/// How the dual method ended, with its step count; `u` is written only for
/// `Inside` and `Projected` (and then passes the feasibility test).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Dual {
    Inside,
    Projected(usize),
    Failed(usize),
}

impl<T: Scalar, const NU: usize, const NC: usize> InputConstraints<T, NU, NC> {
    /// Step limit of [`InputConstraints::project`]: `3 (NC + NU) + 4`.
    ///
    /// Each step adds a row or drops one; a row is added at most once
    /// between two strict increases of the distance `|u - v|`, so in exact
    /// arithmetic the method ends; the limit bounds what rounding might do
    /// at degenerate vertices (the tests' degenerate random polytopes, 90 %
    /// of the rows tight at one vertex, stay far below it). Reaching it is
    /// reported ([`ProjectionOutcome::IterationLimit`]), with a feasible `u`.
    pub const MAX_ITERATIONS: usize = 3 * (NC + NU) + 4;

    /// Writes into `u` the Euclidean projection of `v` onto `{u : G u <= h}`
    /// (see the module docs); `start` is the answer when there is none.
    ///
    /// Deterministic, allocation-free, at most [`Self::MAX_ITERATIONS`]
    /// steps of `O(NU^3 + NU NC)` flops. `start` must satisfy
    /// [`InputConstraints::is_feasible`] (else the outcome is
    /// [`ProjectionOutcome::Failed`]). Unless the outcome is
    /// [`ProjectionOutcome::Failed`] (then `u = start`), `u` passes
    /// [`InputConstraints::is_feasible`].
    pub fn project(&self, v: &[T; NU], start: &[T; NU], u: &mut [T; NU]) -> Projection {
        let done = |outcome, iterations| Projection {
            outcome,
            iterations,
        };
        if !all_finite(v) || !self.is_feasible(start) {
            *u = *start;
            return done(ProjectionOutcome::Failed, 0);
        }
        match self.project_dual(v, u) {
            Dual::Inside => done(ProjectionOutcome::Inside, 0),
            Dual::Projected(n) => done(ProjectionOutcome::Projected, n),
            Dual::Failed(n) => {
                let mut p = self.project_primal(v, start, u);
                p.iterations += n;
                p
            }
        }
    }

    /// The dual active-set method of the module docs, without a fallback.
    /// `Inside` and `Projected` write `u` (which then passes
    /// [`InputConstraints::is_feasible`]); `Limit` writes the last iterate,
    /// which the caller must check; `Failed` leaves `u` unspecified.
    pub(crate) fn project_dual(&self, v: &[T; NU], u: &mut [T; NU]) -> Dual {
        // Residuals at v, computed as `contains_strictly` does. A NaN in `v`
        // makes no row pass, none count as violated and the final check
        // fail; an infinity gives an infinite step: `Failed` either way,
        // without a separate test on the path every control step takes.
        let mut res = [T::ZERO; NC];
        let mut inside = true;
        for ((ri, row), hi) in res.iter_mut().zip(self.g.iter()).zip(self.h.iter()) {
            *ri = dot(row, v) - *hi;
            inside &= *ri <= T::ZERO;
        }
        if inside {
            *u = *v;
            return Dual::Inside;
        }

        // Row i counts as violated when its residual exceeds
        // `8 eps (|h_i| + |g_i|_1 (1 + |u|_inf))`: the rounding level of
        // the terms it is made of.
        let kappa = T::from_f32(8.0) * T::EPSILON;
        let mut th_h = [T::ZERO; NC];
        let mut th_g = [T::ZERO; NC];
        for ((a, b), (row, hi)) in th_h
            .iter_mut()
            .zip(th_g.iter_mut())
            .zip(self.g.iter().zip(self.h.iter()))
        {
            *a = kappa * hi.abs();
            *b = kappa * row.iter().fold(T::ZERO, |s, c| s + c.abs());
        }
        // Row flags: in W, or (until W grows) implied by W to rounding.
        const IN_W: u8 = 1;
        const IMPLIED: u8 = 2;
        let mut flags = [0u8; NC];
        let mut x = *v;
        let mut ws = Active::<T, NU>::new();
        let mut iterations = 0;
        loop {
            let size = T::ONE + norm_inf(&x);
            let mut pick = None;
            let mut worst = T::ZERO;
            for (i, (ri, (f, (a, b)))) in res
                .iter()
                .zip(flags.iter().zip(th_h.iter().zip(th_g.iter())))
                .enumerate()
            {
                if *f == 0 && *ri > *a + *b * size && *ri > worst {
                    worst = *ri;
                    pick = Some(i);
                }
            }
            let Some(p) = pick else {
                break;
            };
            let (Some(gp), Some(hp)) = (self.g.get(p), self.h.get(p)) else {
                return Dual::Failed(iterations);
            };
            // Add p: steps until it is tight (full step), found implied by W,
            // or found infeasible.
            let mut lam_p = T::ZERO;
            let mut viol = worst;
            loop {
                iterations += 1;
                if iterations > Self::MAX_ITERATIONS {
                    return Dual::Failed(iterations - 1);
                }
                let sp = ws.split(gp, ws.len);
                let zz = dot(&sp.z, &sp.z);
                let independent = zz > T::from_f32(64.0) * T::EPSILON * T::EPSILON * dot(gp, gp);
                let dependent = ws.len >= NU || !independent;
                // Largest dual step: the first multiplier of W to reach 0.
                let mut t_dual = None;
                let mut drop = 0;
                for (k, (lk, rk)) in ws.lam.iter().zip(sp.r.iter()).take(ws.len).enumerate() {
                    if *rk > T::ZERO {
                        let t = *lk / *rk;
                        if t_dual.is_none_or(|b| t < b) {
                            t_dual = Some(t);
                            drop = k;
                        }
                    }
                }
                let (t, full) = if dependent {
                    match t_dual {
                        Some(t) => (t, false),
                        None => {
                            // g_p is a non-positive combination of W: p
                            // cannot be made tight. Implied by W if violated
                            // only to rounding, else no point satisfies all.
                            let n1 = gp.iter().fold(T::ZERO, |s, c| s + c.abs());
                            let slack = T::FEASIBILITY_TOL
                                * T::from_f32(0.125)
                                * (T::ONE + hp.abs() + n1 * size);
                            if viol <= slack {
                                if let Some(f) = flags.get_mut(p) {
                                    *f = IMPLIED;
                                }
                                break;
                            }
                            return Dual::Failed(iterations);
                        }
                    }
                } else {
                    let t_full = viol / zz;
                    match t_dual {
                        Some(t) if t < t_full => (t, false),
                        _ => (t_full, true),
                    }
                };
                if !t.is_finite() {
                    return Dual::Failed(iterations);
                }
                for (lk, rk) in ws.lam.iter_mut().zip(sp.r.iter()).take(ws.len) {
                    *lk = (*lk - t * *rk).max_of(T::ZERO);
                }
                lam_p += t;
                if !dependent {
                    for (xj, zj) in x.iter_mut().zip(sp.z.iter()) {
                        *xj -= t * *zj;
                    }
                    viol -= t * zz;
                }
                if full {
                    for f in flags.iter_mut() {
                        *f &= IN_W;
                    }
                    if let Some(f) = flags.get_mut(p) {
                        *f = IN_W;
                    }
                    ws.push(p, gp, &sp, zz, lam_p);
                    break;
                }
                if let Some(f) = ws.idx.get(drop).and_then(|&i| flags.get_mut(i)) {
                    *f = 0;
                }
                if !ws.remove(drop) {
                    return Dual::Failed(iterations);
                }
            }
            for ((ri, row), hi) in res.iter_mut().zip(self.g.iter()).zip(self.h.iter()) {
                *ri = dot(row, &x) - *hi;
            }
        }
        // Put the rows of W exactly on their boundaries (the steps leave them
        // off by the rounding of z): the minimum-norm correction. At a
        // degenerate vertex it can push a tight row outside W past the
        // tolerance; then the uncorrected iterate is kept if it passes.
        let mut rw = [T::ZERO; NU];
        for (r, &i) in rw.iter_mut().zip(ws.idx.iter()).take(ws.len) {
            *r = res.get(i).copied().unwrap_or(T::ZERO);
        }
        let delta = ws.min_norm(&rw);
        let mut polished = x;
        for (xj, dj) in polished.iter_mut().zip(delta.iter()) {
            *xj -= *dj;
        }
        if self.is_feasible(&polished) {
            *u = polished;
            return Dual::Projected(iterations);
        }
        if !self.is_feasible(&x) {
            return Dual::Failed(iterations);
        }
        *u = x;
        Dual::Projected(iterations)
    }

    /// The primal active-set method, started from the feasible `start`
    /// (the fallback of [`InputConstraints::project`] when the dual method
    /// cannot certify its answer): every iterate stays feasible and the
    /// distance to `v` never increases. One iteration:
    ///
    /// 1. with the working set `W` of active rows (linearly independent, at
    ///    most `NU`), split `d = v - u` into its part `p` in the null space of
    ///    `G_W` and the multipliers `mu` of the rest (Gram-Schmidt, done twice,
    ///    on the normalized rows of `G_W`);
    /// 2. ratio test along `p`: the first row outside `W` that `u + alpha p`
    ///    would cross (smallest index on ties) blocks; step to it and add it;
    /// 3. if nothing blocks, take the full step; if every `mu >= 0` this is
    ///    the projection (KKT); otherwise drop the row with the most negative
    ///    multiplier.
    ///
    /// At the end the active rows are put exactly on their boundaries by one
    /// minimum-norm correction, and the result is accepted only if
    /// [`InputConstraints::is_feasible`] holds.
    pub(crate) fn project_primal(
        &self,
        v: &[T; NU],
        start: &[T; NU],
        u: &mut [T; NU],
    ) -> Projection {
        let failed = |iterations| Projection {
            outcome: ProjectionOutcome::Failed,
            iterations,
        };
        *u = *start;
        if !all_finite(v) || !self.is_feasible(start) {
            return failed(0);
        }
        if self.contains_strictly(v) {
            *u = *v;
            return Projection {
                outcome: ProjectionOutcome::Inside,
                iterations: 0,
            };
        }

        // Rows scaled to unit max-norm, so that the tolerances below are
        // relative; rows of zeros are dropped (0 <= h_i holds, as `start` is
        // feasible).
        let mut g = [[T::ZERO; NU]; NC];
        let mut h = [T::ZERO; NC];
        let mut live = [false; NC];
        for ((row, hi), ((gn, hn), l)) in self
            .g
            .iter()
            .zip(self.h.iter())
            .zip(g.iter_mut().zip(h.iter_mut()).zip(live.iter_mut()))
        {
            if !all_finite(row) || !hi.is_finite() {
                return failed(0);
            }
            let s = norm_inf(row);
            if s > T::ZERO {
                for (a, b) in gn.iter_mut().zip(row.iter()) {
                    *a = *b / s;
                }
                *hn = *hi / s;
                *l = true;
            }
        }

        let scale = T::ONE + norm_inf(v).max_of(norm_inf(start));
        let eps = T::EPSILON;
        let p_zero = T::from_f32(8.0) * eps * scale;
        let mu_tol = T::from_f32(16.0) * eps * scale;
        let dir_tol = T::from_f32(4.0) * T::from_f32(NU as f32) * eps;

        let mut ws = PrimalSet::<NU> {
            idx: [0; NU],
            len: 0,
        };
        let mut x = *start;
        let mut iterations = 0;
        let mut converged = false;
        while iterations < Self::MAX_ITERATIONS {
            iterations += 1;
            let Some(f) = Factor::new(&g, &ws) else {
                return failed(iterations);
            };
            let mut d = [T::ZERO; NU];
            for ((di, vi), xi) in d.iter_mut().zip(v.iter()).zip(x.iter()) {
                *di = *vi - *xi;
            }
            let (mut p, mu) = f.split(&d);
            if ws.len >= NU {
                p = [T::ZERO; NU]; // G_W is square and regular: nowhere to move
            }
            let moving = norm_inf(&p) > p_zero;

            let mut alpha = T::ONE;
            let mut block = None;
            if moving {
                let p1 = p.iter().fold(T::ZERO, |a, b| a + b.abs());
                for (i, ((gi, hi), l)) in g.iter().zip(h.iter()).zip(live.iter()).enumerate() {
                    if !*l || ws.contains(i) {
                        continue;
                    }
                    let gp = dot(gi, &p);
                    if gp > dir_tol * p1 {
                        let slack = (*hi - dot(gi, &x)).max_of(T::ZERO);
                        let a = slack / gp;
                        if a < alpha {
                            alpha = a;
                            block = Some(i);
                        }
                    }
                }
            }
            if !all_finite(&p) || !alpha.is_finite() {
                return failed(iterations);
            }
            if moving {
                for (xi, pi) in x.iter_mut().zip(p.iter()) {
                    *xi += alpha * *pi;
                }
            }
            if let Some(i) = block {
                ws.push(i);
                continue;
            }
            // Full step: x minimizes the distance on the face W.
            let mut worst = None;
            let mut worst_mu = -mu_tol;
            for (k, m) in mu.iter().enumerate().take(ws.len) {
                if *m < worst_mu {
                    worst_mu = *m;
                    worst = Some(k);
                }
            }
            match worst {
                Some(k) => ws.remove(k),
                None => {
                    converged = true;
                    break;
                }
            }
        }

        // Put the active rows exactly on their boundaries. At a degenerate
        // vertex the correction can push a tight row outside the working set
        // past the tolerance; then the uncorrected iterate is kept if it passes.
        let mut polished = x;
        if let Some(f) = Factor::new(&g, &ws) {
            let mut res = [T::ZERO; NU];
            for (r, &i) in res.iter_mut().zip(ws.rows().iter()) {
                if let (Some(gi), Some(hi)) = (g.get(i), h.get(i)) {
                    *r = dot(gi, &x) - *hi;
                }
            }
            let delta = f.min_norm(&res);
            for (xi, di) in polished.iter_mut().zip(delta.iter()) {
                *xi -= *di;
            }
        }
        if self.is_feasible(&polished) {
            x = polished;
        } else if !self.is_feasible(&x) {
            return failed(iterations);
        }
        *u = x;
        Projection {
            outcome: if converged {
                ProjectionOutcome::Projected
            } else {
                ProjectionOutcome::IterationLimit
            },
            iterations,
        }
    }
}

// Test code: indexing and panics are how a failed check reports.
#[cfg(test)]
#[allow(clippy::indexing_slicing, clippy::panic)]
mod tests;
