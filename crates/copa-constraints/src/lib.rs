//! CoPa's spatial constraints between object parts, and the solver that turns them into the
//! first post-grasp pose.
//!
//! The VLM describes what the task needs as sentences about part elements ("Vector 1 and Vector 3
//! are on the same line, with the opposite direction."), then lists subsequent actions ("Move
//! down 6 cm."). This crate reads those sentences (the reference text form, [`parse_text`], or a
//! JSON form with a published schema, [`parse_json`] and [`schema`]), binds them to the modelled
//! elements ([`Problem::new`]), and finds the rigid motion `T` of the grasped object that
//! satisfies them ([`Solver::solve`], hand-written Levenberg-Marquardt on SE(3); or
//! [`Solver::solve_bounded`], sequential QPs on Clarabel for inequalities). The hand follows the
//! object rigidly: `P1 = T * P0`. [`pose_sequence`] turns the actions into P2..PN.
//!
//! ## Conventions
//! - World frame = robot base frame, z up; SI units inside (metres, radians). Centimetres and
//!   degrees exist only in the VLM-facing text and JSON forms and are converted when parsed.
//! - `T` is a world-frame motion applied to the grasped object's elements:
//!   `T(p) = R p + t`, `T(V) = R V`; the target hand pose is `T * world_from_hand`.
//! - SE(3) tangent vectors are `(omega, v)` and perturbations are on the left,
//!   `T <- exp(delta) * T` (see `copa_geom::lie`); every Jacobian here is with respect to that
//!   `delta`.
//! - The first element of every constraint is on the grasped object and moves with `T`; every
//!   other element is static, read at its current position.
//! - A vector's point is its tip (the end farther from the robot); a surface's is its centre.
//! - The table defaults to the paper's: point (0.5, 0, 0.07), normal (0, 0, 1).
//! - Losses: the paper's loss of a constraint is a sum of Euclidean norms of residual vectors
//!   (Table III); the solvers minimise the squares of those same vectors, and the report gives
//!   the paper's total and each constraint's residual in metres or radians.
//!
//! ## Example
//! ```
//! use copa_constraints::{Element, Elements, LmSettings, Owner, Problem, Solver, parse_text};
//!
//! let elements = Elements::new(vec![
//!     // the hammer's handle, grasped, lying flat along x
//!     Element::vector("1", [0.3, 0.0, 0.1], [0.5, 0.0, 0.1])?.owned_by(Owner::Grasped),
//!     // a nail standing on the table
//!     Element::vector("2", [0.6, 0.2, 0.07], [0.6, 0.2, 0.12])?.owned_by(Owner::Scene),
//! ])?;
//! let set = parse_text(
//!     "Analysis: the handle must point at the nail.\n\
//!      <Start Constraint>\n\
//!      1. Vector 1 and Vector 2 are on the same line, with the opposite direction.\n\
//!      2. Point 1 is 10 cm above the table surface.\n\
//!      <End Constraint>\n\
//!      <Start Subsequent Actions>\n\
//!      1. Move down 6 cm.\n\
//!      <End Subsequent Actions>",
//! )?;
//! let problem = Problem::new(&set, &elements)?;
//! let report = Solver::new(LmSettings::default())?.solve(&problem);
//! assert!(report.converged());
//! assert!(report.loss < 1e-6);
//! // the handle's tip is now 10 cm above the table (z = 0.17)
//! let tip = report.transform * nalgebra::Point3::new(0.5, 0.0, 0.1);
//! assert!((tip.z - 0.17).abs() < 1e-6);
//! # Ok::<(), copa_constraints::Error>(())
//! ```
#![warn(missing_docs)]

pub mod action;
pub mod bounded;
pub mod constraint;
pub mod element;
pub mod error;
pub mod json;
pub mod problem;
pub mod solver;
pub mod text;

pub use action::{Action, Direction, Gripper, PoseStep, RuleTask, apply_action, pose_sequence};
pub use constraint::{
    Constraint, ConstraintKind, ConstraintSet, ElementRef, Pointing, RefKind, Source,
};
pub use element::{Element, Elements, Owner, Shape, Table};
pub use error::{Error, ParseError};
pub use json::{parse_json, schema, to_json};
pub use problem::{Problem, Term, WeightedTerm};
pub use solver::{ConstraintResidual, LmSettings, SolveReport, SolveStatus, Solver};
pub use text::{parse_poses, parse_text};
