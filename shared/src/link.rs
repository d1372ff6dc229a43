//! Reliability as a sans-IO state machine: sequence numbers, cumulative acks
//! piggybacked on every frame, retransmission (go-back-N) on timeout with an RTT
//! estimate (RFC 6298, Karn's rule), duplicate suppression, and a send
//! window bounded by the peer's advertised free knot slots.
//!
//! The caller feeds received bytes with [`Endpoint::receive`], asks for bytes
//! to write with [`Endpoint::poll_transmit`], and owns all I/O and time. The
//! same code runs in firmware and in the async host.

use heapless::Deque;
use serde::{de::DeserializeOwned, Serialize};

use crate::frame::{encode_frame, Body, Decoded, Envelope, FrameDecoder};
use crate::stats::{bump, LinkStats};

/// Timing parameters of an [`Endpoint`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkConfig {
    /// Retransmission timeout before the first RTT sample, µs.
    pub initial_rto_us: u64,
    /// Smallest retransmission timeout, µs.
    pub min_rto_us: u64,
    /// Largest retransmission timeout (after backoff), µs.
    pub max_rto_us: u64,
}

impl Default for LinkConfig {
    fn default() -> Self {
        Self {
            initial_rto_us: 50_000,
            min_rto_us: 4_000,
            max_rto_us: 500_000,
        }
    }
}

/// Why a message could not be queued. Nothing was queued.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SendError {
    /// `W` frames are already awaiting acknowledgement.
    WindowFull,
    /// The peer has not advertised enough free knot slots.
    NoCredit,
    /// The datagram queue is full.
    QueueFull,
}

/// What [`Endpoint::receive`] produced from one frame.
#[derive(Debug, PartialEq)]
pub enum Received<M> {
    /// A message to act on, with the frame's session id and sequence number
    /// (0 for datagrams).
    Message {
        /// Session id of the frame.
        session_id: u8,
        /// Sequence number of the frame.
        seq: u8,
        /// The message.
        message: M,
        /// It came as a datagram: not sequenced, not deduplicated.
        datagram: bool,
    },
    /// A frame of another session; its header was not applied.
    WrongSession {
        /// The session id it carried.
        session_id: u8,
        /// Its sequence number.
        seq: u8,
        /// Its message, if any, so the owner can answer it (a `Hello`).
        message: Option<M>,
    },
}

struct Pending<M> {
    seq: u8,
    message: M,
    knots: u16,
    sent_at_us: Option<u64>,
    retransmitted: bool,
}

/// `true` if `a` precedes `b` in wrapping 8-bit sequence space.
fn seq_before(a: u8, b: u8) -> bool {
    (b.wrapping_sub(a) as i8) > 0
}

/// One end of a reliable link: sends `Tx`, receives `Rx`, keeps at most `W`
/// unacknowledged frames (`W` ≤ 64) and `D` queued datagrams.
pub struct Endpoint<Tx, Rx, const W: usize, const D: usize> {
    config: LinkConfig,
    session_id: u8,
    next_seq: u8,
    unacked: Deque<Pending<Tx>, W>,
    /// Index into `unacked` of the next frame to (re)transmit.
    cursor: usize,
    datagrams: Deque<(Option<u8>, Tx), D>,
    accept_any: bool,
    expected: u8,
    ack_pending: bool,
    last_ack_seen: u8,
    peer_credit: u16,
    own_credit: u16,
    srtt_us: Option<u64>,
    rttvar_us: u64,
    rto_us: u64,
    decoder: FrameDecoder,
    stats: LinkStats,
    _rx: core::marker::PhantomData<Rx>,
}

