//! One [`Observation`] from a capture: per camera colour, depth (metres), intrinsics and
//! `world_from_camera`, plus the robot's joint state.
//!
//! ## Topic discovery
//! Every colour image topic makes a camera. Its depth, colour-info and depth-info topics are found
//! by the RealSense ROS 2 wrapper's names first (`<ns>/color/image_raw` pairs with
//! `<ns>/aligned_depth_to_color/image_raw`, then `<ns>/depth/image_rect_raw`; camera info is
//! `camera_info` beside each image topic), which covers `/camera/camera/...` (wrapper 4.x) and the
//! older `/camera/...`; then by a shared namespace; then, for calibration, by frame id. Any topic
//! can be named instead ([`CameraTopics`] with only `color` set is completed by discovery).
//!
//! ## Time
//! The first camera's colour frame is picked by [`FrameSelect`]; its depth is the nearest depth
//! image within [`ObservationOptions::tolerance_s`]; other cameras take their colour frame nearest to
//! it within [`ObservationOptions::sync_tolerance_s`]. Transforms are looked up at the colour time:
//! `/tf_static` edges hold always; a dynamic edge is interpolated between its two samples around
//! that time (translation linearly, rotation by slerp). Before its first sample or after its last,
//! the nearest sample is used when it is within [`ObservationOptions::tf_tolerance_s`] (0.1 s by
//! default); farther away the observation fails with [`CaptureError::TfOutOfRange`], which names
//! the edge, its sampled span and the gap.
//!
//! ## Depth registration
//! Depth is registered to colour when it shares the colour image's frame id or comes from an
//! `aligned_depth_to_color` topic; then the two must have the same size. Otherwise each depth pixel
//! is lifted with the depth camera's intrinsics, moved by `color_from_depth` from the TF tree,
//! and projected into the colour image, keeping the nearest surface per pixel.
//!
//! ## World frame
//! Named by [`ObservationOptions::world_frame`]; without a name, the first of `panda_link0`,
//! `base_link`, `base`, `world`, `map` that the TF tree connects to the camera, else the root of the
//! camera's TF chain.

use std::collections::{BTreeMap, BTreeSet};

use copa_geom::camera::{PinholeCamera, PlumbBob};
use nalgebra::{Isometry3, Point2};

use crate::CaptureError;
use crate::error::TfGap;
use crate::folder::CameraFrame;
use crate::images::RgbImage;
use crate::mcap_in::{ImagePayload, McapCapture, TopicKind};
use crate::messages::{CameraInfoMsg, JointStateMsg, TransformMsg};
use crate::pixels::{compressed_to_depth, compressed_to_rgb, image_to_depth, image_to_rgb};

/// Frame names tried, in order, as the world (robot base) frame when none is named.
pub const WORLD_FRAME_CANDIDATES: [&str; 5] = ["panda_link0", "base_link", "base", "world", "map"];

#[derive(Debug, Clone)]
struct Edge {
    parent: String,
    is_static: bool,
    samples: Vec<(u64, Isometry3<f64>)>,
}

/// The transforms of a capture: each child frame's pose in its parent over time.
#[derive(Debug, Clone, Default)]
pub struct TfTree {
    edges: BTreeMap<String, Edge>,
    rejected: usize,
}

impl TfTree {
    /// Adds one transform. A zero or non-finite quaternion is counted in [`TfTree::rejected`] and
    /// dropped; a second parent for a child is ignored (TF is a tree).
    pub fn insert(&mut self, t: TransformMsg, is_static: bool) {
        let Some(iso) = t.isometry() else {
            self.rejected += 1;
            return;
        };
        let edge = self.edges.entry(t.child.clone()).or_insert_with(|| Edge {
            parent: t.parent.clone(),
            is_static,
            samples: Vec::new(),
        });
        if edge.parent != t.parent {
            self.rejected += 1;
            return;
        }
        if is_static {
            edge.is_static = true;
            edge.samples.clear();
        } else if edge.is_static {
            return;
        }
        edge.samples.push((t.stamp_ns, iso));
    }

    /// Sorts the samples by time; call after the last [`TfTree::insert`].
    pub fn finish(&mut self) {
        for e in self.edges.values_mut() {
            e.samples.sort_by_key(|s| s.0);
        }
    }

