//! The seed's grasp validation protocol (Ch. 3.3, Table 3.2) on generated scenes.
//!
//! N scenes in 4 presets with at most 10, 20, 50 and 100 objects (N/4 random
//! bottle/can mixes each). In every scene the estimator runs once per class
//! present; a returned collision-free grasp is a valid grasp. It is matched
//! to the ground-truth object whose origin is nearest to the grasp position;
//! a different class there is a misclassification. Otherwise it is compared
//! with the reference grasp: bottle — on the central circumference in the
//! object's XZ plane, with the inferred approach projected onto that plane
//! and y along the object's y axis; can — the nearest of the 4 grasps on the
//! broad faces (two faces × two directions of the long axis). With a
//! parallel second tool, its grasps are measured against references of
//! their own as well ([`reference_errors`]), and a neck grasp is matched by
//! the bottles' neck tops ([`matched_annotation`]).
//!
//! Beside the seed's figures the report counts, from the ground truth, the
//! runs in which an object of the class is exposed ([`exposed`]) and how
//! many of those got a valid grasp: the seed notes that all objects of a
//! class can lie where no valid grasp exists, and these runs show how often
//! the generated scenes do that.

use crate::grasp::collision::BinWalls;
use crate::grasp::{edge_gripper, estimate, EstimatorConfig, Frame, Gripper, Tool};
use crate::scene::objects::{BottleModel, ObjectClass, Shape};
use crate::scene::{
    bop, generate_scene, Annotation, GeneratedScene, Preset, SceneConfig, Sensor, View,
};
use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// The seed's object-count presets.
pub const PRESET_MAX_OBJECTS: [usize; 4] = [10, 20, 50, 100];

/// The object-count bound of scene `index` of `scenes`: N/4 scenes per
/// preset of [`PRESET_MAX_OBJECTS`], in order.
pub fn preset_max_objects(index: usize, scenes: usize) -> usize {
    PRESET_MAX_OBJECTS[(index * 4 / scenes.max(1)).min(3)]
}

/// How the protocol's piles mix bottles and cans (the seed's "randomized
/// mixes" can be read either way).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mixes {
    /// A random bottle share per pile ([`Preset::Mix`]): a pile of one
    /// class alone, or one can among 99 bottles, is as likely as an even one.
    #[default]
    RandomShare,
    /// Each object a bottle or a can with even odds ([`Preset::EvenMix`]).
    EvenOdds,
    /// A random bottle share, and every pile holds the preset's maximum
    /// ([`Preset::FullMix`]).
    FullPiles,
}

impl Mixes {
    /// The preset of a pile of at most `max_objects`.
    pub fn preset(self, max_objects: usize) -> Preset {
        match self {
            Self::RandomShare => Preset::Mix { max_objects },
            Self::EvenOdds => Preset::EvenMix { max_objects },
            Self::FullPiles => Preset::FullMix {
                objects: max_objects,
            },
        }
    }
}

impl std::str::FromStr for Mixes {
    type Err = String;

    /// `random`, `even` or `full`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "random" => Ok(Self::RandomShare),
            "even" => Ok(Self::EvenOdds),
            "full" => Ok(Self::FullPiles),
            _ => Err(format!("`{s}`: expected random, even or full")),
        }
    }
}

/// Smallest visible fraction of an exposed object.
pub const EXPOSED_VISIBLE_FRACTION: f64 = 0.95;
/// Largest tilt of an exposed can's broad-face normal from up, degrees (the
/// suction approach limit).
pub const EXPOSED_CAN_TILT_DEG: f64 = 60.0;
/// Largest tilt of an exposed bottle's axis from horizontal, degrees.
pub const EXPOSED_BOTTLE_TILT_DEG: f64 = 30.0;

/// Tilt of an object (camera frame, `up_camera` = world up): a can's
/// broad-face normal from up, a bottle's axis from horizontal, degrees.
pub fn tilt_deg(a: &Annotation, up_camera: &Vector3<f64>) -> f64 {
    let r = a.camera_T_object.rotation;
    match a.class {
        ObjectClass::Bottle => (r * Vector3::y())
            .dot(up_camera)
            .abs()
            .clamp(0.0, 1.0)
            .asin(),
        _ => (r * Vector3::z())
            .dot(up_camera)
            .abs()
            .clamp(0.0, 1.0)
            .acos(),
    }
    .to_degrees()
}

/// Whether the ground truth shows `a` as a pickable object of its class:
/// at least [`EXPOSED_VISIBLE_FRACTION`] of it visible, and a can's broad
/// face within [`EXPOSED_CAN_TILT_DEG`] of up or a bottle's axis within
/// [`EXPOSED_BOTTLE_TILT_DEG`] of horizontal. Parcels are never counted.
pub fn exposed(a: &Annotation, up_camera: &Vector3<f64>) -> bool {
    let limit = match a.class {
        ObjectClass::Can => EXPOSED_CAN_TILT_DEG,
        ObjectClass::Bottle => EXPOSED_BOTTLE_TILT_DEG,
        ObjectClass::Parcel => return false,
    };
    a.visible_fraction >= EXPOSED_VISIBLE_FRACTION && tilt_deg(a, up_camera) <= limit
}

/// Mean and sample standard deviation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeanStd {
    /// Mean.
    pub mean: f64,
    /// Sample standard deviation.
    pub std: f64,
}

impl MeanStd {
    /// Of a sample; `None` when it is empty (no grasp to measure).
    pub fn of(v: &[f64]) -> Option<Self> {
        if v.is_empty() {
            return None;
        }
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let var = if v.len() > 1 {
            v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)
        } else {
            0.0
        };
        Some(Self {
            mean,
            std: var.sqrt(),
        })
    }
}

