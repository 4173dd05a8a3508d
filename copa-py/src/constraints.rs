//! CoPa's spatial constraints: parse the reference text form or the JSON form against a list of
//! part elements, and solve for the rigid motion of the grasped object.
//!
//! Elements are dicts as in copa's elements files: ``{"id": "1", "kind": "vector", "tail":
//! [...], "tip": [...], "object": "grasped"}``, ``{"id": "2", "kind": "surface", "center": [...],
//! "normal": [...]}`` or ``{"id": "3", "kind": "point", "point": [...]}`` (world frame, metres);
//! either a list of them or a dict with ``elements`` and optionally ``table`` and ``hand``.

use copa_constraints::{
    ConstraintSet, Elements, Gripper, LmSettings, Problem, SolveStatus, Solver, parse_json,
    parse_text, pose_sequence,
};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};

use crate::errors::{constraint_error, constraint_message};
use crate::matrix4_out;

fn elements_arg(obj: &Bound<'_, PyAny>) -> PyResult<Elements> {
    let py = obj.py();
    let doc = if obj.is_instance_of::<PyDict>() {
        obj.clone()
    } else {
        let d = PyDict::new(py);
        d.set_item("elements", obj)?;
        d.into_any()
    };
    let text: String = py
        .import("json")?
        .getattr("dumps")?
        .call1((doc,))
        .and_then(|s| s.extract())
        .map_err(|e| constraint_message(format!("elements: not JSON-serialisable ({e})")))?;
    Elements::from_json(&text).map_err(|e| constraint_error(&e))
}

fn parse(text: &str) -> Result<ConstraintSet, copa_constraints::Error> {
    if text.trim_start().starts_with('{') {
        parse_json(text)
    } else {
        parse_text(text)
    }
}

/// Constraints parsed and bound to their elements (every reference checked).
#[pyclass(name = "Constraints", module = "copa._native", frozen)]
#[derive(Debug)]
pub(crate) struct PyConstraints {
    set: ConstraintSet,
    elements: Elements,
}

#[pymethods]
impl PyConstraints {
    /// The constraints, one canonical sentence each.
    #[getter]
    fn constraints(&self) -> Vec<String> {
        self.set
            .constraints
            .iter()
            .map(ToString::to_string)
            .collect()
    }

    /// The subsequent actions, one sentence each.
    #[getter]
    fn actions(&self) -> Vec<String> {
        self.set.actions.iter().map(ToString::to_string).collect()
    }

    /// The canonical text form (``<Start Constraint>`` ... blocks).
    fn to_text(&self) -> String {
        self.set.to_text()
    }

    /// The JSON form, as a string.
    fn to_json(&self) -> String {
        copa_constraints::to_json(&self.set).to_string()
    }

    fn __len__(&self) -> usize {
        self.set.constraints.len()
    }

    fn __repr__(&self) -> String {
        format!(
            "Constraints({} constraints, {} actions, {} elements)",
            self.set.constraints.len(),
            self.set.actions.len(),
            self.elements.len()
        )
    }
}

/// Parses constraints (the reference text form, or JSON when the text starts with ``{``) and
/// checks them against ``elements``. Raises ``copa.ConstraintError`` (also a ``ValueError``)
/// naming the line and the reason.
#[pyfunction]
fn parse_constraints(text: &str, elements: &Bound<'_, PyAny>) -> PyResult<PyConstraints> {
    let elements = elements_arg(elements)?;
    let set = parse(text).map_err(|e| constraint_error(&e))?;
    Problem::new(&set, &elements).map_err(|e| constraint_error(&e))?;
    Ok(PyConstraints { set, elements })
}

fn status_name(s: &SolveStatus) -> &'static str {
    match s {
        SolveStatus::Converged => "converged",
        SolveStatus::MaxIterations { .. } => "max_iterations",
        SolveStatus::Infeasible { .. } => "infeasible",
        SolveStatus::NumericalError { .. } => "numerical_error",
        _ => "failed",
    }
}

