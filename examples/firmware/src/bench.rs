//! Executed instructions per call, counted with SysTick under QEMU's
//! `-icount`, and the stack one call needs: the scheduled LQR step, the MPC
//! solve cold at every test vector with finite numbers (no limit, state
//! limits, actuator limits, both) and warm, and `MPC.apply` with a plan in
//! the workspace. Every `bench` line carries the status of its last call. The calls are the controller
//! crates' functions (`gainsched_firmware_lqr`, `gainsched_firmware_mpc`),
//! the same code as the results of `vectors.rs`.
//!
//! # Method
//! With `-icount shift=S` QEMU advances its virtual clock by exactly `2^S` ns
//! per executed guest instruction (and not otherwise while the core runs).
//! SysTick, clocked from the core clock (`CLKSOURCE = 1`, 25 MHz on
//! `mps2-an386`), decrements once per 40 ns of virtual time: once per 40
//! instructions at `shift=0`. Each measurement times `calls` calls of a
//! closure, then the same loop with the call replaced by `black_box` of its
//! arguments (the baseline: loop counter, the closure's `dyn` call, timer
//! reads, argument handling, and for cold solves the workspace reset),
//! and prints both tick counts; the host computes
//! `instructions per call = (ticks - baseline) * 40 / calls`, to a
//! resolution of `40 / calls` instructions.
//!
//! Two checks on every run: the `calibration` line times a loop of known
//! length (`subs`/`bne`, 2 instructions per turn) whose count must come back
//! as such, and `tests/firmware/qemu.sh` runs the image at `shift=1` as well,
//! where every tick count must double.
//!
//! SysTick is a 24-bit down-counter; it reloads `0xFF_FFFF` and its
//! exception counts the wraps, so an interval of any length is
//! `wraps * 2^24 + (start - end)` (the longest here, 20 MPC solves, is under
//! 2^22 ticks, so wraps are rare; a run with a 16-bit reload, which wraps several times per
//! measurement, gave the same counts to 3 ticks, the exception handler's own
//! instructions).

use core::arch::asm;
use core::fmt::{self, Write};
use core::hint::black_box;
use core::sync::atomic::{AtomicU32, Ordering};
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m::peripheral::SYST;
use cortex_m_rt::exception;

use crate::schedule::{self, MpcWorkspace, NU};
use crate::stack;
use crate::vectors::{self, Vector};
use gainsched_runtime::Status;

/// Scheduled LQR steps per measurement.
const LQR_CALLS: u32 = 1000;
/// MPC solves per measurement (up to a few million instructions each).
const MPC_CALLS: u32 = 20;
/// `MPC.apply` calls per measurement.
const APPLY_CALLS: u32 = 1000;
/// Turns of the calibration loop (2 instructions each).
const SPIN_TURNS: u32 = 100_000;

const RELOAD: u32 = 0x00ff_ffff;
static WRAPS: AtomicU32 = AtomicU32::new(0);

#[exception]
fn SysTick() {
    WRAPS.fetch_add(1, Ordering::Relaxed);
}

/// Ticks since SysTick started, counting wraps.
fn now() -> u64 {
    loop {
        let wraps = WRAPS.load(Ordering::SeqCst);
        let current = SYST::get_current();
        // a wrap between the two reads: read again
        if WRAPS.load(Ordering::SeqCst) == wraps {
            return u64::from(wraps) * (u64::from(RELOAD) + 1) + u64::from(RELOAD - current);
        }
    }
}

/// Ticks taken by `calls` calls of `f` (a `dyn` call: one copy of the loop
/// in the image; the baseline makes the same call).
#[inline(never)]
fn ticks(calls: u32, f: &mut dyn FnMut()) -> u64 {
    let start = now();
    for _ in 0..black_box(calls) {
        f();
    }
    now().wrapping_sub(start)
}

/// Exactly `2 * turns` instructions (for `turns >= 1`) plus the call.
#[inline(never)]
fn spin(turns: u32) {
    // SAFETY: a register-only countdown loop; touches no memory and no stack.
    unsafe {
        asm!(
            "2:",
            "subs {0}, #1",
            "bne 2b",
            inout(reg) turns => _,
            options(nomem, nostack),
        );
    }
}

fn vector(name: &str) -> Result<&'static Vector, fmt::Error> {
    vectors::VECTORS
        .iter()
        .find(|v| v.name == name)
        .ok_or(fmt::Error)
}

