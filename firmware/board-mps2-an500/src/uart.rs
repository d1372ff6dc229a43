//! CMSDK APB UART (Arm Cortex-M System Design Kit), as on the MPS2 FPGA
//! images: UART0 at 0x4000_4000 carries the Ballista protocol, UART1 at
//! 0x4000_5000 a text log (boot, benchmark figures, release timing).

use core::ptr::{read_volatile, write_volatile};

use crate::rx::RxPort;

/// Register offsets, bytes.
const DATA: usize = 0x00;
const STATE: usize = 0x04;
const CTRL: usize = 0x08;
const INTCLEAR: usize = 0x0C;
const BAUDDIV: usize = 0x10;

const STATE_TX_FULL: u32 = 1 << 0;
const STATE_RX_FULL: u32 = 1 << 1;
/// A byte arrived while the last was unread (write 1 to clear).
const STATE_RX_OVERRUN: u32 = 1 << 3;
const CTRL_TX_EN: u32 = 1 << 0;
const CTRL_RX_EN: u32 = 1 << 1;
const CTRL_RX_INT_EN: u32 = 1 << 3;
const INT_RX: u32 = 1 << 1;

/// One CMSDK UART.
pub struct Uart {
    base: usize,
}

impl Uart {
    /// The UART whose registers start at `base`.
    ///
    /// # Safety
    /// `base` must be a CMSDK UART not driven elsewhere.
    pub const unsafe fn new(base: usize) -> Self {
        Self { base }
    }

    fn read(&self, offset: usize) -> u32 {
        // SAFETY: the register block is mapped at `base` (see `new`).
        unsafe { read_volatile((self.base + offset) as *const u32) }
    }

    fn write(&self, offset: usize, value: u32) {
        // SAFETY: as in `read`.
        unsafe { write_volatile((self.base + offset) as *mut u32, value) }
    }

    /// Enables transmit and receive. `bauddiv` = bus clock / baud (≥ 16).
    pub fn init(&self, bauddiv: u32) {
        self.write(BAUDDIV, bauddiv.max(16));
        self.write(CTRL, CTRL_TX_EN | CTRL_RX_EN);
    }

    /// Writes one byte if the transmit buffer has room; `false` if not.
    pub fn try_write(&self, byte: u8) -> bool {
        if self.read(STATE) & STATE_TX_FULL != 0 {
            return false;
        }
        self.write(DATA, u32::from(byte));
        true
    }

    /// Writes all bytes, waiting while the transmit buffer is full (the
    /// text log only: the servo loop sends through a [`TxQueue`]).
    pub fn write_all(&self, bytes: &[u8]) {
        for &b in bytes {
            while self.read(STATE) & STATE_TX_FULL != 0 {}
            self.write(DATA, u32::from(b));
        }
    }
}

impl RxPort for Uart {
    fn clear_rx_interrupt(&self) {
        self.write(INTCLEAR, INT_RX);
    }

    fn take_overrun(&self) -> bool {
        let overrun = self.read(STATE) & STATE_RX_OVERRUN != 0;
        if overrun {
            self.write(STATE, STATE_RX_OVERRUN);
        }
        overrun
    }

    fn rx_ready(&self) -> bool {
        self.read(STATE) & STATE_RX_FULL != 0
    }

    fn read_byte(&self) -> u8 {
        self.read(DATA) as u8
    }

    fn set_rx_interrupt(&self, on: bool) {
        let ctrl = self.read(CTRL) & !CTRL_RX_INT_EN;
        self.write(CTRL, if on { ctrl | CTRL_RX_INT_EN } else { ctrl });
    }
}

impl core::fmt::Write for Uart {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        self.write_all(s.as_bytes());
        Ok(())
    }
}

/// Bytes waiting for a UART's transmit buffer: the servo loop hands whole
/// frames to it and moves on, and [`TxQueue::pump`] feeds the UART as it
/// empties, so a slow or stalled reader never holds up a tick.
pub struct TxQueue<const N: usize> {
    bytes: heapless::Deque<u8, N>,
}

impl<const N: usize> TxQueue<N> {
    /// An empty queue.
    pub const fn new() -> Self {
        Self {
            bytes: heapless::Deque::new(),
        }
    }

    /// Free bytes.
    pub fn free(&self) -> usize {
        N - self.bytes.len()
    }

    /// Queues a whole frame, or nothing when it does not fit (`false`).
    pub fn push_frame(&mut self, frame: &[u8]) -> bool {
        if frame.len() > self.free() {
            return false;
        }
        for &b in frame {
            let _ = self.bytes.push_back(b);
        }
        true
    }

    /// Moves bytes into the UART until its buffer is full or the queue is
    /// empty; at most `N` bytes per call.
    pub fn pump(&mut self, uart: &Uart) {
        pump(&mut self.bytes, uart);
    }
}

fn pump<const N: usize>(bytes: &mut heapless::Deque<u8, N>, uart: &Uart) {
    while let Some(&b) = bytes.front() {
        if !uart.try_write(b) {
            break;
        }
        bytes.pop_front();
    }
}

/// The text log's queue, written by the servo tick and the main loop (one
/// at a time: the main loop writes only with the tick masked) and read by
/// the main loop without a lock, so that an idle pass of the loop masks
/// nothing. [`LogWriter::line`] queues a whole line or, when it does not
/// fit, none of it (counted), never waiting for the UART;
/// [`LogReader::pump`] feeds the UART. A reader never sees a cut line.
/// (Boot and panic messages, outside the servo loop, go to the [`Uart`]
/// directly.)
pub type LogQueue<const N: usize> = heapless::spsc::Queue<u8, N>;

/// Longest log line, newline included; a longer one is dropped (counted).
pub const LOG_LINE_BYTES: usize = 192;

/// The writing end of a [`LogQueue`].
pub struct LogWriter {
    producer: heapless::spsc::Producer<'static, u8>,
    dropped_lines: u32,
}

/// The reading end of a [`LogQueue`].
pub struct LogReader {
    consumer: heapless::spsc::Consumer<'static, u8>,
}

/// Splits `queue` into its writing and reading ends.
pub fn log_queue<const N: usize>(queue: &'static mut LogQueue<N>) -> (LogWriter, LogReader) {
    let (producer, consumer) = queue.split();
    (
        LogWriter {
            producer,
            dropped_lines: 0,
        },
        LogReader { consumer },
    )
}

impl LogWriter {
    /// Lines dropped so far because the queue was full (or a line longer
    /// than [`LOG_LINE_BYTES`]).
    pub fn dropped_lines(&self) -> u32 {
        self.dropped_lines
    }

    /// Queues `args` and a newline as one line, whole or not at all.
    pub fn line(&mut self, args: core::fmt::Arguments<'_>) {
        use core::fmt::Write;
        let mut line: heapless::String<LOG_LINE_BYTES> = heapless::String::new();
        let formatted = line.write_fmt(args).is_ok() && line.push('\n').is_ok();
        // The reader only frees space meanwhile: the line fits.
        let free = self.producer.capacity() - self.producer.len();
        if !formatted || line.len() > free {
            self.dropped_lines = self.dropped_lines.saturating_add(1);
            return;
        }
        for &b in line.as_bytes() {
            let _ = self.producer.enqueue(b);
        }
    }
}

impl LogReader {
    /// Moves bytes into the UART until its buffer is full or the queue is
    /// empty.
    pub fn pump(&mut self, uart: &Uart) {
        while let Some(&b) = self.consumer.peek() {
            if !uart.try_write(b) {
                break;
            }
            let _ = self.consumer.dequeue();
        }
    }
}
