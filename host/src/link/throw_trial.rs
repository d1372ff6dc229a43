//! One throw executed on the simulated cell and judged against its plan:
//! the planned release state flown with the same object model gives where
//! the throw should land; the cell's true separation state, flown the same
//! way, gives where it did. Used by `ballista demo` and the HIL tests.

use ballista_hil::cell::{CellConfig, CellError, Separation, SimulatedCell, TickRecord};
use ballista_hil::link::{FaultConfig, FaultCounters, MemoryDuplex};
use ballista_hil::object::{fly, separation_state, Landing, ObjectState, TcpModel, TcpState};
use ballista_shared::units::JointLimit;
use ballista_shared::Event;
use nalgebra::{Isometry3, Vector3, Vector6};
use serde::Serialize;
use thiserror::Error;

use super::sim::{run_virtual, HostModel};
use super::streamer::{ReleaseStrategy, StreamOptions, StreamOutcome, StreamReport, Streamer};
use super::trajectory_file::StreamTrajectory;
use crate::robot::Robot;

/// The planner's forward kinematics as the simulator's TCP model: pose from
/// FK, twist from the geometric Jacobian times the joint velocities.
#[derive(Clone, Debug)]
pub struct RobotTcp(pub Robot);

impl TcpModel for RobotTcp {
    fn tcp_state(&self, q_rad: &[f64], qd_rad_s: &[f64]) -> TcpState {
        // The cell only calls this with its own plant's (finite, 6-joint)
        // state; a malformed input yields a pose at the origin at rest.
        let pose = self
            .0
            .fk_tcp(q_rad)
            .unwrap_or_else(|_| Isometry3::identity());
        let twist = match (self.0.jacobian(q_rad), qd_rad_s.len()) {
            (Ok(j), 6) => j * Vector6::from_column_slice(qd_rad_s),
            _ => Vector6::zeros(),
        };
        TcpState {
            base_T_tool: pose,
            linear_velocity_m_s: twist.fixed_rows::<3>(0).into_owned(),
            angular_velocity_rad_s: twist.fixed_rows::<3>(3).into_owned(),
        }
    }
}

/// Where and how fast the object leaves the gripper.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ReleaseState {
    /// Position in the base frame, m.
    pub p_m: [f64; 3],
    /// Velocity in the base frame, m/s.
    pub v_m_s: [f64; 3],
}

impl From<ObjectState> for ReleaseState {
    fn from(s: ObjectState) -> Self {
        Self {
            p_m: s.p_m.into(),
            v_m_s: s.v_m_s.into(),
        }
    }
}

/// How one throw went.
#[derive(Clone, Debug, Serialize)]
pub struct ThrowOutcome {
    /// Who released: `controller` (Ballista) or `host_tolerance` (the seed's scheme).
    pub scheme: &'static str,
    /// Separation time minus the release instant scheduled on the
    /// controller (planned time plus the delay compensation), both from the
    /// executed trajectory's start, µs.
    pub release_time_error_us: f64,
    /// Planned release on the trajectory clock, µs.
    pub planned_release_path_time_us: u32,
    /// How much later than planned the release was scheduled to compensate
    /// the drives' transport delay, µs (0 for the baseline).
    pub release_delay_compensation_us: u32,
    /// Where the object separated on the trajectory clock, µs.
    pub achieved_release_path_time_us: f64,
    /// Release state the plan intended.
    pub planned_release: ReleaseState,
    /// Release state the cell produced.
    pub achieved_release: ReleaseState,
    /// The throw's target, m.
    pub target_m: [f64; 3],
    /// Where the planned release state lands, m.
    pub planned_landing_m: [f64; 3],
    /// Where the object landed, m.
    pub landing_m: [f64; 3],
    /// |landing − target|, m.
    pub landing_error_m: f64,
    /// |landing − planned landing|: the part caused by execution, m.
    pub execution_landing_error_m: f64,
    /// How the stream ended.
    pub stream_outcome: String,
    /// Largest |commanded − measured| in telemetry, rad.
    pub max_tracking_error_rad: f64,
    /// Link counters of the host.
    pub host_link: String,
    /// What the fault injection did, both directions.
    pub faults_to_controller: FaultCountersReport,
    /// What the fault injection did, controller → host.
    pub faults_to_host: FaultCountersReport,
}

