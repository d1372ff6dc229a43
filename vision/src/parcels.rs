//! Parcel clearing runs (the seed's Table 5.1): a pile of parcels on the
//! table is cleared one suction pick at a time; after each pick the picked
//! parcel is removed and the pile settles again. A pick fails when the cup
//! is not entirely on one flat face of a parcel with nothing on that face; a
//! failed pick disturbs the parcel it touched.

use crate::camera::Intrinsics;
use crate::depth::DepthImage;
use crate::grasp::collision::InvalidReason;
use crate::grasp::parcel::{parcel_grasps, topple_push, ParcelConfig};
use crate::grasp::Grasp;
use crate::scene::objects::{Bin, Shape};
use crate::scene::render::{render, RenderObject, Rendering};
use crate::scene::{draw_objects, drop_pile, look_at, Preset, Sensor};
use nalgebra::{Isometry3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// The seed's scenarios: parcels per pile.
pub const SCENARIO_PARCELS: [usize; 5] = [1, 5, 10, 15, 20];
/// Seed's average attempts per scenario (Table 5.1).
pub const SEED_AVERAGE_ATTEMPTS: [f64; 5] = [1.0, 5.3, 10.4, 16.0, 21.3];
/// Height of the overhead camera above the table, metres. Its view (the
/// Zivid-class 42.6° × 27.4° field of view: 1.28 × 0.80 m at the table)
/// holds the drop area (0.80 × 0.50 m) with a whole parcel (up to 0.20 m)
/// lying over any of its edges and 50 mm to spare on the short side.
pub const CAMERA_HEIGHT_M: f64 = 1.65;
/// A clearing cell's tray (`ballista clear-parcels --tray`): a table top
/// with a 150 mm rim whose inner footprint (0.76 × 0.48 m, the drop area)
/// and rim (15 mm thick) lie inside the overhead camera's view (1.28 ×
/// 0.80 m at the table, 1.16 × 0.73 m at the rim's top). Without it the
/// parcels are dropped on an open table (drop area 0.80 × 0.50 m).
pub const TRAY: Bin = Bin {
    inner_length_m: 0.76,
    inner_width_m: 0.48,
    wall_height_m: 0.15,
    wall_thickness_m: 0.015,
};
/// Cup-circle points that must land on the picked face.
const FOOTPRINT_SAMPLES: usize = 24;
/// Largest deviation of a footprint point from the face plane, metres.
const FOOTPRINT_FLATNESS_M: f64 = 0.0015;
/// Smallest fraction of the grasped face (and of every face within
/// [`UPWARD_FACE_MAX_TILT_DEG`] of up) seen from straight above that counts
/// as "nothing on it".
pub const TOP_VISIBLE_FRACTION: f64 = 0.97;
/// Faces of a picked parcel up to this tilt from up must be free as well as
/// the grasped one: something lying on them rests on the parcel. Steeper
/// sides may have a neighbour leaning on them, degrees.
pub const UPWARD_FACE_MAX_TILT_DEG: f64 = 60.0;
/// Height of the near-orthographic judge camera that decides "nothing on top", metres.
pub const JUDGE_HEIGHT_M: f64 = 30.0;
/// Size of the judge camera's pixels at the table, metres.
pub const JUDGE_PIXEL_M: f64 = 0.002;
/// How much more of the table than the overhead camera's view the judge
/// camera sees (a parcel partly in the robot's view is wholly in the judge's).
pub const JUDGE_VIEW_MARGIN: f64 = 1.3;

/// The ground-truth judge's camera for an overhead camera `k` at
/// [`CAMERA_HEIGHT_M`]: straight above the table at [`JUDGE_HEIGHT_M`],
/// seeing [`JUDGE_VIEW_MARGIN`] times the overhead camera's view of the
/// table in pixels of [`JUDGE_PIXEL_M`].
pub fn judge_camera(k: &Intrinsics) -> (Intrinsics, Isometry3<f64>) {
    let half_width_m = JUDGE_VIEW_MARGIN * CAMERA_HEIGHT_M * f64::from(k.width) / (2.0 * k.fx);
    let half_height_m = JUDGE_VIEW_MARGIN * CAMERA_HEIGHT_M * f64::from(k.height) / (2.0 * k.fy);
    let width = (2.0 * half_width_m / JUDGE_PIXEL_M).ceil() as u32;
    let height = (2.0 * half_height_m / JUDGE_PIXEL_M).ceil() as u32;
    let judge_k =
        Intrinsics::from_hfov(width, height, 2.0 * (half_width_m / JUDGE_HEIGHT_M).atan());
    (judge_k, judge_pose_over(0.0, 0.0))
}

/// The judge camera's pose straight above the table point (`x_m`, `y_m`),
/// [`JUDGE_HEIGHT_M`] up, oriented as [`judge_camera`]'s.
pub fn judge_pose_over(x_m: f64, y_m: f64) -> Isometry3<f64> {
    look_at(
        &Point3::new(x_m, y_m, JUDGE_HEIGHT_M),
        &Point3::new(x_m, y_m, 0.0),
    )
}

/// Most drops of one pile while a parcel comes to rest out of the camera's view.
pub const MAX_DROPS: usize = 10;
/// Grasp candidates (valid ones, best first) asked of parcel mode each step.
const GRASP_CANDIDATES: usize = 4;
/// A grasp this close (horizontally) to one that failed, while the scene
/// there has not changed, is tried only when nothing else is left, metres
/// (about a parcel's half length: another spot on the face a grasp failed
/// on fails for the same reason).
pub const RETRY_RADIUS_M: f64 = 0.12;
/// Radius around a failed grasp in which the robot looks for a change of
/// the scene, metres.
pub const RETRY_CHANGE_RADIUS_M: f64 = 0.05;
/// Radius of the tool tip that pushes parcels over, metres.
pub const PUSH_TOOL_RADIUS_M: f64 = 0.01;
/// Length of the push tool's shaft above its tip, metres.
const PUSH_TOOL_SHAFT_M: f64 = 0.15;
/// Speed of the push tool, metres per second.
const PUSH_SPEED_M_S: f64 = 0.15;
/// Height above the parcel's top at which the push tool starts to come down, metres.
const PUSH_APPROACH_M: f64 = 0.05;

/// Share of the depth pixels around a failed grasp (within [`RETRY_CHANGE_RADIUS_M`])
/// that must have moved by more than [`RETRY_CHANGE_M`] before the robot
/// tries the spot again.
pub const RETRY_CHANGED_FRACTION: f64 = 0.2;
/// Depth change that counts as "moved", metres (at least 4 σ of the
/// sensor's depth noise there).
pub const RETRY_CHANGE_M: f32 = 0.005;

/// A spot the robot remembers: where a grasp failed, or where the tool came
/// down for a push after which nothing moved there.
struct Spot {
    /// Where the cup or the push tool came down, world frame.
    world_p: Point3<f64>,
    /// The depth image seen once the scene had settled after it.
    seen: Vec<f32>,
}

/// What the robot remembers between its actions, each spot until the scene
/// around it has changed ([`changed_fraction`] at least
/// [`RETRY_CHANGED_FRACTION`]): the grasps that failed (it tries elsewhere
/// first), and the pushes after which nothing moved where the tool came down
/// (it does not make them again: the parcel there is wedged, and the same
/// push would only repeat until the robot's actions run out). Until the next
/// successful pick it also keeps where the tool came down for every push.
struct Memory {
    k: Intrinsics,
    camera_T_world: Isometry3<f64>,
    sigma_at_1m_m: f64,
    failed_grasps: Vec<Spot>,
    futile_pushes: Vec<Spot>,
    /// Where the tool came down since the last successful pick, camera frame.
    pushes_since_pick: Vec<Point3<f64>>,
    /// The last action, not yet seen after: a failed grasp's cup position,
    /// or a push's start with the image before it (world frame).
    last_failure: Option<Point3<f64>>,
    last_push: Option<(Point3<f64>, Vec<f32>)>,
}

impl Memory {
    fn new(k: Intrinsics, camera_T_world: Isometry3<f64>, sigma_at_1m_m: f64) -> Self {
        Self {
            k,
            camera_T_world,
            sigma_at_1m_m,
            failed_grasps: Vec::new(),
            futile_pushes: Vec::new(),
            pushes_since_pick: Vec::new(),
            last_failure: None,
            last_push: None,
        }
    }

    /// A new image of the settled scene: spots where it has changed are
    /// forgotten, a failed grasp is remembered with this image, and the last
    /// push too if nothing moved where it came down.
    fn look(&mut self, depth: &DepthImage) {
        let changed = |then: &[f32], world_p: &Point3<f64>| {
            changed_fraction(
                depth,
                then,
                &self.k,
                &(self.camera_T_world * world_p),
                self.sigma_at_1m_m,
            ) >= RETRY_CHANGED_FRACTION
        };
        // A spot outside this camera's view (a wrist camera's pick) cannot
        // be seen to change: it is kept until the next successful pick.
        let in_view =
            |world_p: &Point3<f64>| self.k.pixel_of(&(self.camera_T_world * world_p)).is_some();
        self.failed_grasps
            .retain(|f| !in_view(&f.world_p) || !changed(&f.seen, &f.world_p));
        self.futile_pushes.retain(|f| !changed(&f.seen, &f.world_p));
        if let Some(world_p) = self.last_failure.take() {
            self.failed_grasps.push(Spot {
                world_p,
                seen: depth.data_m.clone(),
            });
        }
        if let Some((world_p, before)) = self.last_push.take() {
            if !changed(&before, &world_p) {
                self.futile_pushes.push(Spot {
                    world_p,
                    seen: depth.data_m.clone(),
                });
            }
        }
    }

    /// A grasp with the cup at `world_p` failed.
    fn grasp_failed(&mut self, world_p: Point3<f64>) {
        self.last_failure = Some(world_p);
    }

    /// A parcel was picked: failed spots outside the view are forgotten.
    fn picked(&mut self) {
        self.pushes_since_pick.clear();
        let (k, camera_T_world) = (self.k, self.camera_T_world);
        self.failed_grasps
            .retain(|f| k.pixel_of(&(camera_T_world * f.world_p)).is_some());
    }

    /// A push is made from `camera_start`, in the scene seen in `before`.
    fn pushed(&mut self, camera_start: Point3<f64>, before: &DepthImage) {
        self.pushes_since_pick.push(camera_start);
        self.last_push = Some((
            self.camera_T_world.inverse() * camera_start,
            before.data_m.clone(),
        ));
    }

    /// Whether a grasp at `world_p` is away from every failed one.
    fn away_from_failures(&self, world_p: &Point3<f64>) -> bool {
        self.failed_grasps
            .iter()
            .all(|f| (world_p - f.world_p).xy().norm() >= RETRY_RADIUS_M)
    }

    /// Where the futile pushes started, camera frame.
    fn futile_pushes(&self) -> Vec<Point3<f64>> {
        self.futile_pushes
            .iter()
            .map(|f| self.camera_T_world * f.world_p)
            .collect()
    }

    /// Where the pushes made since the last pick and the futile ones
    /// started, camera frame.
    fn pushes_made(&self) -> Vec<Point3<f64>> {
        let mut made = self.pushes_since_pick.clone();
        made.extend(self.futile_pushes());
        made
    }
}

/// Share of the pixels within [`RETRY_CHANGE_RADIUS_M`] of `camera_p` (camera frame)
/// whose depth differs between `now` and `then` by more than
/// [`RETRY_CHANGE_M`] or 4 σ of the depth noise (σ = `sigma_at_1m_m` · z²),
/// whichever is larger (a pixel valid in one image only counts as changed);
/// 1 when the point is outside the view.
fn changed_fraction(
    now: &DepthImage,
    then: &[f32],
    k: &Intrinsics,
    camera_p: &Point3<f64>,
    sigma_at_1m_m: f64,
) -> f64 {
    let Some((c0, r0)) = k.pixel_of(camera_p) else {
        return 1.0;
    };
    let step_m = RETRY_CHANGE_M.max((4.0 * sigma_at_1m_m * camera_p.z * camera_p.z) as f32);
    let rp = (RETRY_CHANGE_RADIUS_M * k.fx / camera_p.z.max(0.1)).ceil() as i64;
    let (w, h) = (i64::from(now.width), i64::from(now.height));
    let (mut all, mut moved) = (0usize, 0usize);
    for r in (i64::from(r0) - rp).max(0)..=(i64::from(r0) + rp).min(h - 1) {
        for c in (i64::from(c0) - rp).max(0)..=(i64::from(c0) + rp).min(w - 1) {
            let (dc, dr) = (c - i64::from(c0), r - i64::from(r0));
            if dc * dc + dr * dr > rp * rp {
                continue;
            }
            let i = (r * w + c) as usize;
            let (a, b) = (now.data_m[i], then[i]);
            all += 1;
            if (a > 0.0) != (b > 0.0) || (a - b).abs() > step_m {
                moved += 1;
            }
        }
    }
    if all == 0 {
        1.0
    } else {
        moved as f64 / all as f64
    }
}

/// The camera on the robot's wrist (the seed's cell carries a RealSense
/// D415 on the arm beside the static Zivid). When the overhead view offers
/// neither a grasp nor a push but a parcel runs over the edge of that view,
/// the robot holds this camera straight down over the edge, beyond the
/// parcel, and looks for a suction point there ([`edge_runs`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WristCamera {
    /// The sensor (intrinsics and depth noise).
    pub sensor: Sensor,
    /// Height of its optical centre above the table when it looks, metres.
    pub height_m: f64,
    /// How far beyond the edge of the overhead view it centres its view,
    /// metres.
    pub beyond_edge_m: f64,
}

