//! Streaming a trajectory to a controller, as a sans-IO state machine: bytes
//! and time in, bytes and events out. The tokio client ([`super::client`])
//! and the virtual-time simulator drive the same code.
//!
//! Sequence: `Hello` → `Welcome` (DoF and limits checked before anything is
//! sent) → `Configure` → clock sync (offset and drift from several
//! request/reply exchanges) → `TrajectoryBegin` with a start time on the
//! controller clock → `ReleaseArm` → knots, paced so the controller always
//! holds `lead_time_us` of trajectory beyond its current path time and never
//! more than the free slots it advertises → `TrajectoryEnd` → wait for
//! `TrajectoryDone` (or a stop) → `Close`.

use std::collections::VecDeque;

use ballista_shared::clock::ClockFit;
use ballista_shared::link::LinkConfig;
use ballista_shared::message::{
    Capabilities, Config, Phase, StartTime, Telemetry, TrajectoryHeader, MAX_KNOTS_PER_MESSAGE,
};
use ballista_shared::session::{HostEvent, HostSession};
use ballista_shared::units::{GripperState, Tolerances};
use ballista_shared::{ControllerMessage, ErrorCode, Event, HostMessage, Knot, LinkStats, Reject};
use thiserror::Error;

use super::trajectory_file::{LimitViolation, StreamTrajectory};

/// Who decides when the gripper opens.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ReleaseStrategy {
    /// The controller, from the trajectory's release event (`ReleaseArm`).
    Controller,
    /// The host, as the seed system did: on the first telemetry sample in
    /// which every measured joint is within `tolerance_rad` of the release
    /// state, it sends `Gripper { Open }` back over the link.
    HostTolerance {
        /// Per-joint tolerance, rad.
        tolerance_rad: f64,
    },
}

/// Parameters of a streaming session; every field has a default.
#[derive(Clone, Debug, PartialEq)]
pub struct StreamOptions {
    /// Trajectory time the controller's buffer is kept ahead of its path
    /// time, µs.
    pub lead_time_us: u64,
    /// Delay from sending `TrajectoryBegin` to the trajectory's start on the
    /// controller clock, µs; the first `lead_time_us` of knots must arrive
    /// within it.
    pub start_delay_us: u64,
    /// Telemetry period requested from the controller, µs (8 ms: 125 Hz).
    pub telemetry_period_us: u32,
    /// Controller watchdog, ms.
    pub watchdog_ms: u32,
    /// Host heartbeat period when nothing else is sent, µs.
    pub heartbeat_us: u64,
    /// Clock exchanges completed before the trajectory is scheduled (the
    /// fit uses the fastest of them, at least 4).
    pub clock_samples: usize,
    /// Period of clock requests while syncing, µs.
    pub clock_interval_us: u64,
    /// Period of clock requests while streaming (drift tracking), µs.
    pub clock_refresh_us: u64,
    /// Time allowed for the handshake and clock sync, µs.
    pub connect_timeout_us: u64,
    /// Time allowed for a controlled stop to come to rest, µs.
    pub stop_timeout_us: u64,
    /// Time allowed for `Close` to be confirmed, µs.
    pub close_timeout_us: u64,
    /// Who fires the release.
    pub release: ReleaseStrategy,
    /// Check knots against the controller's limits before sending anything.
    pub check_limits: bool,
    /// Id of the trajectory.
    pub trajectory_id: u32,
    /// Retransmission timing.
    pub link: LinkConfig,
}

impl Default for StreamOptions {
    fn default() -> Self {
        Self {
            lead_time_us: 200_000,
            start_delay_us: 150_000,
            telemetry_period_us: 8_000,
            watchdog_ms: 200,
            heartbeat_us: 50_000,
            clock_samples: 8,
            clock_interval_us: 5_000,
            clock_refresh_us: 100_000,
            connect_timeout_us: 3_000_000,
            stop_timeout_us: 5_000_000,
            close_timeout_us: 500_000,
            release: ReleaseStrategy::Controller,
            check_limits: true,
            trajectory_id: 1,
            link: LinkConfig::default(),
        }
    }
}

