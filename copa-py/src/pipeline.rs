//! The pipeline bindings: model clients (providers, replay, the ground-truth oracle), settings,
//! task-oriented grasping, task-aware motion, execution planning and the whole `copa run`.
//!
//! Every long call releases the GIL. Failures raise `copa.PipelineError` with `.stage` and
//! `.kind`; poses are 4x4 world-frame matrices, joint vectors the Panda's 7 arm joints.

use std::path::PathBuf;
use std::sync::{Arc, OnceLock};

use copa::closed_loop::{self, SelfFilter};
use copa::oracle::{OracleTask, oracle};
use copa::{
    Execution, ExecutionSettings, GraspOutcome, MotionOutcome, PipelineSettings, PoseSource, Stage,
    Trace, View,
};
use copa_constraints::Gripper;
use copa_geom::part::PartElement;
use copa_perception::segment::Segment;
use copa_plan::RobotCollision;
use copa_vlm::{Blocking, HttpSettings, Recorder, Vlm};
use nalgebra::Isometry3;
use numpy::IntoPyArray;
use numpy::ndarray::Array2;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};

use crate::capture::{PyCameraFrame, PyObservation, mask_arg};
use crate::errors::{pipeline_error, pipeline_message, vlm_error};
use crate::matrix4_out;
use crate::planning::path_array;

type Client = Blocking<Box<dyn Vlm>>;

/// A vision-language model client: a provider (``openai:MODEL``, ``anthropic:MODEL``,
/// ``gemini:MODEL``, ``openai-compatible:URL:MODEL``), a recorded transcript
/// (``replay:FILE.jsonl``) or the ground-truth oracle (:meth:`Vlm.oracle`). Keys come from the
/// environment (``OPENAI_API_KEY``, ...) and are never printed or recorded.
#[pyclass(name = "Vlm", module = "copa._native", frozen)]
#[derive(Debug)]
pub(crate) struct PyVlm {
    client: Client,
    describe: String,
}

fn record(inner: Box<dyn Vlm>, transcript: Option<PathBuf>) -> PyResult<Box<dyn Vlm>> {
    match transcript {
        Some(path) => Ok(Box::new(
            Recorder::new(inner, path).map_err(|e| vlm_error(e.to_string()))?,
        )),
        None => Ok(inner),
    }
}

fn client(inner: Box<dyn Vlm>) -> PyResult<PyVlm> {
    let describe = inner.describe();
    let client = Blocking::new(inner).map_err(|e| vlm_error(e.to_string()))?;
    Ok(PyVlm { client, describe })
}

/// The view of a camera frame, with the robot's pixels left out when a mask is given.
fn view_of(camera: &PyCameraFrame, arm: Option<&Bound<'_, PyAny>>) -> PyResult<View> {
    let view = camera.view().map_err(|e| pipeline_error(&e))?;
    match arm {
        Some(a) => {
            let mask = mask_arg("arm", a)?;
            view.ignoring(mask).map_err(|e| pipeline_error(&e))
        }
        None => Ok(view),
    }
}

#[pymethods]
impl PyVlm {
    /// Opens the client a spec names (the specs of ``copa run --vlm``); with ``transcript``,
    /// every exchange is appended there (replayable with ``replay:TRANSCRIPT``).
    #[staticmethod]
    #[pyo3(signature = (spec, transcript = None))]
    fn open(spec: &str, transcript: Option<PathBuf>) -> PyResult<Self> {
        let inner = copa_vlm::open(spec, HttpSettings::default(), |k| std::env::var(k).ok())
            .map_err(|e| vlm_error(e.to_string()))?;
        client(record(inner, transcript)?)
    }

    /// The ground-truth oracle on ``camera``'s view: it answers copa's real questions from
    /// ``parts`` (part name -> (H, W) bool mask) for ``task``, drawing the same marks the
    /// pipeline draws with ``settings``. ``arm`` leaves the robot's pixels out of the view, as
    /// the pipeline call it answers must (pass the same ``arm`` to :func:`motion`).
    #[staticmethod]
    #[pyo3(signature = (camera, parts, task, settings, transcript = None, arm = None))]
    fn oracle(
        py: Python<'_>,
        camera: &PyCameraFrame,
        parts: &Bound<'_, PyDict>,
        task: &PyOracleTask,
        settings: &PyPipelineSettings,
        transcript: Option<PathBuf>,
        arm: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let view = view_of(camera, arm)?;
        let mut segments = Vec::new();
        for (k, v) in parts.iter() {
            let name: String = k
                .extract()
                .map_err(|_| vlm_error("parts: keys must be part names (str)"))?;
            let mask = mask_arg(&format!("parts[{name:?}]"), &v)?;
            if (mask.width(), mask.height()) != (view.cloud.width(), view.cloud.height()) {
                return Err(vlm_error(format!(
                    "parts[{name:?}]: the mask is {}x{} but the camera is {}x{}",
                    mask.width(),
                    mask.height(),
                    view.cloud.width(),
                    view.cloud.height()
                )));
            }
            segments.push(Segment::new(name, mask));
        }
        let grasp_settings = settings.settings.grasp.clone();
        let task = task.task.clone();
        let scripted = py
            .detach(|| oracle(&view, &grasp_settings, segments, task))
            .map_err(|e| vlm_error(e.to_string()))?;
        client(record(Box::new(scripted), transcript)?)
    }

