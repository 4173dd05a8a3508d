//! The two modules run one after the other on a view, and the result as a `plan.json`.

use copa_capture::plan::{self, Plan};
use copa_constraints::Gripper;
use copa_geom::part::PartElement;
use copa_vlm::{Blocking, Vlm};
use nalgebra::Isometry3;

use crate::error::PipelineError;
use crate::grasping::{GraspOutcome, GraspSettings, task_oriented_grasp};
use crate::motion::{After, MotionOutcome, MotionSettings, PoseSource, task_aware_motion_after};
use crate::trace::Trace;
use crate::view::View;

/// Settings of a whole run.
#[derive(Debug, Clone, Default)]
pub struct PipelineSettings {
    /// The grasping module.
    pub grasp: GraspSettings,
    /// The motion module (its grounding settings follow `grasp` unless changed).
    pub motion: MotionSettings,
}

impl PipelineSettings {
    /// Defaults with every random choice seeded by `seed`.
    #[must_use]
    pub fn seeded(seed: u64) -> Self {
        let grasp = GraspSettings::default().seeded(seed);
        PipelineSettings {
            motion: MotionSettings {
                grounding: grasp.clone(),
                ..MotionSettings::default()
            },
            grasp,
        }
    }

    /// The paper's ablations: without coarse-to-fine grounding, and where the post-grasp poses
    /// come from.
    #[must_use]
    pub fn with_ablation(mut self, coarse_to_fine: bool, source: PoseSource) -> Self {
        self.grasp.coarse_to_fine = coarse_to_fine;
        self.motion.grounding.coarse_to_fine = coarse_to_fine;
        self.motion.source = source;
        self
    }
}

/// A finished run: the grasp, the post-grasp poses and everything a person needs to see why.
#[derive(Debug, Clone)]
pub struct Run {
    /// The instruction.
    pub instruction: String,
    /// The grasp P0 (with pre-grasp and lift poses).
    pub grasp: GraspOutcome,
    /// P1..PN.
    pub motion: MotionOutcome,
    /// Images, VLM exchanges and timings.
    pub trace: Trace,
}

/// A failed run: what failed, and the trace up to the failure.
#[derive(Debug)]
pub struct Failure {
    /// The error (it names the stage).
    pub error: PipelineError,
    /// Images, exchanges and timings up to the failure.
    pub trace: Trace,
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.error.fmt(f)
    }
}

impl std::error::Error for Failure {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&self.error)
    }
}

/// Runs grasping on `grasp_view` (O0) and motion planning on `motion_view` (O1; pass the same view
/// for "O0 with the grasp applied").
///
/// # Errors
/// A boxed [`Failure`] holding the error of the first stage that failed and the trace so far.
pub fn run<V: Vlm>(
    vlm: &Blocking<V>,
    instruction: &str,
    grasp_view: &View,
    motion_view: &View,
    settings: &PipelineSettings,
) -> Result<Run, Box<Failure>> {
    run_after(vlm, instruction, grasp_view, motion_view, None, settings)
}

/// [`run`] with O1 said outright: `after` is [`After`] for `motion_view` (`None`: the grasp's
/// view means O0 with the grasp applied, another view was taken with the hand at the grasp).
///
/// # Errors
/// As [`run`].
pub fn run_after<V: Vlm>(
    vlm: &Blocking<V>,
    instruction: &str,
    grasp_view: &View,
    motion_view: &View,
    after: Option<&After>,
    settings: &PipelineSettings,
) -> Result<Run, Box<Failure>> {
    let mut trace = Trace::default();
    let grasp = match task_oriented_grasp(vlm, instruction, grasp_view, &settings.grasp, &mut trace)
    {
        Ok(g) => g,
        Err(error) => return Err(Box::new(Failure { error, trace })),
    };
    let after = match after {
        Some(a) => *a,
        None if std::ptr::eq(grasp_view, motion_view) => After::SameView,
        None => After::Observed {
            world_from_hand: grasp.grasp.world_from_hand,
        },
    };
    let motion = match task_aware_motion_after(
        vlm,
        instruction,
        motion_view,
        &grasp,
        &after,
        &settings.motion,
        &mut trace,
    ) {
        Ok(m) => m,
        Err(error) => return Err(Box::new(Failure { error, trace })),
    };
    Ok(Run {
        instruction: instruction.to_owned(),
        grasp,
        motion,
        trace,
    })
}

