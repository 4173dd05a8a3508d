//! `copa._native`: the private native module behind the `copa` Python package.
//!
//! Thin wrappers over the Rust crates: numpy arrays in and out (f64 for geometry, f32 depth in metres
//! with NaN for no reading), Rust errors mapped to the `copa.CopaError` tree (`errors.rs`), the GIL
//! released during long computations. Conventions are copa's: SI units, world = robot base frame,
//! optical camera frame, SE(3) tangents ordered (omega, v), 4x4 homogeneous matrices for poses,
//! joint vectors in radians in the chain's joint order.
//!
//! - this file: geometry (SE(3), clouds, planes, part modelling, capture folders, masks);
//! - `capture.rs`: `CameraFrame`, `Observation`, `open_capture`, `write_capture`;
//! - `pipeline.rs`: `Vlm` (providers, replay, the oracle), `PipelineSettings`, `grasp`, `motion`,
//!   `plan_grasp`, `plan_motion` and `run`;
//! - `robot.rs`: `Robot` (FK, Jacobian, IK); `constraints.rs`: `parse_constraints`, `solve`;
//! - `planning.rs`: `PlanningScene` (MoveIt scenes, collision checks, RRT-Connect).
//!
//! ```python
//! import copa
//! vlm = copa.Vlm.open("replay:fixtures/vlm/tabletop_pipeline.jsonl")
//! r = copa.run(vlm, "hammer the nail into the block", "fixtures/captures/tabletop")
//! print(r.grasp.part_name, r.execution.positions.shape)
//! ```

use std::path::PathBuf;

mod capture;
mod constraints;
mod errors;
mod pipeline;
mod planning;
mod robot;

use copa_geom::camera::PinholeCamera;
use copa_geom::cloud::OrganizedCloud;
use copa_geom::fit::{RansacSettings, ransac_plane};
use copa_geom::lie::{se3, so3};
use copa_geom::mask::Mask;
use copa_geom::part::{PartElement, PartSettings, PartView, model_part};
use nalgebra::{
    Isometry3, Matrix3, Matrix4, Point3, Rotation3, Translation3, UnitQuaternion, Vector3, Vector6,
};
use numpy::ndarray::{Array1, Array2, Array3};
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArray3, PyReadonlyArray1, PyReadonlyArray2,
    PyUntypedArrayMethods,
};
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::types::PyDict;

create_exception!(
    _native,
    CopaError,
    PyException,
    "Base class of every copa error."
);

pub(crate) fn geom_err(e: copa_geom::GeomError) -> PyErr {
    errors::geometry_error(e.to_string())
}

pub(crate) fn capture_err(e: copa_capture::CaptureError) -> PyErr {
    errors::capture_error(e.to_string())
}

pub(crate) fn shape_err(what: &str, expected: &str, got: &[usize]) -> PyErr {
    errors::geometry_error(format!(
        "{what}: expected an array of shape {expected}, got {got:?}"
    ))
}

pub(crate) fn vector6(name: &str, a: &PyReadonlyArray1<'_, f64>) -> PyResult<Vector6<f64>> {
    let v = a.as_array();
    if v.len() != 6 {
        return Err(shape_err(name, "(6,)", a.shape()));
    }
    Ok(Vector6::from_iterator(v.iter().copied()))
}

pub(crate) fn vector3(name: &str, a: &PyReadonlyArray1<'_, f64>) -> PyResult<Vector3<f64>> {
    let v = a.as_array();
    if v.len() != 3 {
        return Err(shape_err(name, "(3,)", a.shape()));
    }
    Ok(Vector3::new(v[0], v[1], v[2]))
}

pub(crate) fn pose(name: &str, a: &PyReadonlyArray2<'_, f64>) -> PyResult<Isometry3<f64>> {
    let m = a.as_array();
    if m.shape() != [4, 4] {
        return Err(shape_err(name, "(4, 4)", a.shape()));
    }
    let m4 = Matrix4::from_fn(|i, j| m[[i, j]]);
    if m4.iter().any(|x| !x.is_finite()) {
        return Err(errors::geometry_error(format!(
            "{name}: contains a non-finite value"
        )));
    }
    let r: Matrix3<f64> = m4.fixed_view::<3, 3>(0, 0).into_owned();
    let err = (r.transpose() * r - Matrix3::identity()).abs().max();
    if err > 1e-6 || r.determinant() <= 0.0 {
        return Err(errors::geometry_error(format!(
            "{name}: the upper-left 3x3 block is not a rotation (|R^T R - I| = {err:.2e})"
        )));
    }
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&r));
    Ok(Isometry3::from_parts(
        Translation3::new(m4[(0, 3)], m4[(1, 3)], m4[(2, 3)]),
        rotation,
    ))
}

pub(crate) fn matrix4_out<'py>(py: Python<'py>, m: &Matrix4<f64>) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((4, 4), |(i, j)| m[(i, j)]).into_pyarray(py)
}

pub(crate) fn vec_out<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyArray1<f64>> {
    Array1::from_vec(v.to_vec()).into_pyarray(py)
}