/// Why a stream failed.
#[derive(Clone, Debug, PartialEq, Error)]
pub enum StreamError {
    /// No `Welcome` or no clock fit within the connect timeout.
    #[error("controller did not answer within {timeout_ms} ms ({stage})")]
    NoAnswer {
        /// What was awaited.
        stage: &'static str,
        /// The timeout, ms.
        timeout_ms: u64,
    },
    /// Another host holds the session.
    #[error("controller is busy with another session")]
    SessionBusy,
    /// The trajectory's DoF differs from the controller's.
    #[error("trajectory has {trajectory} joints, controller drives {controller}")]
    DofMismatch {
        /// Trajectory DoF.
        trajectory: usize,
        /// Controller DoF.
        controller: usize,
    },
    /// A knot breaks the controller's limits; nothing was sent.
    #[error("trajectory rejected before any motion: {0}")]
    Limit(LimitViolation),
    /// The controller refused a message.
    #[error("controller refused: {}", describe_reject(.0))]
    Refused(Reject),
    /// The controller did not come to rest within the stop timeout.
    #[error("controller did not report rest within {timeout_ms} ms of the stop")]
    StopTimeout {
        /// The timeout, ms.
        timeout_ms: u64,
    },
    /// The byte stream closed or failed.
    #[error("link lost: {0}")]
    LinkLost(String),
    /// The controller closed the session on its own (its watchdog saw no
    /// frame in time) and no new session could collect what happened.
    #[error("the controller closed the session (watchdog); it stops the arm on its own")]
    SessionLost,
}

/// Human-readable refusal with joint, knot, value and limit when present.
pub fn describe_reject(r: &Reject) -> String {
    let mut s = format!("{:?}", r.code);
    if let Some(k) = r.knot {
        s.push_str(&format!(", knot {k}"));
    }
    if let Some(j) = r.joint {
        s.push_str(&format!(", joint {j}"));
    }
    if r.value.is_finite() {
        s.push_str(&format!(", value {}", r.value));
    }
    if r.limit.is_finite() {
        s.push_str(&format!(", limit {}", r.limit));
    }
    // What the code means for the person at the arm.
    let hint = match r.code {
        ErrorCode::Discontinuous if r.knot == Some(0) => Some(
            "the trajectory's first knot is not where the arm is (for a replacement: where the \
             running trajectory is at the switch); move the arm to the start first",
        ),
        ErrorCode::Discontinuous => Some(
            "the replacement time does not lie after the running trajectory's next knot and \
             before its last",
        ),
        ErrorCode::StartInPast => Some("the requested start time has already passed"),
        ErrorCode::Busy => Some("a trajectory is running; stop it or give a replacement time"),
        ErrorCode::WrongPhase if r.knot.is_none() && r.joint.is_none() => Some(
            "the controller cannot take this now (for a trajectory: no measurement of the arm \
             since start-up or an e-stop yet); retry after a servo period",
        ),
        ErrorCode::Faulted => {
            Some("the controller is faulted; send ResetFault once the arm is at rest")
        }
        _ => None,
    };
    if let Some(h) = hint {
        s.push_str(": ");
        s.push_str(h);
    }
    s
}

/// How a stream ended.
#[derive(Clone, Debug, PartialEq)]
pub enum StreamOutcome {
    /// The trajectory ran to its end and met its goal tolerance.
    Completed,
    /// The user asked for a stop; the arm came to rest.
    StoppedByUser,
    /// The controller stopped on its own (underrun, fault, watchdog) and
    /// came to rest; the event says why.
    StoppedByController(Event),
    /// The stream failed.
    Failed(StreamError),
}

/// The host's own release decision (baseline scheme).
#[derive(Clone, Debug, PartialEq)]
pub struct HostRelease {
    /// Host time of the decision, µs.
    pub decided_host_us: u64,
    /// Controller time of the telemetry sample that triggered it, µs.
    pub sample_controller_us: u64,
    /// Path time of that sample, µs.
    pub sample_path_time_us: u32,
}

/// Everything that happened, for the report and the log.
#[derive(Clone, Debug, PartialEq)]
pub struct StreamReport {
    /// How it ended (`None` while running).
    pub outcome: Option<StreamOutcome>,
    /// The controller's capabilities.
    pub capabilities: Option<Capabilities>,
    /// The latest clock fit.
    pub clock: Option<ClockFit>,
    /// Scheduled start on the controller clock, µs.
    pub scheduled_start_controller_us: Option<u64>,
    /// Every event the controller reported, in order.
    pub events: Vec<Event>,
    /// Every refusal.
    pub rejections: Vec<Reject>,
    /// The host's release decision, in the baseline scheme.
    pub host_release: Option<HostRelease>,
    /// Knots sent (first transmissions).
    pub knots_sent: usize,
    /// Telemetry samples received.
    pub telemetry_received: usize,
    /// Largest |commanded − measured| seen in telemetry, rad.
    pub max_tracking_error_rad: f64,
    /// Smallest buffered lead seen while running (before the last knot was
    /// sent), µs.
    pub min_lead_us: Option<i64>,
    /// Link counters of the host endpoint.
    pub link: LinkStats,
    /// Smoothed round trip of reliable frames (send → the controller's ack
    /// arrives), µs, once measured.
    pub srtt_us: Option<u64>,
}

