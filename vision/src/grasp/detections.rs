//! External detections (e.g. from YOLO or Mask R-CNN) as JSON boxes with classes.

use crate::error::VisionError;
use crate::scene::objects::ObjectClass;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// One detected object.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Detection {
    /// Detected class; `None` lets the estimator classify from geometry.
    #[serde(default)]
    pub class: Option<ObjectClass>,
    /// Box [x, y, width, height] in pixels, top-left origin.
    pub bbox_px: [f64; 4],
    /// Detector confidence in [0, 1].
    #[serde(default = "default_score")]
    pub score: f64,
}

fn default_score() -> f64 {
    1.0
}

/// The detections JSON file: `{"detections": [...]}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Detections {
    /// The boxes.
    pub detections: Vec<Detection>,
}

impl Detections {
    /// Reads a detections file and checks every box against the image size.
    pub fn read(path: &Path, width: u32, height: u32) -> Result<Self, VisionError> {
        let text = std::fs::read_to_string(path).map_err(|e| VisionError::io(path, e))?;
        let d = Self::parse(&text).map_err(|e| match e {
            VisionError::Json { source, .. } => VisionError::Json {
                path: path.into(),
                source,
            },
            other => other.in_file(path),
        })?;
        d.validate(width, height).map_err(|e| e.in_file(path))?;
        Ok(d)
    }

    /// Parses detections JSON text. A bare list of boxes (valid JSON whose
    /// top level is an array) is refused with the layout it needs, not
    /// serde's "invalid type: map, expected a sequence"; a JSON error's
    /// path is left empty for [`Self::read`] to fill in.
    fn parse(text: &str) -> Result<Self, VisionError> {
        if matches!(
            serde_json::from_str::<serde_json::Value>(text),
            Ok(serde_json::Value::Array(_))
        ) {
            return Err(VisionError::Layout(
                "the file holds a bare list; detections are an object \
                 {\"detections\": [...]} (wrap the list in it)"
                    .into(),
            ));
        }
        serde_json::from_str(text).map_err(|source| VisionError::Json {
            path: std::path::PathBuf::new(),
            source,
        })
    }

    /// Rejects boxes that are not finite, empty, or outside the image.
    pub fn validate(&self, width: u32, height: u32) -> Result<(), VisionError> {
        for (index, det) in self.detections.iter().enumerate() {
            let [x, y, w, h] = det.bbox_px;
            let bad = |reason: String| VisionError::Detection { index, reason };
            if det.bbox_px.iter().any(|v| !v.is_finite()) {
                return Err(bad("box has a non-finite coordinate".into()));
            }
            if w <= 0.0 || h <= 0.0 {
                return Err(bad(format!("box size {w}x{h} is empty")));
            }
            if x < 0.0 || y < 0.0 || x + w > f64::from(width) || y + h > f64::from(height) {
                return Err(bad(format!(
                    "box [{x}, {y}, {w}, {h}] leaves the {width}x{height} image"
                )));
            }
            if !(0.0..=1.0).contains(&det.score) {
                return Err(bad(format!("score {} is outside [0, 1]", det.score)));
            }
        }
        Ok(())
    }
}

impl Detection {
    /// True when pixel (col, row) lies inside the box.
    pub fn contains(&self, col: u32, row: u32) -> bool {
        let [x, y, w, h] = self.bbox_px;
        let (c, r) = (f64::from(col) + 0.5, f64::from(row) + 0.5);
        c >= x && c < x + w && r >= y && r < y + h
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_box_leaving_the_image_is_rejected_with_its_index() {
        let d: Detections = serde_json::from_str(
            r#"{"detections": [{"class": "can", "bbox_px": [10, 10, 20, 20]},
                               {"bbox_px": [630, 10, 20, 20], "score": 0.5}]}"#,
        )
        .unwrap();
        assert_eq!(d.detections[0].score, 1.0);
        assert_eq!(d.detections[1].class, None);
        let e = d.validate(640, 480).unwrap_err();
        assert!(e.to_string().starts_with("detection 1:"), "{e}");
        assert!(d.validate(700, 480).is_ok());
    }

    #[test]
    fn a_misspelt_field_is_a_json_error_not_ignored() {
        let e = serde_json::from_str::<Detections>(
            r#"{"detections": [{"clas": "can", "bbox_px": [0, 0, 1, 1]}]}"#,
        )
        .unwrap_err();
        assert!(e.to_string().contains("unknown field `clas`"), "{e}");
    }

    #[test]
    fn a_bare_list_of_boxes_is_refused_with_the_layout_it_needs() {
        let dir = std::env::temp_dir().join(format!("ballista-detlist-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("boxes.json");
        std::fs::write(&path, r#"[{"class": "can", "bbox_px": [0, 0, 1, 1]}]"#).unwrap();
        let e = Detections::read(&path, 640, 480).unwrap_err().to_string();
        assert!(
            e.starts_with(&format!("{}: the file holds a bare list", path.display())),
            "{e}"
        );
        assert!(e.contains(r#"{"detections": [...]}"#), "{e}");
        // A cut-off list, or one with a trailing comma, is corrupt JSON, and
        // a list of lists is not taken for the object.
        for text in [r#"[{"bbox_px": [0, 0, 1, 1]},]"#, r#"[{"bbox_px": [0, 0"#] {
            std::fs::write(&path, text).unwrap();
            let e = Detections::read(&path, 640, 480).unwrap_err().to_string();
            assert!(
                e.starts_with(&format!("{}: invalid JSON", path.display())),
                "{e}"
            );
        }
        std::fs::write(&path, r#"[[{"bbox_px": [0, 0, 1, 1]}]]"#).unwrap();
        let e = Detections::read(&path, 640, 480).unwrap_err().to_string();
        assert!(e.contains("bare list"), "{e}");
        // Corrupt JSON stays a JSON error naming the file.
        std::fs::write(&path, r#"{"detections": [{"bbox_px": [0, 0, 1"#).unwrap();
        let e = Detections::read(&path, 640, 480).unwrap_err().to_string();
        assert!(
            e.starts_with(&format!("{}: invalid JSON", path.display())),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn an_unknown_class_is_a_json_error() {
        assert!(serde_json::from_str::<Detections>(
            r#"{"detections": [{"class": "cat", "bbox_px": [0, 0, 1, 1]}]}"#
        )
        .is_err());
    }
}
