//! Motion-planning subcommands of the `ballista` binary: `fk`, `ik`, `move`,
//! `throw` and `plan`. File formats are documented in docs/formats.md.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

use crate::kinematics::{check_joints, NumericIk};
use crate::moves::JointMove;
use crate::path::spline::{JointSpline, SplineKind};
use crate::robot::{tool_from_xyz_rpy, Joints, Robot, UrModel, DOF};
use crate::throw::{
    parse_throw_csv, plan_csv_throw, plan_throw, CsvThrowSettings, Flight, ThrowSettings,
};
use crate::timing::{solve_within_limits_at_knots, TcpSpeedLimit, Toppra};
use crate::trajectory::{verify_limits, LimitUsage, Motion, Trajectory};

/// Which robot to plan for.
#[derive(Args, Debug, Clone)]
pub struct RobotArgs {
    /// UR preset: ur3, ur5, ur10, ur3e, ur5e, ur10e, ur16e.
    #[arg(long)]
    pub robot: Option<String>,
    /// A URDF file instead of a preset (6 revolute joints base → tip).
    #[arg(long, conflicts_with = "robot")]
    pub urdf: Option<PathBuf>,
    /// Base link of the URDF chain.
    #[arg(long, default_value = "base_link")]
    pub base_link: String,
    /// Tip link of the URDF chain.
    #[arg(long, default_value = "tool0")]
    pub tip_link: String,
    /// Tool (TCP) relative to the flange: x,y,z in m and roll,pitch,yaw in rad.
    #[arg(long, value_name = "X,Y,Z,R,P,Y")]
    pub tool: Option<String>,
}

impl RobotArgs {
    fn load(&self) -> Result<Robot> {
        let robot = match (&self.robot, &self.urdf) {
            (Some(name), _) => UrModel::from_name(name)
                .with_context(|| {
                    format!(
                        "unknown robot `{name}` (known: {})",
                        UrModel::ALL.map(|m| m.name()).join(", ")
                    )
                })?
                .robot(),
            (None, Some(path)) => {
                crate::urdf::load_urdf_file(path, &self.base_link, &self.tip_link)
                    .with_context(|| format!("loading {}", path.display()))?
            }
            (None, None) => bail!("give --robot NAME or --urdf FILE"),
        };
        match &self.tool {
            None => Ok(robot),
            Some(t) => {
                let v = parse_list(t, 6, "--tool")?;
                // A tool is centimetres to a metre or two long: far beyond
                // that the forward kinematics lose all precision.
                if let Some(x) = v[..3].iter().find(|x| x.abs() > 10.0) {
                    bail!("--tool: offset {x:?} m is beyond ±10 m");
                }
                Ok(robot.with_tool(tool_from_xyz_rpy([v[0], v[1], v[2]], [v[3], v[4], v[5]])))
            }
        }
    }

    fn load_optional(&self) -> Result<Option<Robot>> {
        if self.robot.is_none() && self.urdf.is_none() {
            Ok(None)
        } else {
            self.load().map(Some)
        }
    }
}

