//! ROS 2 messages in CDR (the `cdr` message encoding of MCAP's `ros2msg` profile), by hand.
//!
//! A CDR payload starts with a 4-byte encapsulation header: `00 01` little-endian or `00 00`
//! big-endian, then two option bytes. Every primitive is aligned to its own size (8 for `float64`),
//! counted from the first byte after that header. Strings are a `uint32` length that includes a
//! terminating NUL, then the bytes; sequences are a `uint32` count, then the elements.
//!
//! The decoders check every length against the bytes that are left before allocating, so a corrupt
//! message gives a [`WireError`] naming the byte offset, never a panic or a huge allocation.
//! The writers produce little-endian CDR, as ROS 2 does.

use crate::error::WireError;
use crate::messages::{
    CameraInfoMsg, CompressedImageMsg, ImageMsg, JointStateMsg, TransformMsg, split_ns, stamp_ns,
};

/// A reader over one CDR payload.
#[derive(Debug)]
pub struct CdrReader<'a> {
    body: &'a [u8],
    pos: usize,
    little: bool,
}

fn err(offset: usize, why: impl Into<String>) -> WireError {
    WireError {
        offset,
        why: why.into(),
    }
}

impl<'a> CdrReader<'a> {
    /// Starts reading a payload, checking its encapsulation header.
    pub fn new(data: &'a [u8]) -> Result<CdrReader<'a>, WireError> {
        let little = match data {
            [0, 1, _, _, ..] => true,
            [0, 0, _, _, ..] => false,
            [a, b, _, _, ..] => {
                return Err(err(
                    0,
                    format!(
                        "unsupported CDR encapsulation {a:#04x} {b:#04x} (expected 00 01 for little-endian CDR or 00 00 for big-endian)"
                    ),
                ));
            }
            _ => {
                return Err(err(
                    0,
                    format!(
                        "{} bytes is too short for a CDR encapsulation header",
                        data.len()
                    ),
                ));
            }
        };
        Ok(CdrReader {
            body: &data[4..],
            pos: 0,
            little,
        })
    }

    /// The offset in the whole payload (header included) of the next byte.
    pub fn offset(&self) -> usize {
        self.pos + 4
    }

    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], WireError> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.body.len());
        match end {
            Some(end) => {
                let s = &self.body[self.pos..end];
                self.pos = end;
                Ok(s)
            }
            None => Err(err(
                self.offset(),
                format!(
                    "truncated: {what} needs {n} bytes, {} are left",
                    self.body.len() - self.pos
                ),
            )),
        }
    }

    fn align(&mut self, n: usize) -> Result<(), WireError> {
        let pad = (n - self.pos % n) % n;
        self.take(pad, "alignment padding").map(|_| ())
    }

    fn fixed<const N: usize>(&mut self, what: &str) -> Result<[u8; N], WireError> {
        self.align(N)?;
        let s = self.take(N, what)?;
        let mut b = [0u8; N];
        b.copy_from_slice(s);
        if self.little != cfg!(target_endian = "little") {
            b.reverse();
        }
        Ok(b)
    }

    /// A `uint8` (or `bool`, `char`).
    pub fn u8(&mut self, what: &str) -> Result<u8, WireError> {
        Ok(self.take(1, what)?[0])
    }

    /// A `uint32`.
    pub fn u32(&mut self, what: &str) -> Result<u32, WireError> {
        Ok(u32::from_ne_bytes(self.fixed::<4>(what)?))
    }

    /// An `int32`.
    pub fn i32(&mut self, what: &str) -> Result<i32, WireError> {
        Ok(i32::from_ne_bytes(self.fixed::<4>(what)?))
    }

    /// A `float64`.
    pub fn f64(&mut self, what: &str) -> Result<f64, WireError> {
        Ok(f64::from_ne_bytes(self.fixed::<8>(what)?))
    }

    /// A sequence length, checked against the bytes left (each element takes at least `min_size`).
    fn count(&mut self, what: &str, min_size: usize) -> Result<usize, WireError> {
        let at = self.offset();
        let n = self.u32(what)? as usize;
        let left = self.body.len() - self.pos;
        if n.saturating_mul(min_size.max(1)) > left {
            return Err(err(
                at,
                format!("{what}: length {n} does not fit in the {left} bytes left"),
            ));
        }
        Ok(n)
    }

    /// A `string` (UTF-8; invalid bytes are replaced).
    pub fn string(&mut self, what: &str) -> Result<String, WireError> {
        let n = self.count(what, 1)?;
        let bytes = self.take(n, what)?;
        let bytes = bytes.strip_suffix(&[0]).unwrap_or(bytes);
        Ok(String::from_utf8_lossy(bytes).into_owned())
    }

    /// A `uint8[]` sequence.
    pub fn bytes(&mut self, what: &str) -> Result<Vec<u8>, WireError> {
        let n = self.count(what, 1)?;
        Ok(self.take(n, what)?.to_vec())
    }

    /// A `float64[]` sequence.
    pub fn f64_seq(&mut self, what: &str) -> Result<Vec<f64>, WireError> {
        let n = self.count(what, 8)?;
        (0..n).map(|_| self.f64(what)).collect()
    }

    /// A `string[]` sequence.
    pub fn string_seq(&mut self, what: &str) -> Result<Vec<String>, WireError> {
        let n = self.count(what, 4)?;
        (0..n).map(|_| self.string(what)).collect()
    }

    /// A fixed-size `float64[N]` array.
    pub fn f64_array<const N: usize>(&mut self, what: &str) -> Result<[f64; N], WireError> {
        let mut a = [0.0; N];
        for v in &mut a {
            *v = self.f64(what)?;
        }
        Ok(a)
    }

    /// A `std_msgs/msg/Header`: the stamp in nanoseconds and the frame id.
    pub fn header(&mut self) -> Result<(u64, String), WireError> {
        let sec = self.i32("header.stamp.sec")?;
        let nsec = self.u32("header.stamp.nanosec")?;
        let frame = self.string("header.frame_id")?;
        Ok((stamp_ns(i64::from(sec), nsec), frame))
    }
}

