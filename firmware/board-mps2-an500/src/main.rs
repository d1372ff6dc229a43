//! Ballista controller firmware for the Arm MPS2 AN500 FPGA image
//! (Cortex-M7), as emulated by `qemu-system-arm -machine mps2-an500`.
//!
//! Everything Ballista-specific lives in `ballista-firmware`'s `Executor`
//! and `Link`; this crate is the board: startup, a fixed static heap for the
//! stop planner, the SysTick servo tick, the CMSDK UARTs, the gripper output
//! with its release one-shot, and (feature `sim-plant`) a simulated arm.
//!
//! The servo tick runs in the SysTick handler and preempts the main loop,
//! which receives and sends bytes and checks knots. The main loop holds the
//! executor only for short steps, with SysTick masked through BASEPRI; the
//! release one-shot (Timer0) has the higher priority and is never masked.
//!
//! - UART0: the Ballista protocol (COBS frames).
//! - UART1: a text log — boot, tick cost in system clock counts, release timing.
#![no_std]
#![no_main]

extern crate alloc;

#[cfg(not(feature = "sim-plant"))]
compile_error!("the MPS2 board has no drive interface: build with the `sim-plant` feature");

mod gripper;
mod plant;
mod rx;
mod stack;
mod timer;
mod uart;

use core::cell::UnsafeCell;
use core::fmt::Write;
use core::mem::MaybeUninit;
use core::sync::atomic::{compiler_fence, AtomicBool, AtomicU32, Ordering};

use ballista_firmware::{ControllerConfig, Executor, ExecutorAccess, Link};
use ballista_shared::message::Phase;
use ballista_shared::units::GripperState;
use ballista_shared::MAX_FRAME_LEN;
use cortex_m::peripheral::scb::SystemHandler;
use cortex_m::peripheral::{syst::SystClkSource, NVIC, SCB, SYST};
use cortex_m::register::{basepri, basepri_max};
use cortex_m_rt::{entry, exception};
use embedded_alloc::LlffHeap as Heap;

use crate::plant::SimPlant;
use crate::rx::{rx_queue, RxPort, RxQueue, RxReader, RxWriter};
use crate::uart::{log_queue, LogQueue, LogReader, LogWriter, TxQueue, Uart};

/// Bus and SysTick clock of the MPS2 FPGA images, Hz.
const SYSCLK_HZ: u32 = 25_000_000;
/// SysTick counts per µs.
const COUNTS_PER_US: u32 = SYSCLK_HZ / 1_000_000;
/// Bytes of the static heap the stop planner's buffers live in (sized at
/// init, never grown: 3,816 B, logged on the boot line).
const HEAP_BYTES: usize = 6 * 1024;
/// Bytes the link's transmit queue holds: four frames.
const TX_QUEUE_BYTES: usize = 4 * MAX_FRAME_LEN;
/// Text-log bytes queued ahead of the log UART (a release line is ≈ 80
/// bytes, the once-a-second bench lines ≈ 170, 100 and 170).
const LOG_QUEUE_BYTES: usize = 512;
/// The arm's pose at power-up, rad (a UR5e-like home).
pub const HOME_RAD: [f32; 6] = [0.0, -1.57, 1.57, -1.57, -1.57, 0.0];
/// Cycles an idle pass of the main loop waits before it looks again (1 µs
/// at the 1 GHz of the QEMU measurements, 40 µs at the FPGA's 25 MHz).
const IDLE_POLL_CYCLES: u32 = 1_000;
/// SysTick's exception priority: below Timer0 (0, the release one-shot)
/// and UART0's receive interrupt, and the BASEPRI value with which the main
/// loop masks the tick.
const SYSTICK_PRIORITY: u8 = 0x80;
/// UART0's receive interrupt: above SysTick, so a byte is taken within its
/// 6.4 µs while a tick runs or the main loop holds the executor.
const UART0_RX_PRIORITY: u8 = 0x40;
/// UART0's receive interrupt on the MPS2 images (its transmit one is 1).
const UART0_RX_IRQ: u16 = 0;
/// Bytes the receive queue holds: eight full frames (less the one slot an
/// SPSC queue keeps free).
const RX_QUEUE_BYTES: usize = 8 * MAX_FRAME_LEN;

#[global_allocator]
static HEAP: Heap = Heap::empty();

/// SysTick exceptions since boot (servo ticks begun).
static TICKS: AtomicU32 = AtomicU32::new(0);

