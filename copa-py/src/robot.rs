//! The robot model: a URDF serial chain with forward kinematics, the geometric Jacobian and IK.
//!
//! Poses are `base_from_link` 4x4 matrices in the chain's base frame; the Jacobian is 6 x n with
//! rows (omega, v): column i holds the tip's angular velocity and the linear velocity of the tip
//! frame's origin, both in the base frame, per unit velocity of joint i.

use std::path::PathBuf;
use std::time::Duration;

use copa_robot::{Chain, IkSettings, IkSolver, Robot};
use numpy::IntoPyArray;
use numpy::ndarray::Array2;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::capture::{as_array, f64_2d};
use crate::errors::{ik_error, robot_error};
use crate::{matrix4_out, pose};

fn robot_err(e: copa_robot::RobotError) -> PyErr {
    robot_error(e.to_string())
}

/// A robot arm: the serial chain from ``base`` to ``tip`` of a URDF.
///
/// Joint vectors hold one value per moving joint of the chain (radians or metres), base first.
#[pyclass(name = "Robot", module = "copa._native", frozen)]
#[derive(Debug)]
pub(crate) struct PyRobot {
    robot: Robot,
    chain: Chain,
}

impl PyRobot {
    fn q(&self, obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<f64>> {
        let dof = self.chain.dof();
        let bad = || robot_error(format!("{name}: expected {dof} finite joint values"));
        let a = as_array(obj, "float64")
            .and_then(|a| a.extract::<numpy::PyReadonlyArray1<'_, f64>>())
            .map_err(|_| bad())?;
        let v: Vec<f64> = a.as_array().iter().copied().collect();
        if v.len() != dof || v.iter().any(|x| !x.is_finite()) {
            return Err(robot_error(format!(
                "{name}: expected {dof} finite joint values, got {} values",
                v.len()
            )));
        }
        Ok(v)
    }

    fn chain_to(&self, link: Option<&str>) -> PyResult<Chain> {
        match link {
            None => Ok(self.chain.clone()),
            Some(l) => Chain::new(&self.robot, self.chain.base(), l).map_err(robot_err),
        }
    }
}

#[pymethods]
impl PyRobot {
    /// copa's Franka Panda, chain ``panda_link0`` -> ``panda_hand_tcp`` (the TCP between the
    /// fingertips), 7 joints.
    #[staticmethod]
    fn panda() -> PyResult<Self> {
        let rc = copa_plan::RobotCollision::panda().map_err(|e| robot_error(e.to_string()))?;
        let robot = rc.robot().clone();
        let chain = Chain::new(&robot, "panda_link0", "panda_hand_tcp").map_err(robot_err)?;
        Ok(PyRobot { robot, chain })
    }

    /// A robot from a URDF file, the chain from link ``base`` to link ``tip``.
    #[staticmethod]
    fn from_urdf(path: PathBuf, base: &str, tip: &str) -> PyResult<Self> {
        let robot = Robot::from_urdf_file(&path).map_err(robot_err)?;
        let chain = Chain::new(&robot, base, tip).map_err(robot_err)?;
        Ok(PyRobot { robot, chain })
    }

    /// Degrees of freedom of the chain.
    #[getter]
    fn dof(&self) -> usize {
        self.chain.dof()
    }

    /// The chain's base link.
    #[getter]
    fn base(&self) -> &str {
        self.chain.base()
    }

    /// The chain's tip link.
    #[getter]
    fn tip(&self) -> &str {
        self.chain.tip()
    }

    /// The chain's moving joints, base first.
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.chain.joint_names().to_vec()
    }

    /// Lower joint limits.
    #[getter]
    fn lower<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        self.chain.lower().to_vec().into_pyarray(py).into_any()
    }

