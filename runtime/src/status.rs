//! What happened during one call of the control path.

use core::fmt;
use core::ops::{BitOr, BitOrAssign};

/// A set of flags returned by [`crate::Schedule::lookup`] and
/// [`crate::Schedule::control`]: a small `Copy` bit set (no external crate).
///
/// The output is always defined; the flags say how it was obtained. Two
/// groups:
/// - informational, normal in flight: [`Status::CLAMPED`] (the scheduling
///   point left the grid) and [`Status::LIMITED`] (an input limit was active);
/// - abnormal, where the output is not the designed law: everything else (see
///   [`Status::is_ok`]).
#[derive(Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Status(u16);

impl Status {
    /// No flag: the output is the designed law, inside the grid, no limit active.
    pub const EMPTY: Status = Status(0);

    /// Scheduling axis 0 was outside its breakpoints and was clamped to the
    /// nearest edge (never set for an axis with a single breakpoint, which is
    /// constant by design).
    pub const CLAMPED_AXIS_0: Status = Status(1 << 0);
    /// As [`Status::CLAMPED_AXIS_0`], for axis 1.
    pub const CLAMPED_AXIS_1: Status = Status(1 << 1);
    /// As [`Status::CLAMPED_AXIS_0`], for axis 2.
    pub const CLAMPED_AXIS_2: Status = Status(1 << 2);
    /// As [`Status::CLAMPED_AXIS_0`], for axis 3.
    pub const CLAMPED_AXIS_3: Status = Status(1 << 3);
    /// Any axis clamped (mask of the four `CLAMPED_AXIS_*` bits).
    pub const CLAMPED: Status = Status(0x000f);

    /// Scheduling value 0 was NaN or infinite; axis 0 was evaluated at its
    /// centre breakpoint, index `(len - 1) / 2` (see the crate docs).
    pub const NON_FINITE_AXIS_0: Status = Status(1 << 4);
    /// As [`Status::NON_FINITE_AXIS_0`], for axis 1.
    pub const NON_FINITE_AXIS_1: Status = Status(1 << 5);
    /// As [`Status::NON_FINITE_AXIS_0`], for axis 2.
    pub const NON_FINITE_AXIS_2: Status = Status(1 << 6);
    /// As [`Status::NON_FINITE_AXIS_0`], for axis 3.
    pub const NON_FINITE_AXIS_3: Status = Status(1 << 7);
    /// Any scheduling value non-finite (mask of the `NON_FINITE_AXIS_*` bits).
    pub const NON_FINITE_SCHEDULE: Status = Status(0x00f0);
    /// The state `x` or the reference `x_ref` held a NaN or infinity, or the
    /// law `u_trim - K (x - x_ref)` overflowed to a non-finite value.
    pub const NON_FINITE_STATE: Status = Status(1 << 8);
    /// Any non-finite input ([`Status::NON_FINITE_SCHEDULE`] or
    /// [`Status::NON_FINITE_STATE`]).
    pub const NON_FINITE: Status = Status(0x01f0);

    /// The law's output violated `G u <= h`; the returned `u` is its Euclidean
    /// projection onto the constraint polytope, so at least one limit is active.
    pub const LIMITED: Status = Status(1 << 9);
    /// The projection reached its iteration limit (degenerate data): `u` is its
    /// last iterate, which satisfies the constraints and is closer to the law's
    /// output than the trim input, but is not the exact projection.
    pub const INEXACT: Status = Status(1 << 10);
    /// `u` is a trim input, not the law: the interpolated trim if it satisfies
    /// the constraints, else the trim of the nearest grid node. Set with
    /// [`Status::NON_FINITE`] (non-finite input), with
    /// [`Status::INVALID_TABLE`] (no feasible trim to start the projection
    /// from), or alone (the projection broke down numerically: seen only for
    /// huge finite inputs, e.g. a reference of 2.4e31 in the MPC's property
    /// test).
    pub const FALLBACK: Status = Status(1 << 11);
    /// The tables are inconsistent (lengths that do not match the axes, or a
    /// node trim outside the constraints, which the generator rules out): the
    /// outputs are zeros (bad lengths) or the nearest node's trim input, and
    /// the constraint guarantee does not hold. [`crate::Schedule::validate`]
    /// reports the cause.
    pub const INVALID_TABLE: Status = Status(1 << 12);

    /// The MPC's plan holds a state limit at its bound (or, soft, beyond
    /// it): informational, normal in flight.
    pub const STATE_LIMITED: Status = Status(1 << 13);
    /// The MPC's hard state limits cannot be met: the input is the
    /// projected LQR input, not the MPC's (set with [`Status::FALLBACK`]).
    pub const INFEASIBLE: Status = Status(1 << 14);

    /// Every flag this crate defines.
    pub const ALL: Status = Status(0x7fff);

    /// The flag for "axis `axis` clamped"; empty for `axis >= 4`.
    #[must_use]
    pub const fn clamped_axis(axis: usize) -> Status {
        if axis < 4 {
            Status(1 << axis)
        } else {
            Status::EMPTY
        }
    }

