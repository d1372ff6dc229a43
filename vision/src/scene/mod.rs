//! Synthetic bin scenes: objects dropped with rapier3d, ray-cast depth,
//! instance masks, per-object annotations, BOP output.
//!
//! - [`objects`]: classes, shapes, the bin.
//! - [`physics`]: the rigid-body drop.
//! - [`render`](mod@render): ray-cast depth and masks.
//! - [`noise`]: sensor noise models.
//! - [`bop`]: the BOP dataset writer.

pub mod bop;
pub mod noise;
pub mod objects;
pub mod physics;
pub mod render;

use crate::camera::Intrinsics;
use crate::depth::DepthImage;
use crate::error::VisionError;
use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use noise::NoiseModel;
use objects::{Bin, BottleModel, ObjectClass, Shape, CAN_HALF_EXTENTS_M};
use physics::PhysicsPile;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use render::{render, RenderObject, Rendering};
use serde::{Deserialize, Serialize};

/// What goes into a scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Preset {
    /// 1..=`max_objects` objects in the bin, a random bottle/can mix (the seed's presets).
    Mix {
        /// Upper bound on the object count.
        max_objects: usize,
    },
    /// 1..=`max_objects` objects in the bin, each a bottle or a can with
    /// even odds: the other reading of the seed's "randomized mixes", in
    /// which a pile seldom holds one class alone.
    EvenMix {
        /// Upper bound on the object count.
        max_objects: usize,
    },
    /// Exactly `objects` objects in the bin, a random bottle/can mix: the
    /// reading of the seed's presets in which "at most N" bounds the pile
    /// rather than draws its size. The seed's Table 3.2 counts 1000 scenes
    /// for each class, so its piles held both; here a pile holds one class
    /// alone with probability 2/(N+1) (18 % at N = 10, 2 % at N = 100),
    /// against far more for 1..=N objects.
    FullMix {
        /// The object count.
        objects: usize,
    },
    /// Exactly `count` parcels of random sizes dropped on the table.
    Parcels {
        /// Parcel count.
        count: usize,
    },
}

impl std::str::FromStr for Preset {
    type Err = VisionError;

    /// `mix10`, `mix20`, `mix50`, `mix100` (any number), `evenmixN`,
    /// `fullmixN` or `parcelsN`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = |reason: &str| VisionError::SceneParameter {
            name: "preset".into(),
            reason: format!("`{s}`: {reason}"),
        };
        let (kind, n) = if let Some(n) = s.strip_prefix("mix") {
            ("mix", n)
        } else if let Some(n) = s.strip_prefix("evenmix") {
            ("evenmix", n)
        } else if let Some(n) = s.strip_prefix("fullmix") {
            ("fullmix", n)
        } else if let Some(n) = s.strip_prefix("parcels") {
            ("parcels", n)
        } else {
            return Err(bad("expected mixN, evenmixN, fullmixN or parcelsN"));
        };
        if n.is_empty() || !n.bytes().all(|b| b.is_ascii_digit()) {
            return Err(bad("the count is not a number"));
        }
        let n: usize = n.parse().map_err(|_| bad("the count must be 1..=500"))?;
        if n == 0 || n > 500 {
            return Err(bad("the count must be 1..=500"));
        }
        Ok(match kind {
            "mix" => Self::Mix { max_objects: n },
            "evenmix" => Self::EvenMix { max_objects: n },
            "fullmix" => Self::FullMix { objects: n },
            _ => Self::Parcels { count: n },
        })
    }
}

/// Where the cameras are.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Views {
    /// One camera straight above the bin centre.
    Overhead {
        /// Height of the optical centre above the table, metres.
        height_m: f64,
    },
    /// `count` cameras on a circle around the bin, all looking at its centre
    /// (the seed rendered 16 angles per pile).
    Orbit {
        /// Number of views.
        count: usize,
        /// Distance from the bin centre, metres.
        distance_m: f64,
        /// Elevation above the table plane, radians.
        elevation_rad: f64,
    },
}