/// Serializable fault counters.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct FaultCountersReport {
    /// Frames offered.
    pub frames: u64,
    /// Dropped.
    pub dropped: u64,
    /// Corrupted.
    pub corrupted: u64,
    /// Duplicated.
    pub duplicated: u64,
    /// Reordered.
    pub reordered: u64,
    /// Held by a stall.
    pub stalled: u64,
}

impl From<FaultCounters> for FaultCountersReport {
    fn from(c: FaultCounters) -> Self {
        Self {
            frames: c.frames_offered,
            dropped: c.dropped,
            corrupted: c.corrupted,
            duplicated: c.duplicated,
            reordered: c.reordered,
            stalled: c.stalled,
        }
    }
}

/// Why a throw could not be evaluated.
#[derive(Debug, Error)]
pub enum ThrowError {
    /// The trajectory has no release event.
    #[error("trajectory has no release event")]
    NoRelease,
    /// The cell could not be built or run.
    #[error("simulated cell: {0}")]
    Cell(#[from] CellError),
    /// The virtual run failed.
    #[error("virtual run: {0}")]
    Run(String),
    /// The object never separated.
    #[error("the gripper never opened ({0})")]
    NoSeparation(String),
    /// The trajectory never started.
    #[error("the trajectory never started ({0})")]
    NotStarted(String),
    /// A flight could not be computed.
    #[error("flight: {0}")]
    Flight(String),
}

/// Everything a throw trial needs.
#[derive(Clone, Debug)]
pub struct ThrowTrial {
    /// The arm (FK for the TCP model and the planned release).
    pub robot: Robot,
    /// The trajectory with its release event.
    pub trajectory: StreamTrajectory,
    /// Planned joint velocities at release, rad/s.
    pub release_qd_rad_s: Vec<f64>,
    /// The target, m (defaults to the planned landing when unknown).
    pub target_m: Option<Vector3<f64>>,
    /// The cell.
    pub cell: CellConfig,
    /// The link's faults.
    pub faults: FaultConfig,
    /// The host's clock and loop.
    pub host: HostModel,
    /// Streaming parameters (the release strategy included).
    pub options: StreamOptions,
    /// Seed of the link faults and host nonce.
    pub seed: u64,
    /// The release is scheduled this much later on the trajectory clock
    /// than planned, µs: the drives' known transport delay, so the object
    /// separates when the arm (not the command) is at the release state.
    pub release_delay_compensation_us: u32,
}

/// A throw's outcome with the raw material for plots.
pub struct ThrowRun {
    /// The figures.
    pub outcome: ThrowOutcome,
    /// The streamer's report.
    pub report: StreamReport,
    /// Recorded servo ticks.
    pub records: Vec<TickRecord>,
    /// Separation details.
    pub separation: Separation,
    /// The achieved flight.
    pub landing: Landing,
    /// The planned flight.
    pub planned_flight: Landing,
    /// Controller time of the trajectory start, µs.
    pub start_controller_us: u64,
}

/// The executor's limits as the controller advertises them, from a planner
/// robot (the tighter of the two applies).
pub fn wire_limits(robot: &Robot, controller: &[JointLimit]) -> Vec<JointLimit> {
    controller
        .iter()
        .enumerate()
        .map(|(j, c)| JointLimit {
            position_min_rad: c.position_min_rad.max(robot.limits.lower_rad[j] as f32),
            position_max_rad: c.position_max_rad.min(robot.limits.upper_rad[j] as f32),
            velocity_max_rad_s: c.velocity_max_rad_s.min(robot.limits.vel_rad_s[j] as f32),
            acceleration_max_rad_s2: c
                .acceleration_max_rad_s2
                .min(robot.limits.acc_rad_s2[j] as f32),
            jerk_max_rad_s3: c.jerk_max_rad_s3.min(robot.limits.jerk_rad_s3[j] as f32),
        })
        .collect()
}

impl ThrowTrial {
    /// Planned release state and flight.
    pub fn planned(&self) -> Result<(ObjectState, Landing), ThrowError> {
        let r = self
            .trajectory
            .release
            .as_ref()
            .ok_or(ThrowError::NoRelease)?;
        let q: Vec<f64> = r.q_rad.iter().map(|&x| f64::from(x)).collect();
        let tcp = RobotTcp(self.robot.clone()).tcp_state(&q, &self.release_qd_rad_s);
        let s = separation_state(&self.cell.object, &tcp);
        let l = fly(&self.cell.object, s, self.cell.landing_plane_z_m, 0.01)
            .map_err(|e| ThrowError::Flight(e.to_string()))?;
        Ok((s, l))
    }

