//! Multilinear interpolation weights on a rectilinear grid.
//!
//! A [`Stencil`] is computed once per scheduling point and then applied to
//! every table (gains, trims), so the breakpoint search runs once per axis.
//! Axes whose point sits exactly on a breakpoint (or that are clamped, constant
//! or non-finite) collapse to that single node with weight exactly `1`, so at
//! the nodes the interpolated tables equal the stored ones bit for bit.

use crate::scalar::Scalar;
use crate::status::Status;

/// Where the scheduling value falls on one axis.
#[derive(Clone, Copy, Debug)]
pub(crate) struct AxisPos<T> {
    /// Index of the lower node (the only node when `split` is false).
    lo: usize,
    /// Fraction of the way from node `lo` to node `lo + 1`, in `[0, 1]`.
    t: T,
    /// `true` when the value lies strictly between nodes `lo` and `lo + 1`.
    split: bool,
}

impl<T: Scalar> AxisPos<T> {
    fn node(lo: usize) -> Self {
        AxisPos {
            lo,
            t: T::ZERO,
            split: false,
        }
    }
}

/// Locates `s` on the strictly increasing breakpoints `b` by binary search.
///
/// Returns the position and the status flags of this axis (`axis` selects
/// which bit), or `None` for an empty axis. Outside `[b_0, b_last]` the value
/// is clamped to the edge node; a non-finite value goes to the centre node
/// `(len - 1) / 2`; an axis of one breakpoint is constant.
pub(crate) fn locate<T: Scalar>(b: &[T], s: T, axis: usize) -> Option<(AxisPos<T>, Status)> {
    let last = b.len().checked_sub(1)?;
    if !s.is_finite() {
        return Some((AxisPos::node(last / 2), Status::non_finite_axis(axis)));
    }
    if last == 0 {
        return Some((AxisPos::node(0), Status::EMPTY));
    }
    let (first_b, last_b) = (*b.first()?, *b.last()?);
    if s <= first_b {
        let st = if s < first_b {
            Status::clamped_axis(axis)
        } else {
            Status::EMPTY
        };
        return Some((AxisPos::node(0), st));
    }
    if s >= last_b {
        let st = if s > last_b {
            Status::clamped_axis(axis)
        } else {
            Status::EMPTY
        };
        return Some((AxisPos::node(last), st));
    }
    // b[0] < s < b[last]: the count of breakpoints <= s is in 1..=last, so
    // `lo` is in 0..last and b[lo] <= s < b[lo + 1]. The clamp only matters
    // for unsorted (invalid) axes, which must still not index out of range.
    let lo = b
        .partition_point(|x| *x <= s)
        .saturating_sub(1)
        .min(last - 1);
    let lo_b = *b.get(lo)?;
    let hi_b = *b.get(lo + 1)?;
    if s == lo_b {
        return Some((AxisPos::node(lo), Status::EMPTY));
    }
    let den = hi_b - lo_b;
    let mut t = (s - lo_b) / den;
    if !(den > T::ZERO && t >= T::ZERO) {
        t = T::ZERO; // unsorted axis: stay on a node rather than extrapolate
    } else if t > T::ONE {
        t = T::ONE;
    }
    Some((AxisPos { lo, t, split: true }, Status::EMPTY))
}

/// Multilinear weights of one scheduling point: up to `2^NS` grid nodes and
/// their weights (non-negative, summing to 1 up to rounding).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Stencil<T, const NS: usize> {
    pos: [AxisPos<T>; NS],
    /// Node-index stride of each axis (row-major, last axis fastest).
    stride: [usize; NS],
    /// Number of grid nodes (product of the axis lengths).
    nodes: usize,
}

