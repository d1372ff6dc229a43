//! Kinematics: forward kinematics, Jacobian and manipulability, closed-form
//! UR inverse kinematics, numeric IK for general chains, and choosing the
//! solution nearest to a seed.

mod forward;
mod numeric_ik;
mod ur_ik;
mod wrap;

pub use forward::{check_joints, manipulability, Jacobian};
pub use numeric_ik::{NumericIk, NumericIkReport};
pub use ur_ik::{ur_ik_raw, UrIkSolutions};
pub use wrap::{nearest_wrap, wrap_into_limits, wrap_variants};

use crate::robot::Joints;

/// Why a kinematics query failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum KinematicsError {
    /// The joint vector has the wrong number of entries.
    #[error("expected {expected} joint values, got {got}")]
    WrongDof {
        /// Joints of the robot.
        expected: usize,
        /// Values supplied.
        got: usize,
    },
    /// A joint value is NaN or infinite.
    #[error("joint {joint} value {value} is not finite")]
    NotFinite {
        /// Zero-based joint index.
        joint: usize,
        /// The offending value.
        value: f64,
    },
    /// The target pose contains NaN or infinite numbers.
    #[error("target pose is not finite")]
    PoseNotFinite,
    /// No configuration reaches the pose at all.
    #[error("pose unreachable: {reason}")]
    Unreachable {
        /// Which geometric condition failed.
        reason: &'static str,
    },
    /// Configurations reach the pose, but none lies inside the joint limits.
    #[error("pose reachable only outside the joint limits")]
    OutsideLimits,
    /// The numeric solver stopped without meeting its tolerance.
    #[error(
        "numeric IK did not converge: residual {pos_err_m:.3e} m / {rot_err_rad:.3e} rad after {iterations} iterations"
    )]
    NoConvergence {
        /// Remaining position error in metres.
        pos_err_m: f64,
        /// Remaining orientation error in radians.
        rot_err_rad: f64,
        /// Iterations spent.
        iterations: usize,
    },
}

/// Euclidean distance between two joint vectors in radians.
pub fn joint_distance(a: &Joints, b: &Joints) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

fn pose_is_finite(pose: &nalgebra::Isometry3<f64>) -> bool {
    pose.translation.vector.iter().all(|v| v.is_finite())
        && pose.rotation.coords.iter().all(|v| v.is_finite())
}

#[allow(non_snake_case)]
impl crate::robot::Robot {
    /// Every inverse-kinematics solution for the TCP pose `base_T_tcp`
    /// (closed form; up to 8), each joint wrapped to its representative
    /// nearest zero inside the limits. Solutions with a joint that has no
    /// representative inside its limits are dropped. For the ±2π variants
    /// of a solution use [`wrap_variants`].
    ///
    /// Chains without UR geometry have no closed form: they need a seed
    /// ([`crate::robot::Robot::ik_nearest`]), and this method reports
    /// `Unreachable { reason: "no closed form …" }`.
    pub fn ik_all(
        &self,
        base_T_tcp: &nalgebra::Isometry3<f64>,
    ) -> Result<Vec<Joints>, KinematicsError> {
        if !pose_is_finite(base_T_tcp) {
            return Err(KinematicsError::PoseNotFinite);
        }
        let Some(dh) = self.ur_dh else {
            return Err(KinematicsError::Unreachable {
                reason: "no closed form for this chain (use ik_nearest with a seed)",
            });
        };
        let base_T_flange = base_T_tcp * self.flange_T_tcp.inverse();
        let raw = ur_ik_raw(&dh, &base_T_flange, 0.0);
        if raw.is_empty() {
            return Err(KinematicsError::Unreachable {
                reason: "outside the arm's workspace",
            });
        }
        let inside: Vec<Joints> = raw
            .as_slice()
            .iter()
            .filter_map(|q| wrap_into_limits(q, &self.limits))
            .collect();
        if inside.is_empty() {
            return Err(KinematicsError::OutsideLimits);
        }
        Ok(inside)
    }

    /// The inverse-kinematics solution nearest to `seed_rad` (Euclidean in
    /// joint space) inside the limits, over all closed-form branches and
    /// their ±2π variants; chains without a closed form use [`NumericIk`]
    /// from the seed.
    pub fn ik_nearest(
        &self,
        base_T_tcp: &nalgebra::Isometry3<f64>,
        seed_rad: &[f64],
    ) -> Result<Joints, KinematicsError> {
        let seed = check_joints(seed_rad, self.dof())?;
        if !pose_is_finite(base_T_tcp) {
            return Err(KinematicsError::PoseNotFinite);
        }
        let Some(dh) = self.ur_dh else {
            // The solver may land a revolute joint a turn away from the
            // seed: take the ±2π variant nearest to it inside the limits.
            return NumericIk::default()
                .solve(self, base_T_tcp, &seed)
                .map(|r| nearest_wrap(&r.q_rad, &seed, &self.limits).unwrap_or(r.q_rad));
        };
        let base_T_flange = base_T_tcp * self.flange_T_tcp.inverse();
        // At the wrist singularity keep joint 6 where the seed has it.
        let raw = ur_ik_raw(&dh, &base_T_flange, seed[5]);
        if raw.is_empty() {
            return Err(KinematicsError::Unreachable {
                reason: "outside the arm's workspace",
            });
        }
        raw.as_slice()
            .iter()
            .filter_map(|q| nearest_wrap(q, &seed, &self.limits))
            .min_by(|a, b| joint_distance(a, &seed).total_cmp(&joint_distance(b, &seed)))
            .ok_or(KinematicsError::OutsideLimits)
    }
}
