//! The executor: trajectory lifecycle (idle → armed → running → stopping →
//! idle or faulted), knot ingestion, the per-tick interpolation, speed
//! scaling, the release trigger, monitors and stops.
//!
//! `handle` takes what arrives from the link and either applies it whole or
//! refuses it whole; `tick` runs once per servo period, allocates nothing and
//! has no panic path (no indexing, no unwrap, saturating time arithmetic).
//! A knot message can also be taken in three steps, `prepare_knots`,
//! [`KnotIntake::check`] and `commit_knots`, so that a board's tick can run
//! between them while the knots are checked.

use ballista_shared::error::{ErrorCode, Reject};
use ballista_shared::message::{
    Config, Event, FaultKind, HostMessage, Phase, StartTime, Telemetry, TrajectoryHeader,
};
use ballista_shared::units::{
    GripperState, Interpolation, JointLimits, JointVector, Knot, ReleaseEvent, ReleaseMode,
    MAX_JOINTS,
};
use core::mem::MaybeUninit;

use heapless::{Deque, Vec};

use ballista_shared::message::MAX_KNOTS_PER_MESSAGE;

use crate::buffer::{KnotBuffer, StoredKnot};
use crate::config::{
    ConfigError, ControllerConfig, EVENT_QUEUE, KNOT_CAPACITY, MAX_TELEMETRY_PERIOD_US,
};
use crate::interpolate::sample_segment;
use crate::release::{ArmedRelease, Decision, Q16};
use crate::scaling::{to_q16, SpeedScale, ONE_Q16};
use crate::setpoint::{fill, to_array, JointState, Measured, Setpoint};
use crate::stop::StopPlanner;
use crate::validate::{check_at_rest, min_segment_us, KnotRules, KnotValidator, Previous};

/// Per-joint tolerances of one trajectory.
#[derive(Clone, Copy, Debug, PartialEq)]
struct TrackTolerances {
    /// Following-error limit while moving, rad; `None`: not checked.
    path: Option<[f32; MAX_JOINTS]>,
    /// Final position error limit, rad; `None`: not checked.
    goal: Option<[f32; MAX_JOINTS]>,
    /// Time after the last knot within which the goal must be met, µs; 0
    /// waits indefinitely (as in ros2_control).
    goal_time_us: u32,
}

/// A trajectory being received, waiting, or running.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Track {
    id: u32,
    interpolation: Interpolation,
    start: StartTime,
    tolerances: TrackTolerances,
    replace_at_us: Option<u32>,
    /// Knots received so far.
    received: u32,
    /// `TrajectoryEnd` arrived.
    complete: bool,
    /// Last accepted knot.
    last: Option<Previous>,
    /// Knots of this trajectory still in the buffer.
    in_buffer: usize,
    release: Option<ArmedRelease>,
}

impl Track {
    fn ready(&self, buffer_full: bool) -> bool {
        self.complete || buffer_full
    }
    fn release_pending(&self) -> bool {
        self.release.is_some_and(|r| !r.resolved)
    }
}

/// Which trajectory a message names.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Which {
    Active,
    Pending,
}

/// Where the first knot of a message must join, checked with it.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Join {
    /// The message does not hold knot 0: the previous knot joins it.
    NotFirst,
    /// Knot 0 within `tol_q` (and `tol_qd`, if set) of `target`: the held
    /// command, or the replaced trajectory at the switch.
    To {
        target: JointState,
        tol_q: f32,
        tol_qd: Option<f32>,
    },
    /// A replacement with no running trajectory to join.
    NoTrajectory,
}

/// A `TrajectoryKnots` message's check, taken apart so that a board's tick
/// can preempt it: [`Executor::prepare_knots`] copies what the check needs,
/// [`KnotIntake::check`] runs it without the executor (the long part: every
/// segment's extremes), and [`Executor::commit_knots`] buffers the knots or
/// refuses them whole.
#[derive(Clone, Debug)]
pub struct KnotIntake {
    epoch: u32,
    which: Which,
    trajectory_id: u32,
    first_index: u32,
    count: usize,
    dof: usize,
    limits: JointLimits,
    interpolation: Interpolation,
    min_segment_us: u32,
    last: Option<Previous>,
    join: Join,
}

impl KnotIntake {
    /// Runs the controller's checks on the message's knots: each knot's
    /// values, the segment into it, and knot 0's join. Reads nothing of the
    /// executor; the first refusal names the knot, joint and limit. Only
    /// what it returns lets [`Executor::commit_knots`] buffer them.
    pub fn check(&self, knots: &[Knot]) -> Result<KnotsChecked, Reject> {
        let rules = KnotRules {
            dof: self.dof,
            limits: &self.limits,
            interpolation: self.interpolation,
            min_segment_us: self.min_segment_us,
        };
        let mut validator = KnotValidator::resume(rules, self.last, self.first_index);
        for knot in knots {
            let index = validator.index();
            validator.check(knot)?;
            if index == 0 {
                match self.join {
                    Join::NotFirst => {}
                    Join::To {
                        target,
                        tol_q,
                        tol_qd,
                    } => continuity(knot, &target, tol_q, tol_qd)?,
                    Join::NoTrajectory => return Err(Reject::new(ErrorCode::Discontinuous)),
                }
            }
        }
        Ok(KnotsChecked {
            epoch: self.epoch,
            trajectory_id: self.trajectory_id,
            first_index: self.first_index,
            count: knots.len(),
        })
    }

    /// The trajectory the knots are for.
    pub fn trajectory_id(&self) -> u32 {
        self.trajectory_id
    }
}

/// What [`KnotIntake::check`] returns for knots that passed: the only way
/// to have [`Executor::commit_knots`] buffer them. (The caller commits the
/// same knots it checked.)
#[derive(Debug, PartialEq, Eq)]
pub struct KnotsChecked {
    epoch: u32,
    trajectory_id: u32,
    first_index: u32,
    count: usize,
}

/// Why [`Executor::commit_knots`] buffered nothing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CommitError {
    /// The check refused a knot: the trajectory is dropped.
    Refused(Reject),
    /// The executor changed since the check was prepared (a trajectory
    /// began, ended, was dropped or took over): nothing changed; prepare
    /// and check again.
    Stale,
}

/// How the executor is stopping.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Stop {
    /// Not stopping.
    None,
    /// Speed scale to zero along the path.
    Path,
    /// Jerk-limited stop off the path, begun at `start_us`; ends in `then`.
    OffPath { start_us: u64, then: Phase },
}

/// The trajectory clock.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Clock {
    /// Controller time of path time zero, µs.
    t0_us: u64,
    /// Path time of the next tick, µs × 2¹⁶.
    path_q16: u64,
    /// Path time of the last tick's setpoint, µs × 2¹⁶.
    sampled_q16: u64,
    /// Controller time at which the last knot was reached, µs.
    end_reached_us: Option<u64>,
}