impl StreamReport {
    /// The release event, if the controller fired one.
    pub fn release_fired(&self) -> Option<&Event> {
        self.events
            .iter()
            .find(|e| matches!(e, Event::ReleaseFired { .. }))
    }
}

/// Lifecycle of a stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum StreamPhase {
    /// Waiting for `Welcome`.
    Connecting,
    /// Exchanging clock samples.
    Syncing,
    /// Trajectory begun; sending knots and following telemetry.
    Streaming,
    /// A stop was sent; waiting for rest.
    Stopping,
    /// The controller closed the session (watchdog); a new session
    /// collects the events it kept (the stop and when it came to rest).
    Recovering,
    /// `Close` sent; waiting for confirmation.
    Closing,
    /// Done; see the report's outcome.
    Finished,
}

/// Something for the log or the progress display.
#[derive(Clone, Debug, PartialEq)]
pub enum StreamEvent {
    /// The phase changed.
    Phase(StreamPhase),
    /// A telemetry sample.
    Telemetry(Telemetry),
    /// A controller event.
    Controller(Event),
    /// A refusal.
    Rejected(Reject),
    /// The host decided to release (baseline scheme).
    HostRelease(HostRelease),
}

/// Live figures for a progress display.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StreamStatus {
    /// Latest path time, µs.
    pub path_time_us: u32,
    /// Trajectory duration, µs.
    pub duration_us: u32,
    /// Trajectory time buffered beyond the path time, µs.
    pub lead_us: i64,
    /// Free knot slots the controller advertises.
    pub buffer_free: u16,
    /// Latest tracking error, rad.
    pub tracking_error_rad: f64,
}

/// The streaming state machine.
pub struct Streamer {
    session: HostSession,
    trajectory: StreamTrajectory,
    options: StreamOptions,
    phase: StreamPhase,
    phase_since_us: Option<u64>,
    next_knot: usize,
    end_sent: bool,
    started_at_controller_us: Option<u64>,
    last_clock_request_us: Option<u64>,
    events: VecDeque<StreamEvent>,
    report: StreamReport,
    status: StreamStatus,
    pending_outcome: Option<StreamOutcome>,
    close_sent: bool,
    /// Commands that must go out before any further knot (stop, gripper),
    /// retried while the send window is full.
    commands: VecDeque<HostMessage>,
    nonce: u32,
    /// Link counters of sessions before the current one.
    earlier_links: LinkStats,
}

/// Field-wise sum of two link counters.
fn add_stats(a: &LinkStats, b: &LinkStats) -> LinkStats {
    let s = |x: u32, y: u32| x.saturating_add(y);
    LinkStats {
        frames_sent: s(a.frames_sent, b.frames_sent),
        frames_received: s(a.frames_received, b.frames_received),
        retransmissions: s(a.retransmissions, b.retransmissions),
        timeouts: s(a.timeouts, b.timeouts),
        duplicates: s(a.duplicates, b.duplicates),
        out_of_order: s(a.out_of_order, b.out_of_order),
        wrong_session: s(a.wrong_session, b.wrong_session),
        too_long: s(a.too_long, b.too_long),
        cobs_errors: s(a.cobs_errors, b.cobs_errors),
        too_short: s(a.too_short, b.too_short),
        crc_errors: s(a.crc_errors, b.crc_errors),
        payload_errors: s(a.payload_errors, b.payload_errors),
    }
}

/// Largest trajectory time that the knots `[..sent]` cover, µs.
fn covered_us(knots: &[Knot], sent: usize) -> u32 {
    if sent == 0 {
        0
    } else {
        knots[sent - 1].t_us
    }
}

