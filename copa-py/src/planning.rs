//! The planner bindings: a MoveIt planning scene around the shipped Panda or another URDF arm,
//! with collision checks and RRT-Connect.
//!
//! Joint vectors are the planned chain's joints (the Panda's 7 of `panda_link0` -> `panda_hand`)
//! in radians, as a 1-D float64 numpy array or any sequence of numbers. Errors of copa-plan become
//! `copa.PlanningError`; unreadable or malformed scene YAML becomes `copa.SceneError`, which is
//! also a `ValueError`.

use std::path::PathBuf;
use std::time::Duration;

use copa_plan::moveit::Scene;
use copa_plan::{
    Checker, ContactKind, Plan, PlanError, PlanStatus, PlannerSettings, RobotCollision, Validity,
};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyList, PyTuple, PyType};

use crate::CopaError;

static PLANNING_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static SCENE_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();

/// Creates `PlanningError(CopaError)` and `SceneError(PlanningError, ValueError)` (two bases,
/// which `create_exception!` cannot express) and adds them to the module.
pub(crate) fn add_errors(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    let type_type = py.get_type::<PyType>();
    let make = |name: &str, bases: Bound<'_, PyTuple>, doc: &str| -> PyResult<Py<PyType>> {
        let ns = PyDict::new(py);
        ns.set_item("__doc__", doc)?;
        ns.set_item("__module__", "copa._native")?;
        let ty = type_type.call1((name, bases, ns))?;
        Ok(ty.cast_into::<PyType>()?.unbind())
    };
    let planning = make(
        "PlanningError",
        PyTuple::new(py, [py.get_type::<CopaError>()])?,
        "A planning scene, request or planner setting could not be used.",
    )?;
    let scene = make(
        "SceneError",
        PyTuple::new(
            py,
            [planning.bind(py).clone(), py.get_type::<PyValueError>()],
        )?,
        "A scene or request file could not be read or parsed (the message names the file, line and field).",
    )?;
    m.add("PlanningError", planning.bind(py))?;
    m.add("SceneError", scene.bind(py))?;
    let _ = PLANNING_ERROR.set(py, planning);
    let _ = SCENE_ERROR.set(py, scene);
    Ok(())
}

fn raise(py: Python<'_>, cell: &PyOnceLock<Py<PyType>>, message: String) -> PyErr {
    match cell.get(py) {
        Some(ty) => PyErr::from_type(ty.bind(py).clone(), message),
        None => CopaError::new_err(message),
    }
}

/// A `copa.PlanningError` with a message.
fn planning_error(message: impl Into<String>) -> PyErr {
    Python::attach(|py| raise(py, &PLANNING_ERROR, message.into()))
}

/// copa-plan's error as a Python exception: input files and YAML are `SceneError`.
fn plan_err(e: PlanError) -> PyErr {
    let message = e.to_string();
    Python::attach(|py| match e {
        PlanError::Io { .. } | PlanError::Yaml { .. } | PlanError::BadField { .. } => {
            raise(py, &SCENE_ERROR, message)
        }
        _ => raise(py, &PLANNING_ERROR, message),
    })
}

/// A joint vector from a float64 numpy array or a sequence of numbers.
fn joints(name: &str, obj: &Bound<'_, PyAny>, dof: usize) -> PyResult<Vec<f64>> {
    let v: Vec<f64> = if let Ok(a) = obj.extract::<PyReadonlyArray1<'_, f64>>() {
        a.as_array().iter().copied().collect()
    } else {
        obj.extract::<Vec<f64>>().map_err(|_| {
            planning_error(format!(
                "{name}: expected a 1-D float array or a sequence of {dof} numbers"
            ))
        })?
    };
    if v.len() != dof {
        return Err(planning_error(format!(
            "{name}: expected {dof} joint values, got {}",
            v.len()
        )));
    }
    Ok(v)
}

