//! The gripper output and its release one-shot: FPGAIO LED0 stands for the
//! gripper valve (lit = open), CMSDK APB Timer0 switches it at the exact
//! release instant the executor computed, inside the servo period.

use core::ptr::{read_volatile, write_volatile};
use core::sync::atomic::{AtomicU32, Ordering};

use ballista_firmware::GripperState;

use crate::timer::TIMER0;

/// FPGAIO LED register (bit 0: LED0).
const FPGAIO_LED: usize = 0x4002_8000;
/// Timer0's interrupt number on MPS2.
pub const TIMER0_IRQ: u16 = 8;

/// SysTick counts (25 MHz) from the servo tick at which the one-shot fired,
/// and the tick number it fired in; `u32::MAX` until it fires.
pub static FIRED_TICK: AtomicU32 = AtomicU32::new(u32::MAX);
/// SysTick counts elapsed in that tick when it fired.
pub static FIRED_COUNTS: AtomicU32 = AtomicU32::new(0);

fn write(addr: usize, value: u32) {
    // SAFETY: fixed MPS2 peripheral registers, used only from this module.
    unsafe { write_volatile(addr as *mut u32, value) }
}

fn read(addr: usize) -> u32 {
    // SAFETY: as in `write`.
    unsafe { read_volatile(addr as *const u32) }
}

/// Drives the output to `state` now.
pub fn set(state: GripperState) {
    let led = read(FPGAIO_LED);
    write(
        FPGAIO_LED,
        match state {
            GripperState::Open => led | 1,
            GripperState::Closed => led & !1,
        },
    );
}

/// Arms the one-shot to open the gripper `counts` timer counts from now.
pub fn arm_release(counts: u32) {
    TIMER0.one_shot(counts);
}

/// Timer0 interrupt: open the gripper, stop the timer, note when.
pub fn on_timer0(tick: u32, counts_into_tick: u32) {
    set(GripperState::Open);
    TIMER0.stop();
    FIRED_COUNTS.store(counts_into_tick, Ordering::Relaxed);
    FIRED_TICK.store(tick, Ordering::Release);
}
