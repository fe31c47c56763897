//! The condensed MPC with input limits, solved on the target by a
//! fixed-iteration Douglas-Rachford (ADMM) splitting.
//!
//! # The problem
//! The generator condenses the MPC at one operating point (see
//! `gainsched_codegen::design::mpc`) into a QP over the input deviations
//! `U = [du_0; ...; du_{N-1}]` (`NV = N NU` entries):
//!
//! ```text
//! minimize 1/2 U' H U + q' U   subject to   du_k in S (every stage k),   q = F (x - x_ref),
//! ```
//!
//! where `S = {du : G du <= h - G u_trim}` is the input polytope around the
//! trim. The tables hold it after an exact diagonal change of variables,
//! `du = D v` per input (`D` = [`Mpc::input_scale`], the same at every
//! stage); the scaled problem has the same solution.
//!
//! # The iteration (the split is on the inputs themselves)
//! With `P` the Euclidean projection onto `S` (in `v`) of every stage, and
//! `M = rho (H + rho I)^-1`, `w = -(H + rho I)^-1 F dx` precomputed:
//!
//! ```text
//! t^ = t + beta (t - t_prev)          momentum
//! z  = P(t^)                          stage by stage
//! v~ = M (2 z - t^) + w               = argmin 1/2 v'Hv + q'v + rho/2 |v - (2z - t^)|^2
//! t_prev = t,   t = t^ + alpha (v~ - z)
//! ```
//!
//! A fixed point has `v~ = z` and `H z + q + rho (t - z) = 0` with
//! `rho (t - z)` in the normal cone of the limits at `z`: exactly the KKT
//! conditions of the QP above. `rho`, `alpha` and `beta` only shape the path;
//! nothing is added to the cost, unlike schemes that put `rho` into the
//! weights and then converge to a different problem. The answer is
//! `u = u_trim + D P(t_0)`.
//!
//! # Cold and warm starts
//! Cold: `t = z0 + b0 (v_u - z0)` (computed as `v_u + (b0 - 1)(v_u - z0)`) with `v_u` the unconstrained optimum and
//! `z0 = P(v_u)` (`b0` = [`AdmmSettings::start`]; exact at once when no limit
//! binds). Warm: the previous `t` shifted by one stage (the last repeated).
//!
//! # Storage order and blocks
//! The tables and the workspace hold the variables input-major: entry
//! `j N + k` is input `j` at stage `k` (the rows of [`Mpc::state_gain`] and
//! [`Mpc::unconstrained_gain`] likewise). Inputs that `M` does not couple
//! form separate diagonal blocks ([`Mpc::input_blocks`]): at a hover point
//! the RoboFly's three inputs are three blocks of `N x N`, a third of the
//! products of a full `M` (the others are exact zeros, so leaving them out
//! changes nothing but the order of the additions).
//!
//! # Cost and determinism
//! Every call runs exactly [`AdmmSettings::iterations`] iterations in a fixed
//! order: per iteration `sum_b (n_b N)^2` multiply-adds (`n_b` inputs in
//! block `b`; `NV^2` for a single block), `4 NV` element operations and
//! `N` stage projections; `2 NV NX` multiply-adds once per call. With
//! [`Mpc::coupled`] (the generator recognized the limits as lower bounds plus
//! one coupled row, as the RoboFly's are) a stage projection is the
//! closed form of [`CoupledBox`], `(2^NU - 1) NU + 3 NU` operations without
//! a data-dependent branch; otherwise it is the exact active-set projection
//! ([`InputConstraints::project`], at most `3 (NC + NU) + 4` steps of
//! `O(NC NU^2)`), whose cost depends on how many rows are active.
//!
//! # The guarantee
//! The returned first input `u = u_trim + D P(t_0)` is passed through the
//! exact projection onto `G u <= h` ([`InputConstraints::project`]), so it
//! satisfies the limits (up to the crate's `f32` feasibility tolerance)
//! whatever the iteration count. A NaN or infinite state or reference, or an
//! iteration that overflows, gives the trim input, [`Status::FALLBACK`] and
//! [`Status::NON_FINITE_STATE`], and resets the warm start.

use crate::constraints::InputConstraints;
use crate::coupled::CoupledBox;
use crate::projection::ProjectionOutcome;
use crate::scalar::{all_finite, Scalar};
use crate::status::Status;
use crate::FORMAT_VERSION;

