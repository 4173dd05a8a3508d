//! Foxglove schemas: the JSON forms copa reads and writes, and a small protobuf decoder.
//!
//! copa reads `foxglove.RawImage`, `foxglove.CompressedImage`, `foxglove.CameraCalibration`,
//! `foxglove.FrameTransform` and `foxglove.FrameTransforms` in the `json` and `protobuf` message
//! encodings, and writes those plus `foxglove.PointCloud` and `foxglove.SceneUpdate` in `json`.
//!
//! The protobuf decoder is written by hand: five flat messages need only varints, fixed-width
//! numbers and length-delimited fields, and a hand decoder needs no generated code or build script
//! (prost would need both, for messages that are stable). Unknown fields are skipped, as protobuf
//! requires, and every length is checked against the bytes left.
//!
//! In the JSON encoding, `bytes` fields are base64 text, times are `{"sec", "nsec"}` and enums are
//! numbers. The JSON Schemas copa puts in the files it writes are generated from the types here.

use base64::Engine;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::error::WireError;
use crate::messages::{
    CameraInfoMsg, CompressedImageMsg, ImageMsg, TransformMsg, split_ns, stamp_ns,
};

/// A time: seconds and nanoseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Time {
    /// Whole seconds.
    #[serde(default)]
    pub sec: u64,
    /// Nanoseconds, below 1e9.
    #[serde(default)]
    pub nsec: u32,
}

impl Time {
    /// The time of `ns` nanoseconds.
    pub fn from_ns(ns: u64) -> Time {
        let (sec, nsec) = split_ns(ns);
        Time { sec, nsec }
    }

    /// Nanoseconds.
    pub fn ns(&self) -> u64 {
        stamp_ns(i64::try_from(self.sec).unwrap_or(i64::MAX), self.nsec)
    }
}

/// A 3-vector.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Vector3 {
    /// x.
    #[serde(default)]
    pub x: f64,
    /// y.
    #[serde(default)]
    pub y: f64,
    /// z.
    #[serde(default)]
    pub z: f64,
}

/// A quaternion, `x y z w`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Quaternion {
    /// x.
    #[serde(default)]
    pub x: f64,
    /// y.
    #[serde(default)]
    pub y: f64,
    /// z.
    #[serde(default)]
    pub z: f64,
    /// w.
    #[serde(default = "one")]
    pub w: f64,
}

fn one() -> f64 {
    1.0
}

impl Default for Quaternion {
    fn default() -> Self {
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

/// A pose: position and orientation.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Pose {
    /// Position.
    #[serde(default)]
    pub position: Vector3,
    /// Orientation.
    #[serde(default)]
    pub orientation: Quaternion,
}

impl From<nalgebra::Vector3<f64>> for Vector3 {
    fn from(v: nalgebra::Vector3<f64>) -> Vector3 {
        Vector3 {
            x: v.x,
            y: v.y,
            z: v.z,
        }
    }
}

impl Pose {
    /// The pose of an isometry.
    pub fn from_isometry(iso: &nalgebra::Isometry3<f64>) -> Pose {
        let t = iso.translation.vector;
        let q = iso.rotation;
        Pose {
            position: Vector3 {
                x: t.x,
                y: t.y,
                z: t.z,
            },
            orientation: Quaternion {
                x: q.i,
                y: q.j,
                z: q.k,
                w: q.w,
            },
        }
    }
}

/// An RGBA colour, each in `[0, 1]`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Color {
    /// Red.
    pub r: f64,
    /// Green.
    pub g: f64,
    /// Blue.
    pub b: f64,
    /// Alpha.
    pub a: f64,
}

impl Color {
    /// The colour of red, green, blue and alpha.
    pub const fn rgba(r: f64, g: f64, b: f64, a: f64) -> Color {
        Color { r, g, b, a }
    }
}

/// `foxglove.RawImage`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct RawImage {
    /// Acquisition time.
    #[serde(default)]
    pub timestamp: Time,
    /// Optical frame of the camera.
    #[serde(default)]
    pub frame_id: String,
    /// Width in pixels.
    #[serde(default)]
    pub width: u32,
    /// Height in pixels.
    #[serde(default)]
    pub height: u32,
    /// Pixel encoding.
    #[serde(default)]
    pub encoding: String,
    /// Bytes per row.
    #[serde(default)]
    pub step: u32,
    /// Pixels, base64.
    #[serde(default)]
    pub data: String,
}