impl<T: Scalar, const NS: usize> Stencil<T, NS> {
    /// Locates `s` on every axis. `None` when an axis is empty or the node
    /// count overflows `usize`.
    pub(crate) fn new(axes: &[&[T]; NS], s: &[T; NS]) -> Option<(Self, Status)> {
        let mut pos = [AxisPos::node(0); NS];
        let mut stride = [0usize; NS];
        let mut status = Status::EMPTY;
        let mut nodes = 1usize;
        for (j, ((b, sj), (p, st))) in axes
            .iter()
            .zip(s.iter())
            .zip(pos.iter_mut().zip(stride.iter_mut()))
            .enumerate()
            .rev()
        {
            let (found, flag) = locate(b, *sj, j)?;
            *p = found;
            *st = nodes;
            status |= flag;
            nodes = nodes.checked_mul(b.len())?;
        }
        Some((Stencil { pos, stride, nodes }, status))
    }

    /// Number of grid nodes the axes describe.
    pub(crate) fn nodes(&self) -> usize {
        self.nodes
    }

    /// Calls `f(node_index, weight, first)` for every node with a non-zero
    /// weight share (`first` is true for the first call). Corners whose axis
    /// collapsed to a node are skipped, so a point on a node visits one node
    /// with weight exactly 1.
    pub(crate) fn for_each_node(&self, mut f: impl FnMut(usize, T, bool)) {
        let mut first = true;
        'corner: for corner in 0..(1usize << NS) {
            let mut index = 0usize;
            let mut weight = T::ONE;
            for (j, (p, st)) in self.pos.iter().zip(self.stride.iter()).enumerate() {
                let upper = (corner >> j) & 1 == 1;
                if p.split {
                    if upper {
                        index += (p.lo + 1) * st;
                        weight *= p.t;
                    } else {
                        index += p.lo * st;
                        weight *= T::ONE - p.t;
                    }
                } else if upper {
                    continue 'corner;
                } else {
                    index += p.lo * st;
                }
            }
            f(index, weight, first);
            first = false;
        }
    }

    /// Index of the grid node nearest the point in normalized grid
    /// coordinates (per axis, the nearer of the two bracketing nodes; ties
    /// go to the lower one).
    pub(crate) fn nearest_node(&self) -> usize {
        self.pos
            .iter()
            .zip(self.stride.iter())
            .map(|(p, st)| {
                let i = if p.split && p.t > T::HALF {
                    p.lo + 1
                } else {
                    p.lo
                };
                i * st
            })
            .sum()
    }
}

/// Interpolates a table of `N`-vectors (one per node) into `out`. Returns
/// `false`, leaving `out` partly written, when the table is shorter than the
/// stencil's node indices.
pub(crate) fn blend_vec<T: Scalar, const NS: usize, const N: usize>(
    st: &Stencil<T, NS>,
    table: &[[T; N]],
    out: &mut [T; N],
) -> bool {
    let mut ok = true;
    st.for_each_node(|node, w, first| match table.get(node) {
        Some(v) => {
            for (o, x) in out.iter_mut().zip(v.iter()) {
                if first {
                    *o = w * *x;
                } else {
                    *o += w * *x;
                }
            }
        }
        None => ok = false,
    });
    ok
}

/// As [`blend_vec`], for a table of `M x N` matrices.
pub(crate) fn blend_mat<T: Scalar, const NS: usize, const N: usize, const M: usize>(
    st: &Stencil<T, NS>,
    table: &[[[T; N]; M]],
    out: &mut [[T; N]; M],
) -> bool {
    let mut ok = true;
    st.for_each_node(|node, w, first| match table.get(node) {
        Some(m) => {
            for (orow, row) in out.iter_mut().zip(m.iter()) {
                for (o, x) in orow.iter_mut().zip(row.iter()) {
                    if first {
                        *o = w * *x;
                    } else {
                        *o += w * *x;
                    }
                }
            }
        }
        None => ok = false,
    });
    ok
}

