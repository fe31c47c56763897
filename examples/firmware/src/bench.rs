//! Executed instructions per call, counted with SysTick under QEMU's
//! `-icount`, and the stack one call needs.
//!
//! # Method
//! With `-icount shift=S` QEMU advances its virtual clock by exactly `2^S` ns
//! per executed guest instruction (and not otherwise while the core runs).
//! SysTick, clocked from the core clock (`CLKSOURCE = 1`, 25 MHz on
//! `mps2-an386`), decrements once per 40 ns of virtual time: once per 40
//! instructions at `shift=0`. Each measurement times `calls` calls of a
//! closure, then the same loop with the call replaced by `black_box` of its
//! arguments (the baseline: loop counter, timer reads, argument handling),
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
//! `wraps * 2^24 + (start - end)` (the longest here is under 2^20 ticks, so
//! wraps are rare; a run with a 16-bit reload, which wraps several times per
//! measurement, gave the same counts to 3 ticks, the exception handler's own
//! instructions).

use core::arch::asm;
use core::fmt::{self, Write};
use core::hint::black_box;
use core::sync::atomic::{AtomicU32, Ordering};
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m::peripheral::SYST;
use cortex_m_rt::exception;

use crate::schedule::{self, NU, NX};
use crate::stack;
use crate::vectors::{self, Vector};

/// Scheduled LQR steps per measurement.
const LQR_CALLS: u32 = 1000;
/// MPC solves per measurement.
const MPC_CALLS: u32 = 100;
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

/// Ticks taken by `calls` calls of `f`.
#[inline(never)]
fn ticks<F: FnMut()>(calls: u32, mut f: F) -> u64 {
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

fn print<O: Write>(
    out: &mut O,
    name: &str,
    calls: u32,
    measured: u64,
    baseline: u64,
) -> fmt::Result {
    writeln!(
        out,
        "bench {name} calls={calls} ticks={measured} baseline={baseline}"
    )
}

/// The scheduled LQR step at `v`, `LQR_CALLS` times, and its baseline.
fn lqr<O: Write>(out: &mut O, name: &str, v: &Vector) -> fmt::Result {
    let s = v.schedule_point();
    let mut u = [0.0f32; NU];
    let measured = ticks(LQR_CALLS, || {
        let status = schedule::SCHEDULE.control(
            black_box(&s),
            black_box(&v.x),
            black_box(&v.x_ref),
            black_box(&mut u),
        );
        black_box(status);
    });
    let baseline = ticks(LQR_CALLS, || {
        black_box(&s);
        black_box(&v.x);
        black_box(&v.x_ref);
        black_box(&mut u);
    });
    print(out, name, LQR_CALLS, measured, baseline)
}

/// The MPC solve at `v`, `MPC_CALLS` times, cold (the workspace reset before
/// every solve: one store) or warm (each solve starts from the previous
/// one's plan), and its baseline.
fn mpc<O: Write>(out: &mut O, name: &str, v: &Vector, cold: bool) -> fmt::Result {
    let mut ws = schedule::MpcWorkspace::new();
    let mut u = [0.0f32; NU];
    let measured = ticks(MPC_CALLS, || {
        if cold {
            ws.reset();
        }
        let r = schedule::MPC.solve(
            black_box(&v.x),
            black_box(&v.x_ref),
            black_box(&mut ws),
            black_box(&mut u),
        );
        black_box(r);
    });
    let baseline = ticks(MPC_CALLS, || {
        black_box(&v.x);
        black_box(&v.x_ref);
        black_box(&mut ws);
        black_box(&mut u);
    });
    print(out, name, MPC_CALLS, measured, baseline)
}

/// Stack that the LQR step and the MPC solve need beyond their caller's
/// frame, at a saturating state (the projection runs). The MPC workspace is
/// the caller's and not counted; its size is printed beside.
fn stack_needs<O: Write>(out: &mut O, v: &Vector) -> fmt::Result {
    let s = v.schedule_point();
    let lqr = stack::needed_by(|| {
        let mut u = [0.0f32; NU];
        let status = schedule::SCHEDULE.control(&s, &v.x, &v.x_ref, &mut u);
        black_box((status, u));
    });
    let mut ws = schedule::MpcWorkspace::new();
    let mpc = stack::needed_by(|| {
        let mut u = [0.0f32; NU];
        let r = schedule::MPC.solve(&v.x, &v.x_ref, &mut ws, &mut u);
        black_box((r, u));
    });
    writeln!(
        out,
        "stack-need lqr={lqr} mpc={mpc} mpc-workspace={}",
        core::mem::size_of::<schedule::MpcWorkspace>()
    )
}

/// The MPC's sizes, from which the host counts its multiply-adds.
fn mpc_dims<O: Write>(out: &mut O) -> fmt::Result {
    writeln!(
        out,
        "mpc-dims nv={} nz={} nu={NU} nx={NX} iterations={} kkt={}",
        schedule::MPC_NV,
        schedule::MPC_NZ,
        schedule::MPC.settings.iterations,
        schedule::MPC_KKT_LEN
    )
}

/// Prints the stack the calls need, then starts SysTick and prints the
/// calibration and one `bench` line per measurement.
pub fn run<O: Write>(out: &mut O) -> fmt::Result {
    let inside = vector("inside-3cm")?;
    let saturated = vector("saturate-high")?;
    let saturated_cell = vector("saturate-cell")?;
    // before SysTick runs: its exception entries would count
    stack_needs(out, saturated)?;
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

    let long = ticks(1, || spin(SPIN_TURNS));
    let short = ticks(1, || spin(1));
    writeln!(
        out,
        "calibration instructions={} ticks={}",
        2 * (SPIN_TURNS - 1),
        long.wrapping_sub(short)
    )?;

    lqr(out, "lqr-inside", inside)?;
    lqr(out, "lqr-limited", saturated)?;
    lqr(out, "lqr-limited-cell", saturated_cell)?;
    mpc(out, "mpc-cold-inside", inside, true)?;
    mpc(out, "mpc-cold-limited", saturated, true)?;
    mpc(out, "mpc-warm-limited", saturated, false)?;
    syst.disable_counter();
    Ok(())
}
