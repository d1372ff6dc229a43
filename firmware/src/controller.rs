//! The thin shell every board and the simulator use: the executor plus the
//! controller's link side ([`Link`]: handshake, ownership, watchdog, clock
//! replies, message handling), bytes in and bytes out.
//!
//! [`Controller`] owns both and runs them from one loop (the simulator, a
//! board that ticks from its main loop). A board that runs the tick from its
//! timer interrupt keeps the executor where the interrupt reaches it and
//! gives [`Link`] an [`ExecutorAccess`] that masks the interrupt: the link
//! then holds the executor only for short steps, and checks knots (the long
//! part of ingestion) while the tick can preempt it.

use ballista_shared::error::{ErrorCode, Reject};
use ballista_shared::frame::MAX_FRAME_LEN;
use ballista_shared::link::LinkConfig;
use ballista_shared::message::{Capabilities, ControllerMessage, HostMessage, PROTOCOL_VERSION};
use ballista_shared::session::{ControllerSession, SessionEvent};
use ballista_shared::units::Knot;

use crate::config::{ConfigError, ControllerConfig, KNOT_CAPACITY};
use crate::executor::{CommitError, Executor};
use crate::setpoint::{Measured, Setpoint};

/// How often a knot message is prepared and checked again when the
/// executor changed under its check ([`CommitError::Stale`]) before it is
/// refused as `Busy`. Such changes are rare events (a trajectory begun,
/// dropped, stopped off the path or taken over), so a second attempt finds
/// the trajectory gone or as it left it.
pub const KNOT_CHECK_ATTEMPTS: usize = 3;

/// Exclusive use of the executor for the length of `with`: the executor
/// itself where nothing else runs it, or a board's lock that masks its
/// servo interrupt.
pub trait ExecutorAccess {
    /// Runs `f` with the executor to itself.
    fn with<R>(&mut self, f: impl FnOnce(&mut Executor) -> R) -> R;
}

impl ExecutorAccess for Executor {
    fn with<R>(&mut self, f: impl FnOnce(&mut Executor) -> R) -> R {
        f(self)
    }
}

/// The controller's link side: the session and what arrives through it.
/// Each call takes the executor through an [`ExecutorAccess`] in short
/// steps; a knot message's check runs between them, without it.
pub struct Link {
    session: ControllerSession,
}

impl Link {
    /// The link side of a controller for `config` (which must be valid),
    /// with no session.
    pub fn new(config: &ControllerConfig) -> Self {
        Self {
            session: ControllerSession::new(
                capabilities(config),
                config.watchdog_ms,
                LinkConfig::default(),
            ),
        }
    }

    /// Feeds all bytes received since the last call.
    pub fn receive(&mut self, executor: &mut impl ExecutorAccess, bytes: &[u8], now_us: u64) {
        let mut rest = bytes;
        while !rest.is_empty() {
            let (used, event) = self.session.receive(rest, now_us);
            rest = rest.get(used..).unwrap_or(&[]);
            if let Some(event) = event {
                self.on_session(executor, event, now_us);
            }
            if used == 0 {
                break;
            }
        }
        let free = executor.with(|e| e.free_slots());
        self.session.set_credit(free);
    }

    fn on_session(&mut self, executor: &mut impl ExecutorAccess, event: SessionEvent, now_us: u64) {
        match event {
            SessionEvent::Opened { .. } => {}
            SessionEvent::Message {
                seq,
                message:
                    HostMessage::TrajectoryKnots {
                        trajectory_id,
                        first_index,
                        knots,
                    },
            } => {
                if let Err(reject) =
                    take_knots(executor, trajectory_id, first_index, &knots, now_us)
                {
                    self.refuse(seq, reject);
                }
            }
            SessionEvent::Message { seq, message } => {
                let configures = matches!(message, HostMessage::Configure(_));
                let handled = executor.with(|e| {
                    e.handle(seq, message, now_us)
                        .map(|()| configures.then(|| e.config().watchdog_ms))
                });
                match handled {
                    Ok(Some(watchdog_ms)) => self.session.set_watchdog_ms(watchdog_ms),
                    Ok(None) => {}
                    Err(reject) => self.refuse(seq, reject),
                }
            }
            SessionEvent::Closed => {
                let _ = executor.with(|e| e.handle(0, HostMessage::Close, now_us));
            }
            SessionEvent::WatchdogExpired => executor.with(|e| e.watchdog_expired(now_us)),
        }
    }