/// How many of the next knots to put in one message: enough that the
/// buffer covers `horizon_us`, at most [`MAX_KNOTS_PER_MESSAGE`] and at most
/// `window` (the free slots not already spoken for).
pub fn knots_to_send(knots: &[Knot], next: usize, horizon_us: u64, window: u16) -> usize {
    let mut n = 0;
    while next + n < knots.len()
        && n < MAX_KNOTS_PER_MESSAGE
        && n < usize::from(window)
        && (next + n == 0 || u64::from(covered_us(knots, next + n)) < horizon_us)
    {
        n += 1;
    }
    n
}

impl Streamer {
    /// A stream of `trajectory` with `options`; `nonce` identifies this
    /// connection attempt.
    pub fn new(trajectory: StreamTrajectory, options: StreamOptions, nonce: u32) -> Self {
        let session = HostSession::new(nonce, options.heartbeat_us, options.link);
        let duration_us = trajectory.duration_us();
        Self {
            session,
            trajectory,
            options,
            phase: StreamPhase::Connecting,
            phase_since_us: None,
            next_knot: 0,
            end_sent: false,
            started_at_controller_us: None,
            last_clock_request_us: None,
            events: VecDeque::new(),
            report: StreamReport {
                outcome: None,
                capabilities: None,
                clock: None,
                scheduled_start_controller_us: None,
                events: Vec::new(),
                rejections: Vec::new(),
                host_release: None,
                knots_sent: 0,
                telemetry_received: 0,
                max_tracking_error_rad: 0.0,
                min_lead_us: None,
                link: LinkStats::default(),
                srtt_us: None,
            },
            status: StreamStatus {
                duration_us,
                ..StreamStatus::default()
            },
            pending_outcome: None,
            close_sent: false,
            commands: VecDeque::new(),
            nonce,
            earlier_links: LinkStats::default(),
        }
    }

    /// The current phase.
    pub fn phase(&self) -> StreamPhase {
        self.phase
    }

    /// Whether the stream has ended.
    pub fn is_finished(&self) -> bool {
        self.phase == StreamPhase::Finished
    }

    /// The report so far.
    pub fn report(&self) -> &StreamReport {
        &self.report
    }

    /// Live figures.
    pub fn status(&self) -> StreamStatus {
        self.status
    }

    /// The trajectory being streamed.
    pub fn trajectory(&self) -> &StreamTrajectory {
        &self.trajectory
    }

    /// The host session (clock fit, link statistics).
    pub fn session(&self) -> &HostSession {
        &self.session
    }

    /// Next event for the log or the display.
    pub fn take_event(&mut self) -> Option<StreamEvent> {
        self.events.pop_front()
    }

    fn set_phase(&mut self, phase: StreamPhase, now_us: u64) {
        if self.phase != phase {
            self.phase = phase;
            self.phase_since_us = Some(now_us);
            self.events.push_back(StreamEvent::Phase(phase));
        }
    }

    fn since(&mut self, now_us: u64) -> u64 {
        now_us.saturating_sub(*self.phase_since_us.get_or_insert(now_us))
    }

    fn finish(&mut self, outcome: StreamOutcome, now_us: u64) {
        self.report.outcome = Some(outcome);
        self.report.link = add_stats(&self.earlier_links, self.session.link().stats());
        self.report.srtt_us = self.session.link().srtt_us().or(self.report.srtt_us);
        self.report.clock = self.session.clock();
        self.set_phase(StreamPhase::Finished, now_us);
    }

    /// Ends with `outcome` after closing the session.
    fn close_with(&mut self, outcome: StreamOutcome, now_us: u64) {
        if self.pending_outcome.is_none() {
            self.pending_outcome = Some(outcome);
        }
        self.set_phase(StreamPhase::Closing, now_us);
    }

    /// Stops with `outcome` once the arm is at rest, then closes.
    fn stop_with(&mut self, outcome: StreamOutcome, now_us: u64, send_stop: bool) {
        if self.pending_outcome.is_none() {
            self.pending_outcome = Some(outcome);
        }
        if send_stop {
            self.commands.push_back(HostMessage::Stop);
            self.flush_commands();
        }
        self.set_phase(StreamPhase::Stopping, now_us);
    }

    /// Asks for a controlled stop (Ctrl-C). Before the trajectory is begun
    /// the session is just closed.
    pub fn request_stop(&mut self, now_us: u64) {
        match self.phase {
            StreamPhase::Connecting | StreamPhase::Syncing => {
                self.close_with(StreamOutcome::StoppedByUser, now_us)
            }
            StreamPhase::Streaming => self.stop_with(StreamOutcome::StoppedByUser, now_us, true),
            StreamPhase::Stopping
            | StreamPhase::Recovering
            | StreamPhase::Closing
            | StreamPhase::Finished => {}
        }
    }