/// Counters for tests and benchmarks.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ExecutorStats {
    /// Ticks run.
    pub ticks: u64,
    /// Trajectories that started moving.
    pub trajectories_started: u32,
    /// Trajectories that reached their goal.
    pub trajectories_done: u32,
    /// Releases fired.
    pub releases_fired: u32,
    /// Releases gated out.
    pub releases_gated: u32,
    /// Controlled stops off the path (faults, underruns, watchdog).
    pub off_path_stops: u32,
    /// Stops along the path (`Stop`, `Close`).
    pub path_stops: u32,
    /// Faults raised by the monitors.
    pub faults: u32,
    /// Underruns.
    pub underruns: u32,
    /// Events dropped because the queue was full (oldest first).
    pub events_dropped: u32,
}

/// The real-time trajectory executor. See the crate documentation.
pub struct Executor {
    config: ControllerConfig,
    dof: usize,
    buffer: KnotBuffer,
    phase: Phase,
    active: Option<Track>,
    pending: Option<Track>,
    clock: Clock,
    scale: SpeedScale,
    /// Speed scale the host asked for, 1/65536.
    scale_target_q16: u32,
    stop: Stop,
    planner: StopPlanner,
    /// Last command.
    cmd: JointState,
    /// Scratch: the path sample of this tick.
    sample: JointState,
    /// Whether `cmd` holds a real position (set by the first measurement).
    hold_valid: bool,
    /// An e-stop arrived: the next measurement becomes the held command.
    hold_next_measurement: bool,
    meas_q: [f32; MAX_JOINTS],
    meas_qd: [f32; MAX_JOINTS],
    gripper: GripperState,
    /// A timed release was announced: the output opens at this time, µs.
    open_at_us: Option<u64>,
    /// Keep the speed scale for the next tick: a release announced for it
    /// was timed with the current scale.
    hold_scale: bool,
    /// Controller time of the last tick, µs (0 before the first).
    last_tick_us: u64,
    events: Deque<Event, EVENT_QUEUE>,
    telemetry: Option<Telemetry>,
    telemetry_every: u32,
    telemetry_countdown: u32,
    stats: ExecutorStats,
    /// Changes whenever a trajectory begins, is dropped or takes over: a
    /// knot check prepared before the change is stale.
    epoch: u32,
}

impl Executor {
    /// An idle executor for `config`. Panics if the configuration is
    /// invalid (see [`Executor::try_new`] for the typed error); call at init.
    pub fn new(config: ControllerConfig) -> Self {
        match Self::try_new(config) {
            Ok(e) => e,
            Err(e) => panic!("invalid controller configuration: {e}"),
        }
    }

    /// An idle executor for `config`, or why the configuration is invalid.
    pub fn try_new(config: ControllerConfig) -> Result<Self, ConfigError> {
        let mut slot = MaybeUninit::uninit();
        Self::init(&mut slot, config)?;
        // SAFETY: `init` returned Ok, so it wrote every field.
        Ok(unsafe { slot.assume_init() })
    }

    /// Builds an idle executor for `config` in `slot`, in place, or says
    /// why the configuration is invalid (and leaves `slot` as it was). A
    /// board builds its executor in a static this way: a value that `new`
    /// returns is built on the stack and copied, and the knot buffer alone
    /// is 22 KiB. (An executor already in `slot` is overwritten, not
    /// dropped.)
    pub fn init(
        slot: &mut MaybeUninit<Self>,
        config: ControllerConfig,
    ) -> Result<&mut Self, ConfigError> {
        config.validate()?;
        let planner = StopPlanner::new(&config.limits);
        let telemetry_every = telemetry_ticks(config.telemetry_period_us, config.servo_period_us);
        // One struct expression, so the compiler sees every field set. An
        // optimized build writes it straight into `slot`, the knot buffer's
        // storage left uninitialized (the board's boot stack, which its
        // QEMU throw test bounds at 8 KiB, shows it).
        Ok(slot.write(Self {
            dof: usize::from(config.dof),
            config,
            buffer: KnotBuffer::new(),
            phase: Phase::Idle,
            active: None,
            pending: None,
            clock: Clock::default(),
            scale: SpeedScale::full(),
            scale_target_q16: ONE_Q16,
            stop: Stop::None,
            planner,
            cmd: JointState::default(),
            sample: JointState::default(),
            hold_valid: false,
            hold_next_measurement: false,
            meas_q: [0.0; MAX_JOINTS],
            meas_qd: [0.0; MAX_JOINTS],
            gripper: GripperState::Closed,
            open_at_us: None,
            hold_scale: false,
            last_tick_us: 0,
            events: Deque::new(),
            telemetry: None,
            telemetry_every,
            telemetry_countdown: telemetry_every,
            stats: ExecutorStats::default(),
            epoch: 0,
        }))
    }

    /// The configuration in force (including changes from `Configure`).
    pub fn config(&self) -> &ControllerConfig {
        &self.config
    }

    /// Lifecycle phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// Id of the trajectory being received or run, 0 when none.
    pub fn trajectory_id(&self) -> u32 {
        self.active.map_or(0, |t| t.id)
    }

    /// Trajectory clock of the last tick's setpoint, µs from the start of
    /// the running trajectory.
    pub fn path_time_us(&self) -> u32 {
        (self.clock.sampled_q16 >> Q16).min(u64::from(u32::MAX)) as u32
    }

    /// Controller time of the running trajectory's path time zero, µs (at
    /// full speed; a replacement's is where it took over), `None` unless a
    /// trajectory is moving.
    pub fn trajectory_start_us(&self) -> Option<u64> {
        matches!(self.phase, Phase::Running | Phase::Stopping)
            .then_some(self.clock.t0_us)
            .filter(|_| self.active.is_some())
    }

    /// Current speed scale, 0..=1.
    pub fn speed_scale(&self) -> f32 {
        self.scale.current()
    }

    /// Free knot slots (the credit the session advertises).
    pub fn free_slots(&self) -> u16 {
        self.buffer.free().min(usize::from(u16::MAX)) as u16
    }

    /// Gripper output.
    pub fn gripper(&self) -> GripperState {
        self.gripper
    }

    /// Counters.
    pub fn stats(&self) -> &ExecutorStats {
        &self.stats
    }

    /// The oldest event not yet taken.
    pub fn peek_event(&self) -> Option<&Event> {
        self.events.front()
    }

    /// Takes the oldest event.
    pub fn pop_event(&mut self) -> Option<Event> {
        self.events.pop_front()
    }

    /// Takes the latest telemetry sample, if one is due.
    pub fn take_telemetry(&mut self) -> Option<Telemetry> {
        self.telemetry.take()
    }

    // ------------------------------------------------------------------
    // Messages
    // ------------------------------------------------------------------

