//! Planning a whole throw in joint space: choose a release state that lands
//! on the target and is reachable within the limits, then wind up,
//! accelerate through release and brake to rest, with the release event
//! attached.

use nalgebra::{Matrix3, Matrix3x6, Point3, Rotation3, UnitQuaternion, Vector3, Vector6};
use serde::Serialize;

use super::ballistic::{Flight, FlightError};
use crate::kinematics::check_joints;
use crate::moves::{JointMove, MoveError};
use crate::robot::{Joints, Robot, DOF};
use crate::trajectory::{
    verify_limits, JointState, LimitUsage, LimitViolation, Motion, MotionSequence, ReleaseEvent,
    Trajectory,
};

/// How a throw is planned.
#[derive(Debug, Clone, PartialEq)]
pub struct ThrowSettings {
    /// Gravity and drag.
    pub flight: Flight,
    /// Gripper actuation latency in seconds (the open command leads the
    /// release by this much).
    pub lead_s: f64,
    /// Release tolerance per joint in rad.
    pub tolerance_rad: f64,
    /// Largest fraction of each joint's speed limit used at release.
    pub velocity_margin: f64,
    /// Knot rate of the output trajectory in Hz.
    pub knot_rate_hz: f64,
    /// Launch elevation angles tried, as offsets in rad from the angle that
    /// needs the least release speed.
    pub launch_angle_offsets_rad: Vec<f64>,
    /// Release distances from the base axis tried, as fractions of the
    /// arm's reach (|a₂| + |a₃| for UR arms).
    pub release_radii: Vec<f64>,
    /// Release heights above the shoulder tried, as fractions of the reach.
    pub release_heights: Vec<f64>,
    /// Azimuths of the release point tried, in rad relative to the
    /// direction of the target from the base (non-zero: sidearm throws that
    /// let the base joint add speed).
    pub release_azimuths_rad: Vec<f64>,
    /// Lowest release height in the base frame, m (keeps the swing clear
    /// of the table the arm stands on).
    pub min_release_z_m: f64,
}

impl Default for ThrowSettings {
    fn default() -> Self {
        ThrowSettings {
            flight: Flight::default(),
            lead_s: 0.03,
            tolerance_rad: 0.05,
            velocity_margin: 0.8,
            knot_rate_hz: 500.0,
            launch_angle_offsets_rad: [-10.0f64, 0.0, 10.0]
                .iter()
                .map(|d| d.to_radians())
                .collect(),
            release_radii: vec![-0.5, -0.25, 0.0, 0.25, 0.5, 0.75],
            release_heights: vec![0.0, 0.25, 0.5, 0.75],
            min_release_z_m: 0.25,
            release_azimuths_rad: [-60.0f64, -30.0, 0.0, 30.0, 60.0]
                .iter()
                .map(|d| d.to_radians())
                .collect(),
        }
    }
}

/// Why no throw was planned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ThrowError {
    /// Target is not a finite point.
    #[error("target must be a finite point, got {0:?}")]
    BadTarget([f64; 3]),
    /// A setting is unusable.
    #[error("bad throw setting: {0}")]
    BadSetting(&'static str),
    /// The start configuration is malformed or outside limits.
    #[error("start configuration: {0}")]
    Start(String),
    /// No candidate release state is reachable within the limits.
    #[error(
        "target ({:.3}, {:.3}, {:.3}) m unreachable: the best release needs {best_speed_use:.0} % of a joint's speed limit (allowed {allowed:.0} %)",
        target_m[0], target_m[1], target_m[2]
    )]
    Unreachable {
        /// The target.
        target_m: [f64; 3],
        /// Best joint-speed use found, in percent.
        best_speed_use: f64,
        /// Allowed use in percent.
        allowed: f64,
    },
    /// No candidate release state exists at all: the counts say where the
    /// search ran out.
    #[error(
        "target ({:.3}, {:.3}, {:.3}) m unreachable: {}",
        target_m[0], target_m[1], target_m[2], no_release_reason(*release_points, *arcs, *poses)
    )]
    NoRelease {
        /// The target.
        target_m: [f64; 3],
        /// Candidate release points within the arm's reach and above the
        /// lowest release height.
        release_points: usize,
        /// Of their launch angles, those with a ballistic arc to the target.
        arcs: usize,
        /// Of those, the tool poses the arm can take (IK solutions).
        poses: usize,
    },
    /// Ballistics failed.
    #[error("flight: {0}")]
    Flight(#[from] FlightError),
    /// A phase of the joint motion failed.
    #[error("{phase}: {source}")]
    Motion {
        /// Wind-up, acceleration or braking.
        phase: &'static str,
        /// Why.
        source: MoveError,
    },
    /// The finished trajectory failed the dense limit check.
    #[error("limit check: {0}")]
    Limits(#[from] LimitViolation),
}

/// A release state: where the TCP is and how fast it moves.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReleaseState {
    /// Joint positions in rad.
    pub q_rad: Joints,
    /// Joint velocities in rad/s.
    pub qd_rad_s: Joints,
    /// TCP position in the base frame, m.
    pub tcp_m: [f64; 3],
    /// TCP linear velocity in the base frame, m/s.
    pub tcp_velocity_m_s: [f64; 3],
}