/// Decodes a `sensor_msgs/msg/Image`.
pub fn decode_image(data: &[u8]) -> Result<ImageMsg, WireError> {
    let mut r = CdrReader::new(data)?;
    let (stamp_ns, frame_id) = r.header()?;
    let height = r.u32("height")?;
    let width = r.u32("width")?;
    let encoding = r.string("encoding")?;
    let is_bigendian = r.u8("is_bigendian")? != 0;
    let step = r.u32("step")?;
    let data = r.bytes("data")?;
    Ok(ImageMsg {
        stamp_ns,
        frame_id,
        width,
        height,
        encoding,
        is_bigendian,
        step,
        data,
    })
}

/// Decodes a `sensor_msgs/msg/CompressedImage`.
pub fn decode_compressed_image(data: &[u8]) -> Result<CompressedImageMsg, WireError> {
    let mut r = CdrReader::new(data)?;
    let (stamp_ns, frame_id) = r.header()?;
    let format = r.string("format")?;
    let data = r.bytes("data")?;
    Ok(CompressedImageMsg {
        stamp_ns,
        frame_id,
        format,
        data,
    })
}

/// Decodes a `sensor_msgs/msg/CameraInfo` (the binning and region of interest are read and dropped).
pub fn decode_camera_info(data: &[u8]) -> Result<CameraInfoMsg, WireError> {
    let mut r = CdrReader::new(data)?;
    let (stamp_ns, frame_id) = r.header()?;
    let height = r.u32("height")?;
    let width = r.u32("width")?;
    let distortion_model = r.string("distortion_model")?;
    let d = r.f64_seq("d")?;
    let k = r.f64_array::<9>("k")?;
    let rect = r.f64_array::<9>("r")?;
    let p = r.f64_array::<12>("p")?;
    Ok(CameraInfoMsg {
        stamp_ns,
        frame_id,
        width,
        height,
        distortion_model,
        d,
        k,
        r: rect,
        p,
    })
}

/// Decodes a `tf2_msgs/msg/TFMessage`.
pub fn decode_tf_message(data: &[u8]) -> Result<Vec<TransformMsg>, WireError> {
    let mut r = CdrReader::new(data)?;
    // A TransformStamped takes at least 4 + 4 + 4 + 4 + 56 bytes.
    let n = r.count("transforms", 72)?;
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let (stamp_ns, parent) = r.header()?;
        let child = r.string("child_frame_id")?;
        let translation = r.f64_array::<3>("transform.translation")?;
        let rotation_xyzw = r.f64_array::<4>("transform.rotation")?;
        out.push(TransformMsg {
            stamp_ns,
            parent,
            child,
            translation,
            rotation_xyzw,
        });
    }
    Ok(out)
}