    /// Applies a message from the host, or refuses it whole. `seq` is the
    /// frame's sequence number (the shell names it in the refusal).
    ///
    /// `now_us` is when the message arrived; a time before the last tick
    /// (a shell that stamped it before a tick preempted the handling) counts
    /// as the last tick's, so nothing starts in the executor's past.
    pub fn handle(&mut self, seq: u8, message: HostMessage, now_us: u64) -> Result<(), Reject> {
        let _ = seq;
        let now_us = now_us.max(self.last_tick_us);
        match message {
            HostMessage::Configure(config) => self.configure(&config),
            HostMessage::TrajectoryBegin(header) => self.begin(&header, now_us),
            HostMessage::TrajectoryKnots {
                trajectory_id,
                first_index,
                knots,
            } => self.knots(trajectory_id, first_index, &knots, now_us),
            HostMessage::TrajectoryEnd {
                trajectory_id,
                knot_count,
            } => self.end(trajectory_id, knot_count, now_us),
            HostMessage::ReleaseArm {
                trajectory_id,
                release,
            } => self.arm_release(trajectory_id, &release),
            HostMessage::SpeedScale { scale } => {
                if scale.is_finite() && (0.0..=1.0).contains(&scale) {
                    self.scale_target_q16 = to_q16(scale);
                    Ok(())
                } else {
                    Err(Reject {
                        value: scale,
                        limit: 1.0,
                        ..Reject::new(ErrorCode::InvalidParameter)
                    })
                }
            }
            HostMessage::Stop | HostMessage::Close => {
                self.request_stop(now_us);
                Ok(())
            }
            HostMessage::EStop => {
                self.estop(now_us);
                Ok(())
            }
            HostMessage::ResetFault => self.reset_fault(),
            HostMessage::Gripper { state } => {
                let owned = self.active.is_some_and(|t| t.release_pending())
                    || self.pending.is_some_and(|t| t.release_pending());
                if owned {
                    return Err(Reject::new(ErrorCode::WrongPhase));
                }
                self.gripper = state;
                Ok(())
            }
            // Session-level messages: the session layer answers them.
            HostMessage::Hello { .. }
            | HostMessage::Heartbeat
            | HostMessage::ClockRequest { .. } => Ok(()),
        }
    }

    /// The session watchdog expired: stop (jerk-limited, off the path) and
    /// report it.
    pub fn watchdog_expired(&mut self, now_us: u64) {
        let now_us = now_us.max(self.last_tick_us);
        self.push_event(Event::WatchdogStop {
            controller_time_us: now_us,
        });
        match self.phase {
            Phase::Running | Phase::Stopping if !matches!(self.stop, Stop::OffPath { .. }) => {
                self.start_off_path(now_us, Phase::Idle)
            }
            Phase::Armed => self.drop_all(Phase::Idle),
            _ => {}
        }
    }

    fn configure(&mut self, config: &Config) -> Result<(), Reject> {
        if !matches!(self.phase, Phase::Idle | Phase::Faulted) {
            return Err(Reject::new(ErrorCode::WrongPhase));
        }
        let invalid = |value: f32, limit: f32| Reject {
            value,
            limit,
            ..Reject::new(ErrorCode::InvalidParameter)
        };
        let period = self.config.servo_period_us;
        if config.telemetry_period_us != 0 && config.telemetry_period_us < period {
            return Err(invalid(config.telemetry_period_us as f32, period as f32));
        }
        if config.telemetry_period_us > MAX_TELEMETRY_PERIOD_US {
            return Err(invalid(
                config.telemetry_period_us as f32,
                MAX_TELEMETRY_PERIOD_US as f32,
            ));
        }
        if config.watchdog_ms == 0 || config.watchdog_ms > 60_000 {
            return Err(invalid(config.watchdog_ms as f32, 60_000.0));
        }
        let margin_max = (KNOT_CAPACITY - 2) as u16;
        if config.underrun_margin_knots > margin_max {
            return Err(invalid(
                config.underrun_margin_knots as f32,
                margin_max as f32,
            ));
        }
        self.config.telemetry_period_us = config.telemetry_period_us;
        self.config.watchdog_ms = config.watchdog_ms;
        self.config.underrun_margin_knots = config.underrun_margin_knots;
        self.telemetry_every = telemetry_ticks(config.telemetry_period_us, period);
        self.telemetry_countdown = self.telemetry_every;
        Ok(())
    }

    fn begin(&mut self, header: &TrajectoryHeader, now_us: u64) -> Result<(), Reject> {
        if self.phase == Phase::Faulted {
            return Err(Reject::new(ErrorCode::Faulted));
        }
        let dof = self.dof;
        if usize::from(header.dof) != dof {
            return Err(Reject {
                value: f32::from(header.dof),
                limit: dof as f32,
                ..Reject::new(ErrorCode::DofMismatch)
            });
        }
        let path = tolerance_array(&header.tolerances.path_tolerance_rad, dof)?;
        let goal = tolerance_array(&header.tolerances.goal_tolerance_rad, dof)?;
        if let StartTime::AtControllerTime(t) = header.start {
            if t < now_us {
                return Err(Reject {
                    value: t as f32,
                    limit: now_us as f32,
                    ..Reject::new(ErrorCode::StartInPast)
                });
            }
        }
        let track = Track {
            id: header.trajectory_id,
            interpolation: header.interpolation,
            start: header.start,
            tolerances: TrackTolerances {
                path,
                goal,
                goal_time_us: header.tolerances.goal_time_tolerance_us,
            },
            replace_at_us: header.replace_at_us,
            received: 0,
            complete: false,
            last: None,
            in_buffer: 0,
            release: None,
        };
        match (self.phase, header.replace_at_us) {
            (Phase::Idle, _) => {
                if !self.hold_valid || self.hold_next_measurement {
                    // No measurement yet (or none since an e-stop, whose
                    // next one becomes the held command): the start
                    // cannot be checked.
                    return Err(Reject::new(ErrorCode::WrongPhase));
                }
                self.buffer.clear();
                self.active = Some(track);
                self.pending = None;
                self.phase = Phase::Armed;
                self.epoch = self.epoch.wrapping_add(1);
                Ok(())
            }
            (Phase::Running, Some(replace_at_us)) => {
                let Some(active) = self.active else {
                    return Err(Reject::new(ErrorCode::Busy));
                };
                if self.pending.is_some() || !active.complete {
                    return Err(Reject::new(ErrorCode::Busy));
                }
                let at_q16 = u64::from(replace_at_us) << Q16;
                let next_q16 = self.clock.path_q16
                    + u64::from(self.scale.current_q16) * u64::from(self.config.servo_period_us);
                let last_us = active.last.map_or(0, |l| l.t_us);
                if at_q16 <= next_q16 || replace_at_us >= last_us {
                    return Err(Reject {
                        value: replace_at_us as f32,
                        limit: if at_q16 <= next_q16 {
                            (next_q16 >> Q16) as f32
                        } else {
                            last_us as f32
                        },
                        ..Reject::new(ErrorCode::Discontinuous)
                    });
                }
                self.pending = Some(track);
                self.epoch = self.epoch.wrapping_add(1);
                Ok(())
            }
            _ => Err(Reject::new(ErrorCode::Busy)),
        }
    }