    /// Upper joint limits.
    #[getter]
    fn upper<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        self.chain.upper().to_vec().into_pyarray(py).into_any()
    }

    /// ``base_from_link`` at ``q`` as a 4x4 matrix: the tip, or ``link`` (a link on the chain
    /// between the base and the tip, which moves with the joints before it).
    #[pyo3(signature = (q, link = None))]
    fn fk<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        link: Option<&str>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let q = self.q(q, "q")?;
        let chain = self.chain_to(link)?;
        // A link on the way to the tip moves with the first joints of q.
        let n = chain.dof();
        if n > q.len() || chain.joint_names() != &self.chain.joint_names()[..n] {
            return Err(robot_error(format!(
                "link {:?} is not on the chain {} -> {}",
                link.unwrap_or(""),
                self.chain.base(),
                self.chain.tip()
            )));
        }
        let q = &q[..n];
        let t = chain.fk_isometry(q).map_err(robot_err)?;
        Ok(matrix4_out(py, &t.to_homogeneous()).into_any())
    }

    /// The geometric Jacobian of the tip at ``q``, shape (6, n): rows (omega, v), column i the
    /// tip's angular velocity and the velocity of the tip frame's origin, both in the base frame,
    /// per unit velocity of joint i (a left perturbation of ``base_from_tip``).
    fn jacobian<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let q = self.q(q, "q")?;
        let j = self.chain.jacobian(&q).map_err(robot_err)?;
        let n = j.ncols();
        Ok(Array2::from_shape_fn((6, n), |(r, c)| j[(r, c)])
            .into_pyarray(py)
            .into_any())
    }

    /// Inverse kinematics of the tip for a 4x4 ``target`` (``base_from_tip``), from ``seed``
    /// (default: the middle of the limits) with seeded random restarts. Returns ``(q, report)``,
    /// the report a dict with ``position_error`` (m), ``rotation_error`` (rad), ``tries``,
    /// ``iterations``, ``elapsed_s`` and ``solutions`` (distinct ones found). Raises
    /// ``copa.IkError`` (carrying the residual) when no configuration within the tolerances is
    /// found.
    #[pyo3(signature = (target, seed = None, *, position_tolerance = 1e-5, rotation_tolerance = 1e-5, max_tries = 200, time_limit = None, random_seed = 0))]
    #[allow(clippy::too_many_arguments)]
    fn ik<'py>(
        &self,
        py: Python<'py>,
        target: &Bound<'py, PyAny>,
        seed: Option<&Bound<'py, PyAny>>,
        position_tolerance: f64,
        rotation_tolerance: f64,
        max_tries: usize,
        time_limit: Option<f64>,
        random_seed: u64,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyDict>)> {
        let target = pose("target", &f64_2d("target", target)?)?;
        let seed_q = match seed {
            Some(s) => self.q(s, "seed")?,
            None => self.chain.mid_limits(),
        };
        let time_budget = match time_limit {
            Some(t) if t.is_finite() && t > 0.0 => Some(Duration::from_secs_f64(t)),
            Some(t) => {
                return Err(robot_error(format!(
                    "time_limit: {t} is not a positive number of seconds"
                )));
            }
            None => None,
        };
        let settings = IkSettings {
            position_tolerance,
            rotation_tolerance,
            max_tries,
            time_budget,
            seed: random_seed,
            ..IkSettings::default()
        };
        let mut solver = IkSolver::new(self.chain.clone(), settings).map_err(robot_err)?;
        let m = nalgebra::IsometryMatrix3::from_parts(
            target.translation,
            target.rotation.to_rotation_matrix(),
        );
        let report = py.detach(|| solver.solve(&m, &seed_q)).map_err(robot_err)?;
        if !report.converged() {
            return Err(ik_error(&report));
        }
        let d = PyDict::new(py);
        d.set_item("position_error", report.position_error)?;
        d.set_item("rotation_error", report.rotation_error)?;
        d.set_item("tries", report.tries)?;
        d.set_item("iterations", report.iterations)?;
        d.set_item("elapsed_s", report.elapsed.as_secs_f64())?;
        d.set_item(
            "solutions",
            crate::planning::path_array(py, &report.solutions, self.chain.dof())?,
        )?;
        Ok((report.q.clone().into_pyarray(py).into_any(), d))
    }

    fn __repr__(&self) -> String {
        format!(
            "Robot({:?}: {} -> {}, {} joints)",
            self.chain.robot_name(),
            self.chain.base(),
            self.chain.tip(),
            self.chain.dof()
        )
    }
}

/// Adds the robot class.
pub(crate) fn add(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyRobot>()?;
    Ok(())
}
