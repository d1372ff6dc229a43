//! Parcel mode (Ch. 5.4): the empty table's depth is captured at calibration;
//! pixels at least 2 mm above it are parcels; suction points are scored by
//! the planarity and tilt of the patch under the cup and its distance from
//! the parcel's edges.

use super::collision::{check_approach, InvalidReason};
use super::{fit, segment, Grasp, Gripper};
use crate::camera::Intrinsics;
use crate::depth::DepthImage;
use crate::error::VisionError;
use crate::scene::objects::ObjectClass;
use image::{GrayImage, Luma};
use imageproc::distance_transform::euclidean_squared_distance_transform;
use imageproc::region_labelling::{connected_components, Connectivity};
use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// Parameters of parcel mode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ParcelConfig {
    /// Height above the table that counts as parcel, metres (the seed: 2 mm).
    pub min_height_m: f64,
    /// Suction cup radius, metres.
    pub cup_radius_m: f64,
    /// Largest RMS deviation from a plane under the cup, metres.
    pub max_patch_rms_m: f64,
    /// Largest tilt of the patch normal from vertical, radians. The default,
    /// 75°, is steeper than the 60° of bin picking
    /// ([`EstimatorConfig`](crate::grasp::EstimatorConfig)'s `max_tilt_rad`):
    /// a parcel leaning on a tray's rim shows its broad face at 60–75°, and
    /// the approach check still has to clear the rim and the neighbours.
    /// It also scales the tilt term of a suction point's score.
    pub max_tilt_rad: f64,
    /// Expected depth noise σ at 1 m, metres.
    pub sigma_at_1m_m: f64,
}

impl Default for ParcelConfig {
    fn default() -> Self {
        Self {
            min_height_m: 0.002,
            cup_radius_m: 0.015,
            max_patch_rms_m: 0.0008,
            max_tilt_rad: 75f64.to_radians(),
            sigma_at_1m_m: 60e-6,
        }
    }
}

/// Largest share of a region's border that may be overlapped by something higher.
pub const MAX_COVERED_FRACTION: f64 = 0.08;
/// Height step at a region's border that means "something lies over it", metres.
pub const COVER_STEP_M: f32 = 0.005;
/// How far outside the border to look for something higher, pixels.
pub const COVER_LOOK_PX: i64 = 12;
/// Largest share of a region's border that may be covered inside its
/// face's rectangle (see [`covered_inside_fraction`]).
pub const MAX_COVERED_INSIDE_FRACTION: f64 = 0.02;
/// How far inside the face's minimum-area rectangle a covered border pixel
/// must lie to count as cutting the face, metres.
pub const COVER_INSIDE_MARGIN_M: f64 = 0.005;

/// Share of the region's border pixels with a pixel up to [`COVER_LOOK_PX`]
/// further out that is closer to the camera by more than [`COVER_STEP_M`]:
/// another parcel lies over this one (its side wall rises from the border).
///
/// Only what stands above the calibrated table counts: a tray's rim, which
/// the table calibration includes, rising beside a parcel does not cover it.
pub fn covered_fraction(
    depth: &DepthImage,
    table: &DepthImage,
    labels: &[u32],
    id: u32,
    pixels: &[u32],
) -> f64 {
    let (border, covered) = covered_border(depth, table, labels, id, pixels);
    if border == 0 {
        0.0
    } else {
        covered.len() as f64 / border as f64
    }
}

/// The region's border pixel count and those of its border pixels that
/// something higher lies beside (see [`covered_fraction`]).
fn covered_border(
    depth: &DepthImage,
    table: &DepthImage,
    labels: &[u32],
    id: u32,
    pixels: &[u32],
) -> (usize, Vec<u32>) {
    let (w, h) = (depth.width as i64, depth.height as i64);
    let mut border = 0usize;
    let mut covered = Vec::new();
    for &p in pixels {
        let (c, r) = (i64::from(p) % w, i64::from(p) / w);
        let z = depth.data_m[p as usize];
        for (dc, dr) in [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)] {
            let (c1, r1) = (c + dc, r + dr);
            if c1 < 0 || r1 < 0 || c1 >= w || r1 >= h || labels[(r1 * w + c1) as usize] == id {
                continue;
            }
            border += 1;
            // Look further out: a covering parcel's side wall rises over several pixels.
            let hit = (1..=COVER_LOOK_PX).any(|k| {
                let (c2, r2) = (c + dc * k, r + dr * k);
                if c2 < 0 || r2 < 0 || c2 >= w || r2 >= h {
                    return false;
                }
                let q = (r2 * w + c2) as usize;
                labels[q] != id
                    && depth.data_m[q] > 0.0
                    && depth.data_m[q] < z - COVER_STEP_M
                    && depth.data_m[q] < table.data_m[q] - COVER_STEP_M
            });
            if hit {
                covered.push(p);
            }
            break;
        }
    }
    (border, covered)
}

/// Share of a region's border pixels that are covered (see
/// [`covered_fraction`]) and lie more than [`COVER_INSIDE_MARGIN_M`] inside
/// the minimum-area rectangle around the region in its own plane.
///
/// A taller parcel standing beside this one rises along an edge of its top
/// face: those border pixels lie on the rectangle's sides. A parcel lying
/// over a corner of it cuts the corner off the visible face: its border
/// runs across the rectangle, inside it. The first is harmless up to
/// [`MAX_COVERED_FRACTION`] of the border; of the second, more than
/// [`MAX_COVERED_INSIDE_FRACTION`] means the face is not the top of the
/// pile there.
pub fn covered_inside_fraction(
    depth: &DepthImage,
    table: &DepthImage,
    k: &Intrinsics,
    labels: &[u32],
    id: u32,
    pixels: &[u32],
) -> f64 {
    let (border, covered) = covered_border(depth, table, labels, id, pixels);
    if covered.is_empty() {
        return 0.0;
    }
    let pts: Vec<Point3<f64>> = pixels.iter().map(|&p| pixel_point(depth, k, p)).collect();
    fit::pca(&pts).map_or(0.0, |plane| {
        inside_share(depth, k, &plane, &pts, &covered, border)
    })
}

/// The camera-frame point of pixel index `i`.
fn pixel_point(depth: &DepthImage, k: &Intrinsics, i: u32) -> Point3<f64> {
    let w = depth.width;
    k.deproject_pixel(i % w, i / w, f64::from(depth.data_m[i as usize]))
}

/// [`covered_inside_fraction`] from its parts: the region's plane (its
/// points' PCA) and points, its covered border pixels and its border length.
fn inside_share(
    depth: &DepthImage,
    k: &Intrinsics,
    (c0, _, vecs): &fit::Pca,
    pts: &[Point3<f64>],
    covered: &[u32],
    border: usize,
) -> f64 {
    if border == 0 || covered.is_empty() {
        return 0.0;
    }
    // Coordinates in the face plane, along the rectangle's sides.
    let in_plane = |p: &Point3<f64>| {
        let d = p - c0;
        Vector2::new(d.dot(&vecs[1]), d.dot(&vecs[2]))
    };
    let flat: Vec<Vector2<f64>> = pts.iter().map(in_plane).collect();
    let Some(angle) = super::min_area_rect_angle(&flat) else {
        return 0.0;
    };
    let rot = nalgebra::Rotation2::new(-angle);
    let (mut lo, mut hi) = (
        Vector2::repeat(f64::INFINITY),
        Vector2::repeat(f64::NEG_INFINITY),
    );
    for q in &flat {
        let q = rot * q;
        lo = lo.inf(&q);
        hi = hi.sup(&q);
    }
    let inside = covered
        .iter()
        .filter(|&&p| {
            let q = rot * in_plane(&pixel_point(depth, k, p));
            let to_side = (q - lo).min().min((hi - q).min());
            to_side > COVER_INSIDE_MARGIN_M
        })
        .count();
    inside as f64 / border as f64
}

