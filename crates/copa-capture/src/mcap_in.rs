//! MCAP input: ROS 2 (CDR) and Foxglove (JSON, protobuf) messages of RGB-D captures.
//!
//! [`McapCapture::from_bytes`] reads a whole file once: it decodes the image, camera-info, TF and
//! joint-state topics it recognises by schema name and lists every other topic untouched.
//! [`McapCapture::observation`](crate::observation) then pairs frames by time and resolves poses.
//!
//! | schema | encodings |
//! |---|---|
//! | `sensor_msgs/msg/Image`, `sensor_msgs/msg/CompressedImage`, `sensor_msgs/msg/CameraInfo` | `cdr` |
//! | `tf2_msgs/msg/TFMessage` (on `/tf` and `/tf_static`), `sensor_msgs/msg/JointState` | `cdr` |
//! | `foxglove.RawImage`, `foxglove.CompressedImage`, `foxglove.CameraCalibration` | `json`, `protobuf` |
//! | `foxglove.FrameTransform`, `foxglove.FrameTransforms` | `json`, `protobuf` |
//!
//! Times are nanoseconds. A message's time is its header stamp, or its log time when the stamp is 0.
//!
//! Before any record is parsed, copa walks the file's record framing itself: every record length
//! must fit in the file or its chunk, every string, map, array and data length inside a record
//! must fit in that record, and a compressed chunk may claim at most [`MAX_COMPRESSION_RATIO`]
//! times its size (plus 1 MiB, at most [`MAX_CHUNK_UNCOMPRESSED`]) once decompressed. A record
//! that breaks these rules is a [`CaptureError::McapRecord`] naming its kind and byte offset.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::CaptureError;
use crate::cdr;
use crate::error::WireError;
use crate::foxglove::{self, Encoding};
use crate::messages::{CameraInfoMsg, CompressedImageMsg, ImageMsg, JointStateMsg, TransformMsg};
use crate::observation::TfTree;
use crate::pixels::{is_depth_encoding, is_depth_format};

/// What copa makes of a topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum TopicKind {
    /// Uncompressed images.
    Image,
    /// Compressed images.
    CompressedImage,
    /// Camera calibration.
    CameraInfo,
    /// Transforms (TF).
    Transforms,
    /// Joint states.
    JointState,
    /// Anything else (kept in the listing, not decoded).
    Other,
}

/// One topic of a file.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicInfo {
    /// Topic name.
    pub topic: String,
    /// Schema name (empty when the channel has none).
    pub schema: String,
    /// Message encoding.
    pub encoding: String,
    /// What copa makes of it.
    pub kind: TopicKind,
    /// Number of messages (0 for a channel without messages).
    pub count: u64,
    /// First log time, nanoseconds (0 without messages).
    pub first_ns: u64,
    /// Last log time, nanoseconds (0 without messages).
    pub last_ns: u64,
    /// Frame id of the first message (images, camera info).
    pub frame_id: Option<String>,
    /// Size of the first image or calibration, `(width, height)`.
    pub size: Option<(u32, u32)>,
    /// Pixel encoding or compression format of the first image.
    pub pixel_format: Option<String>,
    /// Whether the images are depth.
    pub is_depth: bool,
}

/// An image message, raw or compressed.
#[derive(Debug, Clone, PartialEq)]
pub enum ImagePayload {
    /// Uncompressed.
    Raw(ImageMsg),
    /// Compressed.
    Compressed(CompressedImageMsg),
}

impl ImagePayload {
    /// The image's time, nanoseconds.
    pub fn stamp_ns(&self) -> u64 {
        match self {
            ImagePayload::Raw(m) => m.stamp_ns,
            ImagePayload::Compressed(m) => m.stamp_ns,
        }
    }

    /// The image's frame id.
    pub fn frame_id(&self) -> &str {
        match self {
            ImagePayload::Raw(m) => &m.frame_id,
            ImagePayload::Compressed(m) => &m.frame_id,
        }
    }

