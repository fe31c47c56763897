//! The firmware example's test vectors, and the report of their results that
//! both sides print.
//!
//! This one file is included (`#[path]`) by the firmware
//! (`examples/firmware/src/main.rs`, run in QEMU) and by the host comparison
//! (`examples/firmware_compare.rs`), each next to a module `schedule` that
//! holds the RoboFly envelope tables. Both run [`report`]: the firmware
//! prints it over semihosting, the host into a string, and the two texts
//! must be equal. Every float is printed as the hex of its bits and every
//! status as its bits, so equal text means bit-identical results.
//!
//! The tables' own digest is the first line, so a firmware built from other
//! tables than the host's (a stale checked-in schedule) is reported as such
//! rather than as a numerical difference.

use super::schedule::{self, NU, NX};
use core::fmt::{self, Display, Write};
use gainsched_runtime::MpcSolve;

/// The calls under test. In the firmware, the functions of the controller
/// crates (`examples/firmware/lqr`, `examples/firmware/mpc`), where the
/// runtime's generic code is instantiated once and compiled at those crates'
/// opt-level, the same code that `bench.rs` counts; on the host, the same
/// runtime calls on the host's tables.
#[cfg(target_os = "none")]
mod calls {
    pub use gainsched_firmware_lqr::control;
    pub use gainsched_firmware_mpc::{apply, planned_correction, solve};
}

/// The calls under test (see the firmware's `calls`).
#[cfg(not(target_os = "none"))]
mod calls {
    use super::schedule::{self, MpcWorkspace, NS, NU, NX};
    use gainsched_runtime::{MpcSolve, Status};

    pub fn control(s: &[f32; NS], x: &[f32; NX], x_ref: &[f32; NX], u: &mut [f32; NU]) -> Status {
        schedule::SCHEDULE.control(s, x, x_ref, u)
    }

    pub fn solve(
        x: &[f32; NX],
        x_ref: &[f32; NX],
        ws: &mut MpcWorkspace,
        u: &mut [f32; NU],
    ) -> MpcSolve {
        schedule::MPC.solve(x, x_ref, ws, u)
    }

    pub fn apply(
        x: &[f32; NX],
        x_ref: &[f32; NX],
        ws: &mut MpcWorkspace,
        u: &mut [f32; NU],
    ) -> Status {
        schedule::MPC.apply(x, x_ref, ws, u)
    }

    pub fn planned_correction(ws: &mut MpcWorkspace, j: usize) -> Option<[f32; NU]> {
        schedule::MPC.planned_correction(ws, j)
    }
}

/// State indices of the RoboFly controller vector
/// `[dx, dy, dz, u, v, w, phi, theta, p, q]` (SI units: m, m/s, rad, rad/s).
const DX: usize = 0;
const DY: usize = 1;
const DZ: usize = 2;
const U: usize = 3;
const V: usize = 4;
const W: usize = 5;
const PHI: usize = 6;
const THETA: usize = 7;
const P: usize = 8;
const Q: usize = 9;

/// One test case: a state and a reference.
pub struct Vector {
    /// Name in the report (no spaces).
    pub name: &'static str,
    /// State, SI units. The scheduling point is `(u, theta) = (x[3], x[7])`,
    /// as a flight controller would take it.
    pub x: [f32; NX],
    /// Reference state, SI units.
    pub x_ref: [f32; NX],
}

impl Vector {
    /// The scheduling variables `(u, theta)` of the envelope.
    pub fn schedule_point(&self) -> [f32; 2] {
        [self.x[U], self.x[THETA]]
    }
}

const ZERO: [f32; NX] = [0.0; NX];

/// `base` with the entries `set` replaced.
const fn with(mut base: [f32; NX], set: &[(usize, f32)]) -> [f32; NX] {
    let mut i = 0;
    while i < set.len() {
        base[set[i].0] = set[i].1;
        i += 1;
    }
    base
}

const fn vector(name: &'static str, x: [f32; NX], x_ref: [f32; NX]) -> Vector {
    Vector { name, x, x_ref }
}