    /// The trajectory that `id` names and that is still receiving knots.
    fn receiving(&self, id: u32) -> Result<(Which, Track), Reject> {
        if let Some(p) = self.pending.filter(|p| p.id == id && !p.complete) {
            return Ok((Which::Pending, p));
        }
        if let Some(a) = self.active.filter(|a| a.id == id && !a.complete) {
            return Ok((Which::Active, a));
        }
        Err(Reject {
            value: id as f32,
            ..Reject::new(ErrorCode::UnknownTrajectory)
        })
    }

    fn knots(
        &mut self,
        id: u32,
        first_index: u32,
        knots: &Vec<Knot, MAX_KNOTS_PER_MESSAGE>,
        now_us: u64,
    ) -> Result<(), Reject> {
        let intake = self.prepare_knots(id, first_index, knots.len())?;
        let checked = intake.check(knots);
        match self.commit_knots(&intake, checked, knots, now_us) {
            Ok(()) => Ok(()),
            Err(CommitError::Refused(reject)) => Err(reject),
            // Nothing ran between the two steps.
            Err(CommitError::Stale) => Err(Reject::new(ErrorCode::Busy)),
        }
    }

    /// The first of the three steps of taking a `TrajectoryKnots` message
    /// of `count` knots for trajectory `id` from `first_index`: copies what
    /// checking them needs (the trajectory's last knot, the limits, where
    /// knot 0 must join), or refuses the message at once (unknown
    /// trajectory, knots out of order, no room). Short: a board whose tick
    /// preempts ingestion runs it under its lock, then [`KnotIntake::check`]
    /// without the lock, then [`Executor::commit_knots`] under it again.
    /// Changes nothing.
    pub fn prepare_knots(
        &self,
        id: u32,
        first_index: u32,
        count: usize,
    ) -> Result<KnotIntake, Reject> {
        let (which, track) = self.receiving(id)?;
        if first_index != track.received {
            return Err(Reject {
                knot: Some(first_index),
                value: first_index as f32,
                limit: track.received as f32,
                ..Reject::new(ErrorCode::KnotOutOfOrder)
            });
        }
        if count > self.buffer.free() {
            return Err(Reject {
                value: count as f32,
                limit: self.buffer.free() as f32,
                ..Reject::new(ErrorCode::BufferFull)
            });
        }
        let join = match which {
            _ if first_index != 0 => Join::NotFirst,
            Which::Active => Join::To {
                target: self.cmd,
                tol_q: self.config.start_tolerance_rad,
                tol_qd: None,
            },
            // A replacement joins the running trajectory at its switch.
            Which::Pending => match self.active {
                None => Join::NoTrajectory,
                Some(active) => {
                    let at_q16 = u64::from(track.replace_at_us.unwrap_or(0)) << Q16;
                    let mut joined = JointState::default();
                    sample_at(
                        &self.buffer,
                        active.in_buffer,
                        active.interpolation,
                        at_q16,
                        self.dof,
                        &mut joined,
                    );
                    Join::To {
                        target: joined,
                        tol_q: self.config.replace_tolerance_rad,
                        tol_qd: track
                            .interpolation
                            .has_velocity()
                            .then_some(self.config.replace_velocity_tolerance_rad_s),
                    }
                }
            },
        };
        Ok(KnotIntake {
            epoch: self.epoch,
            which,
            trajectory_id: id,
            first_index,
            count,
            dof: self.dof,
            limits: self.config.limits.clone(),
            interpolation: track.interpolation,
            min_segment_us: min_segment_us(self.config.servo_period_us),
            last: track.last,
            join,
        })
    }

    /// The last step of taking a knot message: buffers `knots` if `checked`
    /// (the result of [`KnotIntake::check`] on them) is `Ok`, or drops the
    /// trajectory and returns the refusal (a replacement quietly; the
    /// active trajectory with a controlled stop if it moves). If anything
    /// the check relied on changed since [`Executor::prepare_knots`] (the
    /// trajectory began, ended, was dropped or took over), it changes
    /// nothing and returns [`CommitError::Stale`]: prepare and check again.
    pub fn commit_knots(
        &mut self,
        intake: &KnotIntake,
        checked: Result<KnotsChecked, Reject>,
        knots: &[Knot],
        now_us: u64,
    ) -> Result<(), CommitError> {
        let now_us = now_us.max(self.last_tick_us);
        let current = self
            .receiving(intake.trajectory_id)
            .ok()
            .filter(|(which, track)| {
                self.epoch == intake.epoch
                    && *which == intake.which
                    && track.received == intake.first_index
                    && knots.len() == intake.count
                    && checked.as_ref().map_or(true, |c| {
                        (c.epoch, c.trajectory_id, c.first_index, c.count)
                            == (
                                intake.epoch,
                                intake.trajectory_id,
                                intake.first_index,
                                intake.count,
                            )
                    })
                    && knots.len() <= self.buffer.free()
            });
        let Some((which, mut track)) = current else {
            return Err(CommitError::Stale);
        };
        if let Err(reject) = checked {
            self.drop_track(which, now_us);
            return Err(CommitError::Refused(reject));
        }
        let use_qd = track.interpolation.has_velocity();
        let use_qdd = track.interpolation.has_acceleration();
        for knot in knots {
            let stored = StoredKnot::from_knot(knot, use_qd, use_qdd);
            // Free space was checked above.
            if self.buffer.push(stored) {
                track.in_buffer += 1;
                track.received = track.received.saturating_add(1);
                track.last = Some(Previous::of(&stored));
            }
        }
        match which {
            Which::Active => self.active = Some(track),
            Which::Pending => self.pending = Some(track),
        }
        Ok(())
    }

