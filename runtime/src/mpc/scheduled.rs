//! The MPC scheduled over a grid of operating points: one solve per call,
//! over tables interpolated like the gains.
//!
//! # What is interpolated, and what that solves
//! A [`ScheduledMpc`] corrects the scheduled LQR: the law `u_trim(s) -
//! K(s) dx` comes from the gain schedule at the scheduling point `s` (the
//! caller's [`Law`], for instance from [`crate::Schedule::lookup`]), so that
//! without an active limit the scheduled MPC is the scheduled LQR, exactly,
//! everywhere. The QP's own tables are designed at the nodes of the MPC's
//! grid (a sub-grid of the schedule's, or the same) and interpolated
//! multilinearly at `s`, each entry on its own; tables that are the same at
//! every node are stored once ([`Varies`] says which are stored per node).
//!
//! The call then solves, exactly (the polish ends on the optimality
//! conditions of the problem its tables define), the QP that the
//! interpolated tables define:
//! - the signals `y = S~(s) c~ + T(s) dx`, with `S~` and `T` interpolated,
//!   so the predictions are the multilinear interpolation of the nodes';
//! - the cost `sum_j c~_j' (L_j(s) L_j(s)')^-1 c~_j`, with `L` the
//!   interpolated factors: the inverse Hessian blocks are `L(s) L(s)'`,
//!   positive definite whatever the weights (a convex combination of lower
//!   triangular factors with positive diagonals has a positive diagonal);
//! - the actuator rows' slacks `h - G u_trim(s)` of the law's trim, which
//!   is a convex combination of feasible node trims, so the actuator
//!   limits hold at every `s` (and the final projection enforces them
//!   whatever the iterate);
//! - the splitting matrix `kkt_inverse(s)`, interpolated too, is not the
//!   inverse of the interpolated KKT matrix: the ADMM then runs on the QP
//!   whose Hessian `kkt_inverse(s)^-1 - sigma I - rho A~'A~` that matrix
//!   defines, and serves as the polish's start only; the polish's answer
//!   depends on the start only through the active set it finds.
//!
//! # Cost
//! The interpolation is `2^d` multiply-adds per stored entry (4 for two
//! axes), once per solve; the solve is [`Mpc::solve_with`]'s. Between
//! solves [`ScheduledMpc::apply_with`] needs the law only.

use super::layout::{Layout, TABLES};
use super::{AdmmMemory, Mpc, MpcSolve, ProjectFn};
use crate::interp::{blend_flat, Stencil};
use crate::scalar::Scalar;
use crate::status::Status;
use crate::FORMAT_VERSION;

/// Which tables a [`ScheduledMpc`] stores per node (a bit set); the
/// others are stored once, in [`ScheduledMpc::shared`]. A node's data holds
/// its varying tables one after the other, in the order of the bits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Varies(pub u8);

impl Varies {
    /// No table varies.
    pub const NONE: Varies = Varies(0);
    /// [`Mpc::input_scale`].
    pub const INPUT_SCALE: Varies = Varies(1);
    /// [`Mpc::row_scale`].
    pub const ROW_SCALE: Varies = Varies(1 << 1);
    /// [`Mpc::penalty`] (soft state rows).
    pub const PENALTY: Varies = Varies(1 << 2);
    /// [`Mpc::signal_gain`].
    pub const SIGNAL_GAIN: Varies = Varies(1 << 3);
    /// [`Mpc::signal_state`].
    pub const SIGNAL_STATE: Varies = Varies(1 << 4);
    /// [`Mpc::kkt_inverse`].
    pub const KKT_INVERSE: Varies = Varies(1 << 5);
    /// [`Mpc::hessian_factor`].
    pub const HESSIAN_FACTOR: Varies = Varies(1 << 6);

    /// Both sets.
    #[must_use]
    pub const fn union(self, other: Varies) -> Varies {
        Varies(self.0 | other.0)
    }

    /// `true` when table `i` (in bit order) varies.
    #[must_use]
    pub const fn has(self, i: usize) -> bool {
        i < TABLES && (self.0 >> i) & 1 == 1
    }
}

/// The law the scheduled MPC corrects, at the scheduling point (from the
/// gain schedule, e.g. [`crate::Schedule::lookup`]).
#[derive(Clone, Copy, Debug)]
pub struct Law<'l, T, const NU: usize> {
    /// `K(s)`, `NU x nx`, row-major.
    pub gain: &'l [T],
    /// `x_trim(s)` (`nx`).
    pub x_trim: &'l [T],
    /// `u_trim(s)`; must satisfy the actuator limits.
    pub u_trim: [T; NU],
}

