//! Captures: camera frames, observations, reading any capture and writing copa's ROS 2 MCAP.
//!
//! A camera frame is colour `(H, W, 3)` uint8, registered depth `(H, W)` float32 metres (0 or NaN
//! = no reading), intrinsics `K` `(3, 3)` and `world_from_camera` `(4, 4)` (optical frame: x
//! right, y down, z forward).

use std::path::PathBuf;

use copa_capture::folder::CameraFrame;
use copa_capture::images::RgbImage;
use copa_capture::mcap_out::{DepthEncoding, Ros2CaptureWriter, Ros2WriteOptions};
use copa_capture::messages::JointStateMsg;
use copa_capture::observation::{CameraTopics, FrameSelect, ObservedCamera, Registration};
use copa_capture::{Observation, ObservationOptions};
use copa_geom::camera::PinholeCamera;
use numpy::ndarray::{Array2, Array3};
use numpy::{IntoPyArray, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::errors::{capture_error, geometry_error};
use crate::{matrix4_out, pose};

/// `numpy.ascontiguousarray(obj, dtype)`: lets lists and other dtypes in where converting is
/// harmless (depth, poses, masks); colour must already be uint8.
pub(crate) fn as_array<'py>(obj: &Bound<'py, PyAny>, dtype: &str) -> PyResult<Bound<'py, PyAny>> {
    let py = obj.py();
    let kw = PyDict::new(py);
    kw.set_item("dtype", dtype)?;
    py.import("numpy")?
        .getattr("ascontiguousarray")?
        .call((obj,), Some(&kw))
}

/// A float64 array argument as a readonly 2-D array.
pub(crate) fn f64_2d<'py>(
    name: &str,
    obj: &Bound<'py, PyAny>,
) -> PyResult<PyReadonlyArray2<'py, f64>> {
    as_array(obj, "float64")
        .and_then(|a| a.extract::<PyReadonlyArray2<'py, f64>>())
        .map_err(|_| geometry_error(format!("{name}: expected a 2-D array of numbers")))
}

