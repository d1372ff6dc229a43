//! Writer for the BOP dataset layout (<https://bop.felk.cvut.cz> format).
//!
//! ```text
//! OUT/camera.json                      BOP camera (fx, fy, cx, cy, width, height, depth_scale)
//! OUT/models_info.json                 per obj_id: class and size
//! OUT/test/SSSSSS/scene_camera.json    per image: cam_K, depth_scale, cam_R_w2c, cam_t_w2c (mm)
//! OUT/test/SSSSSS/scene_gt.json        per image: [{obj_id, cam_R_m2c, cam_t_m2c (mm)}]
//! OUT/test/SSSSSS/scene_gt_info.json   per image: [{bbox_obj, bbox_visib, px_count_*, visib_fract}]
//! OUT/test/SSSSSS/scene_objects.json   Ballista extension: class and exact shape per gt index
//! OUT/test/SSSSSS/camera/IIIIII.json   Ballista camera JSON (for `ballista grasp`)
//! OUT/test/SSSSSS/depth/IIIIII.png     16-bit depth, units of depth_scale mm
//! OUT/test/SSSSSS/mask/IIIIII_GGGGGG.png        unoccluded silhouette
//! OUT/test/SSSSSS/mask_visib/IIIIII_GGGGGG.png  visible part
//! ```

use super::objects::Bin;
use super::{GeneratedScene, Sensor};
use crate::camera::{BinGeometry, CameraInfo};
use crate::error::VisionError;
use crate::handeye::PoseJson;
use nalgebra::Isometry3;
use serde_json::{json, Map, Value};
use std::path::{Path, PathBuf};

/// BOP's depth unit used by Ballista: 0.1 mm per PNG unit (up to 6.5 m).
pub const DEPTH_SCALE_MM: f64 = 0.1;

fn rot_row_major(p: &Isometry3<f64>) -> Vec<f64> {
    let m = p.rotation.to_rotation_matrix();
    let m = m.matrix();
    (0..3)
        .flat_map(|r| (0..3).map(move |c| m[(r, c)]))
        .collect()
}

fn t_mm(p: &Isometry3<f64>) -> Vec<f64> {
    p.translation.vector.iter().map(|v| v * 1000.0).collect()
}

fn write_json(path: &Path, v: &Value) -> Result<(), VisionError> {
    let text = serde_json::to_string_pretty(v).expect("json serialises");
    std::fs::write(path, text).map_err(|e| VisionError::io(path, e))
}

fn mkdir(path: &Path) -> Result<(), VisionError> {
    std::fs::create_dir_all(path).map_err(|e| VisionError::io(path, e))
}

/// The camera JSON that `ballista grasp` reads for one view.
#[allow(non_snake_case)] // frame names follow the project convention
pub fn camera_info(
    sensor: &Sensor,
    world_T_camera: &Isometry3<f64>,
    bin: Option<&Bin>,
) -> CameraInfo {
    let camera_T_world = world_T_camera.inverse();
    CameraInfo {
        intrinsics: sensor.intrinsics,
        depth_scale_mm: DEPTH_SCALE_MM,
        // The world frame of the generator is the robot base frame of the cell.
        base_T_camera: Some(PoseJson::from_isometry(world_T_camera)),
        bin: bin.map(|b| BinGeometry {
            // The bin frame is the generator's world frame.
            camera_T_bin: PoseJson::from_isometry(&camera_T_world),
            inner_length_m: b.inner_length_m,
            inner_width_m: b.inner_width_m,
            wall_height_m: b.wall_height_m,
            wall_thickness_m: b.wall_thickness_m,
        }),
    }
}

