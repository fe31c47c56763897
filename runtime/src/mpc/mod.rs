//! The MPC with input and state limits, solved on the target by a
//! fixed-iteration ADMM over generator-made tables.
//!
//! # The problem
//! The generator (see `gainsched_codegen::design::mpc::predict`) writes the
//! MPC at one operating point as a QP in the corrections `c` to the loop's
//! LQR, `du = c - K dx`, one correction per move block (`NV = N NU`
//! entries, stage-major: `c = [c_0; c_1; ...]`):
//!
//! ```text
//! minimize 1/2 c'Hc + mu sum_r max(0, a_r'c - b_r)   (soft state rows)
//! subject to a_r'c <= b_r                             (actuator rows, hard state rows)
//! ```
//!
//! with no linear term (the LQR is the unconstrained optimum, `c = 0`). A
//! row limits a "signal" of block `j`, `y_j = S_j c + T_j dx`: the limited
//! states at the block's end, or the input deviation at its start. The
//! tables hold the problem after an exact diagonal scaling, `c = D c~` and
//! row `r` times `e_r` (unit rows), so the rows are `e_r g' (S~_j c~ + T_j
//! dx)` with `g` a row of the stage polytopes ([`Mpc::state_rows`] over the
//! limited states, [`Mpc::constraints`] over the inputs) and `S~ = S D`.
//!
//! # The iteration (OSQP's ADMM)
//! With `A~` the scaled rows, `u_r` their bounds for this `dx` and
//! reference, `K = (H~ + sigma I + rho A~'A~)^-1` ([`Mpc::kkt_inverse`]):
//!
//! ```text
//! x~ = K (sigma x + A~'(rho z - y))
//! z~ = A~ x~
//! x  = alpha x~ + (1 - alpha) x
//! z^ = alpha z~ + (1 - alpha) z
//! z  = prox(z^ + y / rho)        row by row
//! y  = y + rho (z^ - z)
//! ```
//!
//! `prox` is `min(v, u_r)` on hard rows; on a soft row, the proximal map of
//! `mu~_r max(0, v - u_r)`: `v` below the bound, `u_r` up to `u_r + mu~_r /
//! rho`, `v - mu~_r / rho` beyond. This is Stellato et al.'s OSQP iteration
//! (Math. Prog. Comp. 2020, Algorithm 1) with the soft rows' proximal map in
//! place of the box projection: ADMM (relaxed Douglas-Rachford) on `f(x) +
//! g(z)` with `g` closed, proper and convex, which converges for every `rho
//! > 0`, `sigma > 0` and `alpha` in `(0, 2)` (Eckstein and Bertsekas,
//! Math. Prog. 1992; no momentum, so no further condition). The generator
//! chooses `rho` and the iteration count by comparing with Clarabel.
//!
//! # Cost and determinism
//! Every call runs exactly [`AdmmSettings::iterations`] iterations in a fixed
//! order. Per iteration: `NV^2` multiply-adds for `K`; for the block-causal
//! `S~` (`ny` signals per block), twice `ny NU N (N + 1) / 2`; for the stage
//! rows, twice `N (rs ns + nc NU)`, in one pass with the proximal maps and
//! the next `A~'(rho z - y)` ([`Mpc::rows_prox`]); and `O(NR)` element
//! operations. Once per call: `N ny nx`. No data-dependent branch but the
//! proximal maps and the final projection. The products keep the order of
//! their additions fixed (`kernels`), whatever their unrolling.
//!
//! # Starts
//! Every solve starts cold, `x = 0` (the LQR), `y = 0`, `z` the bounds'
//! clip of 0, so that the accuracy the generator certified on cold starts
//! holds at every call. Measured on the shipped envelope along a
//! closed-loop trajectory, a warm start from the previous call's `(x, z,
//! y)` was as accurate as a cold one until the active set changed, then
//! 1.7 V off where the cold start was within 4e-6 V: the previous duals
//! must unwind first. The memory keeps the last plan for [`Mpc::apply`]
//! between solves.
//!
//! # The guarantee
//! The returned input `u_trim + D_0 x_0 - K dx` is passed through the exact
//! projection onto `G u <= h` ([`InputConstraints::project`]), so it
//! satisfies the actuator limits whatever the iteration count. A NaN or
//! infinite state or reference, or an iteration that overflows, gives the
//! trim input, [`Status::FALLBACK`] and [`Status::NON_FINITE_STATE`], and
//! drops the plan. With hard state rows, a plan that still violates
//! one by more than [`AdmmSettings::infeasibility`] after the iterations
//! is reported as [`Status::INFEASIBLE`] with the projected LQR input (the
//! loop the MPC corrects) and [`Status::FALLBACK`].

