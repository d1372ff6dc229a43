//! Depth-only segmentation: regions of the depth image with no depth jump inside.
//!
//! Pixels on a crease (second difference of depth above `crease_m`) belong
//! to no region; two 4-neighbours belong together when both are valid and
//! their depths differ by less than `max_jump_m`. Objects lying on or beside
//! each other meet at depth steps, and a box's faces meet at creases, so each
//! visible smooth surface becomes one region.

use crate::camera::Intrinsics;
use crate::depth::DepthImage;

/// Label of pixels in no segment (missing depth or region too small).
pub const NO_SEGMENT: u32 = u32::MAX;

/// A connected smooth region of the depth image.
#[derive(Debug, Clone)]
pub struct Segment {
    /// Row-major pixel indices.
    pub pixels: Vec<u32>,
    /// Smallest depth in the region, metres.
    pub min_depth_m: f32,
    /// Bounding box (col0, row0, col1, row1), inclusive.
    pub bbox: (u32, u32, u32, u32),
}

/// The segmentation of one depth image.
#[derive(Debug, Clone)]
pub struct Segmentation {
    /// Per pixel: index into `segments` or [`NO_SEGMENT`].
    pub labels: Vec<u32>,
    /// The regions.
    pub segments: Vec<Segment>,
}

/// Wide-scale offset (pixels) of the second crease test, which sees shallow folds.
pub const WIDE_STEP: usize = 4;

/// Crease thresholds, metres of second difference of depth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CreaseThresholds {
    /// Threshold at one pixel offset (sharp edges, flying pixels).
    pub narrow_m: f32,
    /// Threshold at [`WIDE_STEP`] pixels offset (folds of ~20° and more).
    pub wide_m: f32,
}

/// Crease ratio per pixel: the largest second difference of the depth along
/// x or y at one and at [`WIDE_STEP`] pixels offset, each divided by its
/// threshold, so ≥ 1 is a crease. Second differences are taken on inverse
/// depth, which is affine in the pixel coordinates on any plane, so planes
/// give exactly zero. Infinite where a neighbour is missing.
pub fn crease_ratio(depth: &DepthImage, t: &CreaseThresholds) -> Vec<f32> {
    let (w, h) = (depth.width as usize, depth.height as usize);
    let z = &depth.data_m;
    let inv: Vec<f32> = z
        .iter()
        .map(|v| if *v > 0.0 { 1.0 / v } else { 0.0 })
        .collect();
    let mut out = vec![f32::INFINITY; w * h];
    let (inv_narrow, inv_wide) = (1.0 / t.narrow_m, 1.0 / t.wide_m);
    let s = WIDE_STEP;
    // A pixel with a missing neighbour (inverse depth 0) or no depth of its
    // own gets infinity. The few columns and rows the wide test does not
    // reach take this scalar path; the rest of each row is `crease_row`.
    #[inline(always)]
    fn pair(a: f32, m: f32, b: f32) -> (f32, bool) {
        ((a + b - 2.0 * m).abs(), a > 0.0 && b > 0.0)
    }
    for r in 1..h.saturating_sub(1) {
        let row = &inv[r * w..(r + 1) * w];
        let (up, down) = (&inv[(r - 1) * w..r * w], &inv[(r + 1) * w..(r + 2) * w]);
        let zrow = &z[r * w..(r + 1) * w];
        let orow = &mut out[r * w..(r + 1) * w];
        let narrow = |c: usize| {
            let m = row[c];
            let (ex, okx) = pair(row[c - 1], m, row[c + 1]);
            let (ey, oky) = pair(up[c], m, down[c]);
            let z2 = zrow[c] * zrow[c];
            (m, ex.max(ey) * z2 * inv_narrow, z2, m > 0.0 && okx && oky)
        };
        let wide_rows = r >= s && r + s < h && w > 2 * s;
        if wide_rows {
            let (up_s, down_s) = (
                &inv[(r - s) * w..(r - s + 1) * w],
                &inv[(r + s) * w..(r + s + 1) * w],
            );
            for c in (1..s).chain(w - s..w - 1) {
                let (_, ratio, _, ok) = narrow(c);
                orow[c] = if ok { ratio } else { f32::INFINITY };
            }
            // Columns s..w-s, as equal-length slices (no bounds checks in the loop).
            let n = w - 2 * s;
            let (m_, l1, r1) = (
                &row[s..s + n],
                &row[s - 1..s - 1 + n],
                &row[s + 1..s + 1 + n],
            );
            let (u1, d1) = (&up[s..s + n], &down[s..s + n]);
            let (ls, rs) = (&row[..n], &row[2 * s..2 * s + n]);
            let (us, ds) = (&up_s[s..s + n], &down_s[s..s + n]);
            let (zr, o) = (&zrow[s..s + n], &mut orow[s..s + n]);
            crease_row(
                [m_, l1, r1, u1, d1, ls, rs, us, ds],
                zr,
                o,
                inv_narrow,
                inv_wide,
            );
        } else {
            let last = w.saturating_sub(1);
            for (c, o) in orow.iter_mut().enumerate().take(last).skip(1) {
                let (_, ratio, _, ok) = narrow(c);
                *o = if ok { ratio } else { f32::INFINITY };
            }
        }
    }
    out
}

