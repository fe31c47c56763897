//! How much stack the image uses: the high-water mark since reset, and what
//! one call needs.
//!
//! cortex-m-rt's `paint-stack` feature fills the stack region of `memory.x`,
//! `[_stack_end, _stack_start)`, with [`PAINT`] at reset; a word that no
//! longer holds it was written by the stack. Under QEMU nothing is mapped
//! below the stack (reads give zeros, writes vanish), so an overflow does not
//! fault there: it shows as a stack used to its last word, which
//! `tests/firmware/qemu.sh` rejects.

use core::ops::Range;

const PAINT: u32 = 0xcccc_cccc;

extern "C" {
    // Both defined in memory.x.
    #[link_name = "_stack_end"]
    static STACK_END: u32;
    #[link_name = "_stack_start"]
    static STACK_START: u32;
}

/// The stack region, lowest word first.
fn region() -> Range<*mut u32> {
    let bottom = (&raw const STACK_END).cast::<u32>().cast_mut();
    let top = (&raw const STACK_START).cast::<u32>().cast_mut();
    bottom..top
}

/// Bytes reserved for the stack in `memory.x`.
pub fn reserved() -> usize {
    let r = region();
    r.end as usize - r.start as usize
}

/// The lowest word of `[bottom, below)` that is no longer paint, or `below`.
fn lowest_written(below: *mut u32) -> *mut u32 {
    let mut p = region().start;
    // SAFETY: [_stack_end, below) is RAM reserved for the stack (memory.x)
    // and below the current stack pointer: memory that no Rust object owns.
    // Reads are volatile.
    while p < below && unsafe { p.read_volatile() } == PAINT {
        p = p.wrapping_add(1);
    }
    p
}

/// Bytes of the stack written since reset.
pub fn peak() -> usize {
    let r = region();
    r.end as usize - lowest_written(r.end) as usize
}

/// Bytes of stack that `f` needs below the caller's frame: paints the free
/// stack, runs `f`, and reads how deep the paint was overwritten. Call it
/// with interrupts quiet (an exception entry would count).
#[inline(never)]
pub fn needed_by<F: FnOnce()>(f: F) -> usize {
    let sp = cortex_m::register::msp::read() as usize as *mut u32;
    let mut p = region().start;
    // SAFETY: as in `lowest_written`; the writes stay below the stack
    // pointer, where only the calls below will put frames, and this loop
    // itself pushes nothing.
    while p < sp {
        unsafe { p.write_volatile(PAINT) };
        p = p.wrapping_add(1);
    }
    f();
    sp as usize - lowest_written(sp) as usize
}
