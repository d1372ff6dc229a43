//! Depth images (f32 metres, 16-bit PNG in mm or 0.1 mm) and point clouds.

use crate::camera::Intrinsics;
use crate::error::VisionError;
use nalgebra::Point3;
use std::path::Path;

/// A depth image: z along the optical axis in metres, `0.0` where the sensor saw nothing.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Row-major depth in metres; 0.0 = missing.
    pub data_m: Vec<f32>,
}

impl DepthImage {
    /// An image with every pixel missing.
    pub fn empty(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            data_m: vec![0.0; width as usize * height as usize],
        }
    }

    /// Wraps a buffer, checking its length and values (finite, ≥ 0).
    pub fn from_vec(width: u32, height: u32, data_m: Vec<f32>) -> Result<Self, VisionError> {
        if data_m.len() != width as usize * height as usize {
            return Err(VisionError::Depth(format!(
                "{} values for a {width}x{height} image",
                data_m.len()
            )));
        }
        if let Some(i) = data_m.iter().position(|z| !z.is_finite() || *z < 0.0) {
            return Err(VisionError::Depth(format!(
                "pixel ({}, {}) has depth {} m",
                i % width as usize,
                i / width as usize,
                data_m[i]
            )));
        }
        Ok(Self {
            width,
            height,
            data_m,
        })
    }

    /// Depth at (col, row) in metres, 0.0 if missing.
    #[inline]
    pub fn at(&self, col: u32, row: u32) -> f32 {
        self.data_m[row as usize * self.width as usize + col as usize]
    }

    /// Checks that the image has the camera's size.
    pub fn check_size(&self, k: &Intrinsics) -> Result<(), VisionError> {
        if self.width != k.width || self.height != k.height {
            return Err(VisionError::Depth(format!(
                "image is {}x{} but the camera is {}x{}",
                self.width, self.height, k.width, k.height
            )));
        }
        Ok(())
    }

    /// Quantises to 16-bit units of `scale_mm` millimetres (1.0 = mm, 0.1 = 0.1 mm).
    ///
    /// Depths beyond the 16-bit range become missing (0) rather than wrapping.
    pub fn to_u16(&self, scale_mm: f64) -> Vec<u16> {
        self.data_m
            .iter()
            .map(|&z| {
                let units = (f64::from(z) * 1000.0 / scale_mm).round();
                if z > 0.0 && units <= f64::from(u16::MAX) {
                    units as u16
                } else {
                    0
                }
            })
            .collect()
    }

    /// Builds an image from 16-bit units of `scale_mm` millimetres.
    pub fn from_u16(width: u32, height: u32, units: &[u16], scale_mm: f64) -> Self {
        Self {
            width,
            height,
            data_m: units
                .iter()
                .map(|&u| (f64::from(u) * scale_mm / 1000.0) as f32)
                .collect(),
        }
    }

    /// Writes a 16-bit grayscale PNG in units of `scale_mm` millimetres.
    pub fn write_png(&self, path: &Path, scale_mm: f64) -> Result<(), VisionError> {
        let buf = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(
            self.width,
            self.height,
            self.to_u16(scale_mm),
        )
        .expect("buffer length matches size");
        buf.save(path).map_err(|e| VisionError::Image {
            path: path.into(),
            message: e.to_string(),
        })
    }

    /// Reads a 16-bit grayscale PNG in units of `scale_mm` millimetres. The
    /// format is read from the file's content, not its name; any other pixel
    /// format (8-bit, colour, alpha) is refused, as its units are not depth.
    pub fn read_png(path: &Path, scale_mm: f64) -> Result<Self, VisionError> {
        let image_error = |message: String| VisionError::Image {
            path: path.into(),
            message,
        };
        let img = image::ImageReader::open(path)
            .map_err(|e| VisionError::io(path, e))?
            .with_guessed_format()
            .map_err(|e| VisionError::io(path, e))?
            .decode()
            .map_err(|e| image_error(e.to_string()))?;
        match img {
            image::DynamicImage::ImageLuma16(g) => {
                let d = Self::from_u16(g.width(), g.height(), g.as_raw(), scale_mm);
                if let Some(i) = d.data_m.iter().position(|z| !z.is_finite()) {
                    return Err(image_error(format!(
                        "unit {} at pixel {i} × {scale_mm} mm is not a finite depth",
                        g.as_raw()[i]
                    )));
                }
                Ok(d)
            }
            other => Err(image_error(format!(
                "depth PNG must be 16-bit grayscale, found {:?}",
                other.color()
            ))),
        }
    }

    /// Camera-frame points of every valid pixel.
    pub fn point_cloud(&self, k: &Intrinsics) -> Vec<Point3<f64>> {
        let mut out = Vec::new();
        for row in 0..self.height {
            for col in 0..self.width {
                let z = self.at(col, row);
                if z > 0.0 {
                    out.push(k.deproject_pixel(col, row, f64::from(z)));
                }
            }
        }
        out
    }

    /// Number of valid (non-missing) pixels.
    pub fn valid_count(&self) -> usize {
        self.data_m.iter().filter(|z| **z > 0.0).count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn png_round_trip_keeps_depth_within_half_a_unit() {
        let mut d = DepthImage::empty(7, 5);
        for (i, z) in d.data_m.iter_mut().enumerate() {
            *z = 0.5 + i as f32 * 0.0123;
        }
        d.data_m[3] = 0.0;
        let dir = std::env::temp_dir().join(format!("ballista-depth-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for scale_mm in [1.0, 0.1] {
            let p = dir.join(format!("d{scale_mm}.png"));
            d.write_png(&p, scale_mm).unwrap();
            let back = DepthImage::read_png(&p, scale_mm).unwrap();
            assert_eq!(back.data_m[3], 0.0);
            for (a, b) in d.data_m.iter().zip(&back.data_m) {
                assert!(
                    (a - b).abs() as f64 <= scale_mm / 2000.0 + 1e-6,
                    "{a} vs {b}"
                );
            }
        }
    }

    #[test]
    fn an_8_bit_png_is_refused_and_the_format_comes_from_the_content() {
        let dir = std::env::temp_dir().join(format!("ballista-depth8-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p8 = dir.join("gray8.png");
        image::GrayImage::from_pixel(4, 3, image::Luma([200u8]))
            .save(&p8)
            .unwrap();
        let e = DepthImage::read_png(&p8, 1.0).unwrap_err();
        assert!(
            e.to_string().contains("must be 16-bit grayscale, found L8"),
            "{e}"
        );
        // A 16-bit PNG without the .png suffix still reads.
        let named = dir.join("d.png");
        DepthImage::from_vec(4, 3, vec![0.8; 12])
            .unwrap()
            .write_png(&named, 1.0)
            .unwrap();
        let bare = dir.join("depth-without-suffix");
        std::fs::copy(&named, &bare).unwrap();
        let d = DepthImage::read_png(&bare, 1.0).unwrap();
        assert_eq!((d.width, d.height, d.data_m[5]), (4, 3, 0.8));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn depth_beyond_16_bit_range_becomes_missing_not_wrapped() {
        let d = DepthImage::from_vec(2, 1, vec![7.0, 1.0]).unwrap();
        assert_eq!(d.to_u16(0.1), vec![0, 10000]);
    }

    #[test]
    fn non_finite_depth_is_rejected_with_its_pixel() {
        let e = DepthImage::from_vec(2, 2, vec![1.0, 1.0, f32::NAN, 1.0]).unwrap_err();
        assert!(e.to_string().contains("(0, 1)"), "{e}");
    }

    #[test]
    fn point_cloud_deprojects_back_onto_its_pixels() {
        let k = Intrinsics::from_hfov(64, 48, 1.0);
        let mut d = DepthImage::empty(64, 48);
        d.data_m[10 * 64 + 20] = 0.8;
        let pts = d.point_cloud(&k);
        assert_eq!(pts.len(), 1);
        assert_eq!(k.pixel_of(&pts[0]), Some((20, 10)));
        assert!((pts[0].z - 0.8).abs() < 1e-6);
    }
}