impl<Tx, Rx, const W: usize, const D: usize> Endpoint<Tx, Rx, W, D>
where
    Tx: Serialize + Clone,
    Rx: DeserializeOwned,
{
    /// A fresh endpoint in session 0 (before the handshake).
    pub fn new(config: LinkConfig) -> Self {
        Self {
            config,
            session_id: 0,
            next_seq: 0,
            unacked: Deque::new(),
            cursor: 0,
            datagrams: Deque::new(),
            accept_any: false,
            expected: 0,
            ack_pending: false,
            last_ack_seen: 0,
            peer_credit: 0,
            own_credit: 0,
            srtt_us: None,
            rttvar_us: 0,
            rto_us: config.initial_rto_us,
            decoder: FrameDecoder::new(),
            stats: LinkStats::default(),
            _rx: core::marker::PhantomData,
        }
    }

    /// Session id stamped on outgoing frames and required on incoming ones.
    pub fn session_id(&self) -> u8 {
        self.session_id
    }

    /// Starts a new session: sequence state, queues and credit are reset,
    /// statistics kept. `expected` is the next sequence number to accept from
    /// the peer (the one after its `Hello` on the controller, 0 on the host).
    pub fn open_session(&mut self, session_id: u8, expected: u8) {
        self.session_id = session_id;
        self.next_seq = 0;
        self.unacked.clear();
        self.cursor = 0;
        self.datagrams.clear();
        self.expected = expected;
        self.ack_pending = false;
        self.last_ack_seen = 0;
        self.peer_credit = 0;
    }

    /// Link statistics so far.
    pub fn stats(&self) -> &LinkStats {
        &self.stats
    }

    /// Free knot slots the peer advertised last.
    pub fn peer_credit(&self) -> u16 {
        self.peer_credit
    }

    /// Knots in frames sent but not yet acknowledged.
    pub fn knots_in_flight(&self) -> u16 {
        self.unacked
            .iter()
            .fold(0u16, |a, p| a.saturating_add(p.knots))
    }

    /// Knots that may be queued now without overrunning the peer.
    pub fn knot_window(&self) -> u16 {
        self.peer_credit.saturating_sub(self.knots_in_flight())
    }

    /// Sets the free knot slots advertised to the peer on every frame.
    pub fn set_own_credit(&mut self, credit: u16) {
        self.own_credit = credit;
    }

    /// Reliable frames queued or in flight.
    pub fn unacked_len(&self) -> usize {
        self.unacked.len()
    }

    /// Whether every reliable frame has been acknowledged.
    pub fn is_idle(&self) -> bool {
        self.unacked.is_empty()
    }

    /// Current retransmission timeout, µs.
    pub fn rto_us(&self) -> u64 {
        self.rto_us
    }

    /// Smoothed round-trip time, µs, once measured.
    pub fn srtt_us(&self) -> Option<u64> {
        self.srtt_us
    }

    /// Queues a reliable message carrying `knots` knots (0 for commands).
    pub fn send(&mut self, message: Tx, knots: u16) -> Result<(), SendError> {
        if self.unacked.len() >= W.min(64) {
            return Err(SendError::WindowFull);
        }
        if knots > 0 && knots > self.knot_window() {
            return Err(SendError::NoCredit);
        }
        let pending = Pending {
            seq: self.next_seq,
            message,
            knots,
            sent_at_us: None,
            retransmitted: false,
        };
        self.unacked
            .push_back(pending)
            .map_err(|_| SendError::WindowFull)?;
        self.next_seq = self.next_seq.wrapping_add(1);
        Ok(())
    }

    /// Queues an unsequenced message.
    pub fn send_datagram(&mut self, message: Tx) -> Result<(), SendError> {
        self.datagrams
            .push_back((None, message))
            .map_err(|_| SendError::QueueFull)
    }

    /// Queues an unsequenced message stamped with another session id: the
    /// answer to a frame of a foreign session (a second host's `Hello`).
    pub fn send_datagram_to(&mut self, session_id: u8, message: Tx) -> Result<(), SendError> {
        self.datagrams
            .push_back((Some(session_id), message))
            .map_err(|_| SendError::QueueFull)
    }

    /// While set, the first sequenced frame of any session binds this
    /// endpoint to that session (the host, waiting for `Welcome`).
    pub fn accept_any_session(&mut self, accept: bool) {
        self.accept_any = accept;
    }

    /// Feeds received bytes. Returns how many bytes were consumed and what a
    /// completed frame produced; call again with the rest of `input`.
    pub fn receive(&mut self, input: &[u8], now_us: u64) -> (usize, Option<Received<Rx>>) {
        let (used, decoded) = self.decoder.feed::<Rx>(input);
        let out = match decoded {
            None => None,
            Some(Decoded::Error(e)) => {
                self.stats.count_error(e);
                None
            }
            Some(Decoded::Frame(env)) => {
                bump(&mut self.stats.frames_received);
                self.handle(env, now_us)
            }
        };
        (used, out)
    }

    fn handle(&mut self, env: Envelope<Rx>, now_us: u64) -> Option<Received<Rx>> {
        if self.accept_any && env.session_id != 0 && matches!(env.body, Body::Reliable(_)) {
            self.session_id = env.session_id;
            self.accept_any = false;
        }
        if env.session_id != self.session_id {
            bump(&mut self.stats.wrong_session);
            let message = match env.body {
                Body::Ack => None,
                Body::Reliable(m) | Body::Datagram(m) => Some(m),
            };
            return Some(Received::WrongSession {
                session_id: env.session_id,
                seq: env.seq,
                message,
            });
        }
        self.apply_ack(env.ack, env.credit, now_us);
        match env.body {
            Body::Ack => None,
            Body::Datagram(message) => Some(Received::Message {
                session_id: env.session_id,
                seq: 0,
                message,
                datagram: true,
            }),
            Body::Reliable(message) => {
                self.ack_pending = true;
                if env.seq == self.expected {
                    self.expected = self.expected.wrapping_add(1);
                    Some(Received::Message {
                        session_id: env.session_id,
                        seq: env.seq,
                        message,
                        datagram: false,
                    })
                } else if seq_before(env.seq, self.expected) {
                    bump(&mut self.stats.duplicates);
                    None
                } else {
                    bump(&mut self.stats.out_of_order);
                    None
                }
            }
        }
    }

    fn apply_ack(&mut self, ack: u8, credit: u16, now_us: u64) {
        // Ignore headers older than what we already know (a reordered frame).
        if seq_before(ack, self.last_ack_seen) {
            return;
        }
        let mut progressed = false;
        while let Some(front) = self.unacked.front() {
            if !seq_before(front.seq, ack) || front.sent_at_us.is_none() {
                break;
            }
            if let Some(p) = self.unacked.pop_front() {
                if !p.retransmitted {
                    if let Some(sent) = p.sent_at_us {
                        self.rtt_sample(now_us.saturating_sub(sent));
                    }
                }
            }
            self.cursor = self.cursor.saturating_sub(1);
            progressed = true;
        }
        self.peer_credit = credit;
        if progressed {
            self.last_ack_seen = ack;
            // New data acknowledged: restart the timer on what is left.
            for p in self.unacked.iter_mut() {
                if p.sent_at_us.is_some() {
                    p.sent_at_us = Some(now_us);
                }
            }
        }
    }

    fn rtt_sample(&mut self, rtt_us: u64) {
        match self.srtt_us {
            None => {
                self.srtt_us = Some(rtt_us);
                self.rttvar_us = rtt_us / 2;
            }
            Some(srtt) => {
                let err = srtt.abs_diff(rtt_us);
                self.rttvar_us = (3 * self.rttvar_us + err) / 4;
                self.srtt_us = Some((7 * srtt + rtt_us) / 8);
            }
        }
        let srtt = self.srtt_us.unwrap_or(rtt_us);
        self.rto_us =
            (srtt + 4 * self.rttvar_us).clamp(self.config.min_rto_us, self.config.max_rto_us);
    }

    fn rewind(&mut self) {
        for p in self.unacked.iter_mut().take(self.cursor) {
            p.retransmitted = true;
        }
        self.cursor = 0;
    }

    /// Writes the next frame to send into `out` (at least
    /// [`crate::MAX_FRAME_LEN`] bytes), or returns `None` if nothing is due.
    /// Order: new or retransmitted reliable frames, then datagrams, then a
    /// pure ack if one is owed. Call until it returns `None`.
    pub fn poll_transmit(&mut self, now_us: u64, out: &mut [u8]) -> Option<usize> {
        // Retransmission timeout on the oldest frame in flight.
        if self.cursor > 0 {
            if let Some(sent) = self.unacked.front().and_then(|p| p.sent_at_us) {
                // A clock that went back (now before the send) counts as
                // expired: the frame goes again now, on the new time base.
                if now_us < sent || now_us - sent >= self.rto_us {
                    bump(&mut self.stats.timeouts);
                    self.rto_us = (self.rto_us * 2).min(self.config.max_rto_us);
                    self.rewind();
                }
            }
        }
        let header = |s: &Self| (s.session_id, s.expected, s.own_credit);
        let (session_id, ack, credit) = header(self);
        if let Some(p) = self.unacked.iter_mut().nth(self.cursor) {
            if p.retransmitted {
                bump(&mut self.stats.retransmissions);
            }
            p.sent_at_us = Some(now_us);
            let env = Envelope {
                session_id,
                seq: p.seq,
                ack,
                credit,
                body: Body::Reliable(p.message.clone()),
            };
            self.cursor += 1;
            return self.finish(&env, out);
        }
        if let Some((to, m)) = self.datagrams.pop_front() {
            let env = Envelope {
                session_id: to.unwrap_or(session_id),
                seq: 0,
                ack,
                credit,
                body: Body::Datagram(m),
            };
            return self.finish(&env, out);
        }
        if self.ack_pending {
            let env: Envelope<Tx> = Envelope {
                session_id,
                seq: 0,
                ack,
                credit,
                body: Body::Ack,
            };
            return self.finish(&env, out);
        }
        None
    }

    /// Queues a pure ack so the peer learns our credit without other traffic.
    pub fn request_ack(&mut self) {
        self.ack_pending = true;
    }

    fn finish(&mut self, env: &Envelope<Tx>, out: &mut [u8]) -> Option<usize> {
        self.ack_pending = false;
        match encode_frame(env, out) {
            Ok(n) => {
                bump(&mut self.stats.frames_sent);
                Some(n)
            }
            // Unreachable: every message type is bounded and the largest fits
            // a frame (tested); answer "nothing to send" rather than panic.
            Err(_) => None,
        }
    }
}
