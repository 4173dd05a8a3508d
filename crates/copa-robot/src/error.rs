//! The error type of copa-robot: what was wrong with a robot description, and where.

use std::path::PathBuf;

/// Everything that can be wrong with the input of this crate.
///
/// Numerical outcomes (an IK that does not converge, a pose in collision) are not errors: they are
/// reported by [`crate::IkReport`] and [`crate::SelfCollisionReport`].
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RobotError {
    /// A file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The text is not well-formed XML.
    #[error("{source_name}:{line}:{column}: malformed XML: {message}")]
    Xml {
        /// The file (or a name given to the text).
        source_name: String,
        /// Line of the error, from 1.
        line: u32,
        /// Column of the error, from 1.
        column: u32,
        /// What the XML parser said.
        message: String,
    },
    /// The XML is well formed but is not a valid URDF (a missing attribute, a number that does not
    /// parse, an unknown element value).
    #[error("{source_name}: invalid URDF: {message}")]
    Urdf {
        /// The file (or a name given to the text).
        source_name: String,
        /// What the URDF reader said.
        message: String,
    },
    /// A value of an element is unusable (a zero joint axis, a lower limit above the upper one, a
    /// negative sphere radius, a non-finite number).
    #[error("{source_name}:{line}: {element} `{name}`: {message}")]
    BadValue {
        /// The file (or a name given to the text).
        source_name: String,
        /// Line of the element, from 1 (0 when unknown).
        line: u32,
        /// The kind of element (`joint`, `link`, ...).
        element: &'static str,
        /// The element's name.
        name: String,
        /// What is wrong with it.
        message: String,
    },
    /// Two links (or two joints) share a name.
    #[error("{source_name}:{line}: duplicate {element} name `{name}`")]
    Duplicate {
        /// The file (or a name given to the text).
        source_name: String,
        /// Line of the second definition, from 1 (0 when unknown).
        line: u32,
        /// `link` or `joint`.
        element: &'static str,
        /// The repeated name.
        name: String,
    },
    /// A joint names a link that the description does not define.
    #[error("{source_name}:{line}: joint `{joint}` refers to undefined link `{link}`")]
    MissingLink {
        /// The file (or a name given to the text).
        source_name: String,
        /// Line of the joint, from 1 (0 when unknown).
        line: u32,
        /// The joint.
        joint: String,
        /// The link it names.
        link: String,
    },
    /// The joints do not form a tree: a link has two parents, or a cycle of joints exists, or there
    /// is not exactly one root link.
    #[error("{source_name}: not a kinematic tree: {message}")]
    NotATree {
        /// The file (or a name given to the text).
        source_name: String,
        /// Which link or links break the tree.
        message: String,
    },
    /// A joint type this crate does not model (floating, planar, spherical).
    #[error("{source_name}:{line}: joint `{joint}` has unsupported type `{kind}`")]
    UnsupportedJoint {
        /// The file (or a name given to the text).
        source_name: String,
        /// Line of the joint, from 1 (0 when unknown).
        line: u32,
        /// The joint.
        joint: String,
        /// Its type as written.
        kind: String,
    },
    /// A mimic joint that follows a joint which does not exist, is fixed, is itself a mimic, or lies
    /// outside the chain being built.
    #[error("joint `{joint}` mimics `{target}`: {message}")]
    BadMimic {
        /// The mimic joint.
        joint: String,
        /// The joint it follows.
        target: String,
        /// Why it cannot be used.
        message: String,
    },
    /// A link name asked for by the caller is not in the robot.
    #[error("robot `{robot}` has no link `{link}`")]
    UnknownLink {
        /// The robot's name.
        robot: String,
        /// The missing link.
        link: String,
    },
    /// The tip link is not a descendant of the base link.
    #[error("link `{tip}` is not below link `{base}`: there is no serial chain from base to tip")]
    NotAChain {
        /// The chain's base link.
        base: String,
        /// The chain's tip link.
        tip: String,
    },
    /// A joint vector of the wrong length.
    #[error("expected {expected} joint values, got {got}")]
    WrongDof {
        /// The number of degrees of freedom.
        expected: usize,
        /// The length supplied.
        got: usize,
    },
    /// A mesh file could not be parsed or is empty.
    #[error("{path}: bad mesh: {message}")]
    Mesh {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A mesh named in the URDF could not be found.
    #[error("link `{link}`: mesh `{filename}` not found (looked in: {searched})")]
    MeshNotFound {
        /// The link whose collision element names the mesh.
        link: String,
        /// The file name as written in the URDF.
        filename: String,
        /// The folders that were searched, comma separated.
        searched: String,
    },
    /// The SRDF is not usable (a missing attribute, a link that the URDF does not define).
    #[error("{source_name}:{line}: invalid SRDF: {message}")]
    Srdf {
        /// The file (or a name given to the text).
        source_name: String,
        /// Line of the element, from 1 (0 when unknown).
        line: u32,
        /// What is wrong.
        message: String,
    },
    /// A collision-spheres file is malformed or does not fit the robot.
    #[error("{source_name}: invalid collision spheres: {message}")]
    Spheres {
        /// The file (or a name given to the text).
        source_name: String,
        /// What is wrong.
        message: String,
    },
    /// An IK call did not reach its tolerances (raised by [`crate::IkReport::solution`]).
    #[error(
        "IK failed after {tries} tries ({iterations} iterations): position error {position_error:.3e} m, rotation error {rotation_error:.3e} rad"
    )]
    IkFailed {
        /// Tries made.
        tries: usize,
        /// Iterations over all tries.
        iterations: usize,
        /// Remaining position error of the best try (metres).
        position_error: f64,
        /// Remaining rotation error of the best try (radians).
        rotation_error: f64,
    },
    /// Settings that cannot work (a negative tolerance, zero iterations).
    #[error("invalid setting `{name}` = {value}: {message}")]
    BadSetting {
        /// The setting.
        name: &'static str,
        /// Its value, printed.
        value: String,
        /// What would be acceptable.
        message: String,
    },
}

/// The result type of copa-robot.
pub type Result<T> = std::result::Result<T, RobotError>;