/// The splitting's parameters, chosen by the generator (`auto`: by comparing
/// with an interior-point solution on sampled initial states) or given in
/// the spec.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdmmSettings<T> {
    /// The penalty `rho > 0` that [`Mpc::kkt_inverse`] and
    /// [`Mpc::state_gain`] were built with (scaled coordinates);
    /// informational, the loop does not read it.
    pub rho: T,
    /// Relaxation `alpha` in `(0, 2)`; `1` is plain Douglas-Rachford.
    pub alpha: T,
    /// Momentum `beta >= 0` on the split variable.
    pub momentum: T,
    /// Cold-start blend `b0 >= 0`: `t = z0 + b0 (v_u - z0)`.
    pub start: T,
    /// Iterations per call, always all of them (no early exit).
    pub iterations: u32,
}

/// A condensed MPC at one operating point, with its tables. Generated code
/// holds one as a `static` (lifetime `'static`); host tools build one over
/// their own buffers.
///
/// Dimensions: `NX` states, `NU` inputs, `NC` constraint rows per stage; the
/// horizon `N` is [`Mpc::horizon`], so the QP has `NV = N NU` variables.
#[derive(Clone, Copy, Debug)]
pub struct Mpc<'a, T, const NX: usize, const NU: usize, const NC: usize> {
    /// Must equal [`FORMAT_VERSION`]; otherwise every call reports
    /// [`Status::INVALID_TABLE`].
    pub format_version: u32,
    /// Horizon `N` (stages), at least 1.
    pub horizon: usize,
    /// The trim state of the operating point (state units); the model was
    /// linearized there. Informational: the reference is an argument of
    /// [`Mpc::solve`].
    pub x_trim: [T; NX],
    /// The trim input of the operating point (input units); satisfies
    /// `constraints`.
    pub u_trim: [T; NU],
    /// The input limits `G u <= h` in absolute input units; every stage's
    /// input must satisfy them, and the returned input is projected onto them.
    pub constraints: InputConstraints<T, NU, NC>,
    /// `D`: input deviation per unit of the scaled variable, `du = D v`.
    pub input_scale: [T; NU],
    /// The limits in the scaled variable: rows `E G D`, bounds
    /// `E (h - G u_trim)` (row `i` scaled by `E_i > 0`; all bounds `>= 0`: the
    /// trim is feasible). The stage projection when `coupled` is `None`.
    pub scaled_limits: InputConstraints<T, NU, NC>,
    /// The same set in the closed form of [`CoupledBox`], when the generator
    /// recognized it (and checked it against `scaled_limits`).
    pub coupled: Option<CoupledBox<'a, T, NU>>,
    /// The inputs in each diagonal block of `M`, in input order (they sum to
    /// `NU`, none is 0): block `b` couples its `n_b` consecutive inputs at
    /// every stage, and `M` has no entry between blocks.
    pub input_blocks: &'a [u8],
    /// `M = rho (H + rho I)^-1` in the scaled coordinates, input-major: its
    /// diagonal blocks one after another, block `b` (side `s = n_b N`) as
    /// panels of four rows (the last one the remaining `s mod 4`), each
    /// panel column by column (`s^2` entries per block).
    pub kkt_inverse: &'a [T],
    /// `-(H + rho I)^-1 F`, `NV x NX`, row-major, rows input-major:
    /// `w = state_gain (x - x_ref)`.
    pub state_gain: &'a [T],
    /// `-H^-1 F`, `NV x NX`, row-major, rows input-major: the unconstrained
    /// optimum `v_u = unconstrained_gain (x - x_ref)`, where a cold start
    /// begins.
    pub unconstrained_gain: &'a [T],
    /// The parameters.
    pub settings: AdmmSettings<T>,
}

/// Receives `(k, du0)` after iteration `k` of [`Mpc::solve_observed`].
pub type Observer<'o, T, const NU: usize> = &'o mut dyn FnMut(u32, &[T; NU]);

/// Outcome of one [`Mpc::solve`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MpcSolve {
    /// What happened (see [`Mpc::solve`]).
    pub status: Status,
    /// Iterations run: [`AdmmSettings::iterations`], or 0 when the solver
    /// did not run (fallback before the loop, invalid tables).
    pub iterations: u32,
}

