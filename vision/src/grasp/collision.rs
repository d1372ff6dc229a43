//! Approach collision check: the gripper moving in along the grasp's z axis
//! must clear the bin walls and everything else the depth image shows.

use super::Gripper;
use crate::camera::{BinGeometry, Intrinsics};
use crate::depth::DepthImage;
use crate::error::VisionError;
use nalgebra::{Isometry3, Point3, Translation3, Vector3};
use serde::{Deserialize, Serialize};

/// Why a grasp cannot be executed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InvalidReason {
    /// The gripper would hit a bin wall on the way in.
    BinWall,
    /// The gripper would hit other objects (points of the depth image) on the way in.
    Clutter,
    /// The approach is tilted further from vertical than the robot allows.
    ApproachTooSteep,
    /// The object is wider than the parallel gripper opens.
    OpeningTooWide,
    /// Something lies on the parcel's face (parcel mode).
    Covered,
}

impl InvalidReason {
    /// A sentence for people.
    pub fn describe(self) -> &'static str {
        match self {
            Self::BinWall => "gripper collides with a bin wall during approach",
            Self::Clutter => "gripper collides with neighbouring objects during approach",
            Self::ApproachTooSteep => "approach direction is tilted beyond the allowed angle",
            Self::OpeningTooWide => "object is wider than the gripper's maximum opening",
            Self::Covered => "another parcel lies on the face",
        }
    }
}

/// The bin walls as oriented boxes in the camera frame.
#[derive(Debug, Clone)]
pub struct BinWalls {
    /// (wall_T_camera, half extents in metres) per wall.
    walls: Vec<(Isometry3<f64>, [f64; 3])>,
}

impl BinWalls {
    /// Builds the walls from the camera JSON's bin description.
    pub fn new(bin: &BinGeometry) -> Result<Self, VisionError> {
        let camera_T_bin = bin.camera_T_bin.to_isometry("bin.camera_T_bin")?;
        let geometry = crate::scene::objects::Bin {
            inner_length_m: bin.inner_length_m,
            inner_width_m: bin.inner_width_m,
            wall_height_m: bin.wall_height_m,
            wall_thickness_m: bin.wall_thickness_m,
        };
        let walls = geometry
            .walls()
            .iter()
            .map(|(c, h)| {
                let camera_T_wall = camera_T_bin * Translation3::new(c.x, c.y, c.z);
                (camera_T_wall.inverse(), *h)
            })
            .collect();
        Ok(Self { walls })
    }

    /// Distance from a camera-frame point to the nearest wall, metres (0 inside).
    pub fn distance_m(&self, p: &Point3<f64>) -> f64 {
        self.walls
            .iter()
            .map(|(wall_T_camera, h)| {
                let q = wall_T_camera.transform_point(p);
                let d = Vector3::new(
                    (q.x.abs() - h[0]).max(0.0),
                    (q.y.abs() - h[1]).max(0.0),
                    (q.z.abs() - h[2]).max(0.0),
                );
                d.norm()
            })
            .fold(f64::INFINITY, f64::min)
    }
}

/// Clearance above the grasp point before depth points count as obstacles, metres.
pub const CLUTTER_CLEARANCE_M: f64 = 0.004;
/// Obstacle points tolerated inside the gripper volume (noise, flying pixels).
pub const CLUTTER_POINT_TOLERANCE: usize = 12;