    /// Transforms dropped for a bad quaternion or a second parent.
    pub fn rejected(&self) -> usize {
        self.rejected
    }

    /// Every frame named in the tree, sorted.
    pub fn frames(&self) -> Vec<String> {
        let mut set: BTreeSet<String> = BTreeSet::new();
        for (child, e) in &self.edges {
            set.insert(child.clone());
            set.insert(e.parent.clone());
        }
        set.into_iter().collect()
    }

    /// Whether the tree names this frame.
    pub fn contains(&self, frame: &str) -> bool {
        self.edges.contains_key(frame) || self.edges.values().any(|e| e.parent == frame)
    }

    /// The edges as `parent -> child` lines, for messages.
    pub fn describe(&self) -> String {
        if self.edges.is_empty() {
            return "none: the capture has no TF messages".into();
        }
        self.edges
            .iter()
            .map(|(c, e)| {
                format!(
                    "{} -> {c}{}",
                    e.parent,
                    if e.is_static { " (static)" } else { "" }
                )
            })
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// The frames from `frame` up to its root, `frame` first.
    fn ancestors(&self, frame: &str) -> Vec<String> {
        let mut out = vec![frame.to_string()];
        let mut current = frame;
        while let Some(e) = self.edges.get(current) {
            if out.contains(&e.parent) || out.len() > 1024 {
                break; // a cycle in a corrupt file
            }
            out.push(e.parent.clone());
            current = &e.parent;
        }
        out
    }

    /// The chain of edges between two frames: the frames from `source` up to the lowest common
    /// ancestor and from `target` up to it, both without the ancestor itself.
    fn path_between(&self, target: &str, source: &str) -> Option<(Vec<String>, Vec<String>)> {
        let up_source = self.ancestors(source);
        let up_target = self.ancestors(target);
        let (i, j) = up_source
            .iter()
            .enumerate()
            .find_map(|(i, f)| up_target.iter().position(|g| g == f).map(|j| (i, j)))?;
        Some((up_source[..i].to_vec(), up_target[..j].to_vec()))
    }

    /// Whether the tree connects two frames (at any time).
    pub fn connects(&self, target: &str, source: &str) -> bool {
        self.path_between(target, source).is_some()
    }

    /// `parent_from_child` of one edge at time `t` (see [`TfTree::lookup`]).
    fn edge_at(&self, child: &str, t: u64, tolerance_s: f64) -> Result<Isometry3<f64>, TfError> {
        let e = self.edges.get(child).ok_or(TfError::NotConnected)?;
        let (Some(first), Some(last)) = (e.samples.first(), e.samples.last()) else {
            return Err(TfError::NotConnected);
        };
        if e.is_static {
            return Ok(last.1);
        }
        let outside = |sample: &(u64, Isometry3<f64>)| {
            let gap_s = sample.0.abs_diff(t) as f64 * 1e-9;
            if gap_s <= tolerance_s {
                Ok(sample.1)
            } else {
                Err(TfError::OutOfRange(Box::new(TfGap {
                    parent: e.parent.clone(),
                    child: child.to_string(),
                    time_ns: t,
                    first_ns: first.0,
                    last_ns: last.0,
                    gap_s,
                    tolerance_s,
                })))
            }
        };
        if t <= first.0 {
            return outside(first);
        }
        if t >= last.0 {
            return outside(last);
        }
        // first.0 < t < last.0: two samples bracket t.
        let i = e.samples.partition_point(|s| s.0 < t);
        let (a, b) = (&e.samples[i - 1], &e.samples[i]);
        if b.0 == t {
            return Ok(b.1);
        }
        let alpha = (t - a.0) as f64 / (b.0 - a.0) as f64;
        let translation = a.1.translation.vector.lerp(&b.1.translation.vector, alpha);
        let rotation =
            a.1.rotation
                .try_slerp(&b.1.rotation, alpha, 1e-12)
                .unwrap_or(if alpha < 0.5 {
                    a.1.rotation
                } else {
                    b.1.rotation
                });
        Ok(Isometry3::from_parts(translation.into(), rotation))
    }

    fn up_to_ancestor(
        &self,
        frames: &[String],
        t: u64,
        tolerance_s: f64,
    ) -> Result<Isometry3<f64>, TfError> {
        let mut acc = Isometry3::identity();
        for f in frames {
            acc = self.edge_at(f, t, tolerance_s)? * acc;
        }
        Ok(acc)
    }

    /// `target_from_source` at time `t`, nanoseconds.
    ///
    /// Each edge of the chain between the frames is evaluated at `t`: a `/tf_static` edge is used
    /// as it is at any time; a dynamic edge is interpolated between the two samples around `t`
    /// (translation linearly, rotation by slerp). Outside an edge's sampled span its nearest sample
    /// is used when it is at most `tolerance_s` seconds away; farther than that the lookup fails
    /// with [`TfError::OutOfRange`], naming the edge and the gap.
    pub fn lookup(
        &self,
        target: &str,
        source: &str,
        t: u64,
        tolerance_s: f64,
    ) -> Result<Isometry3<f64>, TfError> {
        let (from_source, from_target) = self
            .path_between(target, source)
            .ok_or(TfError::NotConnected)?;
        let a_from_source = self.up_to_ancestor(&from_source, t, tolerance_s)?;
        let a_from_target = self.up_to_ancestor(&from_target, t, tolerance_s)?;
        Ok(a_from_target.inverse() * a_from_source)
    }

    /// The root of a frame's chain.
    pub fn root_of(&self, frame: &str) -> String {
        self.ancestors(frame)
            .pop()
            .unwrap_or_else(|| frame.to_string())
    }
}

/// Why a [`TfTree::lookup`] failed.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum TfError {
    /// The tree has no chain of transforms between the two frames.
    NotConnected,
    /// An edge of the chain has no sample within the tolerance of the time asked for.
    OutOfRange(Box<TfGap>),
}