    /// Whether it holds depth.
    pub fn is_depth(&self) -> bool {
        match self {
            ImagePayload::Raw(m) => is_depth_encoding(&m.encoding),
            ImagePayload::Compressed(m) => is_depth_format(&m.format),
        }
    }
}

/// A decoded MCAP capture.
#[derive(Debug, Clone)]
pub struct McapCapture {
    pub(crate) path: PathBuf,
    pub(crate) topics: Vec<TopicInfo>,
    pub(crate) images: BTreeMap<String, Vec<ImagePayload>>,
    pub(crate) infos: BTreeMap<String, Vec<CameraInfoMsg>>,
    pub(crate) tf: TfTree,
    pub(crate) joints: BTreeMap<String, Vec<JointStateMsg>>,
}

enum Decoded {
    Image(ImagePayload),
    Info(Box<CameraInfoMsg>),
    Tf(Vec<TransformMsg>),
    Joints(JointStateMsg),
}

fn kind_of(schema: &str) -> TopicKind {
    match schema {
        "sensor_msgs/msg/Image" | "foxglove.RawImage" => TopicKind::Image,
        "sensor_msgs/msg/CompressedImage" | "foxglove.CompressedImage" => {
            TopicKind::CompressedImage
        }
        "sensor_msgs/msg/CameraInfo" | "foxglove.CameraCalibration" => TopicKind::CameraInfo,
        "tf2_msgs/msg/TFMessage" | "foxglove.FrameTransform" | "foxglove.FrameTransforms" => {
            TopicKind::Transforms
        }
        "sensor_msgs/msg/JointState" => TopicKind::JointState,
        _ => TopicKind::Other,
    }
}

/// The encodings copa reads for a schema (empty for schemas it does not decode).
fn expected_encodings(schema: &str) -> (&'static [&'static str], &'static str) {
    if schema.starts_with("foxglove.") {
        (&["json", "protobuf"], "json or protobuf")
    } else if schema.contains("/msg/") {
        (&["cdr"], "cdr")
    } else {
        (&[], "none")
    }
}

fn decode(schema: &str, encoding: &str, data: &[u8]) -> Result<Option<Decoded>, WireError> {
    let fx = match encoding {
        "json" => Some(Encoding::Json),
        "protobuf" => Some(Encoding::Protobuf),
        _ => None,
    };
    Ok(Some(match (schema, fx) {
        ("sensor_msgs/msg/Image", None) => {
            Decoded::Image(ImagePayload::Raw(cdr::decode_image(data)?))
        }
        ("sensor_msgs/msg/CompressedImage", None) => Decoded::Image(ImagePayload::Compressed(
            cdr::decode_compressed_image(data)?,
        )),
        ("sensor_msgs/msg/CameraInfo", None) => {
            Decoded::Info(Box::new(cdr::decode_camera_info(data)?))
        }
        ("tf2_msgs/msg/TFMessage", None) => Decoded::Tf(cdr::decode_tf_message(data)?),
        ("sensor_msgs/msg/JointState", None) => Decoded::Joints(cdr::decode_joint_state(data)?),
        ("foxglove.RawImage", Some(e)) => {
            Decoded::Image(ImagePayload::Raw(foxglove::decode_raw_image(e, data)?))
        }
        ("foxglove.CompressedImage", Some(e)) => Decoded::Image(ImagePayload::Compressed(
            foxglove::decode_compressed_image(e, data)?,
        )),
        ("foxglove.CameraCalibration", Some(e)) => {
            Decoded::Info(Box::new(foxglove::decode_camera_calibration(e, data)?))
        }
        ("foxglove.FrameTransform", Some(e)) => {
            Decoded::Tf(vec![foxglove::decode_frame_transform(e, data)?])
        }
        ("foxglove.FrameTransforms", Some(e)) => {
            Decoded::Tf(foxglove::decode_frame_transforms(e, data)?)
        }
        _ => return Ok(None),
    }))
}

pub use crate::mcap_records::{MAX_CHUNK_UNCOMPRESSED, MAX_COMPRESSION_RATIO};

