//! The error type of copa-plan: what was wrong with the input, and where.

use std::path::PathBuf;

/// Everything that can be wrong with the input of this crate.
///
/// Planning outcomes (a start in collision, a timeout) are not errors: they are the
/// [`crate::PlanStatus`] of a [`crate::PlanReport`].
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlanError {
    /// A file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The text is not YAML of the expected shape (a syntax error, a wrong type, a missing field).
    #[error("{source_name}:{line}:{column}: {message}")]
    Yaml {
        /// The file (or a name given to the text).
        source_name: String,
        /// Line of the error, from 1 (0 when the parser gave none).
        line: usize,
        /// Column of the error, from 1 (0 when the parser gave none).
        column: usize,
        /// What the parser said.
        message: String,
    },
    /// A field holds a value that cannot be used (an unknown primitive type, a negative size, a
    /// non-finite number, mismatched list lengths).
    #[error("{source_name}: {field}: {message}")]
    BadField {
        /// The file (or a name given to the text).
        source_name: String,
        /// The field, as a path (`world.collision_objects[2].primitives[0].dimensions`).
        field: String,
        /// What is wrong with it.
        message: String,
    },
    /// A shape given to the world or attached to the robot is unusable (non-finite or negative
    /// sizes, an empty or broken mesh).
    #[error("object {object}: {message}")]
    BadShape {
        /// The object's id.
        object: String,
        /// What is wrong.
        message: String,
    },
    /// A named link or joint does not exist on the robot (or not on the planned chain).
    #[error("unknown {kind} {name:?}")]
    Unknown {
        /// `link` or `joint`.
        kind: &'static str,
        /// The name given.
        name: String,
    },
    /// A joint value the request needs is missing.
    #[error("{source_name}: {what} has no value for joint {joint:?}")]
    MissingJoint {
        /// The file (or a name given to the text).
        source_name: String,
        /// `start_state` or `goal_constraints[N]`.
        what: String,
        /// The joint.
        joint: String,
    },
    /// A configuration has the wrong number of values.
    #[error("expected {expected} joint values, got {got}")]
    WrongDof {
        /// The chain's degrees of freedom.
        expected: usize,
        /// The length given.
        got: usize,
    },
    /// Planner or parameterisation settings that cannot be used.
    #[error("invalid setting {name}: {message}")]
    BadSetting {
        /// The setting.
        name: &'static str,
        /// Why it is refused.
        message: String,
    },
    /// A path or trajectory failed the final validation; it is never returned.
    #[error("trajectory failed validation at segment {segment} (fraction {fraction:.3}): {detail}")]
    InvalidTrajectory {
        /// The segment (between waypoint `segment` and `segment + 1`).
        segment: usize,
        /// Where along the segment, from 0 to 1.
        fraction: f64,
        /// What was wrong there (links and objects in contact, a joint outside its limits).
        detail: String,
    },
    /// The robot model could not be built.
    #[error(transparent)]
    Robot(#[from] copa_robot::RobotError),
}

/// Result with a [`PlanError`].
pub type Result<T> = std::result::Result<T, PlanError>;
