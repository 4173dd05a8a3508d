//! Transport-independent forms of the messages a capture is made of.
//!
//! The ROS 2 CDR decoder ([`crate::cdr`]) and the Foxglove decoders ([`crate::foxglove`]) both produce
//! these, so everything downstream (topic discovery, frame pairing, the TF tree) sees one shape.
//! Times are nanoseconds since the Unix epoch (or since whatever clock the recorder used).

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};

/// An uncompressed image (`sensor_msgs/msg/Image`, `foxglove.RawImage`).
#[derive(Debug, Clone, PartialEq)]
pub struct ImageMsg {
    /// Acquisition time, nanoseconds.
    pub stamp_ns: u64,
    /// The optical frame of the camera.
    pub frame_id: String,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Pixel encoding (`rgb8`, `bgr8`, `rgba8`, `bgra8`, `mono8`, `16UC1`, `mono16`, `32FC1`).
    pub encoding: String,
    /// Whether multi-byte pixels are big-endian.
    pub is_bigendian: bool,
    /// Bytes per row (may include padding).
    pub step: u32,
    /// The pixels, `step * height` bytes.
    pub data: Vec<u8>,
}

/// A compressed image (`sensor_msgs/msg/CompressedImage`, `foxglove.CompressedImage`).
#[derive(Debug, Clone, PartialEq)]
pub struct CompressedImageMsg {
    /// Acquisition time, nanoseconds.
    pub stamp_ns: u64,
    /// The optical frame of the camera.
    pub frame_id: String,
    /// `jpeg`, `png`, or ROS's `"16UC1; compressedDepth png"` style descriptions.
    pub format: String,
    /// The compressed bytes.
    pub data: Vec<u8>,
}

/// Camera calibration (`sensor_msgs/msg/CameraInfo`, `foxglove.CameraCalibration`).
#[derive(Debug, Clone, PartialEq)]
pub struct CameraInfoMsg {
    /// Time, nanoseconds.
    pub stamp_ns: u64,
    /// The optical frame of the camera.
    pub frame_id: String,
    /// Image width the calibration is for.
    pub width: u32,
    /// Image height the calibration is for.
    pub height: u32,
    /// Distortion model name (`plumb_bob`, `rational_polynomial`, ...; may be empty).
    pub distortion_model: String,
    /// Distortion coefficients.
    pub d: Vec<f64>,
    /// Row-major 3x3 intrinsic matrix.
    pub k: [f64; 9],
    /// Row-major 3x3 rectification matrix.
    pub r: [f64; 9],
    /// Row-major 3x4 projection matrix.
    pub p: [f64; 12],
}

/// One transform: `parent_from_child` at a time (`geometry_msgs/msg/TransformStamped`,
/// `foxglove.FrameTransform`).
#[derive(Debug, Clone, PartialEq)]
pub struct TransformMsg {
    /// Time, nanoseconds.
    pub stamp_ns: u64,
    /// The parent frame.
    pub parent: String,
    /// The child frame.
    pub child: String,
    /// Translation of the child's origin in the parent frame, metres.
    pub translation: [f64; 3],
    /// Rotation, quaternion `x y z w` (not necessarily normalised on the wire).
    pub rotation_xyzw: [f64; 4],
}

impl TransformMsg {
    /// The transform as `parent_from_child`, or `None` when the quaternion is zero or not finite.
    pub fn isometry(&self) -> Option<Isometry3<f64>> {
        let [x, y, z, w] = self.rotation_xyzw;
        let q = Quaternion::new(w, x, y, z);
        let n = q.norm();
        if !(n.is_finite() && n > 1e-9) || self.translation.iter().any(|v| !v.is_finite()) {
            return None;
        }
        Some(Isometry3::from_parts(
            Translation3::from(Vector3::from(self.translation)),
            UnitQuaternion::from_quaternion(q),
        ))
    }

    /// A message for `parent_from_child`.
    pub fn from_isometry(
        stamp_ns: u64,
        parent: &str,
        child: &str,
        parent_from_child: &Isometry3<f64>,
    ) -> TransformMsg {
        let t = parent_from_child.translation.vector;
        let q = parent_from_child.rotation;
        TransformMsg {
            stamp_ns,
            parent: parent.into(),
            child: child.into(),
            translation: [t.x, t.y, t.z],
            rotation_xyzw: [q.i, q.j, q.k, q.w],
        }
    }
}

/// Joint positions of a robot (`sensor_msgs/msg/JointState`). Radians or metres per joint.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct JointStateMsg {
    /// Time, nanoseconds.
    pub stamp_ns: u64,
    /// Joint names.
    pub name: Vec<String>,
    /// Positions (may be empty).
    pub position: Vec<f64>,
    /// Velocities (may be empty).
    pub velocity: Vec<f64>,
    /// Efforts (may be empty).
    pub effort: Vec<f64>,
}

/// Nanoseconds from a `(seconds, nanoseconds)` pair; negative times clamp to 0.
pub fn stamp_ns(sec: i64, nsec: u32) -> u64 {
    if sec < 0 {
        return 0;
    }
    (sec as u64)
        .saturating_mul(1_000_000_000)
        .saturating_add(u64::from(nsec))
}

/// The `(seconds, nanoseconds)` pair of a time in nanoseconds.
pub fn split_ns(ns: u64) -> (u64, u32) {
    (ns / 1_000_000_000, (ns % 1_000_000_000) as u32)
}