    /// The knot checks for a trajectory of `interpolation` under this
    /// controller's configuration.
    fn knot_rules(&self, interpolation: Interpolation) -> KnotRules<'_> {
        KnotRules {
            dof: self.dof,
            limits: &self.config.limits,
            interpolation,
            min_segment_us: min_segment_us(self.config.servo_period_us),
        }
    }

    fn end(&mut self, id: u32, knot_count: u32, now_us: u64) -> Result<(), Reject> {
        let (which, mut track) = self.receiving(id)?;
        let result = (|| {
            let Some(last) = track.last.filter(|_| knot_count == track.received) else {
                return Err(Reject {
                    value: knot_count as f32,
                    limit: track.received as f32,
                    ..Reject::new(ErrorCode::KnotCountMismatch)
                });
            };
            // The executor holds the last knot: it must be at rest.
            check_at_rest(
                &self.knot_rules(track.interpolation),
                &last,
                knot_count - 1,
                self.config.stopped_velocity_rad_s,
            )?;
            if let Some(r) = track.release {
                if r.t_r_us > last.t_us {
                    return Err(Reject {
                        value: r.t_r_us as f32,
                        limit: last.t_us as f32,
                        ..Reject::new(ErrorCode::InvalidRelease)
                    });
                }
            }
            Ok(())
        })();
        if let Err(reject) = result {
            self.drop_track(which, now_us);
            return Err(reject);
        }
        track.complete = true;
        match which {
            Which::Active => self.active = Some(track),
            Which::Pending => self.pending = Some(track),
        }
        Ok(())
    }

    fn arm_release(&mut self, id: u32, event: &ReleaseEvent) -> Result<(), Reject> {
        let (which, mut track) = if let Some(p) = self.pending.filter(|p| p.id == id) {
            (Which::Pending, p)
        } else if let Some(a) = self.active.filter(|a| a.id == id) {
            (Which::Active, a)
        } else {
            return Err(Reject {
                value: id as f32,
                ..Reject::new(ErrorCode::UnknownTrajectory)
            });
        };
        if track.release.is_some() {
            return Err(Reject::new(ErrorCode::ReleaseAlreadyArmed));
        }
        let release = ArmedRelease::new(event, self.dof, &self.config.limits)?;
        let late = |value: u32, limit: u32| Reject {
            value: value as f32,
            limit: limit as f32,
            ..Reject::new(ErrorCode::InvalidRelease)
        };
        if let Some(last) = track.last.filter(|_| track.complete) {
            if release.t_r_us > last.t_us {
                return Err(late(release.t_r_us, last.t_us));
            }
        }
        let started =
            which == Which::Active && matches!(self.phase, Phase::Running | Phase::Stopping);
        if started {
            let decide_us = match release.mode {
                ReleaseMode::Timed => release.fire_us,
                ReleaseMode::Tolerance => release.t_r_us,
            };
            if (u64::from(decide_us) << Q16) <= self.clock.path_q16 {
                return Err(late(decide_us, self.path_time_us()));
            }
        }
        track.release = Some(release);
        match which {
            Which::Active => self.active = Some(track),
            Which::Pending => self.pending = Some(track),
        }
        Ok(())
    }

    fn request_stop(&mut self, now_us: u64) {
        match self.phase {
            Phase::Running => {
                self.stats.path_stops = self.stats.path_stops.saturating_add(1);
                if self.pending.is_some() {
                    self.drop_track(Which::Pending, now_us);
                }
                self.stop = Stop::Path;
                self.phase = Phase::Stopping;
            }
            Phase::Armed => {
                self.drop_all(Phase::Idle);
                self.push_event(Event::Stopped {
                    controller_time_us: now_us,
                });
            }
            _ => {}
        }
    }

    fn estop(&mut self, now_us: u64) {
        if self.hold_valid {
            self.cmd = JointState::at_rest(self.meas_q);
        }
        self.drop_all(Phase::Faulted);
        self.hold_next_measurement = true;
        self.push_event(Event::Stopped {
            controller_time_us: now_us,
        });
    }

    fn reset_fault(&mut self) -> Result<(), Reject> {
        if self.phase != Phase::Faulted {
            return Err(Reject::new(ErrorCode::WrongPhase));
        }
        let rest = self.config.stopped_velocity_rad_s;
        for (j, &v) in self.meas_qd.iter().take(self.dof).enumerate() {
            if v.abs() > rest {
                return Err(Reject {
                    joint: Some(j as u8),
                    value: v,
                    limit: rest,
                    ..Reject::new(ErrorCode::WrongPhase)
                });
            }
        }
        self.phase = Phase::Idle;
        Ok(())
    }

    /// Drops one trajectory: a replacement quietly; the active one before it
    /// moves quietly, while it moves with a controlled stop.
    fn drop_track(&mut self, which: Which, now_us: u64) {
        self.epoch = self.epoch.wrapping_add(1);
        match which {
            Which::Pending => {
                let keep = self.active.map_or(0, |a| a.in_buffer);
                self.buffer.truncate(keep);
                self.pending = None;
            }
            Which::Active => match self.phase {
                Phase::Running | Phase::Stopping => self.start_off_path(now_us, Phase::Idle),
                _ => self.drop_all(Phase::Idle),
            },
        }
    }

    /// Forgets every trajectory and enters `phase` holding the command.
    fn drop_all(&mut self, phase: Phase) {
        self.epoch = self.epoch.wrapping_add(1);
        self.buffer.clear();
        self.active = None;
        self.pending = None;
        self.stop = Stop::None;
        self.phase = phase;
        self.cmd = JointState::at_rest(self.cmd.q);
    }

    // ------------------------------------------------------------------
    // The tick
    // ------------------------------------------------------------------

    /// Runs one servo period at controller time `now_us` with this tick's
    /// measurement; returns the command.
    pub fn tick(&mut self, now_us: u64, measured: &Measured) -> Setpoint {
        self.stats.ticks = self.stats.ticks.wrapping_add(1);
        let last_tick_us = self.last_tick_us;
        self.last_tick_us = now_us;
        let measurement_ok = self.take_measurement(measured);
        if (!self.hold_valid || self.hold_next_measurement) && measurement_ok {
            self.cmd = JointState::at_rest(self.meas_q);
            self.hold_valid = true;
            self.hold_next_measurement = false;
            // No trajectory exists here: `begin` refuses until this
            // measurement, so no knot was checked against the old command.
        }
        if let Some(at) = self.open_at_us.filter(|&at| at <= now_us) {
            let _ = at;
            self.gripper = GripperState::Open;
            self.open_at_us = None;
        }
        if now_us < last_tick_us {
            self.clock_went_back(now_us, last_tick_us - now_us);
        }
        let moving = matches!(self.phase, Phase::Running)
            || (self.phase == Phase::Stopping && self.stop == Stop::Path);
        if moving {
            if measurement_ok {
                self.monitor(now_us);
            } else {
                self.fault(now_us, FaultKind::InvalidMeasurement, 0, f32::NAN, f32::NAN);
            }
        }
        // Nothing moves: a new speed scale applies at once (no slew), except
        // while armed with a release just timed with the current one.
        match self.phase {
            Phase::Idle | Phase::Faulted => {
                self.hold_scale = false;
                self.scale.current_q16 = self.scale_target_q16;
            }
            Phase::Armed if !self.hold_scale => self.scale.current_q16 = self.scale_target_q16,
            _ => {}
        }
        let release_at_us = match (self.phase, self.stop) {
            (Phase::Armed, _) => self.tick_armed(now_us),
            (Phase::Running, _) | (Phase::Stopping, Stop::Path) => self.tick_running(now_us),
            (Phase::Stopping, _) => {
                self.tick_off_path(now_us);
                None
            }
            (Phase::Idle, _) | (Phase::Faulted, _) => None,
        };
        self.tick_telemetry(now_us);
        let mut setpoint = Setpoint {
            gripper: self.gripper,
            release_at_us,
            ..Setpoint::default()
        };
        fill(&mut setpoint.q_rad, &self.cmd.q, self.dof);
        fill(&mut setpoint.qd_rad_s, &self.cmd.qd, self.dof);
        fill(&mut setpoint.qdd_rad_s2, &self.cmd.qdd, self.dof);
        setpoint
    }

    /// Copies a complete, finite measurement; `false` if it is not one.
    fn take_measurement(&mut self, measured: &Measured) -> bool {
        let dof = self.dof;
        let q_ok = measured.q_rad.len() == dof && measured.q_rad.iter().all(|x| x.is_finite());
        let qd_ok = (measured.qd_rad_s.is_empty() || measured.qd_rad_s.len() == dof)
            && measured.qd_rad_s.iter().all(|x| x.is_finite());
        if !(q_ok && qd_ok) {
            return false;
        }
        self.meas_q = to_array(&measured.q_rad);
        self.meas_qd = to_array(&measured.qd_rad_s);
        true
    }

    /// Measured limits and following error, against the previous command.
    fn monitor(&mut self, now_us: u64) {
        let path_tol = self.active.and_then(|t| t.tolerances.path);
        let mut fault = None;
        for (j, ((&q, &q_cmd), l)) in self
            .meas_q
            .iter()
            .zip(&self.cmd.q)
            .zip(&self.config.limits)
            .enumerate()
        {
            if q < l.position_min_rad {
                fault = Some((FaultKind::Limit, j, q, l.position_min_rad));
            } else if q > l.position_max_rad {
                fault = Some((FaultKind::Limit, j, q, l.position_max_rad));
            } else if let Some(tol) = path_tol.as_ref().and_then(|t| t.get(j)) {
                let error = (q - q_cmd).abs();
                if error > *tol {
                    fault = Some((FaultKind::FollowingError, j, error, *tol));
                }
            }
            if fault.is_some() {
                break;
            }
        }
        if let Some((kind, joint, value, limit)) = fault {
            self.fault(now_us, kind, joint as u8, value, limit);
        }
    }

    /// Every time the executor holds (trajectory start, stop start, release
    /// instant) is on the old time base: stop from the current command on
    /// the new one. Out of line: it never runs in a healthy tick.
    #[cold]
    #[inline(never)]
    fn clock_went_back(&mut self, now_us: u64, by_us: u64) {
        self.open_at_us = None;
        self.fault(now_us, FaultKind::ClockWentBack, 0, by_us as f32, 0.0);
    }

    fn fault(&mut self, now_us: u64, kind: FaultKind, joint: u8, value: f32, limit: f32) {
        self.stats.faults = self.stats.faults.saturating_add(1);
        self.push_event(Event::Fault {
            kind,
            trajectory_id: self.trajectory_id(),
            joint,
            value,
            limit,
        });
        self.start_off_path(now_us, Phase::Faulted);
    }

    /// Begins a jerk-limited stop from the current command; the trajectory
    /// is dropped (an undecided release never fires).
    fn start_off_path(&mut self, now_us: u64, then: Phase) {
        self.stats.off_path_stops = self.stats.off_path_stops.saturating_add(1);
        let cmd = self.cmd;
        self.drop_all(then);
        self.cmd = cmd;
        match self.planner.plan(&cmd) {
            Ok(_) => {
                self.stop = Stop::OffPath {
                    start_us: now_us,
                    then,
                };
                self.phase = Phase::Stopping;
            }
            Err(_) => {
                // No profile (should not happen from inside the limits):
                // hold where the command is.
                self.cmd = JointState::at_rest(cmd.q);
                self.push_event(Event::Stopped {
                    controller_time_us: now_us,
                });
            }
        }
    }

    fn tick_off_path(&mut self, now_us: u64) {
        let Stop::OffPath { start_us, then } = self.stop else {
            return;
        };
        let t_s = now_us.saturating_sub(start_us) as f64 * 1e-6;
        self.planner.sample(t_s, &mut self.cmd);
        if t_s >= self.planner.duration_s() {
            self.cmd = JointState::at_rest(self.cmd.q);
            self.stop = Stop::None;
            self.phase = then;
            self.push_event(Event::Stopped {
                controller_time_us: now_us,
            });
        }
    }

    fn tick_armed(&mut self, now_us: u64) -> Option<u64> {
        let Some(track) = self.active else {
            self.phase = Phase::Idle;
            return None;
        };
        let ready = track.ready(self.buffer.free() == 0);
        let scale_q16 = u64::from(self.scale.current_q16);
        let period = u64::from(self.config.servo_period_us);
        match track.start {
            StartTime::Immediately if ready => {
                self.begin_running(now_us, 0);
                self.tick_running(now_us)
            }
            StartTime::Immediately => None,
            StartTime::AtControllerTime(t0) if now_us >= t0 => {
                if ready {
                    self.begin_running(t0, (now_us - t0) * scale_q16);
                    self.tick_running(now_us)
                } else {
                    // The host did not deliver in time.
                    self.stats.underruns = self.stats.underruns.saturating_add(1);
                    self.push_event(Event::Underrun {
                        trajectory_id: track.id,
                        path_time_us: 0,
                    });
                    self.drop_all(Phase::Idle);
                    None
                }
            }
            StartTime::AtControllerTime(t0) if ready && t0 < now_us + 2 * period => {
                // Releases are decided one tick ahead: the next period may
                // already hold the start, and so the release.
                let p_to = (now_us + 2 * period - t0) * scale_q16;
                self.decide_release(now_us, t0, 0, p_to, scale_q16)
            }
            StartTime::AtControllerTime(_) => None,
        }
    }

    fn begin_running(&mut self, t0_us: u64, path_q16: u64) {
        self.clock = Clock {
            t0_us,
            path_q16,
            sampled_q16: path_q16,
            end_reached_us: None,
        };
        self.phase = Phase::Running;
        self.stop = Stop::None;
        self.stats.trajectories_started = self.stats.trajectories_started.saturating_add(1);
        self.push_event(Event::TrajectoryStarted {
            trajectory_id: self.trajectory_id(),
            controller_time_us: t0_us,
        });
    }

    /// A due replacement takes over at its path time.
    fn switch_to_pending(&mut self, now_us: u64) {
        let (Some(pending), Some(_)) = (&self.pending, &self.active) else {
            return;
        };
        let at_q16 = u64::from(pending.replace_at_us.unwrap_or(0)) << Q16;
        if self.clock.path_q16 < at_q16 {
            return;
        }
        self.switch_now(now_us, at_q16);
    }

    /// The switch itself, once per replacement: out of line, so the
    /// running tick's common path stays short.
    #[inline(never)]
    fn switch_now(&mut self, now_us: u64, at_q16: u64) {
        let (Some(pending), Some(active)) = (self.pending, self.active) else {
            return;
        };
        if !pending.ready(self.buffer.free() == 0) {
            self.stats.underruns = self.stats.underruns.saturating_add(1);
            self.push_event(Event::Underrun {
                trajectory_id: pending.id,
                path_time_us: 0,
            });
            self.drop_track(Which::Pending, now_us);
            return;
        }
        // The replaced trajectory's undecided release never fires: say so.
        self.expire_release();
        self.buffer.drop_front(active.in_buffer);
        let rest_q16 = self.clock.path_q16 - at_q16;
        let scale_q16 = u64::from(self.scale.current_q16).max(1);
        self.active = Some(pending);
        self.pending = None;
        self.epoch = self.epoch.wrapping_add(1);
        self.begin_running(now_us.saturating_sub(rest_q16 / scale_q16), rest_q16);
    }

    fn tick_running(&mut self, now_us: u64) -> Option<u64> {
        self.switch_to_pending(now_us);
        let Some(mut track) = self.active else {
            self.drop_all(Phase::Idle);
            return None;
        };
        let path_q16 = self.clock.path_q16;
        self.clock.sampled_q16 = path_q16;
        // Consumed knots free their slots.
        while track.in_buffer >= 2 {
            match self.buffer.get(1) {
                Some(k1) if (u64::from(k1.t_us) << Q16) <= path_q16 => {
                    self.buffer.pop();
                    track.in_buffer -= 1;
                }
                _ => break,
            }
        }
        self.active = Some(track);
        let dof = self.dof;
        let margin = usize::from(self.config.underrun_margin_knots);
        let at_end = match (
            self.buffer.get(0),
            self.buffer.get(1).filter(|_| track.in_buffer >= 2),
        ) {
            (Some(k0), Some(k1)) => {
                if !track.complete && track.in_buffer - 2 < margin {
                    return self.underrun(now_us, track.id);
                }
                let tau_s = (path_q16.saturating_sub(u64::from(k0.t_us) << Q16)) as f32
                    * (1.0 / (65_536.0 * 1e6));
                sample_segment(track.interpolation, k0, k1, tau_s, dof, &mut self.sample);
                false
            }
            (Some(k0), None) if track.complete => {
                self.sample = JointState::at_rest(k0.q);
                true
            }
            (Some(k0), None) if path_q16 <= (u64::from(k0.t_us) << Q16) => {
                self.sample = JointState {
                    q: k0.q,
                    qd: k0.qd,
                    qdd: k0.qdd,
                };
                false
            }
            _ => return self.underrun(now_us, track.id),
        };
        let period_us = self.config.servo_period_us;
        let dt_s = period_us as f32 * 1e-6;
        let target = if self.stop == Stop::Path {
            0
        } else {
            self.scale_target_q16
        };
        let target = if self.hold_scale {
            // A release was timed for this period with the current scale.
            self.hold_scale = false;
            self.scale.current_q16
        } else {
            target
        };
        let scale_rate = self.scale.slew(
            target,
            dt_s,
            self.config.speed_slew_per_s,
            &self.sample.qd,
            &self.sample.qdd,
            &self.config.limits,
        );
        let s = self.scale.current();
        for (((q, qd), qdd), ((&pq, &pqd), &pqdd)) in self
            .cmd
            .q
            .iter_mut()
            .zip(self.cmd.qd.iter_mut())
            .zip(self.cmd.qdd.iter_mut())
            .zip(
                self.sample
                    .q
                    .iter()
                    .zip(&self.sample.qd)
                    .zip(&self.sample.qdd),
            )
        {
            *q = pq;
            *qd = pqd * s;
            *qdd = pqdd * s * s + pqd * scale_rate;
        }
        let scale_q16 = u64::from(self.scale.current_q16);
        let p_to = path_q16 + scale_q16 * u64::from(period_us);
        // Releases are decided one tick ahead, so that the board can arm its
        // one-shot before the instant: this tick announces the next period's.
        let p_ahead = p_to + scale_q16 * u64::from(period_us);
        let release_at = self.decide_release(now_us, now_us, path_q16, p_ahead, scale_q16);
        if at_end {
            if let Some(last) = self.buffer.get(0) {
                self.clock.path_q16 = u64::from(last.t_us) << Q16;
                self.clock.sampled_q16 = self.clock.path_q16;
            }
            if self.stop == Stop::Path {
                // Stopped while settling on the goal: already at rest.
                self.finish_path_stop(now_us);
            } else {
                self.check_goal(now_us);
            }
        } else {
            self.clock.path_q16 = p_to;
            if self.stop == Stop::Path && self.scale.current_q16 == 0 {
                self.finish_path_stop(now_us);
            }
        }
        release_at
    }

    fn underrun(&mut self, now_us: u64, id: u32) -> Option<u64> {
        self.stats.underruns = self.stats.underruns.saturating_add(1);
        self.push_event(Event::Underrun {
            trajectory_id: id,
            path_time_us: self.path_time_us(),
        });
        self.start_off_path(now_us, Phase::Idle);
        self.tick_off_path(now_us);
        None
    }

    fn finish_path_stop(&mut self, now_us: u64) {
        self.expire_release();
        self.drop_all(Phase::Idle);
        self.push_event(Event::Stopped {
            controller_time_us: now_us,
        });
    }

    /// Reports an undecided release of the active trajectory as gated.
    fn expire_release(&mut self) {
        let q_meas = self.meas_q;
        let dof = self.dof;
        let Some(track) = self.active.as_mut() else {
            return;
        };
        let Some(release) = track.release.as_mut() else {
            return;
        };
        if let Some(Decision::Gated {
            joint,
            error_rad,
            tolerance_rad,
        }) = release.expire(q_meas.get(..dof).unwrap_or(&[]))
        {
            let id = track.id;
            self.stats.releases_gated = self.stats.releases_gated.saturating_add(1);
            self.push_event(Event::ReleaseGated {
                trajectory_id: id,
                joint,
                error_rad,
                tolerance_rad,
            });
        }
    }

    fn check_goal(&mut self, now_us: u64) {
        let Some(track) = self.active else {
            return;
        };
        let Some(last) = self.buffer.get(0).copied() else {
            return;
        };
        let end_reached = *self.clock.end_reached_us.get_or_insert(now_us);
        let mut error_max = 0.0f32;
        let mut worst = None;
        for (j, (&q, &q_goal)) in self.meas_q.iter().zip(&last.q).take(self.dof).enumerate() {
            let error = (q - q_goal).abs();
            error_max = error_max.max(error);
            let tol = track
                .tolerances
                .goal
                .as_ref()
                .and_then(|t| t.get(j))
                .copied();
            if let Some(tol) = tol.filter(|&tol| error > tol) {
                worst = worst.or(Some((j as u8, error, tol)));
            }
        }
        match worst {
            None => {
                self.expire_release();
                self.stats.trajectories_done = self.stats.trajectories_done.saturating_add(1);
                self.push_event(Event::TrajectoryDone {
                    trajectory_id: track.id,
                    controller_time_us: now_us,
                    goal_error_max_rad: error_max,
                });
                self.cmd = JointState::at_rest(last.q);
                self.drop_all(Phase::Idle);
            }
            Some((joint, value, limit)) => {
                let deadline = track.tolerances.goal_time_us;
                if deadline > 0 && now_us.saturating_sub(end_reached) > u64::from(deadline) {
                    self.expire_release();
                    self.stats.faults = self.stats.faults.saturating_add(1);
                    self.push_event(Event::Fault {
                        kind: FaultKind::GoalTolerance,
                        trajectory_id: track.id,
                        joint,
                        value,
                        limit,
                    });
                    self.drop_all(Phase::Faulted);
                }
            }
        }
    }

    /// Runs the release decision for a tick covering path `[p_from, p_to)`
    /// that begins at controller time `t_from_us`.
    fn decide_release(
        &mut self,
        now_us: u64,
        t_from_us: u64,
        p_from_q16: u64,
        p_to_q16: u64,
        scale_q16: u64,
    ) -> Option<u64> {
        let dof = self.dof;
        let running = self.phase != Phase::Armed;
        let mut track = self.active?;
        let mut release = track.release?;
        let q_meas = self.meas_q.get(..dof).unwrap_or(&[]);
        let qd_meas = self.meas_qd.get(..dof).unwrap_or(&[]);
        let decision = match release.mode {
            ReleaseMode::Timed => release.decide_timed(
                now_us, t_from_us, p_from_q16, p_to_q16, scale_q16, q_meas, qd_meas,
            ),
            ReleaseMode::Tolerance if running => {
                release.decide_tolerance(now_us, p_from_q16, q_meas)
            }
            ReleaseMode::Tolerance => Decision::Wait,
        };
        track.release = Some(release);
        self.active = Some(track);
        match decision {
            Decision::Wait => None,
            Decision::Fire { at_us, path_q16 } => {
                let mut at_fire = JointState::default();
                sample_at(
                    &self.buffer,
                    track.in_buffer,
                    track.interpolation,
                    path_q16,
                    dof,
                    &mut at_fire,
                );
                let mut q_cmd = JointVector::new();
                let mut q_meas_v = JointVector::new();
                fill(&mut q_cmd, &at_fire.q, dof);
                fill(&mut q_meas_v, &self.meas_q, dof);
                if at_us <= now_us {
                    self.gripper = GripperState::Open;
                } else {
                    self.open_at_us = Some(at_us);
                    self.hold_scale = true;
                }
                self.stats.releases_fired = self.stats.releases_fired.saturating_add(1);
                self.push_event(Event::ReleaseFired {
                    trajectory_id: track.id,
                    controller_time_us: at_us,
                    path_time_us: (path_q16 >> Q16).min(u64::from(u32::MAX)) as u32,
                    q_cmd_rad: q_cmd,
                    q_meas_rad: q_meas_v,
                });
                Some(at_us)
            }
            Decision::Gated {
                joint,
                error_rad,
                tolerance_rad,
            } => {
                self.stats.releases_gated = self.stats.releases_gated.saturating_add(1);
                self.push_event(Event::ReleaseGated {
                    trajectory_id: track.id,
                    joint,
                    error_rad,
                    tolerance_rad,
                });
                None
            }
        }
    }

    fn tick_telemetry(&mut self, now_us: u64) {
        if self.telemetry_every == 0 {
            return;
        }
        self.telemetry_countdown = self.telemetry_countdown.saturating_sub(1);
        if self.telemetry_countdown > 0 {
            return;
        }
        self.telemetry_countdown = self.telemetry_every;
        let mut t = Telemetry {
            controller_time_us: now_us,
            phase: self.phase,
            trajectory_id: self.trajectory_id(),
            path_time_us: self.path_time_us(),
            speed_scale: self.scale.current(),
            q_cmd_rad: JointVector::new(),
            qd_cmd_rad_s: JointVector::new(),
            q_meas_rad: JointVector::new(),
            buffer_free: self.free_slots(),
            gripper: self.gripper,
        };
        fill(&mut t.q_cmd_rad, &self.cmd.q, self.dof);
        fill(&mut t.qd_cmd_rad_s, &self.cmd.qd, self.dof);
        fill(&mut t.q_meas_rad, &self.meas_q, self.dof);
        self.telemetry = Some(t);
    }

    fn push_event(&mut self, event: Event) {
        if self.events.is_full() {
            let _ = self.events.pop_front();
            self.stats.events_dropped = self.stats.events_dropped.saturating_add(1);
        }
        let _ = self.events.push_back(event);
    }
}

