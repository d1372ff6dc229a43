//! `ballista demo`: see a bin of bottles with the simulated depth camera,
//! estimate a grasp, plan the pick and a throw from where it ends, stream
//! both as one trajectory to the simulated controller, execute, release,
//! fly, land — once with Ballista's controller-timed release and once with
//! the seed's scheme (host decides from 125 Hz feedback within 0.05 rad,
//! gripper command sent back over the link) on the same trajectory and
//! plant — and report both. Without the camera step ([`DemoSettings::pick`]
//! `None`) the throw starts at [`DemoSettings::start_q_rad`].

use std::path::Path;

use ballista_hil::cell::CellConfig;
use ballista_hil::link::FaultConfig;
use nalgebra::{Point3, Vector3};
use serde::Serialize;
use thiserror::Error;

use super::client::StreamObserver;
use super::pick::{chain, plan_pick, PickCell, PickError, PickPlan, PickReport};
use super::sim::HostModel;
use super::streamer::{ReleaseStrategy, StreamOptions};
use super::throw_trial::{wire_limits, RobotTcp, ThrowError, ThrowOutcome, ThrowRun, ThrowTrial};
use super::trajectory_file::{ModeRecord, TrajectoryFileError, TrajectoryRecord};
use crate::robot::{Robot, UrModel};
use crate::throw::{plan_throw, Flight, ThrowPlan, ThrowSettings};

/// Release tolerance of the seed's scheme, rad.
pub const BASELINE_TOLERANCE_RAD: f64 = 0.05;

/// What the demo does.
#[derive(Clone, Debug)]
pub struct DemoSettings {
    /// Seed of sensor noise, gripper jitter and link.
    pub seed: u64,
    /// Throw target in the base frame, m.
    pub target_m: [f64; 3],
    /// Start configuration, rad.
    pub start_q_rad: [f64; 6],
    /// Stream over a PTY in real time (`true`) or in virtual time.
    pub over_pty: bool,
    /// The simulated cell.
    pub cell: CellConfig,
    /// The camera and pick before the throw; `None` throws from
    /// `start_q_rad` with the bottle already held.
    pub pick: Option<PickCell>,
}

impl DemoSettings {
    /// The README's demo: a UR5e-like cell with its default noise and
    /// jitter, a bottle thrown from the planner's home pose to (0.9, 0.3) m
    /// on the base plane, over a PTY.
    pub fn default_with_seed(seed: u64) -> Self {
        Self {
            seed,
            target_m: [0.9, 0.3, 0.0],
            start_q_rad: [0.0, -1.57, 1.57, -1.57, -1.57, 0.0],
            over_pty: true,
            cell: CellConfig::ur5e(seed),
            pick: None,
        }
    }

    /// The README's demo with its camera step: the bottle is first found in
    /// [`PickCell::demo`]'s bin and picked; the throw starts at the lift.
    pub fn with_camera(seed: u64) -> Self {
        Self {
            pick: Some(PickCell::demo()),
            ..Self::default_with_seed(seed)
        }
    }
}