    fn refuse(&mut self, seq: u8, reject: Reject) {
        // A full window drops the refusal; the host's own retransmission of
        // the refused frame is not answered twice, so it learns from the
        // missing effect.
        let _ = self
            .session
            .send(ControllerMessage::Rejected { seq, reject });
    }

    /// Checks the watchdog and hands the executor's events and telemetry to
    /// the session. A board that ticks from its interrupt calls this from
    /// its main loop, at least once a servo period.
    pub fn poll(&mut self, executor: &mut impl ExecutorAccess, now_us: u64) {
        self.poll_watchdog(executor, now_us);
        self.flush(executor);
    }

    fn poll_watchdog(&mut self, executor: &mut impl ExecutorAccess, now_us: u64) {
        if let Some(SessionEvent::WatchdogExpired) = self.session.poll(now_us) {
            executor.with(|e| e.watchdog_expired(now_us));
        }
    }

    /// Hands events (reliable) and telemetry (datagram) to the session. With
    /// no session open, events wait for the next one and telemetry is dropped.
    fn flush(&mut self, executor: &mut impl ExecutorAccess) {
        let session = &mut self.session;
        executor.with(|e| {
            session.set_credit(e.free_slots());
            if !session.is_open() {
                let _ = e.take_telemetry();
                return;
            }
            while let Some(event) = e.peek_event() {
                if session
                    .send(ControllerMessage::Event(event.clone()))
                    .is_err()
                {
                    break;
                }
                let _ = e.pop_event();
            }
            if let Some(t) = e.take_telemetry() {
                let _ = session.send_datagram(ControllerMessage::Telemetry(t));
            }
        });
    }

    /// Writes the next frame to send into `out` (at least
    /// [`MAX_FRAME_LEN`] bytes); call until it returns `None`.
    pub fn poll_transmit(
        &mut self,
        executor: &mut impl ExecutorAccess,
        now_us: u64,
        out: &mut [u8],
    ) -> Option<usize> {
        self.flush(executor);
        self.session.poll_transmit(now_us, out)
    }

    /// The session (open state, link statistics).
    pub fn session(&self) -> &ControllerSession {
        &self.session
    }
}

/// Takes a knot message in three steps: prepare under the executor, check
/// without it, commit under it; again if the executor changed in between
/// (at most [`KNOT_CHECK_ATTEMPTS`] times).
fn take_knots(
    executor: &mut impl ExecutorAccess,
    trajectory_id: u32,
    first_index: u32,
    knots: &[Knot],
    now_us: u64,
) -> Result<(), Reject> {
    for _ in 0..KNOT_CHECK_ATTEMPTS {
        let intake = executor.with(|e| e.prepare_knots(trajectory_id, first_index, knots.len()))?;
        let checked = intake.check(knots);
        match executor.with(|e| e.commit_knots(&intake, checked, knots, now_us)) {
            Ok(()) => return Ok(()),
            Err(CommitError::Refused(reject)) => return Err(reject),
            Err(CommitError::Stale) => {}
        }
    }
    Err(Reject::new(ErrorCode::Busy))
}