/// Figures for one class, as in Table 3.2.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassReport {
    /// Grasp position error against the reference grasp, mm (`None`, JSON
    /// `null`, when no grasp of the class was correctly classified).
    pub position_error_mm: Option<MeanStd>,
    /// Grasp rotation error against the reference grasp, degrees (`None` as above).
    pub rotation_error_deg: Option<MeanStd>,
    /// Runs (scenes containing the class) that produced a collision-free grasp, %.
    pub valid_grasps_pct: f64,
    /// Valid grasps whose nearest object has the inferred class, %.
    pub classified_correctly_pct: f64,
    /// Scenes that contained the class.
    pub runs: usize,
    /// Runs with a valid grasp.
    pub valid: usize,
    /// Valid grasps with the right class.
    pub classified_correctly: usize,
    /// Largest position error, mm.
    pub max_position_error_mm: f64,
    /// Largest rotation error, degrees.
    pub max_rotation_error_deg: f64,
    /// Runs in which the ground truth shows an exposed object of the class ([`exposed`]).
    pub runs_with_exposed_object: usize,
    /// Of those, runs with a valid grasp.
    pub valid_where_exposed: usize,
    /// `valid_where_exposed / runs_with_exposed_object`, %.
    pub valid_grasps_where_exposed_pct: f64,
    /// Correctly classified grasps a parallel gripper executes: every one
    /// when it is the gripper; as the second tool, those of cans on a
    /// narrow side, measured against [`can_edge_references`] as well, and
    /// of bottles standing on their base, against
    /// [`bottle_neck_reference`].
    #[serde(default)]
    pub parallel_grasps: usize,
}

/// The seed's Statement 2 ("at least one valid grasp is found in bin-picking
/// setup in more than 99 % of scenes"): the estimator run once per scene for any class, as a
/// robot that picks whatever lies on top would run it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AnyClassReport {
    /// Scenes with at least one bottle or can (all of them).
    pub scenes: usize,
    /// Scenes in which the run found a valid grasp.
    pub valid: usize,
    /// `valid / scenes`, %.
    pub valid_grasps_pct: f64,
    /// Valid grasps whose nearest object has the inferred class.
    pub classified_correctly: usize,
}

/// The whole validation result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ValidationReport {
    /// Bottle figures.
    pub bottle: ClassReport,
    /// Can figures.
    pub can: ClassReport,
    /// One run per scene for any class (the seed's Statement 2).
    pub any_class: AnyClassReport,
    /// Scenes generated.
    pub scenes: usize,
    /// Seed of the scene set.
    pub seed: u64,
    /// How the piles mix the classes.
    pub mixes: Mixes,
    /// The estimator's gripper (reports written before it was named: the
    /// suction cup, the only one they used).
    #[serde(default = "suction_cup")]
    pub gripper: Gripper,
    /// Its second tool, if any ([`EstimatorConfig::second_tool`]).
    #[serde(default)]
    pub second_tool: Option<Gripper>,
}

fn suction_cup() -> Gripper {
    Gripper::SUCTION
}

/// The ground-truth object whose origin is nearest to a grasp's position
/// (the seed's matching heuristic).
#[allow(non_snake_case)] // frame names follow the project convention
pub fn nearest_annotation<'a>(
    annotations: &'a [Annotation],
    camera_T_grasp: &Isometry3<f64>,
) -> Option<&'a Annotation> {
    let gp = camera_T_grasp.translation.vector;
    annotations.iter().min_by(|a, b| {
        let da = (a.camera_T_object.translation.vector - gp).norm();
        let db = (b.camera_T_object.translation.vector - gp).norm();
        da.total_cmp(&db)
    })
}

/// Error of an inferred grasp against one reference: (position mm, rotation degrees).
pub fn errors(g: &Isometry3<f64>, r: &Isometry3<f64>) -> (f64, f64) {
    let dp = (g.translation.vector - r.translation.vector).norm() * 1000.0;
    let da = g.rotation.angle_to(&r.rotation).to_degrees();
    (dp, da)
}

fn pose(p: &Point3<f64>, x: Vector3<f64>, y: Vector3<f64>, z: Vector3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(p.coords),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_basis_unchecked(&[x, y, z])),
    )
}

/// The seed's reference grasp for a bottle of body radius `r`.
pub fn bottle_reference(
    camera_T_object: &Isometry3<f64>,
    camera_T_grasp: &Isometry3<f64>,
    r: f64,
) -> Isometry3<f64> {
    let rot = camera_T_object.rotation;
    let z_obj = rot.inverse() * (camera_T_grasp.rotation * Vector3::z());
    let z_proj = Vector3::new(z_obj.x, 0.0, z_obj.z);
    let z_proj = if z_proj.norm() > 1e-9 {
        z_proj.normalize()
    } else {
        Vector3::z()
    };
    let z = rot * z_proj;
    let y = rot * Vector3::y();
    let o = Point3::from(camera_T_object.translation.vector);
    pose(&(o - z * r), y.cross(&z), y, z)
}

