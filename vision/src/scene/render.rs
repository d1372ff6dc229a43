//! Ray-cast depth rendering with instance masks.
//!
//! Each object is ray cast only over the pixels its bounding sphere covers,
//! keeping the nearest hit per pixel (a z-buffer), so cost grows with the
//! objects' image area rather than with pixels × objects.

use super::objects::{ray_box, Bin, Shape};
use crate::camera::Intrinsics;
use nalgebra::{Isometry3, Point3, Vector3};

/// Instance id of pixels that show the table or the bin.
pub const BACKGROUND_ID: u16 = 0;

/// Something the renderer can hit.
pub struct RenderObject<'a> {
    /// The shape, in its own frame.
    pub shape: &'a Shape,
    /// Pose of the object in the world frame.
    pub world_T_object: Isometry3<f64>,
}

/// The output of one rendering.
#[derive(Debug, Clone)]
pub struct Rendering {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Noise-free depth along the optical axis, metres; 0.0 = nothing hit.
    pub depth_m: Vec<f32>,
    /// Instance id per pixel: object index + 1, or [`BACKGROUND_ID`].
    pub instance: Vec<u16>,
    /// |cos| of the angle between the viewing ray and the surface normal.
    pub cos_incidence: Vec<f32>,
    /// Per object: pixels it covers ignoring occlusion (BOP `mask/`).
    pub full_masks: Vec<Vec<u32>>,
}

impl Rendering {
    /// Per object: the share of the pixels it would cover without occlusion
    /// where it is visible (0 for an object out of view).
    pub fn visible_fractions(&self) -> Vec<f64> {
        let mut visible = vec![0u32; self.full_masks.len()];
        for id in &self.instance {
            if *id > 0 {
                visible[*id as usize - 1] += 1;
            }
        }
        visible
            .iter()
            .zip(&self.full_masks)
            .map(|(v, m)| {
                if m.is_empty() {
                    0.0
                } else {
                    f64::from(*v) / m.len() as f64
                }
            })
            .collect()
    }

    /// Pixels where object `index` is visible (BOP `mask_visib/`).
    pub fn visible_pixels(&self, index: usize) -> impl Iterator<Item = u32> + '_ {
        let id = index as u16 + 1;
        self.instance
            .iter()
            .enumerate()
            .filter(move |(_, v)| **v == id)
            .map(|(i, _)| i as u32)
    }
}

/// Ray cast against one shape in its own frame: (distance, normal) of the first hit.
type ShapeHit<'a> = dyn Fn(&Point3<f64>, &Vector3<f64>) -> Option<(f64, Vector3<f64>)> + 'a;

/// Conservative pixel rectangle (col0, row0, col1, row1) exclusive covering a sphere.
fn sphere_rect(k: &Intrinsics, c: &Point3<f64>, r: f64) -> Option<(u32, u32, u32, u32)> {
    let z_near = c.z - r;
    if c.z + r <= 1e-6 {
        return None;
    }
    let (w, h) = (k.width, k.height);
    if z_near <= 1e-3 {
        return Some((0, 0, w, h));
    }
    let z_far = c.z + r;
    let ext = |lo: f64, hi: f64, f: f64, cc: f64, n: u32| {
        let a = [lo / z_near, lo / z_far, hi / z_near, hi / z_far];
        let mn = a.iter().cloned().fold(f64::INFINITY, f64::min) * f + cc;
        let mx = a.iter().cloned().fold(f64::NEG_INFINITY, f64::max) * f + cc;
        let mn = mn.floor().max(0.0).min(f64::from(n)) as u32;
        let mx = (mx.ceil() + 1.0).max(0.0).min(f64::from(n)) as u32;
        (mn, mx)
    };
    let (c0, c1) = ext(c.x - r, c.x + r, k.fx, k.cx, w);
    let (r0, r1) = ext(c.y - r, c.y + r, k.fy, k.cy, h);
    if c0 >= c1 || r0 >= r1 {
        return None;
    }
    Some((c0, r0, c1, r1))
}

