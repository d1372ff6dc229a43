//! The two CMSDK APB timers of MPS2, counting the 25 MHz system clock as
//! SysTick does: Timer0 is the gripper's release one-shot ([`crate::gripper`]),
//! Timer1 runs free as the board's clock ([`clock_counts`]).

use core::ptr::{read_volatile, write_volatile};

/// A CMSDK APB timer's registers.
pub struct ApbTimer(usize);

/// CMSDK APB Timer0 (interrupt 8).
pub const TIMER0: ApbTimer = ApbTimer(0x4000_0000);
/// CMSDK APB Timer1, the free-running clock.
const TIMER1: ApbTimer = ApbTimer(0x4000_1000);

const CTRL: usize = 0x00;
const VALUE: usize = 0x04;
const RELOAD: usize = 0x08;
const INTCLEAR: usize = 0x0C;
const CTRL_EN: u32 = 1 << 0;
const CTRL_IRQ_EN: u32 = 1 << 3;

impl ApbTimer {
    fn write(&self, offset: usize, value: u32) {
        // SAFETY: a fixed MPS2 peripheral register of this timer; each timer
        // has one user (Timer0 the gripper, Timer1 the clock).
        unsafe { write_volatile((self.0 + offset) as *mut u32, value) }
    }

    fn read(&self, offset: usize) -> u32 {
        // SAFETY: as in `write`.
        unsafe { read_volatile((self.0 + offset) as *const u32) }
    }

    /// Stops the timer and clears its interrupt.
    pub fn stop(&self) {
        self.write(CTRL, 0);
        self.write(INTCLEAR, 1);
    }

    /// Interrupts once, `counts` (at least 1) counts from now.
    pub fn one_shot(&self, counts: u32) {
        self.stop();
        self.write(RELOAD, 0);
        self.write(VALUE, counts.max(1));
        self.write(CTRL, CTRL_EN | CTRL_IRQ_EN);
    }
}

/// Counts before the clock first wraps: 0.5 s at 25 MHz, so that every
/// run of the board crosses a wrap early.
const FIRST_WRAP_COUNTS: u32 = 12_500_000;

/// Starts Timer1 counting down, reloading 2³² − 1, without an interrupt.
pub fn start_clock() {
    TIMER1.stop();
    TIMER1.write(RELOAD, u32::MAX);
    TIMER1.write(VALUE, FIRST_WRAP_COUNTS);
    TIMER1.write(CTRL, CTRL_EN);
}

/// System clock counts, modulo 2³² (171 s at 25 MHz), from an arbitrary
/// start: differences taken with `wrapping_sub` time spans up to that,
/// whatever SysTick's period.
pub fn clock_counts() -> u32 {
    u32::MAX - TIMER1.read(VALUE)
}