mod kernels;
mod layout;
mod polish;
mod project;
mod rows;
mod scheduled;

pub use project::ProjectFn;
pub use scheduled::{Law, ScheduledMpc, Varies};

use crate::constraints::InputConstraints;
use crate::projection::ProjectionOutcome;
use crate::scalar::{all_finite, Scalar};
use crate::status::Status;
use kernels::{causal, causal_transposed, mat_vec};

/// The ADMM's parameters, chosen by the generator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdmmSettings<T> {
    /// The penalty `rho > 0` that [`Mpc::kkt_inverse`] was built with.
    pub rho: T,
    /// `1 / rho`.
    pub inv_rho: T,
    /// The proximal weight `sigma > 0` of [`Mpc::kkt_inverse`].
    pub sigma: T,
    /// Relaxation `alpha` in `(0, 2)`.
    pub alpha: T,
    /// Iterations per call, always all of them.
    pub iterations: u32,
    /// Hard state rows only: the largest violation (scaled row units) of a
    /// hard state row in the final plan that still counts as feasible.
    pub infeasibility: T,
}

/// The MPC at one operating point, with its tables. Generated code holds
/// one as a `static`; host tools build one over their own buffers.
///
/// `NU` inputs; `NC` actuator rows, of which the QP uses the first
/// [`Mpc::input_rows`] (host tools pad). With `N` = [`Mpc::horizon`], `nx`
/// = `x_trim.len()`, `ns` = `limited.len()`, `rs` = `state_bounds.len()`,
/// `ny = ns + NU`, `rpb = rs + input_rows`: `NV = N NU` variables and `NR =
/// N rpb` rows, block-major (block `j`'s state rows, then its input rows).
#[derive(Clone, Copy, Debug)]
pub struct Mpc<'a, T, const NU: usize, const NC: usize> {
    /// Must equal [`FORMAT_VERSION`](crate::FORMAT_VERSION); otherwise every call reports
    /// [`Status::INVALID_TABLE`].
    pub format_version: u32,
    /// Blocks `N >= 1`.
    pub horizon: usize,
    /// The operating point's trim state (`nx`, state units).
    pub x_trim: &'a [T],
    /// Its trim input; satisfies `constraints`.
    pub u_trim: [T; NU],
    /// The actuator limits `G u <= h`, absolute; the returned input is
    /// projected onto them.
    pub constraints: InputConstraints<T, NU, NC>,
    /// The rows of `constraints` the QP uses (`1..=NC`; the rest are
    /// padding that the final projection never picks).
    pub input_rows: usize,
    /// The loop's LQR gain `K`, `NU x nx`, row-major.
    pub gain: &'a [T],
    /// `D`, `NV`: correction per unit of the scaled variable.
    pub input_scale: &'a [T],
    /// The states the state rows involve (`ns` indices into the state).
    pub limited: &'a [u8],
    /// The state rows over the limited states, `rs x ns`, row-major.
    pub state_rows: &'a [T],
    /// Their bounds, absolute (`rs`).
    pub state_bounds: &'a [T],
    /// `h - G u_trim` for the QP's actuator rows (`>= 0`).
    pub input_slack: [T; NC],
    /// `e_r`, `NR`.
    pub row_scale: &'a [T],
    /// `mu~` of the soft state rows (`N rs`, block-major); empty when the
    /// state rows are hard.
    pub penalty: &'a [T],
    /// `S~`, block-causal (block `j`'s `ny` rows over the first `(j + 1)
    /// NU` variables), stored by columns: column `c`, of block `i = c /
    /// NU`, holds its rows `i ny` to `N ny - 1`, column after column.
    pub signal_gain: &'a [T],
    /// `T`, `N ny x nx`, row-major.
    pub signal_state: &'a [T],
    /// `K = (H~ + sigma I + rho A~'A~)^-1`, `NV x NV`, row-major.
    pub kkt_inverse: &'a [T],
    /// `L` with `H~^-1 = L L'` per block (lower triangular, `N` blocks of
    /// `NU x NU`, row-major): the polish's metric.
    pub hessian_factor: &'a [T],
    /// The parameters.
    pub settings: AdmmSettings<T>,
}