/// Interpolates a flat table of one `out.len()`-vector per grid node
/// (node-major, the nodes numbered as in [`crate::Schedule`], last axis
/// fastest) at the scheduling point `s`, multilinearly, with the same
/// arithmetic as [`crate::Schedule::lookup`] (so that a law computed here
/// from the schedule's tables is the one the schedule computes, bit for
/// bit): exact at the nodes, clamped outside the grid, a non-finite value
/// at its axis's centre breakpoint. Returns the axes' flags (clamped, non
/// finite), or [`Status::INVALID_TABLE`] with `out` zeroed when an axis is
/// empty, `NS > 4` or `table` is not `nodes * out.len()` long.
pub fn interpolate<T: Scalar, const NS: usize>(
    axes: &[&[T]; NS],
    s: &[T; NS],
    table: &[T],
    out: &mut [T],
) -> Status {
    let invalid = |out: &mut [T]| {
        out.fill(T::ZERO);
        Status::INVALID_TABLE
    };
    if NS > 4 {
        return invalid(out);
    }
    let Some((st, status)) = Stencil::new(axes, s) else {
        return invalid(out);
    };
    let len = out.len();
    if st.nodes().checked_mul(len) != Some(table.len()) {
        return invalid(out);
    }
    if blend_flat(&st, table, out) {
        status
    } else {
        invalid(out)
    }
}

/// `out = sum_k w_k table[k]` over the stencil's nodes (vectors of
/// `out.len()` entries, node-major). `false` when a node is out of range.
pub(crate) fn blend_flat<T: Scalar, const NS: usize>(
    st: &Stencil<T, NS>,
    table: &[T],
    out: &mut [T],
) -> bool {
    let len = out.len();
    let mut ok = true;
    st.for_each_node(|node, w, first| {
        let src = node
            .checked_mul(len)
            .and_then(|a| table.get(a..a.checked_add(len)?));
        match src {
            Some(v) => {
                for (o, x) in out.iter_mut().zip(v.iter()) {
                    if first {
                        *o = w * *x;
                    } else {
                        *o += w * *x;
                    }
                }
            }
            None => ok = false,
        }
    });
    ok
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn locate_brackets_clamps_and_centres() {
        let b = [0.0f64, 1.0, 3.0, 7.0];
        let (p, st) = locate(&b, 2.0, 1).expect("non-empty axis");
        assert!(p.split && p.lo == 1 && p.t == 0.5 && st.is_empty());
        let (p, st) = locate(&b, 3.0, 1).expect("non-empty axis");
        assert!(!p.split && p.lo == 2 && st.is_empty());
        let (p, st) = locate(&b, 7.0, 1).expect("non-empty axis");
        assert!(!p.split && p.lo == 3 && st.is_empty());
        let (p, st) = locate(&b, 9.0, 1).expect("non-empty axis");
        assert!(!p.split && p.lo == 3 && st == Status::CLAMPED_AXIS_1);
        let (p, st) = locate(&b, -1.0, 0).expect("non-empty axis");
        assert!(!p.split && p.lo == 0 && st == Status::CLAMPED_AXIS_0);
        let (p, st) = locate(&b, f64::NAN, 2).expect("non-empty axis");
        assert!(!p.split && p.lo == 1 && st == Status::NON_FINITE_AXIS_2);
        let (p, st) = locate(&[5.0f64], 9.0, 0).expect("non-empty axis");
        assert!(!p.split && p.lo == 0 && st.is_empty());
        assert!(locate::<f64>(&[], 0.0, 0).is_none());
    }

    #[test]
    fn unsorted_axes_do_not_index_out_of_range() {
        for b in [
            [3.0f32, 1.0, 2.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [1.0, f32::NAN, 0.0, 2.0],
        ] {
            for s in [-1.0f32, 0.5, 1.5, 2.5, 9.0] {
                if let Some((p, _)) = locate(&b, s, 0) {
                    assert!(p.lo < 4 && (!p.split || p.lo < 3));
                    assert!(p.t >= 0.0 && p.t <= 1.0);
                }
            }
        }
    }
}
