//! MCAP output: captures as ROS 2 bags, and plans as Foxglove scenes.
//!
//! - [`Ros2CaptureWriter`] writes camera frames the way the RealSense ROS 2 wrapper names them
//!   (`/<camera>/<camera>/color/image_raw`, `.../aligned_depth_to_color/image_raw`, their
//!   `camera_info`, and `world_from_camera` on `/tf`), in CDR with `ros2msg` schemas, so that
//!   `ros2 bag play`, Foxglove and copa itself read them. Depth is `32FC1` metres by default (exact)
//!   or `16UC1` millimetres.
//! - [`FoxgloveWriter`] writes what a user opens in Foxglove to look at a plan: the input images
//!   (`foxglove.RawImage`), calibrations, a coloured `foxglove.PointCloud` in the world frame,
//!   `foxglove.SceneUpdate` entities (grasp candidates, the chosen gripper, part vectors and
//!   surfaces, target poses, the hand's path) and `foxglove.FrameTransforms` on `/tf`, all in the
//!   `json` encoding with generated JSON Schemas. copa reads these files back as captures.
//!
//! Both write zstd-compressed chunks with a summary, as `ros2 bag record` does.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use serde::Serialize;

use crate::CaptureError;
use crate::cdr;
use crate::folder::CameraFrame;
use crate::foxglove::{
    self, ArrowPrimitive, CameraCalibration, Color, CubePrimitive, FrameTransform, FrameTransforms,
    KeyValuePair, LinePrimitive, PackedElementField, PointCloud, Pose, RawImage, SceneEntity,
    SceneUpdate, SpherePrimitive, TextPrimitive, Time, to_b64,
};
use crate::messages::{CameraInfoMsg, ImageMsg, JointStateMsg, TransformMsg};
use crate::plan::{ElementKind, Plan};

fn write_err(path: &Path, e: impl std::fmt::Display) -> CaptureError {
    CaptureError::Write {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// The MCAP writer both writers share: a file, its channels by topic, a sequence counter.
struct Out {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    channels: BTreeMap<String, u16>,
    sequence: u32,
}

impl std::fmt::Debug for Out {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Out")
            .field("path", &self.path)
            .field("channels", &self.channels)
            .finish_non_exhaustive()
    }
}

impl Out {
    fn create(path: &Path, profile: &str) -> Result<Out, CaptureError> {
        let file = File::create(path).map_err(|source| CaptureError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let writer = mcap::WriteOptions::new()
            .profile(profile)
            .library(concat!("copa-capture ", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            .create(BufWriter::new(file))
            .map_err(|e| write_err(path, e))?;
        Ok(Out {
            path: path.to_path_buf(),
            writer,
            channels: BTreeMap::new(),
            sequence: 0,
        })
    }

    fn channel(
        &mut self,
        topic: &str,
        schema: &str,
        schema_encoding: &str,
        schema_data: &[u8],
        message_encoding: &str,
    ) -> Result<u16, CaptureError> {
        if let Some(&id) = self.channels.get(topic) {
            return Ok(id);
        }
        let schema_id = self
            .writer
            .add_schema(schema, schema_encoding, schema_data)
            .map_err(|e| write_err(&self.path, e))?;
        let id = self
            .writer
            .add_channel(schema_id, topic, message_encoding, &BTreeMap::new())
            .map_err(|e| write_err(&self.path, e))?;
        self.channels.insert(topic.into(), id);
        Ok(id)
    }

    fn write(&mut self, channel: u16, stamp_ns: u64, data: &[u8]) -> Result<(), CaptureError> {
        self.sequence = self.sequence.wrapping_add(1);
        self.writer
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: channel,
                    sequence: self.sequence,
                    log_time: stamp_ns,
                    publish_time: stamp_ns,
                },
                data,
            )
            .map_err(|e| write_err(&self.path, e))
    }

    fn finish(mut self) -> Result<(), CaptureError> {
        self.writer.finish().map_err(|e| write_err(&self.path, e))?;
        Ok(())
    }
}

/// How depth is stored in a ROS 2 capture.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DepthEncoding {
    /// `32FC1` metres (exact; NaN = no reading).
    #[default]
    Float32,
    /// `16UC1` millimetres (the RealSense default; 0 = no reading, beyond 65.535 m lost).
    Millimetres16,
}

/// Settings of [`Ros2CaptureWriter`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Ros2WriteOptions {
    /// The parent frame of every camera pose on `/tf`.
    pub world_frame: String,
    /// Depth encoding.
    pub depth: DepthEncoding,
}

