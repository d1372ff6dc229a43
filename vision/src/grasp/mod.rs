//! Grasp pose estimation from a depth image.
//!
//! Pipeline: segment the depth image into smooth regions ([`segment`]), take
//! them from the top of the pile down, classify each from its geometry
//! (a plane of the can's broad-face size, or a cylinder of the bottle's
//! radius and body length, [`fit`]), build the grasp pose, and check the
//! approach against the bin walls and the neighbouring objects
//! ([`collision`]). External detection boxes ([`detections`]) can restrict
//! and label the regions. [`parallel`] is the 2-D transparent-bottle
//! pipeline for a parallel gripper; [`parcel`] the table-difference parcel mode.
//!
//! Grasp frame: z is the approach direction (pointing into the object), the
//! position is on the object's surface. For bottles y runs along the long
//! axis towards the neck and x is the parallel gripper's closing direction;
//! for cans y runs along the long side of the face grasped (for a can
//! standing on a narrow side, grasped by a parallel second tool, x closes
//! across the broad faces). A bottle standing on its base, grasped by the
//! neck with the second tool, is approached along its axis, x closing
//! along the image x axis as seen on its shoulder's plane.

pub mod collision;
pub mod detections;
pub mod fit;
pub mod parallel;
pub mod parcel;
pub mod segment;

use crate::camera::Intrinsics;
use crate::depth::DepthImage;
use crate::handeye::PoseJson;
use crate::scene::objects::{BottleModel, ObjectClass, CAN_HALF_EXTENTS_M};
use collision::{check_approach, BinWalls, InvalidReason};
use detections::Detection;
use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// The gripper that will execute the grasp.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Gripper {
    /// Vacuum suction cup on a cylindrical tool.
    Suction {
        /// Radius of the cup's sealing lip, metres.
        cup_radius_m: f64,
        /// Radius of the tool body behind the cup, metres.
        tool_radius_m: f64,
        /// Length of the tool that must clear obstacles, metres.
        tool_length_m: f64,
    },
    /// Two-finger parallel gripper (Robotiq 2F-140 class).
    Parallel {
        /// Largest opening between the fingers, metres.
        max_opening_m: f64,
        /// Finger width along the grasp y axis, metres.
        finger_width_m: f64,
        /// Finger thickness along the closing (x) axis, metres.
        finger_thickness_m: f64,
        /// Finger length that must clear obstacles, metres.
        finger_length_m: f64,
    },
}

/// Which kind of tool executes a grasp.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Tool {
    /// A suction cup.
    Suction,
    /// A two-finger parallel gripper.
    Parallel,
}

impl Gripper {
    /// The kind of tool.
    pub fn tool(&self) -> Tool {
        match self {
            Self::Suction { .. } => Tool::Suction,
            Self::Parallel { .. } => Tool::Parallel,
        }
    }

    /// A Schmalz-class suction gripper: 15 mm cup on a 20 mm radius tool.
    pub const SUCTION: Self = Self::Suction {
        cup_radius_m: 0.015,
        tool_radius_m: 0.020,
        tool_length_m: 0.25,
    };

    /// A Robotiq 2F-140 class parallel gripper.
    pub const PARALLEL: Self = Self::Parallel {
        max_opening_m: 0.140,
        finger_width_m: 0.022,
        finger_thickness_m: 0.012,
        finger_length_m: 0.20,
    };

    /// Length of the volume that must clear obstacles, metres.
    pub fn length_m(&self) -> f64 {
        match self {
            Self::Suction { tool_length_m, .. } => *tool_length_m,
            Self::Parallel {
                finger_length_m, ..
            } => *finger_length_m,
        }
    }
}

/// Parameters of the estimator; the object models are prior knowledge, not ground truth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EstimatorConfig {
    /// The bottle model.
    pub bottle: BottleModel,
    /// Half extents of the can, metres.
    pub can_half_extents_m: [f64; 3],
    /// The gripper.
    pub gripper: Gripper,
    /// A parallel gripper the cell carries beside a suction `gripper` (a
    /// tool changer or a dual tool, as the seed's cell has a Robotiq 2F-140
    /// beside its Schmalz cup). It is used only where `gripper` finds no
    /// valid grasp, for a can standing on a narrow side (its top face is
    /// too narrow for a cup; the fingers close across the broad faces from
    /// above) and a bottle standing on its base (the neck is narrower than
    /// the cup; the fingers close across it from above): [`Tool::Parallel`]
    /// grasps. Ignored unless `gripper` is a suction cup and this a
    /// parallel gripper.
    #[serde(default)]
    pub second_tool: Option<Gripper>,
    /// Expected depth noise σ at 1 m of the sensor, metres (scales with z²).
    pub sigma_at_1m_m: f64,
    /// Largest tilt of the approach from vertical, radians.
    pub max_tilt_rad: f64,
    /// Tolerance on measured object dimensions, metres.
    pub size_tolerance_m: f64,
    /// Regions examined, from the top of the pile down, before giving up.
    pub max_candidates: usize,
}

impl EstimatorConfig {
    /// The parallel gripper that grasps a can standing on a narrow side:
    /// `second_tool`, when it is a parallel gripper beside a suction cup.
    pub fn edge_gripper(&self) -> Option<Gripper> {
        edge_gripper(&self.gripper, self.second_tool)
    }
}

/// The gripper that grasps a can standing on a narrow side, for a cell
/// with `gripper` and `second_tool` ([`EstimatorConfig::edge_gripper`]).
pub fn edge_gripper(gripper: &Gripper, second_tool: Option<Gripper>) -> Option<Gripper> {
    match (gripper.tool(), second_tool) {
        (Tool::Suction, Some(g)) if g.tool() == Tool::Parallel => Some(g),
        _ => None,
    }
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self {
            bottle: BottleModel::HALF_LITRE,
            can_half_extents_m: CAN_HALF_EXTENTS_M,
            gripper: Gripper::SUCTION,
            second_tool: None,
            sigma_at_1m_m: 60e-6,
            max_tilt_rad: 60f64.to_radians(),
            size_tolerance_m: 0.008,
            max_candidates: 40,
        }
    }
}

/// One estimated grasp.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Grasp {
    /// Object class.
    pub class: ObjectClass,
    /// Grasp pose in the camera frame (z = approach into the object).
    pub camera_T_grasp: Isometry3<f64>,
    /// Whether the approach is collision free.
    pub valid: bool,
    /// Why not, when invalid.
    pub reason: Option<InvalidReason>,
    /// Higher is better (height of the grasp point above the pile's lowest, metres).
    pub score: f64,
    /// The tool that executes it.
    pub tool: Tool,
    /// Gripper opening for a parallel gripper, metres.
    pub opening_width_m: Option<f64>,
    /// Image pixel of the grasp point, in the camera file's convention
    /// (OpenCV's: pixel centres at integers).
    pub pixel: [f64; 2],
}

/// Everything the estimator may look at for one frame.
pub struct Frame<'a> {
    /// The depth image.
    pub depth: &'a DepthImage,
    /// Its intrinsics.
    pub intrinsics: &'a Intrinsics,
    /// The bin walls in the camera frame, if picking from a bin.
    pub walls: Option<&'a BinWalls>,
    /// World "up" in the camera frame (from hand-eye), or -z for an overhead camera.
    pub up_camera: Vector3<f64>,
    /// Optional detector boxes.
    pub detections: Option<&'a [Detection]>,
}

/// Regions with more pixels than this many times the largest object's
/// projected area (at the region's nearest depth) are skipped.
const MAX_REGION_AREA_FACTOR: f64 = 1.6;

/// A class-specific geometric hypothesis for one region.
struct Hypothesis {
    class: ObjectClass,
    camera_T_grasp: Isometry3<f64>,
    half_width_m: f64,
    finger_depth_m: f64,
    /// For a can face: where else on it a suction cup may go.
    face: Option<FaceArea>,
    /// For the second tool ([`EstimatorConfig::edge_gripper`]): a can
    /// standing on a narrow side, or a bottle standing on its base.
    edge: bool,
    /// A can face partly hidden under something lying on it: grasped only
    /// where no other grasp is valid.
    covered: bool,
}

/// How far a parallel gripper's fingers reach below the top face of a can
/// standing on a narrow side, metres (its pads close on the broad faces).
pub const EDGE_FINGER_DEPTH_M: f64 = 0.025;

/// The part of a can face a suction cup may be placed on, around the face
/// centre: offsets along the long and short axes that keep the cup's lip on
/// the measured (visible) face and on the model face with a margin.
#[derive(Debug, Clone, Copy)]
struct FaceArea {
    long_axis: Vector3<f64>,
    short_axis: Vector3<f64>,
    /// Allowed offsets of the cup centre along the long axis, metres.
    long_m: (f64, f64),
    /// Allowed offsets along the short axis, metres.
    short_m: (f64, f64),
    /// Plane distance within which the lip's probes must find the face, metres.
    tol_m: f64,
}

/// Margin between the cup's lip and the face's edge, metres.
const CUP_EDGE_MARGIN_M: f64 = 0.005;
/// Step of the off-centre cup positions tried on a can face, metres.
const CUP_OFFSET_STEP_M: f64 = 0.005;
/// Probes around the cup's lip that must find the face plane.
const CUP_LIP_PROBES: usize = 12;

impl FaceArea {
    /// Offsets (long, short) to try, nearest the centre first (the centre excluded).
    fn offsets(&self) -> Vec<(f64, f64)> {
        let steps = |(lo, hi): (f64, f64)| -> Vec<f64> {
            let n0 = (lo / CUP_OFFSET_STEP_M).ceil() as i64;
            let n1 = (hi / CUP_OFFSET_STEP_M).floor() as i64;
            (n0..=n1).map(|n| n as f64 * CUP_OFFSET_STEP_M).collect()
        };
        let (ls, ss) = (steps(self.long_m), steps(self.short_m));
        let mut v: Vec<(f64, f64)> = ls
            .iter()
            .flat_map(|l| ss.iter().map(move |s| (*l, *s)))
            .filter(|(l, s)| l.abs() + s.abs() > 1e-9)
            .collect();
        v.sort_by(|a, b| a.0.hypot(a.1).total_cmp(&b.0.hypot(b.1)));
        v
    }

    /// Whether every probe around a lip of radius `r` centred at `q` finds
    /// the face plane (through `q`, normal `n`): the cup can seal there.
    fn lip_on_face(&self, frame: &Frame<'_>, q: &Point3<f64>, n: &Vector3<f64>, r: f64) -> bool {
        let k = frame.intrinsics;
        (0..CUP_LIP_PROBES).all(|i| {
            let a = std::f64::consts::TAU * i as f64 / CUP_LIP_PROBES as f64;
            let pr = q + (self.long_axis * a.cos() + self.short_axis * a.sin()) * r;
            let Some((c, row)) = k.pixel_of(&pr) else {
                return false;
            };
            let d = f64::from(frame.depth.at(c, row));
            d > 0.0 && (k.deproject_pixel(c, row, d) - q).dot(n).abs() < self.tol_m
        })
    }
}

/// Why a region yields no grasp hypothesis (see [`explain`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Refusal {
    /// Far larger than any object could appear: floor or wall.
    TooLarge,
    /// No plane fits the region well enough for a can face.
    PlaneFit,
    /// The face's spans do not match the can's (full, or one end covered):
    /// measured long and short side, metres (erosion included).
    FaceSize {
        /// Measured extent along the first principal axis, metres.
        long_m: f64,
        /// Measured extent along the second principal axis, metres.
        short_m: f64,
    },
    /// Fewer pixels than the face rectangle implies: something covers it.
    FaceCoverage {
        /// Inlier pixels over the rectangle's expected pixels.
        fraction: f64,
    },
    /// No cylinder of the bottle's radius fits the region well enough.
    CylinderFit,
    /// The cylinder's length is not the bottle body's, metres measured.
    BodyLength {
        /// Measured body length, metres (erosion included).
        length_m: f64,
    },
    /// No clear neck at exactly one end (probe hits at the two ends).
    Neck {
        /// Probes that found a neck at the end with more.
        more: usize,
        /// Probes at the other end.
        fewer: usize,
    },
}

impl Refusal {
    /// A short name for reports.
    pub fn name(&self) -> &'static str {
        match self {
            Self::TooLarge => "region too large",
            Self::PlaneFit => "plane fit",
            Self::FaceSize { .. } => "face size",
            Self::FaceCoverage { .. } => "face coverage",
            Self::CylinderFit => "cylinder fit",
            Self::BodyLength { .. } => "body length",
            Self::Neck { .. } => "neck",
        }
    }
}

fn frame_from_axes(
    p: &Point3<f64>,
    x: Vector3<f64>,
    y: Vector3<f64>,
    z: Vector3<f64>,
) -> Isometry3<f64> {
    let rot = Rotation3::from_basis_unchecked(&[x, y, z]);
    Isometry3::from_parts(
        Translation3::from(p.coords),
        UnitQuaternion::from_rotation_matrix(&rot),
    )
}

/// Points of a region, at most `max_points` (evenly strided).
fn region_points(
    depth: &DepthImage,
    k: &Intrinsics,
    pixels: &[u32],
    max_points: usize,
) -> Vec<Point3<f64>> {
    let stride = pixels.len().div_ceil(max_points).max(1);
    pixels
        .iter()
        .step_by(stride)
        .map(|&i| {
            let (c, r) = (i % depth.width, i / depth.width);
            k.deproject_pixel(c, r, f64::from(depth.data_m[i as usize]))
        })
        .collect()
}