/// A planned throw.
#[derive(Debug, Clone, Serialize)]
pub struct ThrowPlan {
    /// Knots and release event.
    pub trajectory: Trajectory,
    /// State at release, re-derived from the trajectory itself.
    pub release_state: ReleaseState,
    /// Where the object lands (on the target's horizontal plane), m.
    pub predicted_landing_m: [f64; 3],
    /// Distance from the predicted landing point to the target, m.
    pub landing_error_m: f64,
    /// Flight time from release to landing, s.
    pub flight_time_s: f64,
    /// End of wind-up, release, end of braking, in trajectory seconds.
    pub phases_s: [f64; 3],
    /// Worst limit use on the 1 kHz check.
    pub limit_usage: LimitUsage,
}

/// Joint rates giving TCP linear velocity `v` with the least norm weighted
/// by the speed limits (qd = W Jᵀ (J W Jᵀ)⁻¹ v, W = diag(v_max²)), so fast
/// joints carry more of the motion.
fn joint_rates_for(robot: &Robot, q: &Joints, v: &Vector3<f64>) -> Option<Joints> {
    let j = robot.jacobian_tcp(q);
    let jv: Matrix3x6<f64> = j.fixed_rows::<3>(0).into_owned();
    let w = nalgebra::Matrix6::from_diagonal(&Vector6::from_fn(|i, _| {
        robot.limits.vel_rad_s[i].powi(2)
    }));
    let jwjt: Matrix3<f64> = jv * w * jv.transpose();
    let qd: Vector6<f64> = w * jv.transpose() * jwjt.try_inverse()? * v;
    Some(std::array::from_fn(|i| qd[i]))
}

/// TCP position and linear velocity of a joint state.
pub fn tcp_state(robot: &Robot, q: &Joints, qd: &Joints) -> (Point3<f64>, Vector3<f64>) {
    let p = Point3::from(robot.base_T_tcp(q).translation.vector);
    let v = (robot.jacobian_tcp(q) * Vector6::from_column_slice(qd))
        .fixed_rows::<3>(0)
        .into_owned();
    (p, v)
}

/// Tool orientation whose z axis points along `dir` (x stays horizontal
/// unless `dir` is vertical).
fn facing(dir: &Vector3<f64>) -> UnitQuaternion<f64> {
    let z = dir.normalize();
    let side = Vector3::z().cross(&z);
    let x = if side.norm() < 1e-9 {
        Vector3::x()
    } else {
        side.normalize()
    };
    let y = z.cross(&x);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_basis_unchecked(&[x, y, z]))
}

fn speed_use(qd: &Joints, robot: &Robot) -> f64 {
    (0..DOF)
        .map(|j| qd[j].abs() / robot.limits.vel_rad_s[j])
        .fold(0.0, f64::max)
}

