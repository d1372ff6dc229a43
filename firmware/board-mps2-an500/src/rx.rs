//! The receive queue between UART0's receive interrupt and the main loop.
//!
//! The interrupt moves each byte into the queue as it arrives (the CMSDK
//! UART holds one byte, 6.4 µs at 1.56 Mbaud, shorter than a tick or a knot
//! check), and the main loop reads them without a lock. With the queue
//! full, the interrupt leaves the byte in the UART and turns itself off;
//! the main loop, having read, pends it, and it takes the byte and turns
//! itself on again.
//!
//! Only `core` and `heapless` here, and the UART behind [`RxPort`]: the
//! protocol is tested on the host against a model of the UART
//! (`firmware/tests/rx_queue.rs`).

/// The receive side of a UART, as the receive interrupt drives it.
pub trait RxPort {
    /// Ends the receive interrupt's request (the byte stays to be read).
    fn clear_rx_interrupt(&self);
    /// Whether a byte was lost since the last call, because it came while
    /// the last was unread (clears the flag).
    fn take_overrun(&self) -> bool;
    /// Whether a received byte is waiting.
    fn rx_ready(&self) -> bool;
    /// Takes the waiting byte.
    fn read_byte(&self) -> u8;
    /// Raises the receive interrupt for every byte that arrives (or, while
    /// `on` is false, for none).
    fn set_rx_interrupt(&self, on: bool);
}

/// The queue: 4,095 bytes for a `RxQueue<4096>` (one slot stays free).
pub type RxQueue<const N: usize> = heapless::spsc::Queue<u8, N>;

/// The interrupt's end of an [`RxQueue`]; it alone writes the UART's
/// receive-interrupt enable.
pub struct RxWriter {
    producer: heapless::spsc::Producer<'static, u8>,
    /// The queue filled and the interrupt is off.
    paused: bool,
    /// Times the queue filled.
    pub full: u32,
    /// Times the UART lost bytes: one came while the last was unread
    /// (hardware has no flow control; QEMU holds bytes back instead).
    pub overruns: u32,
}

/// The main loop's end of an [`RxQueue`].
pub struct RxReader {
    consumer: heapless::spsc::Consumer<'static, u8>,
}

/// Splits `queue` into the interrupt's and the main loop's ends.
pub fn rx_queue<const N: usize>(queue: &'static mut RxQueue<N>) -> (RxWriter, RxReader) {
    let (producer, consumer) = queue.split();
    (
        RxWriter {
            producer,
            paused: false,
            full: 0,
            overruns: 0,
        },
        RxReader { consumer },
    )
}

impl RxWriter {
    /// The receive interrupt (also pended by the main loop after it read):
    /// moves the waiting bytes from `uart` into the queue. With the queue
    /// full it leaves the byte in the UART and turns the interrupt off
    /// until a later call finds room. (QEMU's sender then waits; on
    /// hardware further bytes overrun, counted, and the link's CRC and
    /// retransmission recover the frame.)
    pub fn on_interrupt(&mut self, uart: &impl RxPort) {
        uart.clear_rx_interrupt();
        if uart.take_overrun() {
            self.overruns = self.overruns.saturating_add(1);
        }
        loop {
            while uart.rx_ready() {
                if !self.producer.ready() {
                    if !self.paused {
                        self.paused = true;
                        self.full = self.full.saturating_add(1);
                        uart.set_rx_interrupt(false);
                    }
                    return;
                }
                let _ = self.producer.enqueue(uart.read_byte());
            }
            if !self.paused {
                return;
            }
            self.paused = false;
            uart.set_rx_interrupt(true);
            // A byte that came after the last look, while the interrupt
            // was still off, raised no request, and turning it on raises
            // none (CMSDK): look once more. (Otherwise, with QEMU's sender
            // waiting on it, nothing would ever take it.)
        }
    }

    /// Whether the interrupt is off for a full queue: the main loop pends
    /// it once it has read.
    pub fn paused(&self) -> bool {
        self.paused
    }
}

impl RxReader {
    /// Takes up to `buf.len()` received bytes.
    pub fn read(&mut self, buf: &mut [u8]) -> usize {
        let mut n = 0;
        for slot in buf.iter_mut() {
            let Some(b) = self.consumer.dequeue() else {
                break;
            };
            *slot = b;
            n += 1;
        }
        n
    }
}