/// Receives `(k, du0, x)` after iteration `k` of [`Mpc::solve_observed`]:
/// the first input deviation and the scaled plan `x` (`NV`).
pub type Observer<'o, T, const NU: usize> = &'o mut dyn FnMut(u32, &[T; NU], &[T]);

/// Outcome of one [`Mpc::solve`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MpcSolve {
    /// What happened.
    pub status: Status,
    /// Iterations run: [`AdmmSettings::iterations`], or 0 when the solver
    /// did not run.
    pub iterations: u32,
}

/// The mutable parts of a workspace, borrowed for one call.
#[derive(Debug)]
pub struct AdmmParts<'w, T> {
    /// `x` (`NV`), the primal iterate (the plan, scaled).
    pub x: &'w mut [T],
    /// `x~` (`NV`).
    pub xt: &'w mut [T],
    /// The right-hand side (`NV`).
    pub rhs: &'w mut [T],
    /// `z` (`NR`).
    pub z: &'w mut [T],
    /// `y` (`NR`).
    pub y: &'w mut [T],
    /// Scratch `NR`: `rho z - y`, then `z~`.
    pub zt: &'w mut [T],
    /// The row bounds of this call (`NR`).
    pub upper: &'w mut [T],
    /// Scratch `N ny`: signals.
    pub signals: &'w mut [T],
    /// Scratch `N ny`: `A~'(rho z - y)` in signal space, from one
    /// iteration to the next.
    pub back: &'w mut [T],
    /// Scratch `nx`: `dx`.
    pub dx: &'w mut [T],
    /// Polish: the active rows (`NV`).
    pub active: &'w mut [u16],
    /// Polish: `B = A~_W L`, `NV x NV`.
    pub basis: &'w mut [T],
    /// Polish: `B B'` and its factors, `NV x NV`.
    pub gram: &'w mut [T],
    /// Polish: the multipliers (`NV`).
    pub lambda: &'w mut [T],
    /// Polish: the last dual-feasible multipliers (`NV`).
    pub dual: &'w mut [T],
    /// `true` when `x` holds the previous call's plan (for [`Mpc::apply`]).
    pub warm: &'w mut bool,
}

/// Memory for [`Mpc::solve`], owned by the caller.
pub trait AdmmMemory<T> {
    /// Borrows the parts for one call.
    fn parts(&mut self) -> AdmmParts<'_, T>;
}

/// Fixed-size memory: `NV` variables, `NR` rows, `NS = N ny` signals, `NX`
/// states, `NVV = NV^2` (generated modules define the matching alias).
/// Keep one per controller: it carries the plan between solves.
#[derive(Clone, Debug)]
pub struct AdmmWorkspace<
    T,
    const NV: usize,
    const NR: usize,
    const NS: usize,
    const NX: usize,
    const NVV: usize,
> {
    x: [T; NV],
    xt: [T; NV],
    rhs: [T; NV],
    z: [T; NR],
    y: [T; NR],
    zt: [T; NR],
    upper: [T; NR],
    signals: [T; NS],
    back: [T; NS],
    dx: [T; NX],
    active: [u16; NV],
    basis: [T; NVV],
    gram: [T; NVV],
    lambda: [T; NV],
    dual: [T; NV],
    warm: bool,
}

