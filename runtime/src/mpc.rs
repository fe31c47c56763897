//! The condensed MPC with input limits, solved on the target by ADMM with a
//! fixed iteration count.
//!
//! # The problem
//! The generator condenses the MPC at one operating point (see
//! `gainsched_codegen::design::mpc`) into a QP over the input deviations
//! `U = [du_0; ...; du_{N-1}]` (`NV = N NU` entries):
//!
//! ```text
//! minimize 1/2 U' H U + q' U   subject to   C U <= b,     q = F (x - x_ref),
//! ```
//!
//! where every stage carries the same `NC` rows `G du_k <= h - G u_trim`
//! (boxes are rows too). The tables hold it after an exact diagonal change of
//! variables, `du = D v` per input (`D` = [`Mpc::input_scale`], the same at
//! every stage) and a positive scaling of each row, so that one `rho` suits
//! all rows; the scaled problem has the same solution.
//!
//! # The iteration (OSQP's splitting, `rho` used once)
//! With `z = C v` split off and `y` its scaled multiplier, one iteration is
//!
//! ```text
//! v~ = M (sigma v + C'(rho z - y)) + w,       M = (H + sigma I + rho C'C)^-1,  w = -M F dx
//! z~ = alpha C v~ + (1 - alpha) z
//! v  = alpha v~ + (1 - alpha) v
//! z+ = min(z~ + y / rho, b)
//! y  = y + rho (z~ - z+) = rho (z~ + y / rho - z+),   z = z+
//! ```
//!
//! Its fixed points are exactly the KKT points of the QP above: `rho` and
//! `sigma` only shape the path (they appear in `M` and in the update, never in
//! the cost), unlike schemes that add `rho` to the weights and then converge
//! to a different problem. `M` and `-M F` come precomputed from the
//! generator ([`Mpc::kkt_inverse`], [`Mpc::state_gain`]).
//!
//! # Cost and determinism
//! Every call runs exactly [`AdmmSettings::iterations`] iterations, in a fixed
//! order: per iteration `NV^2 + 2 N NC NU + NV` multiply-adds plus `O(N NC)`
//! element operations, and `NV NX` once per call. The only data-dependent
//! work is the final projection of the first input (at most
//! `3 (NC + NU) + 4` active-set steps of `O(NC NU^2)`).
//!
//! # The guarantee
//! The returned first input `u = u_trim + D v_0` is passed through the exact
//! projection onto `G u <= h` ([`InputConstraints::project`]), so it satisfies
//! the limits (up to the crate's `f32` feasibility tolerance) whatever the
//! iteration count. A NaN or infinite state or reference, or an iteration
//! that overflows, gives the trim input, [`Status::FALLBACK`] and
//! [`Status::NON_FINITE_STATE`], and resets the warm start.

use crate::constraints::InputConstraints;
use crate::project::ProjectionOutcome;
use crate::scalar::{all_finite, Scalar};
use crate::status::Status;
use crate::FORMAT_VERSION;

/// The ADMM parameters, chosen by the generator (`auto`: by comparing with an
/// interior-point solution on sampled initial states) or given in the spec.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdmmSettings<T> {
    /// Penalty `rho > 0` of the constraint split (in the scaled coordinates).
    pub rho: T,
    /// `1 / rho`, precomputed so that the loop has no division.
    pub rho_inv: T,
    /// Proximal weight `sigma >= 0` on the primal step.
    pub sigma: T,
    /// Over-relaxation `alpha` in `(0, 2)`; `1` is plain ADMM.
    pub alpha: T,
    /// Iterations per call, always all of them (no early exit).
    pub iterations: u32,
}

