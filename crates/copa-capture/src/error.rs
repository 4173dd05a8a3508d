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
    /// An MCAP file is truncated or corrupt (bad magic, bad record, bad chunk).
    #[error("{}: not a readable MCAP file: {message}", path.display())]
    Mcap {
        /// The file.
        path: PathBuf,
        /// What the MCAP reader said.
        message: String,
    },
    /// A message of a known schema could not be decoded.
    #[error("{}: topic `{topic}` ({schema}) message at {log_time_ns} ns: byte {offset}: {why}", path.display())]
    Decode {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// The schema name and message encoding, `sensor_msgs/msg/Image in cdr`.
        schema: String,
        /// The message's log time.
        log_time_ns: u64,
        /// Byte offset in the message where decoding failed.
        offset: usize,
        /// What was wrong.
        why: String,
    },
    /// A topic of a known schema uses a message encoding copa cannot decode.
    #[error("{}: topic `{topic}` ({schema}) has message encoding `{found}`, expected {expected}", path.display())]
    UnknownEncoding {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// The schema name.
        schema: String,
        /// The encoding found.
        found: String,
        /// The encodings copa reads for this schema.
        expected: &'static str,
    },
    /// A pixel format, compression or distortion model copa does not read.
    #[error("{}: topic `{topic}`: {what}", path.display())]
    Unsupported {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// What is unsupported and what is expected instead.
        what: String,
    },
    /// The capture has no usable camera (no image topics, or the named topics are absent or empty).
    #[error("{}: {why}; topics found: {found}", path.display())]
    NoCamera {
        /// The file.
        path: PathBuf,
        /// What was looked for.
        why: String,
        /// The topics in the file with their schemas and message counts.
        found: String,
    },
    /// A camera's calibration is missing or unusable.
    #[error("{}: camera `{camera}`: no usable camera info: {why}", path.display())]
    CameraInfo {
        /// The file.
        path: PathBuf,
        /// The camera (its colour or depth topic).
        camera: String,
        /// What was expected and what was found.
        why: String,
    },
    /// No colour/depth pair (or frame) within the time tolerance.
    #[error("{}: topic `{topic}`: no message within {tolerance_s} s of {time_ns} ns (nearest is {nearest_s} s away)", path.display())]
    NoFrameNear {
        /// The file.
        path: PathBuf,
        /// The topic searched.
        topic: String,
        /// The time wanted.
        time_ns: u64,
        /// The tolerance, seconds.
        tolerance_s: f64,
        /// Distance to the nearest message, seconds (infinite when the topic is empty).
        nearest_s: f64,
    },
    /// Colour and registered depth images differ in size.
    #[error("{}: colour `{color_topic}` is {}x{}, but registered depth `{depth_topic}` is {}x{}", path.display(), color.0, color.1, depth.0, depth.1)]
    ImageSizes {
        /// The file.
        path: PathBuf,
        /// The colour topic.
        color_topic: String,
        /// The colour size, `(width, height)`.
        color: (usize, usize),
        /// The depth topic.
        depth_topic: String,
        /// The depth size, `(width, height)`.
        depth: (usize, usize),
    },
    /// The TF tree does not connect two frames.
    #[error("{}: no transform from `{from}` to `{to}` in the TF tree (frames: {known})", path.display())]
    NoTransform {
        /// The file.
        path: PathBuf,
        /// The frame transformed from (a camera's optical frame).
        from: String,
        /// The frame asked for (the world frame).
        to: String,
        /// The frames the tree knows, with their parents.
        known: String,
    },
    /// An output file could not be written.
    #[error("{}: cannot write: {message}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// A geometric computation on the capture failed.
    #[error(transparent)]
    Geom(#[from] copa_geom::GeomError),
}

/// A message that could not be decoded: the byte offset and what was wrong there.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("byte {offset}: {why}")]
pub struct WireError {
    /// Byte offset in the message.
    pub offset: usize,
    /// What was wrong.
    pub why: String,
}