    fn __repr__(&self) -> String {
        format!("Vlm({})", self.describe)
    }
}

/// What the oracle answers for one task: the ground-truth part to grasp, the task-relevant
/// parts (the grasped object's first) and the constraint answer in the reference text form,
/// with ``{name}`` standing for a part's element label (``Vector 2``) and ``{name.id}`` for its
/// id (``2``).
#[pyclass(name = "OracleTask", module = "copa._native", frozen)]
#[derive(Debug)]
pub(crate) struct PyOracleTask {
    task: OracleTask,
}

#[pymethods]
impl PyOracleTask {
    #[new]
    fn new(grasp_part: String, task_parts: Vec<String>, constraints: String) -> Self {
        PyOracleTask {
            task: OracleTask {
                grasp_part,
                task_parts,
                constraints,
            },
        }
    }

    /// The part to grasp.
    #[getter]
    fn grasp_part(&self) -> &str {
        &self.task.grasp_part
    }

    /// The task-relevant parts.
    #[getter]
    fn task_parts(&self) -> Vec<String> {
        self.task.task_parts.clone()
    }

    /// The constraint template.
    #[getter]
    fn constraints(&self) -> &str {
        &self.task.constraints
    }

    fn __repr__(&self) -> String {
        format!(
            "OracleTask(grasp_part={:?}, task_parts={:?})",
            self.task.grasp_part, self.task.task_parts
        )
    }
}

const ABLATIONS: [&str; 4] = ["none", "no_coarse_to_fine", "no_constraints", "rule_based"];

/// Settings of a pipeline run: the seed of every random choice and one of the paper's
/// ablations (Table I): ``none`` (CoPa), ``no_coarse_to_fine`` (parts chosen on the whole
/// image), ``no_constraints`` (the model writes the poses), ``rule_based`` (rule-based poses,
/// no foundation model after the grasp).
#[pyclass(name = "PipelineSettings", module = "copa._native", frozen)]
#[derive(Debug, Clone)]
pub(crate) struct PyPipelineSettings {
    settings: PipelineSettings,
    seed: u64,
    ablation: &'static str,
}

impl PyPipelineSettings {
    fn build(seed: u64, ablation: &str) -> PyResult<Self> {
        let (coarse_to_fine, source) = match ablation {
            "none" => (true, PoseSource::Constraints),
            "no_coarse_to_fine" => (false, PoseSource::Constraints),
            "no_constraints" => (true, PoseSource::Direct),
            "rule_based" => (true, PoseSource::Rules),
            other => {
                return Err(pyo3::exceptions::PyValueError::new_err(format!(
                    "ablation: {other:?} is not one of {}",
                    ABLATIONS.join(", ")
                )));
            }
        };
        let name = ABLATIONS
            .iter()
            .find(|a| **a == ablation)
            .copied()
            .unwrap_or("none");
        Ok(PyPipelineSettings {
            settings: PipelineSettings::seeded(seed).with_ablation(coarse_to_fine, source),
            seed,
            ablation: name,
        })
    }
}

#[pymethods]
impl PyPipelineSettings {
    #[new]
    #[pyo3(signature = (seed = 0, ablation = "none"))]
    fn new(seed: u64, ablation: &str) -> PyResult<Self> {
        Self::build(seed, ablation)
    }

    /// The seed.
    #[getter]
    fn seed(&self) -> u64 {
        self.seed
    }

    /// The ablation's name.
    #[getter]
    fn ablation(&self) -> &str {
        self.ablation
    }

    /// The allowed ablation names.
    #[staticmethod]
    fn ablations() -> Vec<&'static str> {
        ABLATIONS.to_vec()
    }

    fn __repr__(&self) -> String {
        format!(
            "PipelineSettings(seed={}, ablation={:?})",
            self.seed, self.ablation
        )
    }
}

fn mask_out<'py>(py: Python<'py>, m: &copa_geom::mask::Mask) -> PyResult<Bound<'py, PyAny>> {
    let a = Array2::from_shape_vec((m.height(), m.width()), m.data().to_vec())
        .map_err(|e| pipeline_message(Stage::Output, "bad-input", e.to_string()))?;
    Ok(a.into_pyarray(py).into_any())
}

fn pose_out<'py>(py: Python<'py>, p: &Isometry3<f64>) -> Bound<'py, PyAny> {
    matrix4_out(py, &p.to_homogeneous()).into_any()
}

fn gripper_name(g: Gripper) -> &'static str {
    match g {
        Gripper::Open => "open",
        Gripper::Closed => "closed",
    }
}

/// A task-oriented grasp P0 (with its pre-grasp and lift poses), chosen on one camera's view.
#[pyclass(name = "Grasp", module = "copa._native", frozen)]
#[derive(Debug)]
pub(crate) struct PyGrasp {
    outcome: GraspOutcome,
    view: Arc<View>,
    trace: Trace,
}

