//! Pinhole camera intrinsics, projection and the camera JSON file.
//!
//! Camera frame follows OpenCV: x right, y down, z along the optical axis.

use crate::error::VisionError;
use crate::handeye::PoseJson;
use nalgebra::{Isometry3, Point3, Vector3};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Narrowest field of view, per image axis, that [`Intrinsics::validate`] accepts, degrees.
pub const MIN_FOV_DEG: f64 = 1.0;
/// Widest field of view, per image axis, that [`Intrinsics::validate`] accepts, degrees.
pub const MAX_FOV_DEG: f64 = 170.0;
/// Range of the camera file's `depth_scale_mm` (millimetres per PNG unit).
pub const DEPTH_SCALE_MM_RANGE: std::ops::RangeInclusive<f64> = 0.001..=100.0;

/// Pinhole intrinsics without distortion (depth images are rectified).
///
/// In memory the principal point is measured from the image's left and top
/// edges (pixel centres at integer + 0.5). Files hold OpenCV's convention,
/// as camera SDKs, ROS `CameraInfo` and BOP's `cam_K` do: pixel centres at
/// integers, so `cx` in a file is this `cx` − 0.5 ([`IntrinsicsFile`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(from = "IntrinsicsFile", into = "IntrinsicsFile")]
pub struct Intrinsics {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Focal length along x in pixels.
    pub fx: f64,
    /// Focal length along y in pixels.
    pub fy: f64,
    /// Principal point x in pixels from the left image edge (pixel centres
    /// at integer + 0.5).
    pub cx: f64,
    /// Principal point y in pixels from the top image edge.
    pub cy: f64,
}

/// [`Intrinsics`] as files write them: OpenCV's convention, the centre of
/// the top-left pixel at (0, 0).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IntrinsicsFile {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Focal length along x in pixels.
    pub fx: f64,
    /// Focal length along y in pixels.
    pub fy: f64,
    /// Principal point x in pixels, pixel centres at integers.
    pub cx: f64,
    /// Principal point y in pixels, pixel centres at integers.
    pub cy: f64,
}

impl From<IntrinsicsFile> for Intrinsics {
    fn from(f: IntrinsicsFile) -> Self {
        Self {
            width: f.width,
            height: f.height,
            fx: f.fx,
            fy: f.fy,
            cx: f.cx + 0.5,
            cy: f.cy + 0.5,
        }
    }
}

impl From<Intrinsics> for IntrinsicsFile {
    fn from(k: Intrinsics) -> Self {
        Self {
            width: k.width,
            height: k.height,
            fx: k.fx,
            fy: k.fy,
            cx: k.cx - 0.5,
            cy: k.cy - 0.5,
        }
    }
}

impl Intrinsics {
    /// Intrinsics for a given size and horizontal field of view, principal point centred.
    pub fn from_hfov(width: u32, height: u32, hfov_rad: f64) -> Self {
        let fx = f64::from(width) / 2.0 / (hfov_rad / 2.0).tan();
        Self {
            width,
            height,
            fx,
            fy: fx,
            cx: f64::from(width) / 2.0,
            cy: f64::from(height) / 2.0,
        }
    }

    /// Checks that the intrinsics describe a real camera.
    pub fn validate(&self) -> Result<(), VisionError> {
        if self.width == 0 || self.height == 0 {
            return Err(VisionError::Intrinsics(format!(
                "size {}x{} is empty",
                self.width, self.height
            )));
        }
        for (name, v) in [("fx", self.fx), ("fy", self.fy)] {
            if !v.is_finite() || v <= 0.0 {
                return Err(VisionError::Intrinsics(format!(
                    "{name} = {v:?} must be > 0"
                )));
            }
        }
        for (name, v, size) in [("cx", self.cx, self.width), ("cy", self.cy, self.height)] {
            // Named as the file writes it (pixel centres at integers).
            let file_v = v - 0.5;
            if !v.is_finite() || !(0.0..=f64::from(size)).contains(&v) {
                return Err(VisionError::Intrinsics(format!(
                    "{name} = {file_v:?} must lie in the image, -0.5..={} px",
                    f64::from(size) - 0.5
                )));
            }
        }
        for (name, f, size) in [("fx", self.fx, self.width), ("fy", self.fy, self.height)] {
            let fov_deg = 2.0 * (f64::from(size) / (2.0 * f)).atan().to_degrees();
            if !(MIN_FOV_DEG..=MAX_FOV_DEG).contains(&fov_deg) {
                return Err(VisionError::Intrinsics(format!(
                    "{name} = {f:?} px gives a {fov_deg:.3}° field of view over {size} px; \
                     a depth camera has {MIN_FOV_DEG}–{MAX_FOV_DEG}°"
                )));
            }
        }
        Ok(())
    }

    /// The same camera with the image scaled by `factor` (e.g. 0.5 halves the resolution).
    pub fn scaled(&self, factor: f64) -> Self {
        Self {
            width: (f64::from(self.width) * factor).round() as u32,
            height: (f64::from(self.height) * factor).round() as u32,
            fx: self.fx * factor,
            fy: self.fy * factor,
            cx: self.cx * factor,
            cy: self.cy * factor,
        }
    }