impl Default for Ros2WriteOptions {
    fn default() -> Self {
        Ros2WriteOptions {
            world_frame: "world".into(),
            depth: DepthEncoding::Float32,
        }
    }
}

/// Writes camera frames as a ROS 2 MCAP (see the module docs).
#[derive(Debug)]
pub struct Ros2CaptureWriter {
    out: Out,
    options: Ros2WriteOptions,
}

/// The topics [`Ros2CaptureWriter`] uses for a camera: colour, depth, colour info, depth info.
pub fn ros2_topics(camera: &str) -> [String; 4] {
    let ns = format!("/{camera}/{camera}");
    [
        format!("{ns}/color/image_raw"),
        format!("{ns}/aligned_depth_to_color/image_raw"),
        format!("{ns}/color/camera_info"),
        format!("{ns}/aligned_depth_to_color/camera_info"),
    ]
}

/// Camera info for a camera (plumb-bob, `P = [K | 0]`).
pub fn camera_info_msg(
    stamp_ns: u64,
    frame_id: &str,
    c: &copa_geom::camera::PinholeCamera,
) -> CameraInfoMsg {
    CameraInfoMsg {
        stamp_ns,
        frame_id: frame_id.into(),
        width: c.width,
        height: c.height,
        distortion_model: "plumb_bob".into(),
        d: c.distortion
            .map(|d| d.coefficients().to_vec())
            .unwrap_or_else(|| vec![0.0; 5]),
        k: [c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0],
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: [
            c.fx, 0.0, c.cx, 0.0, 0.0, c.fy, c.cy, 0.0, 0.0, 0.0, 1.0, 0.0,
        ],
    }
}

fn check_sizes(path: &Path, frame: &CameraFrame) -> Result<(usize, usize), CaptureError> {
    let (w, h) = (frame.camera.width as usize, frame.camera.height as usize);
    if frame.rgb.width != w || frame.rgb.height != h || frame.rgb.data.len() != w * h * 3 {
        return Err(CaptureError::Size {
            path: path.to_path_buf(),
            expected: format!("{w}x{h}"),
            got: format!("colour {}x{}", frame.rgb.width, frame.rgb.height),
        });
    }
    if frame.depth.len() != w * h {
        return Err(CaptureError::Size {
            path: path.to_path_buf(),
            expected: format!("{w}x{h} = {} depth values", w * h),
            got: format!("{} depth values", frame.depth.len()),
        });
    }
    Ok((w, h))
}

fn rgb_msg(stamp_ns: u64, frame_id: &str, frame: &CameraFrame) -> ImageMsg {
    ImageMsg {
        stamp_ns,
        frame_id: frame_id.into(),
        width: frame.camera.width,
        height: frame.camera.height,
        encoding: "rgb8".into(),
        is_bigendian: false,
        step: frame.camera.width * 3,
        data: frame.rgb.data.clone(),
    }
}

fn depth_msg(stamp_ns: u64, frame_id: &str, frame: &CameraFrame, enc: DepthEncoding) -> ImageMsg {
    let (encoding, bpp, data): (&str, u32, Vec<u8>) = match enc {
        DepthEncoding::Float32 => (
            "32FC1",
            4,
            frame.depth.iter().flat_map(|d| d.to_le_bytes()).collect(),
        ),
        DepthEncoding::Millimetres16 => (
            "16UC1",
            2,
            frame
                .depth
                .iter()
                .flat_map(|&d| {
                    let mm = (f64::from(d) * 1000.0).round();
                    let v = if mm.is_finite() && mm > 0.0 && mm <= 65535.0 {
                        mm as u16
                    } else {
                        0
                    };
                    v.to_le_bytes()
                })
                .collect(),
        ),
    };
    ImageMsg {
        stamp_ns,
        frame_id: frame_id.into(),
        width: frame.camera.width,
        height: frame.camera.height,
        encoding: encoding.into(),
        is_bigendian: false,
        step: frame.camera.width * bpp,
        data,
    }
}