/// A depth sensor: intrinsics plus noise.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sensor {
    /// Intrinsics of the depth image.
    pub intrinsics: Intrinsics,
    /// Noise model.
    pub noise: NoiseModel,
}

impl Sensor {
    /// What this sensor measures of `rendering`: its noise-free depth with
    /// the noise model applied (holes where it drops pixels).
    pub fn observe(&self, rendering: &Rendering, rng: &mut impl Rng) -> DepthImage {
        let mut data_m = rendering.depth_m.clone();
        self.noise.apply(&mut data_m, &rendering.cos_incidence, rng);
        DepthImage {
            width: rendering.width,
            height: rendering.height,
            data_m,
        }
    }

    /// Zivid One M class: 1920×1200, 42.6° horizontal FOV, structured-light noise.
    pub fn zivid() -> Self {
        Self {
            intrinsics: Intrinsics::from_hfov(1920, 1200, 42.6f64.to_radians()),
            noise: NoiseModel::ZIVID_LIKE,
        }
    }

    /// RealSense D415 class: 1280×720, 65° horizontal FOV, stereo noise.
    pub fn realsense() -> Self {
        Self {
            intrinsics: Intrinsics::from_hfov(1280, 720, 65f64.to_radians()),
            noise: NoiseModel::REALSENSE_LIKE,
        }
    }

    /// Noise-free 640×480 camera with 60° horizontal FOV.
    pub fn ideal() -> Self {
        Self {
            intrinsics: Intrinsics::from_hfov(640, 480, 60f64.to_radians()),
            noise: NoiseModel::IDEAL,
        }
    }

    /// Looks a sensor up by name: `zivid`, `realsense`, `ideal`.
    pub fn by_name(name: &str) -> Result<Self, VisionError> {
        match name {
            "zivid" => Ok(Self::zivid()),
            "realsense" => Ok(Self::realsense()),
            "ideal" => Ok(Self::ideal()),
            _ => Err(VisionError::SceneParameter {
                name: "sensor".into(),
                reason: format!("`{name}`: expected zivid, realsense or ideal"),
            }),
        }
    }

    /// The same sensor at another resolution (same field of view).
    pub fn with_width(mut self, width: u32) -> Self {
        self.intrinsics = self
            .intrinsics
            .scaled(f64::from(width) / f64::from(self.intrinsics.width));
        self
    }
}

/// Everything that defines a scene apart from its seed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SceneConfig {
    /// Object mix.
    pub preset: Preset,
    /// Depth sensor.
    pub sensor: Sensor,
    /// Camera placement.
    pub views: Views,
    /// Bin on the table (none for parcels on a flat table).
    pub bin: Option<Bin>,
}

impl SceneConfig {
    /// Default overhead camera height above the table for bin scenes, metres.
    pub const OVERHEAD_HEIGHT_M: f64 = 1.25;

    /// A bin scene seen from straight above, as in the validation.
    pub fn bin_overhead(preset: Preset, sensor: Sensor) -> Self {
        let bin = match preset {
            Preset::Mix { .. } | Preset::EvenMix { .. } | Preset::FullMix { .. } => {
                Some(Bin::VALIDATION)
            }
            Preset::Parcels { .. } => None,
        };
        Self {
            preset,
            sensor,
            views: Views::Overhead {
                height_m: Self::OVERHEAD_HEIGHT_M,
            },
            bin,
        }
    }
}

/// One object of a scene.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[allow(non_snake_case)] // frame names follow the project convention
pub struct SceneObject {
    /// Class.
    pub class: ObjectClass,
    /// Geometry.
    pub shape: Shape,
    /// Resting pose in the world (bin) frame.
    pub world_T_object: Isometry3<f64>,
}