impl Default for WristCamera {
    /// A D415-class stereo camera in its 640 × 360 depth mode, 0.55 m above
    /// the table (σ ≈ 0.5 mm there; its 0.3 m minimum range still sees the
    /// top of a 0.2 m parcel), its view centred 0.1 m beyond the edge: it
    /// sees 0.70 × 0.39 m, a parcel lying over the edge whole.
    fn default() -> Self {
        Self {
            sensor: Sensor::realsense().with_width(640),
            height_m: 0.55,
            beyond_edge_m: 0.10,
        }
    }
}

/// Width of the band along the image border in which a parcel pixel counts
/// as a parcel running over the edge of the view, pixels.
pub const EDGE_BAND_PX: u32 = 2;
/// Longest break in a run of parcel pixels along the border, pixels.
pub const EDGE_GAP_PX: u32 = 10;
/// Shortest run of parcel pixels along the border that is looked at, pixels.
pub const EDGE_MIN_RUN_PX: u32 = 4;

/// Where parcels run over the edge of a view.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgeRun {
    /// Pixels along the border the run spans.
    pub length_px: u32,
    /// The parcel's surface at the run's middle, world frame.
    pub world_p: Point3<f64>,
    /// Horizontal unit vector out of the view across that edge, world frame.
    pub world_outward: Vector3<f64>,
}

/// Runs of parcel pixels (`min_height_m` above `table`, as parcel mode
/// masks them) within [`EDGE_BAND_PX`] of the border of `depth`: one per
/// stretch of an image edge, broken where no parcel pixel is seen for more
/// than [`EDGE_GAP_PX`], at least [`EDGE_MIN_RUN_PX`] long; longest first.
/// A parcel seen up to the border may go on beyond it. Empty when the two
/// images differ in size.
pub fn edge_runs(
    depth: &DepthImage,
    table: &DepthImage,
    k: &Intrinsics,
    world_T_camera: &Isometry3<f64>,
    min_height_m: f64,
) -> Vec<EdgeRun> {
    let (w, h) = (depth.width, depth.height);
    let band = EDGE_BAND_PX.min(w / 2).min(h / 2);
    let parcel_z = |col: u32, row: u32| {
        let i = (row * w + col) as usize;
        let (z, t) = (depth.data_m[i], table.data_m[i]);
        (z > 0.0 && t > 0.0 && f64::from(t - z) >= min_height_m).then_some(f64::from(z))
    };
    // Each edge: its length, the pixel at (position along it, depth into the
    // image), and the outward direction in the camera frame.
    type At = fn(u32, u32, u32, u32) -> (u32, u32);
    let edges: [(u32, At, Vector3<f64>); 4] = [
        (h, |t, d, _, _| (d, t), -Vector3::x()),
        (h, |t, d, w, _| (w - 1 - d, t), Vector3::x()),
        (w, |t, d, _, _| (t, d), -Vector3::y()),
        (w, |t, d, _, h| (t, h - 1 - d), Vector3::y()),
    ];
    let mut runs = Vec::new();
    let pixels = w as usize * h as usize;
    if (table.width, table.height) != (w, h)
        || depth.data_m.len() != pixels
        || table.data_m.len() != pixels
        || band == 0
    {
        return runs;
    }
    for (len, at, out_camera) in edges {
        let world_outward = {
            let o = world_T_camera.rotation * out_camera;
            Vector3::new(o.x, o.y, 0.0)
        };
        let Some(world_outward) = world_outward.try_normalize(1e-9) else {
            continue;
        };
        // (first, last) positions of parcel pixels along the edge.
        let mut spans: Vec<(u32, u32)> = Vec::new();
        for t in 0..len {
            if !(0..band).any(|d| {
                let (c, r) = at(t, d, w, h);
                parcel_z(c, r).is_some()
            }) {
                continue;
            }
            match spans.last_mut() {
                Some(s) if t - s.1 <= EDGE_GAP_PX + 1 => s.1 = t,
                _ => spans.push((t, t)),
            }
        }
        for (first, last) in spans {
            let length_px = last - first + 1;
            if length_px < EDGE_MIN_RUN_PX {
                continue;
            }
            // The parcel pixel nearest the run's middle.
            let mid = (first + last) / 2;
            let hit = (0..=length_px)
                .flat_map(|o| [mid.saturating_sub(o), (mid + o).min(len - 1)])
                .find_map(|t| {
                    (0..band).find_map(|d| {
                        let (c, r) = at(t, d, w, h);
                        parcel_z(c, r).map(|z| k.deproject_pixel(c, r, z))
                    })
                });
            if let Some(camera_p) = hit {
                runs.push(EdgeRun {
                    length_px,
                    world_p: world_T_camera * camera_p,
                    world_outward,
                });
            }
        }
    }
    runs.sort_by_key(|r| std::cmp::Reverse(r.length_px));
    runs
}

/// What the wrist camera saw where it looked.
struct WristLook {
    /// Its pose.
    world_T_camera: Isometry3<f64>,
    /// The rendering it observed (ground truth of what is under each pixel).
    rendering: Rendering,
    /// Its valid suction points, best first.
    grasps: Vec<Grasp>,
}

impl WristLook {
    /// The attempt at its best suction point, the judge's camera straight
    /// above the wrist camera; `None` without one.
    fn attempt(&self, wrist: &WristCamera) -> Option<Attempt> {
        let c = self.world_T_camera.translation.vector;
        self.grasps.first().map(|g| {
            Attempt::of(
                g,
                &wrist.sensor.intrinsics,
                &self.world_T_camera,
                &self.rendering,
                judge_pose_over(c.x, c.y),
            )
        })
    }
}