impl Ros2CaptureWriter {
    /// Creates the file.
    pub fn create(
        path: &Path,
        options: Ros2WriteOptions,
    ) -> Result<Ros2CaptureWriter, CaptureError> {
        Ok(Ros2CaptureWriter {
            out: Out::create(path, "ros2")?,
            options,
        })
    }

    fn ros_channel(&mut self, topic: &str, schema: &str) -> Result<u16, CaptureError> {
        let def = cdr::ros2msg_definition(schema).unwrap_or("");
        self.out
            .channel(topic, schema, "ros2msg", def.as_bytes(), "cdr")
    }

    /// Writes one frame of a camera at a time: colour, registered depth, both camera infos and
    /// `world_from_camera` on `/tf` (child frame `<camera>_color_optical_frame`).
    pub fn write_frame(
        &mut self,
        camera: &str,
        stamp_ns: u64,
        frame: &CameraFrame,
    ) -> Result<(), CaptureError> {
        check_sizes(&self.out.path, frame)?;
        let optical = format!("{camera}_color_optical_frame");
        let [color, depth, color_info, depth_info] = ros2_topics(camera);
        let info = cdr::encode_camera_info(&camera_info_msg(stamp_ns, &optical, &frame.camera));
        let tf = cdr::encode_tf_message(&[TransformMsg::from_isometry(
            stamp_ns,
            &self.options.world_frame,
            &optical,
            &frame.world_from_camera,
        )]);
        let ch = self.ros_channel("/tf", "tf2_msgs/msg/TFMessage")?;
        self.out.write(ch, stamp_ns, &tf)?;
        let ch = self.ros_channel(&color_info, "sensor_msgs/msg/CameraInfo")?;
        self.out.write(ch, stamp_ns, &info)?;
        let ch = self.ros_channel(&depth_info, "sensor_msgs/msg/CameraInfo")?;
        self.out.write(ch, stamp_ns, &info)?;
        let ch = self.ros_channel(&color, "sensor_msgs/msg/Image")?;
        self.out.write(
            ch,
            stamp_ns,
            &cdr::encode_image(&rgb_msg(stamp_ns, &optical, frame)),
        )?;
        let ch = self.ros_channel(&depth, "sensor_msgs/msg/Image")?;
        let d = depth_msg(stamp_ns, &optical, frame, self.options.depth);
        self.out.write(ch, stamp_ns, &cdr::encode_image(&d))?;
        Ok(())
    }

    /// Writes a joint state on `/joint_states`.
    pub fn write_joint_state(&mut self, joints: &JointStateMsg) -> Result<(), CaptureError> {
        let ch = self.ros_channel("/joint_states", "sensor_msgs/msg/JointState")?;
        self.out
            .write(ch, joints.stamp_ns, &cdr::encode_joint_state(joints))
    }

    /// Writes the summary and closes the file.
    pub fn finish(self) -> Result<(), CaptureError> {
        self.out.finish()
    }
}

/// Settings of [`FoxgloveWriter`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FoxgloveWriteOptions {
    /// The world frame (the robot base).
    pub world_frame: String,
    /// Keep every n-th pixel in each direction for the point cloud (1 = all).
    pub cloud_stride: usize,
}

impl Default for FoxgloveWriteOptions {
    fn default() -> Self {
        FoxgloveWriteOptions {
            world_frame: "world".into(),
            cloud_stride: 2,
        }
    }
}