/// Subcommands contributed to the `ballista` binary.
#[derive(Subcommand, Debug)]
pub enum MotionCommand {
    /// Forward kinematics: prints `base_T_flange` (and `base_T_tcp`) as JSON.
    Fk {
        /// Robot selection.
        #[command(flatten)]
        robot: Box<RobotArgs>,
        /// Joint positions in rad: q1,…,q6.
        #[arg(long, allow_hyphen_values = true)]
        q: String,
    },
    /// Inverse kinematics of a TCP pose: every closed-form solution, and the
    /// one nearest to --seed.
    Ik {
        /// Robot selection.
        #[command(flatten)]
        robot: Box<RobotArgs>,
        /// TCP pose in the base frame: x,y,z (m), qx,qy,qz,qw.
        #[arg(long, allow_hyphen_values = true, value_name = "X,Y,Z,QX,QY,QZ,QW")]
        pose: String,
        /// Seed for the nearest solution (required for URDF chains).
        #[arg(long, allow_hyphen_values = true)]
        seed: Option<String>,
    },
    /// Jerk-limited point-to-point joint move (Ruckig), written as TRAJ.json.
    Move {
        /// Robot selection.
        #[command(flatten)]
        robot: Box<RobotArgs>,
        /// Start joint positions in rad.
        #[arg(long, allow_hyphen_values = true)]
        from: String,
        /// Target joint positions in rad.
        #[arg(long, allow_hyphen_values = true, conflicts_with = "to_pose")]
        to: Option<String>,
        /// Target TCP pose instead: x,y,z,qx,qy,qz,qw (IK nearest to --from).
        #[arg(long, allow_hyphen_values = true)]
        to_pose: Option<String>,
        /// Approach: stop this far back along the tool z axis from --to-pose, m.
        #[arg(long, requires = "to_pose")]
        standoff_m: Option<f64>,
        /// Knot rate in Hz.
        #[arg(long, default_value_t = 500.0)]
        knot_rate_hz: f64,
        /// Output file (stdout when absent).
        #[arg(short, long)]
        output: Option<PathBuf>,
    },
    /// Plan a throw to a landing point, or execute a learned Cartesian throw
    /// from CSV; writes the trajectory with its release event.
    Throw {
        /// Robot selection.
        #[command(flatten)]
        robot: Box<RobotArgs>,
        /// Landing point in the base frame: x,y,z in m.
        #[arg(long, allow_hyphen_values = true, conflicts_with = "csv")]
        target: Option<String>,
        /// Learned throw: CSV time_s,x,y,z,qx,qy,qz,qw,release.
        #[arg(long)]
        csv: Option<PathBuf>,
        /// Start configuration (rest) in rad. With --csv it seeds the IK of
        /// the first row, where the trajectory starts (move the arm there
        /// first).
        #[arg(
            long,
            allow_hyphen_values = true,
            default_value = "0,-1.57,1.57,-1.57,-1.57,0"
        )]
        from: String,
        /// Gripper actuation latency in s.
        #[arg(long, default_value_t = 0.03)]
        latency_s: f64,
        /// Quadratic drag coefficient k in 1/m (a = g − k|v|v).
        #[arg(long, default_value_t = 0.0)]
        drag_per_m: f64,
        /// Landing plane height for --csv throws, m (default 0; with --target, the target's z is the plane).
        #[arg(long, allow_hyphen_values = true, requires = "csv")]
        ground_z_m: Option<f64>,
        /// Knot rate in Hz.
        #[arg(long, default_value_t = 500.0)]
        knot_rate_hz: f64,
        /// Output file (stdout when absent).
        #[arg(short, long)]
        output: Option<PathBuf>,
    },
    /// Time-optimal parametrization (TOPP-RA) of a joint path from PATH.json.
    Plan {
        /// PATH.json: waypoints, optional s, spline kind, limits.
        path: PathBuf,
        /// Robot selection.
        #[command(flatten)]
        robot: Box<RobotArgs>,
        /// TOPP-RA gridpoints.
        #[arg(long, default_value_t = 1000)]
        gridpoints: usize,
        /// Knot rate in Hz.
        #[arg(long, default_value_t = 500.0)]
        knot_rate_hz: f64,
        /// Stretch to this total duration in s (must be ≥ the optimum).
        #[arg(long)]
        duration_s: Option<f64>,
        /// TCP speed limit in m/s (needs --robot or --urdf).
        #[arg(long)]
        tcp_speed_m_s: Option<f64>,
        /// Path velocity ṡ at the start (path units per second).
        #[arg(long, default_value_t = 0.0)]
        sd_start: f64,
        /// Path velocity ṡ at the end.
        #[arg(long, default_value_t = 0.0)]
        sd_end: f64,
        /// Output file (stdout when absent).
        #[arg(short, long)]
        output: Option<PathBuf>,
    },
}