/// `foxglove.CompressedImage`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct CompressedImage {
    /// Acquisition time.
    #[serde(default)]
    pub timestamp: Time,
    /// Optical frame of the camera.
    #[serde(default)]
    pub frame_id: String,
    /// Compressed bytes, base64.
    #[serde(default)]
    pub data: String,
    /// `jpeg`, `png`, `webp` or `avif`.
    #[serde(default)]
    pub format: String,
}

/// `foxglove.CameraCalibration`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct CameraCalibration {
    /// Time.
    #[serde(default)]
    pub timestamp: Time,
    /// Optical frame of the camera.
    #[serde(default)]
    pub frame_id: String,
    /// Image width.
    #[serde(default)]
    pub width: u32,
    /// Image height.
    #[serde(default)]
    pub height: u32,
    /// Distortion model name.
    #[serde(default)]
    pub distortion_model: String,
    /// Distortion coefficients.
    #[serde(default, rename = "D")]
    pub d: Vec<f64>,
    /// Row-major 3x3 intrinsic matrix.
    #[serde(default, rename = "K")]
    pub k: Vec<f64>,
    /// Row-major 3x3 rectification matrix.
    #[serde(default, rename = "R")]
    pub r: Vec<f64>,
    /// Row-major 3x4 projection matrix.
    #[serde(default, rename = "P")]
    pub p: Vec<f64>,
}

/// `foxglove.FrameTransform`: `parent_from_child`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct FrameTransform {
    /// Time.
    #[serde(default)]
    pub timestamp: Time,
    /// Parent frame.
    #[serde(default)]
    pub parent_frame_id: String,
    /// Child frame.
    #[serde(default)]
    pub child_frame_id: String,
    /// Translation of the child in the parent.
    #[serde(default)]
    pub translation: Vector3,
    /// Rotation of the child in the parent.
    #[serde(default)]
    pub rotation: Quaternion,
}

/// `foxglove.FrameTransforms`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct FrameTransforms {
    /// The transforms.
    #[serde(default)]
    pub transforms: Vec<FrameTransform>,
}

/// A field of a packed point (`foxglove.PackedElementField`); `type` 1 = uint8, 7 = float32.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PackedElementField {
    /// Field name (`x`, `y`, `z`, `red`, ...).
    pub name: String,
    /// Byte offset in the point.
    pub offset: u32,
    /// Numeric type.
    #[serde(rename = "type")]
    pub kind: u8,
}

/// `foxglove.PointCloud`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PointCloud {
    /// Time.
    pub timestamp: Time,
    /// Frame of the points.
    pub frame_id: String,
    /// Origin of the points in that frame.
    pub pose: Pose,
    /// Bytes per point.
    pub point_stride: u32,
    /// Layout of a point.
    pub fields: Vec<PackedElementField>,
    /// Points, base64.
    pub data: String,
}

/// A duration.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Duration {
    /// Seconds.
    pub sec: i64,
    /// Nanoseconds.
    pub nsec: u32,
}

/// A key-value pair of entity metadata.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct KeyValuePair {
    /// Key.
    pub key: String,
    /// Value.
    pub value: String,
}

/// An arrow along the pose's +x.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ArrowPrimitive {
    /// Tail and direction (+x).
    pub pose: Pose,
    /// Shaft length, metres.
    pub shaft_length: f64,
    /// Shaft diameter, metres.
    pub shaft_diameter: f64,
    /// Head length, metres.
    pub head_length: f64,
    /// Head diameter, metres.
    pub head_diameter: f64,
    /// Colour.
    pub color: Color,
}

/// A box.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct CubePrimitive {
    /// Centre and orientation.
    pub pose: Pose,
    /// Edge lengths, metres.
    pub size: Vector3,
    /// Colour.
    pub color: Color,
}

/// A sphere or ellipsoid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct SpherePrimitive {
    /// Centre and orientation.
    pub pose: Pose,
    /// Diameters along x, y, z, metres.
    pub size: Vector3,
    /// Colour.
    pub color: Color,
}

/// A cylinder (or a truncated cone) about the pose's z axis, centred on the pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct CylinderPrimitive {
    /// Centre and orientation (the flat faces are perpendicular to z).
    pub pose: Pose,
    /// The bounding box: diameters along x and y, height along z, metres.
    pub size: Vector3,
    /// Diameter of the bottom face (lowest z) over the box's, 0 to 1.
    pub bottom_scale: f64,
    /// Diameter of the top face over the box's, 0 to 1.
    pub top_scale: f64,
    /// Colour.
    pub color: Color,
}

