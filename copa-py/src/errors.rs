//! The `copa.CopaError` tree beyond what `create_exception!` can express (two bases, attributes).
//!
//! - `GeometryError(CopaError, ValueError)`: unusable geometric input (shapes, non-finite values).
//! - `CaptureError(CopaError, OSError)`: a capture that cannot be read or written.
//! - `ConstraintError(CopaError, ValueError)`: constraint text, JSON or elements that do not
//!   parse; `.line` is the 1-based line or `None`.
//! - `IkError(CopaError)`: no IK solution; `.position_error` (m), `.rotation_error` (rad),
//!   `.tries`, `.q` (the best configuration reached).
//! - `PipelineError(CopaError)`: a pipeline stage failed; `.stage` (`grasp-object`, `ik`,
//!   `planning`, ...) and `.kind` (`bad-input`, `infeasible`, `provider`).
//! - `VlmError(CopaError)`: a model client could not be opened or used.
//! - `RobotError(CopaError, ValueError)`: a URDF, chain or joint vector that cannot be used.

use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyTuple, PyType};

use crate::CopaError;

static GEOMETRY: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static CAPTURE: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static CONSTRAINT: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static IK: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static PIPELINE: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static VLM: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static ROBOT: PyOnceLock<Py<PyType>> = PyOnceLock::new();

fn make(
    py: Python<'_>,
    name: &str,
    bases: Vec<Bound<'_, PyType>>,
    doc: &str,
) -> PyResult<Py<PyType>> {
    let ns = PyDict::new(py);
    ns.set_item("__doc__", doc)?;
    ns.set_item("__module__", "copa._native")?;
    let ty = py
        .get_type::<PyType>()
        .call1((name, PyTuple::new(py, bases)?, ns))?;
    Ok(ty.cast_into::<PyType>()?.unbind())
}

/// Where an error type is kept, its name, its bases and its doc.
type ErrorSpec<'py> = (
    &'static PyOnceLock<Py<PyType>>,
    &'static str,
    Vec<Bound<'py, PyType>>,
    &'static str,
);

/// Creates the error types and adds them to the module.
pub(crate) fn add(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    let copa = py.get_type::<CopaError>();
    let table: [ErrorSpec<'_>; 7] = [
        (
            &GEOMETRY,
            "GeometryError",
            vec![copa.clone(), py.get_type::<PyValueError>()],
            "A geometric computation got unusable input (shapes, non-finite values, too few points).",
        ),
        (
            &CAPTURE,
            "CaptureError",
            vec![copa.clone(), py.get_type::<PyOSError>()],
            "A capture file or folder could not be read or written; the message names the file and field.",
        ),
        (
            &CONSTRAINT,
            "ConstraintError",
            vec![copa.clone(), py.get_type::<PyValueError>()],
            "Constraint text or JSON, or an element list, could not be parsed; ``line`` is the 1-based line (or None).",
        ),
        (
            &IK,
            "IkError",
            vec![copa.clone()],
            "No IK solution within the tolerances: ``position_error`` (m), ``rotation_error`` (rad), ``tries`` and ``q`` (the best configuration reached).",
        ),
        (
            &PIPELINE,
            "PipelineError",
            vec![copa.clone()],
            "A pipeline stage failed: ``stage`` names it (``grasp-object``, ``ik``, ``planning``, ...), ``kind`` is ``bad-input``, ``infeasible`` or ``provider``.",
        ),
        (
            &VLM,
            "VlmError",
            vec![copa.clone()],
            "A vision-language model client could not be opened or failed.",
        ),
        (
            &ROBOT,
            "RobotError",
            vec![copa.clone(), py.get_type::<PyValueError>()],
            "A robot description (URDF), chain or joint vector could not be used.",
        ),
    ];
    for (cell, name, bases, doc) in table {
        let ty = make(py, name, bases, doc)?;
        m.add(name, ty.bind(py))?;
        let _ = cell.set(py, ty);
    }
    Ok(())
}