    fn new_cell(&self) -> Result<SimulatedCell<RobotTcp>, ThrowError> {
        let q0: Vec<f64> = self.trajectory.knots[0]
            .q_rad
            .iter()
            .map(|&x| f64::from(x))
            .collect();
        Ok(SimulatedCell::new(
            self.cell.clone(),
            &q0,
            RobotTcp(self.robot.clone()),
            1_000_000,
        )?)
    }

    /// The trajectory as streamed: the release shifted by the compensation.
    pub fn streamed_trajectory(&self) -> StreamTrajectory {
        let mut t = self.trajectory.clone();
        if let Some(r) = t.release.as_mut() {
            r.t_us = r.t_us.saturating_add(self.release_delay_compensation_us);
        }
        t
    }

    fn streamer(&self) -> Streamer {
        Streamer::new(
            self.streamed_trajectory(),
            self.options.clone(),
            self.seed as u32 ^ 0x5EED,
        )
    }

    /// Streams and executes the throw in virtual time and judges it.
    pub fn run(&self) -> Result<ThrowRun, ThrowError> {
        self.run_observed(&mut ())
    }

    /// Runs the throw in virtual time without judging it (faults may stop
    /// it before the release), keeping the simulation `settle_us` after the
    /// host finished or died.
    pub fn run_raw(&self, settle_us: u64) -> Result<super::sim::VirtualRun<RobotTcp>, ThrowError> {
        let link = MemoryDuplex::new(self.faults.clone(), self.seed);
        let limit_us = 1_000_000 + u64::from(self.trajectory.duration_us()) + 30_000_000;
        run_virtual(
            self.new_cell()?,
            self.streamer(),
            link,
            self.host,
            settle_us,
            limit_us,
        )
        .map_err(ThrowError::Run)
    }

    /// [`ThrowTrial::run`], replaying the stream's events (with host times)
    /// into `observer` afterwards.
    pub fn run_observed(
        &self,
        observer: &mut dyn super::client::StreamObserver,
    ) -> Result<ThrowRun, ThrowError> {
        let link = MemoryDuplex::new(self.faults.clone(), self.seed);
        let limit_us = 1_000_000 + u64::from(self.trajectory.duration_us()) + 30_000_000;
        let run = run_virtual(
            self.new_cell()?,
            self.streamer(),
            link,
            self.host,
            200_000,
            limit_us,
        )
        .map_err(ThrowError::Run)?;
        let status = super::streamer::StreamStatus::default();
        for (c_us, e) in &run.events {
            observer.on_event(self.host.host_us(*c_us), e, &status);
        }
        self.judge(
            run.report,
            &run.cell,
            (
                run.link.to_controller.counters().into(),
                run.link.to_host.counters().into(),
            ),
        )
    }