/// Writes a Foxglove MCAP of a capture and a plan (see the module docs).
#[derive(Debug)]
pub struct FoxgloveWriter {
    out: Out,
    options: FoxgloveWriteOptions,
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Color {
    Color::rgba(r, g, b, a)
}

fn v3(p: Vector3<f64>) -> foxglove::Vector3 {
    p.into()
}

/// Line segments of a parallel gripper in the hand frame (z = approach, y = closing), opened to
/// `width` metres, with the fingertips at the origin.
fn gripper_segments(width: f64) -> Vec<foxglove::Vector3> {
    let half = (width / 2.0).clamp(0.005, 0.06);
    let (finger, stem) = (0.045, 0.05);
    let p = |x: f64, y: f64, z: f64| v3(Vector3::new(x, y, z));
    vec![
        p(0.0, -half, 0.0),
        p(0.0, -half, -finger),
        p(0.0, half, 0.0),
        p(0.0, half, -finger),
        p(0.0, -half, -finger),
        p(0.0, half, -finger),
        p(0.0, 0.0, -finger),
        p(0.0, 0.0, -finger - stem),
    ]
}

fn gripper_line(pose: &Isometry3<f64>, width: f64, thickness: f64, c: Color) -> LinePrimitive {
    LinePrimitive {
        kind: 2,
        pose: Pose::from_isometry(pose),
        thickness,
        scale_invariant: false,
        points: gripper_segments(width),
        color: c,
        colors: Vec::new(),
        indices: Vec::new(),
    }
}

/// The rotation taking +x to `dir` (the pose of a Foxglove arrow).
fn x_to(dir: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::rotation_between(&Vector3::x(), dir).unwrap_or_else(|| {
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI)
    })
}

fn entity(stamp_ns: u64, frame: &str, id: &str) -> SceneEntity {
    SceneEntity::new(stamp_ns, frame, id)
}

fn label(at: Vector3<f64>, text: &str) -> TextPrimitive {
    TextPrimitive {
        pose: Pose::from_isometry(&Isometry3::translation(at.x, at.y, at.z)),
        billboard: true,
        font_size: 14.0,
        scale_invariant: true,
        color: color(1.0, 1.0, 1.0, 1.0),
        text: text.into(),
    }
}

/// The scene entities of a plan (world frame), as written by [`FoxgloveWriter::write_plan`].
pub fn plan_scene(stamp_ns: u64, plan: &Plan) -> SceneUpdate {
    let world = plan.world_frame.as_str();
    let mut entities = Vec::new();
    if let Some(g) = &plan.grasp {
        let mut cands = entity(stamp_ns, world, "grasp_candidates");
        for c in &g.candidates {
            cands.lines.push(gripper_line(
                &c.pose.isometry(),
                c.width,
                0.001,
                color(0.7, 0.7, 0.7, 0.5),
            ));
        }
        entities.push(cands);
        let mut chosen = entity(stamp_ns, world, "grasp");
        let pose = g.chosen.pose.isometry();
        chosen.lines.push(gripper_line(
            &pose,
            g.chosen.width,
            0.004,
            color(0.1, 0.9, 0.2, 1.0),
        ));
        chosen.texts.push(label(
            pose.translation.vector + Vector3::new(0.0, 0.0, 0.12),
            &format!(
                "grasp {}",
                g.part.as_deref().or(g.object.as_deref()).unwrap_or("")
            ),
        ));
        chosen.metadata.push(KeyValuePair {
            key: "score".into(),
            value: format!("{}", g.chosen.score),
        });
        entities.push(chosen);
    }
    for e in &plan.elements {
        let mut ent = entity(stamp_ns, world, &format!("element/{}", e.name));
        let point = Vector3::from(e.point);
        let dir = Vector3::from(e.direction);
        let dir = if dir.norm() > 1e-12 {
            dir.normalize()
        } else {
            Vector3::z()
        };
        let length = e.length.unwrap_or(0.1).clamp(0.01, 2.0);
        let arrow_pose = Isometry3::from_parts(point.into(), x_to(&dir));
        let (c, shaft) = match e.kind {
            ElementKind::Vector => (color(1.0, 0.5, 0.0, 1.0), length),
            ElementKind::Surface => (color(0.2, 0.5, 1.0, 1.0), 0.06),
        };
        ent.arrows.push(ArrowPrimitive {
            pose: Pose::from_isometry(&arrow_pose),
            shaft_length: shaft,
            shaft_diameter: 0.004,
            head_length: 0.015,
            head_diameter: 0.01,
            color: c,
        });
        if e.kind == ElementKind::Surface {
            let z_to_normal =
                UnitQuaternion::rotation_between(&Vector3::z(), &dir).unwrap_or_else(|| {
                    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
                });
            ent.cubes.push(CubePrimitive {
                pose: Pose::from_isometry(&Isometry3::from_parts(point.into(), z_to_normal)),
                size: foxglove::Vector3 {
                    x: length,
                    y: length,
                    z: 0.002,
                },
                color: color(0.2, 0.5, 1.0, 0.4),
            });
        }
        ent.texts.push(label(point + dir * 0.02, &e.name));
        entities.push(ent);
    }
    for (i, p) in plan.poses.iter().enumerate() {
        let mut ent = entity(stamp_ns, world, &format!("pose/{i}/{}", p.name));
        let pose = p.pose.isometry();
        ent.lines
            .push(gripper_line(&pose, 0.08, 0.003, color(0.3, 0.6, 1.0, 1.0)));
        ent.texts.push(label(
            pose.translation.vector + Vector3::new(0.0, 0.0, 0.1),
            &p.name,
        ));
        entities.push(ent);
    }
    if let Some(traj) = &plan.trajectory {
        let points: Vec<foxglove::Vector3> = traj
            .points
            .iter()
            .filter_map(|p| p.hand_position.map(|h| v3(Vector3::from(h))))
            .collect();
        if !points.is_empty() {
            let mut ent = entity(stamp_ns, world, "trajectory");
            ent.spheres.extend(points.iter().map(|p| SpherePrimitive {
                pose: Pose::from_isometry(&Isometry3::translation(p.x, p.y, p.z)),
                size: foxglove::Vector3 {
                    x: 0.008,
                    y: 0.008,
                    z: 0.008,
                },
                color: color(1.0, 0.9, 0.1, 1.0),
            }));
            ent.lines.push(LinePrimitive {
                kind: 0,
                pose: Pose::default(),
                thickness: 0.003,
                scale_invariant: false,
                points,
                color: color(1.0, 0.9, 0.1, 1.0),
                colors: Vec::new(),
                indices: Vec::new(),
            });
            entities.push(ent);
        }
    }
    SceneUpdate {
        deletions: Vec::new(),
        entities,
    }
}