    /// The controller dropped our session: open a new one to hear how the
    /// arm stopped.
    fn recover(&mut self, now_us: u64) {
        self.nonce = self.nonce.wrapping_add(0x9E37_79B9);
        self.earlier_links = add_stats(&self.earlier_links, self.session.link().stats());
        self.session = HostSession::new(self.nonce, self.options.heartbeat_us, self.options.link);
        let _ = self.session.connect();
        self.commands.clear();
        self.set_phase(StreamPhase::Recovering, now_us);
    }

    /// The byte stream closed or failed.
    pub fn link_lost(&mut self, why: String, now_us: u64) {
        if !self.is_finished() {
            self.finish(StreamOutcome::Failed(StreamError::LinkLost(why)), now_us);
        }
    }

    /// Feeds received bytes.
    pub fn receive(&mut self, mut input: &[u8], now_us: u64) {
        while !input.is_empty() {
            let (used, event) = self.session.receive(input, now_us);
            input = &input[used.max(1).min(input.len())..];
            if let Some(e) = event {
                self.handle(e, now_us);
            }
        }
    }

    fn handle(&mut self, event: HostEvent, now_us: u64) {
        match event {
            HostEvent::Connected(caps) => self.connected(caps, now_us),
            HostEvent::Foreign(ControllerMessage::Rejected { reject, .. }) => {
                if self.phase == StreamPhase::Connecting && reject.code == ErrorCode::SessionBusy {
                    self.finish(StreamOutcome::Failed(StreamError::SessionBusy), now_us);
                }
            }
            HostEvent::Foreign(_) => {}
            HostEvent::Message(m) => self.message(m, now_us),
        }
    }

    fn connected(&mut self, caps: Capabilities, now_us: u64) {
        self.report.capabilities = Some(caps.clone());
        if self.phase != StreamPhase::Connecting {
            return;
        }

        if usize::from(caps.dof) != self.trajectory.dof {
            let e = StreamError::DofMismatch {
                trajectory: self.trajectory.dof,
                controller: usize::from(caps.dof),
            };
            return self.close_with(StreamOutcome::Failed(e), now_us);
        }
        if self.options.check_limits {
            if let Err(v) = self.trajectory.check_limits(
                &caps.limits,
                caps.stopped_velocity_rad_s,
                caps.servo_period_us,
            ) {
                return self.close_with(StreamOutcome::Failed(StreamError::Limit(v)), now_us);
            }
        }
        let config = Config {
            telemetry_period_us: self.options.telemetry_period_us,
            watchdog_ms: self.options.watchdog_ms,
            underrun_margin_knots: 0,
        };
        let _ = self.session.send(HostMessage::Configure(config), 0);
        self.set_phase(StreamPhase::Syncing, now_us);
    }

    fn message(&mut self, m: ControllerMessage, now_us: u64) {
        match m {
            ControllerMessage::Telemetry(t) => self.telemetry(t, now_us),
            ControllerMessage::Event(e) => self.controller_event(e, now_us),
            ControllerMessage::Rejected { reject, .. } => {
                if self.phase == StreamPhase::Closing && reject.code == ErrorCode::NoSession {
                    // The answer to a retransmitted Close: the session is gone.
                    return self.finish_closing(now_us);
                }
                if reject.code == ErrorCode::NoSession
                    && matches!(self.phase, StreamPhase::Streaming | StreamPhase::Stopping)
                {
                    self.report.rejections.push(reject);
                    self.events.push_back(StreamEvent::Rejected(reject));
                    return self.recover(now_us);
                }
                self.report.rejections.push(reject);
                self.events.push_back(StreamEvent::Rejected(reject));
                match self.phase {
                    StreamPhase::Closing | StreamPhase::Finished => {}
                    StreamPhase::Streaming if self.started_at_controller_us.is_some() => self
                        .stop_with(
                            StreamOutcome::Failed(StreamError::Refused(reject)),
                            now_us,
                            true,
                        ),
                    _ => {
                        self.close_with(StreamOutcome::Failed(StreamError::Refused(reject)), now_us)
                    }
                }
            }
            ControllerMessage::Closed => {
                if self.phase == StreamPhase::Closing {
                    self.finish_closing(now_us);
                }
            }
            ControllerMessage::Welcome { .. } | ControllerMessage::ClockReply { .. } => {}
        }
    }