/// The reference grasp of a parallel gripper on a bottle standing on its
/// base: at the top of the neck on the axis (local y; the body spans
/// `±body_length / 2`, the neck beyond `+`), approaching along the axis;
/// the closing direction is free (the neck is round), so the reference
/// takes the inferred grasp's, projected square to the axis.
pub fn bottle_neck_reference(
    camera_T_object: &Isometry3<f64>,
    camera_T_grasp: &Isometry3<f64>,
    bottle: &BottleModel,
) -> Isometry3<f64> {
    let axis = camera_T_object.rotation * Vector3::y();
    let top =
        camera_T_object * Point3::new(0.0, bottle.body_length_m / 2.0 + bottle.neck_length_m, 0.0);
    let z = -axis;
    let x_g = camera_T_grasp.rotation * Vector3::x();
    let x = x_g - z * x_g.dot(&z);
    let x = if x.norm() > 1e-9 {
        x.normalize()
    } else {
        crate::grasp::fit::orthonormal_pair(&z).0
    };
    pose(&top, x, z.cross(&x), z)
}

/// The object a grasp is matched to: the seed's heuristic, the ground-truth
/// object whose origin is nearest to the grasp's position
/// ([`nearest_annotation`]); for a neck grasp of the second tool
/// (`second_tool`, a parallel grasp of a bottle), a bottle's neck top
/// stands in for its origin, since the grasp is there, 120 mm from it.
/// `objects` are the scene's, which the annotations index.
pub fn matched_annotation<'a>(
    annotations: &'a [Annotation],
    objects: &[crate::scene::SceneObject],
    g: &crate::grasp::Grasp,
    second_tool: bool,
) -> Option<&'a Annotation> {
    if !(second_tool && g.tool == Tool::Parallel && g.class == ObjectClass::Bottle) {
        return nearest_annotation(annotations, &g.camera_T_grasp);
    }
    let gp = Point3::from(g.camera_T_grasp.translation.vector);
    let point = |a: &Annotation| match objects[a.object_index].shape {
        Shape::Bottle(b) => {
            a.camera_T_object * Point3::new(0.0, b.body_length_m / 2.0 + b.neck_length_m, 0.0)
        }
        _ => Point3::from(a.camera_T_object.translation.vector),
    };
    annotations
        .iter()
        .min_by(|a, b| (point(a) - gp).norm().total_cmp(&(point(b) - gp).norm()))
}

/// The seed's 4 reference grasps of a can (broad faces ±z, long axis ±y).
pub fn can_references(
    camera_T_object: &Isometry3<f64>,
    half_extents_m: &[f64; 3],
) -> [Isometry3<f64>; 4] {
    let rot = camera_T_object.rotation;
    let o = Point3::from(camera_T_object.translation.vector);
    let mut out = [Isometry3::identity(); 4];
    let mut i = 0;
    for s in [1.0, -1.0] {
        let n = rot * Vector3::z() * s;
        let p = o + n * half_extents_m[2];
        for t in [1.0, -1.0] {
            let y = rot * Vector3::y() * t;
            let z = -n;
            out[i] = pose(&p, y.cross(&z), y, z);
            i += 1;
        }
    }
    out
}

/// The 8 reference grasps of a parallel gripper on a can standing on a
/// narrow side: on each narrow face (±x, the 120 × 32 mm sides; ±y, the
/// 80 × 32 mm ends), at the object origin projected onto it, approaching
/// along its inward normal, the fingers closing across the broad faces
/// (grasp x along ±z of the object).
pub fn can_edge_references(
    camera_T_object: &Isometry3<f64>,
    half_extents_m: &[f64; 3],
) -> [Isometry3<f64>; 8] {
    let rot = camera_T_object.rotation;
    let o = Point3::from(camera_T_object.translation.vector);
    let mut out = [Isometry3::identity(); 8];
    let mut i = 0;
    for (axis, half) in [
        (Vector3::x(), half_extents_m[0]),
        (Vector3::y(), half_extents_m[1]),
    ] {
        for s in [1.0, -1.0] {
            let n = rot * axis * s;
            let p = o + n * half;
            let z = -n;
            for t in [1.0, -1.0] {
                let x = rot * Vector3::z() * t;
                out[i] = pose(&p, x, z.cross(&x), z);
                i += 1;
            }
        }
    }
    out
}

/// Error of a grasp against the nearest (in rotation) reference grasp of
/// the object it was matched to: (position mm, rotation degrees). A bottle
/// has one reference ([`bottle_reference`]), or for a parallel grasp of
/// the second tool, which takes only bottles standing on their base, that
/// of [`bottle_neck_reference`]; a can the 4 of
/// [`can_references`], and a parallel grasp of the second tool
/// (`second_tool`: the estimator's [`EstimatorConfig::edge_gripper`] is
/// set) also the 8 of [`can_edge_references`]: only that tool takes a can
/// by its narrow face.
#[allow(non_snake_case)] // frame names follow the project convention
pub fn reference_errors(
    g: &crate::grasp::Grasp,
    camera_T_object: &Isometry3<f64>,
    shape: &Shape,
    second_tool: bool,
) -> (f64, f64) {
    match *shape {
        // Only the second tool takes a bottle by its neck.
        Shape::Bottle(b) if g.tool == Tool::Parallel && second_tool => errors(
            &g.camera_T_grasp,
            &bottle_neck_reference(camera_T_object, &g.camera_T_grasp, &b),
        ),
        Shape::Bottle(b) => errors(
            &g.camera_T_grasp,
            &bottle_reference(camera_T_object, &g.camera_T_grasp, b.body_radius_m),
        ),
        Shape::Cuboid { half_extents_m } => {
            let edge = (g.tool == Tool::Parallel && second_tool)
                .then(|| can_edge_references(camera_T_object, &half_extents_m));
            can_references(camera_T_object, &half_extents_m)
                .iter()
                .chain(edge.iter().flatten())
                .map(|r| errors(&g.camera_T_grasp, r))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .expect("at least four references")
        }
    }
}

