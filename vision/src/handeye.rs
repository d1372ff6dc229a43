//! Camera → robot base transforms from a hand-eye calibration result.
//!
//! Eye-to-hand (static camera): the calibration gives `base_T_camera` directly.
//! Eye-in-hand (camera on the arm): it gives `flange_T_camera`, and
//! `base_T_camera = base_T_flange · flange_T_camera` at the moment of capture.

use crate::error::VisionError;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

/// A pose as written in JSON files: translation in metres, unit quaternion (x, y, z, w).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseJson {
    /// Translation in metres.
    pub translation_m: [f64; 3],
    /// Rotation as a unit quaternion, (x, y, z, w).
    pub rotation_xyzw: [f64; 4],
}

/// Largest translation component a pose file may hold, metres: far beyond
/// any cell, short of values that lose millimetres in f64 arithmetic.
pub const MAX_TRANSLATION_M: f64 = 1000.0;

/// How far from 1 a quaternion norm may be before it is rejected rather than renormalised.
const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;

impl PoseJson {
    /// Converts to an isometry, rejecting non-finite values, translation
    /// components beyond ±[`MAX_TRANSLATION_M`] and non-unit quaternions.
    pub fn to_isometry(&self, name: &str) -> Result<Isometry3<f64>, VisionError> {
        let bad = |reason: String| VisionError::Transform {
            name: name.to_string(),
            reason,
        };
        if self
            .translation_m
            .iter()
            .chain(&self.rotation_xyzw)
            .any(|v| !v.is_finite())
        {
            return Err(bad("contains a non-finite number".into()));
        }
        let [x, y, z, w] = self.rotation_xyzw;
        let q = Quaternion::new(w, x, y, z);
        if (q.norm() - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
            return Err(bad(format!("quaternion norm {:?} is not 1", q.norm())));
        }
        let [tx, ty, tz] = self.translation_m;
        if let Some(v) = self
            .translation_m
            .iter()
            .find(|v| v.abs() > MAX_TRANSLATION_M)
        {
            return Err(bad(format!(
                "translation component {v:?} m is beyond ±{MAX_TRANSLATION_M} m"
            )));
        }
        Ok(Isometry3::from_parts(
            Translation3::new(tx, ty, tz),
            UnitQuaternion::from_quaternion(q),
        ))
    }

    /// Converts from an isometry.
    pub fn from_isometry(pose: &Isometry3<f64>) -> Self {
        let t = pose.translation.vector;
        let q = pose.rotation.quaternion();
        Self {
            translation_m: [t.x, t.y, t.z],
            rotation_xyzw: [q.i, q.j, q.k, q.w],
        }
    }
}

/// The result of a hand-eye calibration (AX = ZB), as stored in JSON.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "mode", rename_all = "snake_case")]
#[allow(non_snake_case)] // frame names follow the project convention
pub enum HandEye {
    /// Static camera: Z of AX = ZB is the camera pose in the base frame.
    EyeToHand {
        /// Camera pose in the robot base frame.
        base_T_camera: PoseJson,
    },
    /// Camera on the flange: X of AX = ZB is the camera pose in the flange frame.
    EyeInHand {
        /// Camera pose in the flange frame.
        flange_T_camera: PoseJson,
    },
}

impl HandEye {
    /// Camera pose in the base frame; eye-in-hand needs the flange pose at capture time.
    pub fn base_t_camera(
        &self,
        base_T_flange: Option<&Isometry3<f64>>,
    ) -> Result<Isometry3<f64>, VisionError> {
        match self {
            Self::EyeToHand { base_T_camera } => base_T_camera.to_isometry("base_T_camera"),
            Self::EyeInHand { flange_T_camera } => {
                let flange_T_camera = flange_T_camera.to_isometry("flange_T_camera")?;
                let base_T_flange = base_T_flange.ok_or_else(|| VisionError::Transform {
                    name: "base_T_flange".into(),
                    reason: "an eye-in-hand camera needs the flange pose at capture time".into(),
                })?;
                Ok(base_T_flange * flange_T_camera)
            }
        }
    }
}