/// Lines: `type` 0 = strip, 1 = loop, 2 = list of segments.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct LinePrimitive {
    /// Line type.
    #[serde(rename = "type")]
    pub kind: u8,
    /// Origin of the points.
    pub pose: Pose,
    /// Thickness, metres (or pixels when `scale_invariant`).
    pub thickness: f64,
    /// Whether `thickness` is in pixels.
    pub scale_invariant: bool,
    /// Points.
    pub points: Vec<Vector3>,
    /// Colour.
    pub color: Color,
    /// Per-point colours (empty: use `color`).
    pub colors: Vec<Color>,
    /// Indices into `points` (empty: in order).
    pub indices: Vec<u32>,
}

/// A text label.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TextPrimitive {
    /// Position.
    pub pose: Pose,
    /// Always face the viewer.
    pub billboard: bool,
    /// Font size.
    pub font_size: f64,
    /// Whether the size is in pixels.
    pub scale_invariant: bool,
    /// Colour.
    pub color: Color,
    /// The text.
    pub text: String,
}

/// A visual entity of a scene (`foxglove.SceneEntity`); only the primitives copa draws are listed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct SceneEntity {
    /// Time.
    pub timestamp: Time,
    /// Frame of the primitives.
    pub frame_id: String,
    /// Entity id, unique within the topic.
    pub id: String,
    /// How long it is shown (zero: until replaced).
    pub lifetime: Duration,
    /// Whether it moves with its frame.
    pub frame_locked: bool,
    /// Metadata.
    pub metadata: Vec<KeyValuePair>,
    /// Arrows.
    pub arrows: Vec<ArrowPrimitive>,
    /// Boxes.
    pub cubes: Vec<CubePrimitive>,
    /// Spheres.
    pub spheres: Vec<SpherePrimitive>,
    /// Cylinders.
    #[serde(default)]
    pub cylinders: Vec<CylinderPrimitive>,
    /// Lines.
    pub lines: Vec<LinePrimitive>,
    /// Labels.
    pub texts: Vec<TextPrimitive>,
}

impl SceneEntity {
    /// An entity with no primitives, shown until replaced.
    pub fn new(stamp_ns: u64, frame_id: &str, id: &str) -> SceneEntity {
        SceneEntity {
            timestamp: Time::from_ns(stamp_ns),
            frame_id: frame_id.into(),
            id: id.into(),
            lifetime: Duration::default(),
            frame_locked: false,
            metadata: Vec::new(),
            arrows: Vec::new(),
            cubes: Vec::new(),
            spheres: Vec::new(),
            cylinders: Vec::new(),
            lines: Vec::new(),
            texts: Vec::new(),
        }
    }
}

/// `foxglove.SceneUpdate`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct SceneUpdate {
    /// Entities to delete first (copa writes none).
    pub deletions: Vec<serde_json::Value>,
    /// Entities to add or replace.
    pub entities: Vec<SceneEntity>,
}

/// The JSON Schema text of a type, for an MCAP schema record of encoding `jsonschema`.
pub fn json_schema<T: JsonSchema>() -> String {
    serde_json::to_string(&schemars::schema_for!(T)).expect("a generated schema serialises")
}

/// A message encoding of the Foxglove schemas that copa reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    /// `json`.
    Json,
    /// `protobuf`.
    Protobuf,
}

fn b64(offset: usize, text: &str) -> Result<Vec<u8>, WireError> {
    base64::engine::general_purpose::STANDARD
        .decode(text.trim())
        .map_err(|e| WireError {
            offset,
            why: format!("`data` is not base64: {e}"),
        })
}

/// Encodes bytes as base64 for a JSON message.
pub fn to_b64(bytes: &[u8]) -> String {
    base64::engine::general_purpose::STANDARD.encode(bytes)
}

fn from_json<T: serde::de::DeserializeOwned>(data: &[u8]) -> Result<T, WireError> {
    serde_json::from_slice(data).map_err(|e| WireError {
        offset: 0,
        why: format!("JSON line {} column {}: {e}", e.line(), e.column()),
    })
}

// ---------------------------------------------------------------- protobuf

/// One protobuf field value.
#[derive(Debug, Clone, Copy)]
enum Pb<'a> {
    Varint(u64),
    Fixed64(u64),
    Bytes(&'a [u8]),
    Fixed32(u32),
}