/// Is there a neck surface where the bottle's neck would be beyond axial position `t_end`?
/// Neck probes (of 9, every 4 mm along the neck) that must find the neck surface.
const MIN_NECK_PROBES: usize = 5;
/// The probes beyond the bottom end may find a neck-like surface at most
/// once for every this many hits at the neck end: a neighbour touching the
/// bottom end looks like a neck to a few probes, a real neck to nearly all.
const NECK_HITS_PER_OTHER_END_HIT: usize = 3;

fn neck_evidence(
    frame: &Frame<'_>,
    axis_point: &Point3<f64>,
    axis: &Vector3<f64>,
    t_end: f64,
    dir: f64,
    bottle: &BottleModel,
    tol_m: f64,
) -> usize {
    let up = (frame.up_camera - axis * frame.up_camera.dot(axis)).normalize();
    let mut hits = 0;
    let mut s = 0.008;
    while s < bottle.neck_length_m - 0.004 {
        let q = axis_point + axis * (t_end + dir * s) + up * bottle.neck_radius_m;
        if let Some((c, r)) = frame.intrinsics.pixel_of(&q) {
            let d = f64::from(frame.depth.at(c, r));
            if d > 0.0 {
                let measured = frame.intrinsics.deproject_pixel(c, r, d);
                // Compare along the viewing ray: the neck top must be where the model says.
                if (measured - q).norm() < tol_m + 0.003 {
                    hits += 1;
                }
            }
        }
        s += 0.004;
    }
    hits
}

/// Sectors around a standing bottle's shoulder, and how many of them may
/// hold none of it (off the optical axis the neck hides the inner part of
/// the ring's far side, and what is left there is a few millimetres wide).
const SHOULDER_SECTORS: usize = 12;
/// Sectors of [`SHOULDER_SECTORS`] that may be empty.
const MAX_EMPTY_SHOULDER_SECTORS: usize = 2;
/// Sectors whose outermost points are the shoulder's rim.
const RIM_SECTORS: usize = 36;

/// Which of `n` equal sectors around the origin `d` lies in.
fn sector_of(d: &Vector2<f64>, n: usize) -> usize {
    let a = (d.y.atan2(d.x) + std::f64::consts::PI) / std::f64::consts::TAU;
    ((a * n as f64) as usize).min(n - 1)
}
/// Probes on the top of a standing bottle's neck: its centre and 4 around
/// it, [`NECK_TOP_PROBE_RADIUS_M`] out.
const NECK_TOP_PROBES: usize = 5;
/// Neck-top probes of [`NECK_TOP_PROBES`] that must find it.
const MIN_NECK_TOP_HITS: usize = 4;
/// Radius of the outer neck-top probes, metres.
const NECK_TOP_PROBE_RADIUS_M: f64 = 0.006;
/// How far a parallel gripper's fingers reach down a standing bottle's
/// neck from its top, metres (the neck is 45 mm long; they stay clear of
/// the shoulder).
pub const NECK_FINGER_DEPTH_M: f64 = 0.025;

/// Distance from a fitted plane within which a point lies on it, metres,
/// at depth noise `sigma_m`.
fn plane_tolerance_m(sigma_m: f64) -> f64 {
    0.0015 + 3.0 * sigma_m
}

/// A flat region: the plane through `pts` (robust refit), its inliers and
/// its normal turned up, when the fit is tight (RMS below 0.5 mm + 1.5 σ)
/// and holds at least half the points (a side face merged into the region
/// is shed by the inlier band).
fn flat_region(
    frame: &Frame<'_>,
    pts: &[Point3<f64>],
    sigma_m: f64,
) -> Option<(fit::PlaneFit, Vec<Point3<f64>>, Vector3<f64>)> {
    let (plane, inliers) = fit::fit_plane(pts, plane_tolerance_m(sigma_m))?;
    if plane.rms_m > 0.0005 + 1.5 * sigma_m || plane.inlier_fraction < 0.5 {
        return None;
    }
    let n = if plane.normal.dot(&frame.up_camera) < 0.0 {
        -plane.normal
    } else {
        plane.normal
    };
    Some((plane, inliers, n))
}

/// A bottle standing on its base, for the parallel second tool: the region
/// is its shoulder, a flat ring around the neck, seen whole (inner and
/// outer radius those of the neck and the body, after the border the
/// crease test takes, within the size tolerance, about a centre fitted to
/// its rim; all but [`MAX_EMPTY_SHOULDER_SECTORS`] of [`SHOULDER_SECTORS`]
/// sectors around it holding part of it), and the
/// neck's top is where the model puts it, a neck length above the ring's
/// plane ([`MIN_NECK_TOP_HITS`] of [`NECK_TOP_PROBES`] probes). The grasp is
/// at the neck's top, approaching along the axis, the fingers closing
/// across the neck [`NECK_FINGER_DEPTH_M`] down.
fn try_standing_bottle(
    frame: &Frame<'_>,
    pts: &[Point3<f64>],
    cfg: &EstimatorConfig,
    sigma_m: f64,
) -> Option<Hypothesis> {
    cfg.edge_gripper()?;
    let b = &cfg.bottle;
    let plane_tol_m = plane_tolerance_m(sigma_m);
    let (plane, inliers, n) = flat_region(frame, pts, sigma_m)?;
    let (u, v) = fit::orthonormal_pair(&n);
    let xy: Vec<Vector2<f64>> = inliers
        .iter()
        .map(|p| {
            let d = p - plane.centroid;
            Vector2::new(d.dot(&u), d.dot(&v))
        })
        .collect();
    // The centre from the outer rim: off the optical axis the neck hides
    // the far side of the ring's inner part, which pulls the centroid
    // towards the camera; the rim stays in view.
    let mut centre = Vector2::zeros();
    for _ in 0..2 {
        let mut rim = [None::<Vector2<f64>>; RIM_SECTORS];
        for p in &xy {
            let d = p - centre;
            let s = sector_of(&d, RIM_SECTORS);
            if rim[s].is_none_or(|q: Vector2<f64>| (q - centre).norm() < d.norm()) {
                rim[s] = Some(*p);
            }
        }
        let rim: Vec<Vector2<f64>> = rim.iter().flatten().copied().collect();
        centre = fit::circle_centre(&rim)?;
    }
    let c = plane.centroid + u * centre.x + v * centre.y;
    let erosion_m = 2.0 * segment::BORDER_EROSION_PX * c.z / frame.intrinsics.fx;
    let (mut r_min, mut r_max) = (f64::INFINITY, 0.0f64);
    let mut sectors = [false; SHOULDER_SECTORS];
    for p in &xy {
        let d = p - centre;
        r_min = r_min.min(d.norm());
        r_max = r_max.max(d.norm());
        sectors[sector_of(&d, SHOULDER_SECTORS)] = true;
    }
    let tol = cfg.size_tolerance_m;
    let ring = (r_max + erosion_m / 2.0 - b.body_radius_m).abs() <= tol
        && (r_min - erosion_m / 2.0 - b.neck_radius_m).abs() <= tol
        && sectors.iter().filter(|s| **s).count() + MAX_EMPTY_SHOULDER_SECTORS >= SHOULDER_SECTORS;
    if !ring {
        return None;
    }
    let top = c + n * b.neck_length_m;
    let k = frame.intrinsics;
    let hits = (0..NECK_TOP_PROBES)
        .filter(|&i| {
            let q = if i == 0 {
                top
            } else {
                let a = std::f64::consts::TAU * i as f64 / (NECK_TOP_PROBES - 1) as f64;
                top + (u * a.cos() + v * a.sin()) * NECK_TOP_PROBE_RADIUS_M
            };
            let Some((col, row)) = k.pixel_of(&q) else {
                return false;
            };
            let d = f64::from(frame.depth.at(col, row));
            d > 0.0 && (k.deproject_pixel(col, row, d) - q).norm() < plane_tol_m + 0.003
        })
        .count();
    if hits < MIN_NECK_TOP_HITS {
        return None;
    }
    let z = -n;
    // The fingers close along the image x axis as seen on the ring's plane.
    let x = (Vector3::x() - n * n.x).normalize();
    let y = z.cross(&x);
    Some(Hypothesis {
        class: ObjectClass::Bottle,
        camera_T_grasp: frame_from_axes(&top, x, y, z),
        half_width_m: b.neck_radius_m,
        finger_depth_m: NECK_FINGER_DEPTH_M,
        face: None,
        edge: true,
        covered: false,
    })
}

fn try_bottle(
    frame: &Frame<'_>,
    pts: &[Point3<f64>],
    cfg: &EstimatorConfig,
    sigma_m: f64,
) -> Result<Hypothesis, Refusal> {
    let b = &cfg.bottle;
    let inlier = 0.0015 + 3.0 * sigma_m;
    let fit = fit::fit_cylinder(pts, b.body_radius_m, &(-frame.up_camera), inlier)
        .ok_or(Refusal::CylinderFit)?;
    if fit.rms_m > 0.0006 + 1.5 * sigma_m || fit.inlier_fraction < 0.75 {
        return Err(Refusal::CylinderFit);
    }
    let (a, c) = (fit.axis, fit.axis_point);
    let (mut t0, mut t1) = (f64::INFINITY, f64::NEG_INFINITY);
    for p in pts {
        let d = p - c;
        let q = d - a * d.dot(&a);
        if (q.norm() - b.body_radius_m).abs() < inlier {
            let t = d.dot(&a);
            t0 = t0.min(t);
            t1 = t1.max(t);
        }
    }
    let erosion_m = 2.0 * segment::BORDER_EROSION_PX * c.z / frame.intrinsics.fx;
    if ((t1 - t0) - (b.body_length_m - erosion_m)).abs() > cfg.size_tolerance_m {
        return Err(Refusal::BodyLength {
            length_m: t1 - t0 + erosion_m,
        });
    }
    let tol = 0.0015 + 3.0 * sigma_m;
    let neck_hi = neck_evidence(frame, &c, &a, t1, 1.0, b, tol);
    let neck_lo = neck_evidence(frame, &c, &a, t0, -1.0, b, tol);
    // A flipped bottle is a 180° error: demand a clear neck at one end only.
    let (more, fewer) = (neck_hi.max(neck_lo), neck_hi.min(neck_lo));
    if more < MIN_NECK_PROBES || fewer * NECK_HITS_PER_OTHER_END_HIT > more {
        return Err(Refusal::Neck { more, fewer });
    }
    let axis_to_neck = if neck_hi > neck_lo { a } else { -a };
    let centre = c + a * ((t0 + t1) / 2.0);
    let n_out = (frame.up_camera - axis_to_neck * frame.up_camera.dot(&axis_to_neck)).normalize();
    let p = centre + n_out * b.body_radius_m;
    let z = -n_out;
    let y = axis_to_neck;
    let x = y.cross(&z);
    Ok(Hypothesis {
        class: ObjectClass::Bottle,
        camera_T_grasp: frame_from_axes(&p, x, y, z),
        half_width_m: b.body_radius_m,
        finger_depth_m: b.body_radius_m,
        face: None,
        edge: false,
        covered: false,
    })
}

/// Shortest visible span of a covered can face side, as a fraction of its length.
const MIN_COVERED_SPAN_FRACTION: f64 = 0.4;
/// Share of its rectangle a can face must fill unless the rest is shown
/// hidden under a cover ([`ModelFaceSamples::hidden_under_cover`]).
const MIN_FACE_COVERAGE: f64 = 0.88;
/// Samples along the long and the short side of the model face.
const MODEL_FACE_SAMPLES: (usize, usize) = (13, 9);
/// Inset of the model face's samples from its sides, metres (the placed
/// face may be a few millimetres off, and its border pixels slope away).
const MODEL_FACE_INSET_M: f64 = 0.008;
/// Smallest share of the model face's samples that must find its plane
/// for a face hidden in part under a cover.
const MIN_HIDDEN_FACE_ON_FRACTION: f64 = 0.5;
/// Largest share of the samples that may find neither the plane nor a
/// cover above it (something below the plane, or between it and the
/// cover height), or no depth.
const MAX_HIDDEN_FACE_STRAY_FRACTION: f64 = 0.03;
/// Distance beyond the model face's sides of [`FaceSpans::drops_around`]'s
/// probes, metres.
const MODEL_FACE_GAP_M: f64 = 0.006;
/// Smallest share of the probes around a face hidden in part under a cover
/// that must find the surface [`COVER_HEIGHT_M`] or more below it.
const MIN_COVERED_FACE_DROP_FRACTION: f64 = 0.25;
/// Height above the face plane from which a point outside it covers the face, metres.
const COVER_HEIGHT_M: f64 = 0.005;
/// Probes along each side of a can face for a covering object.
const COVER_PROBES: usize = 5;

/// One plane region of a can hypothesis, for locating its face centre.
struct FaceSpans<'a, 'f> {
    frame: &'a Frame<'f>,
    centre: Point3<f64>,
    normal: Vector3<f64>,
    tol_m: f64,
    /// Distance from the plane within which a point is on the face, metres.
    plane_tol_m: f64,
}