/// The mutable parts of a workspace, borrowed for one call; every slice has
/// `NV` entries.
#[derive(Debug)]
pub struct AdmmParts<'w, T> {
    /// The split variable `t` (the warm start carries it over).
    pub t: &'w mut [T],
    /// Its previous value (momentum).
    pub t_prev: &'w mut [T],
    /// Scratch: the projections `z`.
    pub z: &'w mut [T],
    /// Scratch: `t^`, then `2 z - t^`.
    pub r: &'w mut [T],
    /// Scratch: the primal step `v~`.
    pub vt: &'w mut [T],
    /// Scratch: the constant term `w`.
    pub w: &'w mut [T],
    /// `true` when `t` holds the previous call's solution.
    pub warm: &'w mut bool,
}

/// Memory for [`Mpc::solve`], owned by the caller: [`AdmmWorkspace`] on the
/// target; host tools implement it over their own buffers.
pub trait AdmmMemory<T> {
    /// Borrows the parts for one call.
    fn parts(&mut self) -> AdmmParts<'_, T>;
}

/// Fixed-size memory for `NV = N NU` variables (generated modules define the
/// matching type alias). Keep one per controller and pass it to every call:
/// it carries the warm start.
#[derive(Clone, Debug)]
pub struct AdmmWorkspace<T, const NV: usize> {
    t: [T; NV],
    t_prev: [T; NV],
    z: [T; NV],
    r: [T; NV],
    vt: [T; NV],
    w: [T; NV],
    warm: bool,
}

impl<T: Scalar, const NV: usize> AdmmWorkspace<T, NV> {
    /// A cold workspace.
    #[must_use]
    pub const fn new() -> Self {
        Self {
            t: [T::ZERO; NV],
            t_prev: [T::ZERO; NV],
            z: [T::ZERO; NV],
            r: [T::ZERO; NV],
            vt: [T::ZERO; NV],
            w: [T::ZERO; NV],
            warm: false,
        }
    }

    /// Forgets the warm start: the next call starts cold.
    pub fn reset(&mut self) {
        self.warm = false;
    }
}

impl<T: Scalar, const NV: usize> Default for AdmmWorkspace<T, NV> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Scalar, const NV: usize> AdmmMemory<T> for AdmmWorkspace<T, NV> {
    fn parts(&mut self) -> AdmmParts<'_, T> {
        AdmmParts {
            t: &mut self.t,
            t_prev: &mut self.t_prev,
            z: &mut self.z,
            r: &mut self.r,
            vt: &mut self.vt,
            w: &mut self.w,
            warm: &mut self.warm,
        }
    }
}

impl<T, const NX: usize, const NU: usize, const NC: usize> Mpc<'_, T, NX, NU, NC> {
    /// `(NV, NZ)` = `(N NU, N NC)`, or `None` when the horizon is 0 or the
    /// products overflow.
    #[must_use]
    pub const fn dims(&self) -> Option<(usize, usize)> {
        if self.horizon == 0 {
            return None;
        }
        match (self.horizon.checked_mul(NU), self.horizon.checked_mul(NC)) {
            (Some(nv), Some(nz)) => Some((nv, nz)),
            _ => None,
        }
    }

    /// `true` when the format version matches, `NX`, `NU`, `NC` are all
    /// positive (an MPC without limits is the LQR) and the table lengths fit
    /// the horizon: the blocks of `input_blocks` cover the `NU` inputs,
    /// `kkt_inverse` holds their squares, the two gains are `NV x NX`. A
    /// `const fn`, so generated code asserts it at compile time.
    #[must_use]
    pub const fn layout_ok(&self) -> bool {
        if self.format_version != FORMAT_VERSION || NU == 0 || NX == 0 || NC == 0 || NU > 16 {
            return false;
        }
        let Some((nv, _)) = self.dims() else {
            return false;
        };
        // NV^2 fits: every n_b N <= NV, so neither a block's square nor the
        // sum of the squares (at most NV^2) below can overflow
        let (Some(_), Some(f)) = (nv.checked_mul(nv), nv.checked_mul(NX)) else {
            return false;
        };
        let (mut inputs, mut entries) = (0usize, 0usize);
        let mut rest = self.input_blocks;
        while let [n_b, tail @ ..] = rest {
            let n_b = *n_b as usize;
            if n_b == 0 || inputs + n_b > NU {
                return false;
            }
            inputs += n_b;
            let side = n_b * self.horizon;
            entries += side * side;
            rest = tail;
        }
        inputs == NU
            && self.kkt_inverse.len() == entries
            && self.state_gain.len() == f
            && self.unconstrained_gain.len() == f
    }
}