    /// Streams the throw in real time to a simulated controller on a PTY
    /// (opened with tokio-serial like a USB port) and judges it.
    /// `observer` sees the stream (log, progress bar).
    pub fn run_over_pty(
        &self,
        observer: &mut dyn super::client::StreamObserver,
    ) -> Result<ThrowRun, ThrowError> {
        use std::sync::atomic::{AtomicBool, Ordering};
        use std::sync::Arc;
        let port =
            ballista_hil::link::PtyPort::open().map_err(|e| ThrowError::Run(e.to_string()))?;
        let path = port.slave_path().display().to_string();
        let cell = self.new_cell()?;
        let stop = Arc::new(AtomicBool::new(false));
        let stop_flag = stop.clone();
        let controller = std::thread::spawn(move || {
            let (mut cell, mut port) = (cell, port);
            let r = ballista_hil::serve::serve(&mut cell, &mut port, &stop_flag, None);
            (cell, r.map(|_| ()).map_err(|e| e.to_string()))
        });
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(|e| ThrowError::Run(e.to_string()))?;
        let mut streamer = self.streamer();
        let streamed = runtime.block_on(async {
            let serial = super::client::open_serial(&path, 115_200)?;
            let report =
                super::client::run(serial, &mut streamer, std::future::pending(), observer).await;
            // Let the last frames drain before the controller thread stops.
            tokio::time::sleep(std::time::Duration::from_millis(100)).await;
            Ok::<_, tokio_serial::Error>(report)
        });
        stop.store(true, Ordering::Relaxed);
        let (cell, served) = controller
            .join()
            .map_err(|_| ThrowError::Run("simulated controller thread panicked".into()))?;
        served.map_err(ThrowError::Run)?;
        let report = streamed.map_err(|e| ThrowError::Run(format!("open {path}: {e}")))?;
        self.judge(report, &cell, Default::default())
    }

    fn judge(
        &self,
        report: StreamReport,
        cell: &SimulatedCell<RobotTcp>,
        faults: (FaultCountersReport, FaultCountersReport),
    ) -> Result<ThrowRun, ThrowError> {
        let release = self
            .trajectory
            .release
            .clone()
            .ok_or(ThrowError::NoRelease)?;
        let (planned_state, planned_flight) = self.planned()?;
        let target = self.target_m.unwrap_or(planned_flight.p_m);
        // What a failed run needs to be diagnosed: how far the stream got.
        let outcome_text = format!(
            "{:?}; {} of {} knots sent, min lead {:?} µs, srtt {:?} µs, {:?}",
            report.outcome,
            report.knots_sent,
            self.trajectory.knots.len(),
            report.min_lead_us,
            report.srtt_us,
            report.link
        );
        let start = report
            .events
            .iter()
            .find_map(|e| match e {
                Event::TrajectoryStarted {
                    controller_time_us, ..
                } => Some(*controller_time_us),
                _ => None,
            })
            .ok_or_else(|| ThrowError::NotStarted(outcome_text.clone()))?;
        let sep = cell
            .separation()
            .cloned()
            .ok_or_else(|| ThrowError::NoSeparation(outcome_text.clone()))?;
        let landing = match cell.landing() {
            Some(Ok(l)) => l,
            Some(Err(e)) => return Err(ThrowError::Flight(e.to_string())),
            None => return Err(ThrowError::NoSeparation(outcome_text)),
        };
        let achieved_path_us = sep.t_us as f64 - start as f64;
        let scheduled_us = f64::from(release.t_us) + f64::from(self.release_delay_compensation_us);
        let scheme = match self.options.release {
            ReleaseStrategy::Controller => "controller",
            ReleaseStrategy::HostTolerance { .. } => "host_tolerance",
        };
        let outcome = ThrowOutcome {
            scheme,
            release_time_error_us: achieved_path_us - scheduled_us,
            planned_release_path_time_us: release.t_us,
            release_delay_compensation_us: self.release_delay_compensation_us,
            achieved_release_path_time_us: achieved_path_us,
            planned_release: planned_state.into(),
            achieved_release: sep.object.into(),
            target_m: target.into(),
            planned_landing_m: planned_flight.p_m.into(),
            landing_m: landing.p_m.into(),
            landing_error_m: (landing.p_m - target).norm(),
            execution_landing_error_m: (landing.p_m - planned_flight.p_m).norm(),
            stream_outcome: match &report.outcome {
                Some(StreamOutcome::Completed) => "completed".into(),
                other => format!("{other:?}"),
            },
            max_tracking_error_rad: report.max_tracking_error_rad,
            host_link: report.link.to_string(),
            faults_to_controller: faults.0,
            faults_to_host: faults.1,
        };
        Ok(ThrowRun {
            outcome,
            report,
            records: cell.records().to_vec(),
            separation: sep,
            landing,
            planned_flight,
            start_controller_us: start,
        })
    }
}