/// 10, 15, 25 and 29 degrees, and the grid's edge of 30 degrees, in radians
/// (the `f32` nearest to the exact value, which for 15 and 30 degrees is the
/// breakpoint's).
const DEG10: f32 = 0.174_532_92;
const DEG15: f32 = 0.261_799_4;
const DEG25: f32 = 0.436_332_3;
const DEG29: f32 = 0.506_145_5;
const DEG30: f32 = core::f32::consts::FRAC_PI_6;

/// The envelope's grid is `u` in -0.5..0.5 m/s by `theta` in -30..30 deg
/// (9 x 9 nodes); the MPC sits at hover, with the tilt limited to an octagon
/// inscribed in the 30 deg cone (27.88 deg from the origin to its edges).
/// With positions weighted in millimetres the hover gain asks for 28 V of
/// `A` per m/s of sink, so a 4.3 m/s sink saturates the 250 V limit (the
/// `saturate-*` vectors go far beyond, and off the grid); the MPC's tilt
/// limit binds for a plan that tilts towards a far position (30 cm away
/// already) or is carried beyond 27.88 deg by large rates.
pub const VECTORS: &[Vector] = &[
    vector("hover-trim", ZERO, ZERO),
    // inside a cell, limits inactive (the runtime bench's step)
    vector(
        "inside-3cm",
        with(ZERO, &[(DX, 0.03), (U, 0.2), (THETA, DEG10)]),
        ZERO,
    ),
    vector(
        "inside-cell",
        with(ZERO, &[(DZ, -0.02), (U, -0.31), (THETA, -0.2), (P, 0.1)]),
        with(ZERO, &[(U, -0.31), (THETA, -0.2)]),
    ),
    // exactly on a node, at the reference: the node's trim input
    vector(
        "on-node",
        with(ZERO, &[(U, 0.25), (THETA, DEG15)]),
        with(ZERO, &[(U, 0.25), (THETA, DEG15)]),
    ),
    // on the grid's edge and corner
    vector(
        "edge-u-max",
        with(ZERO, &[(DY, 0.01), (U, 0.5), (THETA, 0.1)]),
        with(ZERO, &[(U, 0.5), (THETA, 0.1)]),
    ),
    vector(
        "edge-corner",
        with(ZERO, &[(DZ, 0.05), (U, -0.5), (THETA, -DEG30)]),
        with(ZERO, &[(U, -0.5), (THETA, -DEG30)]),
    ),
    // outside the grid: clamped
    vector(
        "outside-u",
        with(ZERO, &[(DX, -0.02), (U, 0.9), (THETA, 0.05)]),
        ZERO,
    ),
    vector("outside-both", with(ZERO, &[(U, -2.0), (THETA, 1.0)]), ZERO),
    // the MPC's tilt limit: a 1 m position error, the tilt near the 30 deg
    // cone (inside it, and beyond it: soft rows), large attitude rates, and
    // a reference 1 m away
    vector("pos-1m", with(ZERO, &[(DX, 1.0)]), ZERO),
    vector("pos-1m-diag", with(ZERO, &[(DX, -0.7), (DY, 0.7)]), ZERO),
    vector("tilt-25deg", with(ZERO, &[(PHI, DEG25), (P, 20.0)]), ZERO),
    vector(
        "tilt-29deg-rate",
        with(ZERO, &[(PHI, DEG29), (P, 40.0)]),
        ZERO,
    ),
    vector(
        "tilt-beyond",
        with(ZERO, &[(PHI, -0.45), (THETA, 0.4), (Q, 1.0)]),
        ZERO,
    ),
    vector("rates-large", with(ZERO, &[(P, 60.0), (Q, -60.0)]), ZERO),
    vector(
        "ref-1m",
        with(ZERO, &[(V, 0.1), (THETA, DEG10)]),
        with(ZERO, &[(DY, 1.0)]),
    ),
    // saturating: above the 250 V limits, below A >= 0, and outside the grid
    vector(
        "saturate-high",
        with(ZERO, &[(W, -150.0), (PHI, 2.0)]),
        ZERO,
    ),
    vector("saturate-low", with(ZERO, &[(W, 150.0), (PHI, -2.0)]), ZERO),
    // saturating inside a cell: the full interpolation and the projection
    vector(
        "saturate-cell",
        with(ZERO, &[(U, 0.2), (W, -150.0), (PHI, 2.0), (THETA, DEG10)]),
        ZERO,
    ),
    vector(
        "saturate-outside",
        with(ZERO, &[(U, 0.8), (W, -200.0), (PHI, 2.5), (THETA, -0.7)]),
        ZERO,
    ),
    // both kinds of MPC limit at once: a sink the actuators cannot stop
    // and a 1 m position error that the tilt limit holds back
    vector(
        "sink-and-pos-1m",
        with(ZERO, &[(DX, 1.0), (W, -10.0)]),
        ZERO,
    ),
    // huge but finite: a finite law far outside the limits, projected;
    // the largest finite state entry, whose law overflows
    vector("huge-finite", with(ZERO, &[(W, -1.0e30)]), ZERO),
    vector("huge-state", with(ZERO, &[(W, f32::MAX)]), ZERO),
    // not finite: NaN state, NaN scheduling variable, infinite reference,
    // a law that overflows
    vector("nan-state", with(ZERO, &[(DX, f32::NAN)]), ZERO),
    vector("nan-theta", with(ZERO, &[(THETA, f32::NAN)]), ZERO),
    vector("inf-ref", ZERO, with(ZERO, &[(DZ, f32::INFINITY)])),
    vector("overflow", with(ZERO, &[(PHI, f32::MAX)]), ZERO),
];