/// The longest the main loop held the servo state (SysTick masked), in
/// system clock counts (Timer1's, as SysTick's).
static HOLD_MAX: AtomicU32 = AtomicU32::new(0);

/// The receive interrupt is off for a full queue: the main loop pends it
/// once it has read.
static RX_PAUSED: AtomicBool = AtomicBool::new(false);
/// The receive interrupt's counts for the bench line: times the queue
/// filled, and bytes the UART lost (overruns).
static RX_FULL: AtomicU32 = AtomicU32::new(0);
static RX_OVERRUNS: AtomicU32 = AtomicU32::new(0);

/// A static written once at init, before the interrupt that uses it is
/// enabled, and then used from one context at a time, as each such static
/// says.
struct Slot<T>(UnsafeCell<MaybeUninit<T>>);

// SAFETY: one core, and each `Slot` static is used as its comment says:
// written once before its other user can run, then never from two
// contexts at once.
unsafe impl<T> Sync for Slot<T> {}

impl<T> Slot<T> {
    const fn uninit() -> Self {
        Self(UnsafeCell::new(MaybeUninit::uninit()))
    }

    /// The storage; reading or writing it must keep the static's rule.
    fn get(&self) -> *mut MaybeUninit<T> {
        self.0.get()
    }
}

/// The receive interrupt's end of the byte queue, written once before the
/// interrupt is unmasked; then used only by it.
static RX: Slot<RxWriter> = Slot::uninit();

/// What the servo tick owns: the executor, the arm, the gripper output's
/// release state, the clock and the tick's costs; and the text log, which
/// both sides write.
struct Servo {
    executor: &'static mut Executor,
    arm: SimPlant,
    period_us: u32,
    /// Ticks handled; the controller's clock is this count × the period.
    ticks_handled: u64,
    /// Controller time of the last tick, µs.
    now_us: u64,
    /// The one-shot timer opens the gripper at this instant, µs: the
    /// executor still reports it closed for ticks before then, which must
    /// not close it again.
    release_at_us: Option<u64>,
    running: WorkCost,
    idle: WorkCost,
    /// Ticks that began an off-path stop (a fault or an underrun: the stop
    /// planned inside the tick).
    stop_planned: WorkCost,
    /// Ticks of a stop under way (off the path, or along it).
    stopping: WorkCost,
    /// Latest start of a tick after its SysTick, counts.
    start_late_max: u32,
    /// Ticks that ran into the next period.
    overruns: u32,
    /// Timer1's clock ([`timer::clock_counts`]) at the SysTick that began
    /// the last tick (its reading less how late the tick began); at
    /// SysTick's start before the first.
    systick_clock: u32,
    /// Servo periods that passed without their tick: SysTick was held
    /// (masked, or a tick ran) through more than one period, so its
    /// exception, pending once, stood for two. The controller's clock
    /// (ticks handled × the period) is behind real time by as many periods.
    /// Counted from the boot's self-check, which loses one on purpose.
    lost_ticks: u64,
    logq: LogWriter,
}

/// The servo state, written once before SysTick is enabled; then used by
/// the SysTick handler, and by the main loop only through [`with_servo`],
/// with SysTick masked.
static SERVO: Slot<Servo> = Slot::uninit();

/// The executor's storage (≈ 25 KiB), built in place by `Executor::init`
/// in `init_statics`, which takes the one reference to it; then reached
/// only through the servo state.
static EXECUTOR: Slot<Executor> = Slot::uninit();

/// Runs `f` on the servo state from the main loop, SysTick masked (BASEPRI
/// at its priority; Timer0 and the receive interrupt still run). A tick due
/// meanwhile starts when `f` returns. The longest hold is logged
/// (`hold_max`, system clock counts, from Timer1: in full, however long).
/// Holds are short
/// copies and look-ups, or the watchdog's stop, planned in its hold as a
/// faulting tick plans its own (at most 8,880 instructions measured).
fn with_servo<R>(f: impl FnOnce(&mut Servo) -> R) -> R {
    let old = basepri::read();
    basepri_max::write(SYSTICK_PRIORITY);
    compiler_fence(Ordering::SeqCst);
    let before = timer::clock_counts();
    // SAFETY: SysTick is masked, and the state was written before its
    // interrupt was enabled (`main`).
    let r = f(unsafe { (*SERVO.get()).assume_init_mut() });
    HOLD_MAX.fetch_max(
        timer::clock_counts().wrapping_sub(before),
        Ordering::Relaxed,
    );
    compiler_fence(Ordering::SeqCst);
    // SAFETY: restores the main loop's own BASEPRI (0).
    unsafe { basepri::write(old) };
    r
}