/// What both parcel-mode planners derive from the depth and table images.
struct Prepared {
    /// Expected depth noise σ at the table, metres.
    sigma: f64,
    /// Cup radius in pixels at the table.
    cup_px: f64,
    /// Segments of the parcel mask.
    seg: segment::Segmentation,
}

/// Segments the parcel mask of `depth`, keeping regions of at least
/// `min_cup_share` times the cup's area.
fn prepare(
    depth: &DepthImage,
    table: &DepthImage,
    k: &Intrinsics,
    cfg: &ParcelConfig,
    min_cup_share: f64,
) -> Result<Prepared, VisionError> {
    if table.width != depth.width || table.height != depth.height {
        return Err(VisionError::Depth(format!(
            "table image is {}x{} but the depth image is {}x{}",
            table.width, table.height, depth.width, depth.height
        )));
    }
    let mask: Vec<bool> = depth
        .data_m
        .iter()
        .zip(&table.data_m)
        .map(|(z, t)| *z > 0.0 && *t > 0.0 && f64::from(t - z) >= cfg.min_height_m)
        .collect();
    let z_ref = {
        let mut zs: Vec<f32> = table
            .data_m
            .iter()
            .step_by(53)
            .filter(|z| **z > 0.0)
            .copied()
            .collect();
        zs.sort_by(f32::total_cmp);
        f64::from(
            *zs.get(zs.len() / 2)
                .ok_or_else(|| VisionError::Depth("table image has no valid pixel".into()))?,
        )
    };
    let sigma = cfg.sigma_at_1m_m * z_ref * z_ref;
    let crease = segment::default_crease(k, z_ref, sigma);
    let jump = segment::default_max_jump_m(k, z_ref, sigma);
    let cup_px = cfg.cup_radius_m * k.fx / z_ref;
    let min_pixels = (min_cup_share * std::f64::consts::PI * cup_px * cup_px) as usize;
    let seg = segment::segment(depth, jump, &crease, min_pixels.max(10), Some(&mask));
    Ok(Prepared { sigma, cup_px, seg })
}

/// Best suction grasps on parcels, from the top parcel down (valid ones
/// first). A face that something lies on (see [`covered_fraction`] and
/// [`covered_inside_fraction`]) gives an invalid grasp, reason
/// [`InvalidReason::Covered`]: the best place to try when nothing else is left.
pub fn parcel_grasps(
    depth: &DepthImage,
    table: &DepthImage,
    k: &Intrinsics,
    up_camera: &Vector3<f64>,
    cfg: &ParcelConfig,
    max_grasps: usize,
) -> Result<Vec<Grasp>, VisionError> {
    let Prepared { sigma, cup_px, seg } = prepare(depth, table, k, cfg, 1.0)?;
    let w = depth.width;
    let point = |i: u32| pixel_point(depth, k, i);
    let mut order: Vec<(f64, usize)> = seg
        .segments
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let top = s
                .pixels
                .iter()
                .step_by(5)
                .map(|&p| point(p).coords.dot(up_camera))
                .fold(f64::NEG_INFINITY, f64::max);
            (top, i)
        })
        .collect();
    order.sort_by(|a, b| b.0.total_cmp(&a.0));
    let gripper = Gripper::Suction {
        cup_radius_m: cfg.cup_radius_m,
        tool_radius_m: cfg.cup_radius_m + 0.005,
        tool_length_m: 0.25,
    };
    let mut out = Vec::new();
    for &(top, si) in order.iter().take(12) {
        let s = &seg.segments[si];
        let pts: Vec<Point3<f64>> = s.pixels.iter().map(|&p| point(p)).collect();
        let plane = fit::pca(&pts);
        // Something lies on it: its best suction point is returned, but not
        // as a valid grasp.
        let (border, covered_px) = covered_border(depth, table, &seg.labels, si as u32, &s.pixels);
        let covered = covered_px.len() as f64 > MAX_COVERED_FRACTION * border as f64
            || plane.as_ref().is_some_and(|plane| {
                inside_share(depth, k, plane, &pts, &covered_px, border)
                    > MAX_COVERED_INSIDE_FRACTION
            });
        // Distance of every region pixel to the nearest pixel outside the region.
        let (bx0, by0, bx1, by1) = s.bbox;
        let (bw, bh) = (bx1 - bx0 + 3, by1 - by0 + 3);
        let mut outside = GrayImage::from_pixel(bw, bh, Luma([255u8]));
        for &p in &s.pixels {
            let (c, r) = (p % w, p / w);
            outside.put_pixel(c - bx0 + 1, r - by0 + 1, Luma([0]));
        }
        // Pixels the region encloses that lie on its plane (or have no
        // depth) are holes the segmentation left around sensor dropouts,
        // not edges of the face.
        if let Some((c0, _, vecs)) = plane {
            let on_face = |i: usize| {
                depth.data_m[i] <= 0.0
                    || (point(i as u32) - c0).dot(&vecs[0]).abs() < ENCLOSED_ON_FACE_M + 3.0 * sigma
            };
            fill_enclosed(&mut outside, bx0, by0, w, on_face);
        }
        let dist2 = euclidean_squared_distance_transform(&outside);
        let stride = ((cup_px / 3.0) as u32).max(1);
        let mut best: Option<(f64, Isometry3<f64>, [f64; 2])> = None;
        for &p in &s.pixels {
            let (c, r) = (p % w, p / w);
            if c % stride != 0 || r % stride != 0 {
                continue;
            }
            let edge_px = dist2.get_pixel(c - bx0 + 1, r - by0 + 1)[0].sqrt();
            let z = f64::from(depth.data_m[p as usize]);
            let r_px = cfg.cup_radius_m * k.fx / z;
            if edge_px + EDGE_CREDIT_PX < r_px {
                continue;
            }
            // The patch under the cup.
            let mut patch = Vec::new();
            let rr = r_px.ceil() as i64;
            let step = ((r_px / 6.0) as i64).max(1);
            let mut dr = -rr;
            while dr <= rr {
                let mut dc = -rr;
                while dc <= rr {
                    let (cc, rw) = (c as i64 + dc, r as i64 + dr);
                    if ((dr * dr + dc * dc) as f64) <= r_px * r_px
                        && cc >= 0
                        && rw >= 0
                        && (cc as u32) < w
                        && (rw as u32) < depth.height
                    {
                        let j = rw as u32 * w + cc as u32;
                        if seg.labels[j as usize] == si as u32 {
                            patch.push(point(j));
                        }
                    }
                    dc += step;
                }
                dr += step;
            }
            let Some((c0, vals, vecs)) = fit::pca(&patch) else {
                continue;
            };
            let rms = vals[0].sqrt();
            let mut n = vecs[0];
            if n.dot(up_camera) < 0.0 {
                n = -n;
            }
            let tilt = n.dot(up_camera).clamp(-1.0, 1.0).acos();
            if rms > cfg.max_patch_rms_m + 2.0 * sigma || tilt > cfg.max_tilt_rad {
                continue;
            }
            let edge_m = edge_px * z / k.fx;
            let score =
                (edge_m / cfg.cup_radius_m).min(3.0) - rms / 0.0005 - tilt / cfg.max_tilt_rad;
            if best.as_ref().is_none_or(|b| score > b.0) {
                let zax = -n;
                let (yax, zy) = fit::orthonormal_pair(&zax);
                let xax = -zy;
                let q = Point3::from(k.deproject_pixel(c, r, z).coords);
                // On the fitted plane, under the pixel.
                let q = q - n * (q - c0).dot(&n);
                let pose = Isometry3::from_parts(
                    Translation3::from(q.coords),
                    UnitQuaternion::from_rotation_matrix(&Rotation3::from_basis_unchecked(&[
                        xax, yax, zax,
                    ])),
                );
                best = Some((score, pose, [f64::from(c) + 0.5, f64::from(r) + 0.5]));
            }
        }
        let Some((score, pose, pixel)) = best else {
            continue;
        };
        let check = check_approach(
            &pose,
            &gripper,
            0.0,
            0.0,
            up_camera,
            cfg.max_tilt_rad + 0.1,
            None,
            depth,
            k,
        );
        let reason = if covered {
            Some(InvalidReason::Covered)
        } else {
            check.err()
        };
        out.push(Grasp {
            class: ObjectClass::Parcel,
            camera_T_grasp: pose,
            valid: reason.is_none(),
            reason,
            score: top + 0.001 * score,
            tool: super::Tool::Suction,
            opening_width_m: None,
            pixel,
        });
        if out.iter().filter(|g| g.valid).count() >= max_grasps {
            break;
        }
    }
    out.sort_by_key(|g| std::cmp::Reverse(g.valid));
    out.truncate(max_grasps.max(1));
    Ok(out)
}