/// PATH.json, the input of `ballista plan`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PathFile {
    /// Joint waypoints in rad.
    pub waypoints: Vec<Vec<f64>>,
    /// Path parameter per waypoint (default: cumulative chord length).
    #[serde(default)]
    pub s: Option<Vec<f64>>,
    /// `clamped-cubic` (default) or `linear`.
    #[serde(default)]
    pub spline: SplineKind,
    /// Per-joint speed limits in rad/s (default: the robot's).
    #[serde(default)]
    pub vel_limits_rad_s: Option<Vec<f64>>,
    /// Per-joint acceleration limits in rad/s² (default: the robot's).
    #[serde(default)]
    pub acc_limits_rad_s2: Option<Vec<f64>>,
}

/// TRAJ.json as written by `ballista plan`.
#[derive(Debug, Serialize)]
struct PlanOutput {
    #[serde(flatten)]
    trajectory: Trajectory,
    gridpoints: usize,
    solve_time_us: f64,
    optimal_duration_s: f64,
    limit_usage: LimitUsage,
    /// Factors on the velocity and acceleration limits after tightening.
    limit_scale: [f64; 2],
}

/// Parses `n` comma-separated finite numbers, naming `what` on error.
fn parse_list(text: &str, n: usize, what: &str) -> Result<Vec<f64>> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != n {
        bail!(
            "{what}: expected {n} comma-separated values, got {}",
            parts.len()
        );
    }
    parts
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let v: f64 = p
                .parse()
                .with_context(|| format!("{what}: value {} `{p}` is not a number", i + 1))?;
            if !v.is_finite() {
                bail!("{what}: value {} is not finite", i + 1);
            }
            Ok(v)
        })
        .collect()
}

fn parse_joints(text: &str, what: &str) -> Result<Joints> {
    let v = parse_list(text, DOF, what)?;
    Ok(check_joints(&v, DOF)?)
}

fn parse_pose(text: &str, what: &str) -> Result<Isometry3<f64>> {
    let v = parse_list(text, 7, what)?;
    if let Some(x) = v[..3].iter().find(|x| x.abs() > 100.0) {
        bail!("{what}: position {x:?} m is beyond ±100 m of the base");
    }
    let q = Quaternion::new(v[6], v[3], v[4], v[5]);
    if !(q.norm().is_finite() && q.norm() >= 1e-9) {
        bail!("{what}: quaternion norm {:?} is not a rotation", q.norm());
    }
    Ok(Isometry3::from_parts(
        Translation3::new(v[0], v[1], v[2]),
        UnitQuaternion::from_quaternion(q),
    ))
}

fn matrix_rows(t: &Isometry3<f64>) -> Vec<Vec<f64>> {
    let m = t.to_homogeneous();
    (0..4)
        .map(|r| (0..4).map(|c| m[(r, c)]).collect())
        .collect()
}

/// Writes `bytes` to `path` in full or not at all: into a hidden file
/// beside it, renamed over `path` once written and flushed, so a failed
/// write (a full disk) leaves the previous file as it was.
fn write_whole(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write;
    // Not a regular file (a device such as /dev/stdout, a pipe, a folder):
    // written as it is, never replaced.
    if std::fs::metadata(path).is_ok_and(|m| !m.is_file()) {
        return std::fs::write(path, bytes);
    }
    let name = path
        .file_name()
        .ok_or_else(|| std::io::Error::new(std::io::ErrorKind::InvalidInput, "not a file name"))?;
    let partial = path.with_file_name(format!(
        ".{}.partial-{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| {
        let mut f = std::fs::File::create(&partial)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&partial, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&partial);
    }
    result
}

fn emit<T: Serialize>(value: &T, output: Option<&Path>, summary: &str) -> Result<()> {
    match output {
        Some(path) => {
            // Files stay compact: a trajectory has thousands of knots.
            let json = serde_json::to_string(value)?;
            write_whole(path, json.as_bytes())
                .with_context(|| format!("writing {}", path.display()))?;
            println!("{summary} → {}", path.display());
        }
        None => println!("{}", serde_json::to_string_pretty(value)?),
    }
    Ok(())
}