/// Telemetry period in ticks (0: off).
fn telemetry_ticks(telemetry_period_us: u32, servo_period_us: u32) -> u32 {
    if telemetry_period_us == 0 || servo_period_us == 0 {
        0
    } else {
        let ticks = (u64::from(telemetry_period_us) + u64::from(servo_period_us / 2))
            / u64::from(servo_period_us);
        u32::try_from(ticks).unwrap_or(u32::MAX).max(1)
    }
}

/// A tolerance vector as an array: empty means unchecked; otherwise `dof`
/// finite, non-negative entries.
fn tolerance_array(values: &[f32], dof: usize) -> Result<Option<[f32; MAX_JOINTS]>, Reject> {
    if values.is_empty() {
        return Ok(None);
    }
    if values.len() != dof {
        return Err(Reject {
            value: values.len() as f32,
            limit: dof as f32,
            ..Reject::new(ErrorCode::DofMismatch)
        });
    }
    for (j, &v) in values.iter().enumerate() {
        if !(v.is_finite() && v >= 0.0) {
            return Err(Reject {
                joint: Some(j as u8),
                value: v,
                limit: 0.0,
                ..Reject::new(ErrorCode::InvalidParameter)
            });
        }
    }
    Ok(Some(to_array(values)))
}

/// The first knot must join `target` within `tol_q` (and `tol_qd` when set).
fn continuity(
    knot: &Knot,
    target: &JointState,
    tol_q: f32,
    tol_qd: Option<f32>,
) -> Result<(), Reject> {
    for (j, (&q, &q_target)) in knot.q_rad.iter().zip(&target.q).enumerate() {
        let error = (q - q_target).abs();
        if error.is_nan() || error > tol_q {
            return Err(Reject::at(
                ErrorCode::Discontinuous,
                0,
                j as u8,
                error,
                tol_q,
            ));
        }
    }
    if let Some(tol) = tol_qd {
        for (j, (&v, &v_target)) in knot.qd_rad_s.iter().zip(&target.qd).enumerate() {
            let error = (v - v_target).abs();
            if error.is_nan() || error > tol {
                return Err(Reject::at(ErrorCode::Discontinuous, 0, j as u8, error, tol));
            }
        }
    }
    Ok(())
}

/// Samples the first `count` buffered knots at `path_q16` (path-time
/// derivatives); past the last knot, holds it at rest.
fn sample_at(
    buffer: &KnotBuffer,
    count: usize,
    interpolation: Interpolation,
    path_q16: u64,
    dof: usize,
    out: &mut JointState,
) {
    let mut i = 0;
    while i + 1 < count {
        match (buffer.get(i), buffer.get(i + 1)) {
            (Some(k0), Some(k1)) if (u64::from(k1.t_us) << Q16) > path_q16 => {
                let tau_s = (path_q16.saturating_sub(u64::from(k0.t_us) << Q16)) as f32
                    * (1.0 / (65_536.0 * 1e6));
                sample_segment(interpolation, k0, k1, tau_s, dof, out);
                return;
            }
            (Some(_), Some(_)) => i += 1,
            _ => break,
        }
    }
    if let Some(k) = buffer.get(i.min(count.saturating_sub(1))) {
        *out = JointState::at_rest(k.q);
    }
}