/// Progress of a long read: messages done and, when the file's statistics say, the total.
pub type Progress<'a> = &'a mut dyn FnMut(u64, Option<u64>);

impl McapCapture {
    /// Reads and decodes an MCAP file.
    pub fn read(path: &Path) -> Result<McapCapture, CaptureError> {
        let bytes = std::fs::read(path).map_err(|source| CaptureError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        McapCapture::from_bytes(path, &bytes, None)
    }

    /// Decodes an MCAP file held in memory; `path` names it in errors. `progress` is called every
    /// few hundred messages.
    pub fn from_bytes(
        path: &Path,
        bytes: &[u8],
        mut progress: Option<Progress<'_>>,
    ) -> Result<McapCapture, CaptureError> {
        let mcap_err = |message: String| CaptureError::Mcap {
            path: path.to_path_buf(),
            message,
        };
        if !bytes.starts_with(mcap::MAGIC) {
            let head: Vec<String> = bytes.iter().take(8).map(|b| format!("{b:02x}")).collect();
            return Err(mcap_err(format!(
                "no MCAP magic at the start (found {:?}, expected 89 4d 43 41 50 30 0d 0a)",
                head.join(" ")
            )));
        }
        if !bytes.ends_with(mcap::MAGIC) {
            return Err(mcap_err(format!(
                "truncated: {} bytes and no MCAP magic at the end (was the recording stopped before it was closed?)",
                bytes.len()
            )));
        }
        // Every record's framing and length prefixes are checked before the `mcap` crate parses
        // any of it (see `mcap_records`).
        let records = crate::mcap_records::top_level(path, bytes)?;
        let total = crate::mcap_records::message_count(&records);
        let mut capture = McapCapture {
            path: path.to_path_buf(),
            topics: Vec::new(),
            images: BTreeMap::new(),
            infos: BTreeMap::new(),
            tf: TfTree::default(),
            joints: BTreeMap::new(),
        };
        let mut topics: BTreeMap<String, TopicInfo> = BTreeMap::new();
        let mut done: u64 = 0;
        let channels = crate::mcap_records::for_each_message(path, &records, |message| {
            if let Some(p) = progress.as_mut()
                && done.is_multiple_of(256)
            {
                p(done, total);
            }
            done += 1;
            let channel = message.channel;
            let schema = channel.schema.clone();
            let encoding = channel.message_encoding.clone();
            let kind = kind_of(&schema);
            let entry = topics
                .entry(channel.topic.clone())
                .or_insert_with(|| TopicInfo {
                    topic: channel.topic.clone(),
                    schema: schema.clone(),
                    encoding: encoding.clone(),
                    kind,
                    count: 0,
                    first_ns: message.log_time,
                    last_ns: message.log_time,
                    frame_id: None,
                    size: None,
                    pixel_format: None,
                    is_depth: false,
                });
            entry.count += 1;
            entry.first_ns = entry.first_ns.min(message.log_time);
            entry.last_ns = entry.last_ns.max(message.log_time);
            if kind == TopicKind::Other {
                return Ok(());
            }
            let (expected, expected_text) = expected_encodings(&schema);
            if !expected.contains(&encoding.as_str()) {
                return Err(CaptureError::UnknownEncoding {
                    path: path.to_path_buf(),
                    topic: channel.topic.clone(),
                    schema,
                    found: encoding,
                    expected: expected_text,
                });
            }
            let decoded =
                decode(&schema, &encoding, message.data).map_err(|e| CaptureError::Decode {
                    path: path.to_path_buf(),
                    topic: channel.topic.clone(),
                    schema: format!("{schema} in {encoding}"),
                    log_time_ns: message.log_time,
                    offset: e.offset,
                    why: e.why,
                })?;
            let topic = channel.topic.clone();
            let log_time = message.log_time;
            let stamp = |s: u64| if s == 0 { log_time } else { s };
            match decoded {
                None => {}
                Some(Decoded::Image(mut img)) => {
                    match &mut img {
                        ImagePayload::Raw(m) => {
                            m.stamp_ns = stamp(m.stamp_ns);
                            if entry.size.is_none() {
                                entry.size = Some((m.width, m.height));
                                entry.pixel_format = Some(m.encoding.clone());
                            }
                        }
                        ImagePayload::Compressed(m) => {
                            m.stamp_ns = stamp(m.stamp_ns);
                            if entry.pixel_format.is_none() {
                                entry.pixel_format = Some(m.format.clone());
                            }
                        }
                    }
                    if entry.frame_id.is_none() {
                        entry.frame_id = Some(img.frame_id().to_string());
                        entry.is_depth = img.is_depth();
                    }
                    capture.images.entry(topic).or_default().push(img);
                }
                Some(Decoded::Info(mut info)) => {
                    info.stamp_ns = stamp(info.stamp_ns);
                    if entry.frame_id.is_none() {
                        entry.frame_id = Some(info.frame_id.clone());
                        entry.size = Some((info.width, info.height));
                    }
                    capture.infos.entry(topic).or_default().push(*info);
                }
                Some(Decoded::Tf(transforms)) => {
                    let is_static = topic.ends_with("tf_static");
                    for mut t in transforms {
                        t.stamp_ns = stamp(t.stamp_ns);
                        capture.tf.insert(t, is_static);
                    }
                }
                Some(Decoded::Joints(mut j)) => {
                    j.stamp_ns = stamp(j.stamp_ns);
                    capture.joints.entry(topic).or_default().push(j);
                }
            }
            Ok(())
        })?;
        for list in capture.images.values_mut() {
            list.sort_by_key(ImagePayload::stamp_ns);
        }
        for list in capture.infos.values_mut() {
            list.sort_by_key(|m| m.stamp_ns);
        }
        for list in capture.joints.values_mut() {
            list.sort_by_key(|m| m.stamp_ns);
        }
        capture.tf.finish();
        // Channels without messages are listed too, with a count of 0.
        for c in channels {
            topics.entry(c.topic.clone()).or_insert_with(|| TopicInfo {
                topic: c.topic,
                kind: kind_of(&c.schema),
                schema: c.schema,
                encoding: c.message_encoding,
                count: 0,
                first_ns: 0,
                last_ns: 0,
                frame_id: None,
                size: None,
                pixel_format: None,
                is_depth: false,
            });
        }
        capture.topics = topics.into_values().collect();
        Ok(capture)
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Every topic, sorted by name.
    pub fn topics(&self) -> &[TopicInfo] {
        &self.topics
    }

    /// The TF tree of the whole file.
    pub fn tf(&self) -> &TfTree {
        &self.tf
    }

    /// The images of a topic, by time.
    pub fn images(&self, topic: &str) -> &[ImagePayload] {
        self.images.get(topic).map(Vec::as_slice).unwrap_or(&[])
    }

    /// The calibrations of a topic, by time.
    pub fn camera_infos(&self, topic: &str) -> &[CameraInfoMsg] {
        self.infos.get(topic).map(Vec::as_slice).unwrap_or(&[])
    }

    /// The joint states of every joint-state topic, by topic then time.
    pub fn joint_states(&self) -> &BTreeMap<String, Vec<JointStateMsg>> {
        &self.joints
    }

    /// The span of log times, nanoseconds, when the file has messages.
    pub fn time_span(&self) -> Option<(u64, u64)> {
        let used = || self.topics.iter().filter(|t| t.count > 0);
        let first = used().map(|t| t.first_ns).min()?;
        let last = used().map(|t| t.last_ns).max()?;
        Some((first, last))
    }

    /// The topics as one line for error messages: `name (schema, N messages)`.
    pub fn topic_summary(&self) -> String {
        if self.topics.is_empty() {
            return "none (the file has no messages)".into();
        }
        self.topics
            .iter()
            .map(|t| {
                format!(
                    "{} ({}, {} messages)",
                    t.topic,
                    if t.schema.is_empty() {
                        "no schema"
                    } else {
                        &t.schema
                    },
                    t.count
                )
            })
            .collect::<Vec<_>>()
            .join(", ")
    }
}