impl FoxgloveWriter {
    /// Creates the file.
    pub fn create(
        path: &Path,
        options: FoxgloveWriteOptions,
    ) -> Result<FoxgloveWriter, CaptureError> {
        Ok(FoxgloveWriter {
            out: Out::create(path, "")?,
            options: FoxgloveWriteOptions {
                cloud_stride: options.cloud_stride.max(1),
                ..options
            },
        })
    }

    /// Writes one message of any schema copa generates (`foxglove.SceneUpdate` and the
    /// others of [`foxglove`], or a type of the caller's) on `topic` in the `json` encoding,
    /// with its JSON Schema named `schema`.
    pub fn write_message<T: Serialize + schemars::JsonSchema>(
        &mut self,
        topic: &str,
        schema: &str,
        stamp_ns: u64,
        message: &T,
    ) -> Result<(), CaptureError> {
        let schema_text = foxglove::json_schema::<T>();
        let ch = self
            .out
            .channel(topic, schema, "jsonschema", schema_text.as_bytes(), "json")?;
        let data = serde_json::to_vec(message).map_err(|e| write_err(&self.out.path, e))?;
        self.out.write(ch, stamp_ns, &data)
    }

    /// Writes one camera frame: `/<camera>/color` and `/<camera>/depth` (`foxglove.RawImage`, rgb8 and
    /// 32FC1 metres), `/<camera>/calibration`, `world_from_camera` on `/tf` (child
    /// `<camera>_optical`), and `/<camera>/points`, a coloured `foxglove.PointCloud` in the world
    /// frame.
    pub fn write_camera(
        &mut self,
        camera: &str,
        stamp_ns: u64,
        frame: &CameraFrame,
    ) -> Result<(), CaptureError> {
        let (w, h) = check_sizes(&self.out.path, frame)?;
        let optical = format!("{camera}_optical");
        let time = Time::from_ns(stamp_ns);
        let world = self.options.world_frame.clone();
        let tf = FrameTransforms {
            transforms: vec![FrameTransform {
                timestamp: time,
                parent_frame_id: world.clone(),
                child_frame_id: optical.clone(),
                translation: v3(frame.world_from_camera.translation.vector),
                rotation: Pose::from_isometry(&frame.world_from_camera).orientation,
            }],
        };
        self.write_message("/tf", "foxglove.FrameTransforms", stamp_ns, &tf)?;
        let info = camera_info_msg(stamp_ns, &optical, &frame.camera);
        let calibration = CameraCalibration {
            timestamp: time,
            frame_id: optical.clone(),
            width: info.width,
            height: info.height,
            distortion_model: info.distortion_model,
            d: info.d,
            k: info.k.to_vec(),
            r: info.r.to_vec(),
            p: info.p.to_vec(),
        };
        self.write_message(
            &format!("/{camera}/calibration"),
            "foxglove.CameraCalibration",
            stamp_ns,
            &calibration,
        )?;
        for (topic, msg) in [
            (
                format!("/{camera}/color"),
                rgb_msg(stamp_ns, &optical, frame),
            ),
            (
                format!("/{camera}/depth"),
                depth_msg(stamp_ns, &optical, frame, DepthEncoding::Float32),
            ),
        ] {
            let raw = RawImage {
                timestamp: time,
                frame_id: msg.frame_id,
                width: msg.width,
                height: msg.height,
                encoding: msg.encoding,
                step: msg.step,
                data: to_b64(&msg.data),
            };
            self.write_message(&topic, "foxglove.RawImage", stamp_ns, &raw)?;
        }
        // The cloud: x y z float32 and r g b a uint8, 16 bytes a point.
        let s = self.options.cloud_stride;
        let mut data = Vec::new();
        for v in (0..h).step_by(s) {
            for u in (0..w).step_by(s) {
                let d = frame.depth[v * w + u];
                if !(d.is_finite() && d > 0.0) {
                    continue;
                }
                let p = frame.world_from_camera
                    * frame
                        .camera
                        .back_project(&nalgebra::Point2::new(u as f64, v as f64), f64::from(d));
                let p: Point3<f64> = p;
                for c in [p.x, p.y, p.z] {
                    data.extend_from_slice(&(c as f32).to_le_bytes());
                }
                let i = (v * w + u) * 3;
                data.extend_from_slice(&frame.rgb.data[i..i + 3]);
                data.push(255);
            }
        }
        let field = |name: &str, offset: u32, kind: u8| PackedElementField {
            name: name.into(),
            offset,
            kind,
        };
        let cloud = PointCloud {
            timestamp: time,
            frame_id: world,
            pose: Pose::default(),
            point_stride: 16,
            fields: vec![
                field("x", 0, 7),
                field("y", 4, 7),
                field("z", 8, 7),
                field("red", 12, 1),
                field("green", 13, 1),
                field("blue", 14, 1),
                field("alpha", 15, 1),
            ],
            data: to_b64(&data),
        };
        self.write_message(
            &format!("/{camera}/points"),
            "foxglove.PointCloud",
            stamp_ns,
            &cloud,
        )
    }