    /// 3-D point in the camera frame of pixel (u, v) (continuous coordinates) at depth `z_m`.
    #[inline]
    pub fn deproject(&self, u: f64, v: f64, z_m: f64) -> Point3<f64> {
        Point3::new(
            (u - self.cx) / self.fx * z_m,
            (v - self.cy) / self.fy * z_m,
            z_m,
        )
    }

    /// 3-D point of the centre of pixel (col, row) at depth `z_m`.
    #[inline]
    pub fn deproject_pixel(&self, col: u32, row: u32, z_m: f64) -> Point3<f64> {
        self.deproject(f64::from(col) + 0.5, f64::from(row) + 0.5, z_m)
    }

    /// Unnormalised ray direction (z = 1) through the centre of pixel (col, row).
    #[inline]
    pub fn ray(&self, col: u32, row: u32) -> Vector3<f64> {
        Vector3::new(
            (f64::from(col) + 0.5 - self.cx) / self.fx,
            (f64::from(row) + 0.5 - self.cy) / self.fy,
            1.0,
        )
    }

    /// Continuous pixel coordinates (u, v) of a camera-frame point, `None` behind the camera.
    #[inline]
    pub fn project(&self, p: &Point3<f64>) -> Option<(f64, f64)> {
        if p.z <= 1e-9 {
            return None;
        }
        Some((self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy))
    }

    /// Integer pixel containing a camera-frame point, `None` outside the image.
    pub fn pixel_of(&self, p: &Point3<f64>) -> Option<(u32, u32)> {
        let (u, v) = self.project(p)?;
        if u < 0.0 || v < 0.0 || u >= f64::from(self.width) || v >= f64::from(self.height) {
            return None;
        }
        Some((u as u32, v as u32))
    }

    /// The 3x3 matrix K, row-major, in OpenCV's convention (BOP's `cam_K`).
    pub fn k_row_major(&self) -> [f64; 9] {
        let f = IntrinsicsFile::from(*self);
        [f.fx, 0.0, f.cx, 0.0, f.fy, f.cy, 0.0, 0.0, 1.0]
    }
}

/// The bin as the grasp estimator's collision check sees it.
///
/// `camera_T_bin` places the bin frame: origin at the centre of the inner floor,
/// z up out of the bin, x along `inner_length_m`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)] // frame names follow the project convention
pub struct BinGeometry {
    /// Pose of the bin frame in the camera frame.
    pub camera_T_bin: PoseJson,
    /// Inner length along bin x, metres.
    pub inner_length_m: f64,
    /// Inner width along bin y, metres.
    pub inner_width_m: f64,
    /// Wall height above the inner floor, metres.
    pub wall_height_m: f64,
    /// Wall thickness, metres.
    pub wall_thickness_m: f64,
}

/// The camera JSON file read by `ballista grasp` (documented in docs/vision.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)] // frame names follow the project convention
pub struct CameraInfo {
    /// Pinhole intrinsics.
    pub intrinsics: Intrinsics,
    /// Metres per depth PNG unit divided by 1000: 1.0 = mm, 0.1 = 0.1 mm (BOP's `depth_scale`).
    pub depth_scale_mm: f64,
    /// Camera pose in the robot base frame, from hand-eye calibration, if known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base_T_camera: Option<PoseJson>,
    /// The bin, if picking from one (enables the wall collision check).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bin: Option<BinGeometry>,
}

impl CameraInfo {
    /// Reads and validates a camera JSON file.
    pub fn read(path: &Path) -> Result<Self, VisionError> {
        let text = std::fs::read_to_string(path).map_err(|e| VisionError::io(path, e))?;
        let info: Self = serde_json::from_str(&text).map_err(|source| VisionError::Json {
            path: path.into(),
            source,
        })?;
        info.validate().map_err(|e| e.in_file(path))?;
        Ok(info)
    }

    /// Writes the camera JSON file.
    pub fn write(&self, path: &Path) -> Result<(), VisionError> {
        let text = serde_json::to_string_pretty(self).expect("camera info serialises");
        std::fs::write(path, text).map_err(|e| VisionError::io(path, e))
    }

    /// Checks intrinsics, depth scale and transforms.
    pub fn validate(&self) -> Result<(), VisionError> {
        self.intrinsics.validate()?;
        if !DEPTH_SCALE_MM_RANGE.contains(&self.depth_scale_mm) {
            return Err(VisionError::CameraField {
                name: "depth_scale_mm".into(),
                reason: format!(
                    "{:?} must be {}..={} mm per unit (1 = mm, 0.1 = 0.1 mm)",
                    self.depth_scale_mm,
                    DEPTH_SCALE_MM_RANGE.start(),
                    DEPTH_SCALE_MM_RANGE.end()
                ),
            });
        }
        if let Some(p) = &self.base_T_camera {
            p.to_isometry("base_T_camera")?;
        }
        if let Some(b) = &self.bin {
            b.camera_T_bin.to_isometry("bin.camera_T_bin")?;
            for (name, v) in [
                ("bin.inner_length_m", b.inner_length_m),
                ("bin.inner_width_m", b.inner_width_m),
                ("bin.wall_height_m", b.wall_height_m),
                ("bin.wall_thickness_m", b.wall_thickness_m),
            ] {
                if !v.is_finite() || v <= 0.0 {
                    return Err(VisionError::CameraField {
                        name: name.into(),
                        reason: format!("{v:?} must be > 0"),
                    });
                }
            }
        }
        Ok(())
    }