/// The wrist camera looks over `run`, beyond the edge of the overhead
/// view: its image of the scene, and parcel mode's valid suction points in
/// it against the table plane seen from there (known from the hand-eye
/// calibration: the empty table rendered from the wrist's pose).
fn wrist_look(
    wrist: &WristCamera,
    run: &EdgeRun,
    tray: Option<&Bin>,
    objects: &[RenderObject<'_>],
    cfg: &ParcelConfig,
    rng: &mut impl Rng,
) -> WristLook {
    let centre = run.world_p + run.world_outward * wrist.beyond_edge_m;
    let world_T_camera = look_at(
        &Point3::new(centre.x, centre.y, wrist.height_m),
        &Point3::new(centre.x, centre.y, 0.0),
    );
    let k = &wrist.sensor.intrinsics;
    let empty = render(k, &world_T_camera, tray, &[]);
    let table = DepthImage {
        width: empty.width,
        height: empty.height,
        data_m: empty.depth_m,
    };
    let rendering = render(k, &world_T_camera, tray, objects);
    let depth = wrist.sensor.observe(&rendering, rng);
    let up_camera = world_T_camera.inverse().rotation * Vector3::z();
    let wrist_cfg = ParcelConfig {
        sigma_at_1m_m: wrist.sensor.noise.sigma_at_1m_m,
        ..*cfg
    };
    let grasps = parcel_grasps(&depth, &table, k, &up_camera, &wrist_cfg, GRASP_CANDIDATES)
        .unwrap_or_default()
        .into_iter()
        .filter(|g| g.valid)
        .collect();
    WristLook {
        world_T_camera,
        rendering,
        grasps,
    }
}

/// A grasp attempt: where the cup goes, and what the judge needs.
#[allow(non_snake_case)] // frame names follow the project convention
struct Attempt {
    /// The cup's centre, world frame.
    world_p: Point3<f64>,
    /// The approach direction, world frame.
    world_z: Vector3<f64>,
    /// Instance id under the suction point in the camera that found it.
    id: u16,
    /// The judge camera's pose (straight above that camera).
    judge_T: Isometry3<f64>,
}

impl Attempt {
    /// The attempt at grasp `g`, found by camera `k` at `world_T_camera` in
    /// the scene it saw as `seen`.
    fn of(
        g: &Grasp,
        k: &Intrinsics,
        world_T_camera: &Isometry3<f64>,
        seen: &Rendering,
        judge_T: Isometry3<f64>,
    ) -> Self {
        let col = (g.pixel[0] as u32).min(k.width - 1);
        let row = (g.pixel[1] as u32).min(k.height - 1);
        Self {
            world_p: world_T_camera * Point3::from(g.camera_T_grasp.translation.vector),
            world_z: world_T_camera.rotation * (g.camera_T_grasp.rotation * Vector3::z()),
            id: seen.instance[(row * k.width + col) as usize],
            judge_T,
        }
    }
}

/// Result of one scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScenarioReport {
    /// Parcels per pile.
    pub parcels: usize,
    /// Runs.
    pub runs: usize,
    /// Mean grasp attempts (the cup lowered onto a parcel) per run.
    pub average_attempts: f64,
    /// Mean topple pushes per run (no grasp attempt: no suction point was found).
    pub average_pushes: f64,
    /// Runs that cleared the table, %.
    pub cleared_pct: f64,
    /// Failed grasp attempts / parcels, % (the seed's (attempts − parcels) /
    /// parcels when every run clears).
    pub additional_grasps_pct: f64,
    /// (Failed grasp attempts + topple pushes) / parcels, %.
    pub additional_actions_pct: f64,
    /// Parcels picked at their first grasp attempt, % of all parcels.
    pub first_attempt_success_pct: f64,
    /// Piles dropped again because a parcel's centre came to rest outside
    /// the camera's view (ground truth): the robot is given a pile it can see.
    pub redropped_piles: usize,
    /// Parcels whose centre lay outside the camera's view after the last of
    /// [`MAX_DROPS`] drops (ground truth, for the report only).
    pub dropped_out_of_view: usize,
    /// Parcels still on the table outside the camera's view when the runs ended.
    pub left_out_of_view: usize,
    /// Parcels still in view when the runs ended (the robot gave up or ran
    /// out of its 3 N + 5 actions).
    pub left_in_view: usize,
    /// Looks of the wrist camera over a parcel running over the edge of the
    /// overhead view ([`WristCamera`]).
    pub wrist_looks: usize,
    /// Grasp attempts at suction points the wrist camera found (included in
    /// the attempts).
    pub wrist_attempts: usize,
    /// Failed grasp attempts by the judge's reason.
    pub failures: FailureCounts,
    /// Successful picks of a parcel with less than [`TOP_VISIBLE_FRACTION`]
    /// of its whole silhouette seen from above, its grasped face and faces
    /// within [`UPWARD_FACE_MAX_TILT_DEG`] of up free: a neighbour leaning
    /// on a steeper side, or hiding one.
    pub picks_side_occluded: usize,
}

/// Failed grasp attempts by [`PickFailure`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct FailureCounts {
    /// [`PickFailure::NoParcel`].
    pub no_parcel: usize,
    /// [`PickFailure::Covered`].
    pub covered: usize,
    /// [`PickFailure::Missed`].
    pub missed: usize,
    /// [`PickFailure::OverEdge`].
    pub over_edge: usize,
    /// [`PickFailure::NotFlat`].
    pub not_flat: usize,
}

impl FailureCounts {
    fn add(&mut self, f: PickFailure) {
        match f {
            PickFailure::NoParcel => self.no_parcel += 1,
            PickFailure::Covered => self.covered += 1,
            PickFailure::Missed => self.missed += 1,
            PickFailure::OverEdge => self.over_edge += 1,
            PickFailure::NotFlat => self.not_flat += 1,
        }
    }

    fn merge(&mut self, o: &Self) {
        self.no_parcel += o.no_parcel;
        self.covered += o.covered;
        self.missed += o.missed;
        self.over_edge += o.over_edge;
        self.not_flat += o.not_flat;
    }

    /// All failed attempts.
    pub fn total(&self) -> usize {
        self.no_parcel + self.covered + self.missed + self.over_edge + self.not_flat
    }
}

/// Whole clearing report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClearingReport {
    /// Per scenario.
    pub scenarios: Vec<ScenarioReport>,
    /// Over all scenarios: failed grasp attempts / parcels, %.
    pub additional_grasps_pct: f64,
    /// Over all scenarios: (failed grasp attempts + topple pushes) / parcels, %.
    pub additional_actions_pct: f64,
    /// Over all scenarios: runs cleared, %.
    pub cleared_pct: f64,
    /// Over all scenarios: parcels picked at their first grasp attempt, %.
    pub first_attempt_success_pct: f64,
    /// Over all scenarios: failed grasp attempts by reason.
    pub failures: FailureCounts,
    /// Over all scenarios: successful picks of a parcel something leans on
    /// ([`ScenarioReport::picks_side_occluded`]).
    pub picks_side_occluded: usize,
    /// Over all scenarios: looks of the wrist camera.
    pub wrist_looks: usize,
    /// Over all scenarios: grasp attempts at suction points the wrist camera found.
    pub wrist_attempts: usize,
}

/// Why the ground-truth judge refused a pick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum PickFailure {
    /// The suction point is on the table, not on a parcel.
    NoParcel,
    /// Something rests on the parcel: less than 97 % of the face the cup is
    /// on, or of another face within 60° of up, seen from straight above.
    Covered,
    /// A ray along the approach through the cup's centre or rim misses the parcel.
    Missed,
    /// Part of the cup's rim lands on another face of the parcel.
    OverEdge,
    /// The rim is off the face plane by more than 1.5 mm.
    NotFlat,
}

/// The ground-truth judge's view of the pile: a rendering of every parcel
/// from a camera straight above ([`judge_camera`]).
#[derive(Debug, Clone, Copy)]
pub struct JudgeView<'a> {
    /// The judge camera's intrinsics.
    pub k: &'a Intrinsics,
    /// Its pose.
    pub world_T_camera: &'a Isometry3<f64>,
    /// What it sees: instance ids, and each parcel's pixels without occlusion.
    pub rendering: &'a Rendering,
}

impl JudgeView<'_> {
    /// Share of the flat face with outward normal `face_normal` (object
    /// frame, as [`Shape::ray_hit`] reports it: a cuboid's ±axes) of object
    /// `index` that the judge camera sees: of the pixels where, alone, the
    /// object shows that face, those where it is not hidden by another.
    /// `None` when the camera does not see the face at all.
    pub fn face_visible_fraction(
        &self,
        index: usize,
        shape: &Shape,
        world_T_object: &Isometry3<f64>,
        face_normal: &Vector3<f64>,
    ) -> Option<f64> {
        self.face_visibility(index, shape, world_T_object)
            .into_iter()
            .find(|(n, _)| (n - face_normal).norm() < 1e-9)
            .map(|(_, f)| f)
    }

    /// Every face of object `index` the judge camera sees, one pass over
    /// its pixels: (outward normal, object frame; share of the face seen,
    /// as [`Self::face_visible_fraction`]).
    fn face_visibility(
        &self,
        index: usize,
        shape: &Shape,
        world_T_object: &Isometry3<f64>,
    ) -> Vec<(Vector3<f64>, f64)> {
        let Some(mask) = self.rendering.full_masks.get(index) else {
            return Vec::new();
        };
        let object_T_camera = world_T_object.inverse() * self.world_T_camera;
        let origin = Point3::from(object_T_camera.translation.vector);
        let w = self.rendering.width;
        let id = index as u16 + 1;
        // Per face seen: normal, pixels showing it alone, of those not hidden.
        let mut faces: Vec<(Vector3<f64>, usize, usize)> = Vec::new();
        for &p in mask {
            let d = object_T_camera.rotation * self.k.ray(p % w, p / w);
            let Some(hit) = shape.ray_hit(&origin, &d) else {
                continue;
            };
            let seen = usize::from(self.rendering.instance[p as usize] == id);
            match faces.iter_mut().find(|f| (f.0 - hit.normal).norm() < 1e-9) {
                Some(f) => {
                    f.1 += 1;
                    f.2 += seen;
                }
                None => faces.push((hit.normal, 1, seen)),
            }
        }
        faces
            .into_iter()
            .map(|(n, on_face, seen)| (n, seen as f64 / on_face as f64))
            .collect()
    }
}