#[pymethods]
impl PyGrasp {
    /// The hand (TCP) pose of the grasp, 4x4 (z approach, y closing).
    #[getter]
    fn world_from_hand<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        pose_out(py, &self.outcome.grasp.world_from_hand)
    }

    /// The pre-grasp pose, backed off along the approach, 4x4.
    #[getter]
    fn pre_grasp<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        pose_out(py, &self.outcome.pre_grasp)
    }

    /// The lift pose, 4x4.
    #[getter]
    fn lift<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        pose_out(py, &self.outcome.lift)
    }

    /// The same grasp for an object held ``in_hand`` (4x4) away from where the grasp put it
    /// (``Hold.in_hand``): its hand poses moved so that the held object the planner attaches
    /// sits as measured.
    fn held_moved(&self, in_hand: &Bound<'_, PyAny>) -> PyResult<PyGrasp> {
        let d = crate::pose("in_hand", &crate::capture::f64_2d("in_hand", in_hand)?)?;
        Ok(PyGrasp {
            outcome: self.outcome.held_moved(&d),
            view: self.view.clone(),
            trace: self.trace.clone(),
        })
    }

    /// Opening between the finger pads, metres.
    #[getter]
    fn width(&self) -> f64 {
        self.outcome.grasp.width
    }

    /// The grasp's quality score.
    #[getter]
    fn score(&self) -> f64 {
        self.outcome.grasp.score
    }

    /// The chosen object's mark number.
    #[getter]
    fn object(&self) -> usize {
        self.outcome.object
    }

    /// The chosen object's name.
    #[getter]
    fn object_name(&self) -> &str {
        &self.outcome.object_name
    }

    /// The chosen part's mark number.
    #[getter]
    fn part(&self) -> usize {
        self.outcome.part
    }

    /// The chosen part's name.
    #[getter]
    fn part_name(&self) -> &str {
        &self.outcome.part_name
    }

    /// The chosen part's pixels, (H, W) bool.
    #[getter]
    fn part_mask<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        mask_out(py, &self.outcome.part_mask)
    }

    /// The chosen object's pixels, (H, W) bool.
    #[getter]
    fn object_mask<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        mask_out(py, &self.outcome.object_mask)
    }

    /// Candidates inside the part.
    #[getter]
    fn kept(&self) -> usize {
        self.outcome.kept
    }

    /// Candidates proposed on the object.
    #[getter]
    fn candidates(&self) -> usize {
        self.outcome.candidates.len()
    }

    /// The camera the grasp was chosen in.
    #[getter]
    fn camera_name(&self) -> &str {
        &self.view.name
    }

    /// Writes the images the grasping stage drew (Set-of-Mark images, candidates) into ``dir``.
    fn write_images(&self, dir: PathBuf) -> PyResult<()> {
        self.trace
            .write_images(&dir)
            .map_err(|e| pipeline_error(&e))
    }

    fn __repr__(&self) -> String {
        let t = self.outcome.grasp.world_from_hand.translation.vector;
        format!(
            "Grasp(object {} {:?}, part {} {:?}, score {:.2}, at ({:.3}, {:.3}, {:.3}))",
            self.outcome.object,
            self.outcome.object_name,
            self.outcome.part,
            self.outcome.part_name,
            self.outcome.grasp.score,
            t.x,
            t.y,
            t.z
        )
    }
}

/// The post-grasp poses P1..PN and how they were found (task parts, constraints, solve).
#[pyclass(name = "Motion", module = "copa._native", frozen)]
#[derive(Debug)]
pub(crate) struct PyMotion {
    outcome: MotionOutcome,
    trace: Trace,
}