/// Goal configurations: one joint vector, an (N, dof) array, or a sequence of joint vectors.
fn goal_list(obj: &Bound<'_, PyAny>, dof: usize) -> PyResult<Vec<Vec<f64>>> {
    if let Ok(a) = obj.extract::<numpy::PyReadonlyArray2<'_, f64>>() {
        let a = a.as_array();
        if a.ncols() != dof {
            return Err(planning_error(format!(
                "goals: expected an array of shape (N, {dof}), got {:?}",
                a.shape()
            )));
        }
        return Ok(a.rows().into_iter().map(|r| r.to_vec()).collect());
    }
    if let Ok(q) = joints("goals", obj, dof) {
        return Ok(vec![q]);
    }
    let list = obj
        .try_iter()
        .map_err(|_| planning_error("goals: expected a joint vector or a list of them"))?;
    let mut out = Vec::new();
    for (k, item) in list.enumerate() {
        out.push(joints(&format!("goals[{k}]"), &item?, dof)?);
    }
    if out.is_empty() {
        return Err(planning_error("goals: no goal configuration given"));
    }
    Ok(out)
}

/// A planning scene (MoveIt PlanningScene YAML) around a robot, for collision checks and motion
/// planning.
///
/// The robot is the shipped Panda (chain ``panda_link0`` -> ``panda_hand``, fingers open at
/// 0.04 m) unless a :class:`PlanningRobot` is given, modelled by fitted spheres that contain its
/// collision geometry (Franka's meshes for the Panda), so ``is_valid`` is conservative: it never
/// calls a configuration free where that geometry collides.
#[pyclass(name = "PlanningScene", module = "copa._native", frozen)]
pub(crate) struct PyPlanningScene {
    checker: Checker,
}

impl PyPlanningScene {
    fn from_scene(
        scene: &Scene,
        finger_opening: Option<f64>,
        robot: Option<&PyPlanningRobot>,
    ) -> PyResult<Self> {
        let mut robot = match robot {
            Some(r) => r.robot.clone(),
            None => RobotCollision::panda().map_err(plan_err)?,
        };
        if let Some(f) = finger_opening {
            if !(f.is_finite() && f >= 0.0) {
                return Err(planning_error(format!(
                    "finger_opening: expected a finite opening of at least 0 m, got {f}"
                )));
            }
            if robot.joint_value(copa_plan::PANDA_FINGER_JOINT).is_none() {
                return Err(planning_error(format!(
                    "finger_opening: the robot has no finger joint {}",
                    copa_plan::PANDA_FINGER_JOINT
                )));
            }
            robot = robot
                .with_joint_value_unclamped(copa_plan::PANDA_FINGER_JOINT, f)
                .map_err(plan_err)?;
        }
        let checker = Checker::from_scene(scene, robot).map_err(plan_err)?;
        Ok(Self { checker })
    }
}

/// The robot a :class:`PlanningScene` plans for: the shipped Panda, or another URDF arm with its
/// collision spheres (as ``copa robot fit-collision`` writes them).
#[pyclass(name = "PlanningRobot", module = "copa._native", frozen)]
pub(crate) struct PyPlanningRobot {
    robot: RobotCollision,
}

#[pymethods]
impl PyPlanningRobot {
    /// The shipped Panda (chain ``panda_link0`` -> ``panda_hand``, Franka's published
    /// acceleration limits).
    #[staticmethod]
    fn panda() -> PyResult<Self> {
        Ok(Self {
            robot: RobotCollision::panda().map_err(plan_err)?,
        })
    }

    /// The chain ``base`` (the URDF's root by default) -> ``tip`` of the arm in ``urdf``, modelled
    /// by the spheres in ``spheres``; ``srdf`` names the link pairs that never touch. Velocity
    /// limits come from the URDF (velocity 0 there: none); ``acceleration_limits`` is one value
    /// for every joint or one per joint (10 by default).
    #[staticmethod]
    #[pyo3(signature = (urdf, *, spheres, tip, base = None, srdf = None, acceleration_limits = None))]
    fn from_urdf(
        py: Python<'_>,
        urdf: PathBuf,
        spheres: PathBuf,
        tip: &str,
        base: Option<String>,
        srdf: Option<PathBuf>,
        acceleration_limits: Option<Vec<f64>>,
    ) -> PyResult<Self> {
        let robot = py
            .detach(|| {
                RobotCollision::from_files(&urdf, srdf.as_deref(), &spheres, base.as_deref(), tip)
            })
            .map_err(|e| planning_error(e.to_string()))?;
        let robot = match acceleration_limits {
            Some(limits) => robot.with_acceleration_limits(limits).map_err(plan_err)?,
            None => robot,
        };
        Ok(Self { robot })
    }

    /// Degrees of freedom of the planned chain.
    #[getter]
    fn dof(&self) -> usize {
        self.robot.dof()
    }

