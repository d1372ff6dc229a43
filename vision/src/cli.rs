//! CLI subcommands of this layer.

use crate::camera::CameraInfo;
use crate::depth::DepthImage;
use crate::grasp::collision::{check_approach, BinWalls};
use crate::grasp::detections::Detections;
use crate::grasp::parallel::rect_grasp;
use crate::grasp::parcel::{parcel_grasps, ParcelConfig};
use crate::grasp::{estimate, EstimatorConfig, Frame, GraspJson, Gripper};
use crate::scene::objects::ObjectClass;
use crate::scene::{self, bop, Preset, SceneConfig, Sensor, Views};
use crate::{parcels, validate};
use anyhow::Context;
use clap::{Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::Vector3;
use std::path::PathBuf;

/// Gripper choice on the command line.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum GripperArg {
    /// Vacuum suction cup.
    Suction,
    /// Two-finger parallel gripper.
    Parallel,
    /// A suction cup, and a parallel gripper beside it for cans standing on
    /// a narrow side and bottles standing on their base, where the cup
    /// finds no valid grasp.
    SuctionParallel,
}

impl GripperArg {
    /// The estimator's tools: (gripper, second tool).
    fn tools(self) -> (Gripper, Option<Gripper>) {
        match self {
            Self::Suction => (Gripper::SUCTION, None),
            Self::Parallel => (Gripper::PARALLEL, None),
            Self::SuctionParallel => (Gripper::SUCTION, Some(Gripper::PARALLEL)),
        }
    }
}

/// Class choice on the command line.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum ClassArg {
    /// Bottles only.
    Bottle,
    /// Cans only.
    Can,
}

fn progress_bar(len: u64, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template(&format!(
            "{{bar:40}} {{pos}}/{{len}} {what} {{elapsed}} eta {{eta}}"
        ))
        .expect("valid template"),
    );
    bar
}

/// Refuses a depth image without a single measurement, naming the file.
fn has_valid_pixel(image: &DepthImage, path: &std::path::Path, what: &str) -> anyhow::Result<()> {
    anyhow::ensure!(
        image.valid_count() > 0,
        "{}: the {what} image has no valid pixel (every value is 0)",
        path.display()
    );
    Ok(())
}

/// Most scenes `scenes` writes and `validate-grasps` generates in one call.
pub const MAX_SCENES: usize = 1_000_000;
/// Most orbiting views per pile (every view of a pile is held in memory).
pub const MAX_ORBIT_VIEWS: usize = 64;
/// Most pixels over all views of one pile (`scenes` holds every view of a
/// pile in memory, about 16 bytes per pixel and view, measured at 2048 px
/// wide: 2^29 pixels is some 8.6 GB).
pub const MAX_PILE_PIXELS: u64 = 1 << 29;
/// Most grasps `grasp` prints.
pub const MAX_GRASPS: usize = 1000;
/// Most runs per scenario of `clear-parcels`.
pub const MAX_RUNS: usize = 10_000;

