//! Capture folders: frames of colour and depth images with a `camera.json`.
//!
//! ## Layout
//! ```text
//! capture/
//!   camera.json
//!   color_0.png   depth_0.npy     (or depth_0.png, 16-bit, with "depth_scale")
//!   color_1.png   depth_1.npy
//!   masks/...     (optional, any mask images a user wants to model)
//! ```
//!
//! ## `camera.json`
//! ```json
//! {
//!   "intrinsics": {"width": 640, "height": 480, "fx": 525.0, "fy": 525.0, "cx": 319.5, "cy": 239.5,
//!                  "distortion": "none"},
//!   "world_from_camera": {"translation": [0.2, 0.0, 0.9], "rotation_xyzw": [0.0, 1.0, 0.0, 0.0]},
//!   "frames": ["0", "1"],
//!   "files": {"color": "color_{i}.png", "depth": "depth_{i}.npy"},
//!   "depth_scale": 0.001
//! }
//! ```
//! - `intrinsics.distortion`: `"none"` (any text starting with "none"), or the five plumb-bob
//!   coefficients `[k1, k2, p1, p2, k3]`.
//! - `world_from_camera`: one of `{"translation", "rotation_xyzw"}` (quaternion x y z w),
//!   `{"R_row_major": 3x3, "t": [x, y, z]}`, or `{"matrix_row_major": 4x4}`. The rotation must be
//!   orthonormal within 1e-3 (it is re-orthonormalised).
//! - `frames` (optional): frame names; without it, every `color_*.png` / `color_*.jpg` names one.
//!   An entry may also be an object `{"name": "1", "world_from_camera": {...}}` that gives that
//!   frame its own camera pose (a moving camera); names and objects may be mixed.
//! - `world_from_camera` is the pose of every frame without its own; it may be left out when
//!   every frame listed has one.
//! - `files` (optional): name patterns where `{i}` is the frame name; only the first word of each
//!   value is used, so a description may follow it. Defaults `color_{i}.png`, then `.jpg`, and
//!   `depth_{i}.npy`, then `.png`.
//! - `depth_scale` (optional, default 0.001): metres per unit of 16-bit depth.
//!
//! Unknown fields are ignored (a `description` is welcome).
//!
//! A moving camera, two frames:
//! ```json
//! {
//!   "intrinsics": {"width": 640, "height": 480, "fx": 525.0, "fy": 525.0, "cx": 319.5, "cy": 239.5},
//!   "frames": [
//!     {"name": "0", "world_from_camera": {"translation": [0.2, 0.0, 0.9], "rotation_xyzw": [0.0, 1.0, 0.0, 0.0]}},
//!     {"name": "1", "world_from_camera": {"translation": [0.2, 0.1, 0.9], "rotation_xyzw": [0.0, 1.0, 0.0, 0.0]}}
//!   ]
//! }
//! ```

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use copa_geom::camera::{PinholeCamera, PlumbBob};
use copa_geom::cloud::OrganizedCloud;
use nalgebra::{Isometry3, Matrix3, Quaternion, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::Deserialize;

use crate::CaptureError;
use crate::images::{RgbImage, read_depth, read_rgb};

#[derive(Debug, Deserialize)]
struct CameraFile {
    intrinsics: Intrinsics,
    #[serde(default)]
    world_from_camera: Option<PoseFile>,
    #[serde(default)]
    frames: Option<Vec<FrameEntry>>,
    #[serde(default)]
    files: Option<FilesFile>,
    #[serde(default)]
    depth_scale: Option<f64>,
}

#[derive(Debug, Deserialize)]
struct Intrinsics {
    width: u32,
    height: u32,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    #[serde(default)]
    distortion: Option<serde_json::Value>,
}

#[derive(Debug, Deserialize)]
struct PoseFile {
    #[serde(default)]
    translation: Option<[f64; 3]>,
    #[serde(default)]
    rotation_xyzw: Option<[f64; 4]>,
    #[serde(default, rename = "R_row_major")]
    r_row_major: Option<[[f64; 3]; 3]>,
    #[serde(default)]
    t: Option<[f64; 3]>,
    #[serde(default)]
    matrix_row_major: Option<[[f64; 4]; 4]>,
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum FrameEntry {
    Name(String),
    Posed {
        name: String,
        #[serde(default)]
        world_from_camera: Option<Box<PoseFile>>,
    },
}

#[derive(Debug, Deserialize)]
struct FilesFile {
    #[serde(default)]
    color: Option<String>,
    #[serde(default)]
    depth: Option<String>,
}

/// One frame of a capture: colour, depth, camera and pose.
#[derive(Debug, Clone)]
pub struct CameraFrame {
    /// The frame's name.
    pub name: String,
    /// Colour image.
    pub rgb: RgbImage,
    /// Depth, `f32` metres, NaN for no reading; row-major, registered to the colour image.
    pub depth: Vec<f32>,
    /// The camera.
    pub camera: PinholeCamera,
    /// The camera's pose in the world (robot base) frame.
    pub world_from_camera: Isometry3<f64>,
}

impl CameraFrame {
    /// The organised world-frame cloud of this frame.
    pub fn cloud(&self) -> Result<OrganizedCloud, CaptureError> {
        Ok(OrganizedCloud::from_depth(
            &self.depth,
            &self.camera,
            &self.world_from_camera,
        )?)
    }
}

/// An opened capture folder.
#[derive(Debug, Clone)]
pub struct CaptureFolder {
    dir: PathBuf,
    camera: PinholeCamera,
    world_from_camera: Isometry3<f64>,
    frame_poses: BTreeMap<String, Isometry3<f64>>,
    frames: Vec<String>,
    color_pattern: Option<String>,
    depth_pattern: Option<String>,
    depth_scale: f64,
}

fn field(path: &Path, field: &str, why: impl Into<String>) -> CaptureError {
    CaptureError::Field {
        path: path.to_path_buf(),
        field: field.into(),
        why: why.into(),
    }
}

fn finite(path: &Path, name: &str, values: &[f64]) -> Result<(), CaptureError> {
    match values.iter().find(|v| !v.is_finite()) {
        Some(v) => Err(field(path, name, format!("{v} is not a finite number"))),
        None => Ok(()),
    }
}

fn rotation_from_matrix(
    path: &Path,
    name: &str,
    m: Matrix3<f64>,
) -> Result<UnitQuaternion<f64>, CaptureError> {
    finite(path, name, m.as_slice())?;
    let err = (m.transpose() * m - Matrix3::identity()).abs().max();
    if err > 1e-3 || m.determinant() < 0.0 {
        return Err(field(
            path,
            name,
            format!(
                "not a rotation matrix (|R^T R - I| = {err:.2e}, det = {:.4})",
                m.determinant()
            ),
        ));
    }
    Ok(UnitQuaternion::from_rotation_matrix(
        &Rotation3::from_matrix(&m),
    ))
}

/// Parses a pose; `at` is its field path (`world_from_camera`, `frames[2].world_from_camera`).
fn parse_pose(path: &Path, at: &str, p: &PoseFile) -> Result<Isometry3<f64>, CaptureError> {
    let name = |f: &str| format!("{at}.{f}");
    let (rotation, translation) = if let (Some(t), Some(q)) = (p.translation, p.rotation_xyzw) {
        finite(path, &name("translation"), &t)?;
        finite(path, &name("rotation_xyzw"), &q)?;
        let quat = Quaternion::new(q[3], q[0], q[1], q[2]);
        let norm = quat.norm();
        if (norm - 1.0).abs() > 1e-3 {
            return Err(field(
                path,
                &name("rotation_xyzw"),
                format!("quaternion norm is {norm:.6}, expected 1 (order is x y z w)"),
            ));
        }
        (UnitQuaternion::from_quaternion(quat), Vector3::from(t))
    } else if let (Some(r), Some(t)) = (p.r_row_major, p.t) {
        finite(path, &name("t"), &t)?;
        let m = Matrix3::from_fn(|i, j| r[i][j]);
        (
            rotation_from_matrix(path, &name("R_row_major"), m)?,
            Vector3::from(t),
        )
    } else if let Some(m4) = p.matrix_row_major {
        let m = Matrix3::from_fn(|i, j| m4[i][j]);
        let bottom = m4[3];
        if bottom != [0.0, 0.0, 0.0, 1.0] {
            return Err(field(
                path,
                &name("matrix_row_major"),
                format!("last row must be [0, 0, 0, 1], got {bottom:?}"),
            ));
        }
        let t = [m4[0][3], m4[1][3], m4[2][3]];
        finite(path, &name("matrix_row_major"), &t)?;
        (
            rotation_from_matrix(path, &name("matrix_row_major"), m)?,
            Vector3::from(t),
        )
    } else {
        return Err(field(
            path,
            at,
            "needs {translation, rotation_xyzw}, {R_row_major, t} or {matrix_row_major}",
        ));
    };
    Ok(Isometry3::from_parts(
        Translation3::from(translation),
        rotation,
    ))
}

fn parse_distortion(
    path: &Path,
    value: &Option<serde_json::Value>,
) -> Result<Option<PlumbBob>, CaptureError> {
    let name = "intrinsics.distortion";
    match value {
        None | Some(serde_json::Value::Null) => Ok(None),
        Some(serde_json::Value::String(s)) if s.trim().to_ascii_lowercase().starts_with("none") => {
            Ok(None)
        }
        Some(serde_json::Value::Array(items)) => {
            let mut d = [0.0; 5];
            if items.len() < 4 || items.len() > 5 {
                return Err(field(
                    path,
                    name,
                    format!("expected 5 plumb-bob coefficients, got {}", items.len()),
                ));
            }
            for (i, item) in items.iter().enumerate() {
                d[i] = item.as_f64().filter(|v| v.is_finite()).ok_or_else(|| {
                    field(
                        path,
                        name,
                        format!("coefficient {i} is not a finite number: {item}"),
                    )
                })?;
            }
            Ok(PlumbBob::from_coefficients(d))
        }
        Some(other) => Err(field(
            path,
            name,
            format!("expected \"none\" or [k1, k2, p1, p2, k3], got {other}"),
        )),
    }
}

/// The first word of a `files` entry, which must contain `{i}`.
fn pattern(
    path: &Path,
    name: &str,
    value: &Option<String>,
) -> Result<Option<String>, CaptureError> {
    match value {
        None => Ok(None),
        Some(v) => {
            let word = v.split_whitespace().next().unwrap_or("");
            if !word.contains("{i}") {
                return Err(field(
                    path,
                    name,
                    format!("pattern {word:?} must contain {{i}} for the frame name"),
                ));
            }
            Ok(Some(word.to_string()))
        }
    }
}

/// The contents of a `camera.json`, validated.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraConfig {
    /// The camera.
    pub camera: PinholeCamera,
    /// Its pose in the world for every frame without its own pose (with no top-level
    /// `world_from_camera`: the first listed frame's pose).
    pub world_from_camera: Isometry3<f64>,
    /// Frame names, when listed (never empty).
    pub frames: Option<Vec<String>>,
    /// The frames that have their own pose, by name.
    pub frame_poses: BTreeMap<String, Isometry3<f64>>,
    /// Colour file pattern with `{i}`, when given.
    pub color_pattern: Option<String>,
    /// Depth file pattern with `{i}`, when given.
    pub depth_pattern: Option<String>,
    /// Metres per unit of 16-bit depth.
    pub depth_scale: f64,
}

/// Parses and validates the text of a `camera.json`; `path` names it in errors.
pub fn parse_camera_json(path: &Path, text: &str) -> Result<CameraConfig, CaptureError> {
    let file: CameraFile = serde_json::from_str(text).map_err(|e| CaptureError::Json {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let i = &file.intrinsics;
    let camera = PinholeCamera {
        width: i.width,
        height: i.height,
        fx: i.fx,
        fy: i.fy,
        cx: i.cx,
        cy: i.cy,
        distortion: parse_distortion(path, &i.distortion)?,
    };
    camera
        .validate()
        .map_err(|e| field(path, "intrinsics", e.to_string()))?;
    if camera.pixel_count() > 1 << 28 {
        return Err(field(
            path,
            "intrinsics",
            format!("{}x{} is too large", camera.width, camera.height),
        ));
    }
    let mut frames = None;
    let mut frame_poses = BTreeMap::new();
    let mut first_pose = None;
    if let Some(list) = &file.frames {
        let mut names = Vec::with_capacity(list.len());
        for (i, entry) in list.iter().enumerate() {
            match entry {
                FrameEntry::Name(n) => names.push(n.clone()),
                FrameEntry::Posed {
                    name,
                    world_from_camera,
                } => {
                    if let Some(p) = world_from_camera {
                        let pose = parse_pose(path, &format!("frames[{i}].world_from_camera"), p)?;
                        first_pose.get_or_insert(pose);
                        if frame_poses.insert(name.clone(), pose).is_some() {
                            return Err(field(
                                path,
                                &format!("frames[{i}].name"),
                                format!("frame {name:?} is listed twice"),
                            ));
                        }
                    }
                    names.push(name.clone());
                }
            }
        }
        frames = Some(names);
    }
    let world_from_camera = match (&file.world_from_camera, first_pose) {
        (Some(p), _) => parse_pose(path, "world_from_camera", p)?,
        (None, Some(pose)) => {
            let listed = frames.as_ref().map_or(0, Vec::len);
            if frame_poses.len() < listed {
                let missing = frames
                    .iter()
                    .flatten()
                    .find(|n| !frame_poses.contains_key(*n))
                    .cloned()
                    .unwrap_or_default();
                return Err(field(
                    path,
                    "world_from_camera",
                    format!("missing, and frame {missing:?} has no world_from_camera of its own"),
                ));
            }
            pose
        }
        (None, None) => {
            return Err(field(
                path,
                "world_from_camera",
                "missing: give the camera pose here or in every entry of `frames`",
            ));
        }
    };
    let depth_scale = file.depth_scale.unwrap_or(0.001);
    if !(depth_scale.is_finite() && depth_scale > 0.0) {
        return Err(field(
            path,
            "depth_scale",
            format!("{depth_scale} must be positive"),
        ));
    }
    let files = file.files.as_ref();
    let color_pattern = pattern(path, "files.color", &files.and_then(|f| f.color.clone()))?;
    let depth_pattern = pattern(path, "files.depth", &files.and_then(|f| f.depth.clone()))?;
    if frames.as_ref().is_some_and(|f: &Vec<String>| f.is_empty()) {
        return Err(field(path, "frames", "is empty"));
    }
    Ok(CameraConfig {
        camera,
        world_from_camera,
        frames,
        frame_poses,
        color_pattern,
        depth_pattern,
        depth_scale,
    })
}

impl CaptureFolder {
    /// Opens a capture folder and reads its `camera.json`.
    pub fn open(dir: &Path) -> Result<CaptureFolder, CaptureError> {
        let json_path = dir.join("camera.json");
        let text = std::fs::read_to_string(&json_path).map_err(|source| CaptureError::Io {
            path: json_path.clone(),
            source,
        })?;
        let config = parse_camera_json(&json_path, &text)?;
        let frames = match config.frames {
            Some(frames) => frames,
            None => discover_frames(dir)?,
        };
        if frames.is_empty() {
            return Err(field(
                &json_path,
                "frames",
                "not given, and the folder has no color_*.png or color_*.jpg",
            ));
        }
        Ok(CaptureFolder {
            dir: dir.to_path_buf(),
            camera: config.camera,
            world_from_camera: config.world_from_camera,
            frame_poses: config.frame_poses,
            frames,
            color_pattern: config.color_pattern,
            depth_pattern: config.depth_pattern,
            depth_scale: config.depth_scale,
        })
    }

    /// The folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The frame names.
    pub fn frames(&self) -> &[String] {
        &self.frames
    }

    /// The camera.
    pub fn camera(&self) -> &PinholeCamera {
        &self.camera
    }

    /// The camera's pose in the world for frames without their own (see [`CaptureFolder::frame_pose`]).
    pub fn world_from_camera(&self) -> &Isometry3<f64> {
        &self.world_from_camera
    }

    /// The camera's pose in the world at one frame: its own pose when `camera.json` gives one,
    /// else the folder's.
    pub fn frame_pose(&self, frame: &str) -> &Isometry3<f64> {
        self.frame_poses
            .get(frame)
            .unwrap_or(&self.world_from_camera)
    }

    fn resolve(&self, pattern: &Option<String>, defaults: &[&str], frame: &str) -> PathBuf {
        if let Some(p) = pattern {
            return self.dir.join(p.replace("{i}", frame));
        }
        let candidates: Vec<PathBuf> = defaults
            .iter()
            .map(|d| self.dir.join(d.replace("{i}", frame)))
            .collect();
        candidates
            .iter()
            .find(|c| c.exists())
            .unwrap_or(&candidates[0])
            .clone()
    }

    /// Loads one frame by name.
    pub fn load(&self, frame: &str) -> Result<CameraFrame, CaptureError> {
        if !self.frames.iter().any(|f| f == frame) {
            return Err(CaptureError::MissingFrame {
                dir: self.dir.clone(),
                frame: frame.into(),
                available: self.frames.join(", "),
            });
        }
        let color_path = self.resolve(
            &self.color_pattern,
            &["color_{i}.png", "color_{i}.jpg"],
            frame,
        );
        let depth_path = self.resolve(
            &self.depth_pattern,
            &["depth_{i}.npy", "depth_{i}.png"],
            frame,
        );
        let rgb = read_rgb(&color_path)?;
        let expected = format!("{}x{}", self.camera.width, self.camera.height);
        if (rgb.width, rgb.height) != (self.camera.width as usize, self.camera.height as usize) {
            return Err(CaptureError::Size {
                path: color_path,
                expected,
                got: format!("{}x{}", rgb.width, rgb.height),
            });
        }
        let (w, h, depth) = read_depth(&depth_path, self.depth_scale)?;
        if (w, h) != (self.camera.width as usize, self.camera.height as usize) {
            return Err(CaptureError::Size {
                path: depth_path,
                expected,
                got: format!("{w}x{h}"),
            });
        }
        Ok(CameraFrame {
            name: frame.into(),
            rgb,
            depth,
            camera: self.camera,
            world_from_camera: *self.frame_pose(frame),
        })
    }
}

fn discover_frames(dir: &Path) -> Result<Vec<String>, CaptureError> {
    let entries = std::fs::read_dir(dir).map_err(|source| CaptureError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut frames = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|source| CaptureError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if let Some(rest) = name.strip_prefix("color_")
            && let Some(frame) = rest
                .strip_suffix(".png")
                .or_else(|| rest.strip_suffix(".jpg"))
        {
            frames.push(frame.to_string());
        }
    }
    // Numeric names in numeric order, others after them.
    frames.sort_by(|a, b| match (a.parse::<u64>(), b.parse::<u64>()) {
        (Ok(x), Ok(y)) => x.cmp(&y),
        (Ok(_), Err(_)) => std::cmp::Ordering::Less,
        (Err(_), Ok(_)) => std::cmp::Ordering::Greater,
        (Err(_), Err(_)) => a.cmp(b),
    });
    frames.dedup();
    Ok(frames)
}

/// Writes one frame into a capture folder in copa's layout: `color_{name}.png`, `depth_{name}.png`
/// (16-bit millimetres, 0 = no reading) and a `camera.json` that lists `frames`.
///
/// Depth beyond 65.535 m cannot be stored and is written as "no reading".
pub fn write_frame(dir: &Path, frame: &CameraFrame, frames: &[String]) -> Result<(), CaptureError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| CaptureError::Io { path, source }
    };
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let (w, h) = (frame.camera.width, frame.camera.height);
    let color_path = dir.join(format!("color_{}.png", frame.name));
    image::RgbImage::from_raw(w, h, frame.rgb.data.clone())
        .ok_or_else(|| CaptureError::Size {
            path: color_path.clone(),
            expected: format!("{w}x{h}x3 bytes"),
            got: format!("{} bytes", frame.rgb.data.len()),
        })?
        .save(&color_path)
        .map_err(|e| CaptureError::Image {
            path: color_path.clone(),
            message: e.to_string(),
        })?;
    let depth_path = dir.join(format!("depth_{}.png", frame.name));
    let mm: Vec<u16> = frame
        .depth
        .iter()
        .map(|&d| {
            let v = (f64::from(d) * 1000.0).round();
            if v.is_finite() && v > 0.0 && v <= f64::from(u16::MAX) {
                v as u16
            } else {
                0
            }
        })
        .collect();
    image::ImageBuffer::<image::Luma<u16>, _>::from_raw(w, h, mm)
        .ok_or_else(|| CaptureError::Size {
            path: depth_path.clone(),
            expected: format!("{w}x{h}"),
            got: format!("{} values", frame.depth.len()),
        })?
        .save(&depth_path)
        .map_err(|e| CaptureError::Image {
            path: depth_path.clone(),
            message: e.to_string(),
        })?;
    let poses: Vec<(String, Isometry3<f64>)> = frames
        .iter()
        .map(|f| (f.clone(), frame.world_from_camera))
        .collect();
    write_camera_json(
        dir,
        &frame.camera,
        &poses,
        &CameraJsonFiles {
            color: "color_{i}.png",
            depth: "depth_{i}.png",
            depth_scale: Some(0.001),
        },
    )
}

/// The file patterns and depth scale [`write_camera_json`] records.
#[derive(Debug, Clone, Copy)]
pub struct CameraJsonFiles<'a> {
    /// Colour file pattern with `{i}`.
    pub color: &'a str,
    /// Depth file pattern with `{i}`.
    pub depth: &'a str,
    /// Metres per unit of 16-bit depth, when depth is stored as 16-bit.
    pub depth_scale: Option<f64>,
}

