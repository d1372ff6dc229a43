//! The thin shell every board and the simulator use: the executor plus the
//! controller's session (handshake, ownership, watchdog, clock replies),
//! bytes in and bytes out.

use ballista_shared::frame::MAX_FRAME_LEN;
use ballista_shared::link::LinkConfig;
use ballista_shared::message::{Capabilities, ControllerMessage, HostMessage, PROTOCOL_VERSION};
use ballista_shared::session::{ControllerSession, SessionEvent};

use crate::config::{ConfigError, ControllerConfig, KNOT_CAPACITY};
use crate::executor::Executor;
use crate::setpoint::{Measured, Setpoint};

/// Executor and session, driven by a board's UART and timer (or the
/// simulator's byte link and virtual clock).
pub struct Controller {
    executor: Executor,
    session: ControllerSession,
}

impl Controller {
    /// A controller for `config`, idle, with no session. Panics on an
    /// invalid configuration (see [`Controller::try_new`]); call at init.
    pub fn new(config: ControllerConfig) -> Self {
        match Self::try_new(config) {
            Ok(c) => c,
            Err(e) => panic!("invalid controller configuration: {e}"),
        }
    }

    /// A controller for `config`, or why the configuration is invalid.
    pub fn try_new(config: ControllerConfig) -> Result<Self, ConfigError> {
        let capabilities = capabilities(&config);
        let watchdog_ms = config.watchdog_ms;
        let executor = Executor::try_new(config)?;
        let mut session = ControllerSession::new(capabilities, watchdog_ms, LinkConfig::default());
        session.set_credit(executor.free_slots());
        Ok(Self { executor, session })
    }

    /// Feeds all bytes received since the last call.
    pub fn receive(&mut self, bytes: &[u8], now_us: u64) {
        let mut rest = bytes;
        while !rest.is_empty() {
            let (used, event) = self.session.receive(rest, now_us);
            rest = rest.get(used..).unwrap_or(&[]);
            if let Some(event) = event {
                self.on_session(event, now_us);
            }
            if used == 0 {
                break;
            }
        }
        self.session.set_credit(self.executor.free_slots());
    }

    fn on_session(&mut self, event: SessionEvent, now_us: u64) {
        match event {
            SessionEvent::Opened { .. } => {}
            SessionEvent::Message { seq, message } => {
                let configures = matches!(message, HostMessage::Configure(_));
                match self.executor.handle(seq, message, now_us) {
                    Ok(()) if configures => self
                        .session
                        .set_watchdog_ms(self.executor.config().watchdog_ms),
                    Ok(()) => {}
                    Err(reject) => {
                        // A full window drops the refusal; the host's own
                        // retransmission of the refused frame is not answered
                        // twice, so it learns from the missing effect.
                        let _ = self
                            .session
                            .send(ControllerMessage::Rejected { seq, reject });
                    }
                }
            }
            SessionEvent::Closed => {
                let _ = self.executor.handle(0, HostMessage::Close, now_us);
            }
            SessionEvent::WatchdogExpired => self.executor.watchdog_expired(now_us),
        }
    }

    /// Runs one servo period: watchdog, executor tick, events and telemetry
    /// to the link. Call once per servo period.
    pub fn tick(&mut self, now_us: u64, measured: &Measured) -> Setpoint {
        if let Some(SessionEvent::WatchdogExpired) = self.session.poll(now_us) {
            self.executor.watchdog_expired(now_us);
        }
        let setpoint = self.executor.tick(now_us, measured);
        self.flush();
        setpoint
    }

    /// Hands events (reliable) and telemetry (datagram) to the session. With
    /// no session open, events wait for the next one and telemetry is dropped.
    fn flush(&mut self) {
        self.session.set_credit(self.executor.free_slots());
        if !self.session.is_open() {
            let _ = self.executor.take_telemetry();
            return;
        }
        while let Some(event) = self.executor.peek_event() {
            if self
                .session
                .send(ControllerMessage::Event(event.clone()))
                .is_err()
            {
                break;
            }
            let _ = self.executor.pop_event();
        }
        if let Some(t) = self.executor.take_telemetry() {
            let _ = self.session.send_datagram(ControllerMessage::Telemetry(t));
        }
    }

    /// Writes the next frame to send into `out` (at least
    /// [`MAX_FRAME_LEN`] bytes); call until it returns `None`.
    pub fn poll_transmit(&mut self, now_us: u64, out: &mut [u8]) -> Option<usize> {
        self.flush();
        self.session.poll_transmit(now_us, out)
    }

    /// The executor (phase, statistics).
    pub fn executor(&self) -> &Executor {
        &self.executor
    }

    /// The session (open state, link statistics).
    pub fn session(&self) -> &ControllerSession {
        &self.session
    }
}

/// What the controller advertises in `Welcome`.
pub fn capabilities(config: &ControllerConfig) -> Capabilities {
    Capabilities {
        protocol_version: PROTOCOL_VERSION,
        dof: config.dof,
        servo_period_us: config.servo_period_us,
        knot_capacity: KNOT_CAPACITY as u16,
        limits: config.limits.clone(),
        max_frame_len: MAX_FRAME_LEN as u16,
        stopped_velocity_rad_s: config.stopped_velocity_rad_s,
    }
}