/// Subcommands contributed to the `ballista` binary.
#[derive(Subcommand, Debug)]
pub enum VisionCommand {
    /// Generate synthetic bin scenes in the BOP dataset layout.
    Scenes {
        /// Number of scenes, 1..=1000000.
        #[arg(long, default_value_t = 10)]
        count: usize,
        /// Object mix: mix10, mix20, mix50, mix100 (1..=N bottles and cans in a bin, a random bottle share), evenmixN (even odds per object) or parcelsN.
        #[arg(long, default_value = "mix20")]
        preset: String,
        /// Output folder; it must not exist or be empty. Written in full or
        /// not at all: the scenes go to a temporary folder beside it, renamed
        /// to OUT once the last one is written.
        #[arg(long)]
        out: PathBuf,
        /// Depth sensor: zivid, realsense or ideal.
        #[arg(long, default_value = "zivid")]
        sensor: String,
        /// Image width in pixels (same field of view); default: the sensor's native width.
        #[arg(long)]
        width: Option<u32>,
        /// Number of orbiting views per pile, 0..=64 (0 = one overhead view; the seed used 16).
        #[arg(long, default_value_t = 0)]
        orbit: usize,
        /// Seed of the data set.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Skip writing per-object mask PNGs.
        #[arg(long)]
        no_masks: bool,
    },
    /// Estimate grasp poses from one depth image; prints JSON.
    Grasp {
        /// 16-bit depth PNG.
        #[arg(long)]
        depth: PathBuf,
        /// Camera JSON (intrinsics, depth scale, optional base_T_camera and bin).
        #[arg(long)]
        camera: PathBuf,
        /// Detections JSON with boxes and classes (optional).
        #[arg(long)]
        detections: Option<PathBuf>,
        /// Only this class (bin picking; not with --table).
        #[arg(long, value_enum)]
        class: Option<ClassArg>,
        /// Gripper; `parallel` with detections runs the 2-D rectangle pipeline per box.
        #[arg(long, value_enum, default_value = "suction")]
        gripper: GripperArg,
        /// Parcel mode: depth PNG of the empty table captured at calibration
        /// (suction only; not with --detections or --class).
        #[arg(long)]
        table: Option<PathBuf>,
        /// Sensor depth noise σ at 1 m in millimetres (0.06 Zivid-class, 1.6 RealSense-class).
        #[arg(long, default_value_t = 0.06)]
        sigma_mm_at_1m: f64,
        /// Number of grasps to print, 1..=1000.
        #[arg(long, default_value_t = 3)]
        max: usize,
    },
    /// The seed's grasp validation (Table 3.2) on generated scenes.
    ValidateGrasps {
        /// Number of scenes (split over the 4 presets), 4..=1000000.
        #[arg(long, default_value_t = 1000)]
        scenes: usize,
        /// Seed of the scene set.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Depth sensor: zivid, realsense or ideal.
        #[arg(long, default_value = "zivid")]
        sensor: String,
        /// Image width (same field of view); default 960 (half Zivid One M resolution).
        #[arg(long, default_value_t = 960)]
        width: u32,
        /// How the piles mix bottles and cans: random (a random bottle share
        /// per pile, 1..=N objects), even (each object a bottle or a can
        /// with even odds, 1..=N objects) or full (a random share, N
        /// objects in every pile).
        #[arg(long, default_value = "random")]
        mixes: validate::Mixes,
        /// Tools: suction (the seed's protocol), parallel, or suction-parallel
        /// (a parallel gripper beside the cup for cans standing on a narrow
        /// side and bottles standing on their base).
        #[arg(long, value_enum, default_value = "suction")]
        gripper: GripperArg,
        /// Print JSON instead of the table.
        #[arg(long)]
        json: bool,
    },
    /// Parcel clearing runs (Table 5.1): 1, 5, 10, 15, 20 parcels × runs.
    ClearParcels {
        /// Runs per scenario, 1..=10000.
        #[arg(long, default_value_t = 10)]
        runs: usize,
        /// Seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Depth sensor: zivid, realsense or ideal.
        #[arg(long, default_value = "zivid")]
        sensor: String,
        /// Image width (same field of view).
        #[arg(long, default_value_t = 960)]
        width: u32,
        /// Print JSON instead of the table.
        #[arg(long)]
        json: bool,
        /// Drop the parcels into a tray with a rim (parcels::TRAY) instead of onto the open table.
        #[arg(long)]
        tray: bool,
        /// Clear with the overhead camera alone: no wrist-camera look over a
        /// parcel that runs over the edge of its view.
        #[arg(long)]
        no_wrist_camera: bool,
    },
}