fn pose_json(pose: &Isometry3<f64>) -> serde_json::Value {
    let q = pose.rotation;
    let t = pose.translation.vector;
    serde_json::json!({"translation": [t.x, t.y, t.z], "rotation_xyzw": [q.i, q.j, q.k, q.w]})
}

/// Writes `dir/camera.json` for frames of one camera, each with its pose: the first frame's pose
/// as `world_from_camera`, and, when any frame's pose differs from it, every frame as
/// `{"name", "world_from_camera"}` (see the module docs).
pub fn write_camera_json(
    dir: &Path,
    camera: &PinholeCamera,
    frames: &[(String, Isometry3<f64>)],
    files: &CameraJsonFiles<'_>,
) -> Result<(), CaptureError> {
    let c = camera;
    let distortion = match &c.distortion {
        Some(d) => serde_json::json!(d.coefficients()),
        None => serde_json::json!("none"),
    };
    let first = frames
        .first()
        .map(|f| f.1)
        .unwrap_or_else(Isometry3::identity);
    let moving = frames.iter().any(|f| f.1 != first);
    let listed: Vec<serde_json::Value> = frames
        .iter()
        .map(|(name, pose)| {
            if moving {
                serde_json::json!({"name": name, "world_from_camera": pose_json(pose)})
            } else {
                serde_json::json!(name)
            }
        })
        .collect();
    let mut json = serde_json::json!({
        "intrinsics": {"width": c.width, "height": c.height, "fx": c.fx, "fy": c.fy, "cx": c.cx, "cy": c.cy,
                       "distortion": distortion},
        "world_from_camera": pose_json(&first),
        "frames": listed,
        "files": {"color": files.color, "depth": files.depth},
    });
    if let Some(scale) = files.depth_scale {
        json["depth_scale"] = serde_json::json!(scale);
    }
    let json_path = dir.join("camera.json");
    let text = serde_json::to_string_pretty(&json).map_err(|e| CaptureError::Json {
        path: json_path.clone(),
        message: e.to_string(),
    })?;
    std::fs::write(&json_path, text + "\n").map_err(|source| CaptureError::Io {
        path: json_path.clone(),
        source,
    })
}

/// Writes a mask as an 8-bit PNG (255 = set).
pub fn write_mask(path: &Path, mask: &copa_geom::mask::Mask) -> Result<(), CaptureError> {
    let data: Vec<u8> = mask
        .data()
        .iter()
        .map(|&b| if b { 255 } else { 0 })
        .collect();
    image::GrayImage::from_raw(mask.width() as u32, mask.height() as u32, data)
        .ok_or_else(|| CaptureError::Size {
            path: path.to_path_buf(),
            expected: format!("{}x{}", mask.width(), mask.height()),
            got: format!("{} pixels", mask.data().len()),
        })?
        .save(path)
        .map_err(|e| CaptureError::Image {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
}
