//! Stack high-water mark: the free stack below the main loop is filled with
//! a pattern at boot, and the deepest word no longer holding it shows how
//! much stack the main loop and the interrupts nested on it (the tick, the
//! release one-shot, the receive interrupt) have used at most.

use core::ptr::{addr_of, read_volatile, write_volatile};

/// The fill pattern.
const PAINT: u32 = 0xC0FF_EE55;
/// How far below the stack's top the fill reaches, bytes: more than the
/// board needs, far less than the RAM above the static data.
const WATCHED_BYTES: usize = 64 * 1024;
/// Left unfilled just below the stack pointer at the time of filling.
const MARGIN_BYTES: usize = 64;

extern "C" {
    /// The stack's top (cortex-m-rt).
    static _stack_start: u32;
    /// The stack's lowest address: the end of the static data and of
    /// `.uninit` (cortex-m-rt).
    static _stack_end: u32;
}

/// The watched region, word aligned: from the lowest address to the stack's
/// top.
fn region() -> (usize, usize) {
    // Linker symbols: only their addresses are taken.
    let (top, end) = (
        addr_of!(_stack_start) as usize,
        addr_of!(_stack_end) as usize,
    );
    let bottom = top.saturating_sub(WATCHED_BYTES).max(end);
    ((bottom + 3) & !3, top)
}

/// Fills the stack below the current stack pointer with the pattern; call
/// at boot, before the interrupts are enabled (again after a measure of
/// the boot itself).
pub fn paint() {
    let (bottom, _) = region();
    let sp = cortex_m::register::msp::read() as usize;
    let end = sp.saturating_sub(MARGIN_BYTES) & !3;
    let mut addr = bottom;
    while addr < end {
        // SAFETY: free stack below the live frames, above the static data.
        unsafe { write_volatile(addr as *mut u32, PAINT) };
        addr += 4;
    }
}

/// Bytes of stack used at most since `paint`: from the top down to the
/// deepest word written (the whole watched region if it was all used).
pub fn high_water_bytes() -> usize {
    let (bottom, top) = region();
    let mut addr = bottom;
    // SAFETY: reads of the watched region, which `paint` filled.
    while addr < top && unsafe { read_volatile(addr as *const u32) } == PAINT {
        addr += 4;
    }
    top - addr
}