/// One row of [`crease_ratio`] away from the borders: `n` = [centre, left,
/// right, up, down at one pixel, then left, right, up, down at
/// [`WIDE_STEP`]] inverse depths, `z` the depths, `out` the ratios.
///
/// Branch-free and on f32 lanes only, so that the compiler vectorises it:
/// every second difference is computed, and a missing pixel among the nine
/// (inverse depth 0; the others are finite and positive, so no NaN arises)
/// makes their minimum 0. A function of its own, with `out` an argument
/// that cannot overlap the inputs: inline in `crease_ratio`, where it is a
/// slice of a local buffer, the compiler left the loop scalar.
#[inline(never)]
fn crease_row(n: [&[f32]; 9], z: &[f32], out: &mut [f32], inv_narrow: f32, inv_wide: f32) {
    let len = out.len();
    let [m_, l1, r1, u1, d1, ls, rs, us, ds] = n.map(|s| &s[..len]);
    let z = &z[..len];
    let max = |a: f32, b: f32| if a > b { a } else { b };
    let min = |a: f32, b: f32| if a < b { a } else { b };
    for i in 0..len {
        let m = m_[i];
        let second = |a: f32, b: f32| (a + b - 2.0 * m).abs();
        let z2 = z[i] * z[i];
        let ratio = max(second(l1[i], r1[i]), second(u1[i], d1[i])) * z2 * inv_narrow;
        let ratio = max(
            ratio,
            max(second(ls[i], rs[i]), second(us[i], ds[i])) * z2 * inv_wide,
        );
        let near = min(min(l1[i], r1[i]), min(u1[i], d1[i]));
        let far = min(min(ls[i], rs[i]), min(us[i], ds[i]));
        out[i] = if min(m, min(near, far)) > 0.0 {
            ratio
        } else {
            f32::INFINITY
        };
    }
}

/// Label, during [`segment`], of a pixel that may still join a region.
const OPEN: u32 = u32::MAX - 1;