struct PbReader<'a> {
    data: &'a [u8],
    pos: usize,
    /// Offset of `data` in the whole message, for error messages.
    base: usize,
}

impl<'a> PbReader<'a> {
    fn new(data: &'a [u8], base: usize) -> PbReader<'a> {
        PbReader { data, pos: 0, base }
    }

    fn fail(&self, why: impl Into<String>) -> WireError {
        WireError {
            offset: self.base + self.pos,
            why: why.into(),
        }
    }

    fn varint(&mut self) -> Result<u64, WireError> {
        let mut v = 0u64;
        for i in 0..10 {
            let Some(&b) = self.data.get(self.pos) else {
                return Err(self.fail("truncated varint"));
            };
            self.pos += 1;
            v |= u64::from(b & 0x7f) << (7 * i);
            if b & 0x80 == 0 {
                return Ok(v);
            }
        }
        Err(self.fail("varint longer than 10 bytes"))
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], WireError> {
        match self.pos.checked_add(n).filter(|&e| e <= self.data.len()) {
            Some(end) => {
                let s = &self.data[self.pos..end];
                self.pos = end;
                Ok(s)
            }
            None => Err(self.fail(format!(
                "truncated: a field needs {n} bytes, {} are left",
                self.data.len() - self.pos
            ))),
        }
    }

    /// The next field: its number, its value, and the offset of the value.
    fn next_field(&mut self) -> Result<Option<(u64, Pb<'a>, usize)>, WireError> {
        if self.pos >= self.data.len() {
            return Ok(None);
        }
        let key = self.varint()?;
        let at = self.base + self.pos;
        let value = match key & 7 {
            0 => Pb::Varint(self.varint()?),
            1 => {
                let b = self.take(8)?;
                Pb::Fixed64(u64::from_le_bytes(b.try_into().expect("8 bytes")))
            }
            2 => {
                let n = self.varint()?;
                let n = usize::try_from(n).map_err(|_| self.fail("length too large"))?;
                Pb::Bytes(self.take(n)?)
            }
            5 => {
                let b = self.take(4)?;
                Pb::Fixed32(u32::from_le_bytes(b.try_into().expect("4 bytes")))
            }
            w => return Err(self.fail(format!("unsupported protobuf wire type {w}"))),
        };
        Ok(Some((key >> 3, value, at)))
    }
}

fn pb_string(v: Pb<'_>, at: usize, name: &str) -> Result<String, WireError> {
    match v {
        Pb::Bytes(b) => Ok(String::from_utf8_lossy(b).into_owned()),
        _ => Err(WireError {
            offset: at,
            why: format!("field `{name}` should be length-delimited"),
        }),
    }
}

fn pb_bytes<'a>(v: Pb<'a>, at: usize, name: &str) -> Result<&'a [u8], WireError> {
    match v {
        Pb::Bytes(b) => Ok(b),
        _ => Err(WireError {
            offset: at,
            why: format!("field `{name}` should be length-delimited"),
        }),
    }
}

fn pb_u32(v: Pb<'_>, at: usize, name: &str) -> Result<u32, WireError> {
    match v {
        Pb::Fixed32(x) => Ok(x),
        Pb::Varint(x) => u32::try_from(x).map_err(|_| WireError {
            offset: at,
            why: format!("field `{name}` = {x} does not fit in 32 bits"),
        }),
        _ => Err(WireError {
            offset: at,
            why: format!("field `{name}` should be a 32-bit integer"),
        }),
    }
}

fn pb_f64(v: Pb<'_>, at: usize, name: &str) -> Result<f64, WireError> {
    match v {
        Pb::Fixed64(x) => Ok(f64::from_bits(x)),
        _ => Err(WireError {
            offset: at,
            why: format!("field `{name}` should be a double"),
        }),
    }
}

/// Appends a repeated double, packed or not.
fn pb_f64s(v: Pb<'_>, at: usize, name: &str, out: &mut Vec<f64>) -> Result<(), WireError> {
    match v {
        Pb::Fixed64(x) => out.push(f64::from_bits(x)),
        Pb::Bytes(b) if b.len() % 8 == 0 => out.extend(
            b.chunks_exact(8)
                .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes"))),
        ),
        _ => {
            return Err(WireError {
                offset: at,
                why: format!("field `{name}` should be repeated doubles"),
            });
        }
    }
    Ok(())
}