/// Largest distance from a region's plane of an enclosed pixel that
/// counts as part of the face, metres.
const ENCLOSED_ON_FACE_M: f64 = 0.002;
/// Pixels credited to a suction point's distance from its region's edge:
/// half of the [`segment::BORDER_EROSION_PX`] the crease test takes off
/// every border. The distance transform measures to the centre of the
/// nearest pixel outside, so the cup's lip still stays about 1.5 px inside
/// the real face (2 mm at 1.65 m and 960 px), and a 30 mm cup fits a face
/// about 35 mm wide instead of about 41 mm.
pub const EDGE_CREDIT_PX: f64 = segment::BORDER_EROSION_PX / 2.0;

/// Marks as inside the pixels of `outside` (255: not in the region, 0: in
/// it; the region's bounding box with a 1-pixel frame, its first inner pixel
/// at image pixel `(x0, y0)` of an image `width` wide) that the region
/// encloses and for which `on_face` (given the image pixel index) holds.
fn fill_enclosed(
    outside: &mut GrayImage,
    x0: u32,
    y0: u32,
    width: u32,
    on_face: impl Fn(usize) -> bool,
) {
    let (bw, bh) = outside.dimensions();
    // Components of the pixels outside the region; those the frame does not
    // belong to are enclosed.
    let parts = connected_components(&*outside, Connectivity::Four, Luma([0u8]));
    let frame = parts.get_pixel(0, 0)[0];
    for y in 1..bh.saturating_sub(1) {
        for x in 1..bw.saturating_sub(1) {
            let part = parts.get_pixel(x, y)[0];
            if part != 0 && part != frame && on_face(((y0 + y - 1) * width + x0 + x - 1) as usize) {
                outside.put_pixel(x, y, Luma([0]));
            }
        }
    }
}

/// Height band under a segment's highest point that counts as its top face, metres.
const TOP_BAND_M: f64 = 0.006;
/// Smallest share of a segment's pixels in its top band: a top face, not a side wall.
const MIN_TOP_SHARE: f64 = 0.5;
/// Smallest height / top-width ratio of a parcel worth toppling.
const MIN_TOPPLE_RATIO: f64 = 1.0;
/// How far below the top the tool touches the parcel's side, metres.
pub const PUSH_BELOW_TOP_M: f64 = 0.01;
/// Height above the table that counts as an obstacle for the tool or the falling parcel, metres.
const OBSTACLE_HEIGHT_M: f64 = 0.005;
/// How far past the parcel's far side the tool's push ends, metres.
const PUSH_OVERSHOOT_M: f64 = 0.03;
/// Gap between the tool and the parcel's side where the tool comes down, metres.
pub const TOOL_GAP_M: f64 = 0.008;
/// Clearance the tool needs around it while it comes down, metres.
const TOOL_CLEARANCE_M: f64 = 0.003;
/// Push directions tried, degrees from straight across the top face's long axis.
const PUSH_ANGLES_DEG: [f64; 3] = [0.0, 30.0, 50.0];
/// How far beyond the top face's front edge a seen point still counts as
/// the parcel's own side, metres.
const OWN_SIDE_M: f64 = 0.01;
/// Free table wanted beyond a parcel's height for it to fall on, metres.
const FALL_MARGIN_M: f64 = 0.03;
/// A push starting this close to one in `avoid` is not planned again, metres.
pub const AVOID_RADIUS_M: f64 = 0.03;
/// Longest free run looked for beside a parcel, metres.
const MAX_FREE_RUN_M: f64 = 0.25;
/// How far beyond a parcel the room before the edge of the view is looked
/// for; further counts as unlimited, metres.
const MAX_ROOM_RUN_M: f64 = 0.7;
/// Step of the free-table walk, metres.
const RUN_STEP_M: f64 = 0.002;

/// A push that topples a parcel standing on a narrow face, planned from the
/// depth image and the calibration table depth alone. The tool comes down
/// beside the parcel's top face, touches its side [`PUSH_BELOW_TOP_M`] under
/// the top and moves horizontally across the face's short axis, so the
/// parcel tips over onto a broad face.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TopplePush {
    /// Where the tool tip comes down beside the parcel, [`TOOL_GAP_M`] from
    /// its side and [`PUSH_BELOW_TOP_M`] under its top, camera frame, metres.
    pub start: Point3<f64>,
    /// Horizontal unit push direction, camera frame.
    pub direction: Vector3<f64>,
    /// How far the tip then moves horizontally, metres.
    pub travel_m: f64,
    /// Height of the parcel's top above the table, metres.
    pub top_height_m: f64,
    /// Width of its top face along the push, metres.
    pub top_width_m: f64,
    /// Length of its top face across the push (the long axis), metres.
    pub top_length_m: f64,
    /// Free table beyond the parcel in the push direction, metres (at most 0.25 m).
    pub free_run_m: f64,
    /// Free table in the push direction between the parcel and the first of
    /// the point where its top would leave the camera's view and fixed
    /// structure (a tray's rim), gaps beyond neighbours included, metres;
    /// 0.7 m when neither lies within 0.7 m, however crowded the way.
    pub room_m: f64,
    /// Pixel of the top face's centre.
    pub pixel: [f64; 2],
}