/// Checks the approach of `gripper` to `camera_T_grasp` (z = approach, into the object).
///
/// `object_half_width_m` is the half width across the grasp x axis (parallel
/// gripper fingers go down beside it to `finger_depth_m` below the grasp point).
#[allow(clippy::too_many_arguments)]
pub fn check_approach(
    camera_T_grasp: &Isometry3<f64>,
    gripper: &Gripper,
    object_half_width_m: f64,
    finger_depth_m: f64,
    up_camera: &Vector3<f64>,
    max_tilt_rad: f64,
    walls: Option<&BinWalls>,
    depth: &DepthImage,
    k: &Intrinsics,
) -> Result<(), InvalidReason> {
    let z = camera_T_grasp.rotation * Vector3::z();
    let x = camera_T_grasp.rotation * Vector3::x();
    let y = camera_T_grasp.rotation * Vector3::y();
    let p = Point3::from(camera_T_grasp.translation.vector);
    let out = -z;
    if out.dot(up_camera).clamp(-1.0, 1.0).acos() > max_tilt_rad {
        return Err(InvalidReason::ApproachTooSteep);
    }
    // Volumes as (centre offset along x, half width along x, half width along y, z range).
    let tool_length_m = gripper.length_m();
    let volumes: Vec<(f64, f64, f64, f64, f64, bool)> = match *gripper {
        Gripper::Suction { tool_radius_m, .. } => {
            vec![(
                0.0,
                tool_radius_m,
                tool_radius_m,
                CLUTTER_CLEARANCE_M,
                tool_length_m,
                true,
            )]
        }
        Gripper::Parallel {
            max_opening_m,
            finger_width_m,
            finger_thickness_m,
            ..
        } => {
            if 2.0 * object_half_width_m + 0.01 > max_opening_m {
                return Err(InvalidReason::OpeningTooWide);
            }
            let off = object_half_width_m + 0.005 + finger_thickness_m / 2.0;
            [-off, off]
                .iter()
                .map(|o| {
                    (
                        *o,
                        finger_thickness_m / 2.0,
                        finger_width_m / 2.0,
                        -finger_depth_m,
                        tool_length_m,
                        false,
                    )
                })
                .collect()
        }
    };
    if let Some(walls) = walls {
        for &(cx, hx, hy, h0, h1, _) in &volumes {
            let r = hx.max(hy);
            let mut s = h0.max(0.0);
            while s <= h1 {
                let q = p + x * cx + out * s;
                if walls.distance_m(&q) < r {
                    return Err(InvalidReason::BinWall);
                }
                s += 0.005;
            }
        }
    }
    // Pixels the volumes can project into.
    let mut u0 = f64::INFINITY;
    let mut v0 = f64::INFINITY;
    let mut u1 = f64::NEG_INFINITY;
    let mut v1 = f64::NEG_INFINITY;
    for &(cx, hx, hy, h0, h1, _) in &volumes {
        for s in [h0, h1] {
            for (sx, sy) in [(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)] {
                let q = p + x * (cx + sx * hx) + y * (sy * hy) + out * s;
                if let Some((u, v)) = k.project(&q) {
                    u0 = u0.min(u);
                    v0 = v0.min(v);
                    u1 = u1.max(u);
                    v1 = v1.max(v);
                }
            }
        }
    }
    if !u0.is_finite() {
        return Ok(());
    }
    let c0 = u0.floor().max(0.0) as u32;
    let r0 = v0.floor().max(0.0) as u32;
    let c1 = (u1.ceil().max(0.0) as u32).min(k.width);
    let r1 = (v1.ceil().max(0.0) as u32).min(k.height);
    let mut hits = 0usize;
    for row in r0..r1 {
        for col in c0..c1 {
            let d = depth.at(col, row);
            if d <= 0.0 {
                continue;
            }
            let q = k.deproject_pixel(col, row, f64::from(d)) - p;
            let (qx, qy, qh) = (q.dot(&x), q.dot(&y), q.dot(&out));
            for &(cx, hx, hy, h0, h1, round) in &volumes {
                let inside = if round {
                    ((qx - cx).powi(2) + qy * qy).sqrt() < hx
                } else {
                    (qx - cx).abs() < hx && qy.abs() < hy
                };
                if inside && qh > h0 && qh < h1 {
                    hits += 1;
                }
            }
        }
    }
    if hits > CLUTTER_POINT_TOLERANCE {
        return Err(InvalidReason::Clutter);
    }
    Ok(())
}