impl MotionCommand {
    /// Runs the subcommand.
    pub fn run(self) -> anyhow::Result<()> {
        match self {
            MotionCommand::Fk { robot, q } => {
                let robot = robot.load()?;
                let q = parse_joints(&q, "--q")?;
                let l = &robot.limits;
                if let Some(j) =
                    (0..DOF).find(|&j| !(q[j] >= l.lower_rad[j] && q[j] <= l.upper_rad[j]))
                {
                    bail!(
                        "--q: joint {j} at {:?} rad is outside its limits [{}, {}]",
                        q[j],
                        l.lower_rad[j],
                        l.upper_rad[j]
                    );
                }
                let flange = robot.fk_flange(&q)?;
                let tcp = robot.fk_tcp(&q)?;
                let out = serde_json::json!({
                    "robot": robot.name,
                    "q_rad": q,
                    "base_T_flange": matrix_rows(&flange),
                    "base_T_tcp": matrix_rows(&tcp),
                    "manipulability": robot.manipulability(&q)?,
                });
                println!("{}", serde_json::to_string_pretty(&out)?);
                Ok(())
            }
            MotionCommand::Ik { robot, pose, seed } => {
                let robot = robot.load()?;
                let target = parse_pose(&pose, "--pose")?;
                let seed = seed.map(|s| parse_joints(&s, "--seed")).transpose()?;
                let solutions = if robot.ur_dh.is_some() {
                    robot.ik_all(&target)?
                } else {
                    let seed = seed.context("--seed is required for URDF chains (numeric IK)")?;
                    vec![NumericIk::default().solve(&robot, &target, &seed)?.q_rad]
                };
                let nearest = seed.map(|s| robot.ik_nearest(&target, &s)).transpose()?;
                let out = serde_json::json!({
                    "robot": robot.name,
                    "solutions": solutions,
                    "nearest": nearest,
                });
                println!("{}", serde_json::to_string_pretty(&out)?);
                Ok(())
            }
            MotionCommand::Move {
                robot,
                from,
                to,
                to_pose,
                standoff_m,
                knot_rate_hz,
                output,
            } => {
                let robot = robot.load()?;
                check_rate(knot_rate_hz)?;
                if standoff_m.is_some() && to_pose.is_none() {
                    bail!("--standoff-m applies to --to-pose only");
                }
                let from = parse_joints(&from, "--from")?;
                let m = match (to, to_pose) {
                    (Some(to), None) => {
                        JointMove::rest_to_rest(&from, &parse_joints(&to, "--to")?, &robot.limits)?
                    }
                    (None, Some(p)) => {
                        let mut pose = parse_pose(&p, "--to-pose")?;
                        if let Some(d) = standoff_m {
                            if !d.is_finite() {
                                bail!("--standoff-m must be finite");
                            }
                            pose = crate::moves::standoff_pose(&pose, d);
                        }
                        JointMove::to_pose(&robot, &from, &pose)?
                    }
                    _ => bail!("give --to Q or --to-pose POSE"),
                };
                let usage = verify_limits(&m, &robot.limits, 1000.0, 1e-6)?;
                let traj = Trajectory::from_motion(&m, knot_rate_hz);
                let out = serde_json::json!({
                    "duration_s": traj.duration_s,
                    "knots": traj.knots,
                    "limit_usage": usage,
                });
                emit(
                    &out,
                    output.as_deref(),
                    &format!("move of {:.3} s", traj.duration_s),
                )
            }
            MotionCommand::Throw {
                robot,
                target,
                csv,
                from,
                latency_s,
                drag_per_m,
                ground_z_m,
                knot_rate_hz,
                output,
            } => {
                let robot = robot.load()?;
                check_rate(knot_rate_hz)?;
                let from = parse_joints(&from, "--from")?;
                let flight = Flight {
                    drag_per_m,
                    ..Flight::default()
                };
                if let Some(z) = ground_z_m.filter(|z| !(z.is_finite() && z.abs() <= 100.0)) {
                    bail!("--ground-z-m {z:?} must be a finite height within ±100 m");
                }
                if ground_z_m.is_some() && csv.is_none() {
                    bail!(
                        "--ground-z-m applies to --csv throws only (a --target sets its own plane)"
                    );
                }
                match (target, csv) {
                    (Some(t), None) => {
                        let t = parse_list(&t, 3, "--target")?;
                        let settings = ThrowSettings {
                            flight,
                            lead_s: latency_s,
                            knot_rate_hz,
                            ..ThrowSettings::default()
                        };
                        let plan =
                            plan_throw(&robot, &from, &Point3::new(t[0], t[1], t[2]), &settings)?;
                        let summary = format!(
                            "throw of {:.3} s, release at {:.3} s, predicted landing ({:.3}, {:.3}, {:.3}) m",
                            plan.trajectory.duration_s,
                            plan.phases_s[1],
                            plan.predicted_landing_m[0],
                            plan.predicted_landing_m[1],
                            plan.predicted_landing_m[2]
                        );
                        emit(
                            &throw_json(&plan.trajectory, serde_json::to_value(&plan)?),
                            output.as_deref(),
                            &summary,
                        )
                    }
                    (None, Some(path)) => {
                        let text = std::fs::read_to_string(&path)
                            .with_context(|| format!("reading {}", path.display()))?;
                        let samples = parse_throw_csv(&text)
                            .with_context(|| format!("{}", path.display()))?;
                        let settings = CsvThrowSettings {
                            flight,
                            ground_z_m: ground_z_m.unwrap_or(0.0),
                            knot_rate_hz,
                            lead_s: latency_s,
                            ..CsvThrowSettings::default()
                        };
                        let plan = plan_csv_throw(&robot, &samples, &from, &settings)
                            .with_context(|| format!("{}", path.display()))?;
                        let summary = format!(
                            "CSV throw of {:.3} s, release at {:.3} s, predicted landing ({:.3}, {:.3}, {:.3}) m",
                            plan.trajectory.duration_s,
                            plan.trajectory.release.as_ref().map(|r| r.t_s).unwrap_or(f64::NAN),
                            plan.predicted_landing_m[0],
                            plan.predicted_landing_m[1],
                            plan.predicted_landing_m[2]
                        );
                        emit(
                            &throw_json(&plan.trajectory, serde_json::to_value(&plan)?),
                            output.as_deref(),
                            &summary,
                        )
                    }
                    _ => bail!("give --target X,Y,Z or --csv FILE"),
                }
            }
            MotionCommand::Plan {
                path,
                robot,
                gridpoints,
                knot_rate_hz,
                duration_s,
                tcp_speed_m_s,
                sd_start,
                sd_end,
                output,
            } => {
                check_rate(knot_rate_hz)?;
                if gridpoints > MAX_GRIDPOINTS {
                    bail!("--gridpoints {gridpoints} must be at most {MAX_GRIDPOINTS}");
                }
                if let Some(v) = tcp_speed_m_s.filter(|v| !(v.is_finite() && *v > 0.0)) {
                    bail!("--tcp-speed-m-s {v:?} must be a speed above 0");
                }
                if let Some(d) = duration_s {
                    if !(d.is_finite() && d > 0.0 && d <= MAX_TRAJECTORY_S) {
                        bail!(
                            "--duration-s {d:?} must be in (0, {MAX_TRAJECTORY_S:.2}] s \
                             (the wire protocol's µs clock)"
                        );
                    }
                }
                let robot = robot.load_optional()?;
                let text = std::fs::read_to_string(&path)
                    .with_context(|| format!("reading {}", path.display()))?;
                let file: PathFile = serde_json::from_str(&text)
                    .with_context(|| format!("parsing {}", path.display()))?;
                for (i, w) in file.waypoints.iter().enumerate() {
                    if w.len() != DOF {
                        bail!(
                            "{}: waypoint {i} has {} joint values, expected {DOF}",
                            path.display(),
                            w.len()
                        );
                    }
                }
                // The file may tighten the robot's limits, never widen them.
                if let Some(r) = &robot {
                    for (name, given, robot_limit, unit) in [
                        (
                            "vel_limits_rad_s",
                            &file.vel_limits_rad_s,
                            &r.limits.vel_rad_s,
                            "rad/s",
                        ),
                        (
                            "acc_limits_rad_s2",
                            &file.acc_limits_rad_s2,
                            &r.limits.acc_rad_s2,
                            "rad/s²",
                        ),
                    ] {
                        let Some(given) = given else { continue };
                        if let Some((j, (g, l))) = given
                            .iter()
                            .zip(robot_limit)
                            .enumerate()
                            .find(|(_, (g, l))| *g > *l)
                        {
                            bail!(
                                "{}: {name}[{j}] = {g} {unit} is above the robot's limit {l} {unit} \
                                 (a path may only tighten them)",
                                path.display()
                            );
                        }
                    }
                }
                let vel = file
                    .vel_limits_rad_s
                    .or_else(|| robot.as_ref().map(|r| r.limits.vel_rad_s.clone()))
                    .context("vel_limits_rad_s missing: give it in PATH.json or pass --robot")?;
                let acc = file
                    .acc_limits_rad_s2
                    .or_else(|| robot.as_ref().map(|r| r.limits.acc_rad_s2.clone()))
                    .context("acc_limits_rad_s2 missing: give it in PATH.json or pass --robot")?;
                // The path parameter's scale is the file's choice and does
                // not change the geometric path or its time-optimal timing;
                // the solver's thresholds (a path standing still, a ṡ
                // ceiling) are set for s of the order of the joint-space
                // length, so `s` is rescaled to that (and the path
                // velocities at start and end with it).
                let (s_param, s_scale) = normalized_s(&file.waypoints, file.s.as_deref());
                let (sd_start, sd_end) = (sd_start * s_scale, sd_end * s_scale);
                let spline = JointSpline::new(&file.waypoints, s_param.as_deref(), file.spline)
                    .with_context(|| format!("{}", path.display()))?;
                let tcp_speed = match tcp_speed_m_s {
                    None => None,
                    Some(v) => Some(TcpSpeedLimit {
                        robot: robot
                            .as_ref()
                            .context("--tcp-speed-m-s needs --robot or --urdf")?,
                        max_speed_m_s: v,
                    }),
                };
                let mut limits = robot.as_ref().map(|r| r.limits.clone()).unwrap_or_else(|| {
                    crate::robot::JointLimits {
                        lower_rad: vec![f64::NEG_INFINITY; DOF],
                        upper_rad: vec![f64::INFINITY; DOF],
                        vel_rad_s: vel.clone(),
                        acc_rad_s2: acc.clone(),
                        jerk_rad_s3: vec![f64::INFINITY; DOF],
                    }
                });
                limits.vel_rad_s = vel.clone();
                limits.acc_rad_s2 = acc.clone();
                let problem = Toppra {
                    path: &spline,
                    vel_limits_rad_s: &vel,
                    acc_limits_rad_s2: &acc,
                    tcp_speed,
                    gridpoints,
                    sd_start,
                    sd_end,
                };
                // A plan the wire cannot carry is refused before its dense
                // check (a 1 kHz resampling of hours).
                let raw_s = problem
                    .solve()
                    .with_context(|| format!("planning {}", path.display()))?
                    .parametrization
                    .duration_s();
                let too_long = |d: f64| {
                    anyhow::anyhow!(
                        "{}: the plan lasts {d:.2} s, beyond the {MAX_TRAJECTORY_S:.2} s the \
                         wire protocol's µs clock carries",
                        path.display()
                    )
                };
                if raw_s > MAX_TRAJECTORY_S {
                    return Err(too_long(raw_s));
                }
                // The raw optimum may overshoot between gridpoints; tighten
                // until the dense 1 kHz check passes (within 1e-6).
                let verified = solve_within_limits_at_knots(
                    &problem,
                    &limits,
                    1000.0,
                    Some(knot_rate_hz),
                    1e-6,
                )
                .with_context(|| format!("planning {}", path.display()))?;
                let solution = verified.solution;
                let optimal_duration_s = solution.parametrization.duration_s();
                let motion = match duration_s {
                    Some(d) => solution
                        .parametrization
                        .stretched_to(d)
                        .with_context(|| format!("planning {}", path.display()))?,
                    None => solution.parametrization.clone(),
                };
                if motion.duration_s() > MAX_TRAJECTORY_S {
                    return Err(too_long(motion.duration_s()));
                }
                let limit_usage = verify_limits(&motion, &limits, 1000.0, 1e-6)
                    .context("dense 1 kHz limit check")?;
                let out = PlanOutput {
                    trajectory: Trajectory::from_motion(&motion, knot_rate_hz),
                    gridpoints: motion.gridpoints().len(),
                    solve_time_us: solution.solve_time_us,
                    optimal_duration_s,
                    limit_usage,
                    limit_scale: [verified.velocity_scale, verified.acceleration_scale],
                };
                let summary = format!(
                    "{:.4} s over {} gridpoints, TOPP-RA solve {:.0} µs",
                    out.trajectory.duration_s, out.gridpoints, out.solve_time_us
                );
                emit(&out, output.as_deref(), &summary)
            }
        }
    }
}