/// A condensed MPC at one operating point, with its ADMM tables. Generated
/// code holds one as a `static` (lifetime `'static`); host tools build one
/// over their own buffers.
///
/// Dimensions: `NX` states, `NU` inputs, `NC` constraint rows per stage; the
/// horizon `N` is [`Mpc::horizon`], so the QP has `NV = N NU` variables and
/// `NZ = N NC` rows.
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
    /// The scaled stage rows `E G D` (row `i` scaled by `E_i > 0`).
    pub stage_rows: [[T; NU]; NC],
    /// The scaled stage bounds `E (h - G u_trim)` (all `>= 0`: the trim is
    /// feasible).
    pub stage_bounds: [T; NC],
    /// `M = (H + sigma I + rho C'C)^-1` in the scaled coordinates, `NV x NV`,
    /// row-major.
    pub kkt_inverse: &'a [T],
    /// `-M F`, `NV x NX`, row-major: `w = state_gain (x - x_ref)`.
    pub state_gain: &'a [T],
    /// `-H^-1 F`, `NV x NX`, row-major: the unconstrained optimum
    /// `v = unconstrained_gain (x - x_ref)`, where a cold start begins.
    pub unconstrained_gain: &'a [T],
    /// The ADMM parameters.
    pub settings: AdmmSettings<T>,
}

/// Outcome of one [`Mpc::solve`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MpcSolve {
    /// What happened (see [`Mpc::solve`]).
    pub status: Status,
    /// ADMM iterations run: [`AdmmSettings::iterations`], or 0 when the
    /// solver did not run (fallback before the loop, invalid tables).
    pub iterations: u32,
}

/// The mutable parts of an ADMM workspace, borrowed for one call.
///
/// `v`, `w`, `rhs`, `vt` have `NV` entries, `z` and `y` have `NZ`.
#[derive(Debug)]
pub struct AdmmParts<'w, T> {
    /// Scaled primal iterate (the warm start carries it over).
    pub v: &'w mut [T],
    /// Split constraint values.
    pub z: &'w mut [T],
    /// Scaled multipliers.
    pub y: &'w mut [T],
    /// Scratch: the constant term `w` of the primal step.
    pub w: &'w mut [T],
    /// Scratch: the right-hand side of the primal step.
    pub rhs: &'w mut [T],
    /// Scratch: the primal step.
    pub vt: &'w mut [T],
    /// `true` when `v`, `z`, `y` hold the previous call's solution.
    pub warm: &'w mut bool,
}

/// Memory for [`Mpc::solve`], owned by the caller: [`AdmmWorkspace`] on the
/// target; host tools implement it over their own buffers.
pub trait AdmmMemory<T> {
    /// Borrows the parts for one call.
    fn parts(&mut self) -> AdmmParts<'_, T>;
}

/// Fixed-size ADMM memory: `NV = N NU` and `NZ = N NC` (generated modules
/// define the matching type alias). Keep one per controller and pass it to
/// every call: it carries the warm start.
#[derive(Clone, Debug)]
pub struct AdmmWorkspace<T, const NV: usize, const NZ: usize> {
    v: [T; NV],
    z: [T; NZ],
    y: [T; NZ],
    w: [T; NV],
    rhs: [T; NV],
    vt: [T; NV],
    warm: bool,
}

impl<T: Scalar, const NV: usize, const NZ: usize> AdmmWorkspace<T, NV, NZ> {
    /// A cold workspace (zeros; the first call starts from `U = 0`).
    #[must_use]
    pub const fn new() -> Self {
        Self {
            v: [T::ZERO; NV],
            z: [T::ZERO; NZ],
            y: [T::ZERO; NZ],
            w: [T::ZERO; NV],
            rhs: [T::ZERO; NV],
            vt: [T::ZERO; NV],
            warm: false,
        }
    }

    /// Forgets the warm start: the next call starts cold.
    pub fn reset(&mut self) {
        self.warm = false;
    }
}