/// One candidate push direction of a parcel.
struct PushChoice {
    /// Preference: free run (up to what the parcel needs) and a bias inwards.
    key: f64,
    /// Horizontal unit direction, camera frame.
    dir: Vector3<f64>,
    /// Where the tool comes down, camera frame.
    start: Point3<f64>,
    /// Width of the top face along `dir`, metres.
    across: f64,
    /// Free table beyond the face along `dir`, metres.
    free: f64,
    /// Room before the edge of the view along `dir`, metres.
    room: f64,
}

/// Long and short axes of 2-D points: (mean, long axis unit vector).
pub fn principal_axis_2d(pts: &[[f64; 2]]) -> Option<([f64; 2], [f64; 2])> {
    if pts.len() < 3 {
        return None;
    }
    let n = pts.len() as f64;
    let (mx, my) = pts
        .iter()
        .fold((0.0, 0.0), |a, p| (a.0 + p[0] / n, a.1 + p[1] / n));
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in pts {
        let (dx, dy) = (p[0] - mx, p[1] - my);
        sxx += dx * dx;
        sxy += dx * dy;
        syy += dy * dy;
    }
    // Angle of the largest eigenvector of [[sxx, sxy], [sxy, syy]].
    let a = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    Some(([mx, my], [a.cos(), a.sin()]))
}

/// Plans a [`TopplePush`] for the parcel that stands tallest relative to its
/// top face's width (a parcel on an edge or a narrow face), for when no
/// suction point is left. The top face's long axis comes from the principal
/// axes of its pixels; the push goes along the short axis, to the side with
/// more free table before the image border or another parcel, from a start
/// where the tool (radius `tool_radius_m`) comes down clear of everything.
/// A side with less room ([`TopplePush::room_m`]) than the parcel's height
/// and a margin is not pushed towards: the parcel, or the neighbours it
/// falls against, would be shoved out of the view or against a rim.
/// Pushes that would start within [`AVOID_RADIUS_M`] of a point in `avoid`
/// (camera frame: the starts of pushes that did not help) are left out.
/// `None` when no parcel is visible or none stands taller than its top is wide.
///
/// The regions are those parcel mode grasps from (at least the cup's area)
/// first; when none of them gives a push, regions down to
/// [`SMALL_TOP_CUP_SHARE`] of it too: a parcel standing on its narrowest
/// side shows a top too small to hold the cup, and the grasps' segmentation
/// drops it.
pub fn topple_push(
    depth: &DepthImage,
    table: &DepthImage,
    k: &Intrinsics,
    up_camera: &Vector3<f64>,
    cfg: &ParcelConfig,
    tool_radius_m: f64,
    avoid: &[Point3<f64>],
) -> Result<Option<TopplePush>, VisionError> {
    for (min_cup_share, small) in [
        (1.0, None),
        (SMALL_TOP_CUP_SHARE, Some(SMALL_TOP_MIN_WIDTH_M)),
    ] {
        let Prepared { seg, .. } = prepare(depth, table, k, cfg, min_cup_share)?;
        let push = push_from(
            &seg,
            small,
            depth,
            table,
            k,
            up_camera,
            tool_radius_m,
            avoid,
        );
        if push.is_some() {
            return Ok(push);
        }
    }
    Ok(None)
}

/// Smallest region, as a share of the cup's area, that [`topple_push`]
/// considers when no region large enough to hold the cup gives a push: a
/// disc of half the cup's radius.
pub const SMALL_TOP_CUP_SHARE: f64 = 0.25;
/// Narrowest top, as [`TopplePush::top_width_m`] measures it, of a region
/// smaller than the cup that [`topple_push`] pushes, metres. The narrowest
/// parcel, 20 mm, measures about 10 mm (the segmentation erodes its
/// borders); slivers of faces seen between parcels measure 1–2 mm.
pub const SMALL_TOP_MIN_WIDTH_M: f64 = 0.006;