fn pb_time(b: &[u8], base: usize) -> Result<u64, WireError> {
    let mut r = PbReader::new(b, base);
    let (mut sec, mut nsec) = (0i64, 0u32);
    while let Some((f, v, at)) = r.next_field()? {
        match (f, v) {
            (1, Pb::Varint(x)) => sec = x as i64,
            (2, Pb::Varint(x)) => nsec = (x as i64).clamp(0, 999_999_999) as u32,
            (1 | 2, _) => {
                return Err(WireError {
                    offset: at,
                    why: "timestamp fields should be varints".into(),
                });
            }
            _ => {}
        }
    }
    Ok(stamp_ns(sec, nsec))
}

fn pb_vec(b: &[u8], base: usize, out: &mut [f64]) -> Result<(), WireError> {
    let mut r = PbReader::new(b, base);
    while let Some((f, v, at)) = r.next_field()? {
        let i = f as usize;
        if (1..=out.len()).contains(&i) {
            out[i - 1] = pb_f64(v, at, "vector component")?;
        }
    }
    Ok(())
}

fn offset_of(data: &[u8], sub: &[u8]) -> usize {
    (sub.as_ptr() as usize).saturating_sub(data.as_ptr() as usize)
}

/// Walks the fields of a protobuf message that starts at byte `base` of the whole message: field 1
/// is its `timestamp` (returned, nanoseconds), every other field goes to `each` with its offset.
fn pb_stamped<'a>(
    data: &'a [u8],
    base: usize,
    mut each: impl FnMut(u64, Pb<'a>, usize) -> Result<(), WireError>,
) -> Result<u64, WireError> {
    let mut stamp = 0;
    let mut r = PbReader::new(data, base);
    while let Some((f, v, at)) = r.next_field()? {
        if f == 1 {
            let b = pb_bytes(v, at, "timestamp")?;
            stamp = pb_time(b, base + offset_of(data, b))?;
        } else {
            each(f, v, at)?;
        }
    }
    Ok(stamp)
}

/// Decodes a `foxglove.RawImage`.
pub fn decode_raw_image(encoding: Encoding, data: &[u8]) -> Result<ImageMsg, WireError> {
    if encoding == Encoding::Json {
        let m: RawImage = from_json(data)?;
        return Ok(ImageMsg {
            stamp_ns: m.timestamp.ns(),
            frame_id: m.frame_id,
            width: m.width,
            height: m.height,
            encoding: m.encoding,
            is_bigendian: false,
            step: m.step,
            data: b64(0, &m.data)?,
        });
    }
    let mut m = ImageMsg {
        stamp_ns: 0,
        frame_id: String::new(),
        width: 0,
        height: 0,
        encoding: String::new(),
        is_bigendian: false,
        step: 0,
        data: Vec::new(),
    };
    m.stamp_ns = pb_stamped(data, 0, |f, v, at| {
        match f {
            7 => m.frame_id = pb_string(v, at, "frame_id")?,
            2 => m.width = pb_u32(v, at, "width")?,
            3 => m.height = pb_u32(v, at, "height")?,
            4 => m.encoding = pb_string(v, at, "encoding")?,
            5 => m.step = pb_u32(v, at, "step")?,
            6 => m.data = pb_bytes(v, at, "data")?.to_vec(),
            _ => {}
        }
        Ok(())
    })?;
    Ok(m)
}

/// Decodes a `foxglove.CompressedImage`.
pub fn decode_compressed_image(
    encoding: Encoding,
    data: &[u8],
) -> Result<CompressedImageMsg, WireError> {
    if encoding == Encoding::Json {
        let m: CompressedImage = from_json(data)?;
        return Ok(CompressedImageMsg {
            stamp_ns: m.timestamp.ns(),
            frame_id: m.frame_id,
            format: m.format,
            data: b64(0, &m.data)?,
        });
    }
    let mut m = CompressedImageMsg {
        stamp_ns: 0,
        frame_id: String::new(),
        format: String::new(),
        data: Vec::new(),
    };
    m.stamp_ns = pb_stamped(data, 0, |f, v, at| {
        match f {
            4 => m.frame_id = pb_string(v, at, "frame_id")?,
            2 => m.data = pb_bytes(v, at, "data")?.to_vec(),
            3 => m.format = pb_string(v, at, "format")?,
            _ => {}
        }
        Ok(())
    })?;
    Ok(m)
}