/// Decodes a `sensor_msgs/msg/JointState`.
pub fn decode_joint_state(data: &[u8]) -> Result<JointStateMsg, WireError> {
    let mut r = CdrReader::new(data)?;
    let (stamp_ns, _) = r.header()?;
    Ok(JointStateMsg {
        stamp_ns,
        name: r.string_seq("name")?,
        position: r.f64_seq("position")?,
        velocity: r.f64_seq("velocity")?,
        effort: r.f64_seq("effort")?,
    })
}

/// A writer of little-endian CDR payloads.
#[derive(Debug)]
pub struct CdrWriter {
    out: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        CdrWriter::new()
    }
}

impl CdrWriter {
    /// A payload with the little-endian encapsulation header.
    pub fn new() -> CdrWriter {
        CdrWriter {
            out: vec![0, 1, 0, 0],
        }
    }

    fn align(&mut self, n: usize) {
        while !(self.out.len() - 4).is_multiple_of(n) {
            self.out.push(0);
        }
    }

    /// A `uint8`.
    pub fn u8(&mut self, v: u8) {
        self.out.push(v);
    }

    /// A `uint32`.
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.out.extend_from_slice(&v.to_le_bytes());
    }

    /// An `int32`.
    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.out.extend_from_slice(&v.to_le_bytes());
    }

    /// A `float64`.
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.out.extend_from_slice(&v.to_le_bytes());
    }

    fn len(&mut self, n: usize) {
        self.u32(u32::try_from(n).unwrap_or(u32::MAX));
    }

    /// A `string`.
    pub fn string(&mut self, s: &str) {
        self.len(s.len() + 1);
        self.out.extend_from_slice(s.as_bytes());
        self.out.push(0);
    }

    /// A `uint8[]`.
    pub fn bytes(&mut self, b: &[u8]) {
        self.len(b.len());
        self.out.extend_from_slice(b);
    }

    /// A `float64[]`.
    pub fn f64_seq(&mut self, v: &[f64]) {
        self.len(v.len());
        for &x in v {
            self.f64(x);
        }
    }

    /// A `std_msgs/msg/Header`.
    pub fn header(&mut self, stamp_ns: u64, frame_id: &str) {
        let (sec, nsec) = split_ns(stamp_ns);
        self.i32(i32::try_from(sec).unwrap_or(i32::MAX));
        self.u32(nsec);
        self.string(frame_id);
    }

    /// The finished payload.
    pub fn finish(self) -> Vec<u8> {
        self.out
    }
}

/// Encodes a `sensor_msgs/msg/Image`.
pub fn encode_image(m: &ImageMsg) -> Vec<u8> {
    let mut w = CdrWriter::new();
    w.header(m.stamp_ns, &m.frame_id);
    w.u32(m.height);
    w.u32(m.width);
    w.string(&m.encoding);
    w.u8(u8::from(m.is_bigendian));
    w.u32(m.step);
    w.bytes(&m.data);
    w.finish()
}

/// Encodes a `sensor_msgs/msg/CompressedImage`.
pub fn encode_compressed_image(m: &CompressedImageMsg) -> Vec<u8> {
    let mut w = CdrWriter::new();
    w.header(m.stamp_ns, &m.frame_id);
    w.string(&m.format);
    w.bytes(&m.data);
    w.finish()
}

/// Encodes a `sensor_msgs/msg/CameraInfo` (binning 0, empty region of interest).
pub fn encode_camera_info(m: &CameraInfoMsg) -> Vec<u8> {
    let mut w = CdrWriter::new();
    w.header(m.stamp_ns, &m.frame_id);
    w.u32(m.height);
    w.u32(m.width);
    w.string(&m.distortion_model);
    w.f64_seq(&m.d);
    for &v in m.k.iter().chain(&m.r).chain(&m.p) {
        w.f64(v);
    }
    w.u32(0);
    w.u32(0);
    for _ in 0..4 {
        w.u32(0);
    }
    w.u8(0);
    w.finish()
}

/// Encodes a `tf2_msgs/msg/TFMessage`.
pub fn encode_tf_message(transforms: &[TransformMsg]) -> Vec<u8> {
    let mut w = CdrWriter::new();
    w.len(transforms.len());
    for t in transforms {
        w.header(t.stamp_ns, &t.parent);
        w.string(&t.child);
        for &v in t.translation.iter().chain(&t.rotation_xyzw) {
            w.f64(v);
        }
    }
    w.finish()
}