/// The topics of one camera. Only `color` is needed; discovery fills the rest.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Default)]
pub struct CameraTopics {
    /// Camera name (used for output folders and topics).
    pub name: String,
    /// Colour image topic.
    pub color: String,
    /// Depth image topic.
    pub depth: Option<String>,
    /// Colour calibration topic.
    pub color_info: Option<String>,
    /// Depth calibration topic (needed when depth is not registered to colour).
    pub depth_info: Option<String>,
}

/// Which colour frame of the first camera to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FrameSelect {
    /// The first colour frame that has a depth frame within the tolerance.
    #[default]
    First,
    /// The last such frame.
    Last,
    /// The colour frame with this index (0-based, in time order).
    Index(usize),
    /// The colour frame nearest this time, nanoseconds.
    NearestNs(u64),
}

/// How to build an observation.
#[derive(Debug, Clone, PartialEq)]
pub struct ObservationOptions {
    /// The cameras; empty: every discovered camera.
    pub cameras: Vec<CameraTopics>,
    /// Which frame.
    pub frame: FrameSelect,
    /// Largest time between a colour image and its depth image, seconds.
    pub tolerance_s: f64,
    /// Largest time between the first camera's colour image and the other cameras', seconds.
    pub sync_tolerance_s: f64,
    /// The world (robot base) frame; `None`: see the module docs.
    pub world_frame: Option<String>,
    /// Metres per unit of 16-bit depth.
    pub depth_scale: f64,
    /// How far outside a dynamic TF edge's samples a lookup may fall and still use the nearest
    /// sample, seconds (see [`TfTree::lookup`]).
    pub tf_tolerance_s: f64,
}

impl Default for ObservationOptions {
    fn default() -> Self {
        ObservationOptions {
            cameras: Vec::new(),
            frame: FrameSelect::First,
            tolerance_s: 0.05,
            sync_tolerance_s: 0.2,
            world_frame: None,
            depth_scale: 0.001,
            tf_tolerance_s: 0.1,
        }
    }
}

/// How a camera's depth was brought into its colour image.
#[derive(Debug, Clone, PartialEq)]
pub enum Registration {
    /// The depth image was already registered to colour.
    Aligned,
    /// The depth image was reprojected from its own camera.
    Reprojected {
        /// The depth camera's frame.
        depth_frame_id: String,
        /// `color_from_depth` used.
        color_from_depth: Isometry3<f64>,
    },
}

