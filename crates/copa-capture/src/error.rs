//! The error type of copa-capture.

use std::path::PathBuf;

/// A capture that cannot be read, with the file and the field or element at fault.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CaptureError {
    /// A file or folder could not be opened or read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// `camera.json` (or another JSON file) is not valid JSON or does not match the schema.
    #[error("{}: {message}", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// What the parser said, with line and column.
        message: String,
    },
    /// A field has a value that is not allowed.
    #[error("{}: field `{field}`: {why}", path.display())]
    Field {
        /// The file.
        path: PathBuf,
        /// The field, as a dotted path (`world_from_camera.R_row_major`).
        field: String,
        /// What is wrong with it.
        why: String,
    },
    /// An image file could not be decoded or has an unsupported pixel format.
    #[error("{}: {message}", path.display())]
    Image {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// A `.npy` array could not be read or has an unsupported type or shape.
    #[error("{}: {message}", path.display())]
    Npy {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// An image's size differs from the camera's.
    #[error("{}: image is {got}, but the camera is {expected}", path.display())]
    Size {
        /// The file.
        path: PathBuf,
        /// Size from the camera.
        expected: String,
        /// Size of the image.
        got: String,
    },
    /// The capture has no frame of that name.
    #[error("{}: no frame `{frame}` (frames: {available})", dir.display())]
    MissingFrame {
        /// The capture folder.
        dir: PathBuf,
        /// The frame asked for.
        frame: String,
        /// The frames that exist.
        available: String,
    },
    /// A geometric computation on the capture failed.
    #[error(transparent)]
    Geom(#[from] copa_geom::GeomError),
}
