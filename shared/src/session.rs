//! Sessions over a reliable link. The handshake opens a session with an id
//! the controller assigns; while it is open the controller refuses frames of
//! any other session with a typed error, so a second host cannot take over a
//! moving arm. A session ends with an explicit `Close` or when the
//! controller's watchdog sees no frame for `watchdog_ms`.
//!
//! [`ControllerSession`] and [`HostSession`] are sans-IO like the endpoint
//! they wrap: bytes and time in, messages and bytes out.

use crate::clock::{ClockConfig, ClockEstimator, ClockFit, ClockSample};
use crate::error::ErrorCode;
use crate::link::{Endpoint, LinkConfig, Received, SendError};
use crate::message::{Capabilities, ControllerMessage, HostMessage, PROTOCOL_VERSION};
use crate::stats::LinkStats;

/// Reliable frames the controller keeps in flight.
pub const CONTROLLER_WINDOW: usize = 16;
/// Reliable frames the host keeps in flight.
pub const HOST_WINDOW: usize = 32;
/// Clock-sync exchanges the host's estimator keeps (25.6 s at 20 Hz: a
/// long window pins the drift).
pub const CLOCK_WINDOW: usize = 512;
/// Queued datagrams on either side.
pub const DATAGRAM_QUEUE: usize = 8;

/// The controller's endpoint type.
pub type ControllerEndpoint =
    Endpoint<ControllerMessage, HostMessage, CONTROLLER_WINDOW, DATAGRAM_QUEUE>;
/// The host's endpoint type.
pub type HostEndpoint = Endpoint<HostMessage, ControllerMessage, HOST_WINDOW, DATAGRAM_QUEUE>;

/// What the controller's session layer hands to the executor.
// No allocator on the controller: messages stay inline, sized by the largest.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq)]
pub enum SessionEvent {
    /// A session opened.
    Opened {
        /// Its id.
        session_id: u8,
    },
    /// A message of the open session for the executor, with its frame's
    /// sequence number (to name it in a `Rejected`).
    Message {
        /// Sequence number of the carrying frame.
        seq: u8,
        /// The message.
        message: HostMessage,
    },
    /// The host closed the session.
    Closed,
    /// No frame arrived for `watchdog_ms`: stop the arm. The session is closed.
    WatchdogExpired,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum State {
    Closed,
    Open { host_nonce: u32, last_rx_us: u64 },
}

/// Controller side of a session.
pub struct ControllerSession {
    link: ControllerEndpoint,
    state: State,
    last_session_id: u8,
    watchdog_us: u64,
    capabilities: Capabilities,
}

impl ControllerSession {
    /// A closed session layer that will advertise `capabilities`, with the
    /// given watchdog time until the host configures another.
    pub fn new(capabilities: Capabilities, watchdog_ms: u32, link: LinkConfig) -> Self {
        Self {
            link: Endpoint::new(link),
            state: State::Closed,
            last_session_id: 0,
            watchdog_us: u64::from(watchdog_ms) * 1000,
            capabilities,
        }
    }

    /// Whether a session is open.
    pub fn is_open(&self) -> bool {
        matches!(self.state, State::Open { .. })
    }

    /// The open session's id, 0 when closed.
    pub fn session_id(&self) -> u8 {
        self.link.session_id()
    }

    /// Changes the watchdog time (from `Configure`).
    pub fn set_watchdog_ms(&mut self, watchdog_ms: u32) {
        self.watchdog_us = u64::from(watchdog_ms) * 1000;
    }

    /// Advertises free knot slots on every outgoing frame.
    pub fn set_credit(&mut self, free_knots: u16) {
        self.link.set_own_credit(free_knots);
    }

    /// Link statistics.
    pub fn stats(&self) -> &LinkStats {
        self.link.stats()
    }

    /// Queues a reliable message to the host (events, refusals).
    pub fn send(&mut self, message: ControllerMessage) -> Result<(), SendError> {
        self.link.send(message, 0)
    }

    /// Queues an unsequenced message to the host (telemetry).
    pub fn send_datagram(&mut self, message: ControllerMessage) -> Result<(), SendError> {
        self.link.send_datagram(message)
    }

    /// Writes the next frame to send into `out`, if any is due.
    pub fn poll_transmit(&mut self, now_us: u64, out: &mut [u8]) -> Option<usize> {
        self.link.poll_transmit(now_us, out)
    }

    /// Checks the watchdog; call every tick.
    pub fn poll(&mut self, now_us: u64) -> Option<SessionEvent> {
        if let State::Open {
            host_nonce,
            last_rx_us,
        } = self.state
        {
            if now_us < last_rx_us {
                // The clock went backwards: count the silence from now, so
                // the watchdog still fires once the link is quiet.
                self.state = State::Open {
                    host_nonce,
                    last_rx_us: now_us,
                };
                return None;
            }
            if now_us - last_rx_us > self.watchdog_us {
                self.close();
                return Some(SessionEvent::WatchdogExpired);
            }
        }
        None
    }