impl<T: Scalar, const NX: usize, const NU: usize, const NC: usize> Mpc<'_, T, NX, NU, NC> {
    /// The MPC's first input for state `x` and reference `x_ref` (state
    /// units), written into `u` (input units), warm-started from `mem`'s
    /// previous solution shifted by one stage.
    ///
    /// Never panics and never allocates. Unless [`Status::INVALID_TABLE`] is
    /// returned, `u` is finite and passes [`InputConstraints::is_feasible`]:
    /// - normal case: `u` is the projection onto `G u <= h` of
    ///   `u_trim + D P(t_0)` after [`AdmmSettings::iterations`] iterations;
    ///   [`Status::LIMITED`] when a first-stage limit is active (`P` moved
    ///   `t_0`, or the final projection moved the input), with
    ///   [`Status::INEXACT`] if a projection hit its step limit;
    /// - NaN/inf in `x` or `x_ref`, or an overflow anywhere: `u = u_trim`,
    ///   [`Status::NON_FINITE_STATE`] and [`Status::FALLBACK`]; the warm
    ///   start is dropped;
    /// - projection failure (rounding trouble near the largest floats):
    ///   `u = u_trim`, [`Status::FALLBACK`];
    /// - tables or memory of the wrong size (see [`Mpc::layout_ok`]), or a
    ///   trim outside the limits: [`Status::INVALID_TABLE`], `u = u_trim`
    ///   (zeros if that is infeasible).
    pub fn solve<W: AdmmMemory<T> + ?Sized>(
        &self,
        x: &[T; NX],
        x_ref: &[T; NX],
        mem: &mut W,
        u: &mut [T; NU],
    ) -> MpcSolve {
        self.solve_observed(x, x_ref, mem, u, None)
    }

    /// [`Mpc::solve`], calling `observe(k, du0)` after every iteration `k`
    /// (1-based) with the first input deviation `du0 = D P(t_0)` that the
    /// call would return (before the final projection) if it stopped there.
    /// For tuning and diagnostics on the host; [`Mpc::solve`] passes `None`.
    pub fn solve_observed<W: AdmmMemory<T> + ?Sized>(
        &self,
        x: &[T; NX],
        x_ref: &[T; NX],
        mem: &mut W,
        u: &mut [T; NU],
        mut observe: Option<Observer<'_, T, NU>>,
    ) -> MpcSolve {
        let invalid = |u: &mut [T; NU]| {
            *u = if self.constraints.is_feasible(&self.u_trim) {
                self.u_trim
            } else {
                [T::ZERO; NU]
            };
            MpcSolve {
                status: Status::INVALID_TABLE,
                iterations: 0,
            }
        };
        let p = mem.parts();
        let Some((nv, _)) = self.dims() else {
            return invalid(u);
        };
        let sizes_ok = self.layout_ok()
            && [&*p.t, &*p.t_prev, &*p.z, &*p.r, &*p.vt, &*p.w]
                .iter()
                .all(|s| s.len() == nv);
        if !sizes_ok || !self.constraints.is_feasible(&self.u_trim) {
            return invalid(u);
        }
        let fallback = |u: &mut [T; NU], warm: &mut bool, status: Status, iterations: u32| {
            *u = self.u_trim;
            *warm = false;
            MpcSolve {
                status: status | Status::FALLBACK,
                iterations,
            }
        };

        // dx, the constant term w and (cold) the unconstrained optimum.
        let mut dx = [T::ZERO; NX];
        for ((d, xi), ri) in dx.iter_mut().zip(x.iter()).zip(x_ref.iter()) {
            *d = *xi - *ri;
        }
        if !(all_finite(x) && all_finite(x_ref) && all_finite(&dx)) {
            return fallback(u, p.warm, Status::NON_FINITE_STATE, 0);
        }
        mat_vec(self.state_gain, &dx, p.w);
        if !all_finite(p.w) {
            return fallback(u, p.warm, Status::NON_FINITE_STATE, 0);
        }
        let s = &self.settings;
        let mut inexact = false;
        if *p.warm {
            shift_stages(p.t, self.horizon);
        } else {
            // t = z0 + b0 (v_u - z0) with z0 = P(v_u), written as
            // v_u + (b0 - 1)(v_u - z0): exactly v_u where no limit binds
            mat_vec(self.unconstrained_gain, &dx, p.vt);
            inexact |= self.project_stages(p.vt, p.z).1;
            let b1 = s.start - T::ONE;
            for ((ti, vi), zi) in p.t.iter_mut().zip(p.vt.iter()).zip(p.z.iter()) {
                *ti = *vi + b1 * (*vi - *zi);
            }
        }
        p.t_prev.copy_from_slice(p.t);

        for k in 1..=s.iterations {
            // t^ = t + beta (t - t_prev), into r
            for ((ri, ti), pi) in p.r.iter_mut().zip(p.t.iter()).zip(p.t_prev.iter()) {
                *ri = *ti + s.momentum * (*ti - *pi);
            }
            inexact |= self.project_stages(p.r, p.z).1;
            // r = 2 z - t^ (t^ is kept in t_prev's place below)
            for ((ri, zi), pi) in p.r.iter_mut().zip(p.z.iter()).zip(p.t_prev.iter_mut()) {
                let th = *ri;
                *ri = (*zi + *zi) - th;
                *pi = th;
            }
            // v~ = M r + w, block by block
            self.kkt_product(p.r, p.w, p.vt);
            // t_prev = t, t = t^ + alpha (v~ - z)
            for (((ti, pi), vi), zi) in
                p.t.iter_mut()
                    .zip(p.t_prev.iter_mut())
                    .zip(p.vt.iter())
                    .zip(p.z.iter())
            {
                let th = *pi;
                *pi = *ti;
                *ti = th + s.alpha * (*vi - *zi);
            }
            if let Some(f) = observe.as_mut() {
                let (du0, _, _) = self.first_input(p.t);
                f(k, &du0);
            }
        }

        let (du0, moved, proj_inexact) = self.first_input(p.t);
        let mut candidate = self.u_trim;
        for (ci, di) in candidate.iter_mut().zip(du0.iter()) {
            *ci += *di;
        }
        if !(all_finite(&candidate) && all_finite(p.t) && all_finite(p.t_prev)) {
            return fallback(u, p.warm, Status::NON_FINITE_STATE, s.iterations);
        }
        *p.warm = true;

        let mut status = Status::EMPTY;
        if moved {
            status |= Status::LIMITED;
        }
        if inexact || proj_inexact {
            status |= Status::INEXACT;
        }
        match self
            .constraints
            .project(&candidate, &self.u_trim, u)
            .outcome
        {
            ProjectionOutcome::Inside => {}
            ProjectionOutcome::Projected => status |= Status::LIMITED,
            ProjectionOutcome::IterationLimit => status |= Status::LIMITED | Status::INEXACT,
            ProjectionOutcome::Failed => {
                *u = self.u_trim;
                status |= Status::FALLBACK;
            }
        }
        MpcSolve {
            status,
            iterations: s.iterations,
        }
    }

    /// The predicted input of stage `k` (`u_trim + D P(t_k)`, input units,
    /// not projected onto `G u <= h` again) from the last solution in `mem`;
    /// `None` when `k` is past the horizon or `mem` holds no solution.
    pub fn predicted_input<W: AdmmMemory<T> + ?Sized>(
        &self,
        mem: &mut W,
        k: usize,
    ) -> Option<[T; NU]> {
        let p = mem.parts();
        if !*p.warm || k >= self.horizon {
            return None;
        }
        let t_k = self.stage(p.t, k)?;
        let (z, _, _) = self.project_stage(&t_k);
        let mut out = self.u_trim;
        for ((o, zj), dj) in out.iter_mut().zip(z.iter()).zip(self.input_scale.iter()) {
            *o += *dj * *zj;
        }
        Some(out)
    }

    /// `P` of one stage: the projection, whether it moved the point, and
    /// whether the active-set method hit its step limit (a non-finite input
    /// gives a non-finite output).
    fn project_stage(&self, v: &[T; NU]) -> ([T; NU], bool, bool) {
        let mut z = [T::ZERO; NU];
        if let Some(c) = &self.coupled {
            let moved = c.project(v, &mut z);
            return (z, moved, false);
        }
        if !all_finite(v) {
            return (*v, false, false);
        }
        match self
            .scaled_limits
            .project(v, &[T::ZERO; NU], &mut z)
            .outcome
        {
            ProjectionOutcome::Inside => (z, false, false),
            ProjectionOutcome::Projected => (z, true, false),
            ProjectionOutcome::IterationLimit => (z, true, true),
            // rounding trouble: the trim (feasible), flagged as inexact
            ProjectionOutcome::Failed => ([T::ZERO; NU], true, true),
        }
    }

    /// `P` of every stage of `v` into `z` (input-major); (any moved, any
    /// inexact).
    fn project_stages(&self, v: &[T], z: &mut [T]) -> (bool, bool) {
        let n = self.horizon;
        if let Some(c) = &self.coupled {
            return (c.project_stages(v, z, n), false);
        }
        let (mut moved, mut inexact) = (false, false);
        for k in 0..n {
            let Some(v_k) = self.stage(v, k) else {
                continue;
            };
            let (p, m, i) = self.project_stage(&v_k);
            for (j, pj) in p.iter().enumerate() {
                if let Some(zj) = z.get_mut(j * n + k) {
                    *zj = *pj;
                }
            }
            moved |= m;
            inexact |= i;
        }
        (moved, inexact)
    }

    /// Stage `k` of the input-major `v` (`None` past the horizon or the
    /// end of `v`).
    fn stage(&self, v: &[T], k: usize) -> Option<[T; NU]> {
        if k >= self.horizon {
            return None;
        }
        let mut out = [T::ZERO; NU];
        for (j, o) in out.iter_mut().enumerate() {
            *o = *v.get(j.checked_mul(self.horizon)?.checked_add(k)?)?;
        }
        Some(out)
    }

    /// `vt = M r + w` over the diagonal blocks of `M` (the layout was
    /// checked: a block that does not fit ends the product).
    fn kkt_product(&self, r: &[T], w: &[T], vt: &mut [T]) {
        let mut m = self.kkt_inverse;
        let mut at = 0usize;
        for n_b in self.input_blocks {
            let side = usize::from(*n_b) * self.horizon;
            let (Some(end), Some(area)) = (at.checked_add(side), side.checked_mul(side)) else {
                return;
            };
            let (Some((block, rest)), Some(rb), Some(wb), Some(vb)) = (
                m.split_at_checked(area),
                r.get(at..end),
                w.get(at..end),
                vt.get_mut(at..end),
            ) else {
                return;
            };
            panel_product(block, rb, wb, vb);
            (m, at) = (rest, end);
        }
    }

    /// `D P(t_0)`, whether `P` moved `t_0`, whether it was inexact.
    fn first_input(&self, t: &[T]) -> ([T; NU], bool, bool) {
        let Some(t0) = self.stage(t, 0) else {
            return ([T::ZERO; NU], false, false);
        };
        let (z, moved, inexact) = self.project_stage(&t0);
        let mut du = [T::ZERO; NU];
        for ((d, zj), dj) in du.iter_mut().zip(z.iter()).zip(self.input_scale.iter()) {
            *d = *dj * *zj;
        }
        (du, moved, inexact)
    }
}