impl<
        T: Scalar,
        const NV: usize,
        const NR: usize,
        const NS: usize,
        const NX: usize,
        const NVV: usize,
    > AdmmWorkspace<T, NV, NR, NS, NX, NVV>
{
    /// A cold workspace.
    #[must_use]
    pub const fn new() -> Self {
        Self {
            x: [T::ZERO; NV],
            xt: [T::ZERO; NV],
            rhs: [T::ZERO; NV],
            z: [T::ZERO; NR],
            y: [T::ZERO; NR],
            zt: [T::ZERO; NR],
            upper: [T::ZERO; NR],
            signals: [T::ZERO; NS],
            back: [T::ZERO; NS],
            dx: [T::ZERO; NX],
            active: [0; NV],
            basis: [T::ZERO; NVV],
            gram: [T::ZERO; NVV],
            lambda: [T::ZERO; NV],
            dual: [T::ZERO; NV],
            warm: false,
        }
    }

    /// Forgets the plan.
    pub fn reset(&mut self) {
        self.warm = false;
    }
}

impl<
        T: Scalar,
        const NV: usize,
        const NR: usize,
        const NS: usize,
        const NX: usize,
        const NVV: usize,
    > Default for AdmmWorkspace<T, NV, NR, NS, NX, NVV>
{
    fn default() -> Self {
        Self::new()
    }
}

impl<
        T: Scalar,
        const NV: usize,
        const NR: usize,
        const NS: usize,
        const NX: usize,
        const NVV: usize,
    > AdmmMemory<T> for AdmmWorkspace<T, NV, NR, NS, NX, NVV>
{
    fn parts(&mut self) -> AdmmParts<'_, T> {
        AdmmParts {
            x: &mut self.x,
            xt: &mut self.xt,
            rhs: &mut self.rhs,
            z: &mut self.z,
            y: &mut self.y,
            zt: &mut self.zt,
            upper: &mut self.upper,
            signals: &mut self.signals,
            back: &mut self.back,
            dx: &mut self.dx,
            active: &mut self.active,
            basis: &mut self.basis,
            gram: &mut self.gram,
            lambda: &mut self.lambda,
            dual: &mut self.dual,
            warm: &mut self.warm,
        }
    }
}

/// The sizes of a table set (see [`Mpc`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MpcDims {
    /// States `nx`.
    pub nx: usize,
    /// Variables `NV = N NU`.
    pub nv: usize,
    /// Rows `NR`.
    pub nr: usize,
    /// Signals `N ny`.
    pub ns: usize,
    /// Signals per block `ny`.
    pub ny: usize,
    /// State rows per block `rs`.
    pub rs: usize,
    /// Rows per block.
    pub rpb: usize,
}