/// One camera of an observation.
#[derive(Debug, Clone)]
pub struct ObservedCamera {
    /// The topics it came from.
    pub topics: CameraTopics,
    /// The colour image's optical frame.
    pub frame_id: String,
    /// Time of the colour image, nanoseconds.
    pub color_stamp_ns: u64,
    /// Time of the depth image, nanoseconds.
    pub depth_stamp_ns: u64,
    /// How depth was registered.
    pub registration: Registration,
    /// Colour, registered depth (metres, NaN = none), intrinsics and `world_from_camera`. Its
    /// `name` is the camera's name.
    pub frame: CameraFrame,
}

/// Everything the pipeline needs from one moment of a capture.
#[derive(Debug, Clone)]
pub struct Observation {
    /// Time of the first camera's colour image, nanoseconds.
    pub stamp_ns: u64,
    /// The world (robot base) frame every pose is in.
    pub world_frame: String,
    /// The cameras.
    pub cameras: Vec<ObservedCamera>,
    /// The robot's joint state nearest in time, when the capture has one.
    pub joint_state: Option<JointStateMsg>,
}

fn strip_compressed(topic: &str) -> &str {
    topic
        .strip_suffix("/compressedDepth")
        .or_else(|| topic.strip_suffix("/compressed"))
        .unwrap_or(topic)
}

fn parent_of(topic: &str) -> &str {
    topic.rsplit_once('/').map(|(p, _)| p).unwrap_or("")
}

/// The camera namespace of a colour topic: the path before its `color`/`rgb` segment, or its parent.
fn namespace(color: &str) -> String {
    let t = strip_compressed(color);
    let segs: Vec<&str> = t.split('/').collect();
    match segs
        .iter()
        .rposition(|s| s.contains("color") || s.contains("rgb"))
    {
        Some(i) if i > 0 => segs[..i].join("/"),
        _ => parent_of(t).to_string(),
    }
}

fn nearest<T>(items: &[T], t: u64, stamp: impl Fn(&T) -> u64) -> Option<(usize, f64)> {
    items
        .iter()
        .enumerate()
        .map(|(i, m)| (i, stamp(m).abs_diff(t) as f64 * 1e-9))
        .min_by(|a, b| a.1.total_cmp(&b.1))
}

/// Intrinsics from a calibration; `None` width/height use the image's size.
fn intrinsics(
    info: &CameraInfoMsg,
    image: (usize, usize),
    topic: &str,
) -> Result<PinholeCamera, String> {
    let k = info.k;
    if k.iter().all(|&v| v == 0.0) {
        return Err(format!(
            "`{topic}` has an all-zero K (the camera is not calibrated)"
        ));
    }
    let (w, h) = if info.width == 0 || info.height == 0 {
        (image.0 as u32, image.1 as u32)
    } else {
        (info.width, info.height)
    };
    if (w as usize, h as usize) != image {
        return Err(format!(
            "`{topic}` is for {w}x{h} images, but the images are {}x{}",
            image.0, image.1
        ));
    }
    let model = info.distortion_model.to_ascii_lowercase();
    let extra_zero = info.d.iter().skip(5).all(|&v| v == 0.0);
    let all_zero = info.d.iter().all(|&v| v == 0.0);
    let distortion = if all_zero {
        None
    } else if matches!(
        model.as_str(),
        "plumb_bob" | "rational_polynomial" | "brown_conrady" | "brown-conrady"
    ) && extra_zero
    {
        let mut d = [0.0; 5];
        for (slot, v) in d.iter_mut().zip(&info.d) {
            *slot = *v;
        }
        PlumbBob::from_coefficients(d)
    } else {
        return Err(format!(
            "`{topic}` uses distortion model `{}` with coefficients {:?}; copa reads plumb_bob (k1 k2 p1 p2 k3) or undistorted images",
            info.distortion_model, info.d
        ));
    };
    let camera = PinholeCamera {
        width: w,
        height: h,
        fx: k[0],
        fy: k[4],
        cx: k[2],
        cy: k[5],
        distortion,
    };
    camera.validate().map_err(|e| format!("`{topic}`: {e}"))?;
    Ok(camera)
}