/// Judges a pick on the ground truth: the index (into `objects`) of the
/// parcel picked, or why the pick fails. `instance_at_pixel` is the id
/// (index + 1, 0 = table) the robot's camera sees at the suction point.
/// The face under the cup, and every other face within
/// [`UPWARD_FACE_MAX_TILT_DEG`] of up that the judge sees, must be free
/// ([`TOP_VISIBLE_FRACTION`]): nothing lies on the parcel. A neighbour
/// leaning on a steeper side does not hold it down. A centre ray that
/// misses the parcel is `Missed` before anything else is judged.
pub fn judge_pick(
    objects: &[(usize, Shape, Isometry3<f64>)],
    instance_at_pixel: u16,
    judge: &JudgeView<'_>,
    world_p: &Point3<f64>,
    world_approach: &Vector3<f64>,
    cup_radius_m: f64,
) -> Result<usize, PickFailure> {
    if instance_at_pixel == 0 {
        return Err(PickFailure::NoParcel);
    }
    let idx = instance_at_pixel as usize - 1;
    let (_, shape, world_T_object) = &objects[idx];
    let object_T_world = world_T_object.inverse();
    let d = object_T_world.rotation * world_approach;
    let (u, v) = crate::grasp::fit::orthonormal_pair(&d);
    let p = object_T_world.transform_point(world_p);
    let standoff = 0.05;
    let centre = shape
        .ray_hit(&(p - d * standoff), &d)
        .ok_or(PickFailure::Missed)?;
    // The grasped face, and every flat face within the tilt limit of up.
    let min_up = UPWARD_FACE_MAX_TILT_DEG.to_radians().cos();
    let faces = judge.face_visibility(idx, shape, world_T_object);
    let is_grasped = |n: &Vector3<f64>| (n - centre.normal).norm() < 1e-9;
    let grasped_free = faces
        .iter()
        .any(|(n, f)| is_grasped(n) && *f >= TOP_VISIBLE_FRACTION);
    let upward_covered = matches!(shape, Shape::Cuboid { .. })
        && faces
            .iter()
            .any(|(n, f)| (world_T_object.rotation * n).z >= min_up && *f < TOP_VISIBLE_FRACTION);
    if !grasped_free || upward_covered {
        return Err(PickFailure::Covered);
    }
    for i in 0..FOOTPRINT_SAMPLES {
        let a = std::f64::consts::TAU * i as f64 / FOOTPRINT_SAMPLES as f64;
        let q = p + (u * a.cos() + v * a.sin()) * cup_radius_m;
        let hit = shape
            .ray_hit(&(q - d * standoff), &d)
            .ok_or(PickFailure::Missed)?;
        if (hit.normal - centre.normal).norm() > 1e-9 {
            return Err(PickFailure::OverEdge);
        }
        if (hit.t - centre.t).abs() > FOOTPRINT_FLATNESS_M {
            return Err(PickFailure::NotFlat);
        }
    }
    Ok(idx)
}

/// The clearing cell: what the robot sees with, how it picks, and where
/// the parcels lie.
#[derive(Debug, Clone, Copy)]
pub struct Cell<'a> {
    /// The overhead camera, [`CAMERA_HEIGHT_M`] above the table.
    pub sensor: &'a Sensor,
    /// Parcel mode's parameters for it.
    pub cfg: &'a ParcelConfig,
    /// A tray with a rim ([`TRAY`]), or `None` for the open table.
    pub tray: Option<&'a Bin>,
    /// The wrist camera, or `None` to clear with the overhead camera alone.
    pub wrist: Option<&'a WristCamera>,
}

/// Runs `runs` clearing runs for each count in `scenarios` in `cell`, on
/// the open table or in its tray (its rim a static collider, rendered in
/// depth and in the table calibration). A pile with a parcel that came to rest outside
/// the camera's view is dropped again (up to [`MAX_DROPS`] times; the report
/// counts these piles).
///
/// Each step the robot sees one depth image. With a valid suction point it
/// makes a grasp attempt, which the ground truth judges ([`judge_pick`]); a
/// failed attempt disturbs the parcel under the cup. Without one it plans a
/// [`topple_push`] from the depth image and the tool pushes in the
/// simulation. The robot remembers where its grasps failed (as a vacuum
/// sensor would tell it) together with the depth image it saw next, until
/// [`RETRY_CHANGED_FRACTION`] of the pixels within [`RETRY_CHANGE_RADIUS_M`]
/// have moved (a parcel on top taken off or pushed away): while it does, a
/// grasp within [`RETRY_RADIUS_M`] of a failed one gives way to other grasps
/// and then to a push. Until its next successful pick it also remembers
/// where its tool came down, and a push is planned from a new place first.
/// The same again only when nothing else is left. With neither a grasp
/// nor a push, the wrist camera looks beyond the edge of the view where a
/// parcel runs over it ([`edge_runs`]). A run ends when the robot sees no
/// parcel, finds nothing to grasp or push, or has used 3 N + 5 actions; it
/// counts as cleared only when no parcel is left on the table, in view or
/// not.
pub fn run(
    scenarios: &[usize],
    runs: usize,
    seed: u64,
    cell: &Cell<'_>,
    mut progress: impl FnMut(),
) -> ClearingReport {
    let Cell {
        sensor,
        cfg,
        tray,
        wrist,
    } = *cell;
    let k = sensor.intrinsics;
    let world_T_camera = look_at(&Point3::new(0.0, 0.0, CAMERA_HEIGHT_M), &Point3::origin());
    let camera_T_world = world_T_camera.inverse();
    let up_camera = camera_T_world.rotation * Vector3::z();
    // Ground truth only: a camera so far above that it sees the table almost
    // orthographically, so a neighbour's side never hides a parcel's top.
    let (judge_k, judge_T) = judge_camera(&k);
    let mut reports = Vec::new();
    let (mut all_attempts, mut all_pushes, mut all_parcels, mut all_picked) =
        (0usize, 0usize, 0usize, 0usize);
    let (mut all_first, mut all_cleared, mut all_runs) = (0usize, 0usize, 0usize);
    let mut all_failures = FailureCounts::default();
    let mut all_side_occluded = 0usize;
    let (mut all_looks, mut all_wrist_attempts) = (0usize, 0usize);
    for (si, &n) in scenarios.iter().enumerate() {
        let (mut attempts_sum, mut pushes_sum, mut picked_sum) = (0usize, 0usize, 0usize);
        let (mut cleared, mut first_ok) = (0usize, 0usize);
        let (mut out_of_view, mut in_view, mut dropped_out) = (0usize, 0usize, 0usize);
        let mut redropped = 0usize;
        let mut side_occluded = 0usize;
        let (mut looks, mut wrist_attempts) = (0usize, 0usize);
        let mut failures = FailureCounts::default();
        for run_i in 0..runs {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream((si * 1000 + run_i) as u64);
            let items = draw_objects(&Preset::Parcels { count: n }, &mut rng);
            let in_camera_view = |pile: &crate::scene::physics::PhysicsPile, i: usize| {
                let c = camera_T_world
                    * Point3::from(pile.pose(i).expect("on the table").translation.vector);
                k.pixel_of(&c).is_some()
            };
            // The pile the robot is to clear lies in its camera's view: one
            // whose parcel bounced out of it is dropped again, as an
            // operator would, up to MAX_DROPS times.
            let mut drops = 1;
            let mut pile = loop {
                let (pile, _, _) = drop_pile(tray, &items, &mut rng);
                if drops == MAX_DROPS || (0..items.len()).all(|i| in_camera_view(&pile, i)) {
                    break pile;
                }
                drops += 1;
            };
            redropped += usize::from(drops > 1);
            // Calibration: the empty table (the tray's rim included).
            let table = sensor.observe(&render(&k, &world_T_camera, tray, &[]), &mut rng);
            let mut remaining: Vec<usize> = (0..items.len()).collect();
            dropped_out += remaining
                .iter()
                .filter(|&&i| !in_camera_view(&pile, i))
                .count();
            let (mut attempts, mut pushes) = (0usize, 0usize);
            let mut failed_on: Vec<bool> = vec![false; items.len()];
            let mut memory = Memory::new(k, camera_T_world, cfg.sigma_at_1m_m);
            let max_actions = 3 * n + 5;
            while !remaining.is_empty() && attempts + pushes < max_actions {
                let objects: Vec<(usize, Shape, nalgebra::Isometry3<f64>)> = remaining
                    .iter()
                    .map(|&i| (i, items[i].1, pile.pose(i).expect("not removed")))
                    .collect();
                let robjs: Vec<RenderObject<'_>> = objects
                    .iter()
                    .map(|(_, s, p)| RenderObject {
                        shape: s,
                        world_T_object: *p,
                    })
                    .collect();
                let r = render(&k, &world_T_camera, tray, &robjs);
                let depth = sensor.observe(&r, &mut rng);
                memory.look(&depth);
                let grasps = parcel_grasps(&depth, &table, &k, &up_camera, cfg, GRASP_CANDIDATES)
                    .unwrap_or_default();
                let world_of =
                    |g: &Grasp| world_T_camera * Point3::from(g.camera_T_grasp.translation.vector);
                // The vacuum sensor tells the robot a grasp failed: it tries
                // elsewhere before it tries the same spot again.
                let away_from_failures = |g: &&Grasp| memory.away_from_failures(&world_of(g));
                let fresh = grasps.iter().filter(|g| g.valid).find(away_from_failures);
                let push = if fresh.is_none() {
                    // A push that was made since the last pick did not help:
                    // another one first, the same again only when none is
                    // left, and never one after which nothing moved.
                    let plan = |avoid: &[Point3<f64>]| {
                        topple_push(
                            &depth,
                            &table,
                            &k,
                            &up_camera,
                            cfg,
                            PUSH_TOOL_RADIUS_M,
                            avoid,
                        )
                        .ok()
                        .flatten()
                    };
                    plan(&memory.pushes_made()).or_else(|| plan(&memory.futile_pushes()))
                } else {
                    None
                };
                // Nothing else left: the same grasp again, or a face that
                // looks covered (the parcel on it may come along, or the
                // vacuum sensor tells).
                let covered = grasps
                    .iter()
                    .filter(|g| g.reason == Some(InvalidReason::Covered));
                let last_resort = || {
                    grasps.first().filter(|g| g.valid).or_else(|| {
                        covered
                            .clone()
                            .find(away_from_failures)
                            .or_else(|| covered.clone().next())
                    })
                };
                let chosen = fresh.or_else(|| push.is_none().then(last_resort).flatten());
                // Neither a grasp nor a push in the overhead view, but a
                // parcel runs over its edge: the wrist camera looks there.
                let look = match (chosen, &push, wrist) {
                    (None, None, Some(wrist)) => {
                        edge_runs(&depth, &table, &k, &world_T_camera, cfg.min_height_m)
                            .iter()
                            .find_map(|edge| {
                                looks += 1;
                                let mut look = wrist_look(wrist, edge, tray, &robjs, cfg, &mut rng);
                                let world_T = look.world_T_camera;
                                look.grasps.retain(|g| {
                                    memory.away_from_failures(
                                        &(world_T
                                            * Point3::from(g.camera_T_grasp.translation.vector)),
                                    )
                                });
                                (!look.grasps.is_empty()).then_some((wrist, look))
                            })
                    }
                    _ => None,
                };
                let attempt = match (chosen, &look) {
                    (Some(g), _) => Some(Attempt::of(g, &k, &world_T_camera, &r, judge_T)),
                    (None, Some((wrist, l))) => l.attempt(wrist),
                    _ => None,
                };
                if let Some(Attempt {
                    world_p,
                    world_z,
                    id,
                    judge_T: judge_T_here,
                }) = attempt
                {
                    attempts += 1;
                    wrist_attempts += usize::from(chosen.is_none());
                    let judged = render(&judge_k, &judge_T_here, tray, &robjs);
                    let judge = JudgeView {
                        k: &judge_k,
                        world_T_camera: &judge_T_here,
                        rendering: &judged,
                    };
                    match judge_pick(&objects, id, &judge, &world_p, &world_z, cfg.cup_radius_m) {
                        Ok(local) => {
                            side_occluded += usize::from(
                                judged.visible_fractions()[local] < TOP_VISIBLE_FRACTION,
                            );
                            let index = objects[local].0;
                            if !failed_on[index] {
                                first_ok += 1;
                            }
                            pile.remove(index);
                            remaining.retain(|i| *i != index);
                            memory.picked();
                        }
                        Err(why) => {
                            failures.add(why);
                            memory.grasp_failed(world_p);
                            // The cup pressing on a parcel it cannot hold disturbs it.
                            if id > 0 {
                                let touched = objects[id as usize - 1].0;
                                failed_on[touched] = true;
                                let a = rng.random_range(0.0..std::f64::consts::TAU);
                                pile.nudge(
                                    touched,
                                    Vector3::new(0.3 * a.cos(), 0.3 * a.sin(), 0.5),
                                );
                            }
                        }
                    }
                } else if let Some(push) = push {
                    pushes += 1;
                    memory.pushed(push.start, &depth);
                    let contact = world_T_camera * push.start;
                    let dir = world_T_camera.rotation * push.direction;
                    let above = contact
                        + Vector3::z() * (push.top_height_m - contact.z + PUSH_APPROACH_M).max(0.0);
                    let end = contact + dir * push.travel_m;
                    pile.push_with_tool(
                        &[above, contact, end, end + Vector3::z() * PUSH_APPROACH_M],
                        PUSH_TOOL_RADIUS_M,
                        PUSH_TOOL_SHAFT_M,
                        PUSH_SPEED_M_S,
                    );
                } else {
                    // The robot sees no parcel, or none it can grasp or push.
                    break;
                }
                pile.settle(10);
            }
            attempts_sum += attempts;
            pushes_sum += pushes;
            picked_sum += n - remaining.len();
            if remaining.is_empty() {
                cleared += 1;
            }
            for &i in &remaining {
                if in_camera_view(&pile, i) {
                    in_view += 1;
                } else {
                    out_of_view += 1;
                }
            }
            progress();
        }
        let parcels_total = n * runs;
        all_attempts += attempts_sum;
        all_pushes += pushes_sum;
        all_parcels += parcels_total;
        all_picked += picked_sum;
        all_first += first_ok;
        all_cleared += cleared;
        all_runs += runs;
        all_failures.merge(&failures);
        all_side_occluded += side_occluded;
        let failed = attempts_sum - picked_sum;
        reports.push(ScenarioReport {
            parcels: n,
            runs,
            average_attempts: attempts_sum as f64 / runs as f64,
            average_pushes: pushes_sum as f64 / runs as f64,
            cleared_pct: 100.0 * cleared as f64 / runs as f64,
            additional_grasps_pct: 100.0 * failed as f64 / parcels_total as f64,
            additional_actions_pct: 100.0 * (failed + pushes_sum) as f64 / parcels_total as f64,
            first_attempt_success_pct: 100.0 * first_ok as f64 / parcels_total as f64,
            redropped_piles: redropped,
            picks_side_occluded: side_occluded,
            dropped_out_of_view: dropped_out,
            left_out_of_view: out_of_view,
            left_in_view: in_view,
            wrist_looks: looks,
            wrist_attempts,
            failures,
        });
        all_looks += looks;
        all_wrist_attempts += wrist_attempts;
    }
    let all_failed = all_attempts - all_picked;
    let per = |x: usize| 100.0 * x as f64 / all_parcels.max(1) as f64;
    ClearingReport {
        scenarios: reports,
        additional_grasps_pct: per(all_failed),
        additional_actions_pct: per(all_failed + all_pushes),
        cleared_pct: 100.0 * all_cleared as f64 / all_runs.max(1) as f64,
        first_attempt_success_pct: per(all_first),
        failures: all_failures,
        picks_side_occluded: all_side_occluded,
        wrist_looks: all_looks,
        wrist_attempts: all_wrist_attempts,
    }
}