/// Renders depth, instances and incidence of `objects` (plus bin and table) seen by `world_T_camera`.
pub fn render(
    k: &Intrinsics,
    world_T_camera: &Isometry3<f64>,
    bin: Option<&Bin>,
    objects: &[RenderObject<'_>],
) -> Rendering {
    let n = k.width as usize * k.height as usize;
    let mut depth_t = vec![f64::INFINITY; n];
    let mut depth_m = vec![0.0f32; n];
    let mut instance = vec![BACKGROUND_ID; n];
    let mut cos_incidence = vec![0.0f32; n];
    let camera_T_world = world_T_camera.inverse();
    let rays: Vec<Vector3<f64>> = (0..k.height)
        .flat_map(|row| (0..k.width).map(move |col| (col, row)))
        .map(|(col, row)| k.ray(col, row))
        .collect();

    // Table plane z = 0 of the world; t is in units of the (z_cam = 1) ray, i.e. depth.
    let cam_origin_w = world_T_camera.translation.vector;
    let rot_w = world_T_camera.rotation;
    for (i, ray) in rays.iter().enumerate() {
        let d_w = rot_w * ray;
        if d_w.z < -1e-12 {
            let t = -cam_origin_w.z / d_w.z;
            if t > 0.0 {
                depth_t[i] = t;
                cos_incidence[i] = (d_w.z.abs() / d_w.norm()) as f32;
            }
        }
    }

    let mut cast = |shape_hit: &ShapeHit<'_>,
                    object_T_camera: &Isometry3<f64>,
                    rect: (u32, u32, u32, u32),
                    id: u16,
                    full: Option<&mut Vec<u32>>| {
        let o = Point3::from(object_T_camera.translation.vector);
        let rot = object_T_camera.rotation.to_rotation_matrix();
        let mut full = full;
        for row in rect.1..rect.3 {
            for col in rect.0..rect.2 {
                let i = row as usize * k.width as usize + col as usize;
                let d = rot * rays[i];
                if let Some((t, normal)) = shape_hit(&o, &d) {
                    if let Some(f) = full.as_deref_mut() {
                        f.push(i as u32);
                    }
                    if t < depth_t[i] {
                        depth_t[i] = t;
                        instance[i] = id;
                        cos_incidence[i] = (normal.dot(&d).abs() / d.norm()) as f32;
                    }
                }
            }
        }
    };

    if let Some(bin) = bin {
        for (c, h) in bin.walls() {
            let world_T_wall = Isometry3::translation(c.x, c.y, c.z);
            let wall_T_camera = world_T_wall.inverse() * world_T_camera;
            let centre = camera_T_world.transform_point(&c);
            let r = Vector3::new(h[0], h[1], h[2]).norm();
            if let Some(rect) = sphere_rect(k, &centre, r) {
                let hit =
                    |o: &Point3<f64>, d: &Vector3<f64>| ray_box(o, d, &h).map(|x| (x.t, x.normal));
                cast(&hit, &wall_T_camera, rect, BACKGROUND_ID, None);
            }
        }
    }

    let mut full_masks = Vec::with_capacity(objects.len());
    for (index, obj) in objects.iter().enumerate() {
        let camera_T_object = camera_T_world * obj.world_T_object;
        let object_T_camera = camera_T_object.inverse();
        let (c_local, r) = obj.shape.bounding_sphere();
        let centre = camera_T_object.transform_point(&c_local);
        let mut full = Vec::new();
        if let Some(rect) = sphere_rect(k, &centre, r) {
            let shape = obj.shape;
            let hit =
                |o: &Point3<f64>, d: &Vector3<f64>| shape.ray_hit(o, d).map(|x| (x.t, x.normal));
            cast(
                &hit,
                &object_T_camera,
                rect,
                index as u16 + 1,
                Some(&mut full),
            );
        }
        full_masks.push(full);
    }

    for (i, t) in depth_t.iter().enumerate() {
        if t.is_finite() {
            // Rays have z = 1 in the camera frame, so t is the depth.
            depth_m[i] = *t as f32;
        }
    }
    Rendering {
        width: k.width,
        height: k.height,
        depth_m,
        instance,
        cos_incidence,
        full_masks,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::objects::CAN_HALF_EXTENTS_M;
    use nalgebra::UnitQuaternion;

    fn overhead(height_m: f64) -> Isometry3<f64> {
        // Camera z looks down world -z; camera x along world x, y along world -y.
        Isometry3::from_parts(
            nalgebra::Translation3::new(0.0, 0.0, height_m),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
        )
    }

    #[test]
    fn flat_can_top_face_renders_at_camera_height_minus_thickness() {
        let k = Intrinsics::from_hfov(64, 48, 0.8);
        let shape = Shape::Cuboid {
            half_extents_m: CAN_HALF_EXTENTS_M,
        };
        let objs = [RenderObject {
            shape: &shape,
            world_T_object: Isometry3::translation(0.0, 0.0, CAN_HALF_EXTENTS_M[2]),
        }];
        let r = render(&k, &overhead(1.0), None, &objs);
        let centre = 24 * 64 + 32;
        assert_eq!(r.instance[centre], 1);
        assert!((f64::from(r.depth_m[centre]) - (1.0 - 2.0 * CAN_HALF_EXTENTS_M[2])).abs() < 1e-6);
        // Table around it at 1 m, and the top face is seen head on.
        assert!((r.depth_m[0] - 1.0).abs() < 1e-6);
        assert!((r.cos_incidence[centre] - 1.0).abs() < 1e-3);
        // Unoccluded: the full mask equals the visible one.
        assert_eq!(r.full_masks[0].len(), r.visible_pixels(0).count());
    }

    #[test]
    fn an_object_on_top_occludes_the_one_below() {
        let k = Intrinsics::from_hfov(64, 48, 0.8);
        let shape = Shape::Cuboid {
            half_extents_m: CAN_HALF_EXTENTS_M,
        };
        let objs = [
            RenderObject {
                shape: &shape,
                world_T_object: Isometry3::translation(0.0, 0.0, CAN_HALF_EXTENTS_M[2]),
            },
            RenderObject {
                shape: &shape,
                world_T_object: Isometry3::translation(0.03, 0.0, 3.0 * CAN_HALF_EXTENTS_M[2]),
            },
        ];
        let r = render(&k, &overhead(1.0), None, &objs);
        let visible0 = r.visible_pixels(0).count();
        assert!(visible0 < r.full_masks[0].len());
        assert_eq!(r.visible_pixels(1).count(), r.full_masks[1].len());
    }
}
