//! The RoboFly controller on a Cortex-M4F: a bare-metal image for QEMU's
//! `mps2-an386` that runs the scheduled LQR step and the MPC (its solve, and
//! `apply` on the ticks between solves) of the envelope schedule on the test
//! vectors of `vectors.rs`, prints every result over semihosting as exact
//! bit patterns, then counts executed instructions per call (see
//! `bench.rs`) and exits through semihosting.
//!
//! The controller code is in the member crates `lqr` (opt-level 3) and
//! `mpc` (opt-level "s"), the tables in `tables`; `Cargo.toml` says why.
//!
//! ```text
//! cargo build --manifest-path examples/firmware/Cargo.toml --target thumbv7em-none-eabihf --release
//! qemu-system-arm -M mps2-an386 -cpu cortex-m4 -nographic \
//!     -semihosting-config enable=on,target=native -icount shift=0 \
//!     -kernel target/thumbv7em-none-eabihf/release/gainsched-firmware
//! ```
//!
//! `tests/firmware/qemu.sh` runs it, compares the results with the host's
//! and checks the footprint.
#![no_std]
#![no_main]
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod bench;
mod stack;

use core::fmt::Write;
use core::panic::PanicInfo;
use cortex_m_rt::{entry, exception, ExceptionFrame};
use cortex_m_semihosting::{debug, hio};

/// The generated tables (data only), from `tables/build.rs`.
use gainsched_firmware_tables::schedule;

#[path = "../vectors.rs"]
mod vectors;

/// The MPC's workspace (its plan and scratch), in `.bss` as a flight
/// controller keeps it: too large for the stack, and it carries the plan
/// from one tick to the next. Only `main` takes it.
static mut MPC_WORKSPACE: schedule::MpcWorkspace = schedule::MpcWorkspace::new();

/// The board's interrupt vectors (cortex-m-rt's "device" feature): QEMU's
/// mps2-an386 has 32 external interrupts (hw/arm/mps2.c, `num-irq`); the
/// image enables none, so all are `DefaultHandler`. cortex-m-rt's generic
/// table has 240, 832 bytes of flash more.
#[link_section = ".vector_table.interrupts"]
#[no_mangle]
pub static __INTERRUPTS: [unsafe extern "C" fn(); 32] = [DefaultHandler; 32];

extern "C" {
    /// cortex-m-rt's default handler (an endless loop unless overridden).
    fn DefaultHandler();
}

#[entry]
fn main() -> ! {
    // SAFETY: the only reference to MPC_WORKSPACE, taken once: `main` runs
    // once and never returns, and no interrupt handler touches it.
    let Some(ws) = (unsafe { (&raw mut MPC_WORKSPACE).as_mut() }) else {
        fail()
    };
    let Ok(mut out) = hio::hstdout() else { fail() };
    let done = writeln!(out, "gainsched-firmware: Cortex-M4F, mps2-an386")
        .and_then(|()| vectors::report_with(&mut out, ws))
        .and_then(|()| bench::run(&mut out, ws))
        .and_then(|()| {
            let (peak, reserved) = (stack::peak(), stack::reserved());
            writeln!(out, "stack peak={peak} reserved={reserved}")
        })
        .and_then(|()| writeln!(out, "end"));
    if done.is_err() {
        fail();
    }
    debug::exit(debug::EXIT_SUCCESS);
    // not reached under QEMU; a debugger-less board without semihosting
    // would stop at the breakpoint instead
    loop {
        cortex_m::asm::bkpt();
    }
}

/// Reports failure to the host (QEMU exits with status 1) and stops.
fn fail() -> ! {
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::bkpt();
    }
}

#[panic_handler]
fn panic(info: &PanicInfo) -> ! {
    if let Ok(mut err) = hio::hstderr() {
        // the file through write_str: `PanicInfo`'s own `Display` pulls
        // core's string padding into the image (1.5 KB)
        let _ = err.write_str("gainsched-firmware: panic at ");
        if let Some(at) = info.location() {
            let _ = err.write_str(at.file());
            let _ = write!(err, ":{}:{}", at.line(), at.column());
        }
        let _ = writeln!(err, ": {}", info.message());
    }
    fail()
}

#[exception]
unsafe fn HardFault(frame: &ExceptionFrame) -> ! {
    if let Ok(mut err) = hio::hstderr() {
        let _ = writeln!(
            err,
            "gainsched-firmware: hard fault at pc={:08x}",
            frame.pc()
        );
    }
    fail()
}

#[exception]
unsafe fn DefaultHandler(irqn: i16) {
    if let Ok(mut err) = hio::hstderr() {
        let _ = writeln!(err, "gainsched-firmware: unexpected exception {irqn}");
    }
    fail()
}