/// A bool mask argument `(H, W)`.
pub(crate) fn mask_arg(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<copa_geom::mask::Mask> {
    let a = as_array(obj, "bool")
        .and_then(|a| a.extract::<PyReadonlyArray2<'_, bool>>())
        .map_err(|_| geometry_error(format!("{name}: expected a 2-D bool array (H, W)")))?;
    let (h, w) = (a.shape()[0], a.shape()[1]);
    copa_geom::mask::Mask::from_vec(w, h, a.as_array().iter().copied().collect())
        .map_err(|e| geometry_error(format!("{name}: {e}")))
}

/// Marks a fresh array read-only.
fn freeze<'py>(a: Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
    a.getattr("flags")?.setattr("writeable", false)?;
    Ok(a)
}

/// One camera's registered colour and depth at one moment, with its intrinsics and pose.
///
/// ``CameraFrame(name, rgb, depth, K, world_from_camera, *, stamp_ns=0)``: ``rgb`` (H, W, 3)
/// uint8, ``depth`` (H, W) float32 metres (0 or NaN = no reading; other float types are
/// converted), ``K`` the 3x3 pinhole matrix (no skew, last row 0 0 1), ``world_from_camera``
/// the 4x4 pose of the optical frame (x right, y down, z forward) in the world (robot base)
/// frame. Invalid input raises ``copa.GeometryError`` naming the argument. The attributes of the
/// same names return read-only copies.
#[pyclass(name = "CameraFrame", module = "copa._native", frozen)]
#[derive(Debug, Clone)]
pub(crate) struct PyCameraFrame {
    pub(crate) frame: CameraFrame,
    pub(crate) stamp_ns: u64,
}

/// The pinhole camera of a K matrix for an image of `w` x `h`.
fn camera_of(k: &PyReadonlyArray2<'_, f64>, w: usize, h: usize) -> PyResult<PinholeCamera> {
    let m = k.as_array();
    if m.shape() != [3, 3] {
        return Err(geometry_error(format!(
            "K: expected an array of shape (3, 3), got {:?}",
            m.shape()
        )));
    }
    if m.iter().any(|x| !x.is_finite()) {
        return Err(geometry_error("K: contains a non-finite value"));
    }
    let (fx, fy, cx, cy) = (m[[0, 0]], m[[1, 1]], m[[0, 2]], m[[1, 2]]);
    if m[[0, 1]].abs() > 1e-9 * fx.abs().max(1.0) || m[[1, 0]] != 0.0 {
        return Err(geometry_error(format!(
            "K: skew is not supported (K[0, 1] = {}, K[1, 0] = {})",
            m[[0, 1]],
            m[[1, 0]]
        )));
    }
    if m[[2, 0]] != 0.0 || m[[2, 1]] != 0.0 || (m[[2, 2]] - 1.0).abs() > 1e-12 {
        return Err(geometry_error(format!(
            "K: the last row must be (0, 0, 1), got ({}, {}, {})",
            m[[2, 0]],
            m[[2, 1]],
            m[[2, 2]]
        )));
    }
    PinholeCamera::new(w as u32, h as u32, fx, fy, cx, cy)
        .map_err(|e| geometry_error(format!("K: {e}")))
}

impl PyCameraFrame {
    pub(crate) fn view(&self) -> Result<copa::View, copa::PipelineError> {
        copa::View::from_frame(&self.frame)
    }
}

#[pymethods]
impl PyCameraFrame {
    #[new]
    #[pyo3(signature = (name, rgb, depth, K, world_from_camera, *, stamp_ns = 0))]
    #[allow(non_snake_case)]
    fn new(
        name: String,
        rgb: &Bound<'_, PyAny>,
        depth: &Bound<'_, PyAny>,
        K: &Bound<'_, PyAny>,
        world_from_camera: &Bound<'_, PyAny>,
        stamp_ns: u64,
    ) -> PyResult<Self> {
        if name.is_empty() {
            return Err(geometry_error("name: a camera needs a non-empty name"));
        }
        let rgb = rgb
            .extract::<PyReadonlyArray3<'_, u8>>()
            .map_err(|_| geometry_error("rgb: expected a uint8 array of shape (H, W, 3)"))?;
        let s = rgb.shape();
        if s[2] != 3 || s[0] == 0 || s[1] == 0 {
            return Err(geometry_error(format!(
                "rgb: expected a uint8 array of shape (H, W, 3), got {s:?}"
            )));
        }
        let (h, w) = (s[0], s[1]);
        let depth = as_array(depth, "float32")
            .and_then(|a| a.extract::<PyReadonlyArray2<'_, f32>>())
            .map_err(|_| geometry_error("depth: expected a 2-D float array (H, W) in metres"))?;
        if depth.shape() != [h, w] {
            return Err(geometry_error(format!(
                "depth: shape {:?} does not match the colour image's ({h}, {w})",
                depth.shape()
            )));
        }
        let d: Vec<f32> = depth.as_array().iter().copied().collect();
        if let Some(i) = d.iter().position(|x| *x < 0.0 || *x == f32::INFINITY) {
            return Err(geometry_error(format!(
                "depth: value {} at row {}, column {} is not a distance (use 0 or NaN for no reading)",
                d[i],
                i / w,
                i % w
            )));
        }
        let camera = camera_of(&f64_2d("K", K)?, w, h)?;
        let world_from_camera = pose(
            "world_from_camera",
            &f64_2d("world_from_camera", world_from_camera)?,
        )?;
        let data: Vec<u8> = rgb.as_array().iter().copied().collect();
        Ok(PyCameraFrame {
            frame: CameraFrame {
                name,
                rgb: RgbImage {
                    width: w,
                    height: h,
                    data,
                },
                depth: d,
                camera,
                world_from_camera,
            },
            stamp_ns,
        })
    }

    /// The camera's name.
    #[getter]
    fn name(&self) -> &str {
        &self.frame.name
    }

    /// Time of the frame, nanoseconds.
    #[getter]
    fn stamp_ns(&self) -> u64 {
        self.stamp_ns
    }

    /// Image width in pixels.
    #[getter]
    fn width(&self) -> usize {
        self.frame.rgb.width
    }

    /// Image height in pixels.
    #[getter]
    fn height(&self) -> usize {
        self.frame.rgb.height
    }

    /// Colour, (H, W, 3) uint8 (read-only).
    #[getter]
    fn rgb<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let (w, h) = (self.frame.rgb.width, self.frame.rgb.height);
        let a = Array3::from_shape_vec((h, w, 3), self.frame.rgb.data.clone())
            .map_err(|e| capture_error(format!("colour image: {e}")))?;
        freeze(a.into_pyarray(py).into_any())
    }

    /// Registered depth, (H, W) float32 metres, NaN or 0 = no reading (read-only).
    #[getter]
    fn depth<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let (w, h) = (self.frame.rgb.width, self.frame.rgb.height);
        let a = Array2::from_shape_vec((h, w), self.frame.depth.clone())
            .map_err(|e| capture_error(format!("depth image: {e}")))?;
        freeze(a.into_pyarray(py).into_any())
    }

    /// The 3x3 intrinsic matrix (read-only).
    #[getter(K)]
    fn k<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let c = &self.frame.camera;
        let a = Array2::from_shape_vec(
            (3, 3),
            vec![c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0],
        )
        .map_err(|e| capture_error(format!("K: {e}")))?;
        freeze(a.into_pyarray(py).into_any())
    }

    /// The 4x4 pose of the optical frame in the world frame (read-only).
    #[getter]
    fn world_from_camera<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        freeze(matrix4_out(py, &self.frame.world_from_camera.to_homogeneous()).into_any())
    }

    fn __repr__(&self) -> String {
        format!(
            "CameraFrame({:?}, {}x{}, fx={:.1}, stamp_ns={})",
            self.frame.name,
            self.frame.rgb.width,
            self.frame.rgb.height,
            self.frame.camera.fx,
            self.stamp_ns
        )
    }
}