/// An MPC whose tables are scheduled over a rectilinear grid of `NS` axes
/// (see the module docs). Generated code holds one as a `static`.
#[derive(Clone, Copy, Debug)]
pub struct ScheduledMpc<'a, T, const NU: usize, const NC: usize, const NS: usize> {
    /// Must equal [`FORMAT_VERSION`].
    pub format_version: u32,
    /// The MPC grid's breakpoints per axis, strictly increasing, in the
    /// scheduling variables' units (the schedule's axes, or some of their
    /// breakpoints).
    pub axes: [&'a [T]; NS],
    /// The tables stored per node.
    pub varies: Varies,
    /// The varying tables of every node, node-major (last axis fastest),
    /// [`ScheduledMpc::node_len`] entries per node.
    pub nodes: &'a [T],
    /// Everything else: the shared tables and the settings. Its tables
    /// that [`ScheduledMpc::varies`] names are empty; its `gain`, `x_trim`,
    /// `u_trim` and `input_slack` (those of one node, which give the
    /// sizes) are replaced by the law's.
    pub shared: Mpc<'a, T, NU, NC>,
}

impl<T, const NU: usize, const NC: usize, const NS: usize> ScheduledMpc<'_, T, NU, NC, NS> {
    /// Entries per node, or `None` when the layout is inconsistent: the
    /// shared tables' sizes (see [`Mpc::dims`]), a varying table not empty
    /// in [`ScheduledMpc::shared`], an empty axis, more than 4 axes, or
    /// [`ScheduledMpc::nodes`] not one node's data per grid node.
    #[must_use]
    pub const fn node_len(&self) -> Option<usize> {
        match self.sized() {
            Some((_, len)) => Some(len),
            None => None,
        }
    }

    /// The shared part's layout and [`ScheduledMpc::node_len`].
    const fn sized(&self) -> Option<(Layout, usize)> {
        let s = &self.shared;
        if self.format_version != FORMAT_VERSION || NS > 4 {
            return None;
        }
        let Some(l) = s.layout() else {
            return None;
        };
        let given = [
            s.input_scale.len(),
            s.row_scale.len(),
            s.penalty.len(),
            s.signal_gain.len(),
            s.signal_state.len(),
            s.kkt_inverse.len(),
            s.hessian_factor.len(),
        ];
        let mut len = 0usize;
        let mut i = 0;
        let (mut g, mut w): (&[usize], &[usize]) = (&given, &l.lengths);
        while let ([gi, g_rest @ ..], [wi, w_rest @ ..]) = (g, w) {
            if self.varies.has(i) {
                if *gi != 0 {
                    return None;
                }
                len += *wi;
            } else if *gi != *wi && !(i == 2 && *gi == 0) {
                // (an empty penalty: hard state rows)
                return None;
            }
            (g, w) = (g_rest, w_rest);
            i += 1;
        }
        if s.gain.len() != l.gain || s.state_rows.len() != l.state_rows {
            return None;
        }
        let mut nodes = 1usize;
        let mut rest: &[&[T]] = &self.axes;
        while let [axis, tail @ ..] = rest {
            if axis.is_empty() {
                return None;
            }
            nodes = match nodes.checked_mul(axis.len()) {
                Some(n) => n,
                None => return None,
            };
            rest = tail;
        }
        match nodes.checked_mul(len) {
            Some(total) if total == self.nodes.len() => Some((l, len)),
            _ => None,
        }
    }

    /// `true` when [`ScheduledMpc::node_len`] accepts the layout (generated
    /// code asserts it at compile time).
    #[must_use]
    pub const fn layout_ok(&self) -> bool {
        self.node_len().is_some()
    }
}