/// Why the demo failed.
#[derive(Debug, Error)]
pub enum DemoError {
    /// The camera step or the pick failed.
    #[error("camera and pick: {0}")]
    Pick(#[from] PickError),
    /// The planner found no throw.
    #[error("throw planning: {0}")]
    Plan(#[from] crate::throw::ThrowError),
    /// The plan did not convert to a stream.
    #[error("trajectory: {0}")]
    Trajectory(#[from] TrajectoryFileError),
    /// A run failed.
    #[error("{scheme}: {source}")]
    Run {
        /// Which scheme.
        scheme: &'static str,
        /// Why.
        source: ThrowError,
    },
}

/// `report.json`.
#[derive(Clone, Debug, Serialize)]
pub struct DemoReport {
    /// Seed of the run.
    pub seed: u64,
    /// How the trajectory reached the controller (`pty` or `virtual`).
    pub link: &'static str,
    /// The camera step and the pick, when the demo had one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pick: Option<PickReport>,
    /// Planner's own landing prediction for its release state, m.
    pub planner_predicted_landing_m: [f64; 3],
    /// Ballista's scheme: controller-timed release, gripper latency as lead.
    #[serde(flatten)]
    pub ours: ThrowOutcome,
    /// The seed's scheme on the same trajectory and plant.
    pub baseline: ThrowOutcome,
    /// baseline landing error / ours.
    pub baseline_to_ours_landing_error_ratio: f64,
}

/// The arm the demo plans for: a UR5e whose limits are the tighter of the
/// planner's and the controller's.
pub fn demo_robot(cell: &CellConfig) -> Robot {
    let mut robot = UrModel::Ur5e.robot();
    for (j, l) in wire_limits(&robot, &cell.controller.limits)
        .iter()
        .enumerate()
    {
        robot.limits.lower_rad[j] = f64::from(l.position_min_rad);
        robot.limits.upper_rad[j] = f64::from(l.position_max_rad);
        robot.limits.vel_rad_s[j] = f64::from(l.velocity_max_rad_s);
        robot.limits.acc_rad_s2[j] = f64::from(l.acceleration_max_rad_s2);
        robot.limits.jerk_rad_s3[j] = f64::from(l.jerk_max_rad_s3);
    }
    robot
}

/// Plans the demo throw from `settings.start_q_rad` with the planner, with
/// the simulator's drag and the gripper's mean latency as the release lead.
pub fn plan_demo_throw(settings: &DemoSettings) -> Result<(Robot, ThrowPlan), DemoError> {
    let robot = demo_robot(&settings.cell);
    let plan = plan_throw_from(settings, &robot, &settings.start_q_rad)?;
    Ok((robot, plan))
}

/// Plans the whole demo: with a camera step, the pick from
/// `settings.start_q_rad` and the throw from its lift, chained into one
/// trajectory (the plan's times and release are on its clock); without,
/// [`plan_demo_throw`].
pub fn plan_demo(
    settings: &DemoSettings,
) -> Result<(Robot, ThrowPlan, Option<PickPlan>), DemoError> {
    let Some(cell) = &settings.pick else {
        let (robot, plan) = plan_demo_throw(settings)?;
        return Ok((robot, plan, None));
    };
    // The pick and the throw hold the bottle at the suction cup.
    let robot = demo_robot(&settings.cell).with_tool(cell.flange_T_tcp);
    let rate_hz = ThrowSettings::default().knot_rate_hz;
    let pick = plan_pick(&robot, cell, &settings.start_q_rad, rate_hz, settings.seed)?;
    let mut plan = plan_throw_from(settings, &robot, &pick.q_lift_rad)?;
    let offset_s = pick.trajectory.duration_s;
    plan.trajectory = chain(&pick.trajectory, &plan.trajectory);
    for t in &mut plan.phases_s {
        *t += offset_s;
    }
    Ok((robot, plan, Some(pick)))
}

fn plan_throw_from(
    settings: &DemoSettings,
    robot: &Robot,
    start_q_rad: &[f64],
) -> Result<ThrowPlan, DemoError> {
    let throw = ThrowSettings {
        flight: Flight {
            g_m_s2: ballista_hil::object::GRAVITY_M_S2,
            drag_per_m: settings.cell.object.drag_per_m(),
        },
        lead_s: settings.cell.gripper.open_latency_us as f64 * 1e-6,
        tolerance_rad: BASELINE_TOLERANCE_RAD,
        ..ThrowSettings::default()
    };
    let t = settings.target_m;
    Ok(plan_throw(
        robot,
        start_q_rad,
        &Point3::new(t[0], t[1], t[2]),
        &throw,
    )?)
}

/// The two trials (ours, baseline) for a plan.
pub fn trials(
    settings: &DemoSettings,
    robot: &Robot,
    plan: &ThrowPlan,
) -> Result<[ThrowTrial; 2], DemoError> {
    let lead_s = settings.cell.gripper.open_latency_us as f64 * 1e-6;
    let record = TrajectoryRecord::from_plan(
        &plan.trajectory,
        BASELINE_TOLERANCE_RAD,
        lead_s,
        ModeRecord::Timed,
    );
    let trajectory = record.to_stream()?;
    let qd = plan.release_state.qd_rad_s.to_vec();
    let mk = |release| ThrowTrial {
        robot: robot.clone(),
        trajectory: trajectory.clone(),
        release_qd_rad_s: qd.clone(),
        target_m: Some(Vector3::from(settings.target_m)),
        cell: settings.cell.clone(),
        faults: FaultConfig::clean(200),
        host: HostModel::default(),
        options: StreamOptions {
            release,
            // The host OS is not real-time: over a PTY on a busy machine a
            // 200 ms silence can happen without a fault.
            watchdog_ms: if settings.over_pty { 1_000 } else { 200 },
            ..StreamOptions::default()
        },
        seed: settings.seed,
        release_delay_compensation_us: 0,
    };
    let ours = ThrowTrial {
        // The drives act on a setpoint one transport delay after the
        // executor issues it and hold it for a servo period (on average half
        // a period late): known, constant latencies like the gripper's.
        release_delay_compensation_us: (settings.cell.plant.transport_delay_us
            + u64::from(settings.cell.controller.servo_period_us) / 2)
            as u32,
        ..mk(ReleaseStrategy::Controller)
    };
    Ok([
        ours,
        mk(ReleaseStrategy::HostTolerance {
            tolerance_rad: BASELINE_TOLERANCE_RAD,
        }),
    ])
}

/// Everything the demo produced.
pub struct DemoRun {
    /// The arm.
    pub robot: Robot,
    /// The plan.
    pub plan: ThrowPlan,
    /// The camera step and the pick, when the demo had one.
    pub pick: Option<PickPlan>,
    /// Ballista's run.
    pub ours: ThrowRun,
    /// The seed's scheme.
    pub baseline: ThrowRun,
    /// The report.
    pub report: DemoReport,
}

/// Plans and runs both schemes.
pub fn run_demo(
    settings: &DemoSettings,
    observer: &mut dyn StreamObserver,
) -> Result<DemoRun, DemoError> {
    let (robot, plan, pick) = plan_demo(settings)?;
    let [ours_trial, baseline_trial] = trials(settings, &robot, &plan)?;
    let mut go = |trial: &ThrowTrial, scheme| {
        if settings.over_pty {
            trial.run_over_pty(observer)
        } else {
            trial.run_observed(observer)
        }
        .map_err(|source| DemoError::Run { scheme, source })
    };
    let ours = go(&ours_trial, "Ballista")?;
    let baseline = go(&baseline_trial, "baseline")?;
    let report = DemoReport {
        seed: settings.seed,
        link: if settings.over_pty { "pty" } else { "virtual" },
        pick: pick.as_ref().map(|p| p.report.clone()),
        planner_predicted_landing_m: plan.predicted_landing_m,
        ours: ours.outcome.clone(),
        baseline: baseline.outcome.clone(),
        baseline_to_ours_landing_error_ratio: baseline.outcome.landing_error_m
            / ours.outcome.landing_error_m.max(1e-9),
    };
    Ok(DemoRun {
        robot,
        plan,
        pick,
        ours,
        baseline,
        report,
    })
}

/// Writes `report.json` and the plots into `dir`.
pub fn write_outputs(dir: &Path, run: &DemoRun) -> anyhow::Result<Vec<std::path::PathBuf>> {
    std::fs::create_dir_all(dir)?;
    let mut files = Vec::new();
    let report = dir.join("report.json");
    std::fs::write(&report, serde_json::to_string_pretty(&run.report)?)?;
    files.push(report);
    let traj = dir.join("trajectory.json");
    std::fs::write(&traj, serde_json::to_string_pretty(&run.plan.trajectory)?)?;
    files.push(traj);
    if let Some(pick) = &run.pick {
        // The camera's depth image in 0.1 mm units, as the BOP scenes.
        let depth = dir.join("camera_depth.png");
        pick.sighting.view.depth.write_png(&depth, 0.1)?;
        files.push(depth);
    }
    let tcp = RobotTcp(run.robot.clone());
    let q = dir.join("joint_positions.svg");
    super::plots::joints(&q, &run.plan.trajectory, &run.ours, false)?;
    files.push(q);
    let qd = dir.join("joint_velocities.svg");
    super::plots::joints(&qd, &run.plan.trajectory, &run.ours, true)?;
    files.push(qd);
    let side = dir.join("tcp_path_and_flight.svg");
    super::plots::tcp_and_landing(&side, &tcp, &run.plan.trajectory, &run.ours, &run.baseline)?;
    files.push(side);
    let top = dir.join("landing_vs_target.svg");
    super::plots::landing_top_view(&top, &run.ours, &run.baseline)?;
    files.push(top);
    Ok(files)
}
