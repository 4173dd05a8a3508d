//! The error type of copa-perception.

use std::path::PathBuf;

/// Input that copa-perception cannot use, with the file, element and value at fault.
///
/// Numerical outcomes (no object found, no grasp survived) are not errors: they come back as empty
/// results or status values.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PerceptionError {
    /// A file or folder could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// An image could not be decoded or encoded, or has a pixel format that is not supported.
    #[error("{}: {message}", path.display())]
    Image {
        /// The file (or a name for an in-memory image).
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A JSON file is malformed or does not follow the expected schema.
    #[error("{}: {message}", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// What the parser said (with line and column) or which field is wrong.
        message: String,
    },
    /// A COCO run-length encoding is invalid.
    #[error("{}: annotation {index}: {why}", path.display())]
    Rle {
        /// The file.
        path: PathBuf,
        /// Index of the annotation in the file.
        index: usize,
        /// What is wrong with it.
        why: String,
    },
    /// A `.npy` array has the wrong type or shape, or holds a non-finite or invalid value.
    #[error("{}: {message}", path.display())]
    Npy {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Two inputs that must have the same size do not.
    #[error("{what}: expected {expected}, got {got}")]
    Size {
        /// What was compared.
        what: String,
        /// The size expected.
        expected: String,
        /// The size given.
        got: String,
    },
    /// A setting is outside its allowed range.
    #[error("{what} = {value} is invalid: {why}")]
    InvalidParameter {
        /// The setting.
        what: String,
        /// Its value.
        value: f64,
        /// The rule it breaks.
        why: String,
    },
    /// A geometric computation rejected its input.
    #[error(transparent)]
    Geom(#[from] copa_geom::GeomError),
    /// A capture file could not be read.
    #[error(transparent)]
    Capture(#[from] copa_capture::CaptureError),
    /// A robot description or collision-sphere file could not be read, or joint values do not fit
    /// the robot.
    #[error(transparent)]
    Robot(#[from] copa_robot::RobotError),
    /// A robot model and its collision spheres or joint state do not fit together.
    #[error("robot {robot}: {message}")]
    Arm {
        /// The robot's name.
        robot: String,
        /// What does not fit (the link or joint named).
        message: String,
    },
}

/// Checks that a setting is finite and strictly positive.
pub(crate) fn positive(what: &str, value: f64) -> Result<(), PerceptionError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(PerceptionError::InvalidParameter {
            what: what.to_string(),
            value,
            why: "must be finite and positive".into(),
        })
    }
}