/// Pile `index` of the protocol's `scenes` piles of `mixes`, with what the
/// estimator needs to look at it.
pub struct ProtocolPile {
    /// The generated pile (one overhead view).
    pub scene: GeneratedScene,
    /// The bin walls in the camera frame.
    pub walls: Option<BinWalls>,
    /// World up in the camera frame.
    pub up_camera: Vector3<f64>,
}

impl ProtocolPile {
    /// Generates pile `index` of `scenes` (seeded: the same pile every time).
    pub fn generate(index: usize, scenes: usize, seed: u64, sensor: &Sensor, mixes: Mixes) -> Self {
        let preset = mixes.preset(preset_max_objects(index, scenes));
        let config = SceneConfig::bin_overhead(preset, *sensor);
        let scene = generate_scene(&config, seed, index as u64);
        let view = &scene.views[0];
        let info = bop::camera_info(sensor, &view.world_T_camera, scene.bin.as_ref());
        let walls = info.bin.as_ref().and_then(|b| BinWalls::new(b).ok());
        let up_camera = view.world_T_camera.inverse().rotation * Vector3::z();
        Self {
            scene,
            walls,
            up_camera,
        }
    }

    /// The overhead view.
    pub fn view(&self) -> &View {
        &self.scene.views[0]
    }

    /// The estimator's input, for the `sensor` the pile was generated with.
    pub fn frame<'a>(&'a self, sensor: &'a Sensor) -> Frame<'a> {
        Frame {
            depth: &self.view().depth,
            intrinsics: &sensor.intrinsics,
            walls: self.walls.as_ref(),
            up_camera: self.up_camera,
            detections: None,
        }
    }
}

/// Runs the protocol on `scenes` scenes of `mixes`; `progress` is called
/// after each scene.
pub fn run(
    scenes: usize,
    seed: u64,
    sensor: &Sensor,
    cfg: &EstimatorConfig,
    mixes: Mixes,
    mut progress: impl FnMut(usize),
) -> ValidationReport {
    let classes = [ObjectClass::Bottle, ObjectClass::Can];
    let mut pos: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
    let mut rot: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
    let mut runs = [0usize; 2];
    let mut valid = [0usize; 2];
    let mut correct = [0usize; 2];
    let mut exposed_runs = [0usize; 2];
    let mut valid_exposed = [0usize; 2];
    let mut parallel = [0usize; 2];
    let (mut any_scenes, mut any_valid, mut any_correct) = (0usize, 0usize, 0usize);
    for i in 0..scenes {
        let pile = ProtocolPile::generate(i, scenes, seed, sensor, mixes);
        let (scene, view, up_camera) = (&pile.scene, pile.view(), pile.up_camera);
        let frame = pile.frame(sensor);
        let second_tool = cfg.edge_gripper().is_some();
        let nearest_to = |g: &crate::grasp::Grasp| {
            matched_annotation(&view.annotations, &scene.objects, g, second_tool)
        };
        if !scene.objects.is_empty() {
            any_scenes += 1;
            if let Some(g) = estimate(&frame, cfg, None, 1).first().filter(|g| g.valid) {
                any_valid += 1;
                any_correct += usize::from(nearest_to(g).is_some_and(|a| a.class == g.class));
            }
        }
        for (ci, class) in classes.iter().enumerate() {
            if !scene.objects.iter().any(|o| o.class == *class) {
                continue;
            }
            runs[ci] += 1;
            let is_exposed = view
                .annotations
                .iter()
                .any(|a| a.class == *class && exposed(a, &up_camera));
            exposed_runs[ci] += usize::from(is_exposed);
            let grasps = estimate(&frame, cfg, Some(*class), 1);
            let Some(g) = grasps.first().filter(|g| g.valid) else {
                continue;
            };
            valid[ci] += 1;
            valid_exposed[ci] += usize::from(is_exposed);
            let nearest = nearest_to(g).expect("the class is present");
            if nearest.class != g.class {
                continue;
            }
            correct[ci] += 1;
            let (dp, da) = reference_errors(
                g,
                &nearest.camera_T_object,
                &scene.objects[nearest.object_index].shape,
                second_tool,
            );
            pos[ci].push(dp);
            rot[ci].push(da);
            parallel[ci] += usize::from(g.tool == Tool::Parallel);
        }
        progress(i + 1);
    }
    let report = |ci: usize| ClassReport {
        position_error_mm: MeanStd::of(&pos[ci]),
        rotation_error_deg: MeanStd::of(&rot[ci]),
        valid_grasps_pct: 100.0 * valid[ci] as f64 / runs[ci].max(1) as f64,
        classified_correctly_pct: 100.0 * correct[ci] as f64 / valid[ci].max(1) as f64,
        runs: runs[ci],
        valid: valid[ci],
        classified_correctly: correct[ci],
        max_position_error_mm: pos[ci].iter().cloned().fold(0.0, f64::max),
        max_rotation_error_deg: rot[ci].iter().cloned().fold(0.0, f64::max),
        runs_with_exposed_object: exposed_runs[ci],
        valid_where_exposed: valid_exposed[ci],
        valid_grasps_where_exposed_pct: 100.0 * valid_exposed[ci] as f64
            / exposed_runs[ci].max(1) as f64,
        parallel_grasps: parallel[ci],
    };
    ValidationReport {
        bottle: report(0),
        can: report(1),
        any_class: AnyClassReport {
            scenes: any_scenes,
            valid: any_valid,
            valid_grasps_pct: 100.0 * any_valid as f64 / any_scenes.max(1) as f64,
            classified_correctly: any_correct,
        },
        scenes,
        seed,
        mixes,
        gripper: cfg.gripper,
        second_tool: cfg.second_tool,
    }
}