/// Reprojects depth from its own camera into the colour camera (nearest surface wins).
pub fn reproject_depth(
    depth: &[f32],
    depth_camera: &PinholeCamera,
    color_camera: &PinholeCamera,
    color_from_depth: &Isometry3<f64>,
) -> Vec<f32> {
    let (cw, ch) = (color_camera.width as usize, color_camera.height as usize);
    let mut out = vec![f32::NAN; cw * ch];
    let dw = depth_camera.width as usize;
    for (i, &d) in depth.iter().enumerate() {
        if !(d.is_finite() && d > 0.0) {
            continue;
        }
        let pixel = Point2::new((i % dw) as f64, (i / dw) as f64);
        let p = color_from_depth * depth_camera.back_project(&pixel, f64::from(d));
        let Some(q) = color_camera.project(&p) else {
            continue;
        };
        if !color_camera.contains(&q) {
            continue;
        }
        let (u, v) = (q.x.round().max(0.0) as usize, q.y.round().max(0.0) as usize);
        if u >= cw || v >= ch {
            continue;
        }
        let z = p.z as f32;
        let slot = &mut out[v * cw + u];
        if slot.is_nan() || z < *slot {
            *slot = z;
        }
    }
    out
}

impl McapCapture {
    fn err_no_camera(&self, why: String) -> CaptureError {
        CaptureError::NoCamera {
            path: self.path.clone(),
            why,
            found: self.topic_summary(),
        }
    }

    fn image_topics(&self, depth: bool) -> Vec<String> {
        self.topics
            .iter()
            .filter(|t| {
                matches!(t.kind, TopicKind::Image | TopicKind::CompressedImage)
                    && t.count > 0
                    && t.is_depth == depth
            })
            .map(|t| t.topic.clone())
            .collect()
    }

    fn info_for(&self, image_topic: &str) -> Option<String> {
        let beside = format!("{}/camera_info", parent_of(strip_compressed(image_topic)));
        if self.infos.contains_key(&beside) {
            return Some(beside);
        }
        let frame = self.images(image_topic).first()?.frame_id().to_string();
        self.infos
            .iter()
            .find(|(_, list)| list.first().is_some_and(|m| m.frame_id == frame))
            .map(|(t, _)| t.clone())
    }

    /// Fills the missing topics of a camera by discovery.
    pub fn complete_camera(&self, partial: &CameraTopics) -> CameraTopics {
        let mut cam = partial.clone();
        let ns = namespace(&cam.color);
        if cam.name.is_empty() {
            cam.name = ns
                .rsplit('/')
                .find(|s| !s.is_empty())
                .unwrap_or("camera")
                .to_string();
        }
        if cam.depth.is_none() {
            let depths = self.image_topics(true);
            let preferred = [
                "aligned_depth_to_color/image_raw",
                "aligned_depth_to_color/image_raw/compressedDepth",
                "depth/image_rect_raw",
                "depth/image_raw",
                "depth_registered/image_raw",
                "depth/image_rect",
                "depth",
            ];
            cam.depth = preferred
                .iter()
                .map(|p| format!("{ns}/{p}"))
                .find(|t| depths.contains(t))
                .or_else(|| {
                    depths
                        .iter()
                        .find(|d| !ns.is_empty() && d.starts_with(&format!("{ns}/")))
                        .cloned()
                })
                .or_else(|| {
                    (depths.len() == 1 && self.image_topics(false).len() == 1)
                        .then(|| depths[0].clone())
                });
        }
        if cam.color_info.is_none() {
            cam.color_info = self.info_for(&cam.color);
        }
        if cam.depth_info.is_none()
            && let Some(d) = &cam.depth
        {
            cam.depth_info = self.info_for(d);
        }
        cam
    }

    /// The cameras found by topic discovery (see the module docs), sorted by colour topic.
    pub fn cameras(&self) -> Vec<CameraTopics> {
        let mut out: Vec<CameraTopics> = self
            .image_topics(false)
            .into_iter()
            .map(|color| {
                self.complete_camera(&CameraTopics {
                    color,
                    ..CameraTopics::default()
                })
            })
            .collect();
        // Unique names.
        let mut seen: BTreeMap<String, usize> = BTreeMap::new();
        for cam in &mut out {
            let n = seen.entry(cam.name.clone()).or_insert(0);
            *n += 1;
            if *n > 1 {
                cam.name = format!("{}_{}", cam.name, n);
            }
        }
        out
    }

    /// The cameras `options` name, completed by discovery, or every discovered camera when it
    /// names none.
    pub fn cameras_for(&self, options: &ObservationOptions) -> Vec<CameraTopics> {
        if options.cameras.is_empty() {
            self.cameras()
        } else {
            options
                .cameras
                .iter()
                .map(|c| self.complete_camera(c))
                .collect()
        }
    }