/// `bench <kind>-<name> calls=<n> ticks=<t> baseline=<b> status=<bits>`:
/// the tick counts (as `u32`: no 64-bit formatting in the image) and the
/// status of the last call.
#[inline(never)]
fn print(
    out: &mut dyn Write,
    kind: &str,
    name: &str,
    calls: u32,
    measured: u64,
    baseline: u64,
    status: Status,
) -> fmt::Result {
    let (Ok(measured), Ok(baseline)) = (u32::try_from(measured), u32::try_from(baseline)) else {
        return Err(fmt::Error);
    };
    out.write_str("bench ")?;
    out.write_str(kind)?;
    out.write_str("-")?;
    out.write_str(name)?;
    writeln!(
        out,
        " calls={calls} ticks={measured} baseline={baseline} status={:04x}",
        status.bits()
    )
}

/// The scheduled LQR step at `v`, `LQR_CALLS` times, and its baseline.
#[inline(never)]
fn lqr(out: &mut dyn Write, v: &Vector) -> fmt::Result {
    let s = v.schedule_point();
    let mut u = [0.0f32; NU];
    let mut status = Status::EMPTY;
    let measured = ticks(LQR_CALLS, &mut || {
        status = gainsched_firmware_lqr::control(
            black_box(&s),
            black_box(&v.x),
            black_box(&v.x_ref),
            black_box(&mut u),
        );
        black_box(status);
    });
    let baseline = ticks(LQR_CALLS, &mut || {
        black_box(&s);
        black_box(&v.x);
        black_box(&v.x_ref);
        black_box(&mut u);
        black_box(status);
    });
    print(out, "lqr", v.name, LQR_CALLS, measured, baseline, status)
}

/// The MPC solve at `v`, `MPC_CALLS` times, cold (the workspace reset before
/// every solve, in the baseline too) or after a solve at the same state
/// without a reset ("warm": what the workspace holds is the runtime's to
/// use), and its baseline.
#[inline(never)]
fn mpc(out: &mut dyn Write, v: &Vector, cold: bool, ws: &mut MpcWorkspace) -> fmt::Result {
    ws.reset();
    let mut u = [0.0f32; NU];
    let mut r = gainsched_firmware_mpc::solve(&v.x, &v.x_ref, ws, &mut u);
    let measured = ticks(MPC_CALLS, &mut || {
        if cold {
            ws.reset();
        }
        r = gainsched_firmware_mpc::solve(
            black_box(&v.x),
            black_box(&v.x_ref),
            black_box(&mut *ws),
            black_box(&mut u),
        );
        black_box(r);
    });
    let baseline = ticks(MPC_CALLS, &mut || {
        if cold {
            ws.reset();
        }
        black_box(&v.x);
        black_box(&v.x_ref);
        black_box(&mut *ws);
        black_box(&mut u);
        black_box(r);
    });
    let kind = if cold { "mpc-cold" } else { "mpc-warm" };
    print(out, kind, v.name, MPC_CALLS, measured, baseline, r.status)
}

/// `MPC.apply` at `v`, `APPLY_CALLS` times, with the plan of a solve at `v`
/// in the workspace (as between two solves of the loop), and its baseline.
#[inline(never)]
fn apply(out: &mut dyn Write, v: &Vector, ws: &mut MpcWorkspace) -> fmt::Result {
    ws.reset();
    let mut u = [0.0f32; NU];
    let r = gainsched_firmware_mpc::solve(&v.x, &v.x_ref, ws, &mut u);
    black_box(r);
    let mut status = Status::EMPTY;
    let measured = ticks(APPLY_CALLS, &mut || {
        status = gainsched_firmware_mpc::apply(
            black_box(&v.x),
            black_box(&v.x_ref),
            black_box(&mut *ws),
            black_box(&mut u),
        );
        black_box(status);
    });
    let baseline = ticks(APPLY_CALLS, &mut || {
        black_box(&v.x);
        black_box(&v.x_ref);
        black_box(&mut *ws);
        black_box(&mut u);
        black_box(status);
    });
    print(
        out,
        "mpc-apply",
        v.name,
        APPLY_CALLS,
        measured,
        baseline,
        status,
    )
}