    /// Names of the planned joints, in order.
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.robot.chain().joint_names().to_vec()
    }

    /// Acceleration limits of the planned joints.
    #[getter]
    fn acceleration_limits(&self) -> Vec<f64> {
        self.robot.acceleration_limits().to_vec()
    }

    fn __repr__(&self) -> String {
        let c = self.robot.chain();
        format!(
            "PlanningRobot({} -> {}, {} joints)",
            c.base(),
            c.tip(),
            c.dof()
        )
    }
}

fn validity_dict<'py>(py: Python<'py>, v: &Validity) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    out.set_item("valid", v.is_valid())?;
    out.set_item("message", v.to_string())?;
    let contacts = PyList::empty(py);
    let mut links: Vec<String> = Vec::new();
    let mut objects: Vec<String> = Vec::new();
    let status = match v {
        Validity::Valid => "valid",
        Validity::WrongDof { .. } => "wrong_dof",
        Validity::OutsideLimits {
            joint,
            value,
            lower,
            upper,
        } => {
            out.set_item("joint", joint)?;
            out.set_item("value", value)?;
            out.set_item("lower", lower)?;
            out.set_item("upper", upper)?;
            "outside_limits"
        }
        Validity::Collision { contacts: cs } => {
            for c in cs {
                let d = PyDict::new(py);
                d.set_item("first", &c.first)?;
                d.set_item("second", &c.second)?;
                let (kind, link_names, object_names): (&str, Vec<&String>, Vec<&String>) =
                    match c.kind {
                        ContactKind::World => ("world", vec![&c.first], vec![&c.second]),
                        ContactKind::SelfCollision => {
                            ("self_collision", vec![&c.first, &c.second], vec![])
                        }
                        ContactKind::AttachedWorld => {
                            ("attached_world", vec![], vec![&c.first, &c.second])
                        }
                        ContactKind::AttachedRobot => {
                            ("attached_robot", vec![&c.second], vec![&c.first])
                        }
                        _ => ("other", vec![&c.first], vec![&c.second]),
                    };
                d.set_item("kind", kind)?;
                contacts.append(d)?;
                links.extend(link_names.into_iter().cloned());
                objects.extend(object_names.into_iter().cloned());
            }
            "collision"
        }
        _ => "invalid",
    };
    links.sort();
    links.dedup();
    objects.sort();
    objects.dedup();
    out.set_item("status", status)?;
    out.set_item("contacts", contacts)?;
    out.set_item("links", links)?;
    out.set_item("objects", objects)?;
    Ok(out)
}

#[pymethods]
impl PyPlanningScene {
    /// Reads a MoveIt PlanningScene YAML file. `finger_opening` (metres per finger) holds the
    /// fingers there instead of at 0.04 m, kept as given even beyond the URDF's limit, as MoveIt
    /// does with a request's start state.
    #[staticmethod]
    #[pyo3(signature = (path, *, finger_opening = None, robot = None))]
    fn from_file(
        py: Python<'_>,
        path: PathBuf,
        finger_opening: Option<f64>,
        robot: Option<PyRef<'_, PyPlanningRobot>>,
    ) -> PyResult<Self> {
        let scene = py
            .detach(|| copa_plan::moveit::load_scene(&path))
            .map_err(plan_err)?;
        Self::from_scene(&scene, finger_opening, robot.as_deref())
    }

    /// Parses MoveIt PlanningScene YAML text; `name` names it in error messages.
    /// `finger_opening` as for `from_file`.
    #[staticmethod]
    #[pyo3(signature = (text, *, name = "<scene>", finger_opening = None, robot = None))]
    fn from_yaml(
        text: &str,
        name: &str,
        finger_opening: Option<f64>,
        robot: Option<PyRef<'_, PyPlanningRobot>>,
    ) -> PyResult<Self> {
        let scene = Scene::from_yaml_str(text, name).map_err(plan_err)?;
        Self::from_scene(&scene, finger_opening, robot.as_deref())
    }

    /// Degrees of freedom of the planned chain.
    #[getter]
    fn dof(&self) -> usize {
        self.checker.dof()
    }