/// Segments `depth`, keeping regions of at least `min_pixels`, optionally only inside `mask`.
///
/// A region's pixels are listed in the order of a depth-first fill from its
/// first pixel in row-major order (neighbours pushed left, right, up, down):
/// the estimator's strided samples depend on that order.
pub fn segment(
    depth: &DepthImage,
    max_jump_m: f32,
    crease: &CreaseThresholds,
    min_pixels: usize,
    mask: Option<&[bool]>,
) -> Segmentation {
    let (w, h) = (depth.width as usize, depth.height as usize);
    let z = &depth.data_m;
    let crease_m = 1.0;
    let crease = crease_ratio(depth, crease);
    // Pixels that may join a region are OPEN: valid, off creases (box
    // edges, flying pixels, hole borders separate regions), inside the
    // mask. A fill labels them as it reaches them, so the labels are
    // written where the fill already is; a region too small is set back to
    // NO_SEGMENT.
    let usable = |z: f32, c: f32| {
        if (z > 0.0) & (c < crease_m) {
            OPEN
        } else {
            NO_SEGMENT
        }
    };
    let mut labels: Vec<u32> = match mask {
        Some(m) => z
            .iter()
            .zip(&crease)
            .zip(m)
            .map(|((z, c), m)| if *m { usable(*z, *c) } else { NO_SEGMENT })
            .collect(),
        None => z.iter().zip(&crease).map(|(z, c)| usable(*z, *c)).collect(),
    };
    let mut segments = Vec::new();
    // Pixel index and column: the row bounds need only the index, and the
    // rows of the bounding box follow from the smallest and largest index.
    let mut stack: Vec<(u32, u32)> = Vec::new();
    // Reused across regions: most are small noise specks that are dropped.
    let mut pixels = Vec::new();
    let n = w * h;
    for start in 0..n {
        if labels[start] != OPEN {
            continue;
        }
        let id = segments.len() as u32;
        labels[start] = id;
        // The column travels with the pixel index (no divisions in the fill).
        stack.push((start as u32, (start % w) as u32));
        pixels.clear();
        let (mut x0, mut x1) = (u32::MAX, 0);
        let (mut i0, mut i1) = (u32::MAX, 0);
        let mut min_depth_m = f32::INFINITY;
        while let Some((i, x)) = stack.pop() {
            pixels.push(i);
            (x0, x1) = (x0.min(x), x1.max(x));
            (i0, i1) = (i0.min(i), i1.max(i));
            let iu = i as usize;
            let zi = z[iu];
            // No NaN here: every labelled pixel has a positive depth.
            if zi < min_depth_m {
                min_depth_m = zi;
            }
            let mut reach = |j: usize| {
                let joins = labels[j] == OPEN && (z[j] - zi).abs() < max_jump_m;
                if joins {
                    labels[j] = id;
                }
                joins
            };
            if x > 0 && reach(iu - 1) {
                stack.push((i - 1, x - 1));
            }
            if (x as usize) + 1 < w && reach(iu + 1) {
                stack.push((i + 1, x + 1));
            }
            if iu >= w && reach(iu - w) {
                stack.push((i - w as u32, x));
            }
            if iu + w < n && reach(iu + w) {
                stack.push((i + w as u32, x));
            }
        }
        if pixels.len() >= min_pixels {
            segments.push(Segment {
                pixels: pixels.clone(),
                min_depth_m,
                bbox: (x0, i0 / w as u32, x1, i1 / w as u32),
            });
        } else {
            for &p in &pixels {
                labels[p as usize] = NO_SEGMENT;
            }
        }
    }
    Segmentation { labels, segments }
}

/// Crease thresholds that keep a 30 mm radius cylinder whole up to ~45°
/// from head-on and stay above the noise of the second difference (σ·√6).
pub fn default_crease(k: &Intrinsics, z_m: f64, sigma_m: f64) -> CreaseThresholds {
    let pixel_m = z_m / k.fx;
    CreaseThresholds {
        narrow_m: (0.0004 + 0.3 * pixel_m + 6.0 * sigma_m) as f32,
        wide_m: (0.0006 + 8.0 * sigma_m) as f32,
    }
}

/// Pixels lost at each border of a region to the wide crease test.
pub const BORDER_EROSION_PX: f64 = WIDE_STEP as f64;