    fn close(&mut self) {
        self.state = State::Closed;
        self.link.open_session(0, 0);
    }

    /// Feeds received bytes; returns bytes consumed and what a completed
    /// frame produced. Call again with the rest.
    pub fn receive(&mut self, input: &[u8], now_us: u64) -> (usize, Option<SessionEvent>) {
        let (used, got) = self.link.receive(input, now_us);
        let event = match got {
            None => None,
            Some(Received::WrongSession {
                session_id,
                seq,
                message,
            }) => self.foreign(session_id, seq, message),
            Some(Received::Message {
                seq,
                message,
                datagram,
                ..
            }) => {
                let may_be_datagram = matches!(
                    message,
                    HostMessage::Heartbeat | HostMessage::ClockRequest { .. }
                );
                if datagram && !may_be_datagram && self.is_open() {
                    // Unsequenced, it could be a duplicate or arrive out of
                    // order: a command must come reliably.
                    self.touch(now_us);
                    let id = self.link.session_id();
                    self.refuse(id, seq, ErrorCode::Unsequenced);
                    None
                } else {
                    self.own(seq, message, now_us)
                }
            }
        };
        (used, event)
    }

    fn refuse(&mut self, session_id: u8, seq: u8, code: ErrorCode) {
        // A full queue drops the refusal; the foreign host retries anyway.
        let _ = self
            .link
            .send_datagram_to(session_id, ControllerMessage::rejected(seq, code));
    }

    fn foreign(
        &mut self,
        session_id: u8,
        seq: u8,
        message: Option<HostMessage>,
    ) -> Option<SessionEvent> {
        match (self.state, message) {
            (State::Open { host_nonce, .. }, Some(HostMessage::Hello { host_nonce: n, .. }))
                if session_id == 0 && n == host_nonce =>
            {
                // The host repeating its Hello: our Welcome is in flight and
                // will be retransmitted until acknowledged.
                None
            }
            (State::Open { .. }, Some(HostMessage::Hello { .. })) => {
                self.refuse(session_id, seq, ErrorCode::SessionBusy);
                None
            }
            (State::Open { .. }, Some(_)) => {
                self.refuse(session_id, seq, ErrorCode::WrongSession);
                None
            }
            (State::Closed, Some(_)) => {
                self.refuse(session_id, seq, ErrorCode::NoSession);
                None
            }
            (_, None) => None,
        }
    }

    fn own(&mut self, seq: u8, message: HostMessage, now_us: u64) -> Option<SessionEvent> {
        match self.state {
            State::Closed => match message {
                HostMessage::Hello {
                    protocol_version,
                    host_nonce,
                } => {
                    if protocol_version != PROTOCOL_VERSION {
                        self.link.open_session(0, 0);
                        self.refuse(0, seq, ErrorCode::UnsupportedVersion);
                        return None;
                    }
                    let mut id = self.last_session_id.wrapping_add(1);
                    if id == 0 {
                        id = 1;
                    }
                    self.last_session_id = id;
                    self.link.open_session(id, seq.wrapping_add(1));
                    self.state = State::Open {
                        host_nonce,
                        last_rx_us: now_us,
                    };
                    let welcome = ControllerMessage::Welcome {
                        host_nonce,
                        capabilities: self.capabilities.clone(),
                    };
                    // The window is empty right after open_session.
                    let _ = self.link.send(welcome, 0);
                    Some(SessionEvent::Opened { session_id: id })
                }
                HostMessage::ClockRequest { host_send_us } => {
                    let _ = self.link.send_datagram(ControllerMessage::ClockReply {
                        host_send_us,
                        controller_time_us: now_us,
                    });
                    None
                }
                _ => {
                    // Forget the frame's sequence number: session 0 carries
                    // nothing but Hello.
                    self.link.open_session(0, 0);
                    self.refuse(0, seq, ErrorCode::NoSession);
                    None
                }
            },
            State::Open { host_nonce, .. } => {
                self.state = State::Open {
                    host_nonce,
                    last_rx_us: now_us,
                };
                match message {
                    HostMessage::Close => {
                        let _ = self.link.send_datagram(ControllerMessage::Closed);
                        self.close();
                        Some(SessionEvent::Closed)
                    }
                    HostMessage::Heartbeat => None,
                    HostMessage::ClockRequest { host_send_us } => {
                        let _ = self.link.send_datagram(ControllerMessage::ClockReply {
                            host_send_us,
                            controller_time_us: now_us,
                        });
                        None
                    }
                    HostMessage::Hello { .. } => {
                        self.refuse(self.link.session_id(), seq, ErrorCode::WrongPhase);
                        None
                    }
                    message => Some(SessionEvent::Message { seq, message }),
                }
            }
        }
    }