/// What the crease test takes off a plane region at `p` along its in-plane
/// axis `e`, both sides together, metres, for the sides that run along `f`.
///
/// The wide test marks a pixel whose neighbour [`segment::WIDE_STEP`]
/// pixels away along the image x or y lies across the side, so it removes
/// `BORDER_EROSION_PX · max(|n_x|, |n_y|)` pixels across a side whose image
/// normal is `n` (fewer across a side running diagonally in the image). On
/// the face that is longer by the foreshortening of `e` in the image: a face
/// tilted away from the camera loses more of its length than one seen head-on.
pub fn border_erosion_m(
    k: &Intrinsics,
    p: &Point3<f64>,
    e: &Vector3<f64>,
    f: &Vector3<f64>,
) -> f64 {
    // Image displacement, pixels per metre, of a step along `v` at `p`.
    let image = |v: &Vector3<f64>| {
        Vector2::new(
            k.fx * (v.x * p.z - p.x * v.z) / (p.z * p.z),
            k.fy * (v.y * p.z - p.y * v.z) / (p.z * p.z),
        )
    };
    let (ge, gf) = (image(e), image(f));
    let side_px = segment::BORDER_EROSION_PX;
    let fallback = 2.0 * side_px * p.z / k.fx;
    if gf.norm() < 1e-9 {
        return fallback;
    }
    let normal = Vector2::new(-gf.y, gf.x) / gf.norm();
    let across = ge.dot(&normal).abs();
    if across < 1e-9 {
        return fallback;
    }
    2.0 * side_px * normal.x.abs().max(normal.y.abs()) / across
}

/// What [`COVER_PROBES`] probes just beyond one side of a face found.
#[derive(Debug, Clone, Copy, Default)]
struct SideProbes {
    /// Something at least [`COVER_HEIGHT_M`] above the face plane.
    above: usize,
    /// A surface not below it (a neighbour level with the face).
    level: usize,
    /// A surface at least [`COVER_HEIGHT_M`] below it.
    below: usize,
    /// Any depth at all.
    measured: usize,
    /// Outside the image.
    off_image: usize,
}

/// What samples on a grid over the model face, as a hypothesis places it, found.
#[derive(Debug, Clone, Copy, Default)]
struct ModelFaceSamples {
    /// Samples taken.
    total: usize,
    /// On the face plane (within the plane-fit tolerance).
    on: usize,
    /// Hidden: the camera sees something at least [`COVER_HEIGHT_M`] above
    /// the plane there.
    above: usize,
    /// Neither: below the plane, just above it, without depth, or outside
    /// the image.
    stray: usize,
}

impl ModelFaceSamples {
    /// Whether every sample but [`MAX_HIDDEN_FACE_STRAY_FRACTION`] finds the
    /// face plane or a cover above it.
    fn nothing_below(&self) -> bool {
        self.stray as f64 <= MAX_HIDDEN_FACE_STRAY_FRACTION * self.total.max(1) as f64
    }

    /// Whether the face is one face partly hidden under a cover: at least
    /// [`MIN_HIDDEN_FACE_ON_FRACTION`] of the samples on its plane, the
    /// others hidden under something above it, but for at most
    /// [`MAX_HIDDEN_FACE_STRAY_FRACTION`]. A region of two faces, or a face
    /// placed where the can is not, has samples where the surface is below
    /// the plane.
    fn hidden_under_cover(&self) -> bool {
        self.on as f64 >= MIN_HIDDEN_FACE_ON_FRACTION * self.total.max(1) as f64
            && self.nothing_below()
            && self.on + self.above + self.stray == self.total
    }
}

impl FaceSpans<'_, '_> {
    /// Samples [`MODEL_FACE_SAMPLES`] points of the model face centred at
    /// `p` (on the face plane), `half_long` along `long` and `half_short`
    /// along `short`, [`MODEL_FACE_INSET_M`] in from its sides.
    fn model_face_samples(
        &self,
        p: &Point3<f64>,
        long: &Vector3<f64>,
        half_long: f64,
        short: &Vector3<f64>,
        half_short: f64,
    ) -> ModelFaceSamples {
        let k = self.frame.intrinsics;
        let (nl, ns) = MODEL_FACE_SAMPLES;
        let at = |i: usize, n: usize, half: f64| {
            let reach = half - MODEL_FACE_INSET_M;
            -reach + 2.0 * reach * i as f64 / (n - 1) as f64
        };
        let mut s = ModelFaceSamples::default();
        for i in 0..nl {
            for j in 0..ns {
                s.total += 1;
                let q = p + long * at(i, nl, half_long) + short * at(j, ns, half_short);
                let Some((c, r)) = k.pixel_of(&q) else {
                    s.stray += 1;
                    continue;
                };
                let d = f64::from(self.frame.depth.at(c, r));
                if d <= 0.0 {
                    s.stray += 1;
                    continue;
                }
                let height = (k.deproject_pixel(c, r, d) - p).dot(&self.normal);
                if height.abs() <= self.plane_tol_m {
                    s.on += 1;
                } else if height >= COVER_HEIGHT_M {
                    s.above += 1;
                } else {
                    s.stray += 1;
                }
            }
        }
        s
    }

    /// Whether the surface drops beyond at least
    /// [`MIN_COVERED_FACE_DROP_FRACTION`] of the probes around the model
    /// face (centred at `mid` on each axis, `half` along it),
    /// [`COVER_PROBES`] along each of its 4 sides, [`MODEL_FACE_GAP_M`]
    /// beyond them, counted over the 4 sides together.
    fn drops_around(
        &self,
        long: (Vector3<f64>, f64, f64),
        short: (Vector3<f64>, f64, f64),
    ) -> bool {
        let mut probes = SideProbes::default();
        for ((e, e_mid, e_half), (f, f_mid, f_half)) in [(long, short), (short, long)] {
            for along in [
                e_mid + e_half + MODEL_FACE_GAP_M,
                e_mid - e_half - MODEL_FACE_GAP_M,
            ] {
                let side = self.beyond_side(&e, along, &f, f_mid - f_half, f_mid + f_half);
                probes.below += side.below;
            }
        }
        probes.below as f64 >= MIN_COVERED_FACE_DROP_FRACTION * (4 * COVER_PROBES) as f64
    }

    /// Probes just beyond the side of the face at `along` on axis `e`, the
    /// other axis `f` spanning `f0..f1`.
    fn beyond_side(
        &self,
        e: &Vector3<f64>,
        along: f64,
        f: &Vector3<f64>,
        f0: f64,
        f1: f64,
    ) -> SideProbes {
        let k = self.frame.intrinsics;
        let mut side = SideProbes::default();
        for i in 0..COVER_PROBES {
            let t = f0 + (f1 - f0) * (i as f64 + 0.5) / COVER_PROBES as f64;
            let q = self.centre + e * along + f * t;
            let Some((c, r)) = k.pixel_of(&q) else {
                side.off_image += 1;
                continue;
            };
            let d = f64::from(self.frame.depth.at(c, r));
            if d <= 0.0 {
                continue;
            }
            let height = (k.deproject_pixel(c, r, d) - self.centre).dot(&self.normal);
            side.measured += 1;
            if height >= COVER_HEIGHT_M {
                side.above += 1;
            } else if height > -COVER_HEIGHT_M {
                side.level += 1;
            } else {
                side.below += 1;
            }
        }
        side
    }

    /// Whether the surface drops beyond both sides along `span`'s axis.
    /// On each side none of [`COVER_PROBES`] probes where the fingers go
    /// (`f_mid ± f_half` on the other axis) may find a surface above the
    /// face or level with it, and none of those or of as many along the
    /// whole side may fall outside the image; of them at least one must
    /// find the surface [`COVER_HEIGHT_M`] or more below, on one side. The
    /// other side may instead have no depth at all if it faces the camera:
    /// below its edge the can's own broad face is seen at grazing incidence
    /// there, which the sensor may not measure. A strip of a wider face
    /// continues level; a covered one has its cover above (where the
    /// cover's own side face, seen at grazing incidence, leaves no depth,
    /// the fingers' clearance check still finds the cover's top).
    fn drops_beside(
        &self,
        span: (Vector3<f64>, f64, f64, Vector3<f64>, f64, f64),
        f_mid: f64,
        f_half: f64,
    ) -> bool {
        let (e, lo, hi, f, f0, f1) = span;
        let gap = border_erosion_m(self.frame.intrinsics, &self.centre, &e, &f) + 0.004;
        let mut drops = 0;
        for along in [hi + gap, lo - gap] {
            let fingers = self.beyond_side(&e, along, &f, f_mid - f_half, f_mid + f_half);
            let side = self.beyond_side(&e, along, &f, f0, f1);
            let below = fingers.below + side.below;
            let measured = fingers.measured + side.measured;
            // The side's outward direction against the line of sight to it.
            let faces_camera = -(self.centre + e * along).coords.dot(&(e * along.signum())) > 0.0;
            let off_image = fingers.off_image + side.off_image;
            if fingers.above > 0 || fingers.level > 0 || off_image > 0 {
                return false;
            }
            if below == 0 && (measured > 0 || !faces_camera) {
                return false;
            }
            drops += usize::from(below > 0);
        }
        drops > 0
    }

    /// Centre of the face along axis `e` when the inlier span `lo..hi`,
    /// erosion included, has the model length `full`: the midpoint.
    fn full_centre(
        &self,
        span: (Vector3<f64>, f64, f64, Vector3<f64>, f64, f64),
        full: f64,
    ) -> Option<f64> {
        let (e, lo, hi, f, _, _) = span;
        let erosion_m = border_erosion_m(self.frame.intrinsics, &self.centre, &e, &f);
        ((hi - lo + erosion_m - full).abs() <= self.tol_m).then_some((lo + hi) / 2.0)
    }

    /// Centre of the face along axis `e`, from the inlier span `lo..hi` and
    /// the model length `full`: the midpoint when the span has the full
    /// length; when it is shorter because an object lying on the face covers
    /// one end (most probes beyond that end find it above the plane) while
    /// the other end is a free edge (no probe finds anything at or above the
    /// plane), `full / 2` in from the free edge.
    fn axis_centre(
        &self,
        span: (Vector3<f64>, f64, f64, Vector3<f64>, f64, f64),
        full: f64,
    ) -> Option<f64> {
        if let Some(mid) = self.full_centre(span, full) {
            return Some(mid);
        }
        let (e, lo, hi, f, f0, f1) = span;
        let erosion_m = border_erosion_m(self.frame.intrinsics, &self.centre, &e, &f);
        let measured = hi - lo + erosion_m;
        if measured > full || measured < MIN_COVERED_SPAN_FRACTION * full {
            return None;
        }
        // Probes start past the eroded border and the depth step at the occluder.
        let gap = erosion_m + 0.004;
        let hi_side = self.beyond_side(&e, hi + gap, &f, f0, f1);
        let lo_side = self.beyond_side(&e, lo - gap, &f, f0, f1);
        let covered = |s: SideProbes| 2 * s.above > COVER_PROBES;
        let free = |s: SideProbes| s.above == 0 && s.level == 0;
        let half_erosion = erosion_m / 2.0;
        if covered(hi_side) && free(lo_side) {
            Some(lo - half_erosion + full / 2.0)
        } else if covered(lo_side) && free(hi_side) {
            Some(hi + half_erosion - full / 2.0)
        } else {
            None
        }
    }
}

/// Points not strictly inside the octagon of the extremes along x, y, x + y
/// and x − y (Akl–Toussaint): they cannot be hull vertices, and on a face
/// region that leaves a few per cent of the points to sort.
fn hull_candidates(points: &[Vector2<f64>]) -> Vec<Vector2<f64>> {
    let dirs = [
        Vector2::new(1.0, 0.0),
        Vector2::new(1.0, 1.0),
        Vector2::new(0.0, 1.0),
        Vector2::new(-1.0, 1.0),
        Vector2::new(-1.0, 0.0),
        Vector2::new(-1.0, -1.0),
        Vector2::new(0.0, -1.0),
        Vector2::new(1.0, -1.0),
    ];
    // The extreme point in each direction, in angular order: a convex polygon.
    let mut poly: Vec<Vector2<f64>> = dirs
        .iter()
        .filter_map(|d| {
            points
                .iter()
                .max_by(|a, b| a.dot(d).total_cmp(&b.dot(d)))
                .copied()
        })
        .collect();
    poly.dedup();
    if poly.len() > 1 && poly[0] == poly[poly.len() - 1] {
        poly.pop();
    }
    if poly.len() < 3 {
        return points.to_vec();
    }
    let inside = |q: &Vector2<f64>| {
        (0..poly.len()).all(|i| {
            let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
            (b.x - a.x) * (q.y - a.y) - (b.y - a.y) * (q.x - a.x) > 0.0
        })
    };
    points.iter().filter(|q| !inside(q)).copied().collect()
}

/// Convex hull of 2-D points, counter-clockwise.
fn convex_hull(points: &[Vector2<f64>]) -> Vec<Vector2<f64>> {
    monotone_chain(hull_candidates(points))
}

/// Convex hull by Andrew's monotone chain, counter-clockwise.
fn monotone_chain(mut p: Vec<Vector2<f64>>) -> Vec<Vector2<f64>> {
    p.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: &Vector2<f64>, a: &Vector2<f64>, b: &Vector2<f64>| {
        (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x)
    };
    let mut hull: Vec<Vector2<f64>> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &Vector2<f64>>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for q in iter {
            while hull.len() >= start + 2
                && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], q) <= 0.0
            {
                hull.pop();
            }
            hull.push(*q);
        }
        hull.pop();
    }
    hull
}

/// Direction (angle, radians) of the minimum-area rectangle around 2-D points:
/// one of its sides is collinear with an edge of the convex hull.
pub(crate) fn min_area_rect_angle(points: &[Vector2<f64>]) -> Option<f64> {
    let hull = convex_hull(points);
    if hull.len() < 3 {
        return None;
    }
    let mut best: Option<(f64, f64)> = None;
    for i in 0..hull.len() {
        let d = hull[(i + 1) % hull.len()] - hull[i];
        if d.norm() < 1e-12 {
            continue;
        }
        let u = d / d.norm();
        let v = Vector2::new(-u.y, u.x);
        let (mut u0, mut u1, mut v0, mut v1) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for q in &hull {
            let (a, b) = (q.dot(&u), q.dot(&v));
            u0 = u0.min(a);
            u1 = u1.max(a);
            v0 = v0.min(b);
            v1 = v1.max(b);
        }
        let area = (u1 - u0) * (v1 - v0);
        if best.is_none_or(|b| area < b.0) {
            best = Some((area, u.y.atan2(u.x)));
        }
    }
    best.map(|b| b.1)
}