/// Pose of robot 2's base in robot 1's base frame, from one static camera seen by both.
#[allow(non_snake_case)] // frame names follow the project convention
pub fn base1_t_base2(
    base1_T_camera: &Isometry3<f64>,
    base2_T_camera: &Isometry3<f64>,
) -> Isometry3<f64> {
    base1_T_camera * base2_T_camera.inverse()
}

#[cfg(test)]
#[allow(non_snake_case)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Vector3};

    fn pose(t: [f64; 3], axis: Vector3<f64>, angle: f64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(t[0], t[1], t[2]),
            UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle),
        )
    }

    #[test]
    fn eye_in_hand_composes_flange_pose_with_calibration() {
        let base_T_flange = pose([0.4, -0.1, 0.5], Vector3::new(1.0, 0.2, 0.0), 2.0);
        let flange_T_camera = pose([0.0, 0.05, 0.08], Vector3::z(), 0.3);
        let he = HandEye::EyeInHand {
            flange_T_camera: PoseJson::from_isometry(&flange_T_camera),
        };
        let base_T_camera = he.base_t_camera(Some(&base_T_flange)).unwrap();
        // A point 1 m in front of the camera, mapped by hand: flange first, then base.
        let p_cam = Point3::new(0.0, 0.0, 1.0);
        let expected = base_T_flange.transform_point(&flange_T_camera.transform_point(&p_cam));
        assert!((base_T_camera.transform_point(&p_cam) - expected).norm() < 1e-12);
        assert!(he.base_t_camera(None).is_err());
    }

    #[test]
    fn non_unit_quaternion_is_rejected_with_its_name() {
        let p = PoseJson {
            translation_m: [0.0; 3],
            rotation_xyzw: [0.0, 0.0, 0.0, 2.0],
        };
        let e = p.to_isometry("base_T_camera").unwrap_err();
        assert!(e.to_string().contains("base_T_camera"), "{e}");
    }

    #[test]
    fn a_translation_beyond_any_cell_is_rejected_with_its_name() {
        let p = PoseJson {
            translation_m: [1e308, 0.0, 0.0],
            rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
        };
        let e = p.to_isometry("base_T_camera").unwrap_err().to_string();
        assert!(
            e.contains("`base_T_camera`") && e.contains("1e308 m"),
            "{e}"
        );
        let near = PoseJson {
            translation_m: [999.0, 0.0, 0.0],
            ..p
        };
        assert!(near.to_isometry("base_T_camera").is_ok());
    }

    #[test]
    fn two_robots_sharing_a_camera_agree_on_a_point() {
        let b1_T_c = pose([1.0, 0.0, 1.2], Vector3::x(), 3.0);
        let b2_T_c = pose([-0.5, 0.8, 1.1], Vector3::new(1.0, 1.0, 0.0), 2.5);
        let b1_T_b2 = base1_t_base2(&b1_T_c, &b2_T_c);
        let p_cam = Point3::new(0.1, -0.2, 0.9);
        let via_2 = b1_T_b2.transform_point(&b2_T_c.transform_point(&p_cam));
        assert!((via_2 - b1_T_c.transform_point(&p_cam)).norm() < 1e-12);
    }

    #[test]
    fn json_round_trip_keeps_the_mode() {
        let he = HandEye::EyeToHand {
            base_T_camera: PoseJson::from_isometry(&pose([1.0, 2.0, 3.0], Vector3::y(), 0.5)),
        };
        let text = serde_json::to_string(&he).unwrap();
        assert!(text.contains("\"mode\":\"eye_to_hand\""), "{text}");
        let back = serde_json::from_str::<HandEye>(&text).unwrap();
        let (a, b) = (
            back.base_t_camera(None).unwrap(),
            he.base_t_camera(None).unwrap(),
        );
        assert!((a.to_homogeneous() - b.to_homogeneous()).norm() < 1e-12);
    }
}