impl VisionCommand {
    /// Runs the subcommand.
    pub fn run(self) -> anyhow::Result<()> {
        match self {
            Self::Scenes {
                count,
                preset,
                out,
                sensor,
                width,
                orbit,
                seed,
                no_masks,
            } => {
                anyhow::ensure!(
                    (1..=MAX_SCENES).contains(&count),
                    "--count {count} must be 1..={MAX_SCENES}"
                );
                anyhow::ensure!(
                    orbit <= MAX_ORBIT_VIEWS,
                    "--orbit {orbit} must be 0..={MAX_ORBIT_VIEWS}"
                );
                let preset: Preset = preset.parse()?;
                let mut sensor = Sensor::by_name(&sensor)?;
                if let Some(w) = width {
                    anyhow::ensure!((16..=8192).contains(&w), "--width {w} must be 16..=8192");
                    sensor = sensor.with_width(w);
                }
                let k = &sensor.intrinsics;
                let pixels = u64::from(k.width) * u64::from(k.height) * orbit.max(1) as u64;
                anyhow::ensure!(
                    pixels <= MAX_PILE_PIXELS,
                    "--width {} with {} view(s) is {pixels} pixels per pile, more than the \
                     {MAX_PILE_PIXELS} a pile's views may hold in memory (about 16 bytes each); \
                     use fewer views or a smaller width",
                    k.width,
                    orbit.max(1)
                );
                let mut config = SceneConfig::bin_overhead(preset, sensor);
                if orbit > 0 {
                    config.views = Views::Orbit {
                        count: orbit,
                        distance_m: 1.3,
                        elevation_rad: 55f64.to_radians(),
                    };
                }
                let bar = progress_bar(count as u64, "scenes");
                bop::write_dataset(&out, |dir| {
                    bop::write_dataset_header(dir, &sensor)?;
                    for i in 0..count {
                        let s = scene::generate_scene(&config, seed, i as u64);
                        bop::write_scene(dir, i, &sensor, &s, !no_masks)?;
                        bar.inc(1);
                    }
                    Ok(())
                })
                .with_context(|| format!("writing {}", out.display()))?;
                bar.finish();
                eprintln!("wrote {count} scenes to {}", out.display());
                Ok(())
            }
            Self::Grasp {
                depth,
                camera,
                detections,
                class,
                gripper,
                table,
                sigma_mm_at_1m,
                max,
            } => {
                anyhow::ensure!(
                    sigma_mm_at_1m.is_finite() && sigma_mm_at_1m >= 0.0,
                    "--sigma-mm-at-1m {sigma_mm_at_1m} must be ≥ 0"
                );
                anyhow::ensure!(
                    (1..=MAX_GRASPS).contains(&max),
                    "--max {max} must be 1..={MAX_GRASPS}"
                );
                if table.is_some() {
                    anyhow::ensure!(
                        detections.is_none() && class.is_none(),
                        "--table (parcel mode) takes no --detections or --class"
                    );
                    anyhow::ensure!(
                        matches!(gripper, GripperArg::Suction),
                        "--table (parcel mode) is for the suction gripper"
                    );
                }
                let filter = class.map(|c| match c {
                    ClassArg::Bottle => ObjectClass::Bottle,
                    ClassArg::Can => ObjectClass::Can,
                });
                let info = CameraInfo::read(&camera)?;
                let k = info.intrinsics;
                let image = DepthImage::read_png(&depth, info.depth_scale_mm)?;
                image
                    .check_size(&k)
                    .with_context(|| depth.display().to_string())?;
                has_valid_pixel(&image, &depth, "depth")?;
                let dets = detections
                    .as_ref()
                    .map(|p| Detections::read(p, k.width, k.height))
                    .transpose()?;
                if let (Some(d), Some(p)) = (&dets, &detections) {
                    // Bin mode grasps bottles and cans; parcel mode takes no boxes.
                    if let Some(i) = d
                        .detections
                        .iter()
                        .position(|det| det.class == Some(ObjectClass::Parcel))
                    {
                        anyhow::bail!(
                            "{}: detection {i} is a parcel; boxes name bottles or cans \
                             (parcels are found without boxes, with --table)",
                            p.display()
                        );
                    }
                }
                let base_T_camera = info.base_T_camera.as_ref().map(|_| info.base_t_camera());
                let up_camera = base_T_camera
                    .map(|b| b.inverse().rotation * Vector3::z())
                    .unwrap_or(-Vector3::z());
                let mut out: Vec<GraspJson> = Vec::new();
                if let Some(table) = table {
                    let table_img = DepthImage::read_png(&table, info.depth_scale_mm)?;
                    table_img
                        .check_size(&k)
                        .with_context(|| table.display().to_string())?;
                    has_valid_pixel(&table_img, &table, "table")?;
                    let cfg = ParcelConfig {
                        sigma_at_1m_m: sigma_mm_at_1m / 1000.0,
                        ..ParcelConfig::default()
                    };
                    for g in parcel_grasps(&image, &table_img, &k, &up_camera, &cfg, max)? {
                        out.push(GraspJson::new(&g, base_T_camera.as_ref()));
                    }
                } else if let (GripperArg::Parallel, Some(d)) = (gripper, &dets) {
                    let walls = info.bin.as_ref().map(BinWalls::new).transpose()?;
                    let max_tilt_rad = EstimatorConfig::default().max_tilt_rad;
                    // Without a class a box is taken for a bottle (the 2-D
                    // pipeline was the seed's for transparent bottles).
                    let boxes = d.detections.iter().filter(|det| {
                        filter.is_none_or(|f| det.class.unwrap_or(ObjectClass::Bottle) == f)
                    });
                    let mut found: Vec<(crate::grasp::Grasp, f64)> = Vec::new();
                    for det in boxes {
                        let class = det.class.unwrap_or(ObjectClass::Bottle);
                        if let Some(r) =
                            rect_grasp(&image, &k, det.bbox_px, class == ObjectClass::Bottle)
                        {
                            // The same approach check as the depth pipeline's:
                            // opening, tilt, bin walls and neighbours in the
                            // finger volumes, which reach down about half the
                            // object's width (a lying bottle's axis).
                            let half_width_m = r.opening_width_m / 2.0;
                            let check = check_approach(
                                &r.camera_T_grasp,
                                &Gripper::PARALLEL,
                                half_width_m,
                                half_width_m,
                                &up_camera,
                                max_tilt_rad,
                                walls.as_ref(),
                                &image,
                                &k,
                            );
                            let g = crate::grasp::Grasp {
                                class,
                                camera_T_grasp: r.camera_T_grasp,
                                valid: check.is_ok(),
                                reason: check.err(),
                                score: det.score,
                                tool: crate::grasp::Tool::Parallel,
                                opening_width_m: Some(r.opening_width_m),
                                pixel: r.centre_px,
                            };
                            found.push((g, r.yaw_rad));
                        }
                    }
                    // As the depth pipeline: valid grasps only unless none
                    // is, highest in the pile first, whatever the boxes'
                    // order in the file.
                    if found.iter().any(|(g, _)| g.valid) {
                        found.retain(|(g, _)| g.valid);
                    }
                    let height = |g: &crate::grasp::Grasp| {
                        g.camera_T_grasp.translation.vector.dot(&up_camera)
                    };
                    found.sort_by(|a, b| height(&b.0).total_cmp(&height(&a.0)));
                    for (g, yaw_rad) in found.into_iter().take(max) {
                        let mut j = GraspJson::new(&g, base_T_camera.as_ref());
                        j.yaw_rad = Some(yaw_rad);
                        out.push(j);
                    }
                } else {
                    let walls = info.bin.as_ref().map(BinWalls::new).transpose()?;
                    let (gripper, second_tool) = gripper.tools();
                    let cfg = EstimatorConfig {
                        gripper,
                        second_tool,
                        sigma_at_1m_m: sigma_mm_at_1m / 1000.0,
                        ..EstimatorConfig::default()
                    };
                    let frame = Frame {
                        depth: &image,
                        intrinsics: &k,
                        walls: walls.as_ref(),
                        up_camera,
                        detections: dets.as_ref().map(|d| d.detections.as_slice()),
                    };
                    for g in estimate(&frame, &cfg, filter, max) {
                        out.push(GraspJson::new(&g, base_T_camera.as_ref()));
                    }
                }
                println!(
                    "{}",
                    serde_json::to_string_pretty(&serde_json::json!({ "grasps": out }))?
                );
                Ok(())
            }
            Self::ValidateGrasps {
                scenes,
                seed,
                sensor,
                width,
                mixes,
                gripper,
                json,
            } => {
                anyhow::ensure!(
                    scenes >= 4,
                    "--scenes {scenes}: need at least one scene per preset (4)"
                );
                anyhow::ensure!(
                    scenes <= MAX_SCENES,
                    "--scenes {scenes} must be at most {MAX_SCENES}"
                );
                anyhow::ensure!(
                    (64..=8192).contains(&width),
                    "--width {width} must be 64..=8192"
                );
                let sensor = Sensor::by_name(&sensor)?.with_width(width);
                let (gripper, second_tool) = gripper.tools();
                let cfg = EstimatorConfig {
                    gripper,
                    second_tool,
                    sigma_at_1m_m: sensor.noise.sigma_at_1m_m,
                    ..EstimatorConfig::default()
                };
                let bar = progress_bar(scenes as u64, "scenes");
                let report = validate::run(scenes, seed, &sensor, &cfg, mixes, |_| bar.inc(1));
                bar.finish_and_clear();
                if json {
                    println!("{}", serde_json::to_string_pretty(&report)?);
                } else {
                    print!("{}", validate::format_table(&report));
                }
                Ok(())
            }
            Self::ClearParcels {
                runs,
                seed,
                sensor,
                width,
                json,
                tray,
                no_wrist_camera,
            } => {
                anyhow::ensure!(
                    (1..=MAX_RUNS).contains(&runs),
                    "--runs {runs} must be 1..={MAX_RUNS}"
                );
                anyhow::ensure!(
                    (64..=8192).contains(&width),
                    "--width {width} must be 64..=8192"
                );
                let sensor = Sensor::by_name(&sensor)?.with_width(width);
                let cfg = ParcelConfig {
                    sigma_at_1m_m: sensor.noise.sigma_at_1m_m,
                    ..ParcelConfig::default()
                };
                let bar = progress_bar((parcels::SCENARIO_PARCELS.len() * runs) as u64, "runs");
                let report = parcels::run(
                    &parcels::SCENARIO_PARCELS,
                    runs,
                    seed,
                    &parcels::Cell {
                        sensor: &sensor,
                        cfg: &cfg,
                        tray: tray.then_some(&parcels::TRAY),
                        wrist: (!no_wrist_camera).then_some(&parcels::WristCamera::default()),
                    },
                    || bar.inc(1),
                );
                bar.finish_and_clear();
                if json {
                    println!("{}", serde_json::to_string_pretty(&report)?);
                } else {
                    print!("{}", parcels::format_table(&report));
                }
                Ok(())
            }
        }
    }
}