impl Run {
    /// The named hand poses in execution order: pre-grasp, grasp, lift, then P1..PN.
    #[must_use]
    pub fn poses(&self) -> Vec<(String, Isometry3<f64>, Gripper)> {
        let mut out = vec![
            ("pre-grasp".to_owned(), self.grasp.pre_grasp, Gripper::Open),
            (
                "grasp".to_owned(),
                self.grasp.grasp.world_from_hand,
                Gripper::Closed,
            ),
            ("lift".to_owned(), self.grasp.lift, Gripper::Closed),
        ];
        for (k, s) in self.motion.steps.iter().enumerate() {
            out.push((format!("P{}", k + 1), s.world_from_hand, s.gripper));
        }
        out
    }

    /// The run as a `plan.json` document; images are named as [`Trace::write_images`] writes
    /// them, relative to `images_dir` (relative to the plan file).
    #[must_use]
    pub fn plan(&self, world_frame: &str, images_dir: &str) -> Plan {
        let mut p = Plan::new(&self.instruction, world_frame);
        let to_grasp = |g: &copa_perception::grasp::Grasp| plan::Grasp {
            pose: plan::Pose::from_isometry(&g.world_from_hand),
            width: g.width,
            score: g.score,
        };
        p.grasp = Some(plan::GraspPlan {
            chosen: to_grasp(&self.grasp.grasp),
            object: Some(format!("object {}", self.grasp.object)),
            part: Some(self.grasp.part_name.clone()),
            candidates: self.grasp.candidates.iter().map(to_grasp).collect(),
        });
        p.poses = self
            .poses()
            .into_iter()
            .map(|(name, pose, _)| plan::PlanPose {
                name,
                pose: plan::Pose::from_isometry(&pose),
            })
            .collect();
        p.elements = self
            .motion
            .elements
            .iter()
            .map(|e| match &e.element {
                PartElement::Vector {
                    tail,
                    tip,
                    direction,
                    ..
                } => plan::Element {
                    name: e.label(),
                    kind: plan::ElementKind::Vector,
                    point: (*tail).into(),
                    direction: direction.into_inner().into(),
                    length: Some((tip - tail).norm()),
                },
                PartElement::Surface { centre, normal, .. } => plan::Element {
                    name: e.label(),
                    kind: plan::ElementKind::Surface,
                    point: (*centre).into(),
                    direction: normal.into_inner().into(),
                    length: None,
                },
            })
            .collect();
        let path = |file: &str| {
            if images_dir.is_empty() {
                file.to_owned()
            } else {
                format!("{images_dir}/{file}")
            }
        };
        p.vlm_exchanges = self
            .trace
            .exchanges
            .iter()
            .map(|x| plan::VlmExchange {
                stage: x.stage.name().to_owned(),
                model: x.model.clone(),
                prompt: x.prompt.clone(),
                images: x.images.iter().map(|f| path(f)).collect(),
                response: x.response.clone(),
                latency_s: Some(x.latency.as_secs_f64()),
            })
            .collect();
        p.images = self
            .trace
            .images
            .iter()
            .map(|im| plan::StageImage {
                stage: im.stage.name().to_owned(),
                path: path(&im.file),
            })
            .collect();
        p.timings = self
            .trace
            .stage_times()
            .into_iter()
            .map(|(s, d)| plan::Timing {
                stage: s.name().to_owned(),
                seconds: d.as_secs_f64(),
            })
            .collect();
        p
    }
}