/// The closed-loop-like MPC trajectories: the loop of a flight controller,
/// a solve every [`schedule::MPC_EVERY`] ticks (warm-started) and
/// `MPC.apply` on the ticks between. They run without a plant
/// model: the state starts at [`TRAJECTORY_START`] (a 1 m position error,
/// the tilt near the limit, large rates, a sink that saturates the
/// actuators) and its deviation shrinks by [`TRAJECTORY_DECAY`] per tick,
/// the sequence of states a recovering flight would feed the controller,
/// from limited to unconstrained.
pub const TRAJECTORY_TICKS: usize = 96;
/// First state of the trajectories.
pub const TRAJECTORY_START: [f32; NX] = with(
    ZERO,
    &[(DX, 1.0), (W, -8.0), (PHI, DEG25), (P, 3.0), (Q, -2.0)],
);
/// Factor of the deviation per tick.
pub const TRAJECTORY_DECAY: f32 = 0.96;
/// The second trajectory's glitches: at these ticks the state read is
/// replaced (a NaN between solves, which drops the plan, then a huge entry
/// on a solve tick, then an infinite one between solves).
const GLITCHES: [(usize, usize, f32); 3] = [
    (11, DX, f32::NAN),
    (24, W, f32::MAX),
    (30, Q, f32::INFINITY),
];

/// First line of [`report`].
pub const BEGIN: &str = "results begin";
/// Last line of [`report`].
pub const END: &str = "results end";

/// Writes one line per result, between [`BEGIN`] and [`END`]:
///
/// ```text
/// tables <fnv1a-32 of every table's bits>
/// lqr <name> u=<A>,<dA>,<Vo> status=<bits>          scheduled LQR step
/// mpc-cold <name> u=... status=... iterations=<n> plan=<p>
///                                                  MPC solve, workspace reset
/// mpc-apply-cold <name> u=... status=...           MPC.apply, workspace reset (no plan)
/// mpc-warm <name> u=... status=... iterations=<n> plan=<p>
///                                                  MPC solve, one workspace for all vectors in order
/// mpc-warm-apply <name> u=... status=...           MPC.apply after that solve, at 0.95 x
/// mpc-traj <tick>:solve u=... status=... iterations=<n> plan=<p>
/// mpc-traj <tick>:apply u=... status=...           the trajectory's loop
/// mpc-glitch <tick>:solve|apply ...                the same loop with glitches
/// ```
///
/// `u` entries are the `f32` bits in hex, `status` the [`Status`] bits in
/// hex, `plan` the FNV-1a digest of the bits of every block's planned
/// correction (`MPC.planned_correction`), or `none` when the workspace holds
/// no plan.
///
/// The host's entry point; the firmware calls [`report_with`] with its
/// static workspace.
///
/// [`Status`]: gainsched_runtime::Status
#[cfg_attr(target_os = "none", allow(dead_code))]
pub fn report<O: Write>(out: &mut O) -> fmt::Result {
    let mut ws = schedule::MpcWorkspace::new();
    report_with(out, &mut ws)
}