/// The executor as the link side reaches it: through [`with_servo`].
struct SharedExecutor;

impl ExecutorAccess for SharedExecutor {
    fn with<R>(&mut self, f: impl FnOnce(&mut Executor) -> R) -> R {
        with_servo(|s| f(s.executor))
    }
}

#[exception]
fn SysTick() {
    let tick = TICKS.fetch_add(1, Ordering::AcqRel).wrapping_add(1);
    let late = counts_into_tick();
    // SAFETY: the main loop reaches the state only with SysTick masked, and
    // it was written before this interrupt was enabled.
    let servo = unsafe { (*SERVO.get()).assume_init_mut() };
    servo.tick(tick, late);
}

/// UART0, the protocol link.
const UART0: usize = 0x4000_4000;
/// UART1, the text log.
const UART1: usize = 0x4000_5000;

#[exception]
unsafe fn DefaultHandler(irqn: i16) {
    if irqn == gripper::TIMER0_IRQ as i16 {
        // Timer0 outranks SysTick: a SysTick that came and waits is a tick
        // begun, and the counts run from it.
        let ticks = TICKS.load(Ordering::Acquire);
        let (waiting, counts) = systick_waiting_and_counts();
        gripper::on_timer0(ticks.wrapping_add(u32::from(waiting)), counts);
    } else if irqn == UART0_RX_IRQ as i16 {
        // SAFETY: written before this interrupt was unmasked, used only here;
        // the UART's receive side and interrupt registers are this
        // handler's (the main loop transmits).
        let writer = unsafe { (*RX.get()).assume_init_mut() };
        writer.on_interrupt(&unsafe { Uart::new(UART0) });
        RX_PAUSED.store(writer.paused(), Ordering::Release);
        RX_FULL.store(writer.full, Ordering::Relaxed);
        RX_OVERRUNS.store(writer.overruns, Ordering::Relaxed);
    }
}

/// SysTick counts elapsed since the current servo tick began: the
/// exception comes as the counter reaches 0, which it reads for one count
/// before it reloads and counts down from the reload value.
fn counts_into_tick() -> u32 {
    match SYST::get_current() {
        0 => 0,
        current => (SYST::get_reload() + 1).saturating_sub(current),
    }
}

/// Whether a SysTick came that its handler has not begun, and the counts
/// since the latest SysTick; the counter is read on both sides of the
/// pending flag, so a reload between the readings counts as one.
fn systick_waiting_and_counts() -> (bool, u32) {
    let first = counts_into_tick();
    let waiting = SCB::is_pendst_pending();
    let second = counts_into_tick();
    (waiting || second < first, second)
}

/// SysTick counts from `before` to `after`, two readings less than a period
/// apart (it counts down; a reload in between adds one period).
fn counts_between(before: u32, after: u32) -> u32 {
    if after <= before {
        before - after
    } else {
        before + SYST::get_reload() + 1 - after
    }
}

/// Cost in system clock counts of a repeated piece of work (the ticks of one
/// phase, the receive calls): how often, the sum, the largest.
#[derive(Default)]
struct WorkCost {
    count: u32,
    counts: u64,
    max: u32,
}

impl WorkCost {
    fn add(&mut self, counts: u32) {
        self.count = self.count.saturating_add(1);
        self.counts = self.counts.saturating_add(u64::from(counts));
        self.max = self.max.max(counts);
    }
}

