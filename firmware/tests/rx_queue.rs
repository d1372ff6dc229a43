//! The board's receive queue (`board-mps2-an500/src/rx.rs`) against a model
//! of the CMSDK UART's receive side: a one-byte holding register, an
//! overrun flag, an interrupt raised per byte while enabled, and an NVIC
//! line the main loop can pend. The main loop reads as the board's does
//! (up to 256 bytes a pass, then pends the interrupt if it went off for a
//! full queue), slowly enough for the queue to fill. The QEMU tests never
//! fill it: QEMU delivers bytes no faster than the board drains them.

use std::cell::Cell;

#[path = "../board-mps2-an500/src/rx.rs"]
mod rx;

use rx::{rx_queue, RxPort, RxQueue};

/// The board's queue size.
const QUEUE_BYTES: usize = 4096;

/// The UART's receive side and its interrupt line.
#[derive(Default)]
struct ModelUart {
    holding: Cell<Option<u8>>,
    overrun: Cell<bool>,
    interrupt_enabled: Cell<bool>,
    /// The UART's interrupt status (set by a byte while enabled).
    requesting: Cell<bool>,
    /// Pended in the NVIC by software.
    pended: Cell<bool>,
}

impl ModelUart {
    /// A byte comes off the line: into the holding register, or lost.
    fn arrive(&self, byte: u8) {
        if self.holding.get().is_some() {
            self.overrun.set(true);
        } else {
            self.holding.set(Some(byte));
        }
        if self.interrupt_enabled.get() {
            self.requesting.set(true);
        }
    }

    fn interrupt_due(&self) -> bool {
        self.requesting.get() || self.pended.get()
    }
}

impl RxPort for ModelUart {
    fn clear_rx_interrupt(&self) {
        self.requesting.set(false);
        self.pended.set(false);
    }

    fn take_overrun(&self) -> bool {
        self.overrun.replace(false)
    }

    fn rx_ready(&self) -> bool {
        self.holding.get().is_some()
    }

    fn read_byte(&self) -> u8 {
        self.holding.take().expect("a byte is waiting")
    }

    fn set_rx_interrupt(&self, on: bool) {
        self.interrupt_enabled.set(on);
        // A byte already waiting raises the request when enabled.
        if on && self.holding.get().is_some() {
            self.requesting.set(true);
        }
    }
}

/// What a run of the model delivered.
struct Run {
    received: Vec<u8>,
    full: u32,
    overruns: u32,
}

/// `sent` bytes, one offered per step; the sender waits while the holding
/// register is full if `flow_control` (QEMU), else the byte comes anyway
/// (hardware). The main loop reads a pass every `read_every` steps; after
/// the last byte it keeps reading until the queue and the UART are empty,
/// or gives up after a million idle passes (a stall).
fn run(sent: &[u8], flow_control: bool, read_every: usize) -> Run {
    let queue: &'static mut RxQueue<QUEUE_BYTES> = Box::leak(Box::new(RxQueue::new()));
    let (mut writer, mut reader) = rx_queue(queue);
    let uart = ModelUart::default();
    uart.set_rx_interrupt(true);
    let mut received = Vec::new();
    let mut next = 0;
    let mut buf = [0u8; 256];
    let mut idle_passes = 0;
    for step in 0.. {
        if next < sent.len() && !(flow_control && uart.rx_ready()) {
            uart.arrive(sent[next]);
            next += 1;
        }
        // The interrupt outranks the main loop: it runs as soon as due.
        if uart.interrupt_due() {
            writer.on_interrupt(&uart);
        }
        if step % read_every == 0 {
            let n = reader.read(&mut buf);
            received.extend_from_slice(&buf[..n]);
            if n > 0 && writer.paused() {
                uart.pended.set(true);
            }
            let drained = next == sent.len() && n == 0 && !uart.rx_ready();
            idle_passes = if drained { idle_passes + 1 } else { 0 };
            if idle_passes > 3 || step > 1_000_000 * read_every {
                break;
            }
        }
    }
    Run {
        received,
        full: writer.full,
        overruns: writer.overruns,
    }
}

fn bytes(n: usize) -> Vec<u8> {
    (0..n).map(|i| (i * 7 + i / 251) as u8).collect()
}

#[test]
fn a_full_queue_pauses_the_interrupt_and_the_main_loop_resumes_it_with_no_byte_lost() {
    // QEMU's sender waits while the UART holds a byte. The main loop reads
    // 256 bytes every 300 byte times: the queue fills again and again.
    let sent = bytes(100_000);
    let r = run(&sent, true, 300);
    assert!(r.full > 10, "the queue filled {} times", r.full);
    assert_eq!(r.overruns, 0);
    assert_eq!(r.received.len(), sent.len(), "every byte arrives");
    assert!(r.received == sent, "in order");
}

#[test]
fn on_hardware_a_full_queue_loses_bytes_counted_and_reception_resumes() {
    // No flow control: while the interrupt is off, bytes overrun the UART.
    let sent = bytes(100_000);
    let r = run(&sent, false, 300);
    assert!(r.full > 10, "the queue filled {} times", r.full);
    assert!(r.overruns > 0);
    assert!(r.received.len() < sent.len());
    // What arrives is the sent stream with gaps: in order, nothing
    // duplicated or made up, and its last bytes (reception resumed).
    let mut rest = sent.iter();
    for b in &r.received {
        assert!(rest.any(|s| s == b), "an in-order subsequence");
    }
    assert_eq!(r.received.last(), sent.last());
}

#[test]
fn a_main_loop_that_keeps_up_never_fills_the_queue() {
    let sent = bytes(20_000);
    let r = run(&sent, false, 100);
    assert_eq!((r.full, r.overruns), (0, 0));
    assert!(r.received == sent);
}