/// Executor and link side, driven from one loop by a board's UART and
/// timer (or the simulator's byte link and virtual clock).
pub struct Controller {
    executor: Executor,
    link: Link,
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
        let mut link = Link::new(&config);
        let executor = Executor::try_new(config)?;
        link.session.set_credit(executor.free_slots());
        Ok(Self { executor, link })
    }

    /// Feeds all bytes received since the last call.
    pub fn receive(&mut self, bytes: &[u8], now_us: u64) {
        self.link.receive(&mut self.executor, bytes, now_us);
    }

    /// Runs one servo period: watchdog, executor tick, events and telemetry
    /// to the link. Call once per servo period.
    pub fn tick(&mut self, now_us: u64, measured: &Measured) -> Setpoint {
        self.link.poll_watchdog(&mut self.executor, now_us);
        let setpoint = self.executor.tick(now_us, measured);
        self.link.flush(&mut self.executor);
        setpoint
    }

    /// Writes the next frame to send into `out` (at least
    /// [`MAX_FRAME_LEN`] bytes); call until it returns `None`.
    pub fn poll_transmit(&mut self, now_us: u64, out: &mut [u8]) -> Option<usize> {
        self.link.poll_transmit(&mut self.executor, now_us, out)
    }

    /// The executor (phase, statistics).
    pub fn executor(&self) -> &Executor {
        &self.executor
    }

    /// The session (open state, link statistics).
    pub fn session(&self) -> &ControllerSession {
        self.link.session()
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

#[cfg(test)]
mod tests {
    use super::*;
    use ballista_shared::message::{StartTime, TrajectoryHeader};
    use ballista_shared::units::{joint_vector, Interpolation, Tolerances};

    const HOME: [f32; 6] = [0.0, -1.57, 1.57, -1.57, -1.57, 0.0];

    fn at_rest(t_us: u32, dq: f32) -> Knot {
        let q: [f32; 6] = core::array::from_fn(|j| HOME[j] + dq);
        Knot {
            t_us,
            q_rad: joint_vector(&q),
            qd_rad_s: joint_vector(&[0.0; 6]),
            qdd_rad_s2: joint_vector(&[0.0; 6]),
        }
    }

    fn begin(e: &mut Executor, id: u32) {
        let header = TrajectoryHeader {
            trajectory_id: id,
            dof: 6,
            interpolation: Interpolation::Quintic,
            start: StartTime::Immediately,
            tolerances: Tolerances::default(),
            replace_at_us: None,
        };
        e.handle(0, HostMessage::TrajectoryBegin(header), 0)
            .unwrap();
    }

    /// An executor that, before hold number `at` (counted from 1), lets
    /// `preempt` change it: what a tick or a second message could do
    /// between the steps of a knot message's intake.
    struct Scripted<F: FnMut(&mut Executor)> {
        exec: Executor,
        holds: usize,
        at: usize,
        preempt: F,
    }

    impl<F: FnMut(&mut Executor)> ExecutorAccess for Scripted<F> {
        fn with<R>(&mut self, f: impl FnOnce(&mut Executor) -> R) -> R {
            self.holds += 1;
            if self.holds == self.at {
                (self.preempt)(&mut self.exec);
            }
            f(&mut self.exec)
        }
    }

    fn armed() -> Executor {
        let mut exec = Executor::new(ControllerConfig::ur5e_default());
        let measured = Measured {
            q_rad: joint_vector(&HOME),
            qd_rad_s: joint_vector(&[0.0; 6]),
        };
        let _ = exec.tick(0, &measured);
        begin(&mut exec, 5);
        exec
    }

    #[test]
    fn knots_whose_trajectory_is_dropped_under_their_check_are_refused_as_unknown() {
        let mut s = Scripted {
            exec: armed(),
            holds: 0,
            at: 2,
            preempt: |e: &mut Executor| e.handle(0, HostMessage::EStop, 0).unwrap(),
        };
        let knots = [at_rest(0, 0.0), at_rest(100_000, 0.01)];
        let reject = take_knots(&mut s, 5, 0, &knots, 0).unwrap_err();
        assert_eq!(reject.code, ErrorCode::UnknownTrajectory);
        // Prepare, commit (stale), prepare again (refused).
        assert_eq!(s.holds, 3);
        assert_eq!(usize::from(s.exec.free_slots()), KNOT_CAPACITY);
    }

    #[test]
    fn knots_whose_trajectory_begins_again_under_their_check_are_checked_again() {
        let mut s = Scripted {
            exec: armed(),
            holds: 0,
            at: 2,
            preempt: |e: &mut Executor| {
                e.handle(0, HostMessage::Stop, 0).unwrap();
                begin(e, 5);
            },
        };
        let knots = [at_rest(0, 0.0), at_rest(100_000, 0.01)];
        take_knots(&mut s, 5, 0, &knots, 0).unwrap();
        // Prepare, commit (stale), prepare and commit again.
        assert_eq!(s.holds, 4);
        assert_eq!(usize::from(s.exec.free_slots()), KNOT_CAPACITY - 2);
    }

    /// Before every commit, a stop and a new trajectory of the same id.
    struct Restarting(Executor, usize);

    impl ExecutorAccess for Restarting {
        fn with<R>(&mut self, f: impl FnOnce(&mut Executor) -> R) -> R {
            self.1 += 1;
            if self.1.is_multiple_of(2) {
                self.0.handle(0, HostMessage::Stop, 0).unwrap();
                begin(&mut self.0, 5);
            }
            f(&mut self.0)
        }
    }

    #[test]
    fn knots_that_stay_stale_are_refused_as_busy_after_the_last_attempt() {
        let mut r = Restarting(armed(), 0);
        let reject = take_knots(&mut r, 5, 0, &[at_rest(0, 0.0)], 0).unwrap_err();
        assert_eq!(reject.code, ErrorCode::Busy);
        assert_eq!(r.1, 2 * KNOT_CHECK_ATTEMPTS);
        assert_eq!(usize::from(r.0.free_slots()), KNOT_CAPACITY);
    }
}