fn try_can(
    frame: &Frame<'_>,
    pts: &[Point3<f64>],
    cfg: &EstimatorConfig,
    sigma_m: f64,
    pixel_count: usize,
) -> Result<Hypothesis, Refusal> {
    let h = cfg.can_half_extents_m;
    let plane_tol_m = plane_tolerance_m(sigma_m);
    let (plane, inliers, n) = flat_region(frame, pts, sigma_m).ok_or(Refusal::PlaneFit)?;
    // In-plane principal axes of the face.
    let (u0, v0) = fit::orthonormal_pair(&n);
    let c = plane.centroid;
    let xy: Vec<Vector2<f64>> = inliers
        .iter()
        .map(|p| Vector2::new((p - c).dot(&u0), (p - c).dot(&v0)))
        .collect();
    // The face's sides: those of the smallest rectangle around it (the
    // principal axes lean towards any missing corner or strip).
    let Some(angle) = min_area_rect_angle(&xy) else {
        return Err(Refusal::PlaneFit);
    };
    let e1 = u0 * angle.cos() + v0 * angle.sin();
    let e2 = n.cross(&e1);
    let (mut a0, mut a1, mut b0, mut b1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for p in &inliers {
        let d = p - c;
        let (s, t) = (d.dot(&e1), d.dot(&e2));
        a0 = a0.min(s);
        a1 = a1.max(s);
        b0 = b0.min(t);
        b1 = b1.max(t);
    }
    let (len1, len2) = (a1 - a0, b1 - b0);
    let tol = cfg.size_tolerance_m;
    let face = FaceSpans {
        frame,
        centre: c,
        normal: n,
        tol_m: tol,
        plane_tol_m,
    };
    let e1_span = (e1, a0, a1, e2, b0, b1);
    let e2_span = (e2, b0, b1, e1, a0, a1);
    // The long side along either principal axis (a covered face may be
    // shorter than it is wide); the first assignment that explains both
    // spans wins.
    let assignments = [(e1_span, e2_span), (e2_span, e1_span)];
    // A face placed from a free edge, its other end under a cover, must
    // show the whole model face there: on the plane or under the cover,
    // nothing below it (a bottle's round base, placed so, leaves the model
    // face's corners over the drop beside it).
    let broad = assignments.into_iter().find_map(|(l, s)| {
        let lm = face.axis_centre(l, 2.0 * h[1])?;
        let sm = face.axis_centre(s, 2.0 * h[0])?;
        let whole =
            face.full_centre(l, 2.0 * h[1]).is_some() && face.full_centre(s, 2.0 * h[0]).is_some();
        let p = c + l.0 * lm + s.0 * sm;
        (whole
            || face
                .model_face_samples(&p, &l.0, h[1], &s.0, h[0])
                .nothing_below())
        .then_some((l.0, lm, s.0, sm, false))
    });
    // Not a broad face: with a parallel second tool, the narrow face on
    // top of a can standing on its side (120 × 32 mm) or end (80 × 32 mm),
    // seen whole, the surface dropping beside both long sides; the fingers'
    // clearance check then decides whether they fit there.
    let edge = || {
        let Gripper::Parallel { finger_width_m, .. } = cfg.edge_gripper()? else {
            return None;
        };
        [2.0 * h[1], 2.0 * h[0]].into_iter().find_map(|long| {
            assignments.into_iter().find_map(|(l, s)| {
                let lm = face.full_centre(l, long)?;
                let sm = face.full_centre(s, 2.0 * h[2])?;
                face.drops_beside(s, lm, finger_width_m / 2.0)
                    .then_some((l.0, lm, s.0, sm, true))
            })
        })
    };
    let (long_axis, long_mid, short_axis, short_mid, edge) =
        broad.or_else(edge).ok_or_else(|| Refusal::FaceSize {
            long_m: len1 + border_erosion_m(frame.intrinsics, &c, &e1, &e2),
            short_m: len2 + border_erosion_m(frame.intrinsics, &c, &e2, &e1),
        })?;
    // Coverage: an occluded face has fewer pixels than its rectangle implies.
    let k = frame.intrinsics;
    let ray = (c.coords).normalize();
    let px_area = (c.z / k.fx) * (c.z / k.fy) / n.dot(&ray).abs().max(0.2);
    let expected = len1 * len2 / px_area;
    let inlier_pixels = pixel_count as f64 * plane.inlier_fraction;
    let p = c + long_axis * long_mid + short_axis * short_mid;
    // A broad face partly hidden under an object lying on it (a corner, a
    // strip) is still one face when every part of the model face the
    // camera does not see on the plane is hidden by something above it,
    // and the surface drops beyond enough of its sides (a patch of the bin
    // floor framed by objects has none that does).
    let covered = inlier_pixels < MIN_FACE_COVERAGE * expected;
    if covered
        && (edge
            || !face
                .model_face_samples(&p, &long_axis, h[1], &short_axis, h[0])
                .hidden_under_cover()
            || !face.drops_around((long_axis, long_mid, h[1]), (short_axis, short_mid, h[0])))
    {
        return Err(Refusal::FaceCoverage {
            fraction: inlier_pixels / expected,
        });
    }
    // Off-centre cup positions: the lip stays on the measured face (the
    // eroded inlier spans) and on the model face, with a margin.
    let face_area = match cfg.gripper {
        _ if edge => None,
        Gripper::Suction { cup_radius_m, .. } => {
            let reach = cup_radius_m + CUP_EDGE_MARGIN_M;
            let span = |axis: &Vector3<f64>, mid: f64, half: f64| {
                let (lo, hi) = if axis == &e1 { (a0, a1) } else { (b0, b1) };
                (
                    (lo + reach - mid).max(reach - half),
                    (hi - reach - mid).min(half - reach),
                )
            };
            Some(FaceArea {
                long_axis,
                short_axis,
                long_m: span(&long_axis, long_mid, h[1]),
                short_m: span(&short_axis, short_mid, h[0]),
                tol_m: plane_tol_m,
            })
        }
        Gripper::Parallel { .. } => None,
    };
    let z = -n;
    let y = if long_axis.x >= 0.0 {
        long_axis
    } else {
        -long_axis
    };
    let x = y.cross(&z);
    Ok(Hypothesis {
        class: ObjectClass::Can,
        camera_T_grasp: frame_from_axes(&p, x, y, z),
        half_width_m: if edge { h[2] } else { h[0] },
        finger_depth_m: if edge { EDGE_FINGER_DEPTH_M } else { h[2] },
        face: face_area,
        edge,
        covered,
    })
}

/// Estimates grasps, best first; only valid ones unless none is valid.
///
/// `class_filter` restricts the search to one class (the seed's validation
/// runs each class separately). At most `max_grasps` are returned.
pub fn estimate(
    frame: &Frame<'_>,
    cfg: &EstimatorConfig,
    class_filter: Option<ObjectClass>,
    max_grasps: usize,
) -> Vec<Grasp> {
    search(frame, cfg, class_filter, max_grasps, None)
}

/// What became of one region of the segmentation in [`explain`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RegionOutcome {
    /// Not examined: beyond [`EstimatorConfig::max_candidates`] from the top
    /// of the pile, or a valid grasp was found before it.
    NotExamined,
    /// No hypothesis of a wanted class.
    Refused(Refusal),
    /// A hypothesis, with the approach check's verdict in `valid`/`reason`
    /// (a second tool's, for a can on a narrow side or a standing bottle,
    /// and one on a can face partly under a cover, are returned only when
    /// no other grasp is valid, but recorded here either way).
    Grasp(Grasp),
}

/// The estimator's work on one frame, region by region, for diagnostics.
#[derive(Debug, Clone)]
pub struct Explanation {
    /// The segmentation the estimator worked on.
    pub segmentation: segment::Segmentation,
    /// Per segment (same index): what became of it.
    pub outcomes: Vec<RegionOutcome>,
    /// Per segment: its rank from the top of the pile (0 = highest).
    pub rank: Vec<usize>,
    /// What [`estimate`] returns for the same arguments.
    pub grasps: Vec<Grasp>,
}

/// Runs [`estimate`] and records, per region, why it gave no valid grasp.
pub fn explain(
    frame: &Frame<'_>,
    cfg: &EstimatorConfig,
    class_filter: Option<ObjectClass>,
    max_grasps: usize,
) -> Explanation {
    let mut trace = None;
    let grasps = search(frame, cfg, class_filter, max_grasps, Some(&mut trace));
    let (segmentation, outcomes, rank) = trace.unwrap_or_else(|| {
        (
            segment::Segmentation {
                labels: Vec::new(),
                segments: Vec::new(),
            },
            Vec::new(),
            Vec::new(),
        )
    });
    Explanation {
        segmentation,
        outcomes,
        rank,
        grasps,
    }
}

/// A can face whose cup may go off its centre: (segment, score height, pose
/// at the centre, face area, half width, finger depth).
type Deferred = (usize, f64, Isometry3<f64>, Option<FaceArea>, f64, f64);

/// Segmentation, per-segment outcomes and ranks recorded by [`search`].
type Trace = (segment::Segmentation, Vec<RegionOutcome>, Vec<usize>);