/// Ground truth of one object in one view (BOP scene_gt + scene_gt_info).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[allow(non_snake_case)] // frame names follow the project convention
pub struct Annotation {
    /// Index into the scene's objects.
    pub object_index: usize,
    /// Class.
    pub class: ObjectClass,
    /// Pose of the object in the camera frame.
    pub camera_T_object: Isometry3<f64>,
    /// Pixels the object would cover without occlusion.
    pub px_count_all: u32,
    /// Pixels where it is visible.
    pub px_count_visib: u32,
    /// Visible pixels with a valid (non-hole) depth.
    pub px_count_valid: u32,
    /// `px_count_visib / px_count_all` (0 when out of view).
    pub visible_fraction: f64,
    /// Bounding box of the unoccluded mask, [x, y, w, h] pixels (-1s when empty).
    pub bbox_obj: [i64; 4],
    /// Bounding box of the visible mask, [x, y, w, h] pixels.
    pub bbox_visib: [i64; 4],
}

/// One camera view of a scene.
#[derive(Debug, Clone)]
#[allow(non_snake_case)] // frame names follow the project convention
pub struct View {
    /// Camera pose in the world frame.
    pub world_T_camera: Isometry3<f64>,
    /// The depth image the sensor delivers (noise and holes applied).
    pub depth: DepthImage,
    /// The noise-free rendering with instance ids and full masks.
    pub rendering: Rendering,
    /// One annotation per scene object.
    pub annotations: Vec<Annotation>,
}

/// A generated scene: objects at rest and its views.
#[derive(Debug, Clone)]
pub struct GeneratedScene {
    /// The bin, if any.
    pub bin: Option<Bin>,
    /// The objects, at rest.
    pub objects: Vec<SceneObject>,
    /// The camera views.
    pub views: Vec<View>,
    /// Physics steps it took to settle.
    pub settle_steps: usize,
    /// Whether every object came to rest within the step limit.
    pub at_rest: bool,
}

/// Random rotation, uniform over SO(3).
pub fn random_rotation(rng: &mut impl Rng) -> UnitQuaternion<f64> {
    let (u1, u2, u3): (f64, f64, f64) = (rng.random(), rng.random(), rng.random());
    let tau = std::f64::consts::TAU;
    let q = nalgebra::Quaternion::new(
        (u1.sqrt()) * (tau * u3).cos(),
        (1.0 - u1).sqrt() * (tau * u2).sin(),
        (1.0 - u1).sqrt() * (tau * u2).cos(),
        u1.sqrt() * (tau * u3).sin(),
    );
    UnitQuaternion::from_quaternion(q)
}

/// Camera pose looking from `eye` at `target` with world z up (OpenCV axes).
pub fn look_at(eye: &Point3<f64>, target: &Point3<f64>) -> Isometry3<f64> {
    let z = (target - eye).normalize();
    let up = if z.cross(&Vector3::z()).norm() < 1e-6 {
        // Straight down: image x along world x, image y along world -y.
        -Vector3::y()
    } else {
        Vector3::z()
    };
    let x = if up == -Vector3::y() {
        Vector3::x()
    } else {
        z.cross(&up).normalize()
    };
    let y = z.cross(&x);
    let rot = Rotation3::from_basis_unchecked(&[x, y, z]);
    Isometry3::from_parts(
        Translation3::from(eye.coords),
        UnitQuaternion::from_rotation_matrix(&rot),
    )
}

/// A random parcel: edges 60–200 mm, height 20–100 mm.
pub fn random_parcel(rng: &mut impl Rng) -> Shape {
    let a = rng.random_range(0.06..0.20) / 2.0;
    let b = rng.random_range(0.06..0.20) / 2.0;
    let c = rng.random_range(0.02..0.10) / 2.0;
    Shape::Cuboid {
        half_extents_m: [a, b, c],
    }
}