    /// The flag for "axis `axis` non-finite"; empty for `axis >= 4`.
    #[must_use]
    pub const fn non_finite_axis(axis: usize) -> Status {
        if axis < 4 {
            Status(1 << (4 + axis))
        } else {
            Status::EMPTY
        }
    }

    /// The raw bits (stable within one [`crate::FORMAT_VERSION`]; for telemetry).
    #[must_use]
    pub const fn bits(self) -> u16 {
        self.0
    }

    /// The set with exactly these bits; bits this crate does not define are dropped.
    #[must_use]
    pub const fn from_bits_truncate(bits: u16) -> Status {
        Status(bits & Status::ALL.0)
    }

    /// `true` when no flag is set.
    #[must_use]
    pub const fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// `true` when the output is the designed law: possibly clamped to the grid
    /// and possibly limited by the exact projection, but computed from finite
    /// inputs, not inexact, not a fallback, and from consistent tables.
    #[must_use]
    pub const fn is_ok(self) -> bool {
        self.0 & !(Status::CLAMPED.0 | Status::LIMITED.0 | Status::STATE_LIMITED.0) == 0
    }

    /// `true` when every flag of `other` is set in `self` (`true` for an
    /// empty `other`).
    #[must_use]
    pub const fn contains(self, other: Status) -> bool {
        self.0 & other.0 == other.0
    }

    /// `true` when `self` and `other` share a flag.
    #[must_use]
    pub const fn intersects(self, other: Status) -> bool {
        self.0 & other.0 != 0
    }

    /// The flags of either set.
    #[must_use]
    pub const fn union(self, other: Status) -> Status {
        Status(self.0 | other.0)
    }

    /// Sets the flags of `other`.
    pub fn insert(&mut self, other: Status) {
        self.0 |= other.0;
    }
}

impl BitOr for Status {
    type Output = Status;
    fn bitor(self, rhs: Status) -> Status {
        self.union(rhs)
    }
}

impl BitOrAssign for Status {
    fn bitor_assign(&mut self, rhs: Status) {
        self.insert(rhs);
    }
}

const NAMES: [(Status, &str); 15] = [
    (Status::CLAMPED_AXIS_0, "CLAMPED_AXIS_0"),
    (Status::CLAMPED_AXIS_1, "CLAMPED_AXIS_1"),
    (Status::CLAMPED_AXIS_2, "CLAMPED_AXIS_2"),
    (Status::CLAMPED_AXIS_3, "CLAMPED_AXIS_3"),
    (Status::NON_FINITE_AXIS_0, "NON_FINITE_AXIS_0"),
    (Status::NON_FINITE_AXIS_1, "NON_FINITE_AXIS_1"),
    (Status::NON_FINITE_AXIS_2, "NON_FINITE_AXIS_2"),
    (Status::NON_FINITE_AXIS_3, "NON_FINITE_AXIS_3"),
    (Status::NON_FINITE_STATE, "NON_FINITE_STATE"),
    (Status::LIMITED, "LIMITED"),
    (Status::INEXACT, "INEXACT"),
    (Status::FALLBACK, "FALLBACK"),
    (Status::INVALID_TABLE, "INVALID_TABLE"),
    (Status::STATE_LIMITED, "STATE_LIMITED"),
    (Status::INFEASIBLE, "INFEASIBLE"),
];

/// Prints the flag names joined by `|`, e.g. `Status(CLAMPED_AXIS_1 | LIMITED)`.
impl fmt::Debug for Status {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("Status(")?;
        let mut first = true;
        for (flag, name) in NAMES {
            if self.contains(flag) {
                if !first {
                    f.write_str(" | ")?;
                }
                f.write_str(name)?;
                first = false;
            }
        }
        if first {
            f.write_str("EMPTY")?;
        }
        f.write_str(")")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn masks_are_the_unions_of_their_bits() {
        let c = Status::CLAMPED_AXIS_0
            | Status::CLAMPED_AXIS_1
            | Status::CLAMPED_AXIS_2
            | Status::CLAMPED_AXIS_3;
        assert_eq!(c, Status::CLAMPED);
        let n = (0..4).fold(Status::NON_FINITE_STATE, |s, a| {
            s | Status::non_finite_axis(a)
        });
        assert_eq!(n, Status::NON_FINITE);
        let all = NAMES.iter().fold(Status::EMPTY, |s, (f, _)| s | *f);
        assert_eq!(all, Status::ALL);
        assert_eq!(Status::clamped_axis(4), Status::EMPTY);
    }

    #[test]
    fn ok_means_only_informational_flags() {
        assert!(Status::EMPTY.is_ok());
        assert!((Status::CLAMPED_AXIS_2 | Status::LIMITED).is_ok());
        assert!(!Status::FALLBACK.is_ok());
        assert!(!Status::INEXACT.is_ok());
        assert!(!(Status::NON_FINITE_AXIS_0 | Status::LIMITED).is_ok());
        assert!(Status::LIMITED.contains(Status::EMPTY));
        assert!(!Status::LIMITED.contains(Status::LIMITED | Status::FALLBACK));
        assert_eq!(Status::from_bits_truncate(0xffff), Status::ALL);
    }
}