    /// `base_T_camera` as an isometry, identity when not calibrated.
    pub fn base_t_camera(&self) -> Isometry3<f64> {
        self.base_T_camera
            .as_ref()
            .and_then(|p| p.to_isometry("base_T_camera").ok())
            .unwrap_or_else(Isometry3::identity)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera_json(intrinsics: &str, extra: &str) -> String {
        format!(r#"{{"intrinsics": {intrinsics}, "depth_scale_mm": 1.0{extra}}}"#)
    }

    const K: &str = r#"{"width": 640, "height": 480, "fx": 600, "fy": 600, "cx": 320, "cy": 240}"#;

    fn check(text: &str) -> Result<CameraInfo, VisionError> {
        let info: CameraInfo = serde_json::from_str(text).map_err(|source| VisionError::Json {
            path: "cam.json".into(),
            source,
        })?;
        info.validate()?;
        Ok(info)
    }

    #[test]
    fn a_plain_camera_file_is_accepted() {
        assert!(check(&camera_json(K, "")).is_ok());
    }

    /// Files hold OpenCV's convention, as BOP's toolkit back-projects depth
    /// (`X = (u − cx)·Z/fx` over `u = 0, 1, …`): pixel centres at integers.
    #[test]
    fn files_put_pixel_centres_at_integers_as_opencv_and_bop_do() {
        let info = check(&camera_json(K, "")).unwrap();
        let k = info.intrinsics;
        let m = k.k_row_major();
        assert_eq!((m[2], m[5]), (320.0, 240.0), "as written in the file");
        for (col, row) in [(0u32, 0u32), (320, 240), (639, 479), (17, 400)] {
            let z = 1.25;
            let p = k.deproject_pixel(col, row, z);
            let bop = Point3::new(
                (f64::from(col) - m[2]) * z / m[0],
                (f64::from(row) - m[5]) * z / m[4],
                z,
            );
            assert!((p - bop).norm() < 1e-12, "{col},{row}: {p} vs {bop}");
            assert_eq!(k.pixel_of(&p), Some((col, row)));
        }
        // Written back, the file reads the same.
        let text = serde_json::to_string(&k).unwrap();
        let again: Intrinsics = serde_json::from_str(&text).unwrap();
        assert_eq!(again, k);
        assert!(text.contains(r#""cx":320.0"#), "{text}");
        // A centred camera of even width has its principal point between
        // the two middle pixels.
        let c = Intrinsics::from_hfov(640, 480, 1.0);
        assert_eq!(c.k_row_major()[2], 319.5);
    }

    #[test]
    fn a_principal_point_outside_the_image_or_an_absurd_focal_length_is_refused() {
        for (k, needle) in [
            (K.replace("\"cx\": 320", "\"cx\": -1e6"), "cx = -1000000"),
            (K.replace("\"cy\": 240", "\"cy\": 481"), "cy = 481"),
            (K.replace("\"fx\": 600", "\"fx\": 1e300"), "field of view"),
            (K.replace("\"fy\": 600", "\"fy\": 1e-300"), "field of view"),
        ] {
            let e = check(&camera_json(&k, "")).unwrap_err().to_string();
            assert!(e.contains(needle), "{e}");
        }
    }

    #[test]
    fn a_depth_scale_out_of_range_is_refused_by_name() {
        for scale in ["0", "1e6", "1e-300"] {
            let text = camera_json(K, "").replace("1.0}", &format!("{scale}}}"));
            let e = check(&text).unwrap_err().to_string();
            assert!(e.contains("`depth_scale_mm`"), "{e}");
        }
    }

    #[test]
    fn a_misspelt_field_is_refused_not_ignored() {
        for (extra, field) in [
            (r#", "Bin": {}"#, "Bin"),
            (r#", "base_T_Camera": {}"#, "base_T_Camera"),
        ] {
            let e = check(&camera_json(K, extra)).unwrap_err().to_string();
            assert!(e.contains(&format!("unknown field `{field}`")), "{e}");
        }
    }

    #[test]
    fn a_rejected_file_is_named_in_the_error() {
        let dir = std::env::temp_dir().join(format!("ballista-cam-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("cam.json");
        std::fs::write(&p, camera_json(&K.replace("\"fx\": 600", "\"fx\": 0"), "")).unwrap();
        let e = CameraInfo::read(&p).unwrap_err().to_string();
        assert!(
            e.starts_with(&format!("{}: invalid intrinsics: fx = 0", p.display())),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
