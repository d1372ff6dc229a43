//! From a densified Cartesian path to a joint path: IK at every pose, seeded
//! by the previous solution so the arm stays on one branch, with a jump
//! threshold (as MoveIt's Cartesian planner) and singularity detection.

use nalgebra::Isometry3;

use crate::kinematics::KinematicsError;
use crate::path::spline::{JointSpline, PathError, SplineKind};
use crate::robot::{Joints, Robot};

/// Tolerances for following a Cartesian path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowSettings {
    /// Largest change of any joint between consecutive poses, in rad.
    pub max_joint_step_rad: f64,
    /// Relative jump threshold: a step larger than this many times the mean
    /// step over the path is a jump (MoveIt's `jump_threshold`; 0 disables
    /// it).
    pub jump_factor: f64,
    /// Smallest singular value of the TCP Jacobian allowed (m or rad per
    /// rad); below it the path runs through a singularity.
    pub min_singular_value: f64,
}

impl Default for FollowSettings {
    fn default() -> Self {
        FollowSettings {
            max_joint_step_rad: 0.2,
            jump_factor: 10.0,
            min_singular_value: 1e-3,
        }
    }
}

/// Why the path cannot be followed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FollowError {
    /// No IK solution at this waypoint.
    #[error("waypoint {waypoint}: {source}")]
    Ik {
        /// Index into the densified poses.
        waypoint: usize,
        /// Why IK failed.
        source: KinematicsError,
    },
    /// A joint jumps between two waypoints (branch flip, wrap or reach limit).
    #[error("waypoint {waypoint}: joint {joint} jumps {jump_rad:.4} rad (threshold {threshold_rad:.4} rad)")]
    Jump {
        /// Index of the waypoint reached by the jump.
        waypoint: usize,
        /// Joint.
        joint: usize,
        /// Size of the jump.
        jump_rad: f64,
        /// Threshold in force.
        threshold_rad: f64,
    },
    /// The Jacobian is (nearly) singular at this waypoint.
    #[error(
        "waypoint {waypoint}: singular configuration (smallest singular value {sigma_min:.2e})"
    )]
    Singular {
        /// Index of the waypoint.
        waypoint: usize,
        /// Smallest singular value found.
        sigma_min: f64,
    },
    /// Building the joint spline failed.
    #[error("joint path: {0}")]
    Spline(#[from] PathError),
}

impl FollowError {
    /// The waypoint (index into the poses) the error is at, if it is at one.
    pub fn waypoint(&self) -> Option<usize> {
        match self {
            Self::Ik { waypoint, .. }
            | Self::Jump { waypoint, .. }
            | Self::Singular { waypoint, .. } => Some(*waypoint),
            Self::Spline(_) => None,
        }
    }
}

/// IK along `base_T_tcp` poses starting from `seed_rad`; returns one joint
/// vector per pose.
pub fn follow_poses(
    robot: &Robot,
    base_T_tcp: &[Isometry3<f64>],
    seed_rad: &Joints,
    settings: &FollowSettings,
) -> Result<Vec<Joints>, FollowError> {
    let mut out: Vec<Joints> = Vec::with_capacity(base_T_tcp.len());
    // (waypoint, joint with the largest change, that change, step norm)
    let mut dists: Vec<(usize, usize, f64, f64)> = Vec::with_capacity(base_T_tcp.len());
    for (waypoint, pose) in base_T_tcp.iter().enumerate() {
        let prev = out.last().copied().unwrap_or(*seed_rad);
        let q = robot
            .ik_nearest(pose, &prev)
            .map_err(|source| FollowError::Ik { waypoint, source })?;
        let sigma_min = robot
            .jacobian_tcp(&q)
            .singular_values()
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        if sigma_min < settings.min_singular_value {
            return Err(FollowError::Singular {
                waypoint,
                sigma_min,
            });
        }
        if waypoint > 0 {
            let steps: Vec<f64> = q.iter().zip(&prev).map(|(a, b)| (a - b).abs()).collect();
            let (joint, jump) = steps
                .iter()
                .copied()
                .enumerate()
                .fold((0, 0.0), |m, (j, s)| if s > m.1 { (j, s) } else { m });
            if jump > settings.max_joint_step_rad {
                return Err(FollowError::Jump {
                    waypoint,
                    joint,
                    jump_rad: jump,
                    threshold_rad: settings.max_joint_step_rad,
                });
            }
            dists.push((
                waypoint,
                joint,
                jump,
                steps.iter().map(|s| s * s).sum::<f64>().sqrt(),
            ));
        }
        out.push(q);
    }
    // MoveIt's relative test: no step may exceed `jump_factor` times the
    // mean step over the whole path.
    if settings.jump_factor > 0.0 && dists.len() > 1 {
        let mean = dists.iter().map(|d| d.3).sum::<f64>() / dists.len() as f64;
        let threshold = settings.jump_factor * mean;
        if let Some(&(waypoint, joint, jump_rad, _)) = dists.iter().find(|d| d.3 > threshold) {
            return Err(FollowError::Jump {
                waypoint,
                joint,
                jump_rad,
                threshold_rad: threshold,
            });
        }
    }
    Ok(out)
}

/// The joint path through the IK solutions of `base_T_tcp` as a clamped
/// cubic spline over chord length (consecutive duplicates dropped).
pub fn joint_path_from_poses(
    robot: &Robot,
    base_T_tcp: &[Isometry3<f64>],
    seed_rad: &Joints,
    settings: &FollowSettings,
) -> Result<JointSpline, FollowError> {
    let qs = follow_poses(robot, base_T_tcp, seed_rad, settings)?;
    let mut waypoints: Vec<Vec<f64>> = Vec::with_capacity(qs.len());
    for q in qs {
        let moved = waypoints
            .last()
            .map(|l| l.iter().zip(&q).any(|(a, b)| (a - b).abs() > 1e-12))
            .unwrap_or(true);
        if moved {
            waypoints.push(q.to_vec());
        }
    }
    Ok(JointSpline::new(
        &waypoints,
        None,
        SplineKind::ClampedCubic,
    )?)
}