impl Servo {
    /// One servo period, in the SysTick handler: measure, tick, command the
    /// arm and the gripper. `tick` counts SysTicks since boot; `late` is
    /// how long after its SysTick the handler began, counts.
    fn tick(&mut self, tick: u32, late: u32) {
        self.start_late_max = self.start_late_max.max(late);
        self.ticks_handled = self.ticks_handled.wrapping_add(1);
        // Periods from the last tick's SysTick to this one's, on the clock
        // (rounded: the clock is read a little after `late`); one each,
        // unless ticks were lost in between. Ticks come far less than the
        // clock's 171 s apart.
        let per_tick = self.period_us * COUNTS_PER_US;
        let systick_clock = timer::clock_counts().wrapping_sub(late);
        let periods = (systick_clock.wrapping_sub(self.systick_clock) + per_tick / 2) / per_tick;
        self.systick_clock = systick_clock;
        self.lost_ticks += u64::from(periods.saturating_sub(1));
        let period_us = self.period_us;
        let now_us = self.ticks_handled * u64::from(period_us);
        self.now_us = now_us;
        let measured = self.arm.measure();
        let phase = self.executor.phase();
        let before = SYST::get_current();
        let setpoint = self.executor.tick(now_us, &measured);
        let counts = counts_between(before, SYST::get_current());
        match (phase, self.executor.phase()) {
            (Phase::Stopping, _) => self.stopping.add(counts),
            (_, Phase::Stopping) => self.stop_planned.add(counts),
            (Phase::Running, _) => self.running.add(counts),
            (Phase::Idle, _) => self.idle.add(counts),
            _ => {}
        }
        if let Some(at_us) = setpoint.release_at_us {
            // Counts from this moment to the instant (which lies in the
            // coming servo period); at least one, so a late one fires now.
            // (A SysTick already waiting means this tick ran into the next
            // period, whose counts the counter shows.)
            let (waiting, counts) = systick_waiting_and_counts();
            let periods = self.ticks_handled + u64::from(waiting);
            let now_counts = periods * u64::from(period_us * COUNTS_PER_US) + u64::from(counts);
            let due = (at_us * u64::from(COUNTS_PER_US)).saturating_sub(now_counts);
            gripper::arm_release(due.min(u64::from(u32::MAX)) as u32);
            self.logq.line(format_args!(
                "release armed now_counts={now_counts} due_counts={due} target_us={at_us}"
            ));
            self.release_at_us = Some(at_us);
        } else if setpoint.gripper == GripperState::Open {
            self.release_at_us = None;
            gripper::set(GripperState::Open);
        } else if self.release_at_us.is_some_and(|at| now_us <= at) {
            // Armed for an instant inside this period: the timer owns the
            // output until the executor reports it open.
        } else {
            self.release_at_us = None;
            gripper::set(setpoint.gripper);
        }
        self.arm.step(&setpoint, period_us as f32 * 1e-6);
        // A SysTick pending now came while this tick ran: it overran its
        // period (and the next tick starts late).
        if SCB::is_pendst_pending() {
            self.overruns += 1;
        }
        if tick.is_multiple_of(1000) {
            let dropped = self.logq.dropped_lines();
            self.logq.line(format_args!(
                "bench running_ticks={} running_counts={} running_max={} idle_ticks={} idle_counts={} overruns={} log_dropped_lines={}",
                self.running.count, self.running.counts, self.running.max, self.idle.count,
                self.idle.counts, self.overruns, dropped
            ));
            self.logq.line(format_args!(
                "bench_stop planned_ticks={} planned_max={} stopping_ticks={} stopping_counts={} stopping_max={}",
                self.stop_planned.count,
                self.stop_planned.max,
                self.stopping.count,
                self.stopping.counts,
                self.stopping.max
            ));
        }
    }
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    // SAFETY: UART1 is the log; a panic ends all other use of it.
    let mut log = unsafe { Uart::new(UART1) };
    let _ = writeln!(log, "panic: {info}");
    loop {
        cortex_m::asm::wfi();
    }
}

/// What the main loop keeps of [`init_statics`]: the link side and its
/// queues' main-loop ends.
struct Statics {
    link: &'static mut Link,
    tx: &'static mut TxQueue<TX_QUEUE_BYTES>,
    log_reader: LogReader,
    rx_reader: RxReader,
}