/// `out = g x` for `g` row-major with `x.len()` columns (rows past
/// `out.len()` ignored).
fn mat_vec<T: Scalar>(g: &[T], x: &[T], out: &mut [T]) {
    if x.is_empty() {
        return;
    }
    for (o, row) in out.iter_mut().zip(g.chunks_exact(x.len())) {
        let mut acc = T::ZERO;
        for (a, b) in row.iter().zip(x.iter()) {
            acc += *a * *b;
        }
        *o = acc;
    }
}

/// Rows per panel of [`Mpc::kkt_inverse`]'s blocks.
const PANEL: usize = 4;

/// `vt = w + B r` for one square block `B` of side `s = r.len()`, stored in
/// panels of [`PANEL`] rows (the last one the remaining `s mod PANEL` rows),
/// each panel column by column: row `i` is `w_i + (sum_c B_ic r_c)`, the sum
/// taken in column order from zero. Four rows advance together, so one
/// load of `r_c` serves four multiply-adds and the four running sums stay in
/// registers (or one vector register); every row gets the same operations
/// in the same order on every target, so the same bits.
///
/// Not inlined on bare-metal targets (`target_os = "none"`): with the
/// tables' sizes known (a `static` under LTO) the loops of every block were
/// unrolled in full there: 8 KB more flash on the Cortex-M4F, and the
/// firmware image no longer fit its 64 KB. On the host, inlining saves 18 %
/// of the instructions of an MPC solve (callgrind, RoboFly at N = 10).
/// Inlining changes no operation, so no bit of the result.
#[cfg_attr(target_os = "none", inline(never))]
fn panel_product<T: Scalar>(block: &[T], r: &[T], w: &[T], vt: &mut [T]) {
    let side = r.len();
    let mut rest = block;
    let mut row = 0;
    while row < side {
        let k = PANEL.min(side - row);
        let (Some((panel, tail)), Some(out), Some(w_p)) = (
            rest.split_at_checked(k * side),
            vt.get_mut(row..row + k),
            w.get(row..row + k),
        ) else {
            return;
        };
        let mut acc = [T::ZERO; PANEL];
        if k == PANEL {
            for (col, rc) in panel.chunks_exact(PANEL).zip(r) {
                for (a, m) in acc.iter_mut().zip(col) {
                    *a += *m * *rc;
                }
            }
        } else {
            for (col, rc) in panel.chunks_exact(k).zip(r) {
                for (a, m) in acc.iter_mut().zip(col) {
                    *a += *m * *rc;
                }
            }
        }
        for ((o, wi), a) in out.iter_mut().zip(w_p).zip(acc) {
            *o = *wi + a;
        }
        rest = tail;
        row += k;
    }
}