/// exp of an SE(3) tangent (omega, v) as a 4x4 matrix.
#[pyfunction]
fn se3_exp<'py>(
    py: Python<'py>,
    xi: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let xi = vector6("xi", &xi)?;
    Ok(matrix4_out(py, &se3::exp(&xi).to_homogeneous()))
}

/// log of a 4x4 rigid transform as an SE(3) tangent (omega, v).
#[pyfunction]
fn se3_log<'py>(
    py: Python<'py>,
    t: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let t = pose("t", &t)?;
    Ok(vec_out(py, se3::log(&t).as_slice()))
}

/// exp of a rotation vector as a 3x3 rotation matrix.
#[pyfunction]
fn so3_exp<'py>(
    py: Python<'py>,
    omega: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let w = vector3("omega", &omega)?;
    let r = so3::exp(&w);
    Ok(Array2::from_shape_fn((3, 3), |(i, j)| r[(i, j)]).into_pyarray(py))
}

/// A pinhole camera from keyword arguments.
fn camera(width: u32, height: u32, fx: f64, fy: f64, cx: f64, cy: f64) -> PyResult<PinholeCamera> {
    PinholeCamera::new(width, height, fx, fy, cx, cy).map_err(geom_err)
}

fn depth_vec(depth: &PyReadonlyArray2<'_, f32>) -> Vec<f32> {
    depth.as_array().iter().copied().collect()
}

/// Back-projects a depth image (H x W float32 metres, NaN or 0 = no reading) into an organised
/// H x W x 3 world-frame point cloud (NaN where there is no reading).
#[pyfunction]
#[pyo3(signature = (depth, *, fx, fy, cx, cy, world_from_camera))]
fn depth_to_cloud<'py>(
    py: Python<'py>,
    depth: PyReadonlyArray2<'py, f32>,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    world_from_camera: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, PyArray3<f64>>> {
    let (h, w) = (depth.shape()[0], depth.shape()[1]);
    let cam = camera(w as u32, h as u32, fx, fy, cx, cy)?;
    let pose = pose("world_from_camera", &world_from_camera)?;
    let d = depth_vec(&depth);
    let cloud = py
        .detach(|| OrganizedCloud::from_depth(&d, &cam, &pose))
        .map_err(geom_err)?;
    let pts = cloud.points();
    Ok(Array3::from_shape_fn((h, w, 3), |(v, u, k)| pts[v * w + u][k]).into_pyarray(py))
}

/// (normal, d, inlier indices) as returned to Python.
type PlaneOut<'py> = (Bound<'py, PyArray1<f64>>, f64, Bound<'py, PyArray1<u64>>);

/// Seeded RANSAC plane on N x 3 points: returns (unit normal, d, inlier indices) with
/// normal . p + d = 0 on the plane.
#[pyfunction]
#[pyo3(signature = (points, *, threshold = 0.005, iterations = 1000, seed = 0))]
fn fit_plane_ransac<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'py, f64>,
    threshold: f64,
    iterations: usize,
    seed: u64,
) -> PyResult<PlaneOut<'py>> {
    let a = points.as_array();
    if a.ndim() != 2 || a.shape()[1] != 3 {
        return Err(shape_err("points", "(N, 3)", points.shape()));
    }
    let pts: Vec<Point3<f64>> = a
        .rows()
        .into_iter()
        .map(|r| Point3::new(r[0], r[1], r[2]))
        .collect();
    let settings = RansacSettings {
        threshold,
        iterations,
        seed,
        refit: true,
    };
    let fit = py
        .detach(|| ransac_plane(&pts, &settings))
        .map_err(geom_err)?;
    let inliers: Vec<u64> = fit.inliers.iter().map(|&i| i as u64).collect();
    Ok((
        vec_out(py, fit.plane.normal.as_slice()),
        fit.plane.d,
        Array1::from_vec(inliers).into_pyarray(py),
    ))
}

fn point_list(p: &Point3<f64>) -> [f64; 3] {
    [p.x, p.y, p.z]
}