/// Encodes a `sensor_msgs/msg/JointState`.
pub fn encode_joint_state(m: &JointStateMsg) -> Vec<u8> {
    let mut w = CdrWriter::new();
    w.header(m.stamp_ns, "");
    w.len(m.name.len());
    for n in &m.name {
        w.string(n);
    }
    w.f64_seq(&m.position);
    w.f64_seq(&m.velocity);
    w.f64_seq(&m.effort);
    w.finish()
}

/// `ros2msg` schema texts (the message definitions with their dependencies) for the messages copa
/// writes, by schema name.
pub fn ros2msg_definition(schema: &str) -> Option<&'static str> {
    const SEP: &str =
        "================================================================================\n";
    const HEADER: &str = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n";
    const TIME: &str = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n";
    // Built once; the texts are constant.
    static DEFS: std::sync::OnceLock<Vec<(&'static str, String)>> = std::sync::OnceLock::new();
    let defs = DEFS.get_or_init(|| {
        let with_header = |body: &str| format!("{body}{SEP}{HEADER}{SEP}{TIME}");
        vec![
            (
                "sensor_msgs/msg/Image",
                with_header(
                    "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data\n",
                ),
            ),
            (
                "sensor_msgs/msg/CompressedImage",
                with_header("std_msgs/Header header\nstring format\nuint8[] data\n"),
            ),
            (
                "sensor_msgs/msg/CameraInfo",
                format!(
                    "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\nuint32 binning_y\nsensor_msgs/RegionOfInterest roi\n{SEP}{HEADER}{SEP}{TIME}{SEP}MSG: sensor_msgs/RegionOfInterest\nuint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n"
                ),
            ),
            (
                "tf2_msgs/msg/TFMessage",
                format!(
                    "geometry_msgs/TransformStamped[] transforms\n{SEP}MSG: geometry_msgs/TransformStamped\nstd_msgs/Header header\nstring child_frame_id\nTransform transform\n{SEP}{HEADER}{SEP}{TIME}{SEP}MSG: geometry_msgs/Transform\nVector3 translation\nQuaternion rotation\n{SEP}MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n{SEP}MSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n"
                ),
            ),
            (
                "sensor_msgs/msg/JointState",
                with_header(
                    "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n",
                ),
            ),
        ]
    });
    defs.iter()
        .find(|(name, _)| *name == schema)
        .map(|(_, text)| text.as_str())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn big_endian_joint_state_decodes_with_alignment_from_the_payload_start() {
        // Header (stamp 2 s + 5 ns, frame "a"), names ["j"], positions [1.5], no velocity/effort.
        let mut b = vec![0u8, 0, 0, 0];
        b.extend(2i32.to_be_bytes());
        b.extend(5u32.to_be_bytes());
        b.extend(2u32.to_be_bytes());
        b.extend(b"a\0");
        b.extend([0, 0]); // pad to 4
        b.extend(1u32.to_be_bytes());
        b.extend(2u32.to_be_bytes());
        b.extend(b"j\0");
        b.extend([0, 0]);
        b.extend(1u32.to_be_bytes());
        // The count ends at body offset 32: already 8-aligned, no padding before the float64.
        b.extend(1.5f64.to_be_bytes());
        b.extend(0u32.to_be_bytes());
        b.extend(0u32.to_be_bytes());
        let j = decode_joint_state(&b).expect("decodes");
        assert_eq!(j.stamp_ns, 2_000_000_005);
        assert_eq!(j.name, ["j"]);
        assert_eq!(j.position, [1.5]);
        // The little-endian writer produces the same layout.
        let mut le = encode_joint_state(&j);
        le[1] = 0;
        assert_eq!(le.len(), b.len());
    }

    #[test]
    fn lengths_beyond_the_message_are_errors() {
        let mut b = vec![0u8, 1, 0, 0];
        b.extend(u32::MAX.to_le_bytes());
        let e = decode_tf_message(&b).expect_err("too long");
        assert_eq!(e.offset, 4);
        assert!(e.why.contains("does not fit"), "{e}");
        let e = CdrReader::new(&[0x00, 0x07, 0, 0]).expect_err("xcdr2");
        assert!(e.why.contains("00 01"), "{e}");
    }
}
