//! The controllers a scenario can fly, by name.

/// A controller the simulator can fly.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum ControllerKind {
    /// One gain: the schedule's node nearest hover, the paper's design.
    HoverLqr,
    /// The whole schedule, interpolated at the measured scheduling variables.
    ScheduledLqr,
    /// The spec's MPC through the runtime's fixed-iteration ADMM (`f32`).
    MpcAdmm,
    /// The same MPC solved by Clarabel on the host (the reference).
    MpcClarabel,
    /// A scheduled spec's MPC at its centre node only (the single-point
    /// MPC, for comparison), through the runtime's ADMM.
    MpcAdmmPoint,
}

impl ControllerKind {
    /// The controllers a scenario flies unless it names its own: all but
    /// the single-point variant of a scheduled MPC.
    pub const DEFAULT: [ControllerKind; 4] = [
        ControllerKind::HoverLqr,
        ControllerKind::ScheduledLqr,
        ControllerKind::MpcAdmm,
        ControllerKind::MpcClarabel,
    ];

    /// Every controller, in report order.
    pub const ALL: [ControllerKind; 5] = [
        ControllerKind::HoverLqr,
        ControllerKind::ScheduledLqr,
        ControllerKind::MpcAdmm,
        ControllerKind::MpcClarabel,
        ControllerKind::MpcAdmmPoint,
    ];

    /// The name used in scenarios, on the command line and in JSON.
    pub fn name(self) -> &'static str {
        match self {
            ControllerKind::HoverLqr => "hover-lqr",
            ControllerKind::ScheduledLqr => "scheduled-lqr",
            ControllerKind::MpcAdmm => "mpc-admm",
            ControllerKind::MpcClarabel => "mpc-clarabel",
            ControllerKind::MpcAdmmPoint => "mpc-admm-point",
        }
    }

    /// Parses a name.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.name() == s)
    }

    /// Whether it needs the spec's `[mpc]` section.
    pub fn is_mpc(self) -> bool {
        matches!(
            self,
            ControllerKind::MpcAdmm | ControllerKind::MpcClarabel | ControllerKind::MpcAdmmPoint
        )
    }
}