    fn resolve_cameras(
        &self,
        options: &ObservationOptions,
    ) -> Result<Vec<CameraTopics>, CaptureError> {
        let cams = self.cameras_for(options);
        if cams.is_empty() {
            return Err(self.err_no_camera(
                "no colour image topic (sensor_msgs/msg/Image, sensor_msgs/msg/CompressedImage, foxglove.RawImage or foxglove.CompressedImage with a colour encoding)".into(),
            ));
        }
        for c in &cams {
            if self.images(&c.color).is_empty() {
                return Err(self.err_no_camera(format!(
                    "colour topic `{}` is absent or has no image messages",
                    c.color
                )));
            }
        }
        Ok(cams)
    }

    /// The colour frame times of a camera's colour topic, nanoseconds, in order.
    pub fn color_stamps(&self, camera: &CameraTopics) -> Vec<u64> {
        self.images(&camera.color)
            .iter()
            .map(ImagePayload::stamp_ns)
            .collect()
    }

    fn world_frame(
        &self,
        options: &ObservationOptions,
        camera_frame: &str,
    ) -> Result<String, CaptureError> {
        if let Some(w) = &options.world_frame {
            return Ok(w.clone());
        }
        if !self.tf.contains(camera_frame) {
            return Err(CaptureError::NoTransform {
                path: self.path.clone(),
                from: camera_frame.into(),
                to: format!("a world frame ({})", WORLD_FRAME_CANDIDATES.join(", ")),
                known: self.tf.describe(),
            });
        }
        Ok(WORLD_FRAME_CANDIDATES
            .iter()
            .find(|c| self.tf.connects(c, camera_frame))
            .map(|c| c.to_string())
            .unwrap_or_else(|| self.tf.root_of(camera_frame)))
    }

    /// `target_from_source` at time `t` from the TF tree, as a [`CaptureError`] when it fails.
    fn transform(
        &self,
        target: &str,
        source: &str,
        t: u64,
        options: &ObservationOptions,
    ) -> Result<Isometry3<f64>, CaptureError> {
        self.tf
            .lookup(target, source, t, options.tf_tolerance_s)
            .map_err(|e| match e {
                TfError::OutOfRange(gap) => CaptureError::TfOutOfRange {
                    path: self.path.clone(),
                    from: source.into(),
                    to: target.into(),
                    gap,
                },
                _ => CaptureError::NoTransform {
                    path: self.path.clone(),
                    from: source.into(),
                    to: target.into(),
                    known: self.tf.describe(),
                },
            })
    }

    fn decode_color(&self, topic: &str, m: &ImagePayload) -> Result<RgbImage, CaptureError> {
        match m {
            ImagePayload::Raw(m) => image_to_rgb(m),
            ImagePayload::Compressed(m) => compressed_to_rgb(m),
        }
        .map_err(|what| CaptureError::Unsupported {
            path: self.path.clone(),
            topic: topic.into(),
            what,
        })
    }

    fn decode_depth(
        &self,
        topic: &str,
        m: &ImagePayload,
        scale: f64,
    ) -> Result<(usize, usize, Vec<f32>), CaptureError> {
        match m {
            ImagePayload::Raw(m) => {
                image_to_depth(m, scale).map(|d| (m.width as usize, m.height as usize, d))
            }
            ImagePayload::Compressed(m) => compressed_to_depth(m, scale),
        }
        .map_err(|what| CaptureError::Unsupported {
            path: self.path.clone(),
            topic: topic.into(),
            what,
        })
    }

    fn camera_info(
        &self,
        camera: &str,
        topic: &Option<String>,
        image_topic: &str,
        frame_id: &str,
        t: u64,
        size: (usize, usize),
    ) -> Result<PinholeCamera, CaptureError> {
        let fail = |why: String| CaptureError::CameraInfo {
            path: self.path.clone(),
            camera: camera.into(),
            why,
        };
        let Some(topic) = topic else {
            return Err(fail(format!(
                "expected `{}/camera_info` beside `{image_topic}`, or a calibration topic with frame_id `{frame_id}`; calibration topics found: [{}]",
                parent_of(strip_compressed(image_topic)),
                self.infos.keys().cloned().collect::<Vec<_>>().join(", ")
            )));
        };
        let infos = self.camera_infos(topic);
        let (i, _) = nearest(infos, t, |m| m.stamp_ns)
            .ok_or_else(|| fail(format!("calibration topic `{topic}` has no messages")))?;
        intrinsics(&infos[i], size, topic).map_err(fail)
    }