/// The objects (class and shape) a preset asks for, before dropping.
pub fn draw_objects(preset: &Preset, rng: &mut impl Rng) -> Vec<(ObjectClass, Shape)> {
    match *preset {
        Preset::Mix { max_objects }
        | Preset::EvenMix { max_objects }
        | Preset::FullMix {
            objects: max_objects,
        } => {
            let drawn = rng.random_range(1..=max_objects);
            // Drawn for the full pile too, so that its first objects are
            // those of the random-size pile of the same seed.
            let count = if matches!(preset, Preset::FullMix { .. }) {
                max_objects
            } else {
                drawn
            };
            // Drawn for both, so the two mixes share the rest of the stream.
            let random_share: f64 = rng.random();
            let bottle_share = if matches!(preset, Preset::EvenMix { .. }) {
                0.5
            } else {
                random_share
            };
            (0..count)
                .map(|_| {
                    if rng.random::<f64>() < bottle_share {
                        (ObjectClass::Bottle, Shape::Bottle(BottleModel::HALF_LITRE))
                    } else {
                        (
                            ObjectClass::Can,
                            Shape::Cuboid {
                                half_extents_m: CAN_HALF_EXTENTS_M,
                            },
                        )
                    }
                })
                .collect()
        }
        Preset::Parcels { count } => (0..count)
            .map(|_| (ObjectClass::Parcel, random_parcel(rng)))
            .collect(),
    }
}

/// Drops `items` into the bin (or onto the table) in layers and lets them settle.
pub fn drop_pile(
    bin: Option<&Bin>,
    items: &[(ObjectClass, Shape)],
    rng: &mut impl Rng,
) -> (PhysicsPile, usize, bool) {
    let mut pile = PhysicsPile::new(bin);
    let (area_x, area_y) = match bin {
        Some(b) => (b.inner_length_m, b.inner_width_m),
        None => (0.8, 0.5),
    };
    let radius = items
        .iter()
        .map(|(_, s)| s.bounding_sphere().1)
        .fold(0.05, f64::max);
    let cell = 2.0 * radius + 0.01;
    let nx = ((area_x / cell).floor() as usize).max(1);
    let ny = ((area_y / cell).floor() as usize).max(1);
    let mut steps = 0;
    let mut top_z = 0.0f64;
    for layer in items.chunks(nx * ny) {
        // Clear the highest body already dropped by a full object diameter.
        let z = top_z + 2.0 * radius + 0.02;
        let mut cells: Vec<usize> = (0..nx * ny).collect();
        for (i, (_, shape)) in layer.iter().enumerate() {
            let j = rng.random_range(i..cells.len());
            cells.swap(i, j);
            let (cx, cy) = (cells[i] % nx, cells[i] / nx);
            let slack = (cell - 2.0 * radius).max(0.0) / 2.0;
            let x = (cx as f64 + 0.5) * cell - nx as f64 * cell / 2.0
                + rng.random_range(-slack..=slack);
            let y = (cy as f64 + 0.5) * cell - ny as f64 * cell / 2.0
                + rng.random_range(-slack..=slack);
            let pose = Isometry3::from_parts(Translation3::new(x, y, z), random_rotation(rng));
            pile.add(shape, &pose);
        }
        // Let the layer fall and spread before the next one arrives.
        for _ in 0..30 {
            pile.step();
        }
        steps += 30;
        top_z = (0..pile.len())
            .filter_map(|i| pile.pose(i))
            .map(|p| p.translation.z)
            .fold(0.0, f64::max);
    }
    let (settle_steps, at_rest) = pile.settle(30);
    (pile, steps + settle_steps, at_rest)
}

/// Camera poses of a view set around a bin centred on the world origin.
pub fn camera_poses(views: &Views) -> Vec<Isometry3<f64>> {
    let target = Point3::new(0.0, 0.0, 0.05);
    match *views {
        Views::Overhead { height_m } => {
            vec![look_at(&Point3::new(0.0, 0.0, height_m), &Point3::origin())]
        }
        Views::Orbit {
            count,
            distance_m,
            elevation_rad,
        } => (0..count)
            .map(|i| {
                let az = std::f64::consts::TAU * i as f64 / count as f64;
                let eye = Point3::new(
                    distance_m * elevation_rad.cos() * az.cos(),
                    distance_m * elevation_rad.cos() * az.sin(),
                    target.z + distance_m * elevation_rad.sin(),
                );
                look_at(&eye, &target)
            })
            .collect(),
    }
}