/// Shifts the input-major `a` (`n` stages per input) left by one stage; the
/// last stage keeps its values (the tail of the previous plan is the best
/// guess for the new one).
fn shift_stages<T: Copy>(a: &mut [T], n: usize) {
    if n < 2 {
        return;
    }
    for input in a.chunks_exact_mut(n) {
        input.copy_within(1.., 0);
    }
}

// Test code: indexing and panics are how a failed check reports.
#[cfg(test)]
#[allow(clippy::indexing_slicing, clippy::panic)]
mod tests {
    use super::*;

    /// Reference: the matrix-vector product written out, with the panel
    /// layout of the docs (small integers, so exact in any order), for
    /// sides with and without a short last panel.
    #[test]
    fn the_panel_product_is_the_matrix_product() {
        for side in [1usize, 3, 4, 5, 8, 10] {
            let b = |i: usize, c: usize| (i * 7 + c * 3) as f64 % 11.0 - 5.0;
            let mut block = [0.0f64; 100];
            let mut at = 0;
            let mut p0 = 0;
            while p0 < side {
                let k = PANEL.min(side - p0);
                for c in 0..side {
                    for q in 0..k {
                        block[at] = b(p0 + q, c);
                        at += 1;
                    }
                }
                p0 += k;
            }
            let r: [f64; 10] = core::array::from_fn(|c| c as f64 - 4.0);
            let w: [f64; 10] = core::array::from_fn(|i| 0.5 * i as f64);
            let mut vt = [f64::NAN; 10];
            panel_product(&block[..at], &r[..side], &w[..side], &mut vt[..side]);
            for i in 0..side {
                let want = w[i] + (0..side).map(|c| b(i, c) * r[c]).sum::<f64>();
                assert_eq!(vt[i], want, "side {side}, row {i}");
            }
            if side == 10 {
                // a block holding only its first panel: the rows of the
                // missing panels are left alone
                let mut short = [f64::NAN; 10];
                panel_product(&block[..4 * side], &r, &w, &mut short);
                assert_eq!(short[..4], vt[..4]);
                assert!(short[4..].iter().all(|x| x.is_nan()));
            }
        }
    }

    #[test]
    fn shift_moves_stages_and_keeps_the_last() {
        // two inputs, three stages, input-major
        let mut a = [1, 2, 3, 4, 5, 6];
        shift_stages(&mut a, 3);
        assert_eq!(a, [2, 3, 3, 5, 6, 6]);
        let mut b = [1, 2];
        shift_stages(&mut b, 1);
        assert_eq!(b, [1, 2]);
        shift_stages(&mut b, 0);
        assert_eq!(b, [1, 2]);
    }
}