/// One moment of a capture: every camera's frame, the arm's joint state and the world frame.
///
/// ``Observation(cameras, joint_state=None, *, world_frame="world", stamp_ns=0)`` builds one
/// from camera frames (the first camera is the one the pipeline looks through);
/// :func:`open_capture` reads one from a file.
#[pyclass(name = "Observation", module = "copa._native", frozen)]
#[derive(Debug)]
pub(crate) struct PyObservation {
    pub(crate) obs: Observation,
    cameras: Vec<Py<PyCameraFrame>>,
}

impl PyObservation {
    fn from_obs(py: Python<'_>, obs: Observation) -> PyResult<Self> {
        let cameras = obs
            .cameras
            .iter()
            .map(|c| {
                Py::new(
                    py,
                    PyCameraFrame {
                        frame: c.frame.clone(),
                        stamp_ns: c.color_stamp_ns,
                    },
                )
            })
            .collect::<PyResult<Vec<_>>>()?;
        Ok(PyObservation { obs, cameras })
    }
}

fn joint_state_msg(
    joint_state: Option<&Bound<'_, PyDict>>,
    stamp_ns: u64,
) -> PyResult<Option<JointStateMsg>> {
    let Some(d) = joint_state else {
        return Ok(None);
    };
    let mut name = Vec::new();
    let mut position = Vec::new();
    for (k, v) in d.iter() {
        let k: String = k
            .extract()
            .map_err(|_| capture_error("joint_state: keys must be joint names (str)"))?;
        let v: f64 = v
            .extract()
            .map_err(|_| capture_error(format!("joint_state[{k:?}]: expected a number")))?;
        if !v.is_finite() {
            return Err(capture_error(format!(
                "joint_state[{k:?}]: {v} is not finite"
            )));
        }
        name.push(k);
        position.push(v);
    }
    Ok(Some(JointStateMsg {
        stamp_ns,
        name,
        position,
        velocity: Vec::new(),
        effort: Vec::new(),
    }))
}

fn camera_list(cameras: &Bound<'_, PyAny>) -> PyResult<Vec<PyCameraFrame>> {
    let mut out = Vec::new();
    for item in cameras.try_iter()? {
        let item = item?;
        let c = item
            .cast::<PyCameraFrame>()
            .map_err(|_| capture_error("cameras: expected a list of copa.CameraFrame"))?;
        out.push(c.get().clone());
    }
    Ok(out)
}

#[pymethods]
impl PyObservation {
    #[new]
    #[pyo3(signature = (cameras, joint_state = None, *, world_frame = "world", stamp_ns = 0))]
    fn new(
        py: Python<'_>,
        cameras: &Bound<'_, PyAny>,
        joint_state: Option<&Bound<'_, PyDict>>,
        world_frame: &str,
        stamp_ns: u64,
    ) -> PyResult<Self> {
        let frames = camera_list(cameras)?;
        let obs = Observation {
            stamp_ns,
            world_frame: world_frame.to_owned(),
            cameras: frames
                .into_iter()
                .map(|c| ObservedCamera {
                    topics: CameraTopics {
                        name: c.frame.name.clone(),
                        ..CameraTopics::default()
                    },
                    frame_id: format!("{}_color_optical_frame", c.frame.name),
                    color_stamp_ns: c.stamp_ns,
                    depth_stamp_ns: c.stamp_ns,
                    registration: Registration::Aligned,
                    frame: c.frame,
                })
                .collect(),
            joint_state: joint_state_msg(joint_state, stamp_ns)?,
        };
        Self::from_obs(py, obs)
    }