/// Depth jump that separates two surfaces at depth `z_m`: a fixed part plus
/// what a 75° slope covers over one pixel (so curved surfaces stay whole).
pub fn default_max_jump_m(k: &Intrinsics, z_m: f64, sigma_m: f64) -> f32 {
    let pixel_m = z_m / k.fx;
    (0.002 + 4.0 * sigma_m + 3.7 * pixel_m) as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The crease ratio before it was made branch-free (test reference).
    fn crease_ratio_reference(depth: &DepthImage, t: &CreaseThresholds) -> Vec<f32> {
        let (w, h) = (depth.width as usize, depth.height as usize);
        let z = &depth.data_m;
        let inv: Vec<f32> = z
            .iter()
            .map(|v| if *v > 0.0 { 1.0 / v } else { 0.0 })
            .collect();
        let mut out = vec![f32::INFINITY; w * h];
        let (inv_narrow, inv_wide) = (1.0 / t.narrow_m, 1.0 / t.wide_m);
        // |a + b − 2·m|, or None when a neighbour is missing.
        let second = |a: f32, m: f32, b: f32| (a > 0.0 && b > 0.0).then(|| (a + b - 2.0 * m).abs());
        let s = WIDE_STEP;
        for r in 1..h.saturating_sub(1) {
            let row = &inv[r * w..(r + 1) * w];
            let (up, down) = (&inv[(r - 1) * w..r * w], &inv[(r + 1) * w..(r + 2) * w]);
            let wide_rows = (r >= s && r + s < h).then(|| {
                (
                    &inv[(r - s) * w..(r - s + 1) * w],
                    &inv[(r + s) * w..(r + s + 1) * w],
                )
            });
            let zrow = &z[r * w..(r + 1) * w];
            let orow = &mut out[r * w..(r + 1) * w];
            for c in 1..w.saturating_sub(1) {
                let m = row[c];
                if m <= 0.0 {
                    continue;
                }
                let z2 = zrow[c] * zrow[c];
                let (Some(ex), Some(ey)) =
                    (second(row[c - 1], m, row[c + 1]), second(up[c], m, down[c]))
                else {
                    continue;
                };
                let mut ratio = ex.max(ey) * z2 * inv_narrow;
                if let Some((up_s, down_s)) = wide_rows.filter(|_| c >= s && c + s < w) {
                    match (
                        second(row[c - s], m, row[c + s]),
                        second(up_s[c], m, down_s[c]),
                    ) {
                        (Some(ex), Some(ey)) => ratio = ratio.max(ex.max(ey) * z2 * inv_wide),
                        _ => continue,
                    }
                }
                orow[c] = ratio;
            }
        }
        out
    }

    /// The flood fill before it labelled as it went (test reference).
    fn segment_reference(
        depth: &DepthImage,
        max_jump_m: f32,
        crease: &CreaseThresholds,
        min_pixels: usize,
        mask: Option<&[bool]>,
    ) -> Segmentation {
        let (w, h) = (depth.width as usize, depth.height as usize);
        let z = &depth.data_m;
        let crease_m = 1.0;
        let crease = crease_ratio(depth, crease);
        let mut labels = vec![NO_SEGMENT; w * h];
        // Pixels that may still join a region: valid, off creases (box edges,
        // flying pixels, hole borders separate regions), inside the mask, not
        // yet visited.
        let mut open: Vec<bool> = match mask {
            Some(m) => z
                .iter()
                .zip(&crease)
                .zip(m)
                .map(|((z, c), m)| *z > 0.0 && *c < crease_m && *m)
                .collect(),
            None => z
                .iter()
                .zip(&crease)
                .map(|(z, c)| *z > 0.0 && *c < crease_m)
                .collect(),
        };
        let mut segments = Vec::new();
        let mut stack = Vec::new();
        // Reused across regions: most are small noise specks that are dropped.
        let mut pixels = Vec::new();
        for start in 0..w * h {
            if !open[start] {
                continue;
            }
            open[start] = false;
            // Column and row travel with the pixel index (no divisions in the fill).
            stack.push((start, start % w, start / w));
            pixels.clear();
            let mut bbox = (u32::MAX, u32::MAX, 0, 0);
            let mut min_depth_m = f32::INFINITY;
            while let Some((i, x, y)) = stack.pop() {
                pixels.push(i as u32);
                let (xu, yu) = (x as u32, y as u32);
                bbox = (
                    bbox.0.min(xu),
                    bbox.1.min(yu),
                    bbox.2.max(xu),
                    bbox.3.max(yu),
                );
                let zi = z[i];
                min_depth_m = min_depth_m.min(zi);
                let mut visit = |j: usize, xj: usize, yj: usize| {
                    if open[j] && (z[j] - zi).abs() < max_jump_m {
                        open[j] = false;
                        stack.push((j, xj, yj));
                    }
                };
                if x > 0 {
                    visit(i - 1, x - 1, y);
                }
                if x + 1 < w {
                    visit(i + 1, x + 1, y);
                }
                if y > 0 {
                    visit(i - w, x, y - 1);
                }
                if y + 1 < h {
                    visit(i + w, x, y + 1);
                }
            }
            if pixels.len() >= min_pixels {
                let id = segments.len() as u32;
                for &p in &pixels {
                    labels[p as usize] = id;
                }
                segments.push(Segment {
                    pixels: pixels.clone(),
                    min_depth_m,
                    bbox,
                });
            }
        }
        Segmentation { labels, segments }
    }

    /// The fill gives the reference's segmentation: the same labels and the
    /// same pixels in the same order, on noisy piles with holes, with and
    /// without a mask, and on tiny images.
    #[test]
    fn fill_matches_the_reference() {
        use crate::scene::{generate_scene, Preset, SceneConfig, Sensor};
        let same = |d: &DepthImage, jump: f32, t: &CreaseThresholds, mask: Option<&[bool]>| {
            let a = segment(d, jump, t, 5, mask);
            let b = segment_reference(d, jump, t, 5, mask);
            assert_eq!(a.labels, b.labels);
            assert_eq!(a.segments.len(), b.segments.len());
            for (x, y) in a.segments.iter().zip(&b.segments) {
                assert_eq!(x.pixels, y.pixels);
                assert_eq!(x.bbox, y.bbox);
                assert_eq!(x.min_depth_m.to_bits(), y.min_depth_m.to_bits());
            }
            a.segments.len()
        };
        for sensor in [
            Sensor::realsense().with_width(320),
            Sensor::zivid().with_width(320),
        ] {
            let config = SceneConfig::bin_overhead(Preset::Mix { max_objects: 20 }, sensor);
            let depth = generate_scene(&config, 5, 0).views[0].depth.clone();
            let t = default_crease(&sensor.intrinsics, 1.2, 0.001);
            let jump = default_max_jump_m(&sensor.intrinsics, 1.2, 0.001);
            assert!(same(&depth, jump, &t, None) > 5);
            let mask: Vec<bool> = (0..depth.data_m.len()).map(|i| i % 320 < 200).collect();
            assert!(same(&depth, jump, &t, Some(&mask)) > 3);
        }
        let t = CreaseThresholds {
            narrow_m: 0.01,
            wide_m: 0.01,
        };
        for (w, h) in [(1, 1), (1, 5), (5, 1), (3, 3), (8, 9)] {
            let d = DepthImage {
                width: w,
                height: h,
                data_m: (0..w * h).map(|i| 1.0 + 0.004 * (i % 3) as f32).collect(),
            };
            same(&d, 0.005, &t, None);
        }
    }

    /// The branch-free crease ratio equals the reference bit for bit, on a
    /// noisy pile with holes and on images too small for the wide test.
    #[test]
    fn branch_free_crease_ratio_matches_the_reference() {
        use crate::scene::{generate_scene, Preset, SceneConfig, Sensor};
        let sensor = Sensor::realsense().with_width(320);
        let config = SceneConfig::bin_overhead(Preset::Mix { max_objects: 20 }, sensor);
        let scene = generate_scene(&config, 5, 0);
        let depth = scene.views[0].depth.clone();
        assert!(depth.data_m.contains(&0.0), "the stereo model leaves holes");
        let t = default_crease(&sensor.intrinsics, 1.2, 0.001);
        let same = |d: &DepthImage| {
            let a = crease_ratio(d, &t);
            let b = crease_ratio_reference(d, &t);
            a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits())
        };
        assert!(same(&depth));
        for (w, h) in [(3, 3), (8, 9), (9, 12), (1, 5)] {
            let small = DepthImage {
                width: w,
                height: h,
                data_m: (0..w * h).map(|i| 1.0 + 0.001 * (i % 5) as f32).collect(),
            };
            assert!(same(&small), "{w}x{h}");
        }
    }

    #[test]
    fn a_plane_has_no_crease_and_a_fold_has_one() {
        let k = Intrinsics::from_hfov(40, 40, 1.0);
        let mut d = DepthImage::empty(40, 40);
        for r in 0..40u32 {
            for c in 0..40u32 {
                // Plane z = 1 + 0.3 x, then folded at column 20 into z = const.
                let ray = k.ray(c.min(20), r);
                let z_plane = 1.0 / (1.0 - 0.3 * ray.x);
                d.data_m[(r * 40 + c) as usize] = z_plane as f32;
            }
        }
        let t = CreaseThresholds {
            narrow_m: 1e-4,
            wide_m: 1e-4,
        };
        let cr = crease_ratio(&d, &t);
        // Below 1 µm of second difference: f32 rounding only.
        assert!(cr[10 * 40 + 10] < 1e-2, "{}", cr[10 * 40 + 10]);
        assert!(cr[10 * 40 + 20] > 1.0, "{}", cr[10 * 40 + 20]);
    }

    #[test]
    fn a_step_splits_and_a_ramp_does_not() {
        let mut d = DepthImage::empty(20, 10);
        for y in 0..10 {
            for x in 0..20 {
                // Left half: a gentle ramp; right half: 2 cm closer.
                d.data_m[y * 20 + x] = if x < 10 { 1.0 + 0.001 * x as f32 } else { 0.98 };
            }
        }
        let t = CreaseThresholds {
            narrow_m: 0.0005,
            wide_m: 0.0005,
        };
        let s = segment(&d, 0.005, &t, 5, None);
        assert_eq!(s.segments.len(), 2);
        assert_eq!(s.labels[5 * 20 + 15], 1);
    }

    #[test]
    fn missing_pixels_belong_to_no_segment() {
        let mut d = DepthImage::from_vec(5, 5, vec![1.0; 25]).unwrap();
        d.data_m[12] = 0.0;
        let t = CreaseThresholds {
            narrow_m: 0.01,
            wide_m: 0.01,
        };
        let s = segment(&d, 0.005, &t, 1, None);
        assert_eq!(s.labels[12], NO_SEGMENT);
        assert_eq!(s.labels[0], NO_SEGMENT);
    }
}
