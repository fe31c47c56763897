//! The RoboFly controller on a Cortex-M4F: a bare-metal image for QEMU's
//! `mps2-an386` that runs the scheduled LQR step and the ADMM MPC of the
//! envelope schedule on the test vectors of `vectors.rs`, prints every
//! result over semihosting as exact bit patterns, then counts executed
//! instructions per call (see `bench.rs`) and exits through semihosting.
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

/// The generated tables (data only), from `build.rs`.
#[allow(dead_code)]
mod schedule {
    include!(concat!(env!("OUT_DIR"), "/robofly_envelope.rs"));
}

#[path = "../vectors.rs"]
mod vectors;

#[entry]
fn main() -> ! {
    let Ok(mut out) = hio::hstdout() else { fail() };
    let done = writeln!(out, "gainsched-firmware: Cortex-M4F, mps2-an386")
        .and_then(|()| vectors::report(&mut out))
        .and_then(|()| bench::run(&mut out))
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
        let _ = writeln!(err, "gainsched-firmware: panic: {info}");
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