/// Solves ``constraints`` (a :class:`Constraints` or text) on ``elements`` for the rigid motion
/// T of the grasped object (sequential QPs when there are inequalities, Levenberg-Marquardt on
/// SE(3) otherwise). Returns a report dict: ``status`` (``converged``, ``max_iterations``,
/// ``infeasible``, ``numerical_error``), ``converged``, ``message``, ``loss`` (the paper's),
/// ``iterations``, ``starts``, ``elapsed_s``, ``transform`` (T, 4x4), ``pose`` (the hand after,
/// T * hand, 4x4), ``hand_before``, ``residuals`` (dicts: ``constraint``, ``loss``,
/// ``position_m``, ``angle_rad``) and ``steps`` (``(name, 4x4, gripper, action or None)`` for
/// P1..PN). Not meeting the constraints is a status, not an exception.
#[pyfunction]
fn solve<'py>(
    py: Python<'py>,
    elements: &Bound<'py, PyAny>,
    constraints: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyDict>> {
    let elements = elements_arg(elements)?;
    let set = if let Ok(c) = constraints.cast::<PyConstraints>() {
        c.get().set.clone()
    } else {
        let text: String = constraints.extract().map_err(|_| {
            constraint_message("constraints: expected copa.Constraints or constraint text")
        })?;
        parse(&text).map_err(|e| constraint_error(&e))?
    };
    let problem = Problem::new(&set, &elements).map_err(|e| constraint_error(&e))?;
    let solver = Solver::new(LmSettings::default()).map_err(|e| constraint_error(&e))?;
    let bounded = problem.has_inequalities();
    let report = py.detach(|| {
        if bounded {
            solver.solve_bounded(&problem)
        } else {
            solver.solve(&problem)
        }
    });
    let steps = pose_sequence(&report.world_from_hand, &set.actions);
    let d = PyDict::new(py);
    d.set_item("status", status_name(&report.status))?;
    d.set_item("converged", report.converged())?;
    d.set_item("message", format!("{:?}", report.status))?;
    d.set_item("solver", if bounded { "bounded" } else { "lm" })?;
    d.set_item("loss", report.loss)?;
    d.set_item("iterations", report.iterations)?;
    d.set_item("starts", report.starts)?;
    d.set_item("elapsed_s", report.elapsed.as_secs_f64())?;
    d.set_item(
        "transform",
        matrix4_out(py, &report.transform.to_homogeneous()),
    )?;
    d.set_item(
        "pose",
        matrix4_out(py, &report.world_from_hand.to_homogeneous()),
    )?;
    d.set_item(
        "hand_before",
        matrix4_out(py, &elements.hand.to_homogeneous()),
    )?;
    let residuals = PyList::empty(py);
    for (i, r) in report.residuals.iter().enumerate() {
        let x = PyDict::new(py);
        x.set_item(
            "constraint",
            problem.sentences.get(i).map_or("", String::as_str),
        )?;
        x.set_item("loss", r.loss)?;
        x.set_item("position_m", r.position_m)?;
        x.set_item("angle_rad", r.angle_rad)?;
        residuals.append(x)?;
    }
    d.set_item("residuals", residuals)?;
    let out = PyList::empty(py);
    for (k, s) in steps.iter().enumerate() {
        out.append(PyTuple::new(
            py,
            [
                format!("P{}", k + 1).into_pyobject(py)?.into_any(),
                matrix4_out(py, &s.world_from_hand.to_homogeneous()).into_any(),
                match s.gripper {
                    Gripper::Open => "open",
                    Gripper::Closed => "closed",
                }
                .into_pyobject(py)?
                .into_any(),
                s.action
                    .as_ref()
                    .map(ToString::to_string)
                    .into_pyobject(py)?
                    .into_any(),
            ],
        )?)?;
    }
    d.set_item("steps", out)?;
    Ok(d)
}

/// Adds the constraint functions.
pub(crate) fn add(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyConstraints>()?;
    m.add_function(wrap_pyfunction!(parse_constraints, m)?)?;
    m.add_function(wrap_pyfunction!(solve, m)?)?;
    Ok(())
}