impl<T: Scalar, const NU: usize, const NC: usize, const NS: usize> ScheduledMpc<'_, T, NU, NC, NS> {
    /// The MPC at the law's point over the (already interpolated) node
    /// tables `blend`: the shared tables, the law's gain and trims, the
    /// actuator slacks `h - G u_trim` of the law's trim. `None` when the
    /// layout is inconsistent or `blend` is not [`ScheduledMpc::node_len`]
    /// long.
    #[must_use]
    pub fn with_law<'b>(
        &'b self,
        law: &Law<'b, T, NU>,
        blend: &'b [T],
    ) -> Option<Mpc<'b, T, NU, NC>> {
        let (l, len) = self.sized()?;
        self.assemble(law, blend, &l, len)
    }

    /// [`ScheduledMpc::with_law`] for a known layout `l` and node length.
    fn assemble<'b>(
        &'b self,
        law: &Law<'b, T, NU>,
        blend: &'b [T],
        l: &Layout,
        len: usize,
    ) -> Option<Mpc<'b, T, NU, NC>> {
        if blend.len() != len {
            return None;
        }
        let mut m: Mpc<'b, T, NU, NC> = self.shared;
        m.x_trim = law.x_trim;
        m.gain = law.gain;
        m.u_trim = law.u_trim;
        for (i, (o, (g, h))) in m
            .input_slack
            .iter_mut()
            .zip(m.constraints.g.iter().zip(m.constraints.h.iter()))
            .enumerate()
        {
            if i < m.input_rows {
                let mut b = *h;
                for (gi, ui) in g.iter().zip(law.u_trim.iter()) {
                    b -= *gi * *ui;
                }
                *o = b;
            }
        }
        let mut rest = blend;
        for (i, n) in l.lengths.iter().enumerate() {
            if !self.varies.has(i) {
                continue;
            }
            let (table, tail) = rest.split_at_checked(*n)?;
            rest = tail;
            match i {
                0 => m.input_scale = table,
                1 => m.row_scale = table,
                2 => m.penalty = table,
                3 => m.signal_gain = table,
                4 => m.signal_state = table,
                5 => m.kkt_inverse = table,
                _ => m.hessian_factor = table,
            }
        }
        Some(m)
    }

    /// Interpolates the node tables at `s` into `blend` and returns the MPC
    /// there ([`ScheduledMpc::with_law`]) with the axes' flags (clamped, non
    /// finite; a non-finite value is evaluated at its axis's centre node).
    /// `None` with [`Status::INVALID_TABLE`] when the layout is
    /// inconsistent.
    pub fn at<'b>(
        &'b self,
        s: &[T; NS],
        law: &Law<'b, T, NU>,
        blend: &'b mut [T],
    ) -> (Option<Mpc<'b, T, NU, NC>>, Status) {
        let Some((l, len)) = self.sized() else {
            return (None, Status::INVALID_TABLE);
        };
        let Some((st, status)) = Stencil::new(&self.axes, s) else {
            return (None, Status::INVALID_TABLE);
        };
        if blend.len() != len || !blend_flat(&st, self.nodes, blend) {
            return (None, Status::INVALID_TABLE);
        }
        let blend: &'b [T] = blend;
        match self.assemble(law, blend, &l, len) {
            Some(m) => (Some(m), status),
            None => (None, Status::INVALID_TABLE),
        }
    }

    /// The scheduled MPC's first input at the scheduling point `s` (the
    /// law's), for state `x` and reference `x_ref`: the tables interpolated
    /// into `blend` ([`ScheduledMpc::node_len`] entries, caller-owned),
    /// then [`Mpc::solve_with`], with the axes' flags added. A non-finite
    /// `s` gives the law's trim input, [`Status::FALLBACK`] and drops the
    /// plan, as [`crate::Schedule::control`] does. Never panics, never
    /// allocates; [`Status::INVALID_TABLE`] (and `u` the law's trim, or
    /// zeros if that is infeasible) for an inconsistent layout.
    #[allow(clippy::too_many_arguments)]
    pub fn solve_with<W: AdmmMemory<T> + ?Sized>(
        &self,
        s: &[T; NS],
        law: &Law<'_, T, NU>,
        x: &[T],
        x_ref: &[T],
        mem: &mut W,
        blend: &mut [T],
        u: &mut [T; NU],
        project: ProjectFn<T, NU, NC>,
    ) -> MpcSolve {
        let (mpc, status) = self.at(s, law, blend);
        let Some(mpc) = mpc else {
            return self.invalid(law, u);
        };
        if status.intersects(Status::NON_FINITE_SCHEDULE) {
            *mem.parts().warm = false;
            return match self.safe_trim(law, u) {
                Some(()) => MpcSolve {
                    status: status | Status::FALLBACK,
                    iterations: 0,
                },
                None => self.invalid(law, u),
            };
        }
        let mut r = mpc.solve_with(x, x_ref, mem, u, project);
        r.status |= status;
        r
    }

    /// The input between solves: [`Mpc::apply_with`] with the law (the
    /// scheduled LQR plus the last plan's first correction) over the node
    /// tables the last solve interpolated into `blend`.
    #[allow(clippy::too_many_arguments)]
    pub fn apply_with<W: AdmmMemory<T> + ?Sized>(
        &self,
        law: &Law<'_, T, NU>,
        x: &[T],
        x_ref: &[T],
        mem: &mut W,
        blend: &[T],
        u: &mut [T; NU],
        project: ProjectFn<T, NU, NC>,
    ) -> Status {
        match self.with_law(law, blend) {
            Some(m) => m.apply_with(x, x_ref, mem, u, project),
            None => self.invalid(law, u).status,
        }
    }

    /// `u` = the law's trim when it is feasible.
    fn safe_trim(&self, law: &Law<'_, T, NU>, u: &mut [T; NU]) -> Option<()> {
        if self.shared.constraints.is_feasible(&law.u_trim) {
            *u = law.u_trim;
            Some(())
        } else {
            None
        }
    }

    fn invalid(&self, law: &Law<'_, T, NU>, u: &mut [T; NU]) -> MpcSolve {
        if self.safe_trim(law, u).is_none() {
            *u = [T::ZERO; NU];
        }
        MpcSolve {
            status: Status::INVALID_TABLE,
            iterations: 0,
        }
    }
}
