//! The demo's camera and pick: a bin of bottles in the robot's cell, seen by
//! a simulated static depth camera, a grasp estimated from that depth image
//! alone, brought into the base frame through the hand-eye result, and the
//! arm's move to it and out of the bin — which the throw then starts from.
//!
//! The bin is filled by the vision crate's rigid-body drop and rendered with
//! its structured-light (Zivid-class) noise model; the estimator and its
//! bin-wall check are the ones `ballista grasp` runs. The pile's ground
//! truth is used only to report how far the grasp lies from the seed's
//! reference grasp on the bottle it picked.

#![allow(non_snake_case)] // frame names follow the project convention

use ballista_vision::grasp::collision::BinWalls;
use ballista_vision::grasp::{estimate, EstimatorConfig, Frame, Grasp};
use ballista_vision::handeye::{HandEye, PoseJson};
use ballista_vision::scene::objects::{Bin, BottleModel, ObjectClass, Shape};
use ballista_vision::scene::{bop, drop_pile, look_at, render_view, SceneObject, Sensor, View};
use ballista_vision::validate::{bottle_reference, errors, nearest_annotation};
use nalgebra::{Isometry3, Point3, Translation3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use thiserror::Error;

use crate::moves::{standoff_pose, JointMove};
use crate::path::cartesian::CartesianPath;
use crate::path::follow::{joint_path_from_poses, FollowSettings};
use crate::robot::{JointLimits, Joints, Robot};
use crate::timing::{solve_within_limits_at_knots, PathParametrization, Toppra};
use crate::trajectory::{JointState, Motion, MotionSequence, Trajectory};

/// Length of the suction tool the grasp estimator checks, m.
pub const SUCTION_TOOL_LENGTH_M: f64 = match ballista_vision::grasp::Gripper::SUCTION {
    ballista_vision::grasp::Gripper::Suction { tool_length_m, .. } => tool_length_m,
    _ => 0.25,
};

/// The bin, the camera over it and the pick's approach.
#[derive(Clone, Debug)]
pub struct PickCell {
    /// Bin frame (its inner floor centre, z up) in the robot base frame.
    pub base_T_bin: Isometry3<f64>,
    /// The bin.
    pub bin: Bin,
    /// Bottles dropped into it.
    pub bottles: usize,
    /// The static camera's height above the bin floor, looking straight down, m.
    pub camera_height_m: f64,
    /// The depth sensor.
    pub sensor: Sensor,
    /// Pre-grasp distance back along the approach, m.
    pub standoff_m: f64,
    /// Height the grasped bottle is lifted by, straight up, m.
    pub lift_m: f64,
    /// The suction tool: the cup's lip (the TCP) in the flange frame. As
    /// long as the tool the grasp estimator's approach check clears.
    pub flange_T_tcp: Isometry3<f64>,
    /// Share of the joint speed and acceleration limits for the straight
    /// approach and lift inside the bin (MoveIt's scaling factors).
    pub straight_scale: f64,
}

impl PickCell {
    /// A 400 × 300 mm tote with 150 mm walls beside the arm, six 0.5 l
    /// bottles, a Zivid-class camera 1.0 m above its floor (static, as the
    /// seed's), 100 mm pre-grasp standoff, a 150 mm lift, the estimator's
    /// 250 mm suction tool, straight moves at a quarter of the limits.
    pub fn demo() -> Self {
        Self {
            base_T_bin: Isometry3::translation(0.0, -0.45, 0.0),
            bin: Bin {
                inner_length_m: 0.40,
                inner_width_m: 0.30,
                wall_height_m: 0.15,
                wall_thickness_m: 0.01,
            },
            bottles: 6,
            camera_height_m: 1.0,
            sensor: Sensor::zivid(),
            standoff_m: 0.10,
            lift_m: 0.15,
            flange_T_tcp: Isometry3::translation(0.0, 0.0, SUCTION_TOOL_LENGTH_M),
            straight_scale: 0.25,
        }
    }
}

/// Why the camera step or the pick failed; nothing has moved.
#[derive(Debug, Error)]
pub enum PickError {
    /// The estimator found no valid grasp of a bottle in the depth image.
    #[error("no valid bottle grasp in the camera image{}", .0.map(|r| format!(" (best candidate: {r})")).unwrap_or_default())]
    NoGrasp(Option<&'static str>),
    /// The hand-eye result is not a usable pose.
    #[error("hand-eye: {0}")]
    HandEye(String),
    /// A pose of the pick has no inverse kinematics solution within limits.
    #[error("{pose} at ({:.3}, {:.3}, {:.3}) m: {reason}", at[0], at[1], at[2])]
    Unreachable {
        /// `pre-grasp`, `grasp` or `lift`.
        pose: &'static str,
        /// Its position in the base frame.
        at: [f64; 3],
        /// Why.
        reason: String,
    },
    /// A move between the pick's poses (the jerk-limited one, or a straight
    /// one that could not be followed or timed) could not be planned.
    #[error("{leg}: {reason}")]
    Move {
        /// Which move.
        leg: &'static str,
        /// Why.
        reason: String,
    },
}

/// The camera's view of the bin and the grasp chosen in it.
pub struct Sighting {
    /// The rendered view (depth with noise, ground truth).
    pub view: View,
    /// The bottles at rest, bin frame.
    pub objects: Vec<SceneObject>,
    /// The grasp, camera frame.
    pub grasp: Grasp,
    /// The camera in the base frame, from the hand-eye result.
    pub base_T_camera: Isometry3<f64>,
    /// The grasp in the base frame.
    pub base_T_grasp: Isometry3<f64>,
}

/// The pick as planned.
pub struct PickPlan {
    /// What the camera saw.
    pub sighting: Sighting,
    /// Joint configurations: pre-grasp, grasp, lift.
    pub q_pre_rad: Joints,
    /// At the grasp.
    pub q_grasp_rad: Joints,
    /// After the lift: where the throw starts.
    pub q_lift_rad: Joints,
    /// Start → pre-grasp → grasp → lift, rest to rest at each.
    pub trajectory: Trajectory,
    /// The report's figures.
    pub report: PickReport,
}

/// The camera step and the pick, in `report.json`.
#[derive(Clone, Debug, Serialize)]
pub struct PickReport {
    /// Depth sensor model.
    pub sensor: &'static str,
    /// Bottles in the bin.
    pub bottles_in_bin: usize,
    /// Grasp in the base frame: position, m.
    pub base_T_grasp_translation_m: [f64; 3],
    /// Grasp in the base frame: rotation (x, y, z, w).
    pub base_T_grasp_rotation_xyzw: [f64; 4],
    /// Approach tilt from straight down, degrees.
    pub approach_tilt_deg: f64,
    /// Distance from the seed's reference grasp on the picked bottle
    /// (ground truth), mm.
    pub grasp_position_error_mm: f64,
    /// Angle to that reference grasp, degrees.
    pub grasp_rotation_error_deg: f64,
    /// Pick duration (start → pre-grasp → grasp → lift), s.
    pub duration_s: f64,
}

/// Drops the bottles, renders the camera's view and estimates a bottle grasp.
pub fn see(cell: &PickCell, seed: u64) -> Result<Sighting, PickError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let items: Vec<(ObjectClass, Shape)> = (0..cell.bottles)
        .map(|_| (ObjectClass::Bottle, Shape::Bottle(BottleModel::HALF_LITRE)))
        .collect();
    let (pile, _, _) = drop_pile(Some(&cell.bin), &items, &mut rng);
    let objects: Vec<SceneObject> = items
        .iter()
        .enumerate()
        .filter_map(|(i, (class, shape))| {
            Some(SceneObject {
                class: *class,
                shape: *shape,
                world_T_object: pile.pose(i)?,
            })
        })
        .collect();
    let bin_T_camera = look_at(
        &Point3::new(0.0, 0.0, cell.camera_height_m),
        &Point3::origin(),
    );
    let view = render_view(
        &cell.sensor,
        Some(&cell.bin),
        &objects,
        &bin_T_camera,
        &mut rng,
    );
    let info = bop::camera_info(&cell.sensor, &bin_T_camera, Some(&cell.bin));
    let walls = info.bin.as_ref().and_then(|b| BinWalls::new(b).ok());
    let frame = Frame {
        depth: &view.depth,
        intrinsics: &cell.sensor.intrinsics,
        walls: walls.as_ref(),
        up_camera: bin_T_camera.inverse().rotation * Vector3::z(),
        detections: None,
    };
    let grasps = estimate(
        &frame,
        &EstimatorConfig::default(),
        Some(ObjectClass::Bottle),
        1,
    );
    let grasp = match grasps.into_iter().next() {
        Some(g) if g.valid => g,
        Some(g) => return Err(PickError::NoGrasp(g.reason.map(|r| r.describe()))),
        None => return Err(PickError::NoGrasp(None)),
    };
    // The camera's place in the base frame comes the way a calibrated cell
    // gives it: as an eye-to-hand result.
    let hand_eye = HandEye::EyeToHand {
        base_T_camera: PoseJson::from_isometry(&(cell.base_T_bin * bin_T_camera)),
    };
    let base_T_camera = hand_eye
        .base_t_camera(None)
        .map_err(|e| PickError::HandEye(e.to_string()))?;
    let base_T_grasp = base_T_camera * grasp.camera_T_grasp;
    Ok(Sighting {
        view,
        objects,
        grasp,
        base_T_camera,
        base_T_grasp,
    })
}

/// Sees the bin and plans the pick from `start_q_rad` (at rest) for
/// `robot`, which must carry the cell's tool: a jerk-limited move to the
/// pre-grasp (the IK solution nearest to the start), then straight lines
/// down to the grasp and up by the lift, each followed by IK pose by pose
/// (as MoveIt's Cartesian planner) and timed by TOPP-RA at
/// [`PickCell::straight_scale`] of the limits.
pub fn plan_pick(
    robot: &Robot,
    cell: &PickCell,
    start_q_rad: &[f64],
    knot_rate_hz: f64,
    seed: u64,
) -> Result<PickPlan, PickError> {
    let sighting = see(cell, seed)?;
    let grasp = sighting.base_T_grasp;
    let pre = standoff_pose(&grasp, cell.standoff_m);
    let lift = Translation3::new(0.0, 0.0, cell.lift_m) * grasp;
    let q_pre = robot
        .ik_nearest(&pre, start_q_rad)
        .map_err(|e| PickError::Unreachable {
            pose: "pre-grasp",
            at: pre.translation.vector.into(),
            reason: e.to_string(),
        })?;
    let to_pre = JointMove::rest_to_rest(start_q_rad, &q_pre, &robot.limits).map_err(|e| {
        PickError::Move {
            leg: "to the pre-grasp",
            reason: e.to_string(),
        }
    })?;
    let scaled = scaled_limits(&robot.limits, cell.straight_scale);
    let line = |leg, from: &Isometry3<f64>, to: &Isometry3<f64>, q: &Joints| {
        straight(robot, &scaled, knot_rate_hz, leg, from, to, q)
    };
    let (approach, q_grasp) = line("approach", &pre, &grasp, &q_pre)?;
    let (rise, q_lift) = line("lift", &grasp, &lift, &q_grasp)?;
    let motion = MotionSequence::new(vec![Box::new(to_pre), Box::new(approach), Box::new(rise)]);
    let trajectory = Trajectory::from_motion(&motion, knot_rate_hz);
    let (dp_mm, da_deg) = reference_errors(&sighting);
    let t = grasp.translation.vector;
    let q = grasp.rotation.quaternion();
    let approach_z = grasp.rotation * Vector3::z();
    let report = PickReport {
        sensor: "zivid",
        bottles_in_bin: sighting.objects.len(),
        base_T_grasp_translation_m: [t.x, t.y, t.z],
        base_T_grasp_rotation_xyzw: [q.i, q.j, q.k, q.w],
        approach_tilt_deg: (-approach_z.z).clamp(-1.0, 1.0).acos().to_degrees(),
        grasp_position_error_mm: dp_mm,
        grasp_rotation_error_deg: da_deg,
        duration_s: trajectory.duration_s,
    };
    Ok(PickPlan {
        sighting,
        q_pre_rad: q_pre,
        q_grasp_rad: q_grasp,
        q_lift_rad: q_lift,
        trajectory,
        report,
    })
}

/// `limits` with speeds and accelerations (and jerks) scaled by `scale`.
fn scaled_limits(limits: &JointLimits, scale: f64) -> JointLimits {
    let mut l = limits.clone();
    for v in l
        .vel_rad_s
        .iter_mut()
        .chain(l.acc_rad_s2.iter_mut())
        .chain(l.jerk_rad_s3.iter_mut())
    {
        *v *= scale;
    }
    l
}

/// A straight TCP line from `from` to `to`, rest to rest, starting at
/// `start_q` (the IK of `from`): IK every 5 mm, a spline through the
/// solutions, TOPP-RA within `limits` (checked densely at 1 kHz and between
/// the knots at `knot_rate_hz`). Returns
/// the motion and the configuration at `to`.
fn straight(
    robot: &Robot,
    limits: &JointLimits,
    knot_rate_hz: f64,
    leg: &'static str,
    from: &Isometry3<f64>,
    to: &Isometry3<f64>,
    start_q: &Joints,
) -> Result<(PathParametrization, Joints), PickError> {
    let fail = |reason: String| PickError::Move { leg, reason };
    let poses = CartesianPath {
        base_T_waypoints: vec![*from, *to],
        blend_radius_m: 0.0,
    }
    .densify(0.005, 0.05)
    .map_err(|e| fail(e.to_string()))?;
    let path = joint_path_from_poses(robot, &poses, start_q, &FollowSettings::default())
        .map_err(|e| fail(e.to_string()))?;
    let problem = Toppra {
        path: &path,
        vel_limits_rad_s: &limits.vel_rad_s,
        acc_limits_rad_s2: &limits.acc_rad_s2,
        tcp_speed: None,
        gridpoints: 200,
        sd_start: 0.0,
        sd_end: 0.0,
    };
    let motion = solve_within_limits_at_knots(&problem, limits, 1000.0, Some(knot_rate_hz), 1e-6)
        .map_err(|e| fail(e.to_string()))?
        .solution
        .parametrization;
    let mut end = JointState::default();
    motion.sample_into(motion.duration_s(), &mut end);
    let q_end: Joints = std::array::from_fn(|j| end.q[j]);
    Ok((motion, q_end))
}

/// Position (mm) and angle (degrees) from the grasp to the seed's reference
/// grasp on the nearest bottle of the ground truth.
fn reference_errors(s: &Sighting) -> (f64, f64) {
    let g = &s.grasp.camera_T_grasp;
    let Some(a) = nearest_annotation(&s.view.annotations, g) else {
        return (f64::NAN, f64::NAN);
    };
    let Shape::Bottle(b) = s.objects[a.object_index].shape else {
        return (f64::NAN, f64::NAN);
    };
    errors(g, &bottle_reference(&a.camera_T_object, g, b.body_radius_m))
}

/// `first` then `second`, which starts at rest where `first` ends: one
/// trajectory, `second`'s release moved by `first`'s duration.
pub fn chain(first: &Trajectory, second: &Trajectory) -> Trajectory {
    let offset = first.duration_s;
    let mut knots = first.knots.clone();
    knots.extend(second.knots.iter().skip(1).map(|k| {
        let mut k = k.clone();
        k.t_s += offset;
        k
    }));
    Trajectory {
        duration_s: offset + second.duration_s,
        knots,
        release: second.release.clone().map(|mut r| {
            r.t_s += offset;
            r
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::UrModel;

    const HOME: [f64; 6] = [0.0, -1.57, 1.57, -1.57, -1.57, 0.0];

    fn tooled() -> Robot {
        UrModel::Ur5e
            .robot()
            .with_tool(PickCell::demo().flange_T_tcp)
    }

    #[test]
    fn the_demo_bin_gives_a_reachable_bottle_grasp_close_to_the_ground_truth() {
        let robot = tooled();
        let plan = plan_pick(&robot, &PickCell::demo(), &HOME, 250.0, 1).unwrap();
        let r = &plan.report;
        assert_eq!(r.bottles_in_bin, 6);
        assert!(r.grasp_position_error_mm < 2.0, "{r:?}");
        assert!(r.grasp_rotation_error_deg < 0.5, "{r:?}");
        // The grasp lies over the bin's floor, on the pile (which may stand
        // above the 150 mm rim).
        let bin_T_grasp = PickCell::demo().base_T_bin.inverse() * plan.sighting.base_T_grasp;
        let p = bin_T_grasp.translation.vector;
        assert!(
            p.x.abs() < 0.2 && p.y.abs() < 0.15 && p.z > 0.0 && p.z < 0.3,
            "{p}"
        );
        // The arm's tool ends where the camera put the grasp.
        let at = robot.fk_tcp(&plan.q_grasp_rad).unwrap();
        assert!(
            (at.translation.vector - plan.sighting.base_T_grasp.translation.vector).norm() < 1e-6
        );
        assert!(at.rotation.angle_to(&plan.sighting.base_T_grasp.rotation) < 1e-6);
        let lift = robot.fk_tcp(&plan.q_lift_rad).unwrap();
        assert!((lift.translation.z - at.translation.z - PickCell::demo().lift_m).abs() < 1e-6);
        // Rest to rest, from the start to the lift.
        let first = &plan.trajectory.knots[0];
        let last = plan.trajectory.knots.last().unwrap();
        assert_eq!(first.q, HOME.to_vec());
        for (a, b) in last.q.iter().zip(plan.q_lift_rad.iter()) {
            assert!((a - b).abs() < 1e-9);
        }
        assert!(last.qd.iter().all(|v| v.abs() < 1e-9));
    }

    /// The approach and the lift are straight lines of the cup, and the
    /// wrist stays above the tote's rim (the 250 mm tool reaches in).
    #[test]
    fn the_approach_and_the_lift_are_straight_and_the_wrist_stays_out_of_the_bin() {
        let robot = tooled();
        let cell = PickCell::demo();
        let rim_z = cell.base_T_bin.translation.z + cell.bin.wall_height_m;
        for seed in 1..=8 {
            let plan = plan_pick(&robot, &cell, &HOME, 250.0, seed).unwrap();
            let grasp = plan.sighting.base_T_grasp.translation.vector;
            let pre = standoff_pose(&plan.sighting.base_T_grasp, cell.standoff_m)
                .translation
                .vector;
            let lift = grasp + Vector3::new(0.0, 0.0, cell.lift_m);
            let off_line = |p: &Vector3<f64>, a: &Vector3<f64>, b: &Vector3<f64>| {
                let d = (b - a).normalize();
                let t = (p - a).dot(&d).clamp(0.0, (b - a).norm());
                (p - (a + d * t)).norm()
            };
            let (mut worst_approach, mut worst_lift) = (0.0f64, 0.0f64);
            let mut lowest_flange_z = f64::INFINITY;
            let mut reached = false;
            for k in &plan.trajectory.knots {
                let q: Joints = std::array::from_fn(|j| k.q[j]);
                let tcp = robot.base_T_tcp(&q).translation.vector;
                let flange = robot.fk_flange(&q).unwrap().translation.vector;
                let at_or_below_pre = (tcp - pre).norm() < 1e-6 || reached;
                if at_or_below_pre {
                    reached = true;
                    lowest_flange_z = lowest_flange_z.min(flange.z);
                    let d = off_line(&tcp, &pre, &grasp).min(off_line(&tcp, &grasp, &lift));
                    if (tcp - grasp).dot(&(pre - grasp)) >= 0.0 && tcp.z <= pre.z + 1e-9 {
                        worst_approach = worst_approach.max(d);
                    } else {
                        worst_lift = worst_lift.max(d);
                    }
                }
            }
            assert!(reached, "seed {seed}: the pre-grasp is a knot");
            assert!(
                worst_approach < 1e-3,
                "seed {seed}: {worst_approach} m off the approach line"
            );
            assert!(
                worst_lift < 1e-3,
                "seed {seed}: {worst_lift} m off the lift line"
            );
            assert!(
                lowest_flange_z > rim_z + 0.05,
                "seed {seed}: flange at {lowest_flange_z} m"
            );
        }
    }

    #[test]
    fn an_empty_bin_gives_a_typed_error() {
        let cell = PickCell {
            bottles: 0,
            ..PickCell::demo()
        };
        let e = plan_pick(&UrModel::Ur5e.robot(), &cell, &HOME, 250.0, 1)
            .err()
            .unwrap();
        assert!(matches!(e, PickError::NoGrasp(None)), "{e}");
        assert_eq!(e.to_string(), "no valid bottle grasp in the camera image");
    }

    #[test]
    fn a_bin_out_of_reach_is_named_before_anything_moves() {
        let cell = PickCell {
            base_T_bin: Isometry3::translation(0.0, -2.0, 0.0),
            ..PickCell::demo()
        };
        let e = plan_pick(&UrModel::Ur5e.robot(), &cell, &HOME, 250.0, 1)
            .err()
            .unwrap();
        assert!(
            matches!(
                e,
                PickError::Unreachable {
                    pose: "pre-grasp",
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().starts_with("pre-grasp at ("), "{e}");
    }

    #[test]
    fn chaining_moves_the_second_part_and_its_release_by_the_first_duration() {
        let robot = UrModel::Ur5e.robot();
        let mut away = HOME;
        away[0] += 0.3;
        let a = Trajectory::from_motion(
            &JointMove::rest_to_rest(&HOME, &away, &robot.limits).unwrap(),
            250.0,
        );
        let mut b = Trajectory::from_motion(
            &JointMove::rest_to_rest(&away, &HOME, &robot.limits).unwrap(),
            250.0,
        );
        b.release = Some(crate::trajectory::ReleaseEvent {
            t_s: 0.1,
            q_rad: away.to_vec(),
            qd_rad_s: vec![0.0; 6],
            lead_s: 0.0,
            tolerance_rad: 0.05,
        });
        let c = chain(&a, &b);
        assert_eq!(c.knots.len(), a.knots.len() + b.knots.len() - 1);
        assert!((c.duration_s - a.duration_s - b.duration_s).abs() < 1e-12);
        assert!((c.release.unwrap().t_s - (a.duration_s + 0.1)).abs() < 1e-12);
        assert!(c.knots.windows(2).all(|w| w[1].t_s > w[0].t_s));
        assert_eq!(c.knots.last().unwrap().q, b.knots.last().unwrap().q);
    }
}