/// [`report`] with the MPC workspace `ws` (reset before use), not generic
/// (one copy in the image).
#[inline(never)]
pub fn report_with(out: &mut dyn Write, ws: &mut schedule::MpcWorkspace) -> fmt::Result {
    out.write_str(BEGIN)?;
    out.write_str("\n")?;
    writeln!(out, "tables {:08x}", tables_digest())?;
    for v in VECTORS {
        let mut u = [0.0f32; NU];
        let status = calls::control(&v.schedule_point(), &v.x, &v.x_ref, &mut u);
        line(out, "lqr", &Name(v.name), &u, status.bits())?;
    }
    // one workspace, reset for the cold calls
    for v in VECTORS {
        ws.reset();
        let mut u = [0.0f32; NU];
        let r = calls::solve(&v.x, &v.x_ref, ws, &mut u);
        solved(out, "mpc-cold", &Name(v.name), &u, r, ws)?;
    }
    for v in VECTORS {
        ws.reset();
        let mut u = [0.0f32; NU];
        let status = calls::apply(&v.x, &v.x_ref, ws, &mut u);
        line(out, "mpc-apply-cold", &Name(v.name), &u, status.bits())?;
    }
    ws.reset();
    for v in VECTORS {
        let mut u = [0.0f32; NU];
        let r = calls::solve(&v.x, &v.x_ref, ws, &mut u);
        solved(out, "mpc-warm", &Name(v.name), &u, r, ws)?;
        let mut next = v.x;
        for xi in &mut next {
            *xi *= 0.95;
        }
        let status = calls::apply(&next, &v.x_ref, ws, &mut u);
        line(out, "mpc-warm-apply", &Name(v.name), &u, status.bits())?;
    }
    ws.reset();
    trajectory(out, "mpc-traj", &[], ws)?;
    ws.reset();
    trajectory(out, "mpc-glitch", &GLITCHES, ws)?;
    out.write_str(END)?;
    out.write_str("\n")
}

/// The loop along the trajectory, with the state replaced at the
/// `glitches` `(tick, index, value)`.
#[inline(never)]
fn trajectory(
    out: &mut dyn Write,
    kind: &str,
    glitches: &[(usize, usize, f32)],
    ws: &mut schedule::MpcWorkspace,
) -> fmt::Result {
    let mut x = TRAJECTORY_START;
    for tick in 0..TRAJECTORY_TICKS {
        let mut read = x;
        for (at, i, value) in glitches {
            if *at == tick {
                read[*i] = *value;
            }
        }
        let mut u = [0.0f32; NU];
        if tick % schedule::MPC_EVERY == 0 {
            let r = calls::solve(&read, &ZERO, ws, &mut u);
            solved(out, kind, &Tick(tick, "solve"), &u, r, ws)?;
        } else {
            let status = calls::apply(&read, &ZERO, ws, &mut u);
            line(out, kind, &Tick(tick, "apply"), &u, status.bits())?;
        }
        for xi in &mut x {
            *xi *= TRAJECTORY_DECAY;
        }
    }
    Ok(())
}

/// A vector's name, written as is (`str`'s `Display` pads).
struct Name(&'static str);

impl Display for Name {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.0)
    }
}

/// `<tick>:<call>`.
struct Tick(usize, &'static str);

impl Display for Tick {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:02}:", self.0)?;
        f.write_str(self.1)
    }
}

/// One line without a plan: `<kind> <name> u=... status=...`.
#[inline(never)]
fn line(
    out: &mut dyn Write,
    kind: &str,
    name: &dyn Display,
    u: &[f32; NU],
    status: u16,
) -> fmt::Result {
    start(out, kind, name, u, status)?;
    writeln!(out)
}

/// One solve's line: [`line`]'s fields, the iterations and the plan left in
/// `ws`.
#[inline(never)]
fn solved(
    out: &mut dyn Write,
    kind: &str,
    name: &dyn Display,
    u: &[f32; NU],
    r: MpcSolve,
    ws: &mut schedule::MpcWorkspace,
) -> fmt::Result {
    start(out, kind, name, u, r.status.bits())?;
    write!(out, " iterations={}", r.iterations)?;
    plan(out, ws)
}