    /// Names of the planned joints, in order.
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.checker.robot().chain().joint_names().to_vec()
    }

    /// Lower joint limits (radians).
    #[getter]
    fn lower<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.checker
            .robot()
            .chain()
            .lower()
            .to_vec()
            .into_pyarray(py)
    }

    /// Upper joint limits (radians).
    #[getter]
    fn upper<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.checker
            .robot()
            .chain()
            .upper()
            .to_vec()
            .into_pyarray(py)
    }

    /// The world object ids, in file order.
    #[getter]
    fn object_ids(&self) -> Vec<String> {
        self.checker.world().object_ids().to_vec()
    }

    /// Motion resolution used by ``motion_valid`` and ``plan`` (samples per radian).
    #[getter]
    fn resolution(&self) -> f64 {
        self.checker.resolution()
    }

    /// Whether ``q`` is within the joint limits and free of collisions (fast, conservative).
    fn is_valid(&self, q: &Bound<'_, PyAny>) -> PyResult<bool> {
        let q = joints("q", q, self.checker.dof())?;
        Ok(self.checker.is_valid(&q))
    }

    /// Whether the straight joint-space motion from ``a`` to ``b`` is valid, tested every
    /// 1 / ``resolution`` radians (default: the scene's resolution, 32 per radian).
    #[pyo3(signature = (a, b, *, resolution = None))]
    fn motion_valid(
        &self,
        py: Python<'_>,
        a: &Bound<'_, PyAny>,
        b: &Bound<'_, PyAny>,
        resolution: Option<f64>,
    ) -> PyResult<bool> {
        let dof = self.checker.dof();
        let (a, b) = (joints("a", a, dof)?, joints("b", b, dof)?);
        let res = resolution.unwrap_or(self.checker.resolution());
        if !(res.is_finite() && res > 0.0) {
            return Err(planning_error(format!(
                "resolution: {res} is not a positive number"
            )));
        }
        Ok(py.detach(|| self.checker.motion_valid_at(&a, &b, res)))
    }

    /// The detailed check of ``q``: a dict with ``valid``, ``status`` (``valid``,
    /// ``outside_limits``, ``collision``), ``links`` and ``objects`` in contact (sorted),
    /// ``contacts`` (dicts with ``first``, ``second``, ``kind``) and a ``message``.
    fn check<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyDict>> {
        let q = joints("q", q, self.checker.dof())?;
        validity_dict(py, &self.checker.check(&q))
    }

    /// Plans from ``start`` to any of ``goals`` (one joint vector, an (N, dof) array or a list
    /// of vectors) with RRT-Connect, then simplifies, times and re-validates the path at
    /// 64 samples per radian. The GIL is released while planning.
    ///
    /// Returns a dict: ``status`` (``solved``, ``timeout``, ``iteration_limit``,
    /// ``start_in_collision``, ``start_outside_limits``, ``goal_in_collision``,
    /// ``goal_outside_limits``, ``no_goal``), ``solved``, ``message``, ``path`` (simplified
    /// waypoints, (N, dof)), ``raw_path`` (the search's waypoints), ``iterations``, ``nodes``,
    /// ``steps`` (straight steps tested), ``redrawn`` (samples drawn again by dynamic-domain
    /// sampling, whose radius ``domain_radius`` sets; ``None`` for the default, 0 for off),
    /// ``goal_index``, ``planning_time`` and ``simplify_time`` (seconds), ``length_before`` and
    /// ``length_after`` (radians), and ``trajectory`` (``times``, ``positions``, ``velocities``,
    /// ``accelerations`` sampled at ``rate_hz``) or ``None``. Contacts of a start or goal in
    /// collision are under ``contacts``.
    #[pyo3(signature = (start, goals, *, seed = 0, range = 1.0, time_limit = 1.0, max_iterations = 100_000, resolution = None, domain_radius = None, rate_hz = 100.0, velocity_scale = 1.0, acceleration_scale = 1.0))]
    #[allow(clippy::too_many_arguments)]
    fn plan<'py>(
        &self,
        py: Python<'py>,
        start: &Bound<'py, PyAny>,
        goals: &Bound<'py, PyAny>,
        seed: u64,
        range: f64,
        time_limit: f64,
        max_iterations: usize,
        resolution: Option<f64>,
        domain_radius: Option<f64>,
        rate_hz: f64,
        velocity_scale: f64,
        acceleration_scale: f64,
    ) -> PyResult<Bound<'py, PyDict>> {
        let dof = self.checker.dof();
        let start = joints("start", start, dof)?;
        let goals = goal_list(goals, dof)?;
        if !(time_limit.is_finite() && time_limit > 0.0) {
            return Err(planning_error(format!(
                "time_limit: {time_limit} is not a positive number of seconds"
            )));
        }
        let settings = PlannerSettings {
            seed,
            range,
            max_time: Duration::from_secs_f64(time_limit),
            max_iterations,
            resolution: resolution.unwrap_or(self.checker.resolution()),
            domain_radius: domain_radius.unwrap_or(copa_plan::DEFAULT_DOMAIN_RADIUS),
            rate_hz,
            velocity_scale,
            acceleration_scale,
            ..PlannerSettings::default()
        };
        let plan = py
            .detach(|| copa_plan::plan(&self.checker, &start, &goals, &settings))
            .map_err(plan_err)?;
        plan_dict(py, &plan, dof)
    }

    fn __repr__(&self) -> String {
        format!(
            "PlanningScene({} objects, {} joints)",
            self.checker.world().object_ids().len(),
            self.checker.dof()
        )
    }
}