    fn observe_camera(
        &self,
        cam: &CameraTopics,
        index: usize,
        options: &ObservationOptions,
        world: Option<&str>,
    ) -> Result<(ObservedCamera, String), CaptureError> {
        let colors = self.images(&cam.color);
        let color_msg = &colors[index];
        let t = color_msg.stamp_ns();
        let frame_id = color_msg.frame_id().to_string();
        let rgb = self.decode_color(&cam.color, color_msg)?;
        let size = (rgb.width, rgb.height);
        let camera =
            self.camera_info(&cam.name, &cam.color_info, &cam.color, &frame_id, t, size)?;
        let depth_topic = cam.depth.clone().ok_or_else(|| {
            self.err_no_camera(format!(
                "camera `{}` (colour `{}`) has no depth topic; expected `{}/aligned_depth_to_color/image_raw` or another depth image topic (16UC1 or 32FC1) in its namespace, or one named explicitly",
                cam.name,
                cam.color,
                namespace(&cam.color)
            ))
        })?;
        let depths = self.images(&depth_topic);
        let near = nearest(depths, t, ImagePayload::stamp_ns);
        let (di, dt) = match near {
            Some((i, dt)) if dt <= options.tolerance_s => (i, dt),
            other => {
                return Err(CaptureError::NoFrameNear {
                    path: self.path.clone(),
                    topic: depth_topic,
                    time_ns: t,
                    tolerance_s: options.tolerance_s,
                    nearest_s: other.map(|o| o.1).unwrap_or(f64::INFINITY),
                });
            }
        };
        let _ = dt;
        let depth_msg = &depths[di];
        let (dw, dh, raw_depth) =
            self.decode_depth(&depth_topic, depth_msg, options.depth_scale)?;
        let depth_frame = depth_msg.frame_id().to_string();
        let aligned = depth_frame == frame_id
            || depth_frame.is_empty()
            || depth_topic.contains("aligned_depth_to_color");
        let (depth, registration) = if aligned {
            if (dw, dh) != size {
                return Err(CaptureError::ImageSizes {
                    path: self.path.clone(),
                    color_topic: cam.color.clone(),
                    color: size,
                    depth_topic,
                    depth: (dw, dh),
                });
            }
            (raw_depth, Registration::Aligned)
        } else {
            let depth_camera = self.camera_info(
                &cam.name,
                &cam.depth_info,
                &depth_topic,
                &depth_frame,
                depth_msg.stamp_ns(),
                (dw, dh),
            )?;
            let color_from_depth = self.transform(&frame_id, &depth_frame, t, options)?;
            (
                reproject_depth(&raw_depth, &depth_camera, &camera, &color_from_depth),
                Registration::Reprojected {
                    depth_frame_id: depth_frame,
                    color_from_depth,
                },
            )
        };
        let world = match world {
            Some(w) => w.to_string(),
            None => self.world_frame(options, &frame_id)?,
        };
        let world_from_camera = self.transform(&world, &frame_id, t, options)?;
        Ok((
            ObservedCamera {
                topics: cam.clone(),
                frame_id,
                color_stamp_ns: t,
                depth_stamp_ns: depth_msg.stamp_ns(),
                registration,
                frame: CameraFrame {
                    name: cam.name.clone(),
                    rgb,
                    depth,
                    camera,
                    world_from_camera,
                },
            },
            world,
        ))
    }