/// Writes a data set to `out` in full or not at all. `write` fills a fresh
/// folder beside `out` (`.NAME.partial-PID`), which is renamed to `out` when
/// `write` succeeds and removed when it fails. `out` must not exist or be an
/// empty folder, so nothing already there is overwritten or mixed in; its
/// missing parent folders are created.
pub fn write_dataset(
    out: &Path,
    write: impl FnOnce(&Path) -> Result<(), VisionError>,
) -> Result<(), VisionError> {
    use std::io::{Error, ErrorKind};
    let exists = match std::fs::read_dir(out) {
        Ok(mut entries) => {
            if entries.next().is_some() {
                return Err(VisionError::io(
                    out,
                    Error::new(
                        ErrorKind::AlreadyExists,
                        "the output folder is not empty (choose a new one)",
                    ),
                ));
            }
            true
        }
        Err(e) if e.kind() == ErrorKind::NotFound => false,
        Err(e) => return Err(VisionError::io(out, e)),
    };
    let name = out.file_name().ok_or_else(|| {
        VisionError::io(
            out,
            Error::new(ErrorKind::InvalidInput, "not a folder name"),
        )
    })?;
    let parent = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    let partial = parent.join(format!(
        ".{}.partial-{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    if partial.exists() {
        std::fs::remove_dir_all(&partial).map_err(|e| VisionError::io(&partial, e))?;
    }
    remove_abandoned_partials(&parent, &name.to_string_lossy());
    mkdir(&partial)?;
    let finish = write(&partial).and_then(|()| {
        if exists {
            std::fs::remove_dir(out).map_err(|e| VisionError::io(out, e))?;
        }
        std::fs::rename(&partial, out).map_err(|e| VisionError::io(out, e))
    });
    if finish.is_err() {
        // Best effort: the error that stopped the writing is what matters.
        let _ = std::fs::remove_dir_all(&partial);
    }
    finish
}

/// Removes the `.NAME.partial-PID` folders in `parent` left by runs killed
/// from outside: those whose process no longer exists. Liveness is read from
/// `/proc`; where there is none, nothing is removed (a folder that might
/// belong to a running process is never touched). Best effort: a folder
/// that cannot be removed stays.
fn remove_abandoned_partials(parent: &Path, name: &str) {
    if !Path::new("/proc/self").exists() {
        return;
    }
    let Ok(entries) = std::fs::read_dir(parent) else {
        return;
    };
    let prefix = format!(".{name}.partial-");
    for entry in entries.flatten() {
        let file_name = entry.file_name();
        let Some(pid) = file_name
            .to_str()
            .and_then(|f| f.strip_prefix(&prefix))
            .and_then(|p| p.parse::<u32>().ok())
        else {
            continue;
        };
        if pid != std::process::id() && !Path::new(&format!("/proc/{pid}")).exists() {
            let _ = std::fs::remove_dir_all(entry.path());
        }
    }
}

/// Writes the data-set level files (camera.json, models_info.json).
pub fn write_dataset_header(out: &Path, sensor: &Sensor) -> Result<(), VisionError> {
    mkdir(out)?;
    let k = &sensor.intrinsics;
    write_json(
        &out.join("camera.json"),
        &json!({
            "cx": k.cx - 0.5, "cy": k.cy - 0.5, "fx": k.fx, "fy": k.fy,
            "width": k.width, "height": k.height, "depth_scale": DEPTH_SCALE_MM,
        }),
    )?;
    let b = super::objects::BottleModel::HALF_LITRE;
    let c = super::objects::CAN_HALF_EXTENTS_M;
    let bottle_len_mm = (b.body_length_m + b.neck_length_m) * 1000.0;
    write_json(
        &out.join("models_info.json"),
        &json!({
            "1": {"class": "bottle",
                  // The farthest two surface points: a body's bottom rim and
                  // the opposite side of the neck's top rim (the body's own
                  // diagonal is shorter for any bottle with a neck).
                  "diameter": (bottle_len_mm.powi(2)
                      + (1000.0 * (b.body_radius_m + b.neck_radius_m)).powi(2))
                      .sqrt()
                      .max((b.body_length_m * 1000.0).hypot(2000.0 * b.body_radius_m)),
                  "min_x": -b.body_radius_m * 1000.0, "size_x": 2000.0 * b.body_radius_m,
                  "min_y": -b.body_length_m * 500.0, "size_y": bottle_len_mm,
                  "min_z": -b.body_radius_m * 1000.0, "size_z": 2000.0 * b.body_radius_m},
            "2": {"class": "can",
                  "diameter": 2000.0 * (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt(),
                  "min_x": -c[0] * 1000.0, "size_x": c[0] * 2000.0,
                  "min_y": -c[1] * 1000.0, "size_y": c[1] * 2000.0,
                  "min_z": -c[2] * 1000.0, "size_z": c[2] * 2000.0},
            "3": {"class": "parcel", "note": "size varies per instance, see scene_objects.json"},
        }),
    )
}

fn write_mask(
    path: &Path,
    width: u32,
    height: u32,
    pixels: impl Iterator<Item = u32>,
) -> Result<(), VisionError> {
    let mut buf = image::GrayImage::new(width, height);
    for p in pixels {
        buf.as_mut()[p as usize] = 255;
    }
    buf.save(path).map_err(|e| VisionError::Image {
        path: path.into(),
        message: e.to_string(),
    })
}

/// Writes one scene (all its views) as BOP scene `scene_id`; returns its folder.
pub fn write_scene(
    out: &Path,
    scene_id: usize,
    sensor: &Sensor,
    scene: &GeneratedScene,
    write_masks: bool,
) -> Result<PathBuf, VisionError> {
    let dir = out.join("test").join(format!("{scene_id:06}"));
    let subs: &[&str] = if write_masks {
        &["depth", "mask", "mask_visib", "camera"]
    } else {
        &["depth", "camera"]
    };
    for sub in subs {
        mkdir(&dir.join(sub))?;
    }
    let mut scene_camera = Map::new();
    let mut scene_gt = Map::new();
    let mut scene_gt_info = Map::new();
    let k = &sensor.intrinsics;
    for (im_id, view) in scene.views.iter().enumerate() {
        let key = im_id.to_string();
        let camera_T_world = view.world_T_camera.inverse();
        scene_camera.insert(
            key.clone(),
            json!({
                "cam_K": k.k_row_major(),
                "depth_scale": DEPTH_SCALE_MM,
                "cam_R_w2c": rot_row_major(&camera_T_world),
                "cam_t_w2c": t_mm(&camera_T_world),
            }),
        );
        let gts: Vec<Value> = view
            .annotations
            .iter()
            .map(|a| {
                json!({
                    "obj_id": a.class.bop_obj_id(),
                    "cam_R_m2c": rot_row_major(&a.camera_T_object),
                    "cam_t_m2c": t_mm(&a.camera_T_object),
                })
            })
            .collect();
        scene_gt.insert(key.clone(), Value::Array(gts));
        let infos: Vec<Value> = view
            .annotations
            .iter()
            .map(|a| {
                json!({
                    "bbox_obj": a.bbox_obj, "bbox_visib": a.bbox_visib,
                    "px_count_all": a.px_count_all, "px_count_valid": a.px_count_valid,
                    "px_count_visib": a.px_count_visib, "visib_fract": a.visible_fraction,
                })
            })
            .collect();
        scene_gt_info.insert(key, Value::Array(infos));
        view.depth.write_png(
            &dir.join("depth").join(format!("{im_id:06}.png")),
            DEPTH_SCALE_MM,
        )?;
        camera_info(sensor, &view.world_T_camera, scene.bin.as_ref())
            .write(&dir.join("camera").join(format!("{im_id:06}.json")))?;
        if write_masks {
            for gt_id in 0..view.annotations.len() {
                let name = format!("{im_id:06}_{gt_id:06}.png");
                write_mask(
                    &dir.join("mask").join(&name),
                    k.width,
                    k.height,
                    view.rendering.full_masks[gt_id].iter().copied(),
                )?;
                write_mask(
                    &dir.join("mask_visib").join(&name),
                    k.width,
                    k.height,
                    view.rendering.visible_pixels(gt_id),
                )?;
            }
        }
    }
    write_json(&dir.join("scene_camera.json"), &Value::Object(scene_camera))?;
    write_json(&dir.join("scene_gt.json"), &Value::Object(scene_gt))?;
    write_json(
        &dir.join("scene_gt_info.json"),
        &Value::Object(scene_gt_info),
    )?;
    let objects: Vec<Value> = scene
        .objects
        .iter()
        .map(|o| json!({"class": o.class, "shape": o.shape}))
        .collect();
    write_json(&dir.join("scene_objects.json"), &Value::Array(objects))?;
    Ok(dir)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fresh(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("ballista-bop-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn listing(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn a_data_set_is_written_in_full_or_not_at_all() {
        let root = fresh("atomic");
        let out = root.join("set");
        // A writer that fails half-way leaves nothing behind.
        let e = write_dataset(&out, |dir| {
            write_json(&dir.join("camera.json"), &json!({}))?;
            Err(VisionError::io(dir, std::io::Error::other("disk full")))
        })
        .unwrap_err();
        assert!(e.to_string().contains("disk full"), "{e}");
        assert!(listing(&root).is_empty(), "{:?}", listing(&root));
        // One that succeeds leaves exactly its files under OUT, also when
        // OUT existed as an empty folder.
        std::fs::create_dir(&out).unwrap();
        write_dataset(&out, |dir| write_json(&dir.join("camera.json"), &json!({}))).unwrap();
        assert_eq!(listing(&root), ["set"]);
        assert_eq!(listing(&out), ["camera.json"]);
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn a_partial_folder_of_a_killed_run_is_removed_and_a_live_runs_kept() {
        let root = fresh("abandoned");
        let out = root.join("set");
        // Beyond Linux's largest PID: no such process. PID 1 always runs.
        let dead = root.join(".set.partial-4194305");
        let live = root.join(".set.partial-1");
        let other = root.join(".other.partial-4194305");
        for d in [&dead, &live, &other] {
            std::fs::create_dir(d).unwrap();
            std::fs::write(d.join("scene_gt.json"), b"{}").unwrap();
        }
        write_dataset(&out, |dir| write_json(&dir.join("camera.json"), &json!({}))).unwrap();
        let expected: &[&str] = if Path::new("/proc/self").exists() {
            &[".other.partial-4194305", ".set.partial-1", "set"]
        } else {
            &[
                ".other.partial-4194305",
                ".set.partial-1",
                ".set.partial-4194305",
                "set",
            ]
        };
        assert_eq!(listing(&root), expected);
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn a_folder_with_files_in_it_is_refused_and_left_as_it_was() {
        let root = fresh("busy");
        let out = root.join("set");
        std::fs::create_dir(&out).unwrap();
        std::fs::write(out.join("depth.png"), b"mine").unwrap();
        let e = write_dataset(&out, |_| panic!("must not be called")).unwrap_err();
        assert!(e.to_string().contains("not empty"), "{e}");
        assert_eq!(listing(&out), ["depth.png"]);
        assert_eq!(std::fs::read(out.join("depth.png")).unwrap(), b"mine");
        // A file where the folder should be is refused too.
        let file = root.join("file");
        std::fs::write(&file, b"x").unwrap();
        assert!(write_dataset(&file, |_| Ok(())).is_err());
        assert_eq!(std::fs::read(&file).unwrap(), b"x");
        std::fs::remove_dir_all(&root).unwrap();
    }
}
