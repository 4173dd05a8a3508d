//! The pipeline's error type: every failure names the stage it happened in.

use thiserror::Error;

/// The stages of the pipeline, as named in errors, timings and plan files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Stage {
    /// Reading the capture and building the point cloud.
    Observe,
    /// Object-level segmentation and the object question (grasping).
    GraspObject,
    /// Part-level segmentation and the part question (grasping).
    GraspPart,
    /// Grasp proposals filtered by the chosen part.
    GraspProposal,
    /// Grounding of the task-relevant objects and parts (motion planning).
    TaskParts,
    /// Part modelling (vectors and surfaces).
    Modelling,
    /// The constraint question and its parsing.
    Constraints,
    /// The SE(3) solve and the follow-up actions.
    Solve,
    /// Inverse kinematics of the target poses.
    Ik,
    /// Motion planning between the poses.
    Planning,
    /// Writing the outputs.
    Output,
}

impl Stage {
    /// The stage's name in files and messages.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Stage::Observe => "observe",
            Stage::GraspObject => "grasp-object",
            Stage::GraspPart => "grasp-part",
            Stage::GraspProposal => "grasp-proposal",
            Stage::TaskParts => "task-parts",
            Stage::Modelling => "modelling",
            Stage::Constraints => "constraints",
            Stage::Solve => "solve",
            Stage::Ik => "ik",
            Stage::Planning => "planning",
            Stage::Output => "output",
        }
    }
}

impl std::fmt::Display for Stage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What went wrong, and in which stage.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum PipelineError {
    /// Unusable input (capture, settings, instruction) for a stage.
    #[error("{stage}: {message}")]
    Input {
        /// The stage.
        stage: Stage,
        /// What is wrong, naming the file, field or value.
        message: String,
    },
    /// The vision-language model failed or gave no usable answer.
    #[error("{stage}: vision-language model: {source}")]
    Vlm {
        /// The stage.
        stage: Stage,
        /// The client's error.
        #[source]
        source: copa_vlm::VlmError,
    },
    /// Segmentation found nothing to ask about.
    #[error("{stage}: no {what} found in the view{detail}")]
    NothingFound {
        /// The stage.
        stage: Stage,
        /// Objects or parts.
        what: &'static str,
        /// More detail (starts with a separator when not empty).
        detail: String,
    },
    /// No grasp survived the part filter.
    #[error(
        "grasp-proposal: no grasp on part '{part}' of object {object}: {proposed} proposed on the object, none inside the part after {dilations} dilations"
    )]
    NoGrasp {
        /// The chosen object's mark.
        object: usize,
        /// The chosen part's name.
        part: String,
        /// Grasps proposed on the whole object.
        proposed: usize,
        /// Dilations of the part mask tried.
        dilations: usize,
    },
    /// The constraints cannot be satisfied.
    #[error("solve: the constraints are not satisfied (loss {loss:.4}; {residuals})")]
    Unsatisfiable {
        /// The paper's loss at the best transform found.
        loss: f64,
        /// Each constraint's residual, in words.
        residuals: String,
    },
    /// A target pose cannot be reached.
    #[error("ik: pose '{pose}' is unreachable ({detail})")]
    Unreachable {
        /// The pose's name.
        pose: String,
        /// The remaining error and tries.
        detail: String,
    },
    /// The planner found no path.
    #[error("planning: no path to '{pose}' ({detail})")]
    NoPath {
        /// The pose's name.
        pose: String,
        /// Planner statistics.
        detail: String,
    },
    /// Another component failed.
    #[error("{stage}: {message}")]
    Component {
        /// The stage.
        stage: Stage,
        /// The component's error, as text.
        message: String,
    },
}

impl PipelineError {
    /// The stage the error happened in.
    #[must_use]
    pub fn stage(&self) -> Stage {
        match self {
            PipelineError::Input { stage, .. }
            | PipelineError::Vlm { stage, .. }
            | PipelineError::NothingFound { stage, .. }
            | PipelineError::Component { stage, .. } => *stage,
            PipelineError::NoGrasp { .. } => Stage::GraspProposal,
            PipelineError::Unsatisfiable { .. } => Stage::Solve,
            PipelineError::Unreachable { .. } => Stage::Ik,
            PipelineError::NoPath { .. } => Stage::Planning,
        }
    }

    /// Whether the failure is the vision-language provider's (network, refusal, bad answers).
    #[must_use]
    pub fn is_provider(&self) -> bool {
        matches!(self, PipelineError::Vlm { .. })
    }

    /// Whether the failure means the task has no feasible plan (as opposed to bad input or a
    /// provider failure).
    #[must_use]
    pub fn is_infeasible(&self) -> bool {
        matches!(
            self,
            PipelineError::NothingFound { .. }
                | PipelineError::NoGrasp { .. }
                | PipelineError::Unsatisfiable { .. }
                | PipelineError::Unreachable { .. }
                | PipelineError::NoPath { .. }
        )
    }

    pub(crate) fn component(stage: Stage, e: impl std::fmt::Display) -> Self {
        PipelineError::Component {
            stage,
            message: e.to_string(),
        }
    }
}