    /// Writes a plan: `/plan/scene` (`foxglove.SceneUpdate`, see [`plan_scene`]) and the grasp and
    /// target hand frames on `/tf` (`grasp`, `pose_<i>`).
    pub fn write_plan(&mut self, stamp_ns: u64, plan: &Plan) -> Result<(), CaptureError> {
        let time = Time::from_ns(stamp_ns);
        let mut transforms = Vec::new();
        let mut frame = |child: String, pose: &crate::plan::Pose| {
            let iso = pose.isometry();
            let p = Pose::from_isometry(&iso);
            transforms.push(FrameTransform {
                timestamp: time,
                parent_frame_id: plan.world_frame.clone(),
                child_frame_id: child,
                translation: p.position,
                rotation: p.orientation,
            });
        };
        if let Some(g) = &plan.grasp {
            frame("grasp".into(), &g.chosen.pose);
        }
        for (i, p) in plan.poses.iter().enumerate() {
            frame(format!("pose_{i}"), &p.pose);
        }
        if !transforms.is_empty() {
            self.write_message(
                "/tf",
                "foxglove.FrameTransforms",
                stamp_ns,
                &FrameTransforms { transforms },
            )?;
        }
        self.write_message(
            "/plan/scene",
            "foxglove.SceneUpdate",
            stamp_ns,
            &plan_scene(stamp_ns, plan),
        )
    }

    /// Writes the summary and closes the file.
    pub fn finish(self) -> Result<(), CaptureError> {
        self.out.finish()
    }
}