fn bbox(pixels: impl Iterator<Item = u32>, width: u32) -> [i64; 4] {
    let (mut x0, mut y0, mut x1, mut y1) = (i64::MAX, i64::MAX, i64::MIN, i64::MIN);
    for p in pixels {
        let (x, y) = (i64::from(p % width), i64::from(p / width));
        x0 = x0.min(x);
        y0 = y0.min(y);
        x1 = x1.max(x);
        y1 = y1.max(y);
    }
    if x0 > x1 {
        [-1, -1, -1, -1]
    } else {
        [x0, y0, x1 - x0 + 1, y1 - y0 + 1]
    }
}

/// Renders one view of objects at rest, applies noise, and annotates.
#[allow(non_snake_case)] // frame names follow the project convention
pub fn render_view(
    sensor: &Sensor,
    bin: Option<&Bin>,
    objects: &[SceneObject],
    world_T_camera: &Isometry3<f64>,
    rng: &mut impl Rng,
) -> View {
    let k = &sensor.intrinsics;
    let robjs: Vec<RenderObject<'_>> = objects
        .iter()
        .map(|o| RenderObject {
            shape: &o.shape,
            world_T_object: o.world_T_object,
        })
        .collect();
    let rendering = render(k, world_T_camera, bin, &robjs);
    let depth = sensor.observe(&rendering, rng);
    let mut visib = vec![0u32; objects.len()];
    let mut valid = vec![0u32; objects.len()];
    for (i, id) in rendering.instance.iter().enumerate() {
        if *id > 0 {
            visib[*id as usize - 1] += 1;
            if depth.data_m[i] > 0.0 {
                valid[*id as usize - 1] += 1;
            }
        }
    }
    let camera_T_world = world_T_camera.inverse();
    let annotations = objects
        .iter()
        .enumerate()
        .map(|(i, o)| {
            let all = rendering.full_masks[i].len() as u32;
            Annotation {
                object_index: i,
                class: o.class,
                camera_T_object: camera_T_world * o.world_T_object,
                px_count_all: all,
                px_count_visib: visib[i],
                px_count_valid: valid[i],
                visible_fraction: if all > 0 {
                    f64::from(visib[i]) / f64::from(all)
                } else {
                    0.0
                },
                bbox_obj: bbox(rendering.full_masks[i].iter().copied(), k.width),
                bbox_visib: bbox(rendering.visible_pixels(i), k.width),
            }
        })
        .collect();
    View {
        world_T_camera: *world_T_camera,
        depth,
        rendering,
        annotations,
    }
}