/// Fastest knot rate the planners write, Hz (the controller's servo rate is 1 kHz).
const MAX_KNOT_RATE_HZ: f64 = 10_000.0;
/// Most TOPP-RA gridpoints `plan` accepts.
const MAX_GRIDPOINTS: usize = 100_000;
/// Longest trajectory the wire protocol carries, s (u32 µs).
const MAX_TRAJECTORY_S: f64 = u32::MAX as f64 * 1e-6;

/// `s` moved to start at 0 and scaled so it spans the waypoints'
/// joint-space chord length (1 when they all coincide), with the scale
/// factor; `None` and 1 when the file gives no `s`. An `s` that is not
/// finite and increasing end to end is left as it is, for the spline's
/// own error.
fn normalized_s(waypoints: &[Vec<f64>], s: Option<&[f64]>) -> (Option<Vec<f64>>, f64) {
    let Some(s) = s else {
        return (None, 1.0);
    };
    let (Some(&first), Some(&last)) = (s.first(), s.last()) else {
        return (Some(s.to_vec()), 1.0);
    };
    let span = last - first;
    if !(span.is_finite() && span > 0.0) {
        return (Some(s.to_vec()), 1.0);
    }
    let chord: f64 = waypoints
        .windows(2)
        .map(|w| {
            w[0].iter()
                .zip(&w[1])
                .map(|(a, b)| (b - a) * (b - a))
                .sum::<f64>()
                .sqrt()
        })
        .sum();
    let target = if chord.is_finite() && chord > 0.0 {
        chord
    } else {
        1.0
    };
    let scale = target / span;
    (Some(s.iter().map(|x| (x - first) * scale).collect()), scale)
}

fn check_rate(rate_hz: f64) -> Result<()> {
    if !(rate_hz.is_finite() && rate_hz > 0.0 && rate_hz <= MAX_KNOT_RATE_HZ) {
        bail!("--knot-rate-hz must be in (0, {MAX_KNOT_RATE_HZ}], got {rate_hz:?}");
    }
    Ok(())
}

/// A throw plan as TRAJ.json: the trajectory fields at top level (so the
/// file reads as a plain trajectory), the plan's other fields beside them.
fn throw_json(trajectory: &Trajectory, plan: serde_json::Value) -> serde_json::Value {
    let mut out = serde_json::to_value(trajectory).unwrap_or_default();
    if let (Some(map), serde_json::Value::Object(extra)) = (out.as_object_mut(), plan) {
        for (k, v) in extra {
            if k != "trajectory" {
                map.insert(k, v);
            }
        }
    }
    out
}