/// The report as a Table 5.1-style text table.
pub fn format_table(r: &ClearingReport) -> String {
    let mut s = format!(
        "{:>8} {:>5} {:>13} {:>13} {:>11} {:>10} {:>13} {:>10} {:>12} {:>12} {:>13}\n",
        "parcels",
        "runs",
        "avg attempts",
        "seed Tab 5.1",
        "avg pushes",
        "cleared %",
        "additional %",
        "actions %",
        "first-try %",
        "left in/out",
        "redrops/out"
    );
    for sc in &r.scenarios {
        let seed = SCENARIO_PARCELS
            .iter()
            .position(|n| *n == sc.parcels)
            .map(|i| format!("{:.1}", SEED_AVERAGE_ATTEMPTS[i]))
            .unwrap_or_else(|| "-".into());
        s.push_str(&format!(
            "{:>8} {:>5} {:>13.2} {:>13} {:>11.2} {:>10.1} {:>13.2} {:>10.2} {:>12.1} {:>12} {:>13}\n",
            sc.parcels,
            sc.runs,
            sc.average_attempts,
            seed,
            sc.average_pushes,
            sc.cleared_pct,
            sc.additional_grasps_pct,
            sc.additional_actions_pct,
            sc.first_attempt_success_pct,
            format!("{}/{}", sc.left_in_view, sc.left_out_of_view),
            format!("{}/{}", sc.redropped_piles, sc.dropped_out_of_view)
        ));
    }
    s.push_str(&format!(
        "overall: {:.2} % additional grasps (seed 4.37 %), {:.2} % additional actions (grasps + pushes), {:.1} % cleared (seed 100 %), {:.1} % first-attempt (seed 94.1 %)\n",
        r.additional_grasps_pct, r.additional_actions_pct, r.cleared_pct, r.first_attempt_success_pct
    ));
    let f = &r.failures;
    s.push_str(&format!(
        "failed grasp attempts: {} (covered {}, over an edge {}, not flat {}, ray missed {}, on the table {})\n",
        f.total(),
        f.covered,
        f.over_edge,
        f.not_flat,
        f.missed,
        f.no_parcel
    ));
    s.push_str(&format!(
        "picks of a parcel something leans on (its faces within {UPWARD_FACE_MAX_TILT_DEG:.0}° of up free): {}\n",
        r.picks_side_occluded
    ));
    s.push_str(&format!(
        "wrist camera: {} looks over the edge of the view, {} grasp attempts from them\n",
        r.wrist_looks, r.wrist_attempts
    ));
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::VisionError;
    use crate::grasp::parcel::{TopplePush, AVOID_RADIUS_M};
    use nalgebra::{Translation3, UnitQuaternion};

    #[test]
    fn the_judge_sees_all_of_the_table_the_overhead_camera_sees() {
        for width in [320, 960, 1280] {
            let k = Sensor::zivid().with_width(width).intrinsics;
            let world_T_camera =
                look_at(&Point3::new(0.0, 0.0, CAMERA_HEIGHT_M), &Point3::origin());
            let (judge_k, judge_T) = judge_camera(&k);
            let judge_T_world = judge_T.inverse();
            for (c, r) in [
                (0, 0),
                (k.width - 1, 0),
                (0, k.height - 1),
                (k.width - 1, k.height - 1),
            ] {
                // The image corner's ray meets the table (z = 0) ...
                let ray = world_T_camera.rotation * k.deproject_pixel(c, r, 1.0).coords;
                let origin = world_T_camera * Point3::origin();
                let on_table = origin + ray * (-origin.z / ray.z);
                // ... well inside the judge's image, and so does a parcel's
                // half length (0.1 m) beyond it.
                let beyond = on_table + on_table.coords.normalize() * 0.1;
                for p in [on_table, beyond] {
                    assert!(
                        judge_k.pixel_of(&(judge_T_world * p)).is_some(),
                        "{width}: {p}"
                    );
                }
            }
        }
    }

    /// A thin parcel lying over the edge of the overhead view, one corner
    /// of its top in it (seed 15's last parcel): the overhead camera finds
    /// no suction point, the run of parcel pixels along the image edge
    /// points out of the view, and the wrist camera held over it finds one
    /// that the judge lets through. A parcel wholly in view runs over no
    /// edge.
    #[test]
    fn a_parcel_over_the_edge_of_the_view_is_picked_through_the_wrist_camera() {
        let sensor = Sensor::zivid().with_width(960);
        let k = sensor.intrinsics;
        let cfg = ParcelConfig {
            sigma_at_1m_m: sensor.noise.sigma_at_1m_m,
            ..ParcelConfig::default()
        };
        let world_T_camera = look_at(&Point3::new(0.0, 0.0, CAMERA_HEIGHT_M), &Point3::origin());
        let up_camera = world_T_camera.inverse().rotation * Vector3::z();
        let edge_x_m = CAMERA_HEIGHT_M * f64::from(k.width) / (2.0 * k.fx);
        let h = [0.075, 0.0525, 0.011];
        let shape = Shape::Cuboid { half_extents_m: h };
        let mut rng = ChaCha8Rng::seed_from_u64(15);
        let table = sensor.observe(&render(&k, &world_T_camera, None, &[]), &mut rng);
        let seen = |pose: Isometry3<f64>, rng: &mut ChaCha8Rng| {
            let robjs = [RenderObject {
                shape: &shape,
                world_T_object: pose,
            }];
            sensor.observe(&render(&k, &world_T_camera, None, &robjs), rng)
        };
        // Wholly in view: no run over an edge.
        let inside = Isometry3::translation(0.2, 0.1, h[2]);
        let depth = seen(inside, &mut rng);
        assert!(edge_runs(&depth, &table, &k, &world_T_camera, cfg.min_height_m).is_empty());
        // Its centre 65 mm beyond the +x edge, turned 30°: a corner in view.
        let over = Isometry3::from_parts(
            Translation3::new(edge_x_m + 0.065, 0.15, h[2]),
            UnitQuaternion::from_euler_angles(0.0, 0.0, 30f64.to_radians()),
        );
        let depth = seen(over, &mut rng);
        let overhead =
            parcel_grasps(&depth, &table, &k, &up_camera, &cfg, GRASP_CANDIDATES).unwrap();
        assert!(overhead.iter().all(|g| !g.valid), "{overhead:?}");
        let runs = edge_runs(&depth, &table, &k, &world_T_camera, cfg.min_height_m);
        assert_eq!(runs.len(), 1, "{runs:?}");
        assert!(
            (runs[0].world_outward - Vector3::x()).norm() < 1e-9,
            "{runs:?}"
        );
        assert!((runs[0].world_p.x - edge_x_m).abs() < 0.01, "{runs:?}");
        assert!((runs[0].world_p.z - 2.0 * h[2]).abs() < 0.002, "{runs:?}");
        let wrist = WristCamera::default();
        let objects = [(0usize, shape, over)];
        let robjs = [RenderObject {
            shape: &shape,
            world_T_object: over,
        }];
        let look = wrist_look(&wrist, &runs[0], None, &robjs, &cfg, &mut rng);
        let g = look
            .grasps
            .first()
            .expect("the wrist camera finds a suction point");
        let a = look.attempt(&wrist).expect("an attempt");
        assert_eq!(
            a.world_p,
            look.world_T_camera * Point3::from(g.camera_T_grasp.translation.vector)
        );
        assert_eq!(a.id, 1);
        // On the parcel's top, well inside it.
        let local = over.inverse() * a.world_p;
        assert!(
            local.x.abs() < h[0] - 0.015 && local.y.abs() < h[1] - 0.015,
            "{local}"
        );
        assert!((local.z - h[2]).abs() < 0.002, "{local}");
        let (judge_k, _) = judge_camera(&k);
        let judged = render(&judge_k, &a.judge_T, None, &robjs);
        let judge = JudgeView {
            k: &judge_k,
            world_T_camera: &a.judge_T,
            rendering: &judged,
        };
        assert_eq!(
            judge_pick(
                &objects,
                a.id,
                &judge,
                &a.world_p,
                &a.world_z,
                cfg.cup_radius_m
            ),
            Ok(0)
        );
    }

    /// Seed 15's first 20-parcel run: a pick leaves the last parcel lying
    /// over the edge of the view, one corner in it. The robot looks with the
    /// wrist camera, picks it from there, and the run clears.
    #[test]
    fn the_wrist_camera_clears_a_parcel_left_over_the_edge_of_the_view() {
        let sensor = Sensor::zivid().with_width(960);
        let cfg = ParcelConfig {
            sigma_at_1m_m: sensor.noise.sigma_at_1m_m,
            ..ParcelConfig::default()
        };
        let wrist = WristCamera::default();
        let cell = Cell {
            sensor: &sensor,
            cfg: &cfg,
            tray: None,
            wrist: Some(&wrist),
        };
        let r = run(&SCENARIO_PARCELS, 1, 15, &cell, || ());
        let last = r.scenarios.last().unwrap();
        assert_eq!(last.parcels, 20);
        assert_eq!((last.wrist_looks, last.wrist_attempts), (1, 1), "{last:?}");
        assert_eq!(last.cleared_pct, 100.0, "{last:?}");
        assert_eq!((r.wrist_looks, r.wrist_attempts), (1, 1));
        assert_eq!(r.cleared_pct, 100.0, "{r:?}");
    }

    /// Short clearing runs: every pile is cleared and most picks succeed first time.
    #[test]
    fn small_piles_are_cleared() {
        let sensor = Sensor::zivid().with_width(960);
        let cfg = ParcelConfig {
            sigma_at_1m_m: sensor.noise.sigma_at_1m_m,
            ..ParcelConfig::default()
        };
        let mut runs = 0;
        let cell = Cell {
            sensor: &sensor,
            cfg: &cfg,
            tray: None,
            wrist: None,
        };
        let r = run(&[1, 5], 2, 1, &cell, || runs += 1);
        assert_eq!(runs, 4);
        assert_eq!(r.scenarios.len(), 2);
        assert_eq!(r.cleared_pct, 100.0, "{r:?}");
        assert!(r.first_attempt_success_pct >= 80.0, "{r:?}");
        assert!(r.additional_grasps_pct <= 25.0, "{r:?}");
        for sc in &r.scenarios {
            assert!(sc.average_attempts >= sc.parcels as f64, "{sc:?}");
        }
    }

    /// The scene around a failed grasp counts as changed only when enough
    /// of it moved: a few noisy pixels do not free the spot, a parcel taken
    /// off the top does, and a spot outside the view is always free.
    #[test]
    fn a_failed_spot_is_retried_once_the_scene_around_it_has_changed() {
        let k = crate::camera::Intrinsics::from_hfov(320, 200, 42.6f64.to_radians());
        let then = vec![1.2f32; (k.width * k.height) as usize];
        let image = |data_m: Vec<f32>| DepthImage {
            width: k.width,
            height: k.height,
            data_m,
        };
        let centre = Point3::new(0.0, 0.0, 1.2);
        assert_eq!(
            changed_fraction(&image(then.clone()), &then, &k, &centre, 0.0),
            0.0
        );
        // Ten noisy pixels 6 mm off.
        let mut noisy = then.clone();
        let (c0, r0) = k.pixel_of(&centre).unwrap();
        for i in 0..10 {
            noisy[((r0 + i % 3) * k.width + c0 + i) as usize] += 0.006;
        }
        let f = changed_fraction(&image(noisy), &then, &k, &centre, 0.0);
        assert!(f > 0.0 && f < RETRY_CHANGED_FRACTION, "{f}");
        // A 40 mm parcel over the spot lifted away: the depth there grows.
        let mut lifted = then.clone();
        let rp = (RETRY_CHANGE_RADIUS_M * k.fx / 1.2) as i64;
        for r in 0..k.height {
            for c in 0..k.width {
                let (dc, dr) = (i64::from(c) - i64::from(c0), i64::from(r) - i64::from(r0));
                if dc.abs() <= rp / 2 && dr.abs() <= rp {
                    lifted[(r * k.width + c) as usize] += 0.04;
                }
            }
        }
        let f = changed_fraction(&image(lifted), &then, &k, &centre, 0.0);
        assert!(f >= RETRY_CHANGED_FRACTION, "{f}");
        // Missing depth where there was some counts as a change too.
        let f = changed_fraction(&image(vec![0.0; then.len()]), &then, &k, &centre, 0.0);
        assert_eq!(f, 1.0);
        // An 8 mm shift everywhere: a change for a Zivid-class sensor, noise
        // for one whose σ is 2 mm at 1 m (4 σ = 11.5 mm at 1.2 m).
        let shifted: Vec<f32> = then.iter().map(|z| z + 0.008).collect();
        assert_eq!(
            changed_fraction(&image(shifted.clone()), &then, &k, &centre, 60e-6),
            1.0
        );
        assert_eq!(
            changed_fraction(&image(shifted), &then, &k, &centre, 0.002),
            0.0
        );
        let outside = Point3::new(2.0, 0.0, 1.2);
        assert_eq!(
            changed_fraction(&image(then.clone()), &then, &k, &outside, 0.0),
            1.0
        );
    }

    /// The tool pushes a parcel fast towards the tray's rim: the rim stops it.
    #[test]
    fn a_parcel_pushed_towards_the_rim_stays_in_the_tray() {
        let mut pile = crate::scene::physics::PhysicsPile::new(Some(&TRAY));
        let h = [0.05, 0.04, 0.03];
        let x0 = TRAY.inner_length_m / 2.0 - 0.10;
        let i = pile.add(
            &Shape::Cuboid { half_extents_m: h },
            &Isometry3::translation(x0, 0.0, h[2] + 0.001),
        );
        pile.settle(10);
        let start = Point3::new(x0 - h[0] - 0.02, 0.0, 0.02);
        // The tool stops where the parcel's far side would be 5 mm short of
        // the rim; the parcel slides on into it.
        let end = Point3::new(
            TRAY.inner_length_m / 2.0 - 0.005 - 2.0 * h[0] - PUSH_TOOL_RADIUS_M,
            0.0,
            0.02,
        );
        pile.push_with_tool(
            &[
                start + Vector3::z() * 0.1,
                start,
                end,
                end + Vector3::z() * 0.1,
            ],
            PUSH_TOOL_RADIUS_M,
            PUSH_TOOL_SHAFT_M,
            2.0 * PUSH_SPEED_M_S,
        );
        pile.settle(10);
        let p = pile.pose(i).unwrap().translation.vector;
        assert!(p.x > x0 + 0.02, "the tool pushed it: {p}");
        assert!(
            p.x + h[0] <= TRAY.inner_length_m / 2.0 + 0.003 && p.z < h[2] + 0.01,
            "it stays on the tray floor against the rim: {p}"
        );
    }

    /// The clearing cell over the tray as [`run`] sets it up: its overhead
    /// camera, parcel mode's configuration and the calibration image.
    struct TrayCell {
        sensor: Sensor,
        cfg: ParcelConfig,
        world_T_camera: Isometry3<f64>,
        up: Vector3<f64>,
        rng: ChaCha8Rng,
        table: DepthImage,
    }

    impl TrayCell {
        fn new(seed: u64) -> Self {
            let sensor = Sensor::zivid().with_width(960);
            let world_T_camera =
                look_at(&Point3::new(0.0, 0.0, CAMERA_HEIGHT_M), &Point3::origin());
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let table = sensor.observe(
                &render(&sensor.intrinsics, &world_T_camera, Some(&TRAY), &[]),
                &mut rng,
            );
            Self {
                cfg: ParcelConfig {
                    sigma_at_1m_m: sensor.noise.sigma_at_1m_m,
                    ..ParcelConfig::default()
                },
                up: world_T_camera.inverse().rotation * Vector3::z(),
                sensor,
                world_T_camera,
                rng,
                table,
            }
        }

        /// What the camera sees of `objects` in the tray.
        fn image(&mut self, objects: &[RenderObject<'_>]) -> DepthImage {
            let r = render(
                &self.sensor.intrinsics,
                &self.world_T_camera,
                Some(&TRAY),
                objects,
            );
            self.sensor.observe(&r, &mut self.rng)
        }

        /// Parcel mode's 4 best grasps in `depth`.
        fn grasps(&self, depth: &DepthImage) -> Result<Vec<Grasp>, VisionError> {
            let k = &self.sensor.intrinsics;
            parcel_grasps(depth, &self.table, k, &self.up, &self.cfg, 4)
        }

        /// The topple push planned in `depth`.
        fn push(&self, depth: &DepthImage, avoid: &[Point3<f64>]) -> Option<TopplePush> {
            let k = &self.sensor.intrinsics;
            topple_push(
                depth,
                &self.table,
                k,
                &self.up,
                &self.cfg,
                PUSH_TOOL_RADIUS_M,
                avoid,
            )
            .unwrap()
        }
    }

    /// The rim is part of the table calibration: no suction point on it, and
    /// a parcel standing near it is toppled away from it.
    #[test]
    fn the_rim_gives_no_grasp_and_pushes_keep_clear_of_it() {
        let mut cell = TrayCell::new(3);
        let world_T_camera = cell.world_T_camera;
        let empty = cell.image(&[]);
        let g = cell.grasps(&empty).unwrap_or_default();
        assert!(g.iter().all(|g| !g.valid), "{g:?}");
        // A parcel standing on its narrow face 60 mm from the +x rim.
        let h = [0.02, 0.06, 0.06];
        let x = TRAY.inner_length_m / 2.0 - 0.06 - h[0];
        let shape = Shape::Cuboid { half_extents_m: h };
        let depth = cell.image(&[RenderObject {
            shape: &shape,
            world_T_object: Isometry3::translation(x, 0.0, h[2]),
        }]);
        for g in cell.grasps(&depth).unwrap() {
            let p = world_T_camera * Point3::from(g.camera_T_grasp.translation.vector);
            assert!((p.x - x).abs() < h[0] + 0.002, "grasp off the parcel: {p}");
        }
        let push = cell.push(&depth, &[]).expect("a push");
        let dir = world_T_camera.rotation * push.direction;
        let end = world_T_camera * (push.start + push.direction * push.travel_m);
        assert!(dir.x < 0.0, "pushed away from the rim: {dir}");
        assert!(
            end.x.abs() + PUSH_TOOL_RADIUS_M < TRAY.inner_length_m / 2.0,
            "{end}"
        );
    }

    /// A long parcel standing on its narrow face along the rim, 47 mm from
    /// it: the tool fits between them and topples it away from the rim; the
    /// rim behind the parcel is not in the way of the parcel's front face.
    #[test]
    fn a_long_parcel_standing_along_the_rim_is_pushed_away_from_it() {
        let mut cell = TrayCell::new(5);
        let world_T_camera = cell.world_T_camera;
        let h = [0.097, 0.0167, 0.063];
        let y = -(TRAY.inner_width_m / 2.0 - 0.047 - h[1]);
        let shape = Shape::Cuboid { half_extents_m: h };
        let objects = [RenderObject {
            shape: &shape,
            world_T_object: Isometry3::translation(-0.13, y, h[2]),
        }];
        let depth = cell.image(&objects);
        let push = cell.push(&depth, &[]).expect("a push");
        let dir = world_T_camera.rotation * push.direction;
        let start = world_T_camera * push.start;
        assert!(dir.y > 0.99, "away from the rim: {dir}");
        assert!(
            start.y - PUSH_TOOL_RADIUS_M > -TRAY.inner_width_m / 2.0 && start.y < y - h[1],
            "the tool comes down between the rim and the parcel: {start}"
        );
    }

    /// A push after which nothing moved where the tool came down is not
    /// planned again, not even as the last push left, until the scene there
    /// changes; a push that toppled its parcel is not remembered.
    #[test]
    fn a_push_that_moved_nothing_is_not_made_again_until_the_scene_changes() {
        let mut cell = TrayCell::new(9);
        let k = cell.sensor.intrinsics;
        let camera_T_world = cell.world_T_camera.inverse();
        let h = [0.06, 0.02, 0.07];
        let shape = Shape::Cuboid { half_extents_m: h };
        let standing = [RenderObject {
            shape: &shape,
            world_T_object: Isometry3::translation(0.0, 0.0, h[2]),
        }];
        let fallen = [RenderObject {
            shape: &shape,
            world_T_object: Isometry3::from_parts(
                Translation3::new(0.0, 0.09, h[1]),
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
            ),
        }];
        let mut memory = Memory::new(k, camera_T_world, cell.cfg.sigma_at_1m_m);
        let before = cell.image(&standing);
        memory.look(&before);
        let push = cell.push(&before, &[]).expect("a push");
        // The parcel is wedged: the next image shows it where it stood.
        memory.pushed(push.start, &before);
        let after = cell.image(&standing);
        memory.look(&after);
        let futile = memory.futile_pushes();
        assert_eq!(futile.len(), 1);
        assert!((futile[0] - push.start).norm() < 1e-9);
        if let Some(other) = cell.push(&after, &futile) {
            assert!(
                (other.start - push.start).norm() >= AVOID_RADIUS_M,
                "{other:?}"
            );
        }
        // Another image of the same scene keeps it remembered.
        memory.look(&cell.image(&standing));
        assert_eq!(memory.futile_pushes().len(), 1);
        // The parcel has fallen over (a neighbour taken away, say): forgotten.
        memory.look(&cell.image(&fallen));
        assert!(memory.futile_pushes().is_empty());
        // A push after which the parcel lies on its side is not futile.
        let mut memory = Memory::new(k, camera_T_world, cell.cfg.sigma_at_1m_m);
        memory.pushed(push.start, &before);
        memory.look(&cell.image(&fallen));
        assert!(memory.futile_pushes().is_empty());
    }

    /// A parcel 120 mm tall standing 100 mm from the rim, a low one 40 mm
    /// from its other side: the table outside the tray is no room to fall
    /// into, so no push sends it towards the rim, not even when the straight
    /// push the other way has been tried and the free table beyond it is
    /// shorter than the way to the rim.
    #[test]
    fn the_room_to_fall_into_ends_at_the_rim() {
        let mut cell = TrayCell::new(7);
        let world_T_camera = cell.world_T_camera;
        let tall = [0.02, 0.07, 0.06];
        let x = TRAY.inner_length_m / 2.0 - 0.10 - tall[0];
        let low = [0.05, 0.07, 0.01];
        let shapes = [
            Shape::Cuboid {
                half_extents_m: tall,
            },
            Shape::Cuboid {
                half_extents_m: low,
            },
        ];
        let objects = [
            RenderObject {
                shape: &shapes[0],
                world_T_object: Isometry3::translation(x, 0.0, tall[2]),
            },
            RenderObject {
                shape: &shapes[1],
                world_T_object: Isometry3::translation(x - tall[0] - 0.04 - low[0], 0.0, low[2]),
            },
        ];
        let depth = cell.image(&objects);
        let push = cell.push(&depth, &[]).expect("a push");
        assert!(
            (world_T_camera.rotation * push.direction).x < -0.99,
            "{push:?}"
        );
        assert!(push.free_run_m < 0.05, "against the low parcel: {push:?}");
        if let Some(again) = cell.push(&depth, &[push.start]) {
            let dir = world_T_camera.rotation * again.direction;
            assert!(dir.x < 0.0, "towards the rim: {dir} {again:?}");
        }
    }

    /// A thin parcel leaning on the rim, its broad face 68° from up: parcel
    /// mode offers that face, approached along its normal, and the judge
    /// lets the pick through; under the 60° limit of bin picking it has no
    /// suction point at all.
    #[test]
    fn a_parcel_leaning_on_the_rim_is_picked_from_its_broad_face() {
        let mut cell = TrayCell::new(9);
        let world_T_camera = cell.world_T_camera;
        let h = [0.07, 0.05, 0.015];
        let tilt = 68f64.to_radians();
        let rotation = UnitQuaternion::from_euler_angles(tilt, 0.0, 0.0);
        // Resting on the floor, its upper edge against the +y rim.
        let corners: Vec<Vector3<f64>> = (0..8)
            .map(|i| {
                let s = |bit: usize, v: f64| if i & bit == 0 { -v } else { v };
                rotation * Vector3::new(s(1, h[0]), s(2, h[1]), s(4, h[2]))
            })
            .collect();
        let z = -corners.iter().map(|c| c.z).fold(f64::INFINITY, f64::min);
        let y = TRAY.inner_width_m / 2.0
            - 0.001
            - corners
                .iter()
                .map(|c| c.y)
                .fold(f64::NEG_INFINITY, f64::max);
        let pose = Isometry3::from_parts(Translation3::new(0.1, y, z), rotation);
        let shape = Shape::Cuboid { half_extents_m: h };
        let depth = cell.image(&[RenderObject {
            shape: &shape,
            world_T_object: pose,
        }]);
        let normal = rotation * Vector3::z();
        let grasps = cell.grasps(&depth).unwrap();
        // Its own narrow face rises above the broad face along one side, so
        // parcel mode offers the broad face as looking covered; with no push
        // that fits between the parcel and the rim, that is what the robot
        // tries (the run's last resort).
        assert!(cell.push(&depth, &[]).is_none());
        let g = grasps
            .iter()
            .find(|g| g.valid || g.reason == Some(InvalidReason::Covered))
            .expect("a suction point");
        let approach = world_T_camera.rotation * (g.camera_T_grasp.rotation * Vector3::z());
        assert!(
            approach.dot(&-normal) > 5f64.to_radians().cos(),
            "along the broad face's normal: {approach} {normal}"
        );
        let (judge_k, judge_T) = judge_camera(&cell.sensor.intrinsics);
        let judged = render(
            &judge_k,
            &judge_T,
            Some(&TRAY),
            &[RenderObject {
                shape: &shape,
                world_T_object: pose,
            }],
        );
        let judge = JudgeView {
            k: &judge_k,
            world_T_camera: &judge_T,
            rendering: &judged,
        };
        let world_p = world_T_camera * Point3::from(g.camera_T_grasp.translation.vector);
        let objects = [(0usize, shape, pose)];
        assert_eq!(
            judge_pick(
                &objects,
                1,
                &judge,
                &world_p,
                &approach,
                cell.cfg.cup_radius_m
            ),
            Ok(0)
        );
        cell.cfg.max_tilt_rad = 60f64.to_radians();
        assert!(cell.grasps(&depth).unwrap().is_empty());
    }

    /// A parcel standing on its long narrow side with a 38 mm wide top: the
    /// 30 mm cup fits it once part of the border the crease test removes is
    /// credited (`grasp::parcel::EDGE_CREDIT_PX`), and the judge lets the pick through;
    /// on a 32 mm top it still does not fit.
    #[test]
    fn the_cup_fits_a_narrow_top_face_but_not_a_narrower_one() {
        let sensor = Sensor::zivid().with_width(960);
        let k = sensor.intrinsics;
        let world_T_camera = look_at(&Point3::new(0.0, 0.0, CAMERA_HEIGHT_M), &Point3::origin());
        let up = world_T_camera.inverse().rotation * Vector3::z();
        let cfg = ParcelConfig {
            sigma_at_1m_m: sensor.noise.sigma_at_1m_m,
            ..ParcelConfig::default()
        };
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let table = sensor.observe(&render(&k, &world_T_camera, None, &[]), &mut rng);
        // Three places across the image, so the test does not rest on where
        // one face falls on the pixel grid and the 3 px sampling stride.
        for y_m in [-0.03, 0.004, 0.021] {
            for (half_width_m, fits) in [(0.019, true), (0.016, false)] {
                let h = [0.075, half_width_m, 0.05];
                let shape = Shape::Cuboid { half_extents_m: h };
                let pose = Isometry3::translation(0.05, y_m, h[2]);
                let objs = [RenderObject {
                    shape: &shape,
                    world_T_object: pose,
                }];
                let depth = sensor.observe(&render(&k, &world_T_camera, None, &objs), &mut rng);
                let grasps = parcel_grasps(&depth, &table, &k, &up, &cfg, 4).unwrap();
                let top_mm = 2000.0 * half_width_m;
                if !fits {
                    assert!(grasps.is_empty(), "a suction point on a {top_mm} mm top");
                    continue;
                }
                let g = grasps
                    .iter()
                    .find(|g| g.valid)
                    .unwrap_or_else(|| panic!("no suction point on a {top_mm} mm top at {y_m}"));
                let p = world_T_camera * Point3::from(g.camera_T_grasp.translation.vector);
                assert!((p.z - 2.0 * h[2]).abs() < 0.003, "{p}");
                let approach = world_T_camera.rotation * (g.camera_T_grasp.rotation * Vector3::z());
                let objects = [(0usize, shape, pose)];
                let (judge_k, judge_T, r) = judged(&objects);
                let judge = JudgeView {
                    k: &judge_k,
                    world_T_camera: &judge_T,
                    rendering: &r,
                };
                assert_eq!(
                    judge_pick(&objects, 1, &judge, &p, &approach, cfg.cup_radius_m),
                    Ok(0),
                    "{p}"
                );
            }
        }
    }

    /// The judge's camera and its rendering of `objects`.
    fn judged(
        objects: &[(usize, Shape, Isometry3<f64>)],
    ) -> (Intrinsics, Isometry3<f64>, Rendering) {
        let (judge_k, judge_T) = judge_camera(&Sensor::zivid().with_width(960).intrinsics);
        let robjs: Vec<RenderObject<'_>> = objects
            .iter()
            .map(|(_, shape, pose)| RenderObject {
                shape,
                world_T_object: *pose,
            })
            .collect();
        let r = render(&judge_k, &judge_T, None, &robjs);
        (judge_k, judge_T, r)
    }

    #[test]
    fn a_pick_succeeds_in_the_middle_of_a_face_and_fails_over_its_edge_or_under_a_parcel() {
        let h = [0.08, 0.05, 0.03];
        let parcel = (
            0usize,
            Shape::Cuboid { half_extents_m: h },
            Isometry3::translation(0.0, 0.0, h[2]),
        );
        let down = Vector3::new(0.0, 0.0, -1.0);
        let top = 2.0 * h[2];
        let judge_alone = |objects: &[(usize, Shape, Isometry3<f64>)], x: f64| {
            let (k, t, r) = judged(objects);
            let judge = JudgeView {
                k: &k,
                world_T_camera: &t,
                rendering: &r,
            };
            judge_pick(objects, 1, &judge, &Point3::new(x, 0.0, top), &down, 0.015)
        };
        let alone = [parcel];
        assert_eq!(judge_alone(&alone, 0.01), Ok(0));
        // Cup hanging 5 mm over the edge: the rim's rays miss the parcel.
        assert_eq!(judge_alone(&alone, 0.07), Err(PickFailure::Missed));
        // A small parcel lies on one end of its top face: the cup at the
        // other end still fails.
        let on_top = (
            1usize,
            Shape::Cuboid {
                half_extents_m: [0.03, 0.03, 0.01],
            },
            Isometry3::translation(0.07, 0.0, top + 0.01),
        );
        assert_eq!(
            judge_alone(&[parcel, on_top], -0.04),
            Err(PickFailure::Covered)
        );
    }

    /// A parcel tilted 20° shows one side face from above; a slab over that
    /// side face (a neighbour leaning on it) hides part of its silhouette
    /// but none of its top face, which the cup then holds. Tilted 40°, that
    /// side is within 60° of up: the slab lies on the parcel.
    #[test]
    fn a_neighbour_over_a_steep_side_face_does_not_hold_the_parcel_down() {
        let h = [0.08, 0.05, 0.03];
        for tilt_deg in [20.0f64, 40.0] {
            let (s, c) = tilt_deg.to_radians().sin_cos();
            let tilt = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), tilt_deg.to_radians());
            let world_T_parcel = Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.1), tilt);
            // The edge between the top face and the +y side face, seen from above.
            let (edge_y, edge_z) = (h[1] * c - h[2] * s, 0.1 + h[1] * s + h[2] * c);
            let slab = Isometry3::translation(0.0, edge_y + 0.025, edge_z + 0.01);
            let objects = [
                (0usize, Shape::Cuboid { half_extents_m: h }, world_T_parcel),
                (
                    1usize,
                    Shape::Cuboid {
                        half_extents_m: [0.06, 0.02, 0.005],
                    },
                    slab,
                ),
            ];
            let (k, t, r) = judged(&objects);
            assert!(
                r.visible_fractions()[0] < TOP_VISIBLE_FRACTION,
                "{tilt_deg}: {:?}",
                r.visible_fractions()
            );
            let judge = JudgeView {
                k: &k,
                world_T_camera: &t,
                rendering: &r,
            };
            let face = |n: Vector3<f64>| {
                judge
                    .face_visible_fraction(0, &objects[0].1, &world_T_parcel, &n)
                    .expect("seen")
            };
            assert!((face(Vector3::z()) - 1.0).abs() < 1e-9, "{tilt_deg}");
            assert!(face(Vector3::y()) < 0.9, "{tilt_deg}");
            let top_normal = tilt * Vector3::z();
            let centre = world_T_parcel * Point3::new(0.0, 0.0, h[2]);
            assert_eq!(
                judge_pick(&objects, 1, &judge, &centre, &-top_normal, 0.015),
                if tilt_deg < 30.0 {
                    Ok(0)
                } else {
                    Err(PickFailure::Covered)
                },
                "{tilt_deg}"
            );
        }
        // Tilted 20°, the slab moved over the top face's edge covers the face.
        let tilt = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 20f64.to_radians());
        let world_T_parcel = Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.1), tilt);
        let objects = [
            (0usize, Shape::Cuboid { half_extents_m: h }, world_T_parcel),
            (
                1usize,
                Shape::Cuboid {
                    half_extents_m: [0.06, 0.02, 0.005],
                },
                Isometry3::translation(0.0, 0.03, 0.16),
            ),
        ];
        let (k, t, r) = judged(&objects);
        let judge = JudgeView {
            k: &k,
            world_T_camera: &t,
            rendering: &r,
        };
        let centre = world_T_parcel * Point3::new(0.0, 0.0, h[2]);
        assert_eq!(
            judge_pick(&objects, 1, &judge, &centre, &-(tilt * Vector3::z()), 0.015),
            Err(PickFailure::Covered)
        );
    }
}