    /// The cameras, the first one first.
    #[getter]
    fn cameras<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        PyList::new(py, self.cameras.iter().map(|c| c.clone_ref(py)))
    }

    /// The arm's joint positions by joint name, or None when the capture has none.
    #[getter]
    fn joint_state<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(js) = &self.obs.joint_state else {
            return Ok(None);
        };
        let d = PyDict::new(py);
        for (n, p) in js.name.iter().zip(&js.position) {
            d.set_item(n, p)?;
        }
        Ok(Some(d))
    }

    /// The world (robot base) frame's name.
    #[getter]
    fn world_frame(&self) -> &str {
        &self.obs.world_frame
    }

    /// Time of the observation, nanoseconds.
    #[getter]
    fn stamp_ns(&self) -> u64 {
        self.obs.stamp_ns
    }

    fn __repr__(&self) -> String {
        let names: Vec<&str> = self
            .obs
            .cameras
            .iter()
            .map(|c| c.frame.name.as_str())
            .collect();
        format!(
            "Observation(cameras={names:?}, joint_state={}, world_frame={:?})",
            if self.obs.joint_state.is_some() {
                "yes"
            } else {
                "None"
            },
            self.obs.world_frame
        )
    }
}

/// Reads one moment of a capture (a capture folder or an MCAP file, ROS 2 or Foxglove): frame
/// ``frame`` (index in time order) of every camera, the joint state nearest it, in
/// ``world_frame`` (default: found from the TF tree, ``world`` for folders).
#[pyfunction]
#[pyo3(signature = (path, frame = 0, world_frame = None))]
fn open_capture(
    py: Python<'_>,
    path: PathBuf,
    frame: usize,
    world_frame: Option<String>,
) -> PyResult<PyObservation> {
    let options = ObservationOptions {
        frame: FrameSelect::Index(frame),
        world_frame,
        ..ObservationOptions::default()
    };
    let obs = py
        .detach(|| copa_capture::open(&path, &options))
        .map_err(|e| capture_error(format!("{}: {e}", path.display())))?;
    PyObservation::from_obs(py, obs)
}

/// Writes camera frames (and a joint state) as copa's ROS 2 MCAP capture: per camera the
/// colour image, 32FC1 depth in metres, both camera infos and the camera's pose on ``/tf``
/// (parent ``world_frame``); the joint state on ``/joint_states``. Camera names become topic
/// names, so they must be letters, digits and ``_``, and distinct.
#[pyfunction]
#[pyo3(signature = (path, cameras, joint_state = None, stamp_ns = 0, *, world_frame = "world"))]
fn write_capture(
    py: Python<'_>,
    path: PathBuf,
    cameras: &Bound<'_, PyAny>,
    joint_state: Option<&Bound<'_, PyDict>>,
    stamp_ns: u64,
    world_frame: &str,
) -> PyResult<()> {
    let frames = camera_list(cameras)?;
    if frames.is_empty() {
        return Err(capture_error(
            "cameras: at least one camera frame is needed",
        ));
    }
    let mut seen = std::collections::HashSet::new();
    for f in &frames {
        let n = &f.frame.name;
        let ok = n.chars().next().is_some_and(|c| c.is_ascii_alphabetic())
            && n.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
        if !ok {
            return Err(capture_error(format!(
                "camera name {n:?}: use letters, digits and '_', starting with a letter (it becomes a topic name)"
            )));
        }
        if !seen.insert(n.clone()) {
            return Err(capture_error(format!("camera name {n:?} is used twice")));
        }
    }
    let joints = joint_state_msg(joint_state, stamp_ns)?;
    let world_frame = world_frame.to_owned();
    py.detach(move || -> Result<(), copa_capture::CaptureError> {
        let mut w = Ros2CaptureWriter::create(
            &path,
            Ros2WriteOptions {
                world_frame,
                depth: DepthEncoding::Float32,
            },
        )?;
        for f in &frames {
            w.write_frame(&f.frame.name, stamp_ns, &f.frame)?;
        }
        if let Some(j) = &joints {
            w.write_joint_state(j)?;
        }
        w.finish()
    })
    .map_err(|e| capture_error(e.to_string()))
}

/// Adds the capture classes and functions.
pub(crate) fn add(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyCameraFrame>()?;
    m.add_class::<PyObservation>()?;
    m.add_function(wrap_pyfunction!(open_capture, m)?)?;
    m.add_function(wrap_pyfunction!(write_capture, m)?)?;
    Ok(())
}