#[pymethods]
impl PyMotion {
    /// ``[(name, world_from_hand 4x4, gripper "open" | "closed"), ...]`` for P1..PN.
    #[getter]
    fn steps<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        steps_list(py, &self.outcome.steps)
    }

    /// Further P1..PN sequences that meet the constraints as well (the motion turned about the
    /// vertical through the held part), tried in order when the first is out of reach.
    #[getter]
    fn alternatives<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let out = PyList::empty(py);
        for s in &self.outcome.alternatives {
            out.append(steps_list(py, s)?)?;
        }
        Ok(out)
    }

    /// The constraints, one sentence each (empty without constraints).
    #[getter]
    fn constraints(&self) -> Vec<String> {
        self.outcome
            .constraints
            .as_ref()
            .map(|s| s.constraints.iter().map(ToString::to_string).collect())
            .unwrap_or_default()
    }

    /// The subsequent actions, one sentence each.
    #[getter]
    fn actions(&self) -> Vec<String> {
        self.outcome
            .constraints
            .as_ref()
            .map(|s| s.actions.iter().map(ToString::to_string).collect())
            .unwrap_or_default()
    }

    /// The paper's loss of the solve, or None when no solve ran.
    #[getter]
    fn loss(&self) -> Option<f64> {
        self.outcome.solve.as_ref().map(|s| s.loss)
    }

    /// The task elements: dicts with ``name`` (``Vector 1``), ``kind`` (``vector`` /
    /// ``surface``), ``point`` (what ``Point N`` constrains: a vector's tip, a surface's centre),
    /// ``direction`` (unit), ``object``, ``part`` and ``grasped``; a vector also has ``tail`` and
    /// ``tip``.
    #[getter]
    fn elements<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let out = PyList::empty(py);
        for e in &self.outcome.elements {
            let d = PyDict::new(py);
            d.set_item("name", e.label())?;
            d.set_item("id", &e.id)?;
            d.set_item("object", e.object)?;
            d.set_item("part", e.part)?;
            d.set_item("grasped", e.grasped)?;
            match &e.element {
                PartElement::Vector {
                    tail,
                    tip,
                    direction,
                    ..
                } => {
                    d.set_item("kind", "vector")?;
                    // The element's point (what "Point N" constrains) is the tip.
                    d.set_item("point", [tip.x, tip.y, tip.z])?;
                    d.set_item("tail", [tail.x, tail.y, tail.z])?;
                    d.set_item("tip", [tip.x, tip.y, tip.z])?;
                    d.set_item("direction", [direction.x, direction.y, direction.z])?;
                }
                PartElement::Surface { centre, normal, .. } => {
                    d.set_item("kind", "surface")?;
                    d.set_item("point", [centre.x, centre.y, centre.z])?;
                    d.set_item("direction", [normal.x, normal.y, normal.z])?;
                }
            }
            out.append(d)?;
        }
        Ok(out)
    }

    /// The same motion for an object held ``in_hand`` (4x4, ``Hold.in_hand``) away from where
    /// the grasp put it: P1 moved so that the object, held as it is, reaches the pose solved for
    /// it, and the follow-up actions applied again from there (a tilt turns across the hand's
    /// closing line as it now is).
    fn held_moved(&self, in_hand: &Bound<'_, PyAny>) -> PyResult<PyMotion> {
        let d = crate::pose("in_hand", &crate::capture::f64_2d("in_hand", in_hand)?)?;
        Ok(PyMotion {
            outcome: self.outcome.held_moved(&d),
            trace: self.trace.clone(),
        })
    }

    /// Writes the images the motion stage drew into ``dir``.
    fn write_images(&self, dir: PathBuf) -> PyResult<()> {
        self.trace
            .write_images(&dir)
            .map_err(|e| pipeline_error(&e))
    }

    fn __repr__(&self) -> String {
        format!(
            "Motion({} steps, {} constraints, loss {:?})",
            self.outcome.steps.len(),
            self.outcome
                .constraints
                .as_ref()
                .map_or(0, |s| s.constraints.len()),
            self.outcome.solve.as_ref().map(|s| s.loss)
        )
    }
}

fn steps_list<'py>(
    py: Python<'py>,
    steps: &[copa_constraints::PoseStep],
) -> PyResult<Bound<'py, PyList>> {
    let out = PyList::empty(py);
    for (k, s) in steps.iter().enumerate() {
        out.append(PyTuple::new(
            py,
            [
                format!("P{}", k + 1).into_pyobject(py)?.into_any(),
                pose_out(py, &s.world_from_hand),
                gripper_name(s.gripper).into_pyobject(py)?.into_any(),
            ],
        )?)?;
    }
    Ok(out)
}

/// A checked joint trajectory through named configurations.
#[pyclass(name = "Execution", module = "copa._native", frozen)]
#[derive(Debug)]
pub(crate) struct PyExecution {
    exec: Execution,
    /// The grasp's camera and trace, to hand the grasp executed back as a ``Grasp``.
    grasp_view: Option<(Arc<View>, Trace)>,
}

#[pymethods]
impl PyExecution {
    /// Which of the grasp's candidates was executed (``None`` for a motion after the grasp).
    /// ``plan_grasp`` falls back to the next candidate inside the part, best first, when the
    /// chosen one cannot be reached or joined.
    #[getter]
    fn grasp_candidate(&self) -> Option<usize> {
        self.exec.grasp_candidate
    }

    /// The grasp executed, with its own pre-grasp and lift (``None`` for a motion after the
    /// grasp): pass it to ``copa.motion`` and ``copa.plan_motion``.
    #[getter]
    fn grasp(&self) -> Option<PyGrasp> {
        let (view, trace) = self.grasp_view.as_ref()?;
        Some(PyGrasp {
            outcome: (**self.exec.grasp.as_ref()?).clone(),
            view: Arc::clone(view),
            trace: trace.clone(),
        })
    }

