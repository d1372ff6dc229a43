//! The knot buffer: a fixed ring of compact knots. The running trajectory's
//! knots come first; a replacement's follow. Consumed knots free slots.

use ballista_shared::units::{Knot, MAX_JOINTS};
use heapless::Deque;

use crate::config::KNOT_CAPACITY;

/// A knot as stored: fixed arrays (absent derivatives are zero), so 256 of
/// them fit in 22 KiB (22,528 B).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct StoredKnot {
    /// Time since the trajectory start, µs.
    pub t_us: u32,
    /// Positions, rad.
    pub q: [f32; MAX_JOINTS],
    /// Velocities, rad/s (zero when the knot carries none).
    pub qd: [f32; MAX_JOINTS],
    /// Accelerations, rad/s² (zero when the knot carries none).
    pub qdd: [f32; MAX_JOINTS],
}

impl StoredKnot {
    /// Copies a wire knot; the fields the interpolation does not use are
    /// left zero (`use_qd`, `use_qdd`).
    pub fn from_knot(knot: &Knot, use_qd: bool, use_qdd: bool) -> Self {
        let mut out = StoredKnot {
            t_us: knot.t_us,
            ..Default::default()
        };
        copy(&mut out.q, &knot.q_rad);
        if use_qd {
            copy(&mut out.qd, &knot.qd_rad_s);
        }
        if use_qdd {
            copy(&mut out.qdd, &knot.qdd_rad_s2);
        }
        out
    }
}

fn copy(dst: &mut [f32; MAX_JOINTS], src: &[f32]) {
    for (d, &s) in dst.iter_mut().zip(src) {
        *d = s;
    }
}

/// Fixed-capacity FIFO of knots.
pub(crate) struct KnotBuffer {
    knots: Deque<StoredKnot, KNOT_CAPACITY>,
}

impl KnotBuffer {
    /// An empty buffer.
    pub const fn new() -> Self {
        Self {
            knots: Deque::new(),
        }
    }

    /// Free slots.
    pub fn free(&self) -> usize {
        KNOT_CAPACITY - self.knots.len()
    }

    /// The knot at `index` from the front.
    pub fn get(&self, index: usize) -> Option<&StoredKnot> {
        self.knots.get(index)
    }

    /// Appends a knot; `false` if full (callers check [`KnotBuffer::free`]).
    pub fn push(&mut self, knot: StoredKnot) -> bool {
        self.knots.push_back(knot).is_ok()
    }

    /// Drops the front knot.
    pub fn pop(&mut self) {
        let _ = self.knots.pop_front();
    }

    /// Keeps the first `len` knots, drops the rest.
    pub fn truncate(&mut self, len: usize) {
        self.knots.truncate(len);
    }

    /// Drops the first `n` knots.
    pub fn drop_front(&mut self, n: usize) {
        for _ in 0..n {
            if self.knots.pop_front().is_none() {
                break;
            }
        }
    }

    /// Drops everything.
    pub fn clear(&mut self) {
        self.knots.clear();
    }
}