    /// Notes a valid frame of the open session that carried only an ack, so
    /// the watchdog sees it. Called by [`ControllerSession::receive`]
    /// implicitly for messages; exposed for shells that count raw traffic.
    pub fn touch(&mut self, now_us: u64) {
        if let State::Open { host_nonce, .. } = self.state {
            self.state = State::Open {
                host_nonce,
                last_rx_us: now_us,
            };
        }
    }
}

/// Host side of a session: handshake, clock sync, heartbeats.
pub struct HostSession {
    link: HostEndpoint,
    nonce: u32,
    capabilities: Option<Capabilities>,
    clock: ClockEstimator<CLOCK_WINDOW>,
    heartbeat_us: u64,
    last_tx_us: u64,
}

/// What the host's session layer hands to the client.
// No allocator on the controller: messages stay inline, sized by the largest.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq)]
pub enum HostEvent {
    /// The handshake completed.
    Connected(Capabilities),
    /// A message from the controller (telemetry, events, refusals).
    Message(ControllerMessage),
    /// A frame from another session (for example a refusal of our `Hello`).
    Foreign(ControllerMessage),
}

impl HostSession {
    /// A session layer that will send `Hello` with `nonce` and a heartbeat
    /// whenever nothing was sent for `heartbeat_us`.
    pub fn new(nonce: u32, heartbeat_us: u64, link: LinkConfig) -> Self {
        let mut endpoint = Endpoint::new(link);
        endpoint.accept_any_session(true);
        Self {
            link: endpoint,
            nonce,
            capabilities: None,
            clock: ClockEstimator::new(ClockConfig::default()),
            heartbeat_us,
            last_tx_us: 0,
        }
    }

    /// Queues `Hello`. Call once, before anything else.
    pub fn connect(&mut self) -> Result<(), SendError> {
        self.link.send(
            HostMessage::Hello {
                protocol_version: PROTOCOL_VERSION,
                host_nonce: self.nonce,
            },
            0,
        )
    }

    /// The controller's capabilities once connected.
    pub fn capabilities(&self) -> Option<&Capabilities> {
        self.capabilities.as_ref()
    }

    /// The underlying endpoint (credit, window, statistics).
    pub fn link(&self) -> &HostEndpoint {
        &self.link
    }

    /// Queues a reliable message carrying `knots` knots.
    pub fn send(&mut self, message: HostMessage, knots: u16) -> Result<(), SendError> {
        self.link.send(message, knots)
    }

    /// Queues a clock-sync request stamped with `now_us`.
    pub fn request_clock(&mut self, now_us: u64) -> Result<(), SendError> {
        self.link.send_datagram(HostMessage::ClockRequest {
            host_send_us: now_us,
        })
    }

    /// The current clock fit, once enough exchanges completed.
    pub fn clock(&self) -> Option<ClockFit> {
        self.clock.fit()
    }

    /// Clock exchanges in the estimator's window (each a reply matched to
    /// its request), whether or not the fit kept them.
    pub fn clock_exchanges(&self) -> usize {
        self.clock.len()
    }

    /// Writes the next frame into `out` if one is due, adding a heartbeat
    /// when the link has been quiet for the heartbeat period.
    pub fn poll_transmit(&mut self, now_us: u64, out: &mut [u8]) -> Option<usize> {
        if self.capabilities.is_some()
            && now_us.saturating_sub(self.last_tx_us) >= self.heartbeat_us
            && self.link.is_idle()
        {
            let _ = self.link.send(HostMessage::Heartbeat, 0);
        }
        let n = self.link.poll_transmit(now_us, out);
        if n.is_some() {
            self.last_tx_us = now_us;
        }
        n
    }

    /// Feeds received bytes; returns bytes consumed and what a completed
    /// frame produced.
    pub fn receive(&mut self, input: &[u8], now_us: u64) -> (usize, Option<HostEvent>) {
        let (used, got) = self.link.receive(input, now_us);
        let event = match got {
            None => None,
            Some(Received::WrongSession { message, .. }) => message.map(HostEvent::Foreign),
            Some(Received::Message { message, .. }) => match message {
                ControllerMessage::Welcome {
                    host_nonce,
                    capabilities,
                } if host_nonce == self.nonce => {
                    if self.capabilities.is_some() {
                        None
                    } else {
                        self.capabilities = Some(capabilities.clone());
                        Some(HostEvent::Connected(capabilities))
                    }
                }
                ControllerMessage::ClockReply {
                    host_send_us,
                    controller_time_us,
                } => {
                    self.clock.add(ClockSample {
                        host_send_us,
                        controller_us: controller_time_us,
                        host_recv_us: now_us,
                    });
                    None
                }
                m => Some(HostEvent::Message(m)),
            },
        };
        (used, event)
    }
}