/// CoPa part modelling: a part mask (H x W bool) and a depth image (H x W float32 metres) become a
/// vector or surface element in the world frame, returned as a dict.
#[pyfunction]
#[pyo3(signature = (mask, depth, *, fx, fy, cx, cy, world_from_camera, name = "part", aspect_threshold = 3.0, robot_base = None, seed = 0))]
#[allow(clippy::too_many_arguments)]
fn model_part_py<'py>(
    py: Python<'py>,
    mask: PyReadonlyArray2<'py, bool>,
    depth: PyReadonlyArray2<'py, f32>,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    world_from_camera: PyReadonlyArray2<'py, f64>,
    name: &str,
    aspect_threshold: f64,
    robot_base: Option<PyReadonlyArray1<'py, f64>>,
    seed: u64,
) -> PyResult<Bound<'py, PyDict>> {
    if mask.shape() != depth.shape() {
        return Err(errors::geometry_error(format!(
            "mask {name:?} has shape {:?}, depth has {:?}",
            mask.shape(),
            depth.shape()
        )));
    }
    let (h, w) = (depth.shape()[0], depth.shape()[1]);
    let cam = camera(w as u32, h as u32, fx, fy, cx, cy)?;
    let pose = pose("world_from_camera", &world_from_camera)?;
    let base = match &robot_base {
        Some(b) => Point3::from(vector3("robot_base", b)?),
        None => Point3::origin(),
    };
    let m = Mask::from_vec(w, h, mask.as_array().iter().copied().collect()).map_err(geom_err)?;
    let d = depth_vec(&depth);
    let settings = PartSettings {
        aspect_threshold,
        ransac: RansacSettings {
            seed,
            ..PartSettings::default().ransac
        },
        ..PartSettings::default()
    };
    let model = py
        .detach(|| {
            let cloud = OrganizedCloud::from_depth(&d, &cam, &pose)?;
            let view = PartView {
                camera: &cam,
                world_from_camera: pose,
                robot_base: base,
            };
            model_part(name, &m, &cloud, &view, &settings)
        })
        .map_err(geom_err)?;
    let out = PyDict::new(py);
    out.set_item("name", &model.name)?;
    out.set_item("kind", model.element.kind())?;
    out.set_item("aspect_ratio", model.aspect_ratio)?;
    out.set_item("valid_points", model.valid_points)?;
    out.set_item("point", point_list(&model.element.point()))?;
    let dir = model.element.direction();
    out.set_item("direction", [dir.x, dir.y, dir.z])?;
    match model.element {
        PartElement::Vector { tail, tip, .. } => {
            out.set_item("tail", point_list(&tail))?;
            out.set_item("tip", point_list(&tip))?;
        }
        PartElement::Surface {
            centre,
            inlier_fraction,
            ..
        } => {
            out.set_item("centre", point_list(&centre))?;
            out.set_item("inlier_fraction", inlier_fraction)?;
        }
    }
    Ok(out)
}

/// Reads one frame of a capture folder: a dict with rgb (H x W x 3 uint8), depth (H x W float32
/// metres, NaN = no reading), fx, fy, cx, cy, world_from_camera (4 x 4) and the frame's name.
#[pyfunction]
#[pyo3(signature = (path, frame = None))]
fn read_capture_folder<'py>(
    py: Python<'py>,
    path: PathBuf,
    frame: Option<String>,
) -> PyResult<Bound<'py, PyDict>> {
    let f = py
        .detach(|| -> Result<_, Box<copa_capture::CaptureError>> {
            let capture = copa_capture::folder::CaptureFolder::open(&path)?;
            let name = frame.unwrap_or_else(|| capture.frames()[0].clone());
            Ok(capture.load(&name)?)
        })
        .map_err(|e| capture_err(*e))?;
    let (w, h) = (f.rgb.width, f.rgb.height);
    let out = PyDict::new(py);
    out.set_item("frame", &f.name)?;
    let rgb = Array3::from_shape_vec((h, w, 3), f.rgb.data)
        .map_err(|e| errors::capture_error(format!("colour image: {e}")))?;
    out.set_item("rgb", rgb.into_pyarray(py))?;
    let depth = Array2::from_shape_vec((h, w), f.depth)
        .map_err(|e| errors::capture_error(format!("depth image: {e}")))?;
    out.set_item("depth", depth.into_pyarray(py))?;
    out.set_item("fx", f.camera.fx)?;
    out.set_item("fy", f.camera.fy)?;
    out.set_item("cx", f.camera.cx)?;
    out.set_item("cy", f.camera.cy)?;
    out.set_item(
        "world_from_camera",
        matrix4_out(py, &f.world_from_camera.to_homogeneous()),
    )?;
    Ok(out)
}

/// Reads a mask image (non-zero = set) as an H x W bool array.
#[pyfunction]
fn read_mask<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyArray2<bool>>> {
    let m = copa_capture::images::read_mask(&path).map_err(capture_err)?;
    let a = Array2::from_shape_vec((m.height(), m.width()), m.data().to_vec())
        .map_err(|e| errors::capture_error(format!("{}: {e}", path.display())))?;
    Ok(a.into_pyarray(py))
}

/// The native module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("CopaError", py.get_type::<CopaError>())?;
    errors::add(m)?;
    planning::add_errors(m)?;
    capture::add(m)?;
    pipeline::add(m)?;
    robot::add(m)?;
    constraints::add(m)?;
    m.add_class::<planning::PyPlanningScene>()?;
    m.add_class::<planning::PyPlanningRobot>()?;
    m.add_function(wrap_pyfunction!(se3_exp, m)?)?;
    m.add_function(wrap_pyfunction!(se3_log, m)?)?;
    m.add_function(wrap_pyfunction!(so3_exp, m)?)?;
    m.add_function(wrap_pyfunction!(depth_to_cloud, m)?)?;
    m.add_function(wrap_pyfunction!(fit_plane_ransac, m)?)?;
    m.add("model_part", wrap_pyfunction!(model_part_py, m)?)?;
    m.add_function(wrap_pyfunction!(read_capture_folder, m)?)?;
    m.add_function(wrap_pyfunction!(read_mask, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
