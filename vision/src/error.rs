//! Typed errors of the vision layer.

use std::path::PathBuf;

/// Everything that can go wrong reading, generating or estimating.
#[derive(Debug, thiserror::Error)]
pub enum VisionError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A JSON file did not parse or did not match the documented schema.
    #[error("{path}: invalid JSON: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// The parser error.
        source: serde_json::Error,
    },
    /// A file that parsed but whose content is rejected.
    #[error("{path}: {error}")]
    InFile {
        /// The file.
        path: PathBuf,
        /// What is wrong in it.
        error: Box<VisionError>,
    },
    /// An image could not be decoded or encoded.
    #[error("{path}: image error: {message}")]
    Image {
        /// The file.
        path: PathBuf,
        /// What the codec said.
        message: String,
    },
    /// Camera intrinsics that cannot describe a camera.
    #[error("invalid intrinsics: {0}")]
    Intrinsics(String),
    /// Another field of the camera file out of range.
    #[error("invalid camera field `{name}`: {reason}")]
    CameraField {
        /// Which field.
        name: String,
        /// Why it is rejected.
        reason: String,
    },
    /// A depth image whose size or values do not fit what was asked.
    #[error("invalid depth image: {0}")]
    Depth(String),
    /// A pose or transform that is not finite or not a rotation.
    #[error("invalid transform `{name}`: {reason}")]
    Transform {
        /// Which transform.
        name: String,
        /// Why it is rejected.
        reason: String,
    },
    /// A scene or preset parameter out of range.
    #[error("invalid scene parameter `{name}`: {reason}")]
    SceneParameter {
        /// Which parameter.
        name: String,
        /// Why it is rejected.
        reason: String,
    },
    /// A file whose top level is not the layout its format asks for.
    #[error("{0}")]
    Layout(String),
    /// A detection box that is outside the image or malformed.
    #[error("detection {index}: {reason}")]
    Detection {
        /// Index in the detections list.
        index: usize,
        /// Why it is rejected.
        reason: String,
    },
}

impl VisionError {
    /// Wraps an I/O error with the file it concerns.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }

    /// Names the file a content error was found in.
    pub fn in_file(self, path: impl Into<PathBuf>) -> Self {
        Self::InFile {
            path: path.into(),
            error: Box::new(self),
        }
    }
}