    fn finish_closing(&mut self, now_us: u64) {
        let outcome = self
            .pending_outcome
            .take()
            .unwrap_or(StreamOutcome::Completed);
        self.finish(outcome, now_us);
    }

    fn telemetry(&mut self, t: Telemetry, now_us: u64) {
        self.report.telemetry_received += 1;
        let err = t
            .q_cmd_rad
            .iter()
            .zip(&t.q_meas_rad)
            .map(|(c, m)| f64::from((c - m).abs()))
            .fold(0.0, f64::max);
        if t.phase == Phase::Running {
            self.report.max_tracking_error_rad = self.report.max_tracking_error_rad.max(err);
        }
        self.status.tracking_error_rad = err;
        if matches!(self.phase, StreamPhase::Stopping | StreamPhase::Recovering)
            && matches!(t.phase, Phase::Idle | Phase::Faulted)
        {
            // At rest without a `Stopped` event: the trajectory was dropped
            // before it moved (an underrun at the start).
            let outcome = self
                .pending_outcome
                .take()
                .unwrap_or(StreamOutcome::StoppedByUser);
            self.close_with(outcome, now_us);
        }
        self.status.path_time_us = t.path_time_us;
        self.status.buffer_free = t.buffer_free;
        if let (ReleaseStrategy::HostTolerance { tolerance_rad }, Some(r)) =
            (self.options.release, self.trajectory.release.as_ref())
        {
            let ours = t.trajectory_id == self.options.trajectory_id;
            if ours
                && t.phase == Phase::Running
                && self.report.host_release.is_none()
                && self.phase == StreamPhase::Streaming
                && t.q_meas_rad.len() == r.q_rad.len()
                && t.q_meas_rad
                    .iter()
                    .zip(&r.q_rad)
                    .all(|(m, q)| f64::from((m - q).abs()) <= tolerance_rad)
            {
                let decision = HostRelease {
                    decided_host_us: now_us,
                    sample_controller_us: t.controller_time_us,
                    sample_path_time_us: t.path_time_us,
                };
                self.commands.push_back(HostMessage::Gripper {
                    state: GripperState::Open,
                });
                self.flush_commands();
                self.report.host_release = Some(decision.clone());
                self.events.push_back(StreamEvent::HostRelease(decision));
            }
        }
        self.events.push_back(StreamEvent::Telemetry(t));
    }

    fn controller_event(&mut self, e: Event, now_us: u64) {
        self.report.events.push(e.clone());
        self.events.push_back(StreamEvent::Controller(e.clone()));
        match e {
            Event::TrajectoryStarted {
                controller_time_us, ..
            } => self.started_at_controller_us = Some(controller_time_us),
            Event::TrajectoryDone { .. } => {
                if matches!(self.phase, StreamPhase::Streaming | StreamPhase::Stopping) {
                    let outcome = self
                        .pending_outcome
                        .take()
                        .unwrap_or(StreamOutcome::Completed);
                    self.close_with(outcome, now_us);
                }
            }
            Event::Underrun { .. } | Event::Fault { .. } | Event::WatchdogStop { .. } => {
                match self.phase {
                    StreamPhase::Streaming => {
                        self.stop_with(StreamOutcome::StoppedByController(e), now_us, false)
                    }
                    StreamPhase::Recovering => {
                        self.pending_outcome = Some(StreamOutcome::StoppedByController(e))
                    }
                    _ => {}
                }
            }
            Event::Stopped { .. } => {
                if matches!(
                    self.phase,
                    StreamPhase::Streaming | StreamPhase::Stopping | StreamPhase::Recovering
                ) {
                    let outcome = self
                        .pending_outcome
                        .take()
                        .unwrap_or(StreamOutcome::StoppedByController(e));
                    self.close_with(outcome, now_us);
                }
            }
            Event::ReleaseFired { .. } | Event::ReleaseGated { .. } => {}
        }
    }

    /// Path time on the controller now, µs (negative before the start).
    fn path_time_us(&self, now_us: u64) -> Option<i64> {
        let start = self
            .started_at_controller_us
            .or(self.report.scheduled_start_controller_us)?;
        let fit = self.session.clock()?;
        Some(fit.to_controller(now_us) as i64 - start as i64)
    }

    fn flush_commands(&mut self) {
        while let Some(m) = self.commands.front() {
            if self.session.send(m.clone(), 0).is_err() {
                break;
            }
            self.commands.pop_front();
        }
    }

