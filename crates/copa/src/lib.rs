//! # copa: the CoPa pipeline
//!
//! From a language instruction and an RGB-D view to a task-oriented grasp and the post-grasp hand
//! poses, as in CoPa (Huang et al., "CoPa: General Robotic Manipulation through Spatial
//! Constraints of Parts with Foundation Models"):
//!
//! - [`grasping`]: `P0 = f(instruction, O0)`. Object-level Set-of-Mark image, the VLM picks the
//!   object; part-level marks on a crop, the VLM picks the part; antipodal grasps on the object
//!   filtered by the part (dilated and retried while fewer than five survive); the best is P0,
//!   with a pre-grasp pose backed off along the approach and a lift pose.
//! - [`motion`]: `{P1..PN} = g(instruction, O1)`. Coarse-to-fine grounding of the task-relevant
//!   parts, each modelled as a vector or a surface; the annotated image goes to the VLM, which
//!   writes spatial constraints and subsequent actions; the SE(3) solver finds the motion of the
//!   grasped object, which the hand follows rigidly (`P1 = T * P0`); the actions give P2..PN.
//! - [`hold`]: where the grasped object really sits in the hand, measured on a view taken after
//!   the grasp (the O0 points registered to it), to correct the motion for a grasp that was not
//!   rigid ([`MotionOutcome::held_moved`]).
//! - [`execute`]: IK for every pose and RRT-Connect between them (the grasped object attached
//!   after the grasp) on a collision world made from the view, joined into one trajectory.
//! - [`run`](mod@run): both modules in sequence, the paper's ablations (without coarse-to-fine grounding,
//!   without constraints, without the foundation model), and the result as `plan.json`.
//!
//! Every image drawn and every exchange with the model is kept in a [`Trace`], so a person can
//! see why a choice was made; failures name the [`Stage`] that failed and keep the trace so far.
//!
//! ## Conventions
//! World frame = robot base frame, z up; SI units (metres, radians, seconds). Hand frame: origin
//! at the TCP between the fingertips, z = approach, y = closing. Randomness is seeded through the
//! settings ([`PipelineSettings::seeded`]): the same view, answers and seed give the same plan.
#![warn(missing_docs)]

pub mod arm_scene;
pub mod closed_loop;
pub mod draw;
mod error;
pub mod execute;
pub mod grasping;
pub mod grounding;
pub mod hold;
pub mod motion;
pub mod oracle;
pub mod run;
pub mod trace;
mod view;

pub use error::{PipelineError, Stage};
pub use execute::{Execution, ExecutionSettings, plan_execution};
pub use grasping::{GraspOutcome, GraspSettings, task_oriented_grasp};
pub use motion::{
    After, MotionOutcome, MotionSettings, PoseSource, TaskElement, task_aware_motion,
    task_aware_motion_after,
};
pub use run::{Failure, PipelineSettings, Run, run, run_after};
pub use trace::Trace;
pub use view::View;
