//! The board's receive queue (`board-mps2-an500/src/rx.rs`) against a model
//! of the CMSDK UART's receive side as QEMU implements it
//! (`hw/char/cmsdk-apb-uart.c`): a one-byte holding register, an overrun
//! flag, a receive request raised when a byte arrives while the interrupt
//! is enabled (enabling it raises none for a byte already waiting), and an
//! NVIC line the main loop can pend. The main loop reads as the board's
//! does (up to 256 bytes a pass, then pends the interrupt if it went off
//! for a full queue), slowly enough for the queue to fill. With QEMU's flow
//! control the sender offers the next byte whenever the holding register is
//! empty, in one test also right after the handler's every look that found
//! none.
//! The QEMU tests never fill the queue: QEMU delivers bytes no faster than
//! the board drains them.

use std::cell::Cell;

#[path = "../board-mps2-an500/src/rx.rs"]
mod rx;

use rx::{rx_queue, RxPort, RxQueue};

/// The board's queue size.
const QUEUE_BYTES: usize = 4096;

/// The UART's receive side, its interrupt line, and the sender.
struct ModelUart<'a> {
    holding: Cell<Option<u8>>,
    overrun: Cell<bool>,
    interrupt_enabled: Cell<bool>,
    /// The UART's interrupt status (set by a byte while enabled).
    requesting: Cell<bool>,
    /// Pended in the NVIC by software.
    pended: Cell<bool>,
    sent: &'a [u8],
    next: Cell<usize>,
    line: Line,
}

/// How bytes come.
#[derive(Clone, Copy, PartialEq)]
enum Line {
    /// QEMU's flow control, a byte offered once per step and also right
    /// after every look that found the UART empty: the handler's window
    /// between its last look and turning the interrupt back on, where a
    /// byte raises no request.
    QemuRacing,
    /// QEMU's flow control, a byte offered once per step.
    QemuPaced,
    /// Hardware: one byte per step, whatever the register holds.
    Hardware,
}

impl<'a> ModelUart<'a> {
    fn new(sent: &'a [u8], line: Line) -> Self {
        Self {
            holding: Cell::new(None),
            overrun: Cell::new(false),
            interrupt_enabled: Cell::new(false),
            requesting: Cell::new(false),
            pended: Cell::new(false),
            sent,
            next: Cell::new(0),
            line,
        }
    }

    /// The line offers its next byte: into the holding register, or (no
    /// flow control, register full) lost.
    fn offer(&self) {
        let Some(&byte) = self.sent.get(self.next.get()) else {
            return;
        };
        if self.holding.get().is_some() {
            if self.line != Line::Hardware {
                return;
            }
            self.overrun.set(true);
        } else {
            self.holding.set(Some(byte));
        }
        self.next.set(self.next.get() + 1);
        if self.interrupt_enabled.get() {
            self.requesting.set(true);
        }
    }

    fn all_sent(&self) -> bool {
        self.next.get() == self.sent.len()
    }

    fn interrupt_due(&self) -> bool {
        self.requesting.get() || self.pended.get()
    }
}

impl RxPort for ModelUart<'_> {
    fn clear_rx_interrupt(&self) {
        self.requesting.set(false);
        self.pended.set(false);
    }

    fn take_overrun(&self) -> bool {
        self.overrun.replace(false)
    }

    fn rx_ready(&self) -> bool {
        let ready = self.holding.get().is_some();
        if !ready && self.line == Line::QemuRacing {
            // Right after the look, before the handler's next access.
            self.offer();
        }
        ready
    }

    fn read_byte(&self) -> u8 {
        self.holding.take().expect("a byte is waiting")
    }

    fn set_rx_interrupt(&self, on: bool) {
        // CMSDK: no request for a byte already waiting.
        self.interrupt_enabled.set(on);
    }
}

/// What a run of the model delivered.
struct Run {
    received: Vec<u8>,
    full: u32,
    overruns: u32,
}

/// `sent` bytes as `line` delivers them. The main loop reads a pass every
/// `read_every` steps; after the last byte it keeps reading until the
/// queue and the UART are empty, or gives up after 1,000 passes that read
/// nothing (a stall).
fn run(sent: &[u8], line: Line, read_every: usize) -> Run {
    let queue: &'static mut RxQueue<QUEUE_BYTES> = Box::leak(Box::new(RxQueue::new()));
    let (mut writer, mut reader) = rx_queue(queue);
    let uart = ModelUart::new(sent, line);
    uart.interrupt_enabled.set(true);
    let mut received = Vec::new();
    let mut buf = [0u8; 256];
    let mut idle_passes = 0;
    for step in 0.. {
        uart.offer();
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
            let quiet = uart.all_sent() && n == 0;
            idle_passes = if quiet { idle_passes + 1 } else { 0 };
            // Done when the UART holds nothing either; a byte left there
            // for 1,000 passes is a stall.
            let drained = quiet && uart.holding.get().is_none();
            if drained && idle_passes > 3 || idle_passes > 1_000 || step > 1_000_000 * read_every {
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
    let r = run(&sent, Line::QemuPaced, 300);
    assert!(r.full > 10, "the queue filled {} times", r.full);
    assert_eq!(r.overruns, 0);
    assert_eq!(r.received.len(), sent.len(), "every byte arrives");
    assert!(r.received == sent, "in order");
}

#[test]
fn a_byte_that_comes_while_the_interrupt_resumes_is_taken() {
    // A byte comes right after the handler's last look, before it turns
    // the interrupt on again: it raises no request (nor does turning the
    // interrupt on), and the sender waits on it. Before the handler looked
    // again after resuming, reception stopped there for good.
    let sent = bytes(100_000);
    let r = run(&sent, Line::QemuRacing, 300);
    assert!(r.full > 0);
    assert_eq!(r.overruns, 0);
    assert_eq!(r.received.len(), sent.len(), "every byte arrives");
    assert!(r.received == sent, "in order");
}

#[test]
fn on_hardware_a_full_queue_loses_bytes_counted_and_reception_resumes() {
    // No flow control: while the interrupt is off, bytes overrun the UART.
    let sent = bytes(100_000);
    let r = run(&sent, Line::Hardware, 300);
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
    let r = run(&sent, Line::Hardware, 100);
    assert_eq!((r.full, r.overruns), (0, 0));
    assert!(r.received == sent);
}