    /// Advances timers and queues what is due. Call often (every
    /// millisecond or so) and after each `receive`.
    pub fn poll(&mut self, now_us: u64) {
        self.flush_commands();
        match self.phase {
            StreamPhase::Connecting => {
                if self.phase_since_us.is_none() {
                    self.phase_since_us = Some(now_us);
                    let _ = self.session.connect();
                }
                if self.since(now_us) > self.options.connect_timeout_us {
                    let e = StreamError::NoAnswer {
                        stage: "handshake",
                        timeout_ms: self.options.connect_timeout_us / 1000,
                    };
                    self.finish(StreamOutcome::Failed(e), now_us);
                }
            }
            StreamPhase::Syncing => {
                self.clock_requests(now_us, self.options.clock_interval_us);
                // Enough exchanges, and a fit: the estimator keeps only the
                // fastest round trips (within 200 µs of the window's
                // minimum, at least 4), so on a loaded host far fewer than
                // `clock_samples` may be kept for a long time.
                let ready = self.session.clock_exchanges() >= self.options.clock_samples
                    && self.session.clock().is_some();
                if ready {
                    self.begin(now_us);
                } else if self.since(now_us) > self.options.connect_timeout_us {
                    let e = StreamError::NoAnswer {
                        stage: "clock sync",
                        timeout_ms: self.options.connect_timeout_us / 1000,
                    };
                    self.close_with(StreamOutcome::Failed(e), now_us);
                }
            }
            StreamPhase::Streaming => {
                self.clock_requests(now_us, self.options.clock_refresh_us);
                if self.commands.is_empty() {
                    self.send_knots(now_us);
                }
            }
            StreamPhase::Stopping => {
                if self.since(now_us) > self.options.stop_timeout_us {
                    let e = StreamError::StopTimeout {
                        timeout_ms: self.options.stop_timeout_us / 1000,
                    };
                    self.pending_outcome = Some(StreamOutcome::Failed(e));
                    self.set_phase(StreamPhase::Closing, now_us);
                }
            }
            StreamPhase::Recovering => {
                if self.since(now_us) > self.options.stop_timeout_us {
                    let outcome = self
                        .pending_outcome
                        .take()
                        .unwrap_or(StreamOutcome::Failed(StreamError::SessionLost));
                    self.close_with(outcome, now_us);
                }
            }
            StreamPhase::Closing => {
                if !self.close_sent
                    && self.commands.is_empty()
                    && self.session.send(HostMessage::Close, 0).is_ok()
                {
                    self.close_sent = true;
                }
                if self.since(now_us) > self.options.close_timeout_us {
                    self.finish_closing(now_us);
                }
            }
            StreamPhase::Finished => {}
        }
        if self.phase != StreamPhase::Finished {
            self.report.link = add_stats(&self.earlier_links, self.session.link().stats());
            self.report.srtt_us = self.session.link().srtt_us().or(self.report.srtt_us);
            self.report.clock = self.session.clock();
        }
    }

    fn clock_requests(&mut self, now_us: u64, period_us: u64) {
        let due = self
            .last_clock_request_us
            .is_none_or(|t| now_us.saturating_sub(t) >= period_us);
        if due && self.session.request_clock(now_us).is_ok() {
            self.last_clock_request_us = Some(now_us);
        }
    }

    fn begin(&mut self, now_us: u64) {
        let Some(fit) = self.session.clock() else {
            return;
        };
        let start = fit.to_controller(now_us) + self.options.start_delay_us;
        let header = TrajectoryHeader {
            trajectory_id: self.options.trajectory_id,
            dof: self.trajectory.dof as u8,
            interpolation: self.trajectory.interpolation,
            start: StartTime::AtControllerTime(start),
            tolerances: Tolerances::default(),
            replace_at_us: None,
        };
        if self
            .session
            .send(HostMessage::TrajectoryBegin(header), 0)
            .is_err()
        {
            return;
        }
        if let (ReleaseStrategy::Controller, Some(r)) =
            (self.options.release, self.trajectory.release.clone())
        {
            // Queued right behind the header: the window has room for both.
            let _ = self.session.send(
                HostMessage::ReleaseArm {
                    trajectory_id: self.options.trajectory_id,
                    release: r,
                },
                0,
            );
        }
        self.report.scheduled_start_controller_us = Some(start);
        self.set_phase(StreamPhase::Streaming, now_us);
    }