/// Searches release points, launch angles and IK branches for the release
/// state that lands on `target` with the least use of joint speed.
pub fn choose_release(
    robot: &Robot,
    target: &Point3<f64>,
    settings: &ThrowSettings,
) -> Result<ReleaseState, ThrowError> {
    let reach = robot
        .ur_dh
        .map(|d| d.a2_m.abs() + d.a3_m.abs())
        .unwrap_or_else(|| robot.base_T_tcp(&[0.0; DOF]).translation.vector.norm());
    let shoulder_z = robot.ur_dh.map(|d| d.d1_m).unwrap_or(0.0);
    let psi = target.y.atan2(target.x);
    let vacuum = Flight {
        drag_per_m: 0.0,
        ..settings.flight
    };
    let mut best: Option<(f64, ReleaseState, f64)> = None;
    let (mut release_points, mut arcs, mut poses) = (0usize, 0usize, 0usize);
    for &azimuth in &settings.release_azimuths_rad {
        let psi = psi + azimuth;
        for &radius in &settings.release_radii {
            for &height in &settings.release_heights {
                if radius.hypot(height) > 0.95
                    || shoulder_z + height * reach < settings.min_release_z_m
                {
                    continue; // beyond the arm's reach, or too low
                }
                release_points += 1;
                let p = Point3::new(
                    radius * reach * psi.cos(),
                    radius * reach * psi.sin(),
                    shoulder_z + height * reach,
                );
                let radial = Vector3::new(radius * psi.cos(), radius * psi.sin(), height);
                // Least-speed elevation: tan θ* = (Δz + √(Δz² + D²)) / D.
                let d = (target - p).xy().norm();
                let dz = target.z - p.z;
                let best_angle = ((dz + dz.hypot(d)) / d.max(1e-9)).atan();
                for &offset in &settings.launch_angle_offsets_rad {
                    let angle = (best_angle + offset).clamp(-1.4, 1.4);
                    let Ok((speed, dir)) = vacuum.speed_to_hit(&p, target, angle) else {
                        continue;
                    };
                    arcs += 1;
                    // Tool along the throw, pointing away from the shoulder, or down.
                    let mut solutions = Vec::new();
                    for axis in [dir, radial, -Vector3::z()] {
                        if axis.norm() < 1e-9
                            || axis.cross(&Vector3::z()).norm() < 1e-9 && axis.z > 0.0
                        {
                            continue;
                        }
                        let pose = nalgebra::Isometry3::from_parts(p.coords.into(), facing(&axis));
                        if let Ok(s) = robot.ik_all(&pose) {
                            solutions.extend(s);
                        }
                    }
                    poses += solutions.len();
                    for q in solutions {
                        let Some(qd) = joint_rates_for(robot, &q, &(dir * speed)) else {
                            continue;
                        };
                        let score = speed_use(&qd, robot);
                        if best.as_ref().is_none_or(|b| score < b.0) {
                            let state = ReleaseState {
                                q_rad: q,
                                qd_rad_s: qd,
                                tcp_m: p.coords.into(),
                                tcp_velocity_m_s: (dir * speed).into(),
                            };
                            best = Some((score, state, angle));
                        }
                    }
                }
            }
        }
    }
    let Some((mut score, mut state, angle)) = best else {
        return Err(ThrowError::NoRelease {
            target_m: [target.x, target.y, target.z],
            release_points,
            arcs,
            poses,
        });
    };
    if settings.flight.drag_per_m > 0.0 {
        // Drag: re-solve the speed on the chosen geometry.
        let p = Point3::from(state.tcp_m);
        let (speed, dir) = settings.flight.speed_to_hit(&p, target, angle)?;
        let qd = joint_rates_for(robot, &state.q_rad, &(dir * speed)).ok_or(
            ThrowError::BadSetting("release configuration became singular"),
        )?;
        score = speed_use(&qd, robot);
        state.qd_rad_s = qd;
        state.tcp_velocity_m_s = (dir * speed).into();
    }
    if score > settings.velocity_margin {
        return Err(ThrowError::Unreachable {
            target_m: [target.x, target.y, target.z],
            best_speed_use: score * 100.0,
            allowed: settings.velocity_margin * 100.0,
        });
    }
    Ok(state)
}

/// Why the release search found nothing, from its counts.
fn no_release_reason(release_points: usize, arcs: usize, poses: usize) -> String {
    if release_points == 0 {
        "no candidate release point lies within the arm's reach above the lowest release \
         height"
            .to_string()
    } else if arcs == 0 {
        format!(
            "no ballistic arc at the candidate launch angles reaches it from any of the \
             {release_points} release points (too high or too far above them)"
        )
    } else if poses == 0 {
        format!(
            "{arcs} arcs reach it, but the arm cannot take the release pose of any of them \
             (no IK solution)"
        )
    } else {
        format!(
            "the arm can take {poses} release poses, but every one is singular for the \
             release velocity"
        )
    }
}