/// Table 3.2 of the seed: (class, position mean, sd mm, rotation mean, sd deg, valid %, classified %).
pub const SEED_TABLE_3_2: [(&str, f64, f64, f64, f64, f64, f64); 2] = [
    ("Bottle", 4.926, 3.156, 0.802, 0.736, 99.9, 100.0),
    ("Can", 3.722, 3.446, 4.637, 4.432, 99.8, 100.0),
];

/// The report as a text table next to the seed's Table 3.2.
pub fn format_table(r: &ValidationReport) -> String {
    let mut s = String::new();
    s.push_str(&format!(
        "{:<22} {:>9} {:>9} {:>9} {:>9} {:>8} {:>11}\n",
        format!("{} scenes, seed {}", r.scenes, r.seed),
        "pos mm",
        "sd mm",
        "rot deg",
        "sd deg",
        "valid %",
        "classif. %"
    ));
    for (name, c, seed) in [
        ("Bottle", &r.bottle, SEED_TABLE_3_2[0]),
        ("Can", &r.can, SEED_TABLE_3_2[1]),
    ] {
        // No correctly classified grasp: nothing was measured.
        let cell = |m: Option<MeanStd>, f: fn(MeanStd) -> f64| {
            m.map_or_else(|| "n/a".to_string(), |m| format!("{:.3}", f(m)))
        };
        s.push_str(&format!(
            "{:<22} {:>9} {:>9} {:>9} {:>9} {:>8.2} {:>11}\n",
            format!("{name} (Ballista)"),
            cell(c.position_error_mm, |m| m.mean),
            cell(c.position_error_mm, |m| m.std),
            cell(c.rotation_error_deg, |m| m.mean),
            cell(c.rotation_error_deg, |m| m.std),
            c.valid_grasps_pct,
            if c.valid > 0 {
                format!("{:.2}", c.classified_correctly_pct)
            } else {
                "n/a".into()
            }
        ));
        s.push_str(&format!(
            "{:<22} {:>9.3} {:>9.3} {:>9.3} {:>9.3} {:>8.2} {:>11.2}\n",
            format!("{name} (seed Tab. 3.2)"),
            seed.1,
            seed.2,
            seed.3,
            seed.4,
            seed.5,
            seed.6
        ));
    }
    for (name, c) in [("bottle", &r.bottle), ("can", &r.can)] {
        s.push_str(&format!(
            "{name} runs with an exposed {name}: {} of {}; valid grasps there {} ({:.2} %)\n",
            c.runs_with_exposed_object,
            c.runs,
            c.valid_where_exposed,
            c.valid_grasps_where_exposed_pct
        ));
    }
    let a = &r.any_class;
    s.push_str(&format!(
        "any class, one run per scene: a valid grasp in {} of {} scenes ({:.2} %; seed's Statement 2: > 99 %), {} classified correctly\n",
        a.valid, a.scenes, a.valid_grasps_pct, a.classified_correctly
    ));
    s.push_str(match r.mixes {
        Mixes::RandomShare => "mixes: a random bottle share per pile\n",
        Mixes::EvenOdds => "mixes: each object a bottle or a can with even odds\n",
        Mixes::FullPiles => {
            "mixes: a random bottle share per pile, every pile the preset's maximum\n"
        }
    });
    let tool = |g: &Gripper| match g.tool() {
        Tool::Suction => "suction cup",
        Tool::Parallel => "parallel gripper",
    };
    s.push_str(&format!(
        "tools: {}{}; parallel-gripper grasps: {} bottle, {} can\n",
        tool(&r.gripper),
        match edge_gripper(&r.gripper, r.second_tool) {
            Some(_) => {
                ", and a parallel gripper for cans on a narrow side and standing bottles"
            }
            None => "",
        },
        r.bottle.parallel_grasps,
        r.can.parallel_grasps
    ));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_grasp_at_the_reference_has_zero_error_and_a_flipped_bottle_180_degrees() {
        let camera_T_object = Isometry3::from_parts(
            Translation3::new(0.1, -0.05, 1.1),
            UnitQuaternion::from_euler_angles(0.3, -0.2, 1.0),
        );
        let probe = camera_T_object * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.4);
        let r = bottle_reference(&camera_T_object, &probe, 0.032);
        let (dp, da) = errors(&r, &bottle_reference(&camera_T_object, &r, 0.032));
        assert!(dp < 1e-9 && da < 1e-6);
        // The reference lies on the body surface, in the object's XZ plane.
        let local = camera_T_object.inverse() * r;
        assert!(local.translation.vector.y.abs() < 1e-12);
        assert!((local.translation.vector.norm() - 0.032).abs() < 1e-12);
        let flipped = r * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI);
        assert!((errors(&flipped, &r).1 - 180.0).abs() < 1e-6);
    }

    #[test]
    fn can_references_are_the_four_broad_face_grasps() {
        let camera_T_object = Isometry3::translation(0.0, 0.0, 1.0);
        let h = [0.04, 0.06, 0.016];
        let refs = can_references(&camera_T_object, &h);
        for r in &refs {
            let local = camera_T_object.inverse() * r;
            assert!((local.translation.vector.z.abs() - h[2]).abs() < 1e-12);
            let z = local.rotation * Vector3::z();
            assert!((z.z.abs() - 1.0).abs() < 1e-12);
            // Approach points into the can.
            assert!(z.z * local.translation.vector.z < 0.0);
        }
        assert_rotations_apart(&refs);
    }

    /// Every two of `refs` more than a radian apart in rotation.
    fn assert_rotations_apart(refs: &[Isometry3<f64>]) {
        for (i, a) in refs.iter().enumerate() {
            for b in &refs[i + 1..] {
                assert!(a.rotation.angle_to(&b.rotation) > 1.0);
            }
        }
    }

    #[test]
    fn can_edge_references_are_on_the_narrow_faces_closing_across_the_broad_ones() {
        let camera_T_object = Isometry3::from_parts(
            Translation3::new(0.1, -0.05, 1.2),
            UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1),
        );
        let h = [0.04, 0.06, 0.016];
        let refs = can_edge_references(&camera_T_object, &h);
        let mut faces = [0usize; 4];
        for r in &refs {
            let local = camera_T_object.inverse() * r;
            let t = local.translation.vector;
            let (x, z) = (local.rotation * Vector3::x(), local.rotation * Vector3::z());
            // On the centre of a narrow face, the approach along its inward normal.
            let face = if t.x.abs() > 1e-9 {
                assert!((t.x.abs() - h[0]).abs() < 1e-12 && t.y.abs() < 1e-12);
                assert!((z - Vector3::new(-t.x.signum(), 0.0, 0.0)).norm() < 1e-12);
                usize::from(t.x < 0.0)
            } else {
                assert!((t.y.abs() - h[1]).abs() < 1e-12);
                assert!((z - Vector3::new(0.0, -t.y.signum(), 0.0)).norm() < 1e-12);
                2 + usize::from(t.y < 0.0)
            };
            faces[face] += 1;
            assert!(t.z.abs() < 1e-12);
            // Fingers closing across the broad faces; a right-handed frame.
            assert!((x.z.abs() - 1.0).abs() < 1e-12);
            assert!((r.rotation.to_rotation_matrix().matrix().determinant() - 1.0).abs() < 1e-12);
        }
        assert_eq!(faces, [2, 2, 2, 2]);
        assert_rotations_apart(&refs);
    }

    /// A parallel grasp of the second tool on a narrow face is measured
    /// against the narrow faces' references; the same pose for a parallel
    /// primary gripper or a suction cup is at least 90° from every
    /// broad-face reference.
    #[test]
    fn narrow_face_references_apply_to_the_parallel_gripper_only() {
        let camera_T_object = Isometry3::from_parts(
            Translation3::new(0.0, 0.05, 1.1),
            UnitQuaternion::from_euler_angles(-0.4, 0.1, 0.7),
        );
        let h = [0.04, 0.06, 0.016];
        let shape = Shape::Cuboid { half_extents_m: h };
        let at = can_edge_references(&camera_T_object, &h)[5];
        let mut g = crate::grasp::Grasp {
            class: ObjectClass::Can,
            camera_T_grasp: at,
            valid: true,
            reason: None,
            score: 0.0,
            tool: Tool::Parallel,
            opening_width_m: Some(0.042),
            pixel: [0.0, 0.0],
        };
        let (dp, da) = reference_errors(&g, &camera_T_object, &shape, true);
        assert!(dp < 1e-9 && da < 1e-6, "{dp} mm, {da}°");
        // Not for a parallel primary gripper, nor for a suction cup.
        let (_, da) = reference_errors(&g, &camera_T_object, &shape, false);
        assert!(da >= 90.0 - 1e-6, "{da}°");
        g.tool = Tool::Suction;
        let (_, da) = reference_errors(&g, &camera_T_object, &shape, true);
        assert!(da >= 90.0 - 1e-6, "{da}°");
        // A broad-face grasp keeps its reference with either tool.
        g.camera_T_grasp = can_references(&camera_T_object, &h)[2];
        for tool in [Tool::Suction, Tool::Parallel] {
            g.tool = tool;
            let (dp, da) = reference_errors(&g, &camera_T_object, &shape, true);
            assert!(dp < 1e-9 && da < 1e-6, "{tool:?}: {dp} mm, {da}°");
        }
    }

    /// Pile `index` of seed 1's validation piles, the annotations of its
    /// objects of `class`, and the estimator configured for its sensor.
    fn seed_1_pile(
        index: usize,
        sensor: &Sensor,
        class: ObjectClass,
    ) -> (ProtocolPile, Vec<Annotation>, EstimatorConfig) {
        let pile = ProtocolPile::generate(index, 1000, 1, sensor, Mixes::RandomShare);
        let of_class = pile
            .view()
            .annotations
            .iter()
            .filter(|a| a.class == class)
            .cloned()
            .collect();
        let cfg = EstimatorConfig {
            sigma_at_1m_m: sensor.noise.sigma_at_1m_m,
            ..EstimatorConfig::default()
        };
        (pile, of_class, cfg)
    }

    /// The grasp of `class` the parallel second tool makes in `frame`, where
    /// the cup alone finds none (`cfg` gains the second tool).
    fn second_tool_grasp(
        frame: &crate::grasp::Frame<'_>,
        cfg: &mut EstimatorConfig,
        class: ObjectClass,
    ) -> crate::grasp::Grasp {
        let one = estimate(frame, cfg, Some(class), 1);
        assert!(one.iter().all(|g| !g.valid), "{one:?}");
        cfg.second_tool = Some(Gripper::PARALLEL);
        let g = estimate(frame, cfg, Some(class), 1)[0];
        assert!(g.valid && g.tool == Tool::Parallel, "{g:?}");
        g
    }

    /// Position (mm) and rotation (°) errors of a valid grasp `g` in
    /// `pile`, against the object nearest it, which must be of `g`'s class.
    fn grasp_errors(pile: &ProtocolPile, g: &crate::grasp::Grasp, second_tool: bool) -> (f64, f64) {
        let view = pile.view();
        let nearest =
            matched_annotation(&view.annotations, &pile.scene.objects, g, second_tool).unwrap();
        assert_eq!(nearest.class, g.class);
        let shape = &pile.scene.objects[nearest.object_index].shape;
        reference_errors(g, &nearest.camera_T_object, shape, second_tool)
    }

    /// Scene 354 of seed 1's validation piles (mix20) holds one can,
    /// standing on its 120 × 32 mm side: the cup finds no grasp of it, the
    /// parallel second tool one that the protocol measures within the
    /// issue's can targets against the narrow faces' references.
    #[test]
    fn a_generated_can_on_edge_is_grasped_by_the_second_tool_near_its_reference() {
        let sensor = Sensor::zivid().with_width(960);
        let (pile, cans, mut cfg) = seed_1_pile(354, &sensor, ObjectClass::Can);
        let (frame, up_camera) = (pile.frame(&sensor), pile.up_camera);
        assert_eq!(cans.len(), 1);
        assert!(tilt_deg(&cans[0], &up_camera) > 85.0 && !exposed(&cans[0], &up_camera));
        let g = second_tool_grasp(&frame, &mut cfg, ObjectClass::Can);
        let (dp, da) = grasp_errors(&pile, &g, true);
        assert!(dp < 2.0 && da < 1.5, "{dp} mm, {da}°");
    }

    /// Scene 760 of seed 1's validation piles (mix100) holds two cans, 45 %
    /// and 82 % visible, each partly under other objects: no can is exposed,
    /// and the cup's grasp is on a face under a cover, at its reference.
    #[test]
    fn a_generated_can_partly_under_a_cover_is_grasped_at_its_reference() {
        let sensor = Sensor::zivid().with_width(960);
        let (pile, cans, cfg) = seed_1_pile(760, &sensor, ObjectClass::Can);
        assert_eq!(cans.len(), 2);
        let up_camera = pile.up_camera;
        assert!(cans
            .iter()
            .all(|a| !exposed(a, &up_camera) && a.visible_fraction < 0.9));
        let g = estimate(&pile.frame(&sensor), &cfg, Some(ObjectClass::Can), 1)[0];
        assert!(g.valid && g.tool == Tool::Suction, "{g:?}");
        let (dp, da) = grasp_errors(&pile, &g, false);
        assert!(dp < 2.0 && da < 1.5, "{dp} mm, {da}°");
    }

    /// Scene 468 of seed 1's validation piles (mix50) holds one bottle,
    /// standing on its base (axis 88° from horizontal): the cup finds no
    /// grasp of it, the parallel second tool one at its neck, which the
    /// protocol measures within the bottle targets.
    #[test]
    fn a_generated_standing_bottle_is_grasped_by_the_second_tool_at_its_neck() {
        let sensor = Sensor::zivid().with_width(960);
        let (pile, bottles, mut cfg) = seed_1_pile(468, &sensor, ObjectClass::Bottle);
        assert_eq!(bottles.len(), 1);
        assert!(tilt_deg(&bottles[0], &pile.up_camera) > 85.0);
        let frame = pile.frame(&sensor);
        let g = second_tool_grasp(&frame, &mut cfg, ObjectClass::Bottle);
        let (dp, da) = grasp_errors(&pile, &g, true);
        assert!(dp < 2.0 && da < 0.5, "{dp} mm, {da}°");
    }

    /// Scene 869 of seed 3's full piles (100 objects) shows the flat base of
    /// a bottle standing on its neck, a disc that a cover on one side and a
    /// free edge on the other placed as a can face whose far end lies under
    /// the cover; the model face's corners lie over the drop beside the
    /// disc, so it is no can face, and the can grasp is on a can.
    #[test]
    fn a_bottles_round_base_is_not_placed_as_a_covered_can_face() {
        let sensor = Sensor::zivid().with_width(960);
        let pile = ProtocolPile::generate(869, 1000, 3, &sensor, Mixes::FullPiles);
        let cfg = EstimatorConfig {
            sigma_at_1m_m: sensor.noise.sigma_at_1m_m,
            ..EstimatorConfig::default()
        };
        let ex = crate::grasp::explain(&pile.frame(&sensor), &cfg, Some(ObjectClass::Can), 1);
        let view = pile.view();
        for g in ex.grasps.iter().filter(|g| g.valid) {
            let nearest = matched_annotation(&view.annotations, &pile.scene.objects, g, false);
            assert_eq!(nearest.unwrap().class, ObjectClass::Can, "{g:?}");
        }
        // No can hypothesis on any bottle's base seen.
        let k = &sensor.intrinsics;
        let mut bases_seen = 0;
        for a in view
            .annotations
            .iter()
            .filter(|a| a.class == ObjectClass::Bottle)
        {
            let Shape::Bottle(b) = pile.scene.objects[a.object_index].shape else {
                unreachable!()
            };
            let base = a.camera_T_object * Point3::new(0.0, -b.body_length_m / 2.0, 0.0);
            let Some((c, r)) = k.pixel_of(&base) else {
                continue;
            };
            let label = ex.segmentation.labels[(r * k.width + c) as usize];
            let depth_m = f64::from(view.depth.at(c, r));
            if label == crate::grasp::segment::NO_SEGMENT || (depth_m - base.z).abs() > 0.002 {
                continue;
            }
            bases_seen += 1;
            let o = ex.outcomes[label as usize];
            assert!(
                !matches!(o, crate::grasp::RegionOutcome::Grasp(g) if g.class == ObjectClass::Can),
                "{o:?}"
            );
        }
        assert!(bases_seen >= 1);
    }

    /// A small run of the protocol (3 scenes per preset) at Zivid-class noise:
    /// the accuracy targets of issue 7 hold and nothing is misclassified or flipped.
    #[test]
    fn a_small_validation_run_meets_the_accuracy_targets() {
        let sensor = Sensor::zivid().with_width(960);
        let cfg = EstimatorConfig {
            sigma_at_1m_m: sensor.noise.sigma_at_1m_m,
            ..EstimatorConfig::default()
        };
        let r = run(12, 1, &sensor, &cfg, Mixes::RandomShare, |_| {});
        // (report, position mm, rotation deg) targets per class.
        for (c, pos_mm, rot_deg) in [(&r.bottle, 2.0, 0.5), (&r.can, 2.0, 1.5)] {
            assert!(c.runs >= 5, "{c:?}");
            assert!(c.position_error_mm.unwrap().mean <= pos_mm, "{c:?}");
            assert!(c.rotation_error_deg.unwrap().mean <= rot_deg, "{c:?}");
            // No single grasp far off (a flipped bottle is 180°).
            assert!(c.max_rotation_error_deg < 5.0, "{c:?}");
            assert!(c.max_position_error_mm < 10.0, "{c:?}");
            assert_eq!(c.classified_correctly, c.valid, "{c:?}");
            // Below the ≥ 99.9 % target (see BENCHMARKS.md), but a regression floor.
            assert!(c.valid_grasps_pct >= 80.0, "{c:?}");
            assert!(c.runs_with_exposed_object <= c.runs, "{c:?}");
            assert!(c.valid_where_exposed <= c.valid.min(c.runs_with_exposed_object));
            assert!(c.runs_with_exposed_object >= c.runs / 2, "{c:?}");
        }
        let a = &r.any_class;
        assert_eq!(a.scenes, 12, "{a:?}");
        assert!(a.valid <= a.scenes, "{a:?}");
        // Statement 2 asks for > 99 %; on 12 scenes, a regression floor.
        assert!(a.valid_grasps_pct >= 80.0, "{a:?}");
        assert_eq!(a.classified_correctly, a.valid, "{a:?}");
        let table = format_table(&r);
        assert!(table.contains("runs with an exposed can"), "{table}");
        assert!(table.contains("any class, one run per scene"), "{table}");
    }

    /// A flat, fully visible can is exposed; a covered one, one on its
    /// edge and a standing bottle are not.
    #[test]
    fn exposed_objects_are_visible_and_lie_within_the_approach_limits() {
        let up = Vector3::new(0.0, 0.0, -1.0);
        let ann = |class, rot: UnitQuaternion<f64>, visible_fraction| Annotation {
            object_index: 0,
            class,
            camera_T_object: Isometry3::from_parts(Translation3::new(0.0, 0.0, 1.0), rot),
            px_count_all: 100,
            px_count_visib: (100.0 * visible_fraction) as u32,
            px_count_valid: (100.0 * visible_fraction) as u32,
            visible_fraction,
            bbox_obj: [0, 0, 10, 10],
            bbox_visib: [0, 0, 10, 10],
        };
        let about_x =
            |deg: f64| UnitQuaternion::from_axis_angle(&Vector3::x_axis(), deg.to_radians());
        assert!(exposed(&ann(ObjectClass::Can, about_x(0.0), 1.0), &up));
        assert!(exposed(&ann(ObjectClass::Can, about_x(55.0), 0.97), &up));
        assert!(!exposed(&ann(ObjectClass::Can, about_x(0.0), 0.9), &up));
        assert!(!exposed(&ann(ObjectClass::Can, about_x(90.0), 1.0), &up));
        // A bottle's axis is its y: lying (y horizontal) exposed, standing not.
        assert!(exposed(&ann(ObjectClass::Bottle, about_x(0.0), 1.0), &up));
        assert!(!exposed(&ann(ObjectClass::Bottle, about_x(90.0), 1.0), &up));
        assert!((tilt_deg(&ann(ObjectClass::Bottle, about_x(20.0), 1.0), &up) - 20.0).abs() < 1e-9);
        assert!(!exposed(&ann(ObjectClass::Parcel, about_x(0.0), 1.0), &up));
    }

    /// With even odds a pile of 20 seldom holds one class alone; with a
    /// random share it often does.
    #[test]
    fn even_mixes_hold_both_classes_more_often_than_random_shares() {
        use rand::SeedableRng;
        let one_class = |mixes: Mixes| {
            (0..400)
                .filter(|&i| {
                    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(i);
                    let items = crate::scene::draw_objects(&mixes.preset(20), &mut rng);
                    let cans = items.iter().filter(|o| o.0 == ObjectClass::Can).count();
                    items.len() >= 10 && (cans == 0 || cans == items.len())
                })
                .count()
        };
        let (random, even) = (one_class(Mixes::RandomShare), one_class(Mixes::EvenOdds));
        assert!(random >= 20, "{random} {even}");
        assert!(even <= 2, "{random} {even}");
        assert!(random > 10 * even.max(1), "{random} {even}");
        assert_eq!("even".parse::<Mixes>(), Ok(Mixes::EvenOdds));
        assert!("half".parse::<Mixes>().is_err());
    }

    #[test]
    fn mean_std_uses_the_sample_deviation() {
        let m = MeanStd::of(&[1.0, 2.0, 3.0, 4.0]).unwrap();
        assert!((m.mean - 2.5).abs() < 1e-12);
        assert!((m.std - (5.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert_eq!(MeanStd::of(&[]), None);
    }
}