fn search(
    frame: &Frame<'_>,
    cfg: &EstimatorConfig,
    class_filter: Option<ObjectClass>,
    max_grasps: usize,
    trace: Option<&mut Option<Trace>>,
) -> Vec<Grasp> {
    let k = frame.intrinsics;
    let depth = frame.depth;
    let mut zs: Vec<f32> = depth
        .data_m
        .iter()
        .step_by(97)
        .filter(|z| **z > 0.0)
        .copied()
        .collect();
    if zs.is_empty() {
        return Vec::new();
    }
    zs.sort_by(f32::total_cmp);
    let z_med = f64::from(zs[zs.len() / 2]);
    let sigma_med = cfg.sigma_at_1m_m * z_med * z_med;
    let jump = segment::default_max_jump_m(k, z_med, sigma_med);
    // Smallest region worth examining: half the can's smallest face at the median depth.
    let min_area = 0.5 * 4.0 * cfg.can_half_extents_m[0] * cfg.can_half_extents_m[2];
    let min_pixels = (min_area * k.fx * k.fy / (z_med * z_med)).max(20.0) as usize;
    let mask: Option<Vec<bool>> = frame.detections.map(|dets| {
        let mut m = vec![false; depth.data_m.len()];
        for d in dets {
            let [x, y, w, h] = d.bbox_px;
            for r in (y.max(0.0) as u32)..((y + h).min(f64::from(depth.height)) as u32) {
                for c in (x.max(0.0) as u32)..((x + w).min(f64::from(depth.width)) as u32) {
                    m[(r * depth.width + c) as usize] = true;
                }
            }
        }
        m
    });
    let crease = segment::default_crease(k, z_med, sigma_med);
    let seg = segment::segment(depth, jump, &crease, min_pixels, mask.as_deref());
    // Highest regions first: the top of the pile is unobstructed.
    let mut order: Vec<(f64, usize)> = seg
        .segments
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let top = s
                .pixels
                .iter()
                .step_by(7)
                .map(|&p| {
                    let (c, r) = (p % depth.width, p / depth.width);
                    k.deproject_pixel(c, r, f64::from(depth.data_m[p as usize]))
                        .coords
                        .dot(&frame.up_camera)
                })
                .fold(f64::NEG_INFINITY, f64::max);
            (top, i)
        })
        .collect();
    order.sort_by(|a, b| b.0.total_cmp(&a.0));
    let lowest = order.last().map(|o| o.0).unwrap_or(0.0);
    let b = &cfg.bottle;
    let h = cfg.can_half_extents_m;
    let max_object_area_m2 =
        (2.0 * b.body_radius_m * (b.body_length_m + b.neck_length_m)).max(4.0 * h[0] * h[1]);
    let mut valid = Vec::new();
    let mut invalid = Vec::new();
    let mut outcomes = vec![RegionOutcome::NotExamined; seg.segments.len()];
    // Can faces refused at their centre for a wall or a neighbour: fully
    // visible ones, and ones partly under a cover.
    let mut deferred = Vec::new();
    let mut covered_deferred = Vec::new();
    // Valid grasps of cans standing on a narrow side, and at the centre of
    // faces partly under a cover.
    let mut edge_valid = Vec::new();
    let mut covered_valid = Vec::new();
    let mut covered_invalid = Vec::new();
    for &(top, i) in order.iter().take(cfg.max_candidates) {
        let s = &seg.segments[i];
        // Regions far larger than any object (floor, walls) cannot pass the size checks.
        let z_near = f64::from(s.min_depth_m);
        if s.pixels.len() as f64
            > MAX_REGION_AREA_FACTOR * max_object_area_m2 * k.fx * k.fy / (z_near * z_near)
        {
            outcomes[i] = RegionOutcome::Refused(Refusal::TooLarge);
            continue;
        }
        let det_class = frame.detections.and_then(|dets| {
            let (c, r) = ((s.bbox.0 + s.bbox.2) / 2, (s.bbox.1 + s.bbox.3) / 2);
            dets.iter().find(|d| d.contains(c, r)).and_then(|d| d.class)
        });
        let want = |c: ObjectClass| {
            class_filter.is_none_or(|f| f == c) && det_class.is_none_or(|d| d == c)
        };
        let pts = region_points(depth, k, &s.pixels, 8000);
        let z_seg = f64::from(s.min_depth_m);
        let sigma_m = cfg.sigma_at_1m_m * z_seg * z_seg;
        let hyp = if want(ObjectClass::Can) {
            try_can(frame, &pts, cfg, sigma_m, s.pixels.len())
        } else {
            Err(Refusal::PlaneFit)
        };
        let hyp = match hyp {
            Ok(h) => Ok(h),
            Err(_) if want(ObjectClass::Bottle) => try_bottle(frame, &pts, cfg, sigma_m)
                .or_else(|r| try_standing_bottle(frame, &pts, cfg, sigma_m).ok_or(r)),
            Err(r) => Err(r),
        };
        let h = match hyp {
            Ok(h) => h,
            Err(r) => {
                outcomes[i] = RegionOutcome::Refused(r);
                continue;
            }
        };
        // A can on a narrow side goes to the parallel gripper (it exists, or
        // `try_can` would not have made the hypothesis).
        let gripper = match cfg.edge_gripper() {
            Some(g) if h.edge => g,
            _ => cfg.gripper,
        };
        let check_at = |pose: &Isometry3<f64>| {
            check_approach(
                pose,
                &gripper,
                h.half_width_m,
                h.finger_depth_m,
                &frame.up_camera,
                cfg.max_tilt_rad,
                frame.walls,
                depth,
                k,
            )
        };
        let check = check_at(&h.camera_T_grasp);
        // A wall or a neighbour in the way at the face centre: the cup may
        // go elsewhere on the face, tried only if no centred grasp clears.
        if matches!(check, Err(InvalidReason::BinWall | InvalidReason::Clutter)) && h.face.is_some()
        {
            let list = if h.covered {
                &mut covered_deferred
            } else {
                &mut deferred
            };
            list.push((
                i,
                top,
                h.camera_T_grasp,
                h.face,
                h.half_width_m,
                h.finger_depth_m,
            ));
        }
        let p = Point3::from(h.camera_T_grasp.translation.vector);
        let (u, v) = k.project(&p).unwrap_or((f64::NAN, f64::NAN));
        let grasp = Grasp {
            class: h.class,
            camera_T_grasp: h.camera_T_grasp,
            valid: check.is_ok(),
            reason: check.err(),
            score: top - lowest,
            tool: gripper.tool(),
            opening_width_m: matches!(gripper, Gripper::Parallel { .. })
                .then_some(2.0 * h.half_width_m + 0.01),
            pixel: [u, v],
        };
        outcomes[i] = RegionOutcome::Grasp(grasp);
        if h.edge || h.covered {
            // Only where no other grasp is valid (a tool change, or an
            // object the primary tool cannot take; an object lying on the
            // can is lifted with it, or falls off).
            // A covered face's refusal is reported after every other one.
            match (grasp.valid, h.edge) {
                (true, true) => edge_valid.push(grasp),
                (true, false) => covered_valid.push(grasp),
                (false, true) if invalid.len() < max_grasps => invalid.push(grasp),
                (false, false) => covered_invalid.push(grasp),
                (false, true) => {}
            }
        } else if grasp.valid {
            valid.push(grasp);
            if valid.len() >= max_grasps {
                break;
            }
        } else if invalid.len() < max_grasps {
            invalid.push(grasp);
        }
    }
    let mut off_centre = |faces: Vec<Deferred>, valid: &mut Vec<Grasp>| {
        for (i, top, pose, area, half_width_m, finger_depth_m) in faces {
            let (Some(area), Gripper::Suction { cup_radius_m, .. }) = (area, cfg.gripper) else {
                continue;
            };
            let n = -(pose.rotation * Vector3::z());
            let shifted = area.offsets().into_iter().find_map(|(dl, ds)| {
                let mut pose = pose;
                pose.translation.vector += area.long_axis * dl + area.short_axis * ds;
                let q = Point3::from(pose.translation.vector);
                let clear = area.lip_on_face(frame, &q, &n, cup_radius_m)
                    && check_approach(
                        &pose,
                        &cfg.gripper,
                        half_width_m,
                        finger_depth_m,
                        &frame.up_camera,
                        cfg.max_tilt_rad,
                        frame.walls,
                        depth,
                        k,
                    )
                    .is_ok();
                clear.then_some(pose)
            });
            let Some(pose) = shifted else { continue };
            let p = Point3::from(pose.translation.vector);
            let (u, v) = k.project(&p).unwrap_or((f64::NAN, f64::NAN));
            let grasp = Grasp {
                class: ObjectClass::Can,
                camera_T_grasp: pose,
                valid: true,
                reason: None,
                score: top - lowest,
                tool: Tool::Suction,
                opening_width_m: None,
                pixel: [u, v],
            };
            outcomes[i] = RegionOutcome::Grasp(grasp);
            valid.push(grasp);
            if valid.len() >= max_grasps {
                break;
            }
        }
    };
    // Fully visible faces off their centre, cans on a narrow side with the
    // second tool, then faces under a cover, at their centre and off it.
    if valid.is_empty() {
        off_centre(deferred, &mut valid);
    }
    if valid.is_empty() {
        valid.extend(edge_valid.into_iter().take(max_grasps));
    }
    if valid.is_empty() {
        valid.extend(covered_valid.into_iter().take(max_grasps));
    }
    if valid.is_empty() {
        off_centre(covered_deferred, &mut valid);
    }
    if let Some(t) = trace {
        let mut rank = vec![0; seg.segments.len()];
        for (r, &(_, i)) in order.iter().enumerate() {
            rank[i] = r;
        }
        *t = Some((seg, outcomes, rank));
    }
    if valid.is_empty() {
        let room = max_grasps.saturating_sub(invalid.len());
        invalid.extend(covered_invalid.into_iter().take(room));
        invalid
    } else {
        valid
    }
}

/// The JSON form of a grasp printed by `ballista grasp`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraspJson {
    /// Object class.
    pub class: ObjectClass,
    /// Whether the approach is collision free.
    pub valid: bool,
    /// Why not, when invalid.
    pub reason: Option<String>,
    /// Grasp pose in the camera frame.
    pub camera_T_grasp: PoseJson,
    /// Grasp pose in the robot base frame (when the camera JSON has `base_T_camera`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base_T_grasp: Option<PoseJson>,
    /// Approach direction (grasp z) in the camera frame.
    pub approach_camera: [f64; 3],
    /// Score, higher is better.
    pub score: f64,
    /// The tool that executes it: `suction` or `parallel`.
    pub tool: Tool,
    /// Parallel-gripper opening, metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub opening_width_m: Option<f64>,
    /// Parallel-gripper yaw about the camera axis, radians (2-D pipeline).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub yaw_rad: Option<f64>,
    /// Image pixel of the grasp point, in the camera file's convention
    /// (OpenCV's: pixel centres at integers).
    pub pixel: [f64; 2],
}

impl GraspJson {
    /// Converts a grasp, adding the base-frame pose when `base_T_camera` is known.
    pub fn new(g: &Grasp, base_T_camera: Option<&Isometry3<f64>>) -> Self {
        let z = g.camera_T_grasp.rotation * Vector3::z();
        Self {
            class: g.class,
            valid: g.valid,
            reason: g.reason.map(|r| r.describe().to_string()),
            camera_T_grasp: PoseJson::from_isometry(&g.camera_T_grasp),
            base_T_grasp: base_T_camera.map(|b| PoseJson::from_isometry(&(b * g.camera_T_grasp))),
            approach_camera: [z.x, z.y, z.z],
            score: g.score,
            tool: g.tool,
            opening_width_m: g.opening_width_m,
            yaw_rad: None,
            // In memory pixels are measured from the image edges.
            pixel: [g.pixel[0] - 0.5, g.pixel[1] - 0.5],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::objects::{Bin, Shape};
    use crate::scene::{bop, camera_poses, render_view, SceneConfig, SceneObject, Sensor, Views};
    use crate::validate::{bottle_reference, can_references};
    use rand::SeedableRng;

    fn lone_objects() -> Vec<SceneObject> {
        let b = BottleModel::HALF_LITRE;
        // Lying bottle: local y (long axis) stays horizontal under a yaw.
        let lying = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.4);
        vec![
            SceneObject {
                class: ObjectClass::Bottle,
                shape: Shape::Bottle(b),
                world_T_object: Isometry3::from_parts(
                    Translation3::new(-0.12, 0.05, b.body_radius_m),
                    lying,
                ),
            },
            SceneObject {
                class: ObjectClass::Can,
                shape: Shape::Cuboid {
                    half_extents_m: CAN_HALF_EXTENTS_M,
                },
                world_T_object: Isometry3::from_parts(
                    Translation3::new(0.15, -0.04, CAN_HALF_EXTENTS_M[2]),
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -0.7),
                ),
            },
        ]
    }