fn fixed<const N: usize>(v: &[f64], name: &str) -> Result<[f64; N], WireError> {
    if v.is_empty() {
        return Ok([0.0; N]);
    }
    v.try_into().map_err(|_| WireError {
        offset: 0,
        why: format!("`{name}` has {} values, expected {N}", v.len()),
    })
}

/// Decodes a `foxglove.CameraCalibration`.
pub fn decode_camera_calibration(
    encoding: Encoding,
    data: &[u8],
) -> Result<CameraInfoMsg, WireError> {
    let m: CameraCalibration = if encoding == Encoding::Json {
        from_json(data)?
    } else {
        let mut m = CameraCalibration::default();
        let stamp = pb_stamped(data, 0, |f, v, at| {
            match f {
                9 => m.frame_id = pb_string(v, at, "frame_id")?,
                2 => m.width = pb_u32(v, at, "width")?,
                3 => m.height = pb_u32(v, at, "height")?,
                4 => m.distortion_model = pb_string(v, at, "distortion_model")?,
                5 => pb_f64s(v, at, "D", &mut m.d)?,
                6 => pb_f64s(v, at, "K", &mut m.k)?,
                7 => pb_f64s(v, at, "R", &mut m.r)?,
                8 => pb_f64s(v, at, "P", &mut m.p)?,
                _ => {}
            }
            Ok(())
        })?;
        m.timestamp = Time::from_ns(stamp);
        m
    };
    Ok(CameraInfoMsg {
        stamp_ns: m.timestamp.ns(),
        frame_id: m.frame_id,
        width: m.width,
        height: m.height,
        distortion_model: m.distortion_model,
        k: fixed::<9>(&m.k, "K")?,
        r: fixed::<9>(&m.r, "R")?,
        p: fixed::<12>(&m.p, "P")?,
        d: m.d,
    })
}

fn transform_msg(t: FrameTransform) -> TransformMsg {
    TransformMsg {
        stamp_ns: t.timestamp.ns(),
        parent: t.parent_frame_id,
        child: t.child_frame_id,
        translation: [t.translation.x, t.translation.y, t.translation.z],
        rotation_xyzw: [t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w],
    }
}

fn pb_frame_transform(data: &[u8], base: usize) -> Result<FrameTransform, WireError> {
    let mut t = FrameTransform {
        // Protobuf omits zero fields; an omitted rotation is the identity, an omitted w inside a
        // present rotation is 0.
        ..FrameTransform::default()
    };
    let stamp = pb_stamped(data, base, |f, v, at| {
        match f {
            2 => t.parent_frame_id = pb_string(v, at, "parent_frame_id")?,
            3 => t.child_frame_id = pb_string(v, at, "child_frame_id")?,
            4 => {
                let mut xyz = [0.0; 3];
                pb_vec(pb_bytes(v, at, "translation")?, at, &mut xyz)?;
                t.translation = Vector3 {
                    x: xyz[0],
                    y: xyz[1],
                    z: xyz[2],
                };
            }
            5 => {
                let mut xyzw = [0.0; 4];
                pb_vec(pb_bytes(v, at, "rotation")?, at, &mut xyzw)?;
                t.rotation = Quaternion {
                    x: xyzw[0],
                    y: xyzw[1],
                    z: xyzw[2],
                    w: xyzw[3],
                };
            }
            _ => {}
        }
        Ok(())
    })?;
    t.timestamp = Time::from_ns(stamp);
    Ok(t)
}

/// Decodes a `foxglove.FrameTransform` (one transform).
pub fn decode_frame_transform(encoding: Encoding, data: &[u8]) -> Result<TransformMsg, WireError> {
    let t = match encoding {
        Encoding::Json => from_json::<FrameTransform>(data)?,
        Encoding::Protobuf => pb_frame_transform(data, 0)?,
    };
    Ok(transform_msg(t))
}

/// Decodes a `foxglove.FrameTransforms`.
pub fn decode_frame_transforms(
    encoding: Encoding,
    data: &[u8],
) -> Result<Vec<TransformMsg>, WireError> {
    let ts = match encoding {
        Encoding::Json => from_json::<FrameTransforms>(data)?.transforms,
        Encoding::Protobuf => {
            let mut out = Vec::new();
            let mut r = PbReader::new(data, 0);
            while let Some((f, v, at)) = r.next_field()? {
                if f == 1 {
                    out.push(pb_frame_transform(pb_bytes(v, at, "transforms")?, at)?);
                }
            }
            out
        }
    };
    Ok(ts.into_iter().map(transform_msg).collect())
}