impl<T: Scalar, const NV: usize, const NZ: usize> Default for AdmmWorkspace<T, NV, NZ> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Scalar, const NV: usize, const NZ: usize> AdmmMemory<T> for AdmmWorkspace<T, NV, NZ> {
    fn parts(&mut self) -> AdmmParts<'_, T> {
        AdmmParts {
            v: &mut self.v,
            z: &mut self.z,
            y: &mut self.y,
            w: &mut self.w,
            rhs: &mut self.rhs,
            vt: &mut self.vt,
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
    /// the horizon: `kkt_inverse` is `NV x NV`, the two gains `NV x NX`. A
    /// `const fn`, so generated code asserts it at compile time.
    #[must_use]
    pub const fn layout_ok(&self) -> bool {
        if self.format_version != FORMAT_VERSION || NU == 0 || NX == 0 || NC == 0 {
            return false;
        }
        let Some((nv, _)) = self.dims() else {
            return false;
        };
        match (nv.checked_mul(nv), nv.checked_mul(NX)) {
            (Some(m), Some(f)) => {
                self.kkt_inverse.len() == m
                    && self.state_gain.len() == f
                    && self.unconstrained_gain.len() == f
            }
            _ => false,
        }
    }
}

impl<T: Scalar, const NX: usize, const NU: usize, const NC: usize> Mpc<'_, T, NX, NU, NC> {
    /// The MPC's first input for state `x` and reference `x_ref` (state
    /// units), written into `u` (input units), warm-started from `mem`'s
    /// previous solution shifted by one stage.
    ///
    /// Never panics and never allocates. Unless [`Status::INVALID_TABLE`] is
    /// returned, `u` is finite and passes [`InputConstraints::is_feasible`]:
    /// - normal case: `u` is the projection onto `G u <= h` of the ADMM's
    ///   first input after [`AdmmSettings::iterations`] iterations;
    ///   [`Status::LIMITED`] when a first-stage limit is active (a positive
    ///   multiplier, or the projection moved the input), with
    ///   [`Status::INEXACT`] if the projection hit its iteration limit;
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
        self.solve_observed(x, x_ref, mem, u, |_, _| {})
    }

    /// [`Mpc::solve`], calling `observe(k, du0)` after every iteration `k`
    /// (1-based) with the current unprojected first input deviation
    /// `du0 = D v_0`. For tuning and diagnostics on the host; with a no-op
    /// closure (what [`Mpc::solve`] passes) it compiles away.
    pub fn solve_observed<W: AdmmMemory<T> + ?Sized, F: FnMut(u32, &[T; NU])>(
        &self,
        x: &[T; NX],
        x_ref: &[T; NX],
        mem: &mut W,
        u: &mut [T; NU],
        mut observe: F,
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
        let Some((nv, nz)) = self.dims() else {
            return invalid(u);
        };
        let sizes_ok = self.layout_ok()
            && [&*p.v, &*p.w, &*p.rhs, &*p.vt]
                .iter()
                .all(|s| s.len() == nv)
            && p.z.len() == nz
            && p.y.len() == nz;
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

        // dx and the constant term w = -M F dx.
        let mut dx = [T::ZERO; NX];
        for ((d, xi), ri) in dx.iter_mut().zip(x.iter()).zip(x_ref.iter()) {
            *d = *xi - *ri;
        }
        if !(all_finite(x) && all_finite(x_ref) && all_finite(&dx)) {
            return fallback(u, p.warm, Status::NON_FINITE_STATE, 0);
        }
        for (wi, row) in p.w.iter_mut().zip(self.state_gain.chunks_exact(NX)) {
            let mut acc = T::ZERO;
            for (g, d) in row.iter().zip(dx.iter()) {
                acc += *g * *d;
            }
            *wi = acc;
        }
        if !all_finite(p.w) {
            return fallback(u, p.warm, Status::NON_FINITE_STATE, 0);
        }

        if *p.warm {
            shift(p.v, NU);
            shift(p.z, NC);
            shift(p.y, NC);
        } else {
            // Cold start at the unconstrained optimum, its constraint values
            // clipped to the bounds, no multipliers: exact at once when no
            // limit binds, and close when few do.
            for (vi, row) in p.v.iter_mut().zip(self.unconstrained_gain.chunks_exact(NX)) {
                let mut acc = T::ZERO;
                for (g, d) in row.iter().zip(dx.iter()) {
                    acc += *g * *d;
                }
                *vi = acc;
            }
            for (v_k, z_k) in p.v.chunks_exact(NU).zip(p.z.chunks_exact_mut(NC)) {
                for ((zi, row), b) in z_k
                    .iter_mut()
                    .zip(self.stage_rows.iter())
                    .zip(self.stage_bounds.iter())
                {
                    let mut cz = T::ZERO;
                    for (c, vj) in row.iter().zip(v_k.iter()) {
                        cz += *c * *vj;
                    }
                    *zi = if cz > *b { *b } else { cz };
                }
            }
            p.y.fill(T::ZERO);
        }

        let s = &self.settings;
        let one_minus_alpha = T::ONE - s.alpha;
        for k in 1..=s.iterations {
            // rhs = sigma v + C'(rho z - y), stage by stage (fixed-size
            // stages, so that the small loops unroll).
            for ((rhs_k, v_k), (z_k, y_k)) in p
                .rhs
                .chunks_exact_mut(NU)
                .zip(p.v.chunks_exact(NU))
                .zip(p.z.chunks_exact(NC).zip(p.y.chunks_exact(NC)))
            {
                let (Ok(rhs_k), Ok(v_k), Ok(z_k), Ok(y_k)) = (
                    <&mut [T; NU]>::try_from(rhs_k),
                    <&[T; NU]>::try_from(v_k),
                    <&[T; NC]>::try_from(z_k),
                    <&[T; NC]>::try_from(y_k),
                ) else {
                    continue;
                };
                let mut acc = [T::ZERO; NU];
                for (a, vj) in acc.iter_mut().zip(v_k) {
                    *a = s.sigma * *vj;
                }
                for ((row, zi), yi) in self.stage_rows.iter().zip(z_k).zip(y_k) {
                    let t = s.rho * *zi - *yi;
                    for (a, c) in acc.iter_mut().zip(row) {
                        *a += *c * t;
                    }
                }
                *rhs_k = acc;
            }
            // vt = M rhs + w.
            for ((vt_i, row), wi) in
                p.vt.iter_mut()
                    .zip(self.kkt_inverse.chunks_exact(nv))
                    .zip(p.w.iter())
            {
                *vt_i = *wi + dot8(row, p.rhs);
            }
            // Relaxed constraint values, projection, multipliers, primal.
            for ((vt_k, v_k), (z_k, y_k)) in
                p.vt.chunks_exact(NU)
                    .zip(p.v.chunks_exact_mut(NU))
                    .zip(p.z.chunks_exact_mut(NC).zip(p.y.chunks_exact_mut(NC)))
            {
                let (Ok(vt_k), Ok(v_k), Ok(z_k), Ok(y_k)) = (
                    <&[T; NU]>::try_from(vt_k),
                    <&mut [T; NU]>::try_from(v_k),
                    <&mut [T; NC]>::try_from(z_k),
                    <&mut [T; NC]>::try_from(y_k),
                ) else {
                    continue;
                };
                for (((row, b), zi), yi) in self
                    .stage_rows
                    .iter()
                    .zip(self.stage_bounds.iter())
                    .zip(z_k.iter_mut())
                    .zip(y_k.iter_mut())
                {
                    let mut cz = T::ZERO;
                    for (c, vj) in row.iter().zip(vt_k.iter()) {
                        cz += *c * *vj;
                    }
                    let zr = s.alpha * cz + one_minus_alpha * *zi;
                    let trial = zr + s.rho_inv * *yi;
                    let znew = if trial > *b { *b } else { trial };
                    // y + rho (zr - znew), written so that an inactive row
                    // gets exactly 0 (no rounding residue to carry over)
                    *yi = s.rho * (trial - znew);
                    *zi = znew;
                }
                for (vj, vtj) in v_k.iter_mut().zip(vt_k.iter()) {
                    *vj = s.alpha * *vtj + one_minus_alpha * *vj;
                }
            }
            if let Some(du0) = self.first_deviation(p.v) {
                observe(k, &du0);
            }
        }

        let candidate = self.first_deviation(p.v).map(|du0| {
            let mut c = self.u_trim;
            for (ci, di) in c.iter_mut().zip(du0.iter()) {
                *ci += *di;
            }
            c
        });
        let candidate = match candidate {
            Some(c) if all_finite(&c) && all_finite(p.v) && all_finite(p.y) && all_finite(p.z) => c,
            _ => return fallback(u, p.warm, Status::NON_FINITE_STATE, s.iterations),
        };
        *p.warm = true;

        let mut status = Status::EMPTY;
        if p.y.iter().take(NC).any(|yi| *yi > T::ZERO) {
            status |= Status::LIMITED;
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

    /// The predicted input of stage `k` (`u_trim + D v_k`, input units, not
    /// projected) from the last solution in `mem`; `None` when `k` is past
    /// the horizon or `mem` holds no solution.
    pub fn predicted_input<W: AdmmMemory<T> + ?Sized>(
        &self,
        mem: &mut W,
        k: usize,
    ) -> Option<[T; NU]> {
        let p = mem.parts();
        if !*p.warm || k >= self.horizon {
            return None;
        }
        let v_k = p.v.chunks_exact(NU).nth(k)?;
        let mut out = self.u_trim;
        for ((o, vj), dj) in out.iter_mut().zip(v_k.iter()).zip(self.input_scale.iter()) {
            *o += *dj * *vj;
        }
        Some(out)
    }

    /// `D v_0`, or `None` if `v` is shorter than one stage.
    fn first_deviation(&self, v: &[T]) -> Option<[T; NU]> {
        let v0 = v.get(..NU)?;
        let mut du = [T::ZERO; NU];
        for ((d, vj), dj) in du.iter_mut().zip(v0.iter()).zip(self.input_scale.iter()) {
            *d = *dj * *vj;
        }
        Some(du)
    }
}

/// `sum_j a_j b_j` over the common length, in eight interleaved partial sums
/// (lane `l` takes `j = l mod 8`) added pairwise at the end: a fixed order,
/// so the same bits on every target, and eight independent chains instead
/// of one, which keeps a pipelined FPU (or a vector unit) busy.
fn dot8<T: Scalar>(a: &[T], b: &[T]) -> T {
    let mut acc = [T::ZERO; 8];
    let (mut ca, mut cb) = (a.chunks_exact(8), b.chunks_exact(8));
    for (x, y) in (&mut ca).zip(&mut cb) {
        for ((s, xi), yi) in acc.iter_mut().zip(x).zip(y) {
            *s += *xi * *yi;
        }
    }
    for ((s, xi), yi) in acc.iter_mut().zip(ca.remainder()).zip(cb.remainder()) {
        *s += *xi * *yi;
    }
    let [a0, a1, a2, a3, a4, a5, a6, a7] = acc;
    ((a0 + a4) + (a1 + a5)) + ((a2 + a6) + (a3 + a7))
}

/// Shifts `a` left by one stage of `width` entries; the last stage keeps its
/// values (the tail of the previous plan is the best guess for the new one).
fn shift<T: Copy>(a: &mut [T], width: usize) {
    if width < a.len() {
        a.copy_within(width.., 0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dot8_is_the_dot_product() {
        let a: [f64; 13] = core::array::from_fn(|i| i as f64 + 1.0);
        let b: [f64; 13] = core::array::from_fn(|i| 2.0 - i as f64);
        let want: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
        assert_eq!(dot8(&a, &b), want); // small integers: exact in any order
        assert_eq!(dot8::<f32>(&[], &[]), 0.0);
    }

    #[test]
    fn shift_moves_stages_and_keeps_the_last() {
        let mut a = [1, 2, 3, 4, 5, 6];
        shift(&mut a, 2);
        assert_eq!(a, [3, 4, 5, 6, 5, 6]);
        let mut b = [1, 2];
        shift(&mut b, 2);
        assert_eq!(b, [1, 2]);
    }
}