    /// The planned joints, in order.
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.exec.joint_names.clone()
    }

    /// Sample times (T,), seconds from the start.
    #[getter]
    fn times<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        self.exec
            .trajectory
            .times
            .clone()
            .into_pyarray(py)
            .into_any()
    }

    /// Joint positions (T, 7), radians.
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(path_array(
            py,
            &self.exec.trajectory.positions,
            self.exec.joint_names.len(),
        )?
        .into_any())
    }

    /// Joint velocities (T, 7), radians per second.
    #[getter]
    fn velocities<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(path_array(
            py,
            &self.exec.trajectory.velocities,
            self.exec.joint_names.len(),
        )?
        .into_any())
    }

    /// ``[(pose name, q (7,), gripper after it "open" | "closed"), ...]`` in order.
    #[getter]
    fn configurations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let out = PyList::empty(py);
        for (name, q, g) in &self.exec.configurations {
            out.append(PyTuple::new(
                py,
                [
                    name.into_pyobject(py)?.into_any(),
                    q.clone().into_pyarray(py).into_any(),
                    gripper_name(*g).into_pyobject(py)?.into_any(),
                ],
            )?)?;
        }
        Ok(out)
    }

    /// The start configuration (7,).
    #[getter]
    fn start<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        self.exec.start.clone().into_pyarray(py).into_any()
    }

    /// The hand (TCP) position at each sample, (T, 3) metres.
    #[getter]
    fn hand_path<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let rows: Vec<Vec<f64>> = self
            .exec
            .hand_path
            .iter()
            .map(|p| vec![p.x, p.y, p.z])
            .collect();
        Ok(path_array(py, &rows, 3)?.into_any())
    }

    /// IK time, seconds.
    #[getter]
    fn ik_seconds(&self) -> f64 {
        self.exec.ik_seconds
    }

    /// Planning time (search, shortcutting, timing, final check), seconds.
    #[getter]
    fn plan_seconds(&self) -> f64 {
        self.exec.plan_seconds
    }

    /// Which of the motion's alternatives was executed (None: the poses as solved).
    #[getter]
    fn alternative(&self) -> Option<usize> {
        self.exec.alternative
    }

    /// The trajectory's duration, seconds.
    #[getter]
    fn duration(&self) -> f64 {
        self.exec.trajectory.times.last().copied().unwrap_or(0.0)
    }

    fn __repr__(&self) -> String {
        let names: Vec<&str> = self
            .exec
            .configurations
            .iter()
            .map(|(n, _, _)| n.as_str())
            .collect();
        format!(
            "Execution({} -> {:.2} s, {} samples)",
            names.join(" -> "),
            self.duration(),
            self.exec.trajectory.times.len()
        )
    }
}

/// The result of :func:`run`: the grasp, the motion, the execution plan and ``plan.json``.
#[pyclass(name = "RunResult", module = "copa._native", frozen)]
#[derive(Debug)]
pub(crate) struct PyRunResult {
    #[pyo3(get)]
    grasp: Py<PyGrasp>,
    #[pyo3(get)]
    motion: Py<PyMotion>,
    #[pyo3(get)]
    execution: Option<Py<PyExecution>>,
    #[pyo3(get)]
    plan_json: String,
}

#[pymethods]
impl PyRunResult {
    fn __repr__(&self) -> String {
        "RunResult(grasp, motion, execution, plan_json)".into()
    }
}

static ROBOT: OnceLock<Result<RobotCollision, String>> = OnceLock::new();

fn panda() -> PyResult<&'static RobotCollision> {
    ROBOT
        .get_or_init(|| RobotCollision::panda().map_err(|e| e.to_string()))
        .as_ref()
        .map_err(|e| pipeline_message(Stage::Planning, "bad-input", e.clone()))
}