#[inline(never)]
fn start(
    out: &mut dyn Write,
    kind: &str,
    name: &dyn Display,
    u: &[f32; NU],
    status: u16,
) -> fmt::Result {
    // strings through write_str: no padding code for them in the image
    out.write_str(kind)?;
    out.write_str(" ")?;
    write!(out, "{name} u=")?;
    for (i, ui) in u.iter().enumerate() {
        if i > 0 {
            out.write_str(",")?;
        }
        write!(out, "{:08x}", ui.to_bits())?;
    }
    write!(out, " status={status:04x}")
}

/// Ends a solve's line with the digest of the plan in `ws`.
#[inline(never)]
fn plan(out: &mut dyn Write, ws: &mut schedule::MpcWorkspace) -> fmt::Result {
    let mut h = Fnv::new();
    let mut any = false;
    for j in 0..schedule::MPC_HORIZON {
        if let Some(c) = calls::planned_correction(ws, j) {
            h.floats(&c);
            any = true;
        }
    }
    if any {
        writeln!(out, " plan={:08x}", h.0)
    } else {
        writeln!(out, " plan=none")
    }
}

/// 32-bit FNV-1a over the little-endian bytes of words.
struct Fnv(u32);

impl Fnv {
    fn new() -> Self {
        Fnv(0x811c_9dc5)
    }
    // not inlined: one loop in the image rather than one unrolled copy per
    // table
    #[inline(never)]
    fn word(&mut self, w: u32) {
        for b in w.to_le_bytes() {
            self.0 = (self.0 ^ u32::from(b)).wrapping_mul(0x0100_0193);
        }
    }
    #[inline(never)]
    fn floats(&mut self, v: &[f32]) {
        for x in v {
            self.word(x.to_bits());
        }
    }
    fn rows<const M: usize>(&mut self, rows: &[[f32; M]]) {
        self.floats(rows.as_flattened());
    }
    /// A count or index (all small here: exactly a `u32`).
    fn count(&mut self, n: usize) {
        self.word(n as u32);
    }
}

/// Digest of every number the control path reads: the schedule's axes,
/// gains, trims and limits, and the MPC's tables, settings and timing.
#[inline(never)]
pub fn tables_digest() -> u32 {
    let s = &schedule::SCHEDULE;
    let m = &schedule::MPC;
    let mut h = Fnv::new();
    h.word(s.format_version);
    for axis in s.axes {
        h.floats(axis);
    }
    for k in s.k {
        h.rows(k);
    }
    h.rows(s.x_trim);
    h.rows(s.u_trim);
    h.rows(&s.constraints.g);
    h.floats(&s.constraints.h);
    if let Some(c) = &s.coupled {
        for r in c.reflected {
            h.word(u32::from(r));
        }
        h.floats(&c.centre);
        h.floats(&c.lower);
        h.floats(&c.weight);
        for p in c.pieces {
            h.word(p.mask);
            h.floats(&[p.constant, p.inv_weight]);
        }
    }
    h.word(m.format_version);
    h.count(m.horizon);
    for b in schedule::MPC_BLOCKS {
        h.count(b);
    }
    h.count(schedule::MPC_EVERY);
    h.floats(m.x_trim);
    h.floats(&m.u_trim);
    h.rows(&m.constraints.g);
    h.floats(&m.constraints.h);
    h.count(m.input_rows);
    h.floats(m.gain);
    h.floats(m.input_scale);
    for i in m.limited {
        h.word(u32::from(*i));
    }
    h.floats(m.state_rows);
    h.floats(m.state_bounds);
    h.floats(&m.input_slack);
    h.floats(m.row_scale);
    h.floats(m.penalty);
    h.floats(m.signal_gain);
    h.floats(m.signal_state);
    h.floats(m.kkt_inverse);
    let a = &m.settings;
    h.floats(&[a.rho, a.inv_rho, a.sigma, a.alpha, a.infeasibility]);
    h.word(a.iterations);
    h.0
}