/// Stack that the LQR step, the MPC solve and `MPC.apply` need beyond their
/// caller's frame, at a state with the limits active (the projections run;
/// for the MPC, actuator and state rows). The MPC
/// workspace is the caller's and not counted; its size is printed beside.
#[inline(never)]
fn stack_needs(out: &mut dyn Write, v: &Vector, ws: &mut MpcWorkspace) -> fmt::Result {
    let s = v.schedule_point();
    let lqr = stack::needed_by(|| {
        let mut u = [0.0f32; NU];
        let status = gainsched_firmware_lqr::control(&s, &v.x, &v.x_ref, &mut u);
        black_box((status, u));
    });
    ws.reset();
    let mpc = stack::needed_by(|| {
        let mut u = [0.0f32; NU];
        let r = gainsched_firmware_mpc::solve(&v.x, &v.x_ref, ws, &mut u);
        black_box((r, u));
    });
    let apply = stack::needed_by(|| {
        let mut u = [0.0f32; NU];
        let status = gainsched_firmware_mpc::apply(&v.x, &v.x_ref, ws, &mut u);
        black_box((status, u));
    });
    writeln!(
        out,
        "stack-need lqr={lqr} mpc={mpc} apply={apply} mpc-workspace={}",
        core::mem::size_of::<MpcWorkspace>()
    )
}

/// The control rate in Hz (the spec's, an integer).
const RATE_HZ: u32 = schedule::RATE_HZ as u32;

/// The MPC's sizes, from which the host counts its multiply-adds, and its
/// timing (a solve every `every` ticks at `rate` Hz).
#[inline(never)]
fn mpc_dims(out: &mut dyn Write) -> fmt::Result {
    let m = &schedule::MPC;
    let Some(d) = m.dims() else {
        return Err(fmt::Error);
    };
    writeln!(
        out,
        "mpc-dims nv={} nr={} ns={} ny={} rs={} rpb={} nu={NU} nx={} horizon={} \
         iterations={} kkt={} signal-gain={} signal-state={} state-rows={} input-rows={} \
         every={} rate={RATE_HZ}",
        d.nv,
        d.nr,
        d.ns,
        d.ny,
        d.rs,
        d.rpb,
        d.nx,
        m.horizon,
        m.settings.iterations,
        m.kkt_inverse.len(),
        m.signal_gain.len(),
        m.signal_state.len(),
        m.state_rows.len(),
        m.input_rows,
        schedule::MPC_EVERY,
    )
}

/// Prints the stack the calls need, then starts SysTick and prints the
/// calibration and one `bench` line per measurement.
pub fn run(out: &mut dyn Write, ws: &mut MpcWorkspace) -> fmt::Result {
    let inside = vector("inside-3cm")?;
    let saturated = vector("saturate-high")?;
    let saturated_cell = vector("saturate-cell")?;
    // the MPC with both kinds of limit active: the actuators saturated
    // (a sink) and the tilt limit holding back a 1 m position error
    let both = vector("sink-and-pos-1m")?;
    // before SysTick runs: its exception entries would count
    stack_needs(out, both, ws)?;
    mpc_dims(out)?;

    let Some(cp) = cortex_m::Peripherals::take() else {
        return Err(fmt::Error);
    };
    let mut syst = cp.SYST;
    syst.set_clock_source(SystClkSource::Core);
    syst.set_reload(RELOAD);
    syst.clear_current();
    syst.enable_interrupt();
    syst.enable_counter();
    // the counter starts at 0 and loads RELOAD on its first tick
    while SYST::get_current() == 0 {}

    let long = ticks(1, &mut || spin(SPIN_TURNS));
    let short = ticks(1, &mut || spin(1));
    let Ok(spun) = u32::try_from(long.wrapping_sub(short)) else {
        return Err(fmt::Error);
    };
    writeln!(
        out,
        "calibration instructions={} ticks={spun}",
        2 * (SPIN_TURNS - 1)
    )?;

    lqr(out, inside)?;
    lqr(out, saturated)?;
    lqr(out, saturated_cell)?;
    // a cold solve at every vector with finite numbers (the iterations run;
    // how much the rest costs depends on which limits are active)
    for v in vectors::VECTORS {
        if v.x.iter().chain(&v.x_ref).all(|x| x.is_finite()) {
            mpc(out, v, true, ws)?;
        }
    }
    mpc(out, inside, false, ws)?;
    mpc(out, both, false, ws)?;
    apply(out, inside, ws)?;
    apply(out, both, ws)?;
    syst.disable_counter();
    Ok(())
}