/// [`topple_push`] on the regions of `seg`; with `small_min_width_m`, only
/// on top faces (not the upper edge of a steep face) at least that wide.
#[allow(clippy::too_many_arguments)]
fn push_from(
    seg: &segment::Segmentation,
    small_min_width_m: Option<f64>,
    depth: &DepthImage,
    table: &DepthImage,
    k: &Intrinsics,
    up_camera: &Vector3<f64>,
    tool_radius_m: f64,
    avoid: &[Point3<f64>],
) -> Option<TopplePush> {
    let up = up_camera.normalize();
    let (e1, e2) = fit::orthonormal_pair(&up);
    let (w, h) = (depth.width, depth.height);
    let height_at = |i: usize| -> Option<f64> {
        let (z, t) = (depth.data_m[i], table.data_m[i]);
        if z <= 0.0 || t <= 0.0 {
            return None;
        }
        let (c, r) = (i as u32 % w, i as u32 / w);
        let p = k.deproject_pixel(c, r, f64::from(z));
        let q = k.deproject_pixel(c, r, f64::from(t));
        Some((p - q).dot(&up))
    };
    // The table calibration may include fixed structure (a tray's rim): its
    // height above the table plane (the median of the calibration), which
    // the tool must not run into and a parcel cannot fall through.
    let floor = {
        let mut hs: Vec<f64> = (0..table.data_m.len())
            .step_by(7)
            .filter(|&i| table.data_m[i] > 0.0)
            .map(|i| {
                let (c, r) = (i as u32 % w, i as u32 / w);
                k.deproject_pixel(c, r, f64::from(table.data_m[i]))
                    .coords
                    .dot(&up)
            })
            .collect();
        if hs.is_empty() {
            return None;
        }
        let mid = hs.len() / 2;
        *hs.select_nth_unstable_by(mid, f64::total_cmp).1
    };
    let fixed_at = |i: usize| -> f64 {
        let t = table.data_m[i];
        if t <= 0.0 {
            return 0.0;
        }
        let (c, r) = (i as u32 % w, i as u32 / w);
        let v = k.deproject_pixel(c, r, f64::from(t)).coords.dot(&up) - floor;
        if v > OBSTACLE_HEIGHT_M {
            v
        } else {
            0.0
        }
    };
    // Height above the table plane of what the depth image shows.
    let above_floor = |i: usize| height_at(i).map(|v| v + fixed_at(i));
    // Points of the fixed structure (every other pixel): (height, camera frame).
    let fixed: Vec<(f64, Point3<f64>)> = (0..h)
        .step_by(2)
        .flat_map(|r| (0..w).step_by(2).map(move |c| (r * w + c) as usize))
        .filter_map(|i| {
            let v = fixed_at(i);
            (v > 0.0).then(|| {
                let (c, r) = (i as u32 % w, i as u32 / w);
                (v, k.deproject_pixel(c, r, f64::from(table.data_m[i])))
            })
        })
        .collect();
    // Whether a body reaching down to `low_h` above the table would meet
    // fixed structure when it moves along `dir` (horizontal) for `travel`
    // metres: a segment across `dir`, `half_width` to either side of `from`,
    // thickened by `radius` — the tool (a disc: no width), or the front face
    // of the parcel it pushes (no thickness), which the tool must not
    // squeeze against a rim. What lies behind `from` is not in the way.
    let sweep_blocked = |from: &Point3<f64>,
                         dir: &Vector3<f64>,
                         travel: f64,
                         half_width: f64,
                         radius: f64,
                         low_h: f64| {
        let side = up.cross(dir);
        fixed.iter().any(|(v, p)| {
            if *v < low_h - TOOL_CLEARANCE_M {
                return false;
            }
            let rel = p - from;
            let along = rel.dot(dir);
            let across = rel.dot(&side).abs();
            let da = (-along).max(along - travel).max(0.0);
            let db = (across - half_width).max(0.0);
            da.hypot(db) < radius + TOOL_CLEARANCE_M
        })
    };
    // Whether anything seen in the depth image lies inside the vertical
    // column the tool sweeps when it comes down to `tip` (camera frame),
    // higher than `OBSTACLE_HEIGHT_M` under the tip.
    let column_blocked = |tip: &Point3<f64>, tip_h: f64| -> bool {
        let Some((c0, r0)) = k.pixel_of(tip) else {
            return true;
        };
        let reach = (tool_radius_m + TOOL_CLEARANCE_M) * 3.0;
        let rp = (reach * k.fx / tip.z).ceil() as i64 + 2;
        let top = tip + up * 0.3;
        let (c1, r1) = k
            .project(&top)
            .map(|(u, v)| (u as i64, v as i64))
            .unwrap_or((i64::from(c0), i64::from(r0)));
        let (cmin, cmax) = (i64::from(c0).min(c1) - rp, i64::from(c0).max(c1) + rp);
        let (rmin, rmax) = (i64::from(r0).min(r1) - rp, i64::from(r0).max(r1) + rp);
        for r in rmin.max(0)..=rmax.min(i64::from(h) - 1) {
            for c in cmin.max(0)..=cmax.min(i64::from(w) - 1) {
                let i = (r as u32 * w + c as u32) as usize;
                let Some(v) = above_floor(i) else {
                    continue;
                };
                if v < tip_h - OBSTACLE_HEIGHT_M {
                    continue;
                }
                let p = k.deproject_pixel(c as u32, r as u32, f64::from(depth.data_m[i]));
                let rel = p - tip;
                let horizontal = rel - up * rel.dot(&up);
                if horizontal.norm() < tool_radius_m + TOOL_CLEARANCE_M {
                    return true;
                }
            }
        }
        false
    };
    let mut best: Option<(f64, TopplePush)> = None;
    for (si, s) in seg.segments.iter().enumerate() {
        let pts: Vec<(f64, Point3<f64>)> = s
            .pixels
            .iter()
            .filter_map(|&p| {
                let v = height_at(p as usize)?;
                let z = f64::from(depth.data_m[p as usize]);
                Some((v, k.deproject_pixel(p % w, p / w, z)))
            })
            .collect();
        if pts.len() < 10 {
            continue;
        }
        let mut hs: Vec<f64> = pts.iter().map(|p| p.0).collect();
        hs.sort_by(f64::total_cmp);
        let top = hs[(hs.len() - 1) * 98 / 100];
        let band: Vec<&(f64, Point3<f64>)> =
            pts.iter().filter(|p| p.0 >= top - TOP_BAND_M).collect();
        if band.len() < 10 {
            continue;
        }
        // Most of a top face lies in the band; a steep face (a side wall, or
        // a parcel leaning on another) reaches it only along its upper edge.
        let top_face = band.len() as f64 >= MIN_TOP_SHARE * pts.len() as f64;
        let flat: Vec<[f64; 2]> = band
            .iter()
            .map(|p| [p.1.coords.dot(&e1), p.1.coords.dot(&e2)])
            .collect();
        let Some((m, a)) = principal_axis_2d(&flat) else {
            continue;
        };
        let b = [-a[1], a[0]];
        let extent = |ax: [f64; 2]| {
            let (lo, hi) = flat
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |acc, p| {
                    let t = (p[0] - m[0]) * ax[0] + (p[1] - m[1]) * ax[1];
                    (acc.0.min(t), acc.1.max(t))
                });
            (lo, hi)
        };
        let pixel_m = f64::from(s.min_depth_m) / k.fx;
        let (blo, bhi) = extent(b);
        let (alo, ahi) = extent(a);
        let width = bhi - blo + pixel_m;
        let length = ahi - alo + pixel_m;
        let ratio = top / width;
        if top_face && ratio < MIN_TOPPLE_RATIO {
            continue;
        }
        if small_min_width_m.is_some_and(|min_width| !top_face || width < min_width) {
            continue;
        }
        // Centre of the top face (camera frame) and its height above the table.
        let n = band.len() as f64;
        let centre = Point3::from(
            band.iter()
                .fold(Vector3::zeros(), |acc, p| acc + p.1.coords)
                / n,
        );
        let centre_h = band.iter().map(|p| p.0).sum::<f64>() / n;
        let b3 = (e1 * b[0] + e2 * b[1]).normalize();
        let contact_h = (top - PUSH_BELOW_TOP_M).max(top / 2.0);
        let a3 = up.cross(&b3);
        // Extent of the top band behind and ahead of the centre along `dir`.
        let reach = |dir: &Vector3<f64>| {
            band.iter().fold((0.0f64, 0.0f64), |acc, p| {
                let t = (p.1 - centre).dot(dir);
                (acc.0.max(-t), acc.1.max(t))
            })
        };
        let mut choice: Option<PushChoice> = None;
        // Straight across the long axis first; if the tool cannot come down
        // on either side, across at an angle (still tipping the parcel over).
        for angle in PUSH_ANGLES_DEG {
            if choice.is_some() {
                break;
            }
            let (sa, ca) = angle.to_radians().sin_cos();
            for dir in [
                b3 * ca + a3 * sa,
                -(b3 * ca + a3 * sa),
                b3 * ca - a3 * sa,
                -(b3 * ca - a3 * sa),
            ]
            .into_iter()
            .take(if angle == 0.0 { 2 } else { 4 })
            {
                // Distances from the centre to the face's back edge (where the
                // tool comes down) and to its front edge.
                let (back, front) = reach(&dir);
                let start = centre
                    - dir * (back + tool_radius_m + TOOL_GAP_M)
                    - up * (centre_h - contact_h);
                if avoid.iter().any(|a| (a - start).norm() < AVOID_RADIUS_M) {
                    continue;
                }
                // The parcel's front face, which the push moves as far as the
                // tool's overshoot, its half-width across `dir`.
                let side = up.cross(&dir);
                let half_width = band
                    .iter()
                    .map(|p| (p.1 - centre).dot(&side).abs())
                    .fold(0.0, f64::max);
                let front_at = centre + dir * front - up * centre_h;
                if column_blocked(&start, contact_h)
                    || sweep_blocked(
                        &start,
                        &dir,
                        TOOL_GAP_M + back + front + PUSH_OVERSHOOT_M,
                        0.0,
                        tool_radius_m,
                        contact_h,
                    )
                    || sweep_blocked(&front_at, &dir, PUSH_OVERSHOOT_M, half_width, 0.0, 0.0)
                {
                    continue;
                }
                // Free table beyond the face in the push direction, at table
                // level, up to the first thing standing on it; and the room
                // the push has before the edge of the view or fixed
                // structure: the free table between there and the edge,
                // into which a neighbour the parcel falls against is shoved
                // (a chain of them), counted where the parcel's top would
                // still be in view.
                let base = centre - up * centre_h;
                let (mut free, mut room) = (0.0, 0.0);
                let mut met_neighbour = false;
                let mut reached_edge = false;
                let mut d = front + RUN_STEP_M;
                while d - front < MAX_ROOM_RUN_M {
                    let q = base + dir * d;
                    let Some((c, r)) = k.pixel_of(&q) else {
                        reached_edge = true;
                        break;
                    };
                    reached_edge |= k.pixel_of(&(q + up * top)).is_none();
                    let i = (r * w + c) as usize;
                    // Nothing is shoved past fixed structure (a tray's rim).
                    reached_edge |= fixed_at(i) > 0.0;
                    // Something standing on the table there, unless it is
                    // this parcel's own side seen in perspective.
                    let occupied = seg.labels[i] != si as u32
                        && above_floor(i).is_some_and(|v| v > OBSTACLE_HEIGHT_M)
                        && (k.deproject_pixel(c, r, f64::from(depth.data_m[i])) - centre).dot(&dir)
                            > front + OWN_SIDE_M;
                    met_neighbour |= occupied;
                    if !occupied {
                        if !reached_edge {
                            room += RUN_STEP_M;
                        }
                        if !met_neighbour && free < MAX_FREE_RUN_M {
                            free += RUN_STEP_M;
                        }
                    }
                    if reached_edge && (met_neighbour || free >= MAX_FREE_RUN_M) {
                        // Neither figure can grow any more.
                        break;
                    }
                    d += RUN_STEP_M;
                }
                if !reached_edge {
                    room = MAX_ROOM_RUN_M;
                }
                // Not where the parcel, or what it falls against, would be
                // shoved out of the view (or against a rim), with less room
                // than the parcel needs to fall on: its height and a margin.
                let need = top + FALL_MARGIN_M;
                if room < need {
                    continue;
                }
                // Of the other sides, the one with more free table (up to
                // what the parcel needs); within about 1 cm, the one towards
                // the optical axis, away from the edge of the view.
                let inward = -(centre.coords - up * centre.coords.dot(&up))
                    .try_normalize(1e-9)
                    .map_or(0.0, |c| c.dot(&dir));
                let key = free.min(need) + 0.01 * inward;
                if choice.as_ref().is_none_or(|c| key > c.key) {
                    choice = Some(PushChoice {
                        key,
                        dir,
                        start,
                        across: back + front,
                        free,
                        room,
                    });
                }
            }
        }
        let Some(PushChoice {
            dir,
            start,
            across,
            free,
            room,
            ..
        }) = choice
        else {
            continue;
        };
        // Parcels standing on a narrow face first; a steep face's upper edge
        // (pushed across, to tip a leaning parcel over) only when none is left.
        let score = (free / top).min(1.0) + if top_face { ratio } else { -10.0 };
        if best.as_ref().is_none_or(|b| score > b.0) {
            let (u, v) = k.project(&centre).unwrap_or((0.0, 0.0));
            best = Some((
                score,
                TopplePush {
                    start,
                    direction: dir,
                    travel_m: TOOL_GAP_M + across + PUSH_OVERSHOOT_M,
                    top_height_m: top,
                    top_width_m: width,
                    top_length_m: length,
                    free_run_m: free,
                    room_m: room,
                    pixel: [u, v],
                },
            ));
        }
    }
    best.map(|b| b.1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::objects::Shape;
    use crate::scene::render::{render, RenderObject};
    use crate::scene::{look_at, Sensor};

    #[test]
    fn a_lone_flat_parcel_is_grasped_on_its_top_face_away_from_the_edges() {
        let k = Sensor::zivid().with_width(480).intrinsics;
        let world_T_camera = look_at(&Point3::new(0.0, 0.0, 1.25), &Point3::origin());
        let h = [0.10, 0.07, 0.04];
        let shape = Shape::Cuboid { half_extents_m: h };
        let world_T_parcel = Isometry3::translation(0.05, 0.02, h[2]);
        let table = render(&k, &world_T_camera, None, &[]);
        let scene = render(
            &k,
            &world_T_camera,
            None,
            &[RenderObject {
                shape: &shape,
                world_T_object: world_T_parcel,
            }],
        );
        let table = DepthImage::from_vec(k.width, k.height, table.depth_m).unwrap();
        let depth = DepthImage::from_vec(k.width, k.height, scene.depth_m).unwrap();
        let up = world_T_camera.inverse().rotation * Vector3::z();
        let g = parcel_grasps(&depth, &table, &k, &up, &ParcelConfig::default(), 1).unwrap();
        assert_eq!(g.len(), 1);
        assert!(g[0].valid);
        let p = world_T_camera * Point3::from(g[0].camera_T_grasp.translation.vector);
        assert!((p.z - 2.0 * h[2]).abs() < 0.001, "{p}");
        let cup = ParcelConfig::default().cup_radius_m;
        assert!(
            (p.x - 0.05).abs() <= h[0] - cup && (p.y - 0.02).abs() <= h[1] - cup,
            "{p}"
        );
        let z = world_T_camera.rotation * (g[0].camera_T_grasp.rotation * Vector3::z());
        assert!(z.z < -0.999, "{z}");
    }

    #[test]
    fn a_table_image_of_another_size_is_rejected() {
        let k = Sensor::ideal().with_width(64).intrinsics;
        let d = DepthImage::empty(k.width, k.height);
        let t = DepthImage::empty(32, 24);
        assert!(parcel_grasps(&d, &t, &k, &(-Vector3::z()), &ParcelConfig::default(), 1).is_err());
    }

    /// Depth and table images of boxes on the table, seen from 1.25 m above.
    fn frame(
        boxes: &[([f64; 3], Isometry3<f64>)],
    ) -> (Intrinsics, Isometry3<f64>, DepthImage, DepthImage) {
        frame_from(boxes, 1.25)
    }

    /// Depth and table images of boxes on the table, seen from `height_m` above.
    fn frame_from(
        boxes: &[([f64; 3], Isometry3<f64>)],
        height_m: f64,
    ) -> (Intrinsics, Isometry3<f64>, DepthImage, DepthImage) {
        let k = Sensor::zivid().with_width(960).intrinsics;
        let world_T_camera = look_at(&Point3::new(0.0, 0.0, height_m), &Point3::origin());
        let shapes: Vec<Shape> = boxes
            .iter()
            .map(|(h, _)| Shape::Cuboid { half_extents_m: *h })
            .collect();
        let objs: Vec<RenderObject<'_>> = shapes
            .iter()
            .zip(boxes)
            .map(|(s, (_, p))| RenderObject {
                shape: s,
                world_T_object: *p,
            })
            .collect();
        let table = render(&k, &world_T_camera, None, &[]);
        let scene = render(&k, &world_T_camera, None, &objs);
        (
            k,
            world_T_camera,
            DepthImage::from_vec(k.width, k.height, scene.depth_m).unwrap(),
            DepthImage::from_vec(k.width, k.height, table.depth_m).unwrap(),
        )
    }

    #[test]
    fn the_principal_axis_of_points_along_a_line_is_that_line() {
        let (s, c) = 30f64.to_radians().sin_cos();
        let pts: Vec<[f64; 2]> = (0..50)
            .map(|i| {
                let t = f64::from(i) * 0.01 - 0.25;
                let n = if i % 2 == 0 { 0.002 } else { -0.002 };
                [1.0 + t * c - n * s, 2.0 + t * s + n * c]
            })
            .collect();
        let (m, a) = principal_axis_2d(&pts).unwrap();
        assert!(
            (m[0] - 1.0).abs() < 0.01 && (m[1] - 2.0).abs() < 0.01,
            "{m:?}"
        );
        assert!((a[0] * c + a[1] * s).abs() > 0.9999, "{a:?}");
        assert!(principal_axis_2d(&pts[..2]).is_none());
    }

    /// A 160 × 24 × 100 mm box standing on its narrow face, turned 30° about
    /// the vertical, with a low flat box 70 mm away on one side.
    #[test]
    fn a_parcel_on_edge_has_no_suction_point_and_is_pushed_over_across_its_top_face() {
        let yaw = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 30f64.to_radians());
        let long = yaw * Vector3::x();
        let across = yaw * Vector3::y();
        let centre = Vector3::new(0.05, 0.02, 0.05);
        let edge = (
            [0.08, 0.012, 0.05],
            Isometry3::from_parts(centre.into(), yaw),
        );
        let low_centre = centre + across * 0.13;
        let low = (
            [0.05, 0.05, 0.01],
            Isometry3::from_parts(Translation3::new(low_centre.x, low_centre.y, 0.01), yaw),
        );
        for boxes in [vec![edge], vec![edge, low]] {
            let (k, world_T_camera, depth, table) = frame(&boxes);
            let up = world_T_camera.inverse().rotation * Vector3::z();
            let cfg = ParcelConfig::default();
            let grasps = parcel_grasps(&depth, &table, &k, &up, &cfg, 1).unwrap();
            // The low box offers a grasp; the box on edge does not.
            assert_eq!(
                grasps.iter().any(|g| g.valid),
                boxes.len() == 2,
                "{grasps:?}"
            );
            let push = topple_push(&depth, &table, &k, &up, &cfg, 0.01, &[])
                .unwrap()
                .expect("a push");
            let dir = world_T_camera.rotation * push.direction;
            assert!(dir.z.abs() < 1e-9, "{dir}");
            assert!(dir.dot(&long).abs() < 0.05, "{dir} vs long axis {long}");
            assert!((push.top_height_m - 0.1).abs() < 0.004, "{push:?}");
            // Narrower than 24 mm by the edge pixels no segment takes.
            assert!((push.top_width_m - 0.021).abs() < 0.005, "{push:?}");
            assert!((push.top_length_m - 0.16).abs() < 0.01, "{push:?}");
            // The tool comes down behind the box, under its top, and ends past it.
            let start = world_T_camera * push.start;
            let rel = start.coords - centre;
            assert!(rel.dot(&dir) < -0.012 - 0.01, "{start}");
            assert!(
                (start.z - (0.1 - PUSH_BELOW_TOP_M)).abs() < 0.004,
                "{start}"
            );
            assert!(push.travel_m > push.top_width_m + TOOL_GAP_M, "{push:?}");
            // Once that push is made, another is planned: from elsewhere.
            let again = topple_push(&depth, &table, &k, &up, &cfg, 0.01, &[push.start])
                .unwrap()
                .expect("another push");
            assert!(
                (again.start - push.start).norm() >= AVOID_RADIUS_M,
                "{again:?}"
            );
            if boxes.len() == 2 {
                // Away from the low box, towards the free table.
                assert!(dir.dot(&across) < -0.99, "{dir}");
                assert!(push.free_run_m > 0.2, "{push:?}");
            }
        }
    }

    /// A box standing on its narrow face 100 mm from the edge of the view,
    /// a low flat box 20 mm from its other side: the wider free strip leads
    /// out of the view, where the toppled box would lie beyond the robot's
    /// sight; the push goes the other way, against the low box, which has
    /// the table beyond it to move into.
    #[test]
    fn a_parcel_near_the_edge_of_the_view_is_pushed_inwards() {
        let (k, world_T_camera, _, _) = frame(&[]);
        // Where the view's +x edge meets the table.
        let edge_x = [0, k.width - 1]
            .into_iter()
            .map(|c| {
                let ray = world_T_camera.rotation * k.deproject_pixel(c, k.height / 2, 1.0).coords;
                let o = world_T_camera * Point3::origin();
                (o + ray * (-o.z / ray.z)).x
            })
            .fold(f64::NEG_INFINITY, f64::max);
        let x_c = edge_x - 0.10 - 0.012;
        let standing = ([0.012, 0.08, 0.05], Isometry3::translation(x_c, 0.0, 0.05));
        let low = (
            [0.05, 0.08, 0.01],
            Isometry3::translation(x_c - 0.012 - 0.02 - 0.05, 0.0, 0.01),
        );
        let (k, world_T_camera, depth, table) = frame(&[standing, low]);
        let up = world_T_camera.inverse().rotation * Vector3::z();
        let cfg = ParcelConfig::default();
        let push = topple_push(&depth, &table, &k, &up, &cfg, 0.01, &[])
            .unwrap()
            .expect("a push");
        let dir = world_T_camera.rotation * push.direction;
        assert!(
            dir.x < -0.99,
            "inwards, against the low box: {dir} {push:?}"
        );
        assert!(push.free_run_m < 0.03, "{push:?}");
        assert!(push.room_m >= 0.13, "{push:?}");
    }

    /// An 84 × 60 × 21 mm box standing on its 60 × 21 mm side, seen from
    /// the clearing cell's 1.65 m: its top, eroded at the borders, is
    /// smaller than the cup, so the grasps' segmentation gives no push. The push planner looks at smaller regions too and
    /// pushes it over across its 21 mm width.
    #[test]
    fn a_parcel_standing_on_its_narrowest_side_is_pushed_over() {
        let yaw = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 20f64.to_radians());
        let standing = (
            [0.03, 0.0105, 0.042],
            Isometry3::from_parts(Translation3::new(0.1, -0.05, 0.042), yaw),
        );
        let (k, world_T_camera, depth, table) = frame_from(&[standing], 1.65);
        let up = world_T_camera.inverse().rotation * Vector3::z();
        let cfg = ParcelConfig::default();
        assert!(parcel_grasps(&depth, &table, &k, &up, &cfg, 4)
            .unwrap()
            .is_empty());
        let Prepared { seg, .. } = prepare(&depth, &table, &k, &cfg, 1.0).unwrap();
        assert!(push_from(&seg, None, &depth, &table, &k, &up, 0.01, &[]).is_none());
        let push = topple_push(&depth, &table, &k, &up, &cfg, 0.01, &[])
            .unwrap()
            .expect("a push");
        let dir = world_T_camera.rotation * push.direction;
        assert!(dir.dot(&(yaw * Vector3::x())).abs() < 0.05, "{dir}");
        assert!((push.top_height_m - 0.084).abs() < 0.004, "{push:?}");
        assert!(push.top_width_m < 0.021, "{push:?}");
    }

    #[test]
    fn a_broad_flat_parcel_is_not_pushed() {
        let (k, world_T_camera, depth, table) =
            frame(&[([0.1, 0.07, 0.03], Isometry3::translation(0.0, 0.0, 0.03))]);
        let up = world_T_camera.inverse().rotation * Vector3::z();
        let cfg = ParcelConfig::default();
        assert!(topple_push(&depth, &table, &k, &up, &cfg, 0.01, &[])
            .unwrap()
            .is_none());
        assert!(topple_push(&table, &table, &k, &up, &cfg, 0.01, &[])
            .unwrap()
            .is_none());
    }

    /// The segment under the world point `p`, and the segmentation.
    fn segment_at(
        k: &Intrinsics,
        world_T_camera: &Isometry3<f64>,
        depth: &DepthImage,
        table: &DepthImage,
        p: Point3<f64>,
    ) -> (segment::Segmentation, u32) {
        let Prepared { seg, .. } = prepare(depth, table, k, &ParcelConfig::default(), 1.0).unwrap();
        let (c, r) = k.pixel_of(&(world_T_camera.inverse() * p)).unwrap();
        let id = seg.labels[(r * k.width + c) as usize];
        assert_ne!(id, segment::NO_SEGMENT);
        (seg, id)
    }

    /// Whether one of `grasps` lies on the box of half extents `h` at `world_T_box`.
    fn grasped_on(
        grasps: &[Grasp],
        world_T_camera: &Isometry3<f64>,
        h: [f64; 3],
        world_T_box: &Isometry3<f64>,
    ) -> bool {
        grasps.iter().filter(|g| g.valid).any(|g| {
            let p = world_T_box.inverse()
                * (world_T_camera * Point3::from(g.camera_T_grasp.translation.vector));
            (0..3).all(|i| p[i].abs() <= h[i] + 0.001)
        })
    }

    #[test]
    fn a_parcel_lying_over_a_corner_covers_the_face_a_taller_one_beside_it_does_not() {
        let h = [0.10, 0.07, 0.02];
        let under = Isometry3::translation(0.0, 0.0, h[2]);
        let cfg = ParcelConfig::default();
        // A small parcel lying over the corner at (+x, +y), turned 45° so
        // that its edge runs diagonally across the face.
        let corner_h = [0.03, 0.03, 0.015];
        let corner = Isometry3::from_parts(
            Translation3::new(0.10, 0.07, 2.0 * h[2] + corner_h[2]),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 45f64.to_radians()),
        );
        // A taller parcel standing on the table beside the +y side.
        let beside_h = [0.02, 0.03, 0.05];
        let beside = Isometry3::translation(0.0, h[1] + beside_h[1] + 0.001, beside_h[2]);
        for (other_h, other, covers) in [(corner_h, corner, true), (beside_h, beside, false)] {
            let (k, world_T_camera, depth, table) = frame(&[(h, under), (other_h, other)]);
            let (seg, id) = segment_at(
                &k,
                &world_T_camera,
                &depth,
                &table,
                Point3::new(-0.05, -0.03, 0.04),
            );
            let pixels = &seg.segments[id as usize].pixels;
            // The border test alone lets both through ...
            let border = covered_fraction(&depth, &table, &seg.labels, id, pixels);
            assert!(
                border > 0.0 && border <= MAX_COVERED_FRACTION,
                "{covers} {border}"
            );
            // ... the corner cut off the face's rectangle tells them apart.
            let inside = covered_inside_fraction(&depth, &table, &k, &seg.labels, id, pixels);
            assert_eq!(
                inside > MAX_COVERED_INSIDE_FRACTION,
                covers,
                "{border} {inside}"
            );
            let up = world_T_camera.inverse().rotation * Vector3::z();
            let grasps = parcel_grasps(&depth, &table, &k, &up, &cfg, 4).unwrap();
            assert_eq!(grasped_on(&grasps, &world_T_camera, h, &under), !covers);
            // The covered face is still offered, as a grasp that is not valid.
            let offered = grasps.iter().any(|g| {
                g.reason == Some(InvalidReason::Covered) && {
                    let p = under.inverse()
                        * (world_T_camera * Point3::from(g.camera_T_grasp.translation.vector));
                    p.x.abs() <= h[0] && p.y.abs() <= h[1]
                }
            });
            assert_eq!(offered, covers);
        }
    }

    #[test]
    fn dropouts_inside_a_small_face_do_not_hide_its_suction_point() {
        // 64 mm square: about 2.5 cup radii across at 1.25 m.
        let h = [0.032, 0.032, 0.02];
        let parcel = Isometry3::translation(0.0, 0.0, h[2]);
        let (k, world_T_camera, mut depth, table) = frame(&[(h, parcel)]);
        let up = world_T_camera.inverse().rotation * Vector3::z();
        let cfg = ParcelConfig::default();
        let camera_T_world = world_T_camera.inverse();
        let (c, r) = k
            .pixel_of(&(camera_T_world * Point3::new(0.0, 0.0, 2.0 * h[2])))
            .unwrap();
        // Single-pixel dropouts in a column through the face's centre, as a
        // structured-light sensor leaves them.
        for dr in [-18i64, -6, 6, 18] {
            let i = ((i64::from(r) + dr) * i64::from(k.width) + i64::from(c)) as usize;
            depth.data_m[i] = 0.0;
        }
        let grasps = parcel_grasps(&depth, &table, &k, &up, &cfg, 1).unwrap();
        assert!(
            grasped_on(&grasps, &world_T_camera, h, &parcel),
            "{grasps:?}"
        );
    }

    #[test]
    fn the_cup_does_not_come_down_on_a_small_object_lying_on_a_face() {
        let h = [0.032, 0.032, 0.02];
        let parcel = Isometry3::translation(0.0, 0.0, h[2]);
        let cfg = ParcelConfig::default();
        // A 12 mm cube, too small to be a region of its own.
        let bump_h = [0.006, 0.006, 0.006];
        let bump = Isometry3::translation(0.0, 0.0, 2.0 * h[2] + bump_h[2]);
        let (k, world_T_camera, depth, table) = frame(&[(h, parcel), (bump_h, bump)]);
        let up = world_T_camera.inverse().rotation * Vector3::z();
        let grasps = parcel_grasps(&depth, &table, &k, &up, &cfg, 4).unwrap();
        for g in grasps.iter().filter(|g| g.valid) {
            let p = world_T_camera * Point3::from(g.camera_T_grasp.translation.vector);
            assert!(p.xy().coords.norm() >= cfg.cup_radius_m, "{p}");
        }
    }

    #[test]
    fn only_enclosed_pixels_on_the_face_are_filled() {
        // A 7 × 6 region (0) in a frame of outside pixels (255) with three
        // holes: two enclosed ones, one of which is not on the face, and a
        // notch open to the frame.
        let mut outside = GrayImage::from_pixel(9, 8, Luma([255u8]));
        for y in 1..7 {
            for x in 1..8 {
                outside.put_pixel(x, y, Luma([0]));
            }
        }
        let (on, off, notch) = ((3u32, 3u32), (5u32, 4u32), (7u32, 2u32));
        for (x, y) in [on, off, notch] {
            outside.put_pixel(x, y, Luma([255]));
        }
        // The box's first inner pixel is image pixel (10, 20) of a 100-wide image.
        let image_index = |(x, y): (u32, u32)| ((20 + y - 1) * 100 + 10 + x - 1) as usize;
        let off_face = image_index(off);
        fill_enclosed(&mut outside, 10, 20, 100, |i| i != off_face);
        assert_eq!(outside.get_pixel(on.0, on.1)[0], 0);
        assert_eq!(outside.get_pixel(off.0, off.1)[0], 255);
        assert_eq!(outside.get_pixel(notch.0, notch.1)[0], 255);
        assert!((0..9).all(|x| outside.get_pixel(x, 0)[0] == 255));
    }
}
