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
    /// An MCAP record whose framing is broken: a length that runs past the end of its record,
    /// chunk or file, a chunk with an unknown compression or an absurd uncompressed size, or a
    /// record that names a schema or channel the file never defines. Found before the record is
    /// parsed, so a corrupt length never becomes an allocation.
    #[error("{}: corrupt MCAP {kind} record at {}: {why}", path.display(), record_place(*offset, *chunk_offset))]
    McapRecord {
        /// The file.
        path: PathBuf,
        /// Byte offset in the file of the record, or of the chunk that holds it.
        offset: u64,
        /// For a record inside a chunk: its byte offset in the chunk's uncompressed records.
        chunk_offset: Option<u64>,
        /// The record kind (`schema`, `channel`, `message`, `chunk`, ...).
        kind: &'static str,
        /// What is wrong, with the lengths claimed and available.
        why: String,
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
    /// The TF tree connects two frames, but an edge on the way has no sample near enough in time.
    #[error("{}: no transform from `{from}` to `{to}` at {} ns: the edge `{}` -> `{}` is sampled from {} to {} ns, {:.3} s away (more than the tolerance of {} s)", path.display(), gap.time_ns, gap.parent, gap.child, gap.first_ns, gap.last_ns, gap.gap_s, gap.tolerance_s)]
    TfOutOfRange {
        /// The file.
        path: PathBuf,
        /// The frame transformed from.
        from: String,
        /// The frame asked for.
        to: String,
        /// The edge without a near sample and how far the time lies from its samples.
        gap: Box<TfGap>,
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

/// A TF edge that has no sample near the time of a lookup (see [`CaptureError::TfOutOfRange`]).
#[derive(Debug, Clone, PartialEq)]
pub struct TfGap {
    /// The edge's parent frame.
    pub parent: String,
    /// Its child frame.
    pub child: String,
    /// The time asked for, nanoseconds.
    pub time_ns: u64,
    /// The edge's first sample, nanoseconds.
    pub first_ns: u64,
    /// The edge's last sample, nanoseconds.
    pub last_ns: u64,
    /// How far outside the samples the time lies, seconds.
    pub gap_s: f64,
    /// The tolerance, seconds.
    pub tolerance_s: f64,
}

fn record_place(offset: u64, chunk_offset: Option<u64>) -> String {
    match chunk_offset {
        None => format!("byte {offset}"),
        Some(c) => format!("byte {c} of the records of the chunk at byte {offset}"),
    }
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