fn joints_arg(name: &str, obj: &Bound<'_, PyAny>, dof: usize) -> PyResult<Vec<f64>> {
    let a = crate::capture::as_array(obj, "float64")
        .and_then(|a| a.extract::<numpy::PyReadonlyArray1<'_, f64>>())
        .map_err(|_| {
            pipeline_message(
                Stage::Planning,
                "bad-input",
                format!("{name}: expected {dof} joint values"),
            )
        })?;
    let v: Vec<f64> = a.as_array().iter().copied().collect();
    if v.len() != dof || v.iter().any(|x| !x.is_finite()) {
        return Err(pipeline_message(
            Stage::Planning,
            "bad-input",
            format!("{name}: expected {dof} finite joint values, got {v:?}"),
        ));
    }
    Ok(v)
}

fn execution_settings(seed: u64) -> ExecutionSettings {
    ExecutionSettings {
        planner: copa_plan::PlannerSettings {
            seed,
            ..copa_plan::PlannerSettings::default()
        },
        ..ExecutionSettings::default()
    }
}

/// [`execution_settings`] with the trajectory timed at `velocity_scale` and
/// `acceleration_scale` of the Panda's limits (each in (0, 1], as MoveIt's scaling factors).
fn scaled_settings(
    seed: u64,
    velocity_scale: f64,
    acceleration_scale: f64,
) -> PyResult<ExecutionSettings> {
    for (name, v) in [
        ("velocity_scale", velocity_scale),
        ("acceleration_scale", acceleration_scale),
    ] {
        if !(v > 0.0 && v <= 1.0) {
            return Err(pyo3::exceptions::PyValueError::new_err(format!(
                "{name} must be in (0, 1] (a fraction of the Panda's limits), got {v}"
            )));
        }
    }
    let mut s = execution_settings(seed);
    s.planner.velocity_scale = velocity_scale;
    s.planner.acceleration_scale = acceleration_scale;
    Ok(s)
}

fn views_arg(others: &Bound<'_, PyAny>) -> PyResult<Vec<View>> {
    let mut out = Vec::new();
    for item in others.try_iter()? {
        let item = item?;
        let c = item.cast::<PyCameraFrame>().map_err(|_| {
            pipeline_message(
                Stage::Observe,
                "bad-input",
                "others: expected a list of copa.CameraFrame",
            )
        })?;
        out.push(c.get().view().map_err(|e| pipeline_error(&e))?);
    }
    Ok(out)
}

/// Task-oriented grasping (P0) on ``camera``'s view: the model chooses the object, then the
/// part; grasps proposed on the object are kept inside the part and the best one is returned.
/// ``arm``: the robot's pixels in ``camera``, left out (give the oracle the same mask).
/// ``others``: further calibrated cameras of the same moment (``copa.CameraFrame``); the
/// proposed grasps' fingers and palm must miss their points too (what ``camera`` cannot see
/// behind the object).
#[pyfunction]
#[pyo3(signature = (vlm, instruction, camera, settings, *, arm = None, others = None))]
fn grasp(
    py: Python<'_>,
    vlm: &PyVlm,
    instruction: &str,
    camera: &PyCameraFrame,
    settings: &PyPipelineSettings,
    arm: Option<&Bound<'_, PyAny>>,
    others: Option<&Bound<'_, PyAny>>,
) -> PyResult<PyGrasp> {
    let others = others.map(views_arg).transpose()?.unwrap_or_default();
    let mut view = view_of(camera, arm)?.with_others(others);
    let (outcome, trace) = py
        .detach(|| {
            let mut trace = Trace::default();
            copa::task_oriented_grasp(
                &vlm.client,
                instruction,
                &view,
                &settings.settings.grasp,
                &mut trace,
            )
            .map(|g| (g, trace))
        })
        .map_err(|e| pipeline_error(&e))?;
    // The grasp keeps its own camera's view: the later stages take their other cameras as
    // arguments of their own.
    view.others.clear();
    Ok(PyGrasp {
        outcome,
        view: Arc::new(view),
        trace,
    })
}

/// Task-aware motion planning (P1..PN) on ``camera``'s view (O1, after the grasp; or the grasp's
/// own camera with ``same_view=True``, the grasp applied). ``arm``: the robot's pixels in
/// ``camera``, left out of segmentation and modelling; an object next to them counts as held.
/// ``hand``: the hand (TCP) pose, 4x4, when ``camera`` saw the scene (default: the grasp's lift
/// pose, where :func:`plan_grasp` leaves the arm); the hand moves on from there.
#[pyfunction]
#[pyo3(signature = (vlm, instruction, camera, grasp, settings, same_view = false, arm = None, hand = None))]
#[allow(clippy::too_many_arguments)]
fn motion(
    py: Python<'_>,
    vlm: &PyVlm,
    instruction: &str,
    camera: &PyCameraFrame,
    grasp: &PyGrasp,
    settings: &PyPipelineSettings,
    same_view: bool,
    arm: Option<&Bound<'_, PyAny>>,
    hand: Option<&Bound<'_, PyAny>>,
) -> PyResult<PyMotion> {
    let view = view_of(camera, arm)?;
    let after = if same_view {
        copa::After::SameView
    } else {
        let world_from_hand = match hand {
            Some(h) => crate::pose("hand", &crate::capture::f64_2d("hand", h)?)?,
            None => grasp.outcome.lift,
        };
        copa::After::Observed { world_from_hand }
    };
    let (outcome, trace) = py
        .detach(|| {
            let mut trace = Trace::default();
            copa::task_aware_motion_after(
                &vlm.client,
                instruction,
                &view,
                &grasp.outcome,
                &after,
                &settings.settings.motion,
                &mut trace,
            )
            .map(|m| (m, trace))
        })
        .map_err(|e| pipeline_error(&e))?;
    Ok(PyMotion { outcome, trace })
}

/// Plans the grasp: the arm from ``start`` (None: the Panda's ready pose) through ``pre-grasp``,
/// ``grasp`` and ``lift`` on the collision world of ``camera`` (the grasp's camera) and
/// ``others``. The hand may touch the grasped object until it closes at ``grasp``; points inside
/// the robot's spheres at ``start`` are left out, as are the pixels of ``arm`` when given. The
/// trajectory is timed at ``velocity_scale`` and ``acceleration_scale`` of the Panda's limits.
#[pyfunction]
#[pyo3(signature = (camera, grasp, start = None, others = None, seed = 0, *, arm = None, velocity_scale = 1.0, acceleration_scale = 1.0))]
#[allow(clippy::too_many_arguments)]
fn plan_grasp(
    py: Python<'_>,
    camera: &PyCameraFrame,
    grasp: &PyGrasp,
    start: Option<&Bound<'_, PyAny>>,
    others: Option<&Bound<'_, PyAny>>,
    seed: u64,
    arm: Option<&Bound<'_, PyAny>>,
    velocity_scale: f64,
    acceleration_scale: f64,
) -> PyResult<PyExecution> {
    let settings = scaled_settings(seed, velocity_scale, acceleration_scale)?;
    let robot = panda()?;
    let start = start
        .map(|s| joints_arg("start", s, robot.dof()))
        .transpose()?;
    let view = view_of(camera, arm)?;
    let others = others.map(views_arg).transpose()?.unwrap_or_default();
    let exec = py
        .detach(|| {
            closed_loop::plan_grasp(
                &view,
                &others,
                &grasp.outcome,
                robot,
                start.as_deref(),
                &settings,
                &SelfFilter::default(),
            )
        })
        .map_err(|e| pipeline_error(&e))?;
    Ok(PyExecution {
        exec,
        grasp_view: Some((Arc::clone(&grasp.view), grasp.trace.clone())),
    })
}

/// Plans the post-grasp motion from ``start`` (the arm's current configuration, after the lift)
/// through P1..PN with the grasped object attached to the hand. ``camera`` is O1: points inside
/// the robot's spheres and inside the held object's box at ``start`` (both padded) are left out
/// of the collision world, as are the pixels of ``arm`` when given.
#[pyfunction]
#[pyo3(signature = (camera, grasp, motion, start, others = None, seed = 0, arm = None, *, velocity_scale = 1.0, acceleration_scale = 1.0, straight_actions = true))]
#[allow(clippy::too_many_arguments)]
fn plan_motion(
    py: Python<'_>,
    camera: &PyCameraFrame,
    grasp: &PyGrasp,
    motion: &PyMotion,
    start: &Bound<'_, PyAny>,
    others: Option<&Bound<'_, PyAny>>,
    seed: u64,
    arm: Option<&Bound<'_, PyAny>>,
    velocity_scale: f64,
    acceleration_scale: f64,
    straight_actions: bool,
) -> PyResult<PyExecution> {
    let mut settings = scaled_settings(seed, velocity_scale, acceleration_scale)?;
    settings.straight_actions = straight_actions;
    let robot = panda()?;
    let start = joints_arg("start", start, robot.dof())?;
    let view = view_of(camera, arm)?;
    let others = others.map(views_arg).transpose()?.unwrap_or_default();
    let exec = py
        .detach(|| {
            closed_loop::plan_motion(
                &view,
                &others,
                &grasp.view,
                &grasp.outcome,
                &motion.outcome,
                robot,
                &start,
                &settings,
                &SelfFilter::default(),
            )
        })
        .map_err(|e| pipeline_error(&e))?;
    Ok(PyExecution {
        exec,
        grasp_view: None,
    })
}

/// An observation argument: a path to open or an Observation.
fn observation_arg(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<copa_capture::Observation> {
    if let Ok(o) = obj.cast::<PyObservation>() {
        return Ok(o.get().obs.clone());
    }
    let path: PathBuf = obj.extract().map_err(|_| {
        pipeline_message(
            Stage::Observe,
            "bad-input",
            format!("{what}: expected a path or a copa.Observation"),
        )
    })?;
    let py = obj.py();
    py.detach(|| copa_capture::open(&path, &copa_capture::ObservationOptions::default()))
        .map_err(|e| crate::errors::capture_error(format!("{}: {e}", path.display())))
}

/// The whole of ``copa run``: grasping on the capture's first camera, motion planning on
/// ``after_grasp``'s (or the same view with the grasp applied), and unless ``no_motion`` the
/// execution plan from the capture's joint state (or the ready pose). With ``out``, writes what
/// the command writes there: ``plan.json``, ``plan.mcap`` and ``images/`` (the transcript is the
/// Vlm's own).
#[pyfunction]
#[pyo3(signature = (vlm, instruction, capture, out = None, settings = None, after_grasp = None, *, no_motion = false))]
#[allow(clippy::too_many_arguments)]
fn run(
    py: Python<'_>,
    vlm: &PyVlm,
    instruction: &str,
    capture: &Bound<'_, PyAny>,
    out: Option<PathBuf>,
    settings: Option<&PyPipelineSettings>,
    after_grasp: Option<&Bound<'_, PyAny>>,
    no_motion: bool,
) -> PyResult<PyRunResult> {
    let obs = observation_arg(capture, "capture")?;
    let after = after_grasp
        .map(|a| observation_arg(a, "after_grasp"))
        .transpose()?;
    let settings = match settings {
        Some(s) => s.clone(),
        None => PyPipelineSettings::build(0, "none")?,
    };
    let exec_settings = execution_settings(settings.seed);
    if let Some(dir) = &out {
        std::fs::create_dir_all(dir).map_err(|e| {
            pipeline_message(
                Stage::Output,
                "bad-input",
                format!("creating {}: {e}", dir.display()),
            )
        })?;
    }
    let done = py
        .detach(|| {
            closed_loop::run_capture(
                &vlm.client,
                instruction,
                &obs,
                after.as_ref(),
                &settings.settings,
                &exec_settings,
                !no_motion,
                out.as_deref(),
            )
        })
        .map_err(|f| pipeline_error(&f.error))?;
    let plan_json = serde_json::to_string_pretty(&done.plan)
        .map_err(|e| pipeline_message(Stage::Output, "bad-input", e.to_string()))?;
    let views = closed_loop::views_of(&obs).map_err(|e| pipeline_error(&e))?;
    let view = views.into_iter().next().ok_or_else(|| {
        pipeline_message(Stage::Observe, "bad-input", "the capture holds no camera")
    })?;
    let view = Arc::new(view);
    let run = done.run;
    let grasp_trace = run.trace.clone();
    Ok(PyRunResult {
        grasp: Py::new(
            py,
            PyGrasp {
                outcome: run.grasp,
                view: Arc::clone(&view),
                trace: run.trace.clone(),
            },
        )?,
        motion: Py::new(
            py,
            PyMotion {
                outcome: run.motion,
                trace: run.trace,
            },
        )?,
        execution: done
            .execution
            .map(|exec| {
                Py::new(
                    py,
                    PyExecution {
                        exec,
                        grasp_view: Some((Arc::clone(&view), grasp_trace)),
                    },
                )
            })
            .transpose()?,
        plan_json,
    })
}

/// Adds the pipeline classes and functions.
/// How the grasped object sits in the hand, measured by :func:`measure_hold`.
#[pyclass(name = "Hold", module = "copa._native", frozen)]
pub(crate) struct PyHold {
    hold: copa::hold::Hold,
}

#[pymethods]
impl PyHold {
    /// The object's move in the hand frame, 4x4: ``hand_from_object = in_hand @
    /// hand_from_object_assumed`` (the identity for a rigid grasp).
    #[getter]
    fn in_hand<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        pose_out(py, &self.hold.in_hand)
    }

    /// How far the object moved in the hand, metres.
    #[getter]
    fn shift(&self) -> f64 {
        self.hold.shift()
    }

    /// How far it turned in the hand, radians.
    #[getter]
    fn turn(&self) -> f64 {
        self.hold.turn()
    }

    /// How far the object's centre moved in the world between the two views, metres (a fixed or
    /// mounted part stays put: held, not carried, with no hold to correct).
    #[getter]
    fn object_moved(&self) -> f64 {
        self.hold.object_moved
    }

    /// Root mean square point-to-plane distance of the registration, metres.
    #[getter]
    fn rms(&self) -> f64 {
        self.hold.registration.rms
    }

    /// The share of the object's points the registration paired.
    #[getter]
    fn inlier_fraction(&self) -> f64 {
        self.hold.registration.inlier_fraction
    }

    /// Registration iterations run.
    #[getter]
    fn iterations(&self) -> usize {
        self.hold.registration.iterations
    }

    fn __repr__(&self) -> String {
        format!(
            "Hold(shift {:.1} mm, turn {:.2} deg, rms {:.1} mm, {:.0}% paired)",
            1e3 * self.hold.shift(),
            self.hold.turn().to_degrees(),
            1e3 * self.hold.registration.rms,
            100.0 * self.hold.registration.inlier_fraction
        )
    }
}

/// Measures how the object ``grasp`` holds sits in the hand, from ``camera``, a view taken with
/// the hand at ``hand`` (the TCP pose, 4x4) and the object in it: the grasp view's points of the
/// object, moved as a rigid grasp moves them, registered to the points ``camera`` and
/// ``others`` see around them (the robot's pixels ``arm`` left out). The answer is trusted when
/// the registration pairs at least ``min_fraction`` of the object's points, leaves them at most
/// ``max_rms`` metres apart (root mean square) and moves the object at most ``max_shift`` metres
/// and ``max_turn`` radians in the hand. Raises ``PipelineError`` (stage
/// ``modelling``) when the object is not seen well enough or the answer is not trusted, and
/// ``ValueError`` for a limit out of range.
#[pyfunction]
#[pyo3(signature = (grasp, camera, hand, *, arm = None, others = None, min_fraction = None, max_rms = None, max_shift = None, max_turn = None))]
#[allow(clippy::too_many_arguments)]
fn measure_hold(
    py: Python<'_>,
    grasp: &PyGrasp,
    camera: &PyCameraFrame,
    hand: &Bound<'_, PyAny>,
    arm: Option<&Bound<'_, PyAny>>,
    others: Option<&Bound<'_, PyAny>>,
    min_fraction: Option<f64>,
    max_rms: Option<f64>,
    max_shift: Option<f64>,
    max_turn: Option<f64>,
) -> PyResult<PyHold> {
    let mut settings = copa::hold::HoldSettings::default();
    for (name, value, slot, upper) in [
        (
            "min_fraction",
            min_fraction,
            &mut settings.min_fraction,
            1.0,
        ),
        ("max_rms", max_rms, &mut settings.max_rms, f64::INFINITY),
        (
            "max_shift",
            max_shift,
            &mut settings.max_shift,
            f64::INFINITY,
        ),
        (
            "max_turn",
            max_turn,
            &mut settings.max_turn,
            std::f64::consts::PI,
        ),
    ] {
        if let Some(v) = value {
            if !(v.is_finite() && v > 0.0 && v <= upper) {
                return Err(pyo3::exceptions::PyValueError::new_err(format!(
                    "{name} = {v}: must be in (0, {upper}]"
                )));
            }
            *slot = v;
        }
    }
    let hand = crate::pose("hand", &crate::capture::f64_2d("hand", hand)?)?;
    let others = others.map(views_arg).transpose()?.unwrap_or_default();
    let view = view_of(camera, arm)?.with_others(others);
    let hold = py
        .detach(|| copa::hold::measure_hold(&grasp.view, &grasp.outcome, &view, &hand, &settings))
        .map_err(|e| pipeline_error(&e))?;
    Ok(PyHold { hold })
}

pub(crate) fn add(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyVlm>()?;
    m.add_class::<PyOracleTask>()?;
    m.add_class::<PyPipelineSettings>()?;
    m.add_class::<PyGrasp>()?;
    m.add_class::<PyMotion>()?;
    m.add_class::<PyExecution>()?;
    m.add_class::<PyRunResult>()?;
    m.add_class::<PyHold>()?;
    m.add_function(wrap_pyfunction!(measure_hold, m)?)?;
    m.add_function(wrap_pyfunction!(grasp, m)?)?;
    m.add_function(wrap_pyfunction!(motion, m)?)?;
    m.add_function(wrap_pyfunction!(plan_grasp, m)?)?;
    m.add_function(wrap_pyfunction!(plan_motion, m)?)?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add("HAMMER_CONSTRAINTS", copa::oracle::HAMMER_CONSTRAINTS)?;
    Ok(())
}