    fn send_knots(&mut self, now_us: u64) {
        let path_us = self.path_time_us(now_us).unwrap_or(0);
        // The executor starts a streamed trajectory only with a full buffer
        // (or the whole trajectory): fill it before the start, then pace.
        let horizon = if self.started_at_controller_us.is_none() {
            u64::MAX
        } else {
            (path_us.max(0) as u64) + self.options.lead_time_us
        };
        loop {
            let window = self.session.link().knot_window();
            let n = knots_to_send(&self.trajectory.knots, self.next_knot, horizon, window);
            if n == 0 {
                break;
            }
            let mut batch = heapless::Vec::new();
            for k in &self.trajectory.knots[self.next_knot..self.next_knot + n] {
                // n ≤ MAX_KNOTS_PER_MESSAGE: push cannot fail.
                let _ = batch.push(k.clone());
            }
            let m = HostMessage::TrajectoryKnots {
                trajectory_id: self.options.trajectory_id,
                first_index: self.next_knot as u32,
                knots: batch,
            };
            if self.session.send(m, n as u16).is_err() {
                break;
            }
            self.next_knot += n;
            self.report.knots_sent += n;
        }
        let lead = i64::from(covered_us(&self.trajectory.knots, self.next_knot)) - path_us;
        self.status.lead_us = lead;
        let all_sent = self.next_knot == self.trajectory.knots.len();
        if path_us >= 0 && !all_sent {
            self.report.min_lead_us = Some(self.report.min_lead_us.map_or(lead, |m| m.min(lead)));
        }
        if all_sent && !self.end_sent {
            let end = HostMessage::TrajectoryEnd {
                trajectory_id: self.options.trajectory_id,
                knot_count: self.trajectory.knots.len() as u32,
            };
            if self.session.send(end, 0).is_ok() {
                self.end_sent = true;
            }
        }
    }

    /// Writes the next frame into `out` (at least [`ballista_shared::MAX_FRAME_LEN`]
    /// bytes) if one is due.
    pub fn poll_transmit(&mut self, now_us: u64, out: &mut [u8]) -> Option<usize> {
        if self.phase == StreamPhase::Connecting && self.phase_since_us.is_none() {
            self.poll(now_us);
        }
        self.session.poll_transmit(now_us, out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ballista_shared::units::joint_vector;

    #[test]
    fn a_start_away_from_the_arm_is_explained_in_words() {
        let r = Reject::at(ErrorCode::Discontinuous, 0, 2, 0.5, 0.01);
        assert_eq!(
            describe_reject(&r),
            "Discontinuous, knot 0, joint 2, value 0.5, limit 0.01: the trajectory's first knot \
             is not where the arm is (for a replacement: where the running trajectory is at the \
             switch); move the arm to the start first"
        );
        let early = Reject::new(ErrorCode::WrongPhase);
        assert!(describe_reject(&early).contains("retry after a servo period"));
        let plain = Reject::at(ErrorCode::VelocityLimit, 4, 1, 5.0, 3.0);
        assert_eq!(
            describe_reject(&plain),
            "VelocityLimit, knot 4, joint 1, value 5, limit 3"
        );
    }

    fn knots(n: usize, dt_us: u32) -> Vec<Knot> {
        (0..n)
            .map(|i| Knot {
                t_us: i as u32 * dt_us,
                q_rad: joint_vector(&[0.0]),
                qd_rad_s: joint_vector(&[0.0]),
                qdd_rad_s2: joint_vector(&[0.0]),
            })
            .collect()
    }

    #[test]
    fn flow_control_fills_to_the_lead_horizon_and_no_further() {
        let k = knots(100, 10_000);
        // Nothing sent, horizon 35 ms: knots 0..=4 cover [0, 40] ms.
        assert_eq!(knots_to_send(&k, 0, 35_000, 100), 4);
        assert_eq!(knots_to_send(&k, 4, 35_000, 100), 1);
        assert_eq!(knots_to_send(&k, 5, 35_000, 100), 0);
        // Exactly covered: nothing more.
        assert_eq!(knots_to_send(&k, 4, 30_000, 100), 0);
    }

    #[test]
    fn flow_control_never_exceeds_the_advertised_window() {
        let k = knots(100, 1_000);
        assert_eq!(knots_to_send(&k, 0, 1_000_000, 3), 3);
        assert_eq!(knots_to_send(&k, 0, 1_000_000, 0), 0);
        assert_eq!(knots_to_send(&k, 98, 1_000_000, 10), 2);
    }
}