/// Builds the executor, the servo state, the link side and the queues in
/// their statics (so llvm-size counts them). The executor is built in
/// place by `Executor::init`: a value built first would pass through the
/// stack (it is ≈ 25 KiB). Out of line: what does pass through this
/// function's frame (the link side) is gone when it returns, instead of
/// staying reserved in `main`'s.
#[inline(never)]
fn init_statics(config: ControllerConfig) -> Statics {
    let period_us = config.servo_period_us;
    let link: &'static mut Link =
        cortex_m::singleton!(: Link = Link::new(&config)).expect("taken once");
    let tx: &'static mut TxQueue<TX_QUEUE_BYTES> =
        cortex_m::singleton!(: TxQueue<TX_QUEUE_BYTES> = TxQueue::new()).expect("taken once");
    let queue: &'static mut LogQueue<LOG_QUEUE_BYTES> =
        cortex_m::singleton!(: LogQueue<LOG_QUEUE_BYTES> = LogQueue::new()).expect("taken once");
    let (log_writer, log_reader) = log_queue(queue);
    let received: &'static mut RxQueue<RX_QUEUE_BYTES> =
        cortex_m::singleton!(: RxQueue<RX_QUEUE_BYTES> = RxQueue::new()).expect("taken once");
    let (rx_writer, rx_reader) = rx_queue(received);
    // SAFETY: written once, before UART0's receive interrupt (its only
    // user) is unmasked in `main`.
    unsafe { (*RX.get()).write(rx_writer) };
    // SAFETY: the one reference to the executor's storage, taken once
    // here; SysTick, which reaches it through the servo state, is not yet
    // enabled.
    let slot = unsafe { &mut *EXECUTOR.get() };
    // In place: a value returned by `Executor::new` would pass through the
    // stack (the knot buffer alone is 22 KiB). (No `expect`: formatting
    // the error would link float formatting.)
    let Ok(executor) = Executor::init(slot, config) else {
        panic!("the board's controller configuration is invalid");
    };
    // SAFETY: written once, before SysTick (the state's other user) is
    // enabled in `main`.
    unsafe {
        (*SERVO.get()).write(Servo {
            executor,
            arm: SimPlant::new(&HOME_RAD),
            period_us,
            ticks_handled: 0,
            now_us: 0,
            release_at_us: None,
            running: WorkCost::default(),
            idle: WorkCost::default(),
            stop_planned: WorkCost::default(),
            stopping: WorkCost::default(),
            start_late_max: 0,
            overruns: 0,
            systick_clock: 0,
            lost_ticks: 0,
            logq: log_writer,
        });
    }
    Statics {
        link,
        tx,
        log_reader,
        rx_reader,
    }
}