impl<T: Scalar, const NU: usize, const NC: usize> Mpc<'_, T, NU, NC> {
    /// The MPC's first input for state `x` and reference `x_ref` (state
    /// units, `nx` entries), written into `u`; `mem` keeps the plan for
    /// [`Mpc::apply`].
    ///
    /// Never panics and never allocates. Unless [`Status::INVALID_TABLE`] is
    /// returned, `u` is finite and passes [`InputConstraints::is_feasible`]:
    /// - normal case: the projection onto `G u <= h` of `u_trim + D_0 x_0 -
    ///   K dx` after the iterations; [`Status::LIMITED`] when an actuator
    ///   row of the first block is active or the projection moved the
    ///   input, [`Status::STATE_LIMITED`] when a state row of the plan is
    ///   active (or, soft, violated), [`Status::INEXACT`] if the projection
    ///   hit its step limit;
    /// - NaN/inf in `x` or `x_ref`, or an overflow: `u = u_trim`,
    ///   [`Status::NON_FINITE_STATE`] and [`Status::FALLBACK`]; the plan is
    ///   dropped;
    /// - hard state rows the plan cannot meet: the projected LQR input,
    ///   [`Status::INFEASIBLE`] and [`Status::FALLBACK`];
    /// - tables or memory of the wrong size, or a trim outside the limits:
    ///   [`Status::INVALID_TABLE`], `u = u_trim` (zeros if infeasible).
    pub fn solve<W: AdmmMemory<T> + ?Sized>(
        &self,
        x: &[T],
        x_ref: &[T],
        mem: &mut W,
        u: &mut [T; NU],
    ) -> MpcSolve {
        self.solve_inner(x, x_ref, mem, u, None, InputConstraints::project)
    }

    /// [`Mpc::solve`] with the final projection done by `project` (see
    /// [`ProjectFn`]).
    pub fn solve_with<W: AdmmMemory<T> + ?Sized>(
        &self,
        x: &[T],
        x_ref: &[T],
        mem: &mut W,
        u: &mut [T; NU],
        project: ProjectFn<T, NU, NC>,
    ) -> MpcSolve {
        self.solve_inner(x, x_ref, mem, u, None, project)
    }

    fn invalid(&self, u: &mut [T; NU]) -> MpcSolve {
        *u = if self.constraints.is_feasible(&self.u_trim) {
            self.u_trim
        } else {
            [T::ZERO; NU]
        };
        MpcSolve {
            status: Status::INVALID_TABLE,
            iterations: 0,
        }
    }

    /// [`Mpc::solve`], calling `observe(k, du0, x)` after every iteration
    /// `k` with the first input deviation `D_0 x_0 - K dx` (before the final
    /// projection) that the call would return if it stopped there, and the
    /// scaled plan `x`.
    pub fn solve_observed<W: AdmmMemory<T> + ?Sized>(
        &self,
        x: &[T],
        x_ref: &[T],
        mem: &mut W,
        u: &mut [T; NU],
        observe: Option<Observer<'_, T, NU>>,
    ) -> MpcSolve {
        self.solve_inner(x, x_ref, mem, u, observe, InputConstraints::project)
    }

    /// [`Mpc::solve_observed`] with the final projection done by `project`.
    fn solve_inner<W: AdmmMemory<T> + ?Sized>(
        &self,
        x: &[T],
        x_ref: &[T],
        mem: &mut W,
        u: &mut [T; NU],
        mut observe: Option<Observer<'_, T, NU>>,
        project: ProjectFn<T, NU, NC>,
    ) -> MpcSolve {
        let mut p = mem.parts();
        let Some(d) = self.dims() else {
            return self.invalid(u);
        };
        let sizes_ok = p.x.len() == d.nv
            && p.xt.len() == d.nv
            && p.rhs.len() == d.nv
            && p.z.len() == d.nr
            && p.y.len() == d.nr
            && p.zt.len() == d.nr
            && p.upper.len() == d.nr
            && p.signals.len() == d.ns
            && p.back.len() == d.ns
            && p.dx.len() == d.nx
            && p.active.len() == d.nv
            && p.lambda.len() == d.nv
            && p.dual.len() == d.nv
            && p.basis.len() == d.nv * d.nv
            && p.gram.len() == d.nv * d.nv
            && x.len() == d.nx
            && x_ref.len() == d.nx;
        if !sizes_ok || !self.constraints.is_feasible(&self.u_trim) {
            return self.invalid(u);
        }
        let fallback = |u: &mut [T; NU], warm: &mut bool, status: Status, iterations: u32| {
            *u = self.u_trim;
            *warm = false;
            MpcSolve {
                status: status | Status::FALLBACK,
                iterations,
            }
        };
        for ((o, a), b) in p.dx.iter_mut().zip(x).zip(x_ref) {
            *o = *a - *b;
        }
        if !(all_finite(x) && all_finite(x_ref) && all_finite(p.dx)) {
            return fallback(u, p.warm, Status::NON_FINITE_STATE, 0);
        }
        let lqr = self.lqr_deviation(p.dx);
        // row bounds: e_r (b_r - g_r' T_j dx)
        mat_vec(self.signal_state, p.dx, p.signals);
        self.bounds(x_ref, p.signals, p.upper, &d);
        if !(all_finite(p.upper) && all_finite(&lqr)) {
            return fallback(u, p.warm, Status::NON_FINITE_STATE, 0);
        }
        // Every solve starts cold (see the module docs, "Starts").
        p.x.fill(T::ZERO);
        p.y.fill(T::ZERO);
        for (z, b) in p.z.iter_mut().zip(p.upper.iter()) {
            *z = if *b < T::ZERO { *b } else { T::ZERO };
        }
        let s = &self.settings;
        let one_minus = T::ONE - s.alpha;
        // `back` carries A~'(rho z - y) from one iteration to the next (the
        // fused row pass writes it); the first from the cold start
        self.feedback(&mut p, &d);
        for k in 1..=s.iterations {
            for (r, xi) in p.rhs.iter_mut().zip(p.x.iter()) {
                *r = s.sigma * *xi;
            }
            causal_transposed(self.signal_gain, p.back, d.ny, NU, p.rhs);
            mat_vec(self.kkt_inverse, p.rhs, p.xt);
            causal(self.signal_gain, p.xt, d.ny, NU, p.signals);
            for (xi, ti) in p.x.iter_mut().zip(p.xt.iter()) {
                *xi = s.alpha * *ti + one_minus * *xi;
            }
            self.rows_prox(p.signals, p.back, p.z, p.y, p.upper, &d);
            if let Some(f) = observe.as_mut() {
                // what a solve of k iterations returns: polished or not
                // (the polish's scratch leaves x, z, y and `back` alone)
                if self.polish(&mut p, &d) {
                    f(k, &self.first_deviation(p.xt, &lqr), p.xt);
                } else {
                    f(k, &self.first_deviation(p.x, &lqr), p.x);
                }
            }
        }
        let polished = s.iterations > 0 && self.polish(&mut p, &d);
        if polished {
            p.x.copy_from_slice(p.xt);
        }
        if !(all_finite(p.x) && all_finite(p.z) && all_finite(p.y)) {
            return fallback(u, p.warm, Status::NON_FINITE_STATE, s.iterations);
        }
        *p.warm = true;
        // the flags from the returned plan's rows: the polish leaves them
        // in zt (its held rows exactly at their bound); else the ADMM's z
        let mut status = Status::EMPTY;
        let active: &[T] = if polished { p.zt } else { p.z };
        for (r, (v, b)) in active.iter().zip(p.upper.iter()).enumerate() {
            if *v >= *b {
                let i = r % d.rpb;
                if i < d.rs {
                    status |= Status::STATE_LIMITED;
                } else if r < d.rpb {
                    status |= Status::LIMITED;
                }
            }
        }
        // hard state rows: the plan's own rows, for the infeasibility check
        let mut infeasible = false;
        if self.penalty.is_empty() && d.rs > 0 {
            causal(self.signal_gain, p.x, d.ny, NU, p.signals);
            self.rows(p.signals, p.zt, &d);
            for (r, (v, b)) in p.zt.iter().zip(p.upper.iter()).enumerate() {
                if r % d.rpb < d.rs && *v - *b > s.infeasibility {
                    infeasible = true;
                }
            }
        }
        let du0 = if infeasible {
            *p.warm = false;
            status |= Status::INFEASIBLE | Status::FALLBACK;
            lqr
        } else {
            self.first_deviation(p.x, &lqr)
        };
        let mut candidate = self.u_trim;
        for (c, dv) in candidate.iter_mut().zip(du0.iter()) {
            *c += *dv;
        }
        if !all_finite(&candidate) {
            return fallback(u, p.warm, Status::NON_FINITE_STATE, s.iterations);
        }
        match project(&self.constraints, &candidate, &self.u_trim, u).outcome {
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

    /// The input between solves: the LQR plus the last plan's first
    /// correction, `u_trim + D_0 x_0 - K dx`, projected onto the limits
    /// (the LQR alone when `mem` holds no plan). Same guarantees as
    /// [`Mpc::solve`]; no iteration.
    pub fn apply<W: AdmmMemory<T> + ?Sized>(
        &self,
        x: &[T],
        x_ref: &[T],
        mem: &mut W,
        u: &mut [T; NU],
    ) -> Status {
        self.apply_with(x, x_ref, mem, u, InputConstraints::project)
    }

    /// [`Mpc::apply`] with the projection done by `project` (see
    /// [`ProjectFn`]).
    pub fn apply_with<W: AdmmMemory<T> + ?Sized>(
        &self,
        x: &[T],
        x_ref: &[T],
        mem: &mut W,
        u: &mut [T; NU],
        project: ProjectFn<T, NU, NC>,
    ) -> Status {
        let p = mem.parts();
        let Some(d) = self.dims() else {
            return self.invalid(u).status;
        };
        if p.x.len() != d.nv
            || p.dx.len() != d.nx
            || x.len() != d.nx
            || x_ref.len() != d.nx
            || !self.constraints.is_feasible(&self.u_trim)
        {
            return self.invalid(u).status;
        }
        for ((o, a), b) in p.dx.iter_mut().zip(x).zip(x_ref) {
            *o = *a - *b;
        }
        let lqr = self.lqr_deviation(p.dx);
        let du0 = if *p.warm {
            self.first_deviation(p.x, &lqr)
        } else {
            lqr
        };
        let mut candidate = self.u_trim;
        for (c, dv) in candidate.iter_mut().zip(du0.iter()) {
            *c += *dv;
        }
        if !(all_finite(p.dx) && all_finite(&candidate)) {
            *u = self.u_trim;
            *p.warm = false;
            return Status::NON_FINITE_STATE | Status::FALLBACK;
        }
        match project(&self.constraints, &candidate, &self.u_trim, u).outcome {
            ProjectionOutcome::Inside => Status::EMPTY,
            ProjectionOutcome::Projected => Status::LIMITED,
            ProjectionOutcome::IterationLimit => Status::LIMITED | Status::INEXACT,
            ProjectionOutcome::Failed => {
                *u = self.u_trim;
                Status::FALLBACK
            }
        }
    }

    /// The planned correction of block `j` (`D_j x_j`, input units) from
    /// the last solution in `mem`; `None` past the horizon or without a
    /// plan.
    pub fn planned_correction<W: AdmmMemory<T> + ?Sized>(
        &self,
        mem: &mut W,
        j: usize,
    ) -> Option<[T; NU]> {
        let p = mem.parts();
        if !*p.warm || j >= self.horizon {
            return None;
        }
        let at = j.checked_mul(NU)?;
        let xs = p.x.get(at..at.checked_add(NU)?)?;
        let ds = self.input_scale.get(at..at.checked_add(NU)?)?;
        let mut out = [T::ZERO; NU];
        for ((o, xi), di) in out.iter_mut().zip(xs).zip(ds) {
            *o = *di * *xi;
        }
        Some(out)
    }

    /// `back = A~'(rho z - y)` in signal space (`zt` is scratch).
    fn feedback(&self, p: &mut AdmmParts<'_, T>, d: &MpcDims) {
        let rho = self.settings.rho;
        for ((w, z), y) in p.zt.iter_mut().zip(p.z.iter()).zip(p.y.iter()) {
            *w = rho * *z - *y;
        }
        self.rows_transposed(p.zt, p.back, d);
    }

    /// `-K dx`.
    fn lqr_deviation(&self, dx: &[T]) -> [T; NU] {
        let mut out = [T::ZERO; NU];
        if dx.is_empty() {
            return out;
        }
        for (o, row) in out.iter_mut().zip(self.gain.chunks_exact(dx.len())) {
            let mut acc = T::ZERO;
            for (k, v) in row.iter().zip(dx) {
                acc += *k * *v;
            }
            *o = -acc;
        }
        out
    }

    /// `D_0 x_0 - K dx`.
    fn first_deviation(&self, x: &[T], lqr: &[T; NU]) -> [T; NU] {
        let mut out = *lqr;
        for ((o, xi), di) in out.iter_mut().zip(x).zip(self.input_scale) {
            *o += *di * *xi;
        }
        out
    }
}