/// Rows of joint vectors as an (N, dof) array.
pub(crate) fn path_array<'py>(
    py: Python<'py>,
    path: &[Vec<f64>],
    dof: usize,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let flat: Vec<f64> = path.iter().flatten().copied().collect();
    let a = Array2::from_shape_vec((path.len(), dof), flat)
        .map_err(|e| planning_error(format!("path: {e}")))?;
    Ok(a.into_pyarray(py))
}

fn status_name(s: &PlanStatus) -> &'static str {
    match s {
        PlanStatus::Solved => "solved",
        PlanStatus::Timeout { .. } => "timeout",
        PlanStatus::IterationLimit { .. } => "iteration_limit",
        PlanStatus::StartInCollision { .. } => "start_in_collision",
        PlanStatus::StartOutsideLimits { .. } => "start_outside_limits",
        PlanStatus::GoalInCollision { .. } => "goal_in_collision",
        PlanStatus::GoalOutsideLimits { .. } => "goal_outside_limits",
        PlanStatus::NoGoal => "no_goal",
        _ => "failed",
    }
}

fn plan_dict<'py>(py: Python<'py>, plan: &Plan, dof: usize) -> PyResult<Bound<'py, PyDict>> {
    let r = &plan.report;
    let out = PyDict::new(py);
    out.set_item("status", status_name(&r.status))?;
    out.set_item("solved", r.solved())?;
    out.set_item("message", r.status.to_string())?;
    out.set_item("path", path_array(py, &plan.path, dof)?)?;
    out.set_item("raw_path", path_array(py, &r.path, dof)?)?;
    out.set_item("iterations", r.iterations)?;
    out.set_item("nodes", r.nodes)?;
    out.set_item("steps", r.steps)?;
    out.set_item("redrawn", r.redrawn)?;
    out.set_item("goal_index", r.goal_index)?;
    out.set_item("planning_time", r.elapsed.as_secs_f64())?;
    match &plan.simplify {
        Some(s) => {
            out.set_item("simplify_time", s.elapsed.as_secs_f64())?;
            out.set_item("length_before", s.length_before)?;
            out.set_item("length_after", s.length_after)?;
        }
        None => {
            out.set_item("simplify_time", 0.0)?;
            out.set_item("length_before", py.None())?;
            out.set_item("length_after", py.None())?;
        }
    }
    let contacts = match &r.status {
        PlanStatus::StartInCollision { contacts }
        | PlanStatus::GoalInCollision { contacts, .. } => contacts
            .iter()
            .map(|c| (c.first.clone(), c.second.clone()))
            .collect(),
        _ => Vec::new(),
    };
    out.set_item("contacts", contacts)?;
    match &plan.trajectory {
        Some(t) => {
            let d = PyDict::new(py);
            d.set_item("joint_names", &t.joint_names)?;
            d.set_item("times", t.times.clone().into_pyarray(py))?;
            d.set_item("positions", path_array(py, &t.positions, dof)?)?;
            d.set_item("velocities", path_array(py, &t.velocities, dof)?)?;
            d.set_item("accelerations", path_array(py, &t.accelerations, dof)?)?;
            d.set_item("duration", t.duration())?;
            out.set_item("trajectory", d)?;
        }
        None => out.set_item("trajectory", py.None())?,
    }
    Ok(out)
}
