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

/// State indices of the RoboFly controller vector
/// `[dx, dy, dz, u, v, w, phi, theta, p, q]` (SI units: m, m/s, rad, rad/s).
const DX: usize = 0;
const DY: usize = 1;
const DZ: usize = 2;
const U: usize = 3;
const W: usize = 5;
const PHI: usize = 6;
const THETA: usize = 7;
const P: usize = 8;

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

/// 10 and 15 degrees, and the grid's edge of 30 degrees, in radians (the
/// `f32` nearest to the exact value, which for 15 and 30 degrees is the
/// breakpoint's).
const DEG10: f32 = 0.174_532_92;
const DEG15: f32 = 0.261_799_4;
const DEG30: f32 = core::f32::consts::FRAC_PI_6;

/// The envelope's grid is `u` in -0.5..0.5 m/s by `theta` in -30..30 deg
/// (9 x 9 nodes); the MPC sits at hover. The paper's weights read in SI are
/// gentle, so saturating the 250 V limits takes large states (a 150 m/s sink
/// and a 2 rad roll make the LQR ask for 268 V).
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
    // the largest finite state entry: a finite law, projected
    vector("huge-state", with(ZERO, &[(W, f32::MAX)]), ZERO),
    // not finite: NaN state, NaN scheduling variable, infinite reference,
    // a law that overflows
    vector("nan-state", with(ZERO, &[(DX, f32::NAN)]), ZERO),
    vector("nan-theta", with(ZERO, &[(THETA, f32::NAN)]), ZERO),
    vector("inf-ref", ZERO, with(ZERO, &[(DZ, f32::INFINITY)])),
    vector("overflow", with(ZERO, &[(PHI, f32::MAX)]), ZERO),
];

/// The warm-started MPC trajectory: it starts at `saturate-high` and the
/// deviation shrinks by [`TRAJECTORY_DECAY`] per step (the MPC runs without a
/// plant model here; this is the sequence of states a recovering flight
/// would feed it, from saturated to unconstrained).
pub const TRAJECTORY_STEPS: usize = 12;
/// First state of the trajectory (`saturate-high`).
pub const TRAJECTORY_START: [f32; NX] = with(ZERO, &[(W, -150.0), (PHI, 2.0)]);
/// Factor of the deviation per trajectory step.
pub const TRAJECTORY_DECAY: f32 = 0.9;

/// First line of [`report`].
pub const BEGIN: &str = "results begin";
/// Last line of [`report`].
pub const END: &str = "results end";

/// Writes one line per result, between [`BEGIN`] and [`END`]:
///
/// ```text
/// tables <fnv1a-32 of every table's bits>
/// lqr <name> u=<A>,<dA>,<Vo> status=<bits>        scheduled LQR step
/// mpc-cold <name> u=... status=... iterations=<n>  MPC, fresh workspace
/// mpc-warm <name> u=... status=... iterations=<n>  MPC, one workspace for all vectors in order
/// mpc-traj <step> u=... status=... iterations=<n>  MPC, warm, along the trajectory
/// ```
///
/// `u` entries are the `f32` bits in hex, `status` the [`Status`] bits in
/// hex.
///
/// [`Status`]: gainsched_runtime::Status
pub fn report<O: Write>(out: &mut O) -> fmt::Result {
    writeln!(out, "{BEGIN}")?;
    writeln!(out, "tables {:08x}", tables_digest())?;
    for v in VECTORS {
        let mut u = [0.0f32; NU];
        let status = schedule::SCHEDULE.control(&v.schedule_point(), &v.x, &v.x_ref, &mut u);
        line(out, "lqr", v.name, &u, status.bits(), None)?;
    }
    // one workspace, re-initialized for the cold solves, so that the stack
    // holds a single one
    let mut ws = schedule::MpcWorkspace::new();
    for v in VECTORS {
        ws = schedule::MpcWorkspace::new();
        let mut u = [0.0f32; NU];
        let r = schedule::MPC.solve(&v.x, &v.x_ref, &mut ws, &mut u);
        line(
            out,
            "mpc-cold",
            v.name,
            &u,
            r.status.bits(),
            Some(r.iterations),
        )?;
    }
    ws.reset();
    for v in VECTORS {
        let mut u = [0.0f32; NU];
        let r = schedule::MPC.solve(&v.x, &v.x_ref, &mut ws, &mut u);
        line(
            out,
            "mpc-warm",
            v.name,
            &u,
            r.status.bits(),
            Some(r.iterations),
        )?;
    }
    ws.reset();
    let mut x = TRAJECTORY_START;
    for step in 0..TRAJECTORY_STEPS {
        let mut u = [0.0f32; NU];
        let r = schedule::MPC.solve(&x, &ZERO, &mut ws, &mut u);
        line(
            out,
            "mpc-traj",
            step,
            &u,
            r.status.bits(),
            Some(r.iterations),
        )?;
        for xi in &mut x {
            *xi *= TRAJECTORY_DECAY;
        }
    }
    writeln!(out, "{END}")
}

fn line<O: Write>(
    out: &mut O,
    kind: &str,
    name: impl Display,
    u: &[f32; NU],
    status: u16,
    iterations: Option<u32>,
) -> fmt::Result {
    write!(out, "{kind} {name} u=")?;
    for (i, ui) in u.iter().enumerate() {
        let sep = if i == 0 { "" } else { "," };
        write!(out, "{sep}{:08x}", ui.to_bits())?;
    }
    write!(out, " status={status:04x}")?;
    if let Some(n) = iterations {
        write!(out, " iterations={n}")?;
    }
    writeln!(out)
}

/// 32-bit FNV-1a over the little-endian bytes of words.
struct Fnv(u32);

impl Fnv {
    fn word(&mut self, w: u32) {
        for b in w.to_le_bytes() {
            self.0 = (self.0 ^ u32::from(b)).wrapping_mul(0x0100_0193);
        }
    }
    fn floats(&mut self, v: &[f32]) {
        for x in v {
            self.word(x.to_bits());
        }
    }
    fn rows<const M: usize>(&mut self, rows: &[[f32; M]]) {
        for r in rows {
            self.floats(r);
        }
    }
}

/// Digest of every number the control path reads: the schedule's axes,
/// gains, trims and limits, and the MPC's tables and settings.
pub fn tables_digest() -> u32 {
    let s = &schedule::SCHEDULE;
    let m = &schedule::MPC;
    let mut h = Fnv(0x811c_9dc5);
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
    h.word(m.format_version);
    // the horizon is a small count, exactly a u32
    h.word(m.horizon as u32);
    h.floats(&m.x_trim);
    h.floats(&m.u_trim);
    h.rows(&m.constraints.g);
    h.floats(&m.constraints.h);
    h.floats(&m.input_scale);
    h.rows(&m.scaled_limits.g);
    h.floats(&m.scaled_limits.h);
    if let Some(c) = &m.coupled {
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
    for b in m.input_blocks {
        h.word(u32::from(*b));
    }
    h.floats(m.kkt_inverse);
    h.floats(m.state_gain);
    h.floats(m.unconstrained_gain);
    let a = &m.settings;
    h.floats(&[a.rho, a.alpha, a.momentum, a.start]);
    h.word(a.iterations);
    h.0
}