/// Generates scene number `index` of a data set with `seed`: reproducible bit for bit.
pub fn generate_scene(config: &SceneConfig, seed: u64, index: u64) -> GeneratedScene {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(index);
    let items = draw_objects(&config.preset, &mut rng);
    let (pile, settle_steps, at_rest) = drop_pile(config.bin.as_ref(), &items, &mut rng);
    let objects: Vec<SceneObject> = items
        .iter()
        .enumerate()
        .map(|(i, (class, shape))| SceneObject {
            class: *class,
            shape: *shape,
            world_T_object: pile.pose(i).expect("never removed"),
        })
        .collect();
    let views = camera_poses(&config.views)
        .iter()
        .map(|p| render_view(&config.sensor, config.bin.as_ref(), &objects, p, &mut rng))
        .collect();
    GeneratedScene {
        bin: config.bin,
        objects,
        views,
        settle_steps,
        at_rest,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_preset_count_is_digits_only() {
        for bad in ["mix+5", "mix-5", "mix 5", "mix", "parcels1e2", "mix٣"] {
            assert!(bad.parse::<Preset>().is_err(), "{bad}");
        }
        assert_eq!(
            "mix20".parse::<Preset>().unwrap(),
            Preset::Mix { max_objects: 20 }
        );
        assert_eq!(
            "evenmix50".parse::<Preset>().unwrap(),
            Preset::EvenMix { max_objects: 50 }
        );
    }

    #[test]
    fn same_seed_and_index_give_the_same_scene_bit_for_bit() {
        let cfg = SceneConfig::bin_overhead(
            Preset::Mix { max_objects: 6 },
            Sensor::zivid().with_width(160),
        );
        let a = generate_scene(&cfg, 7, 3);
        let b = generate_scene(&cfg, 7, 3);
        assert_eq!(a.objects, b.objects);
        assert_eq!(a.views[0].depth, b.views[0].depth);
        let c = generate_scene(&cfg, 7, 4);
        assert_ne!(a.objects, c.objects);
    }

    #[test]
    fn dropped_objects_come_to_rest_inside_the_bin() {
        let cfg = SceneConfig::bin_overhead(
            Preset::Mix { max_objects: 12 },
            Sensor::ideal().with_width(160),
        );
        let s = generate_scene(&cfg, 1, 0);
        let bin = Bin::VALIDATION;
        for o in &s.objects {
            let t = o.world_T_object.translation.vector;
            assert!(t.z > 0.0 && t.z < 0.4, "{t}");
            assert!(
                t.x.abs() < bin.inner_length_m / 2.0 && t.y.abs() < bin.inner_width_m / 2.0,
                "{t}"
            );
        }
        assert!(s.at_rest);
    }

    #[test]
    fn overhead_camera_looks_straight_down() {
        let p = camera_poses(&Views::Overhead { height_m: 1.0 })[0];
        let z_cam_in_world = p.rotation * Vector3::z();
        assert!((z_cam_in_world + Vector3::z()).norm() < 1e-12);
    }

    #[test]
    fn orbit_cameras_all_see_the_bin_centre_in_the_image_centre() {
        let views = Views::Orbit {
            count: 16,
            distance_m: 1.2,
            elevation_rad: 1.0,
        };
        let k = Intrinsics::from_hfov(64, 48, 1.0);
        for p in camera_poses(&views) {
            let c = p.inverse().transform_point(&Point3::new(0.0, 0.0, 0.05));
            let (u, v) = k.project(&c).unwrap();
            assert!((u - 32.0).abs() < 1e-9 && (v - 24.0).abs() < 1e-9);
        }
    }

    #[test]
    fn preset_names_parse_and_bad_ones_are_rejected() {
        assert_eq!(
            "mix50".parse::<Preset>().unwrap(),
            Preset::Mix { max_objects: 50 }
        );
        assert_eq!(
            "parcels5".parse::<Preset>().unwrap(),
            Preset::Parcels { count: 5 }
        );
        assert!("mix".parse::<Preset>().is_err());
        assert!("boxes3".parse::<Preset>().is_err());
        assert_eq!(
            "fullmix20".parse::<Preset>().unwrap(),
            Preset::FullMix { objects: 20 }
        );
    }

    #[test]
    fn a_full_pile_holds_the_maximum_and_starts_as_the_random_size_pile() {
        use rand::SeedableRng;
        for seed in 0..20u64 {
            let mut a = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let mut b = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let some = draw_objects(&Preset::Mix { max_objects: 20 }, &mut a);
            let full = draw_objects(&Preset::FullMix { objects: 20 }, &mut b);
            assert_eq!(full.len(), 20);
            let classes = |v: &[(ObjectClass, Shape)]| v.iter().map(|o| o.0).collect::<Vec<_>>();
            assert_eq!(classes(&full[..some.len()]), classes(&some), "seed {seed}");
        }
    }
}