    /// Builds an observation (see the module docs for the rules).
    pub fn observation(&self, options: &ObservationOptions) -> Result<Observation, CaptureError> {
        let cams = self.resolve_cameras(options)?;
        let first = &cams[0];
        let colors = self.images(&first.color);
        let paired = |i: &usize| {
            let t = colors[*i].stamp_ns();
            first.depth.as_ref().is_none_or(|d| {
                nearest(self.images(d), t, ImagePayload::stamp_ns)
                    .is_some_and(|n| n.1 <= options.tolerance_s)
            })
        };
        let index = match options.frame {
            FrameSelect::First => (0..colors.len()).find(paired).unwrap_or(0),
            FrameSelect::Last => (0..colors.len())
                .rev()
                .find(paired)
                .unwrap_or(colors.len() - 1),
            FrameSelect::Index(i) => {
                if i >= colors.len() {
                    return Err(self.err_no_camera(format!(
                        "frame index {i} asked for, but `{}` has {} images",
                        first.color,
                        colors.len()
                    )));
                }
                i
            }
            FrameSelect::NearestNs(t) => nearest(colors, t, ImagePayload::stamp_ns)
                .map(|n| n.0)
                .unwrap_or(0),
        };
        let (head, world) = self.observe_camera(first, index, options, None)?;
        let t = head.color_stamp_ns;
        let mut cameras = vec![head];
        for cam in &cams[1..] {
            let list = self.images(&cam.color);
            let (i, dt) = nearest(list, t, ImagePayload::stamp_ns).unwrap_or((0, f64::INFINITY));
            if dt > options.sync_tolerance_s {
                return Err(CaptureError::NoFrameNear {
                    path: self.path.clone(),
                    topic: cam.color.clone(),
                    time_ns: t,
                    tolerance_s: options.sync_tolerance_s,
                    nearest_s: dt,
                });
            }
            cameras.push(self.observe_camera(cam, i, options, Some(&world))?.0);
        }
        let joint_state = self
            .joints
            .values()
            .next()
            .and_then(|list| nearest(list, t, |m| m.stamp_ns).map(|(i, _)| list[i].clone()));
        Ok(Observation {
            stamp_ns: t,
            world_frame: world,
            cameras,
            joint_state,
        })
    }
}

/// Opens a capture, an MCAP file or a capture folder, as one [`Observation`]: the entry point for
/// commands that take either.
///
/// - A folder (or the path of its `camera.json`) is read with
///   [`CaptureFolder`](crate::folder::CaptureFolder): one camera named after the folder, the frame
///   chosen by `options.frame` ([`FrameSelect::First`], [`FrameSelect::Last`] or
///   [`FrameSelect::Index`] into the folder's frames; folders have no times, so
///   [`FrameSelect::NearestNs`] is refused), depth registered to colour, the world frame
///   `options.world_frame` or `world`, stamps 0 and no joint state. Topic options do not apply.
/// - Anything else is read as an MCAP file with [`McapCapture::read`] and
///   [`McapCapture::observation`] with `options`.
pub fn open(
    path: &std::path::Path,
    options: &ObservationOptions,
) -> Result<Observation, CaptureError> {
    let dir = if path.is_dir() {
        Some(path)
    } else if path.file_name().is_some_and(|n| n == "camera.json") {
        path.parent()
    } else {
        None
    };
    let Some(dir) = dir else {
        return McapCapture::read(path)?.observation(options);
    };
    let folder = crate::folder::CaptureFolder::open(dir)?;
    let frames = folder.frames();
    let index = match options.frame {
        FrameSelect::First => 0,
        FrameSelect::Last => frames.len().saturating_sub(1),
        FrameSelect::Index(i) => i,
        FrameSelect::NearestNs(t) => {
            return Err(CaptureError::MissingFrame {
                dir: dir.to_path_buf(),
                frame: format!(
                    "nearest {t} ns (a capture folder has no times: choose a frame by index)"
                ),
                available: frames.join(", "),
            });
        }
    };
    let Some(name) = frames.get(index) else {
        return Err(CaptureError::MissingFrame {
            dir: dir.to_path_buf(),
            frame: format!("number {index} (counting from 0)"),
            available: frames.join(", "),
        });
    };
    let frame = folder.load(name)?;
    let camera_name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "camera".into());
    Ok(Observation {
        stamp_ns: 0,
        world_frame: options
            .world_frame
            .clone()
            .unwrap_or_else(|| "world".into()),
        cameras: vec![ObservedCamera {
            topics: CameraTopics {
                name: camera_name,
                ..CameraTopics::default()
            },
            frame_id: String::new(),
            color_stamp_ns: 0,
            depth_stamp_ns: 0,
            registration: Registration::Aligned,
            frame,
        }],
        joint_state: None,
    })
}
