//! Reliability over a seeded lossy duplex: drops, duplicates, reordering and
//! bit flips; 10,000 messages arrive exactly once and in order.

use std::collections::VecDeque;

use ballista_shared::link::{Endpoint, LinkConfig, Received, SendError};
use ballista_shared::MAX_FRAME_LEN;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Fault rates of one direction.
#[derive(Clone, Copy)]
struct Faults {
    drop: f64,
    duplicate: f64,
    reorder: f64,
    bit_error_per_frame: f64,
    latency_us: u64,
}

/// One direction of the duplex: frames in flight with their arrival time.
struct Lane {
    faults: Faults,
    in_flight: VecDeque<(u64, Vec<u8>)>,
}

impl Lane {
    fn push(&mut self, now: u64, mut frame: Vec<u8>, rng: &mut ChaCha8Rng) {
        if rng.random_bool(self.faults.drop) {
            return;
        }
        if rng.random_bool(self.faults.bit_error_per_frame) {
            let bit = rng.random_range(0..frame.len() * 8);
            frame[bit / 8] ^= 1 << (bit % 8);
        }
        let mut at = now + self.faults.latency_us;
        if rng.random_bool(self.faults.reorder) {
            at += rng.random_range(1..3 * self.faults.latency_us);
        }
        if rng.random_bool(self.faults.duplicate) {
            self.in_flight.push_back((at + 50, frame.clone()));
        }
        self.in_flight.push_back((at, frame));
        self.in_flight.make_contiguous().sort_by_key(|(t, _)| *t);
    }

    fn due(&mut self, now: u64) -> Vec<Vec<u8>> {
        let mut out = Vec::new();
        while self.in_flight.front().is_some_and(|(t, _)| *t <= now) {
            out.push(self.in_flight.pop_front().unwrap().1);
        }
        out
    }
}

type Ep = Endpoint<u32, u32, 16, 4>;

fn pump(from: &mut Ep, lane: &mut Lane, now: u64, rng: &mut ChaCha8Rng) {
    let mut buf = [0u8; MAX_FRAME_LEN];
    while let Some(n) = from.poll_transmit(now, &mut buf) {
        lane.push(now, buf[..n].to_vec(), rng);
    }
}

fn deliver(to: &mut Ep, lane: &mut Lane, now: u64, got: &mut Vec<u32>) {
    for frame in lane.due(now) {
        let mut rest = &frame[..];
        while !rest.is_empty() {
            let (used, r) = to.receive(rest, now);
            rest = &rest[used..];
            if let Some(Received::Message { message, .. }) = r {
                got.push(message);
            }
        }
    }
}

fn run(seed: u64, faults: Faults, count: u32) -> (Vec<u32>, Vec<u32>, Ep, Ep) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut a = Ep::new(LinkConfig::default());
    let mut b = Ep::new(LinkConfig::default());
    a.open_session(1, 0);
    b.open_session(1, 0);
    let mut ab = Lane {
        faults,
        in_flight: VecDeque::new(),
    };
    let mut ba = Lane {
        faults,
        in_flight: VecDeque::new(),
    };
    let (mut at_b, mut at_a) = (Vec::new(), Vec::new());
    let (mut next_a, mut next_b) = (0u32, 0u32);
    let mut now = 0u64;
    // Bounded: ample time for `count` messages each way at the fault rates.
    while (at_b.len() < count as usize || at_a.len() < count as usize) && now < 600_000_000 {
        while next_a < count && a.send(next_a, 0) != Err(SendError::WindowFull) {
            next_a += 1;
        }
        while next_b < count && b.send(next_b, 0) != Err(SendError::WindowFull) {
            next_b += 1;
        }
        pump(&mut a, &mut ab, now, &mut rng);
        pump(&mut b, &mut ba, now, &mut rng);
        now += 250;
        deliver(&mut b, &mut ab, now, &mut at_b);
        deliver(&mut a, &mut ba, now, &mut at_a);
    }
    (at_a, at_b, a, b)
}

#[test]
fn ten_thousand_messages_arrive_exactly_once_in_order_over_a_lossy_duplex() {
    let faults = Faults {
        drop: 0.02,
        duplicate: 0.02,
        reorder: 0.05,
        bit_error_per_frame: 0.05,
        latency_us: 1_000,
    };
    let (at_a, at_b, a, b) = run(7, faults, 10_000);
    let expected: Vec<u32> = (0..10_000).collect();
    assert_eq!(at_b, expected);
    assert_eq!(at_a, expected);
    // The faults happened and were recovered from, not avoided.
    let s = a.stats();
    assert!(s.retransmissions > 100, "{s}");
    assert!(
        s.crc_errors + s.cobs_errors + s.payload_errors + s.too_short > 100,
        "{s}"
    );
    assert!(b.stats().duplicates > 0, "{}", b.stats());
}

#[test]
fn a_perfect_link_needs_no_retransmission_and_measures_its_rtt() {
    let faults = Faults {
        drop: 0.0,
        duplicate: 0.0,
        reorder: 0.0,
        bit_error_per_frame: 0.0,
        latency_us: 1_000,
    };
    let (_, at_b, a, _) = run(1, faults, 1_000);
    assert_eq!(at_b.len(), 1_000);
    assert_eq!(a.stats().retransmissions, 0, "{}", a.stats());
    let srtt = a.srtt_us().unwrap();
    assert!((2_000..=3_000).contains(&srtt), "srtt {srtt}");
}

/// A frame lost just before the clock goes back is sent again at once on
/// the new time base, not after the clock has caught up with the old one.
#[test]
fn a_lost_frame_is_resent_after_the_clock_goes_back() {
    let mut a = Ep::new(LinkConfig::default());
    a.open_session(1, 0);
    a.send(7, 0).unwrap();
    let mut buf = [0u8; MAX_FRAME_LEN];
    // Sent at 5 s, and lost.
    assert!(a.poll_transmit(5_000_000, &mut buf).is_some());
    assert!(a.poll_transmit(5_000_001, &mut buf).is_none());
    // The clock restarts near zero: the frame goes again.
    assert!(a.poll_transmit(1_000, &mut buf).is_some(), "resent at once");
    // And then keeps the usual timeout on the new base.
    assert!(a.poll_transmit(1_001, &mut buf).is_none());
}
