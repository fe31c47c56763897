//! Exact Euclidean projection onto `{u : G u <= h}` by a primal active-set
//! method started from a feasible point.
//!
//! The problem is `min |u - v|^2 subject to G u <= h` for small `NU` and `NC`.
//! Starting from a feasible `start` (the trim input), every iterate stays
//! feasible, and the distance to `v` never increases; so when the iteration
//! limit is reached the last iterate is still a safe answer. One iteration:
//!
//! 1. with the working set `W` of active rows (linearly independent, at most
//!    `NU`), split `d = v - u` into its part `p` in the null space of `G_W`
//!    and the multipliers `mu` of the rest (Gram-Schmidt, done twice, on the
//!    normalized rows of `G_W`; no square root is needed);
//! 2. ratio test along `p`: the first row outside `W` that `u + alpha p`
//!    would cross (smallest index on ties) blocks; step to it and add it;
//! 3. if nothing blocks, take the full step (now `u` minimizes the distance
//!    on the face `W`); if every `mu >= 0` this is the projection (KKT);
//!    otherwise drop the row with the most negative multiplier.
//!
//! At the end the active rows are put exactly on their boundaries by one
//! minimum-norm correction, and the result is accepted only if
//! [`InputConstraints::is_feasible`] holds.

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
    /// The iteration limit was reached (degenerate data): `u` satisfies the
    /// constraints and is no farther from `v` than `start`, but is not the
    /// projection.
    IterationLimit,
    /// No answer: `v` is not finite, `start` is not feasible, a constraint
    /// row is not finite or empty with a negative bound, or rounding broke the
    /// method (typically for `|v|` near the largest finite value). `u = start`.
    Failed,
}

/// What [`InputConstraints::project`] did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Projection {
    /// How it ended.
    pub outcome: ProjectionOutcome,
    /// Active-set iterations used (0 for [`ProjectionOutcome::Inside`]).
    pub iterations: usize,
}

/// The working set: indices of the active rows, in the order they were added.
struct WorkingSet<const NU: usize> {
    idx: [usize; NU],
    len: usize,
}

impl<const NU: usize> WorkingSet<NU> {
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
                tail.rotate_left(1);
            }
            self.len -= 1;
        }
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
    fn new<const NC: usize>(g: &[[T; NU]; NC], ws: &WorkingSet<NU>) -> Option<Self> {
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

impl<T: Scalar, const NU: usize, const NC: usize> InputConstraints<T, NU, NC> {
    /// Iteration limit of [`InputConstraints::project`]: `3 (NC + NU) + 4`.
    ///
    /// Each iteration adds a row (a blocking step) or ends on a face (then
    /// stops or drops a row). Steps of positive length strictly decrease the
    /// distance to `v`, so a working set is never revisited after one; only a
    /// run of zero-length steps at a degenerate vertex could cycle (never
    /// seen in the tests), and the limit bounds that too. Active-set methods
    /// have no polynomial bound in general, and `NC + NU` is not one: started
    /// at a vertex where most rows
    /// are tight, zero-length steps add and drop rows (the tests' degenerate
    /// random polytopes reach 33 iterations for `NU = 6, NC = 16`, i.e.
    /// `1.5 (NC + NU)`, against a limit of 70). From an interior start, as the
    /// trim input of [`crate::Schedule::control`] is, the RoboFly polytope
    /// needs at most 6-7. Reaching the limit is reported
    /// ([`ProjectionOutcome::IterationLimit`]), with a feasible `u`.
    pub const MAX_ITERATIONS: usize = 3 * (NC + NU) + 4;

    /// Writes into `u` the Euclidean projection of `v` onto `{u : G u <= h}`,
    /// starting from the feasible point `start` (see the module docs).
    ///
    /// Deterministic, allocation-free, at most [`Self::MAX_ITERATIONS`]
    /// iterations of `O(NU^2 (NU + NC))` flops. Unless the outcome is
    /// [`ProjectionOutcome::Failed`] (then `u = start`), `u` passes
    /// [`InputConstraints::is_feasible`].
    pub fn project(&self, v: &[T; NU], start: &[T; NU], u: &mut [T; NU]) -> Projection {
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

        let mut ws = WorkingSet::<NU> {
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
