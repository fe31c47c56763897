//! The gain-scheduled table type emitted by `gainsched-codegen`, and the
//! control path that reads it.

use crate::constraints::InputConstraints;
use crate::coupled::CoupledBox;
use crate::interp::{blend_mat, blend_vec, Stencil};
use crate::law::feedback;
use crate::projection::{Dual, ProjectionOutcome};
use crate::scalar::{all_finite, Scalar};
use crate::status::Status;
use crate::FORMAT_VERSION;

/// A gain schedule: LQR gains and trims on a rectilinear grid of operating
/// points, plus the input constraints. Generated code holds one as a
/// `static`, written as a struct literal.
///
/// Dimensions: `NX` states, `NU` inputs, `NS` scheduling axes (at most 4;
/// more is a compile-time error in [`Schedule::lookup`] and
/// [`Schedule::control`]), `NC` constraint rows (may be 0).
///
/// Grid nodes are numbered row-major over the axes, the **last axis fastest**:
/// node `((i0 * n1) + i1) * n2 + i2` for three axes of lengths `n0, n1, n2`.
/// The tables `k`, `x_trim`, `u_trim` hold one entry per node, in that order.
#[derive(Clone, Copy, Debug)]
pub struct Schedule<T: 'static, const NX: usize, const NU: usize, const NS: usize, const NC: usize>
{
    /// Must equal [`FORMAT_VERSION`]; otherwise every call reports
    /// [`Status::INVALID_TABLE`].
    pub format_version: u32,
    /// Names of the states, in order (RoboFly: `dx, dy, dz, u, v, w, phi,
    /// theta, p, q`).
    pub state_names: [&'static str; NX],
    /// Names of the inputs, in order (RoboFly: `A, dA, Vo`).
    pub input_names: [&'static str; NU],
    /// Names of the scheduling variables, in axis order.
    pub axis_names: [&'static str; NS],
    /// Breakpoints of each axis, strictly increasing, at least one each, in
    /// the unit of that scheduling variable (e.g. m/s, rad). An axis of one
    /// breakpoint is constant.
    pub axes: [&'static [T]; NS],
    /// The gain `K` at each node (`NU x NX`, row `i` for input `i`), in input
    /// units per state unit (RoboFly: V per SI state unit).
    pub k: &'static [[[T; NX]; NU]],
    /// The trim state at each node, in state units.
    pub x_trim: &'static [[T; NX]],
    /// The trim input at each node, in input units; each satisfies
    /// `constraints` (the generator checks it, [`Schedule::validate`] too).
    pub u_trim: &'static [[T; NU]],
    /// The input limits `G u <= h`, boxes included as rows.
    pub constraints: InputConstraints<T, NU, NC>,
    /// The same limits in closed form, when the generator recognized them as
    /// lower bounds plus one coupled row (the RoboFly's `A >= 0`,
    /// `A + |dA| + |Vo| <= 250`): [`Schedule::control`] then projects with
    /// [`CoupledBox::project`], a fixed handful of operations, and keeps the
    /// active-set projection of `constraints` as the fallback should the
    /// result fail the feasibility test. `None`: the active-set projection.
    pub coupled: Option<CoupledBox<'static, T, NU>>,
}

impl<T: 'static, const NX: usize, const NU: usize, const NS: usize, const NC: usize>
    Schedule<T, NX, NU, NS, NC>
{
    /// Compile-time guard on the number of axes (the status word has four
    /// clamp bits and four non-finite bits).
    const AXES_SUPPORTED: () = assert!(NS <= 4, "a Schedule has at most 4 scheduling axes");

    /// Number of grid nodes (the product of the axis lengths), or `None` if
    /// an axis is empty or the product overflows. A `const fn`, so generated
    /// code can check it at compile time.
    #[must_use]
    pub const fn node_count(&self) -> Option<usize> {
        let mut n = 1usize;
        let mut rest: &[&[T]] = &self.axes;
        while let [axis, tail @ ..] = rest {
            if axis.is_empty() {
                return None;
            }
            n = match n.checked_mul(axis.len()) {
                Some(m) => m,
                None => return None,
            };
            rest = tail;
        }
        Some(n)
    }

    /// `true` when the format version matches, `NS <= 4`, every axis is
    /// non-empty and `k`, `x_trim`, `u_trim` each hold one entry per node.
    /// This is the part of [`Schedule::validate`] that a `const` can check:
    /// `const _: () = assert!(SCHEDULE.layout_ok());`.
    #[must_use]
    pub const fn layout_ok(&self) -> bool {
        if self.format_version != FORMAT_VERSION || NS > 4 {
            return false;
        }
        match self.node_count() {
            Some(n) => self.k.len() == n && self.x_trim.len() == n && self.u_trim.len() == n,
            None => false,
        }
    }
}

impl<T: Scalar, const NX: usize, const NU: usize, const NS: usize, const NC: usize>
    Schedule<T, NX, NU, NS, NC>
{
    /// The stencil of `s`, or `None` when the layout is inconsistent.
    fn stencil(&self, s: &[T; NS]) -> Option<(Stencil<T, NS>, Status)> {
        let () = Self::AXES_SUPPORTED;
        if self.format_version != FORMAT_VERSION {
            return None;
        }
        let (st, status) = Stencil::new(&self.axes, s)?;
        let n = st.nodes();
        (self.k.len() == n && self.x_trim.len() == n && self.u_trim.len() == n)
            .then_some((st, status))
    }

    /// Interpolates the gain `K`, the trim state and the trim input at the
    /// scheduling point `s` (axis units), multilinearly between the grid
    /// nodes that bracket it.
    ///
    /// - At a breakpoint the weight of that node is exactly 1: at a node the
    ///   outputs equal the stored values bit for bit.
    /// - Outside the grid each axis is clamped to its edge breakpoint and its
    ///   `CLAMPED_AXIS_*` bit is set.
    /// - A NaN or infinite `s[j]` is evaluated at axis `j`'s centre breakpoint
    ///   (index `(len - 1) / 2`; the other axes as usual) and sets its
    ///   `NON_FINITE_AXIS_*` bit.
    /// - If the tables are inconsistent (see [`Schedule::layout_ok`]) the
    ///   outputs are zeros and [`Status::INVALID_TABLE`] is returned.
    pub fn lookup(
        &self,
        s: &[T; NS],
        k: &mut [[T; NX]; NU],
        x_trim: &mut [T; NX],
        u_trim: &mut [T; NU],
    ) -> Status {
        let ok = match self.stencil(s) {
            Some((st, status)) => (blend_mat(&st, self.k, k)
                && blend_vec(&st, self.x_trim, x_trim)
                && blend_vec(&st, self.u_trim, u_trim))
            .then_some(status),
            None => None,
        };
        ok.unwrap_or_else(|| {
            *k = [[T::ZERO; NX]; NU];
            *x_trim = [T::ZERO; NX];
            *u_trim = [T::ZERO; NU];
            Status::INVALID_TABLE
        })
    }

    /// The scheduled, constrained LQR law: writes into `u` (input units)
    /// `u_trim(s) - K(s) (x - x_ref)` projected onto `{u : G u <= h}`.
    ///
    /// `s` is the scheduling point (axis units), `x` the state and `x_ref`
    /// the reference (state units). Never panics; the output always passes
    /// [`InputConstraints::is_feasible`] unless [`Status::INVALID_TABLE`] is
    /// returned, and:
    /// - law inside the limits: `u` is the law, no flag beyond `CLAMPED_*`;
    /// - law outside: `u` is its exact Euclidean projection (in closed form
    ///   when [`Schedule::coupled`] is given and its result passes the
    ///   feasibility test, else by the active-set method),
    ///   [`Status::LIMITED`] (with [`Status::INEXACT`] if the projection hit
    ///   its iteration limit; `u` is then feasible but not optimal);
    /// - NaN/inf in `s`, `x` or `x_ref`, or an overflowing law: `u` is the trim
    ///   input at the scheduling point (clamped; non-finite axes at their
    ///   centre breakpoint), with the `NON_FINITE_*` bits and
    ///   [`Status::FALLBACK`];
    /// - projection failure: the same trim input, [`Status::FALLBACK`].
    ///
    /// "Trim input" means the interpolated trim if it passes the feasibility
    /// test (it always does up to rounding, being a convex combination of
    /// feasible node trims), else the trim of the nearest node.
    pub fn control(&self, s: &[T; NS], x: &[T; NX], x_ref: &[T; NX], u: &mut [T; NU]) -> Status {
        let Some((st, mut status)) = self.stencil(s) else {
            *u = [T::ZERO; NU];
            return Status::INVALID_TABLE;
        };
        let mut u_tr = [T::ZERO; NU];
        if !blend_vec(&st, self.u_trim, &mut u_tr) {
            *u = [T::ZERO; NU];
            return Status::INVALID_TABLE;
        }
        if status.intersects(Status::NON_FINITE_SCHEDULE) {
            if !(all_finite(x) && all_finite(x_ref)) {
                status |= Status::NON_FINITE_STATE;
            }
            return status | Status::FALLBACK | self.safe_trim(&st, &u_tr, u);
        }
        let mut k = [[T::ZERO; NX]; NU];
        if !blend_mat(&st, self.k, &mut k) {
            *u = [T::ZERO; NU];
            return Status::INVALID_TABLE;
        }
        let mut v = [T::ZERO; NU];
        if !feedback(&k, &u_tr, x, x_ref, &mut v) {
            status |= Status::NON_FINITE_STATE | Status::FALLBACK;
            return status | self.safe_trim(&st, &u_tr, u);
        }
        // The closed form, when given, decides inside or outside itself; its
        // answer is accepted only after the test against `constraints` (the
        // exact test `v` must pass to be returned as is, the feasibility
        // test for a projected point), and the active-set projection below
        // handles whatever fails that test. A projected point is returned
        // without testing the trims: they are only used (and tested) when
        // they are the output.
        if let Some(c) = &self.coupled {
            let mut w = [T::ZERO; NU];
            if !c.project(&v, &mut w) {
                if self.constraints.contains_strictly(&v) {
                    *u = v;
                    return status;
                }
            } else if self.constraints.is_feasible(&w) {
                *u = w;
                return status | Status::LIMITED;
            }
        }
        // The dual projection needs no start: the trim input is only the
        // fallback, computed when the dual method cannot certify its answer
        // (rounding trouble), or to report a table whose trims are infeasible.
        let projected = match self.constraints.project_dual(&v, u) {
            Dual::Inside => return status,
            Dual::Projected(_) => true,
            Dual::Failed(_) => false,
        };
        let mut start = [T::ZERO; NU];
        let trim_status = self.safe_trim(&st, &u_tr, &mut start);
        if !trim_status.is_empty() {
            *u = start;
            return status | Status::FALLBACK | trim_status;
        }
        if projected {
            return status | Status::LIMITED;
        }
        match self.constraints.project_primal(&v, &start, u).outcome {
            ProjectionOutcome::Inside => {}
            ProjectionOutcome::Projected => status |= Status::LIMITED,
            ProjectionOutcome::IterationLimit => status |= Status::LIMITED | Status::INEXACT,
            ProjectionOutcome::Failed => {
                *u = start;
                status |= Status::FALLBACK;
            }
        }
        status
    }

    /// Writes the safe trim input into `out`: `interp` if feasible, else the
    /// nearest node's trim. Returns [`Status::INVALID_TABLE`] if even that
    /// fails the feasibility test (or is missing), else empty.
    fn safe_trim(&self, st: &Stencil<T, NS>, interp: &[T; NU], out: &mut [T; NU]) -> Status {
        if self.constraints.is_feasible(interp) {
            *out = *interp;
            return Status::EMPTY;
        }
        match self.u_trim.get(st.nearest_node()) {
            Some(node) => {
                *out = *node;
                if self.constraints.is_feasible(node) {
                    Status::EMPTY
                } else {
                    Status::INVALID_TABLE
                }
            }
            None => {
                *out = [T::ZERO; NU];
                Status::INVALID_TABLE
            }
        }
    }
}