#[entry]
fn main() -> ! {
    // The boot's own stack use is measured too (what building the statics
    // passes through the stack).
    stack::paint();
    {
        static mut HEAP_MEM: [MaybeUninit<u8>; HEAP_BYTES] = [MaybeUninit::uninit(); HEAP_BYTES];
        // SAFETY: called once, before anything allocates.
        unsafe { HEAP.init(&raw mut HEAP_MEM as usize, HEAP_BYTES) }
    }
    // SAFETY: UART0 and UART1 are used only through these handles.
    let uart = unsafe { Uart::new(UART0) };
    let mut log = unsafe { Uart::new(UART1) };
    uart.init(16);
    log.init(16);

    let config = ControllerConfig::ur5e_default();
    let period_us = config.servo_period_us;
    let Statics {
        link,
        tx,
        mut log_reader,
        mut rx_reader,
    } = init_statics(config);
    let boot_stack_bytes = stack::high_water_bytes();
    let _ = writeln!(
        log,
        "ballista mps2-an500 boot: servo {} us, heap used {} of {} bytes, stack used at boot {} bytes",
        period_us,
        HEAP.used(),
        HEAP_BYTES,
        boot_stack_bytes
    );

    let mut core = cortex_m::Peripherals::take().expect("taken once");
    // After the executor and the link were built (their construction
    // passes through the stack), before any interrupt: what is measured is
    // the running board's stack.
    stack::paint();
    // SAFETY: priorities are set before the interrupts are enabled.
    unsafe {
        core.SCB
            .set_priority(SystemHandler::SysTick, SYSTICK_PRIORITY);
        core.NVIC.set_priority(Irq(UART0_RX_IRQ), UART0_RX_PRIORITY);
    };
    core.SYST.set_clock_source(SystClkSource::Core);
    core.SYST.set_reload(period_us * COUNTS_PER_US - 1);
    core.SYST.clear_current();
    core.SYST.enable_interrupt();
    // The clock starts with SysTick, for the lost-tick count.
    timer::start_clock();
    let clock_start = timer::clock_counts();
    with_servo(|s| s.systick_clock = clock_start);
    core.SYST.enable_counter();
    // The lost-tick count checks itself: with the servo state held for two
    // and a half periods from SysTick's start, the SysTicks at the first
    // and the second period come as one exception, and one period passes
    // without its tick (a hold of that length begun half a period or more
    // into a period would lose two). Before any session; the figures the
    // bench lines report start after it.
    let per_tick = period_us * COUNTS_PER_US;
    with_servo(|_| {
        let held_from = timer::clock_counts();
        while timer::clock_counts().wrapping_sub(held_from) < per_tick / 2 * 5 {}
    });
    // The pending tick runs once BASEPRI is lowered; the architecture
    // promises that only after an instruction barrier (QEMU at once).
    cortex_m::asm::isb();
    let waited_from = timer::clock_counts();
    while TICKS.load(Ordering::Acquire) == 0
        && timer::clock_counts().wrapping_sub(waited_from) < per_tick
    {}
    let lost_at_boot = with_servo(|s| {
        s.start_late_max = 0;
        core::mem::take(&mut s.lost_ticks)
    });
    HOLD_MAX.store(0, Ordering::Relaxed);
    let _ = writeln!(
        log,
        "clock self-check: servo state held 2.5 periods, lost_ticks={lost_at_boot} (1 expected)"
    );
    uart.set_rx_interrupt(true);
    // SAFETY: the Timer0 handler only touches the gripper output and
    // atomics; UART0's receive handler only its queue end and the UART's
    // receive side.
    unsafe {
        NVIC::unmask(Irq(gripper::TIMER0_IRQ));
        NVIC::unmask(Irq(UART0_RX_IRQ));
    }
    // A byte that came before the interrupt was on raised none: take it.
    NVIC::pend(Irq(UART0_RX_IRQ));

    let mut executor = SharedExecutor;
    let mut frame = [0u8; MAX_FRAME_LEN];
    let mut rx = [0u8; 256];
    let mut receiving = WorkCost::default();
    let mut seen = TICKS.load(Ordering::Acquire);
    let mut now_us = 0u64;
    loop {
        // Bytes are taken as they come, stamped with the last tick's time.
        // The tick preempts their handling: the link holds the executor
        // only to look up and to buffer, never while it checks knots.
        let n = rx_reader.read(&mut rx);
        if n > 0 {
            let before = timer::clock_counts();
            link.receive(&mut executor, &rx[..n], now_us);
            // Wall time, the ticks that preempted the call included.
            receiving.add(timer::clock_counts().wrapping_sub(before));
        }
        if n > 0 && RX_PAUSED.load(Ordering::Acquire) {
            // The queue filled and the interrupt went off, a byte left in
            // the UART: there is room now; the interrupt takes it and turns
            // itself on again.
            NVIC::pend(Irq(UART0_RX_IRQ));
        }
        // After each tick and each receive: watchdog, the tick's events and
        // telemetry, frames out, the log. (An idle pass reads the receive
        // queue and the tick count, and the transmit and log queues.)
        let ticks = TICKS.load(Ordering::Acquire);
        if n > 0 || ticks != seen {
            let report = ticks / 1000 != seen / 1000;
            // Scanned outside the hold: it reads up to 64 KiB.
            let stack_used = if report { stack::high_water_bytes() } else { 0 };
            seen = ticks;
            now_us = with_servo(|s| s.now_us);
            link.poll(&mut executor, now_us);
            let fired = gripper::FIRED_TICK.load(Ordering::Acquire);
            with_servo(|s| {
                if fired != u32::MAX {
                    gripper::FIRED_TICK.store(u32::MAX, Ordering::Release);
                    let counts = gripper::FIRED_COUNTS.load(Ordering::Relaxed);
                    let at_us =
                        u64::from(fired) * u64::from(period_us) + u64::from(counts / COUNTS_PER_US);
                    s.logq
                        .line(format_args!("release output switched at_us={at_us}"));
                }
                if report {
                    s.logq.line(format_args!(
                        "bench_receive calls={} counts={} max={} tick_start_late_max={} hold_max={} lost_ticks={} rx_full={} rx_overruns={} stack_used={}",
                        receiving.count,
                        receiving.counts,
                        receiving.max,
                        s.start_late_max,
                        HOLD_MAX.load(Ordering::Relaxed),
                        s.lost_ticks,
                        RX_FULL.load(Ordering::Relaxed),
                        RX_OVERRUNS.load(Ordering::Relaxed),
                        stack_used
                    ));
                }
            });
            // Frames leave the session only when the queue has room for
            // one: what the UART cannot take yet stays with the session,
            // never lost.
            while tx.free() >= MAX_FRAME_LEN {
                let Some(n) = link.poll_transmit(&mut executor, now_us, &mut frame) else {
                    break;
                };
                tx.push_frame(&frame[..n]);
            }
        }
        tx.pump(&uart);
        log_reader.pump(&log);
        if n == 0 {
            // Nothing came: look again after IDLE_POLL_CYCLES (an emulator
            // runs a tight loop's register reads slowly).
            cortex_m::asm::delay(IDLE_POLL_CYCLES);
        }
    }
}

/// An MPS2 interrupt number for the NVIC.
#[derive(Clone, Copy)]
struct Irq(u16);

// SAFETY: returns the interrupt's number, which is below MPS2's 32 lines.
unsafe impl cortex_m::interrupt::InterruptNumber for Irq {
    fn number(self) -> u16 {
        self.0
    }
}