    /// The estimator's input for a rendered view.
    fn frame_of<'a>(
        view: &'a crate::scene::View,
        sensor: &'a Sensor,
        walls: Option<&'a BinWalls>,
        detections: Option<&'a [Detection]>,
    ) -> Frame<'a> {
        Frame {
            depth: &view.depth,
            intrinsics: &sensor.intrinsics,
            walls,
            up_camera: view.world_T_camera.inverse().rotation * Vector3::z(),
            detections,
        }
    }

    fn frame_for(
        objects: &[SceneObject],
        gripper: Gripper,
    ) -> (
        crate::scene::View,
        Sensor,
        Option<BinWalls>,
        EstimatorConfig,
    ) {
        let sensor = Sensor::zivid().with_width(960);
        let bin = Bin::VALIDATION;
        let pose = camera_poses(&Views::Overhead {
            height_m: SceneConfig::OVERHEAD_HEIGHT_M,
        })[0];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let view = render_view(&sensor, Some(&bin), objects, &pose, &mut rng);
        let info = bop::camera_info(&sensor, &pose, Some(&bin));
        let walls = BinWalls::new(info.bin.as_ref().unwrap()).ok();
        let cfg = EstimatorConfig {
            gripper,
            ..EstimatorConfig::default()
        };
        (view, sensor, walls, cfg)
    }

    #[test]
    fn lone_bottle_and_can_are_grasped_at_their_reference_grasps() {
        let objects = lone_objects();
        let (view, sensor, walls, cfg) = frame_for(&objects, Gripper::SUCTION);
        let frame = frame_of(&view, &sensor, walls.as_ref(), None);
        let bottle = estimate(&frame, &cfg, Some(ObjectClass::Bottle), 1)[0];
        assert!(bottle.valid && bottle.class == ObjectClass::Bottle);
        let truth = view.annotations[0].camera_T_object;
        let reference = bottle_reference(
            &truth,
            &bottle.camera_T_grasp,
            BottleModel::HALF_LITRE.body_radius_m,
        );
        let dp = (reference.translation.vector - bottle.camera_T_grasp.translation.vector).norm();
        let da = reference.rotation.angle_to(&bottle.camera_T_grasp.rotation);
        assert!(dp < 0.002, "bottle position error {dp} m");
        assert!(
            da < 0.5f64.to_radians(),
            "bottle rotation error {da} rad (neck direction?)"
        );

        let can = estimate(&frame, &cfg, Some(ObjectClass::Can), 1)[0];
        assert!(can.valid && can.class == ObjectClass::Can);
        let truth = view.annotations[1].camera_T_object;
        let best = can_references(&truth, &CAN_HALF_EXTENTS_M)
            .iter()
            .map(|r| {
                (
                    (r.translation.vector - can.camera_T_grasp.translation.vector).norm(),
                    r.rotation.angle_to(&can.camera_T_grasp.rotation),
                )
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        assert!(
            best.0 < 0.002 && best.1 < 1.0f64.to_radians(),
            "can errors {best:?}"
        );
    }

    /// A lying bottle with a low box beyond its bottom end, its top where a
    /// neck would be: a short box shows a neck to a few of the bottom end's
    /// probes and the bottle is still grasped the right way round; a box as
    /// long as a neck could be the neck, and the bottle is refused.
    #[test]
    fn a_box_beyond_a_bottles_bottom_end_is_told_from_a_neck() {
        let b = BottleModel::HALF_LITRE;
        let yaw = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.4);
        let bottle = Isometry3::from_parts(Translation3::new(-0.12, 0.05, b.body_radius_m), yaw);
        let top_m = b.body_radius_m + b.neck_radius_m;
        // A box from `from_m` to `to_m` beyond the bottom end, along the axis.
        let with_box = |from_m: f64, to_m: f64| {
            let half_along = (to_m - from_m) / 2.0;
            let centre =
                bottle * Point3::new(0.0, -b.body_length_m / 2.0 - from_m - half_along, 0.0);
            vec![
                SceneObject {
                    class: ObjectClass::Bottle,
                    shape: Shape::Bottle(b),
                    world_T_object: bottle,
                },
                SceneObject {
                    class: ObjectClass::Can,
                    shape: Shape::Cuboid {
                        half_extents_m: [0.04, half_along, top_m / 2.0],
                    },
                    world_T_object: Isometry3::from_parts(
                        Translation3::new(centre.x, centre.y, top_m / 2.0),
                        yaw,
                    ),
                },
            ]
        };
        let grasp = |objects: &[SceneObject]| {
            let (view, sensor, walls, cfg) = frame_for(objects, Gripper::SUCTION);
            let frame = frame_of(&view, &sensor, walls.as_ref(), None);
            let g = estimate(&frame, &cfg, Some(ObjectClass::Bottle), 1)
                .first()
                .copied()
                .filter(|g| g.valid);
            (g, view.annotations[0].camera_T_object)
        };
        // 9 to 19 mm beyond the end: the probes at 12 and 16 mm find it.
        let (g, truth) = grasp(&with_box(0.009, 0.019));
        let g = g.expect("a valid bottle grasp");
        let reference = bottle_reference(&truth, &g.camera_T_grasp, b.body_radius_m);
        let da = reference.rotation.angle_to(&g.camera_T_grasp.rotation);
        assert!(da < 0.5f64.to_radians(), "rotation error {da} rad");
        // 6 to 44 mm: every probe finds it.
        let (g, _) = grasp(&with_box(0.006, 0.044));
        assert!(g.is_none(), "{g:?}");
    }

    #[test]
    fn a_can_face_covered_at_one_end_is_grasped_at_its_reference_centre() {
        let h = CAN_HALF_EXTENTS_M;
        let yaw = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -0.7);
        let lower = Isometry3::from_parts(Translation3::new(0.05, -0.04, h[2]), yaw);
        // A second can on top, shifted 90 mm along the long axis: it covers
        // the last 30 mm of the lower can's face and leaves the tool room.
        let upper = lower * Translation3::new(0.0, 0.09, 2.0 * h[2]);
        let objects: Vec<SceneObject> = [lower, upper]
            .iter()
            .map(|p| SceneObject {
                class: ObjectClass::Can,
                shape: Shape::Cuboid { half_extents_m: h },
                world_T_object: *p,
            })
            .collect();
        let (view, sensor, walls, cfg) = frame_for(&objects, Gripper::SUCTION);
        let frame = frame_of(&view, &sensor, walls.as_ref(), None);
        let grasps = estimate(&frame, &cfg, Some(ObjectClass::Can), 2);
        assert!(view.annotations[0].visible_fraction < 0.9);
        let refs = can_references(&view.annotations[0].camera_T_object, &h);
        let best = grasps
            .iter()
            .filter(|g| g.valid)
            .flat_map(|g| {
                refs.iter().map(|r| {
                    (
                        (r.translation.vector - g.camera_T_grasp.translation.vector).norm(),
                        r.rotation.angle_to(&g.camera_T_grasp.rotation),
                    )
                })
            })
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .expect("a valid grasp");
        assert!(
            best.0 < 0.002 && best.1 < 1.0f64.to_radians(),
            "covered can errors {best:?}"
        );
    }

    #[test]
    fn a_can_facing_a_wall_is_grasped_off_centre_on_its_face() {
        let h = CAN_HALF_EXTENTS_M;
        // Broad face tilted 30° towards the +y wall, face centre 125 mm from
        // it: the 250 mm tool along the face normal passes the wall's top
        // edge too closely from the centre, not from a little uphill.
        let tilt = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -30f64.to_radians());
        let n = tilt * Vector3::z();
        let face_centre = Point3::new(0.0, 0.10, 0.07);
        let centre = face_centre - n * h[2];
        let objects = vec![SceneObject {
            class: ObjectClass::Can,
            shape: Shape::Cuboid { half_extents_m: h },
            world_T_object: Isometry3::from_parts(Translation3::from(centre.coords), tilt),
        }];
        let (view, sensor, walls, cfg) = frame_for(&objects, Gripper::SUCTION);
        let frame = frame_of(&view, &sensor, walls.as_ref(), None);
        let truth = view.annotations[0].camera_T_object;
        let refs = can_references(&truth, &h);
        // At the face centre the tool meets the wall.
        let at_centre = check_approach(
            &refs[0],
            &cfg.gripper,
            h[0],
            h[2],
            &frame.up_camera,
            cfg.max_tilt_rad,
            frame.walls,
            frame.depth,
            frame.intrinsics,
        );
        assert_eq!(at_centre, Err(InvalidReason::BinWall));
        let ex = explain(&frame, &cfg, Some(ObjectClass::Can), 1);
        let g = ex.grasps[0];
        assert!(g.valid, "{:?}", ex.outcomes);
        // Same orientation as a reference grasp, the cup on the face off its centre.
        let best = refs
            .iter()
            .min_by(|a, b| {
                a.rotation
                    .angle_to(&g.camera_T_grasp.rotation)
                    .total_cmp(&b.rotation.angle_to(&g.camera_T_grasp.rotation))
            })
            .unwrap();
        assert!(best.rotation.angle_to(&g.camera_T_grasp.rotation) < 1f64.to_radians());
        let local = truth.inverse() * Point3::from(g.camera_T_grasp.translation.vector);
        let off = Vector2::new(local.x, local.y).norm();
        assert!((local.z.abs() - h[2]).abs() < 0.002, "{local}");
        assert!(off > 0.004, "{local}");
        let Gripper::Suction { cup_radius_m, .. } = cfg.gripper else {
            unreachable!()
        };
        assert!(local.x.abs() + cup_radius_m < h[0] && local.y.abs() + cup_radius_m < h[1]);
    }

    /// A flat can whose face corner (35 × 50 mm, a fifth of the face) the
    /// depth shows 30 mm higher, as under a box lying on it, or 32 mm lower,
    /// as if the can lacked that corner (the floor seen there). Both fill
    /// less than [`MIN_FACE_COVERAGE`] of their rectangle; only the covered
    /// one is a can face, and its cup goes where the cover leaves it room.
    /// Moves the depth of the pixels whose point, in the frame of
    /// `local_T_camera`, passes `pick` by `dz_m` towards the camera.
    fn shift_depth(
        view: &mut crate::scene::View,
        sensor: &Sensor,
        local_T_camera: &Isometry3<f64>,
        dz_m: f32,
        pick: impl Fn(&Point3<f64>) -> bool,
    ) {
        let k = &sensor.intrinsics;
        let w = view.depth.width;
        for (i, d) in view.depth.data_m.iter_mut().enumerate() {
            let (c, r) = (i as u32 % w, i as u32 / w);
            if *d > 0.0 && pick(&(local_T_camera * k.deproject_pixel(c, r, f64::from(*d)))) {
                *d -= dz_m;
            }
        }
    }

    /// The corner of a can face the tests cover: the last 35 mm of local x
    /// and 50 mm of local y.
    const CORNER_FROM_M: [f64; 2] = [CAN_HALF_EXTENTS_M[0] - 0.035, CAN_HALF_EXTENTS_M[1] - 0.05];

    fn in_corner(p: &Point3<f64>) -> bool {
        p.x > CORNER_FROM_M[0] && p.y > CORNER_FROM_M[1]
    }

    /// Renders `objects`, the first a can lying flat, with the depth of its
    /// top face beyond `corner_from_m` (local x and y) moved by `dz_m`
    /// towards the camera; returns the can's pose in the camera frame too.
    fn with_corner_shifted(
        objects: &[SceneObject],
        corner_from_m: [f64; 2],
        dz_m: f32,
    ) -> (
        crate::scene::View,
        Sensor,
        Option<BinWalls>,
        EstimatorConfig,
        Isometry3<f64>,
    ) {
        let h = CAN_HALF_EXTENTS_M;
        let (mut view, sensor, walls, cfg) = frame_for(objects, Gripper::SUCTION);
        let camera_T_object = view.annotations[0].camera_T_object;
        shift_depth(&mut view, &sensor, &camera_T_object.inverse(), dz_m, |p| {
            (p.z - h[2]).abs() < 0.003 && p.x > corner_from_m[0] && p.y > corner_from_m[1]
        });
        (view, sensor, walls, cfg, camera_T_object)
    }

    /// No valid grasp, and the region seen at `point_camera` refused for
    /// its coverage.
    fn assert_refused_for_coverage(ex: &Explanation, point_camera: &Point3<f64>) {
        assert!(ex.grasps.iter().all(|g| !g.valid), "{:?}", ex.grasps);
        let o = outcome_at(ex, &Sensor::zivid().with_width(960), point_camera);
        assert!(
            matches!(o, RegionOutcome::Refused(Refusal::FaceCoverage { fraction })
                if fraction < MIN_FACE_COVERAGE),
            "{o:?}"
        );
    }

    fn can_with_corner_at(dz_m: f32) -> (Explanation, Isometry3<f64>, EstimatorConfig) {
        let h = CAN_HALF_EXTENTS_M;
        let objects = vec![SceneObject {
            class: ObjectClass::Can,
            shape: Shape::Cuboid { half_extents_m: h },
            world_T_object: Isometry3::from_parts(
                Translation3::new(0.02, -0.03, h[2]),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.5),
            ),
        }];
        let (view, sensor, walls, cfg, camera_T_object) =
            with_corner_shifted(&objects, CORNER_FROM_M, dz_m);
        let frame = frame_of(&view, &sensor, walls.as_ref(), None);
        (
            explain(&frame, &cfg, Some(ObjectClass::Can), 1),
            camera_T_object,
            cfg,
        )
    }

    /// A flat can held 80 mm above the floor at (`x`, `y`), above anything
    /// else in the ranking tests' frames.
    fn can_held_above(x: f64, y: f64) -> SceneObject {
        let h = CAN_HALF_EXTENTS_M;
        SceneObject {
            class: ObjectClass::Can,
            shape: Shape::Cuboid { half_extents_m: h },
            world_T_object: Isometry3::from_parts(
                Translation3::new(x, y, h[2] + 0.08),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.5),
            ),
        }
    }

    /// A corner (35 × 38 mm, 14 % of the face) whose nearest point is 22.6 mm
    /// from the face centre: the cup's tool clears it at the centre.
    const SMALL_CORNER_FROM_M: [f64; 2] = [0.005, 0.022];

    /// What became of the region seen at `point_camera`.
    fn outcome_at(ex: &Explanation, sensor: &Sensor, point_camera: &Point3<f64>) -> RegionOutcome {
        let (c, r) = sensor.intrinsics.pixel_of(point_camera).unwrap();
        let label = ex.segmentation.labels[(r * sensor.intrinsics.width + c) as usize];
        assert_ne!(label, segment::NO_SEGMENT, "{point_camera}");
        ex.outcomes[label as usize]
    }

    /// What became of the region under the centre of the can at
    /// `camera_T_object`'s top face.
    fn outcome_at_face_centre(
        ex: &Explanation,
        sensor: &Sensor,
        camera_T_object: &Isometry3<f64>,
    ) -> RegionOutcome {
        let h = CAN_HALF_EXTENTS_M;
        outcome_at(ex, sensor, &(camera_T_object * Point3::new(0.0, 0.0, h[2])))
    }

    #[test]
    fn a_can_under_a_cover_is_grasped_only_where_no_other_grasp_is_valid() {
        let h = CAN_HALF_EXTENTS_M;
        let free = SceneObject {
            class: ObjectClass::Can,
            shape: Shape::Cuboid { half_extents_m: h },
            world_T_object: Isometry3::from_parts(
                Translation3::new(-0.15, 0.08, h[2]),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -0.3),
            ),
        };
        // The covered can, higher, has a valid grasp at its centre; the
        // other can's is returned.
        let explain_beside_covered = |other: SceneObject, second_tool: Option<Gripper>| {
            let objects = [can_held_above(0.1, -0.05), other];
            let (view, sensor, walls, mut cfg, covered_T) =
                with_corner_shifted(&objects, SMALL_CORNER_FROM_M, 0.03);
            cfg.second_tool = second_tool;
            let frame = frame_of(&view, &sensor, walls.as_ref(), None);
            let ex = explain(&frame, &cfg, Some(ObjectClass::Can), 1);
            let covered = outcome_at_face_centre(&ex, &sensor, &covered_T);
            assert!(
                matches!(covered, RegionOutcome::Grasp(g) if g.valid),
                "{covered:?}"
            );
            (ex, view)
        };
        let (ex, view) = explain_beside_covered(free, None);
        let g = ex.grasps[0];
        let free_T = view.annotations[1].camera_T_object;
        let local = free_T.inverse() * Point3::from(g.camera_T_grasp.translation.vector);
        assert!(
            g.valid && (local - Point3::new(0.0, 0.0, h[2])).norm() < 0.002,
            "{g:?}"
        );

        // With the second tool, a can on a narrow side goes first too.
        let on_edge = can_on_edge(-0.15, 0.08, 0.3, false);
        let (ex, _) = explain_beside_covered(on_edge, Some(Gripper::PARALLEL));
        assert!(
            ex.grasps[0].valid && ex.grasps[0].tool == Tool::Parallel,
            "{:?}",
            ex.grasps
        );
    }

    #[test]
    fn a_free_can_off_its_centre_goes_before_a_can_under_a_cover() {
        let h = CAN_HALF_EXTENTS_M;
        // The can of `a_can_facing_a_wall_is_grasped_off_centre_on_its_face`.
        let tilt = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -30f64.to_radians());
        let centre = Point3::new(0.0, 0.10, 0.07) - tilt * Vector3::z() * h[2];
        let at_wall = SceneObject {
            class: ObjectClass::Can,
            shape: Shape::Cuboid { half_extents_m: h },
            world_T_object: Isometry3::from_parts(Translation3::from(centre.coords), tilt),
        };
        // Covered where the tool would go at its centre: it needs an
        // off-centre cup too.
        let objects = [can_held_above(-0.12, -0.08), at_wall];
        let (view, sensor, walls, cfg, covered_T) =
            with_corner_shifted(&objects, CORNER_FROM_M, 0.03);
        let frame = frame_of(&view, &sensor, walls.as_ref(), None);
        let ex = explain(&frame, &cfg, Some(ObjectClass::Can), 1);
        let covered = outcome_at_face_centre(&ex, &sensor, &covered_T);
        assert!(
            matches!(covered, RegionOutcome::Grasp(g) if !g.valid && g.reason == Some(InvalidReason::Clutter)),
            "{covered:?}"
        );
        let g = ex.grasps[0];
        let wall_T = view.annotations[1].camera_T_object;
        let local = wall_T.inverse() * Point3::from(g.camera_T_grasp.translation.vector);
        assert!(g.valid && (local.z - h[2]).abs() < 0.002, "{g:?} {local}");
        // Without the can at the wall the covered one is grasped, off its centre.
        let (view, sensor, walls, cfg, covered_T) =
            with_corner_shifted(&objects[..1], CORNER_FROM_M, 0.03);
        let frame = frame_of(&view, &sensor, walls.as_ref(), None);
        let g = estimate(&frame, &cfg, Some(ObjectClass::Can), 1)[0];
        let local = covered_T.inverse() * Point3::from(g.camera_T_grasp.translation.vector);
        assert!(g.valid && (local.z - h[2]).abs() < 0.002 && local.coords.xy().norm() > 0.004);
    }

    #[test]
    fn a_can_face_with_a_corner_under_a_cover_is_grasped_beside_it() {
        let h = CAN_HALF_EXTENTS_M;
        let (ex, camera_T_object, cfg) = can_with_corner_at(0.03);
        let g = ex.grasps.first().copied().filter(|g| g.valid);
        let g = g.unwrap_or_else(|| panic!("{:?}", ex.outcomes));
        assert_eq!((g.class, g.tool), (ObjectClass::Can, Tool::Suction));
        let refs = can_references(&camera_T_object, &h);
        let angle = refs
            .iter()
            .map(|r| r.rotation.angle_to(&g.camera_T_grasp.rotation))
            .fold(f64::INFINITY, f64::min);
        assert!(angle < 1f64.to_radians(), "{angle}");
        // On the top face, the cup's lip clear of the covered corner.
        let local = camera_T_object.inverse() * Point3::from(g.camera_T_grasp.translation.vector);
        let Gripper::Suction { cup_radius_m, .. } = cfg.gripper else {
            unreachable!()
        };
        assert!((local.z - h[2]).abs() < 0.002, "{local}");
        assert!(local.x.abs() + cup_radius_m < h[0] && local.y.abs() + cup_radius_m < h[1]);
        // The lip's circle stays off the covered corner.
        let to_corner = Vector2::new(
            (CORNER_FROM_M[0] - local.x).max(0.0),
            (CORNER_FROM_M[1] - local.y).max(0.0),
        );
        assert!(to_corner.norm() > cup_radius_m, "{local}");
    }

    #[test]
    fn a_can_face_missing_a_corner_without_a_cover_is_refused() {
        let (ex, camera_T_object, _) = can_with_corner_at(-0.032);
        let h = CAN_HALF_EXTENTS_M;
        assert_refused_for_coverage(&ex, &(camera_T_object * Point3::new(0.0, 0.0, h[2])));
    }

    /// A patch of the bin floor the size of a can face, framed by a
    /// surface 30 mm higher that also covers one of its corners (objects
    /// all around it): no side of it drops, so it is no can face.
    #[test]
    fn a_floor_patch_framed_by_objects_is_not_a_covered_can_face() {
        let h = CAN_HALF_EXTENTS_M;
        let (mut view, sensor, walls, cfg) = frame_for(&[], Gripper::SUCTION);
        let world_T_patch = Isometry3::from_parts(
            Translation3::new(0.02, -0.03, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.5),
        );
        let patch_T_camera = world_T_patch.inverse() * view.world_T_camera;
        shift_depth(&mut view, &sensor, &patch_T_camera, 0.03, |p| {
            let inside = p.x.abs() < h[0] && p.y.abs() < h[1];
            p.z.abs() < 0.003 && (!inside || in_corner(p))
        });
        let frame = frame_of(&view, &sensor, walls.as_ref(), None);
        let centre = view.world_T_camera.inverse() * world_T_patch * Point3::origin();
        assert_refused_for_coverage(&explain(&frame, &cfg, Some(ObjectClass::Can), 1), &centre);
    }

    /// A bottle standing on its base (axis vertical) at `x_m`, yawed by `yaw_rad`.
    fn standing_bottle(x_m: f64, yaw_rad: f64) -> SceneObject {
        let b = BottleModel::HALF_LITRE;
        SceneObject {
            class: ObjectClass::Bottle,
            shape: Shape::Bottle(b),
            world_T_object: Isometry3::from_parts(
                Translation3::new(x_m, 0.03, b.body_length_m / 2.0),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw_rad)
                    * UnitQuaternion::from_axis_angle(
                        &Vector3::x_axis(),
                        std::f64::consts::FRAC_PI_2,
                    ),
            ),
        }
    }

    #[test]
    fn a_standing_bottle_is_grasped_by_the_second_tool_at_its_neck() {
        let b = BottleModel::HALF_LITRE;
        for (x_m, yaw_rad) in [(-0.1, 0.0), (0.12, 0.8)] {
            let objects = [standing_bottle(x_m, yaw_rad)];
            let (view, sensor, walls, mut cfg) = frame_for(&objects, Gripper::SUCTION);
            let frame = frame_of(&view, &sensor, walls.as_ref(), None);
            // The cup finds nothing on it: the neck is narrower than the cup,
            // the body's side is vertical.
            let one = estimate(&frame, &cfg, Some(ObjectClass::Bottle), 1);
            assert!(one.iter().all(|g| !g.valid), "{one:?}");
            cfg.second_tool = Some(Gripper::PARALLEL);
            let ex = explain(&frame, &cfg, Some(ObjectClass::Bottle), 1);
            let g = ex.grasps[0];
            assert!(g.valid && g.tool == Tool::Parallel, "{:?}", ex.outcomes);
            assert_eq!(g.class, ObjectClass::Bottle);
            assert!((g.opening_width_m.unwrap() - (2.0 * b.neck_radius_m + 0.01)).abs() < 1e-9);
            let truth = view.annotations[0].camera_T_object;
            let r = crate::validate::bottle_neck_reference(&truth, &g.camera_T_grasp, &b);
            let dp = (r.translation.vector - g.camera_T_grasp.translation.vector).norm();
            let da = r.rotation.angle_to(&g.camera_T_grasp.rotation);
            assert!(dp < 0.002 && da < 1f64.to_radians(), "{dp} m, {da} rad");
            // The approach runs down the axis, the fingers close along the
            // image x axis.
            let approach = g.camera_T_grasp.rotation * Vector3::z();
            assert!(approach.dot(&-(truth.rotation * Vector3::y())) > 0.9998);
            let closing = g.camera_T_grasp.rotation * Vector3::x();
            assert!(closing.x.abs() > 0.999, "{closing}");
        }
    }

    /// Parallel-gripper bottle hypotheses in an explanation (neck grasps).
    fn neck_hypotheses(ex: &Explanation) -> usize {
        ex.outcomes
            .iter()
            .filter(|o| {
                matches!(o, RegionOutcome::Grasp(g)
                    if g.class == ObjectClass::Bottle && g.tool == Tool::Parallel)
            })
            .count()
    }

    /// A standing bottle at (-0.1, 0.03) rendered with the second tool, the
    /// depth of its points that pass `pick` (bottle frame) moved by `dz_m`
    /// towards the camera; `upside_down` stands it on its neck's top.
    fn standing_bottle_shifted(
        upside_down: bool,
        dz_m: f32,
        pick: impl Fn(&Point3<f64>) -> bool,
    ) -> Explanation {
        standing_shifted(standing_bottle(-0.1, 0.0), upside_down, dz_m, pick)
    }

    /// [`standing_bottle_shifted`] for any standing `bottle`.
    fn standing_shifted(
        mut bottle: SceneObject,
        upside_down: bool,
        dz_m: f32,
        pick: impl Fn(&Point3<f64>) -> bool,
    ) -> Explanation {
        if upside_down {
            let b = BottleModel::HALF_LITRE;
            bottle.world_T_object = Isometry3::from_parts(
                Translation3::new(-0.1, 0.03, b.body_length_m / 2.0 + b.neck_length_m),
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -std::f64::consts::FRAC_PI_2),
            );
        }
        let (mut view, sensor, walls, mut cfg) = frame_for(&[bottle], Gripper::SUCTION);
        cfg.second_tool = Some(Gripper::PARALLEL);
        let object_T_camera = view.annotations[0].camera_T_object.inverse();
        shift_depth(&mut view, &sensor, &object_T_camera, dz_m, pick);
        let frame = frame_of(&view, &sensor, walls.as_ref(), None);
        explain(&frame, &cfg, Some(ObjectClass::Bottle), 1)
    }

    #[test]
    fn a_standing_shape_unlike_the_models_bottle_is_not_grasped_by_its_neck() {
        let b = BottleModel::HALF_LITRE;
        let (shoulder_y, top_y) = (
            b.body_length_m / 2.0,
            b.body_length_m / 2.0 + b.neck_length_m,
        );
        let radial = |p: &Point3<f64>| p.x.hypot(p.z);
        // Unchanged, it is grasped (the cases below differ in one respect).
        let ex = standing_bottle_shifted(false, 0.0, |_| false);
        assert_eq!(neck_hypotheses(&ex), 1, "{:?}", ex.outcomes);
        // The neck's top 10 mm lower than the model's.
        let ex = standing_bottle_shifted(false, -0.01, |p| {
            (p.y - top_y).abs() < 0.001 && radial(p) < b.neck_radius_m
        });
        assert_eq!(neck_hypotheses(&ex), 0, "{:?}", ex.outcomes);
        // A quarter of the shoulder ring 20 mm higher, as under something
        // lying on it: 3 of 12 sectors empty.
        let ex = standing_bottle_shifted(false, 0.02, |p| {
            (p.y - shoulder_y).abs() < 0.001 && p.x > 0.0 && p.z > 0.0
        });
        assert_eq!(neck_hypotheses(&ex), 0, "{:?}", ex.outcomes);
        // Upside down: its flat base, a disc of the body's radius, on top.
        let ex = standing_bottle_shifted(true, 0.0, |_| false);
        assert_eq!(neck_hypotheses(&ex), 0, "{:?}", ex.outcomes);
        assert!(ex.grasps.iter().all(|g| !g.valid), "{:?}", ex.grasps);
        // A wider bottle, the same neck: the ring's outer radius is 45 mm.
        let mut wide = standing_bottle(-0.1, 0.0);
        wide.shape = Shape::Bottle(BottleModel {
            body_radius_m: 0.045,
            ..b
        });
        let ex = standing_shifted(wide, false, 0.0, |_| false);
        assert_eq!(neck_hypotheses(&ex), 0, "{:?}", ex.outcomes);
    }

    /// With the second tool, a lying bottle is still the cup's.
    #[test]
    fn a_lying_bottle_is_not_taken_for_a_standing_one() {
        let objects = lone_objects();
        let (view, sensor, walls, mut cfg) = frame_for(&objects, Gripper::SUCTION);
        cfg.second_tool = Some(Gripper::PARALLEL);
        let frame = frame_of(&view, &sensor, walls.as_ref(), None);
        let ex = explain(&frame, &cfg, Some(ObjectClass::Bottle), 1);
        assert!(
            ex.grasps[0].valid && ex.grasps[0].tool == Tool::Suction,
            "{:?}",
            ex.grasps
        );
        assert_eq!(neck_hypotheses(&ex), 0, "{:?}", ex.outcomes);
    }

    #[test]
    fn the_minimum_area_rectangle_ignores_a_missing_corner() {
        let (l, w, yaw) = (0.112, 0.072, 0.6f64);
        let (u, v) = (
            Vector2::new(yaw.cos(), yaw.sin()),
            Vector2::new(-yaw.sin(), yaw.cos()),
        );
        let mut pts = Vec::new();
        for i in 0..112 {
            for j in 0..72 {
                let (a, b) = (i as f64 * 0.001 - l / 2.0, j as f64 * 0.001 - w / 2.0);
                // A triangle cut off one corner, as an occluder or holes leave it.
                if a + b > 0.055 {
                    continue;
                }
                pts.push(u * a + v * b);
            }
        }
        let angle = min_area_rect_angle(&pts).unwrap();
        let d = (angle - yaw).rem_euclid(std::f64::consts::FRAC_PI_2);
        let d = d.min(std::f64::consts::FRAC_PI_2 - d);
        assert!(d < 0.2f64.to_radians(), "{}", angle.to_degrees());
    }

    #[test]
    fn the_hull_prefilter_keeps_every_hull_vertex() {
        use rand::Rng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for _ in 0..20 {
            let pts: Vec<Vector2<f64>> = (0..500)
                .map(|_| Vector2::new(rng.random_range(-1.0..1.0), rng.random_range(-0.3..0.7)))
                .collect();
            assert!(hull_candidates(&pts).len() < pts.len() / 2);
            assert_eq!(convex_hull(&pts), monotone_chain(pts.clone()));
        }
    }

    #[test]
    fn border_erosion_grows_with_tilt_and_shrinks_on_a_diagonal_side() {
        let k = Intrinsics::from_hfov(960, 600, 42.6f64.to_radians());
        let p = Point3::new(0.0, 0.0, 1.2);
        let head_on = border_erosion_m(&k, &p, &Vector3::x(), &Vector3::y());
        let pixel = p.z / k.fx;
        assert!((head_on - 2.0 * segment::BORDER_EROSION_PX * pixel).abs() < 1e-9);
        // Tilted 60° about the image y axis: twice as long on the face.
        let t = 60f64.to_radians();
        let e = Vector3::new(t.cos(), 0.0, t.sin());
        let tilted = border_erosion_m(&k, &p, &e, &Vector3::y());
        assert!(
            (tilted / head_on - 2.0).abs() < 1e-6,
            "{}",
            tilted / head_on
        );
        // A side at 45° in the image loses 4/√2 pixels, not 4.
        let (e, f) = (
            Vector3::new(1.0, 1.0, 0.0).normalize(),
            Vector3::new(-1.0, 1.0, 0.0).normalize(),
        );
        let diagonal = border_erosion_m(&k, &p, &e, &f);
        assert!((diagonal / head_on - 0.5f64.sqrt()).abs() < 1e-6);
    }

    #[test]
    fn a_tool_too_wide_for_the_gap_to_the_wall_is_invalid_with_the_wall_as_reason() {
        let bin = Bin::VALIDATION;
        let mut objects = lone_objects();
        objects.truncate(1);
        // The bottle along the wall, 5 mm from it.
        let b = BottleModel::HALF_LITRE;
        objects[0].world_T_object = Isometry3::from_parts(
            Translation3::new(
                0.0,
                bin.inner_width_m / 2.0 - b.body_radius_m - 0.005,
                b.body_radius_m,
            ),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2),
        );
        let wide = Gripper::Suction {
            cup_radius_m: 0.03,
            tool_radius_m: 0.045,
            tool_length_m: 0.3,
        };
        let (view, sensor, walls, cfg) = frame_for(&objects, wide);
        let frame = frame_of(&view, &sensor, walls.as_ref(), None);
        let g = estimate(&frame, &cfg, Some(ObjectClass::Bottle), 1);
        assert_eq!(g.len(), 1);
        assert!(!g[0].valid);
        assert_eq!(g[0].reason, Some(InvalidReason::BinWall));
    }

    #[test]
    fn a_detection_box_with_a_class_restricts_the_search_to_it() {
        let objects = lone_objects();
        let (view, sensor, walls, cfg) = frame_for(&objects, Gripper::SUCTION);
        let bb = view.annotations[1].bbox_visib;
        let dets = [Detection {
            class: Some(ObjectClass::Can),
            bbox_px: [
                bb[0] as f64 - 5.0,
                bb[1] as f64 - 5.0,
                bb[2] as f64 + 10.0,
                bb[3] as f64 + 10.0,
            ],
            score: 0.9,
        }];
        let frame = frame_of(&view, &sensor, walls.as_ref(), Some(&dets));
        let g = estimate(&frame, &cfg, None, 3);
        assert!(!g.is_empty());
        assert!(g.iter().all(|g| g.class == ObjectClass::Can));
    }

    /// A can standing on a narrow side at (x, y) under `yaw_rad`: on its
    /// 120 × 32 mm side (object x up) or its 80 × 32 mm end (object y up).
    fn can_on_edge(x: f64, y: f64, yaw_rad: f64, on_end: bool) -> SceneObject {
        let h = CAN_HALF_EXTENTS_M;
        let (stand, height) = if on_end {
            (
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 90f64.to_radians()),
                h[1],
            )
        } else {
            (
                UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -90f64.to_radians()),
                h[0],
            )
        };
        SceneObject {
            class: ObjectClass::Can,
            shape: Shape::Cuboid { half_extents_m: h },
            world_T_object: Isometry3::from_parts(
                Translation3::new(x, y, height),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw_rad) * stand,
            ),
        }
    }

    /// The suction cup does not fit on the top face of a can standing on a
    /// narrow side; with a parallel gripper as the second tool the can is
    /// grasped from above at the top face's centre, the fingers closing
    /// across the broad faces (checked against the pose built from the
    /// ground truth here, not against the validation's references).
    #[test]
    fn a_can_on_a_narrow_side_is_grasped_by_the_second_tool_across_its_broad_faces() {
        for on_end in [false, true] {
            let objects = vec![can_on_edge(0.05, -0.03, 0.6, on_end)];
            let (view, sensor, walls, cfg) = frame_for(&objects, Gripper::SUCTION);
            let frame = frame_of(&view, &sensor, walls.as_ref(), None);
            // The cup alone: the face is refused for its size, and a
            // parallel primary gripper makes no narrow-face grasps either.
            for gripper in [Gripper::SUCTION, Gripper::PARALLEL] {
                let cfg = EstimatorConfig { gripper, ..cfg };
                assert!(estimate(&frame, &cfg, None, 1).is_empty());
                let ex = explain(&frame, &cfg, Some(ObjectClass::Can), 1);
                assert!(ex.grasps.is_empty(), "on end {on_end}: {:?}", ex.grasps);
                let long = if on_end { 0.080 } else { 0.120 };
                let narrow = ex.outcomes.iter().any(|o| {
                    matches!(o, RegionOutcome::Refused(Refusal::FaceSize { long_m, short_m })
                        if (long_m - long).abs() < 0.004 && (short_m - 0.032).abs() < 0.004)
                });
                assert!(narrow, "on end {on_end}: {:?}", ex.outcomes);
            }
            let two = EstimatorConfig {
                second_tool: Some(Gripper::PARALLEL),
                ..cfg
            };
            let g = estimate(&frame, &two, Some(ObjectClass::Can), 1)[0];
            assert!(g.valid, "on end {on_end}: {:?}", g.reason);
            assert_eq!(g.tool, Tool::Parallel);
            assert_eq!(g.class, ObjectClass::Can);
            let opening = g.opening_width_m.unwrap();
            assert!((opening - (2.0 * CAN_HALF_EXTENTS_M[2] + 0.01)).abs() < 1e-9);
            let world_T_camera = view.world_T_camera;
            let world_T_grasp = world_T_camera * g.camera_T_grasp;
            let world_T_object = objects[0].world_T_object;
            let top = if on_end {
                2.0 * CAN_HALF_EXTENTS_M[1]
            } else {
                2.0 * CAN_HALF_EXTENTS_M[0]
            };
            let expected = Vector3::new(0.05, -0.03, top);
            let dp = (world_T_grasp.translation.vector - expected).norm();
            assert!(dp < 0.002, "on end {on_end}: position off by {dp} m");
            let approach = world_T_grasp.rotation * Vector3::z();
            assert!(
                approach.angle(&-Vector3::z()) < 1f64.to_radians(),
                "on end {on_end}: approach {approach:?}"
            );
            let closing = world_T_grasp.rotation * Vector3::x();
            let broad_normal = world_T_object.rotation * Vector3::z();
            assert!(
                closing.dot(&broad_normal).abs() > 1f64.to_radians().cos(),
                "on end {on_end}: closing {closing:?}, broad-face normal {broad_normal:?}"
            );
        }
    }

    /// A neighbour standing 10 mm from a broad face leaves no room for a
    /// finger: neither can is grasped by the parallel gripper.
    #[test]
    fn a_can_on_edge_with_a_neighbour_beside_its_broad_face_is_refused_for_clutter() {
        // Yaw 0: the broad faces face world ±x; the second can 32 + 10 mm away.
        let objects = vec![
            can_on_edge(0.0, 0.0, 0.0, false),
            can_on_edge(2.0 * CAN_HALF_EXTENTS_M[2] + 0.010, 0.0, 0.0, false),
        ];
        let (view, sensor, walls, mut cfg) = frame_for(&objects, Gripper::SUCTION);
        cfg.second_tool = Some(Gripper::PARALLEL);
        let frame = frame_of(&view, &sensor, walls.as_ref(), None);
        let grasps = estimate(&frame, &cfg, None, 3);
        assert!(!grasps.is_empty(), "both top faces are narrow can faces");
        for g in &grasps {
            assert!(!g.valid);
            assert_eq!(g.tool, Tool::Parallel);
            assert_eq!(g.reason, Some(InvalidReason::Clutter));
        }
    }

    /// The second tool only where the first finds nothing: a can lying flat
    /// is taken by suction even though a can on edge stands higher.
    #[test]
    fn the_second_tool_is_used_only_where_the_cup_finds_no_valid_grasp() {
        let mut objects = lone_objects();
        objects.push(can_on_edge(-0.05, -0.12, 0.3, true));
        let (view, sensor, walls, mut cfg) = frame_for(&objects, Gripper::SUCTION);
        let frame = frame_of(&view, &sensor, walls.as_ref(), None);
        let one = estimate(&frame, &cfg, Some(ObjectClass::Can), 3);
        cfg.second_tool = Some(Gripper::PARALLEL);
        let two = estimate(&frame, &cfg, Some(ObjectClass::Can), 3);
        assert!(!one.is_empty() && one.iter().all(|g| g.valid && g.tool == Tool::Suction));
        assert_eq!(one, two);
        // Without the flat can, the one on edge is taken.
        objects.remove(1);
        let (view, sensor, walls, _) = frame_for(&objects, Gripper::SUCTION);
        let frame = frame_of(&view, &sensor, walls.as_ref(), None);
        let g = estimate(&frame, &cfg, Some(ObjectClass::Can), 3);
        assert!(g.len() == 1 && g[0].valid && g[0].tool == Tool::Parallel);
    }

    /// A 30 × 120 mm strip of a can's broad face left uncovered by a can
    /// lying on it has the size of a narrow face, but the surface beyond
    /// its covered side rises instead of dropping: no narrow-face grasp.
    #[test]
    fn a_strip_of_a_covered_broad_face_is_not_taken_for_a_narrow_face() {
        let h = CAN_HALF_EXTENTS_M;
        let flat = |x: f64, z: f64| SceneObject {
            class: ObjectClass::Can,
            shape: Shape::Cuboid { half_extents_m: h },
            world_T_object: Isometry3::from_parts(
                Translation3::new(x, 0.02, z),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.0),
            ),
        };
        // The upper can covers the lower one's x from -10 mm on.
        let objects = vec![flat(0.0, h[2]), flat(0.030, 3.0 * h[2])];
        let (view, sensor, walls, mut cfg) = frame_for(&objects, Gripper::SUCTION);
        cfg.second_tool = Some(Gripper::PARALLEL);
        let frame = frame_of(&view, &sensor, walls.as_ref(), None);
        let ex = explain(&frame, &cfg, Some(ObjectClass::Can), 3);
        // The upper can is taken by the cup; the strip is refused for its size.
        assert!(ex.grasps.iter().all(|g| g.valid && g.tool == Tool::Suction));
        assert!(!ex.grasps.is_empty());
        for o in &ex.outcomes {
            assert!(
                !matches!(o, RegionOutcome::Grasp(g) if g.tool == Tool::Parallel),
                "{o:?}"
            );
        }
        let strip = ex.outcomes.iter().any(|o| {
            matches!(o, RegionOutcome::Refused(Refusal::FaceSize { long_m, short_m })
                if (long_m - 0.120).abs() < 0.008 && (short_m - 0.030).abs() < 0.008)
        });
        assert!(strip, "{:?}", ex.outcomes);
    }

    /// `drops_beside` on a synthetic overhead depth image: a 120 × 32 mm
    /// face at 1 m, its centre 100 mm off the optical axis along y, so its
    /// −y side faces the camera and its +y side faces away. What lies
    /// beyond each long side decides.
    #[test]
    fn the_drop_beside_a_narrow_face_needs_evidence_on_both_sides() {
        #[derive(Clone, Copy, Debug)]
        enum Beyond {
            Drop,
            Level,
            Cover,
            NoDepth,
        }
        use Beyond::*;
        let k = Intrinsics::from_hfov(640, 480, 60f64.to_radians());
        let check = |centre_y: f64, lo: Beyond, hi: Beyond| {
            let mut depth = DepthImage::empty(k.width, k.height);
            for r in 0..k.height {
                for c in 0..k.width {
                    let p = k.deproject_pixel(c, r, 1.0);
                    let dy = p.y - centre_y;
                    let beyond = if p.x.abs() > 0.060 {
                        Drop
                    } else if dy > 0.016 {
                        hi
                    } else if dy < -0.016 {
                        lo
                    } else {
                        Level
                    };
                    depth.data_m[(r * k.width + c) as usize] = match beyond {
                        Drop => 1.08,
                        Level => 1.0,
                        Cover => 0.97,
                        NoDepth => 0.0,
                    };
                }
            }
            let frame = Frame {
                depth: &depth,
                intrinsics: &k,
                walls: None,
                up_camera: -Vector3::z(),
                detections: None,
            };
            let face = FaceSpans {
                frame: &frame,
                centre: Point3::new(0.0, centre_y, 1.0),
                normal: -Vector3::z(),
                tol_m: 0.008,
                plane_tol_m: 0.0015,
            };
            let span = (Vector3::y(), -0.013, 0.013, Vector3::x(), -0.057, 0.057);
            face.drops_beside(span, 0.0, 0.011)
        };
        assert!(check(0.1, Drop, Drop));
        // A strip of a wider face, or of a covered one.
        assert!(!check(0.1, Drop, Level) && !check(0.1, Level, Drop));
        assert!(!check(0.1, Drop, Cover) && !check(0.1, Cover, Drop));
        // No depth on the side facing the camera: its own broad face at grazing
        // incidence. Not on the side facing away, and not on both.
        assert!(check(0.1, NoDepth, Drop));
        assert!(!check(0.1, Drop, NoDepth));
        assert!(!check(0.1, NoDepth, NoDepth));
        // A side beyond the image's border is no evidence.
        let border_y = 240.0 / k.fy - 0.02;
        assert!(!check(border_y, Drop, Drop));
    }
}