fn raise(cell: &PyOnceLock<Py<PyType>>, message: String, attrs: &[(&str, Attr)]) -> PyErr {
    Python::attach(|py| {
        let Some(ty) = cell.get(py) else {
            return CopaError::new_err(message);
        };
        let made = ty.bind(py).call1((message.clone(),)).and_then(|inst| {
            for (k, v) in attrs {
                match v {
                    Attr::Str(s) => inst.setattr(*k, s)?,
                    Attr::Float(f) => inst.setattr(*k, f)?,
                    Attr::Int(i) => inst.setattr(*k, i)?,
                    Attr::OptInt(i) => inst.setattr(*k, i)?,
                    Attr::Floats(v) => inst.setattr(*k, v.clone())?,
                }
            }
            Ok(inst)
        });
        match made {
            Ok(inst) => PyErr::from_value(inst),
            Err(e) => e,
        }
    })
}

/// An attribute value of an exception instance.
pub(crate) enum Attr {
    Str(String),
    Float(f64),
    Int(usize),
    OptInt(Option<usize>),
    Floats(Vec<f64>),
}

/// `copa.GeometryError`.
pub(crate) fn geometry_error(message: impl Into<String>) -> PyErr {
    raise(&GEOMETRY, message.into(), &[])
}

/// `copa.CaptureError`.
pub(crate) fn capture_error(message: impl Into<String>) -> PyErr {
    raise(&CAPTURE, message.into(), &[])
}

/// `copa.RobotError`.
pub(crate) fn robot_error(message: impl Into<String>) -> PyErr {
    raise(&ROBOT, message.into(), &[])
}

/// `copa.VlmError`.
pub(crate) fn vlm_error(message: impl Into<String>) -> PyErr {
    raise(&VLM, message.into(), &[])
}

/// `copa.ConstraintError` with the line of the problem.
pub(crate) fn constraint_error(e: &copa_constraints::Error) -> PyErr {
    use copa_constraints::Error as E;
    let line = match e {
        E::EmptyBlock { line, .. }
        | E::UnknownSentence { line, .. }
        | E::UnknownElement { line, .. }
        | E::WrongKind { line, .. }
        | E::StaticSubject { line, .. } => Some(*line).filter(|l| *l > 0),
        _ => None,
    };
    raise(&CONSTRAINT, e.to_string(), &[("line", Attr::OptInt(line))])
}

/// `copa.ConstraintError` with a message of our own.
pub(crate) fn constraint_message(message: impl Into<String>) -> PyErr {
    raise(&CONSTRAINT, message.into(), &[("line", Attr::OptInt(None))])
}

/// `copa.IkError` from a failed report.
pub(crate) fn ik_error(report: &copa_robot::IkReport) -> PyErr {
    raise(
        &IK,
        format!(
            "no IK solution within the tolerances after {} tries: {:.2} mm and {:.3} deg left",
            report.tries,
            report.position_error * 1e3,
            report.rotation_error.to_degrees()
        ),
        &[
            ("position_error", Attr::Float(report.position_error)),
            ("rotation_error", Attr::Float(report.rotation_error)),
            ("tries", Attr::Int(report.tries)),
            ("q", Attr::Floats(report.q.clone())),
        ],
    )
}

/// The kind of a pipeline failure: `provider`, `infeasible` or `bad-input`.
pub(crate) fn kind_of(e: &copa::PipelineError) -> &'static str {
    if e.is_provider() {
        "provider"
    } else if e.is_infeasible() {
        "infeasible"
    } else {
        "bad-input"
    }
}

/// `copa.PipelineError` carrying the stage and kind.
pub(crate) fn pipeline_error(e: &copa::PipelineError) -> PyErr {
    raise(
        &PIPELINE,
        e.to_string(),
        &[
            ("stage", Attr::Str(e.stage().name().to_owned())),
            ("kind", Attr::Str(kind_of(e).to_owned())),
        ],
    )
}

/// `copa.PipelineError` for a stage, with a message.
pub(crate) fn pipeline_message(
    stage: copa::Stage,
    kind: &str,
    message: impl Into<String>,
) -> PyErr {
    raise(
        &PIPELINE,
        format!("{stage}: {}", message.into()),
        &[
            ("stage", Attr::Str(stage.name().to_owned())),
            ("kind", Attr::Str(kind.to_owned())),
        ],
    )
}