/// Plans the complete throw from rest at `start_q_rad` to land on
/// `target_m` (base frame).
pub fn plan_throw(
    robot: &Robot,
    start_q_rad: &[f64],
    target_m: &Point3<f64>,
    settings: &ThrowSettings,
) -> Result<ThrowPlan, ThrowError> {
    if !target_m.coords.iter().all(|v| v.is_finite()) {
        return Err(ThrowError::BadTarget([target_m.x, target_m.y, target_m.z]));
    }
    if !(settings.lead_s.is_finite() && settings.lead_s >= 0.0) {
        return Err(ThrowError::BadSetting(
            "gripper latency must be finite and ≥ 0",
        ));
    }
    if !(settings.knot_rate_hz.is_finite() && settings.knot_rate_hz > 0.0) {
        return Err(ThrowError::BadSetting("knot rate must be finite and > 0"));
    }
    if !(settings.velocity_margin > 0.0 && settings.velocity_margin <= 1.0) {
        return Err(ThrowError::BadSetting("velocity margin must lie in (0, 1]"));
    }
    let start =
        check_joints(start_q_rad, robot.dof()).map_err(|e| ThrowError::Start(e.to_string()))?;
    let l = &robot.limits;
    if let Some(j) =
        (0..robot.dof()).find(|&j| !(start[j] >= l.lower_rad[j] && start[j] <= l.upper_rad[j]))
    {
        return Err(ThrowError::Start(format!(
            "joint {j} at {:?} rad is outside its limits [{}, {}]",
            start[j], l.lower_rad[j], l.upper_rad[j]
        )));
    }
    let release = choose_release(robot, target_m, settings)?;
    let limits = &robot.limits;
    let (q_r, qd_r) = (release.q_rad, release.qd_rad_s);

    // Wind-up: back along the release velocity by the distance a common
    // velocity ramp (accelerate to qd_r under the acceleration and jerk
    // limits) covers, so every joint accelerates together into release.
    let ramp_s = (0..DOF)
        .map(|j| {
            qd_r[j].abs() / limits.acc_rad_s2[j] + limits.acc_rad_s2[j] / limits.jerk_rad_s3[j]
        })
        .fold(0.0, f64::max);
    let q_w: Joints = std::array::from_fn(|j| q_r[j] - qd_r[j] * ramp_s / 2.0);
    let phase = |phase| move |source| ThrowError::Motion { phase, source };
    let windup = JointMove::rest_to_rest(&start, &q_w, limits).map_err(phase("wind-up"))?;
    let rest_w = JointState {
        q: q_w.to_vec(),
        qd: vec![0.0; DOF],
        qdd: vec![0.0; DOF],
    };
    let accelerate = JointMove::plan_to_state(&rest_w, &q_r, &qd_r, limits)
        .map_err(phase("acceleration to release"))?;
    let at_release = JointState {
        q: q_r.to_vec(),
        qd: qd_r.to_vec(),
        qdd: vec![0.0; DOF],
    };
    let brake = JointMove::brake(&at_release, limits).map_err(phase("braking"))?;
    let t_w = windup.duration_s();
    // On a whole µs, where the release knot goes (the wire's time unit).
    let t_r = crate::trajectory::whole_us_s(t_w + accelerate.duration_s());
    if t_r < settings.lead_s {
        return Err(ThrowError::BadSetting(
            "gripper latency longer than the motion before release",
        ));
    }
    let motion = MotionSequence::new(vec![
        Box::new(windup),
        Box::new(accelerate),
        Box::new(brake),
    ]);
    let limit_usage = verify_limits(&motion, limits, 1000.0, 1e-6)?;

    // Re-derive the release state from the trajectory itself.
    let st = motion.sample(t_r);
    let q: Joints = std::array::from_fn(|j| st.q[j]);
    let qd: Joints = std::array::from_fn(|j| st.qd[j]);
    let (p, v) = tcp_state(robot, &q, &qd);
    let (landing, flight_time_s) = settings.flight.landing(&p, &v, target_m.z)?;
    let release_event = ReleaseEvent {
        t_s: t_r,
        q_rad: q.to_vec(),
        qd_rad_s: qd.to_vec(),
        lead_s: settings.lead_s,
        tolerance_rad: settings.tolerance_rad,
    };
    let trajectory = Trajectory::with_release(&motion, settings.knot_rate_hz, release_event);
    Ok(ThrowPlan {
        // The end as the trajectory has it: on its whole µs.
        phases_s: [t_w, t_r, trajectory.duration_s],
        trajectory,
        release_state: ReleaseState {
            q_rad: q,
            qd_rad_s: qd,
            tcp_m: p.coords.into(),
            tcp_velocity_m_s: v.into(),
        },
        predicted_landing_m: landing.coords.into(),
        landing_error_m: (landing - target_m).norm(),
        flight_time_s,
        limit_usage,
    })
}
