//! The sizes of an MPC's tables, checked at compile time by generated
//! code ([`Mpc::dims`], [`Mpc::layout_ok`]) and shared with the scheduled
//! MPC, whose node tables have the lengths [`Layout::lengths`] gives.

use super::{Mpc, MpcDims};
use crate::FORMAT_VERSION;

/// The tables of an [`Mpc`] that a scheduled MPC may store per node, in
/// the order of their bits in [`crate::Varies`] and in a node's data.
pub(crate) const TABLES: usize = 7;

/// The lengths of a table set's [`TABLES`] tables
/// (`input_scale`, `row_scale`, `penalty` of soft rows, `signal_gain`,
/// `signal_state`, `kkt_inverse`, `hessian_factor`), plus the gain's and
/// the state rows'.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Layout {
    /// The lengths of the tables, in [`crate::Varies`] order (the penalty's
    /// is that of soft rows, `N rs`).
    pub lengths: [usize; TABLES],
    /// `NU nx`.
    pub gain: usize,
    /// `rs ns`.
    pub state_rows: usize,
}

/// The layout of `horizon` blocks over `nx` states with `limited` states
/// limited by `rs` rows and `input_rows` actuator rows (of `NC`), or `None`
/// when a size is zero, out of range or overflows (see [`Mpc::dims`]).
pub(crate) const fn layout<const NU: usize, const NC: usize>(
    format_version: u32,
    horizon: usize,
    nx: usize,
    limited: &[u8],
    rs: usize,
    input_rows: usize,
) -> Option<Layout> {
    let (n, ns) = (horizon, limited.len());
    if format_version != FORMAT_VERSION
        || n == 0
        || nx == 0
        || NU == 0
        || NU > 16
        || input_rows == 0
        || input_rows > NC
        || nx > 255
    {
        return None;
    }
    let mut rest = limited;
    while let [first, tail @ ..] = rest {
        if *first as usize >= nx {
            return None;
        }
        rest = tail;
    }
    let ny = ns + NU;
    let rpb = rs + input_rows;
    let (Some(nv), Some(nr), Some(nsig)) =
        (n.checked_mul(NU), n.checked_mul(rpb), n.checked_mul(ny))
    else {
        return None;
    };
    // block-causal S~: ny NU N (N + 1) / 2 entries
    let Some(tri) = (match n.checked_add(1) {
        Some(n1) => n.checked_mul(n1),
        None => None,
    }) else {
        return None;
    };
    let Some(sg) = (tri / 2).checked_mul(ny * NU) else {
        return None;
    };
    let (Some(st), Some(kk)) = (nsig.checked_mul(nx), nv.checked_mul(nv)) else {
        return None;
    };
    let (Some(pen), Some(gain), Some(rows), Some(hf)) = (
        n.checked_mul(rs),
        NU.checked_mul(nx),
        rs.checked_mul(ns),
        nv.checked_mul(NU),
    ) else {
        return None;
    };
    Some(Layout {
        lengths: [nv, nr, pen, sg, st, kk, hf],
        gain,
        state_rows: rows,
    })
}

impl<T, const NU: usize, const NC: usize> Mpc<'_, T, NU, NC> {
    /// The layout these tables declare (from the horizon, the trim state,
    /// the limited states, the state bounds and the actuator rows), before
    /// any table length is checked.
    pub(crate) const fn layout(&self) -> Option<Layout> {
        layout::<NU, NC>(
            self.format_version,
            self.horizon,
            self.x_trim.len(),
            self.limited,
            self.state_bounds.len(),
            self.input_rows,
        )
    }

    /// The sizes, or `None` when the tables are inconsistent: a wrong
    /// format version, `N`, `nx`, `NU` or the actuator rows zero, `NU >
    /// 16`, a limited state out of range, or a table length that does not
    /// match. A `const fn`, so generated code asserts it at compile time.
    ///
    /// The same sizes as `layout` in this module, written out again: through its
    /// returned struct the firmware's solve grew by 510 bytes of flash
    /// (the single-point image has 152 to spare), so the two are kept in
    /// step by the scheduled MPC's tests instead (a node's tables of the
    /// shipped MPC must fill `node_len` exactly).
    #[must_use]
    pub const fn dims(&self) -> Option<MpcDims> {
        let (n, nx, ns) = (self.horizon, self.x_trim.len(), self.limited.len());
        let rs = self.state_bounds.len();
        if self.format_version != FORMAT_VERSION
            || n == 0
            || nx == 0
            || NU == 0
            || NU > 16
            || self.input_rows == 0
            || self.input_rows > NC
            || nx > 255
        {
            return None;
        }
        let mut rest = self.limited;
        while let [first, tail @ ..] = rest {
            if *first as usize >= nx {
                return None;
            }
            rest = tail;
        }
        let ny = ns + NU;
        let rpb = rs + self.input_rows;
        let (Some(nv), Some(nr), Some(nsig)) =
            (n.checked_mul(NU), n.checked_mul(rpb), n.checked_mul(ny))
        else {
            return None;
        };
        // block-causal S~: ny NU N (N + 1) / 2 entries
        let Some(tri) = (match n.checked_add(1) {
            Some(n1) => n.checked_mul(n1),
            None => None,
        }) else {
            return None;
        };
        let Some(sg) = (tri / 2).checked_mul(ny * NU) else {
            return None;
        };
        let (Some(st), Some(kk)) = (nsig.checked_mul(nx), nv.checked_mul(nv)) else {
            return None;
        };
        let (Some(pen), Some(gain), Some(rows)) =
            (n.checked_mul(rs), NU.checked_mul(nx), rs.checked_mul(ns))
        else {
            return None;
        };
        let penalty_ok = self.penalty.is_empty() || self.penalty.len() == pen;
        let ok = self.gain.len() == gain
            && self.input_scale.len() == nv
            && self.state_rows.len() == rows
            && self.row_scale.len() == nr
            && penalty_ok
            && self.signal_gain.len() == sg
            && self.signal_state.len() == st
            && self.kkt_inverse.len() == kk
            && self.hessian_factor.len() == n * NU * NU;
        if ok {
            Some(MpcDims {
                nx,
                nv,
                nr,
                ns: nsig,
                ny,
                rs,
                rpb,
            })
        } else {
            None
        }
    }

    /// `true` when [`Mpc::dims`] accepts the tables.
    #[must_use]
    pub const fn layout_ok(&self) -> bool {
        self.dims().is_some()
    }
}
