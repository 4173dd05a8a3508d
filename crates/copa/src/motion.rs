//! Task-aware motion planning, `{P1..PN} = g(instruction, O1)`: the VLM grounds every
//! task-relevant part (objects first, then parts on crops), the parts are modelled as vectors or
//! surfaces (a vector of the grasped object held near one end points away from it, so that its
//! point is the free end), the model writes spatial constraints and subsequent actions on the annotated image,
//! and the SE(3) solver finds the motion `T` of the grasped object; the hand follows it rigidly
//! (`P1 = T * P0`) and the actions give P2..PN.
//!
//! O1 is either O0 with the grasp applied (the objects are read where O0 saw them and the hand is
//! at P0, holding the grasped object), or a view taken after the grasp ([`After::Observed`]:
//! the robot's pixels left out, the held object found next to the hand, every element read where
//! that view sees it, and the hand's motion taken from where it was then).

use std::time::Instant;

use copa_constraints::{
    ConstraintSet, Element, Elements, LmSettings, Owner, PoseStep, Problem, RuleTask, SolveReport,
    Solver, pose_sequence,
};
use copa_geom::part::{PartElement, PartSettings as ModelSettings, PartView, model_part_with};
use copa_perception::som::draw_part_elements;
use copa_vlm::answers::extract_json;
use copa_vlm::{AnswerParser, Blocking, Vlm, prompts};
use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion};
use serde_json::Value;

use crate::error::{PipelineError, Stage};
use crate::grasping::{GraspOutcome, GraspSettings, count, missing_mark};
use crate::grounding::{ObjectMarks, object_marks, part_marks};
use crate::trace::{Trace, ask, png_image};
use crate::view::View;

/// Where the post-grasp poses come from (the paper's Table I and Table V ablations).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PoseSource {
    /// The VLM writes spatial constraints and actions; the solver turns them into poses (CoPa).
    #[default]
    Constraints,
    /// The VLM writes the end-effector pose directly ("without constraints").
    Direct,
    /// No foundation model for the post-grasp poses: rules keyed on the instruction's verb.
    Rules,
}

/// Settings of the motion module.
#[derive(Debug, Clone)]
pub struct MotionSettings {
    /// Segmentation, marks and coarse-to-fine switch (shared with grasping).
    pub grounding: GraspSettings,
    /// Part modelling.
    pub modelling: ModelSettings,
    /// The SE(3) solver.
    pub solver: LmSettings,
    /// Where the poses come from.
    pub source: PoseSource,
    /// The largest paper loss accepted as satisfied (metres and radians summed, as in the paper).
    pub max_loss: f64,
}

impl Default for MotionSettings {
    fn default() -> Self {
        MotionSettings {
            grounding: GraspSettings::default(),
            modelling: ModelSettings::default(),
            solver: LmSettings::default(),
            source: PoseSource::Constraints,
            max_loss: 1e-3,
        }
    }
}

/// A modelled task-relevant part.
#[derive(Debug, Clone)]
pub struct TaskElement {
    /// The id the VLM sees (`1`, `2`, ...): "Vector 1", "Surface 2".
    pub id: String,
    /// The object's mark number on the task-object image.
    pub object: usize,
    /// The part's mark number on that object's crop.
    pub part: usize,
    /// Whether the part belongs to the grasped object.
    pub grasped: bool,
    /// The element in the world frame.
    pub element: PartElement,
}

impl TaskElement {
    /// "Vector 1" or "Surface 1".
    #[must_use]
    pub fn label(&self) -> String {
        match self.element {
            PartElement::Vector { .. } => format!("Vector {}", self.id),
            PartElement::Surface { .. } => format!("Surface {}", self.id),
        }
    }
}

/// The post-grasp poses and how they were found.
#[derive(Debug, Clone)]
pub struct MotionOutcome {
    /// The modelled parts.
    pub elements: Vec<TaskElement>,
    /// The constraints and actions the model wrote (constraint mode).
    pub constraints: Option<ConstraintSet>,
    /// The solver's report (constraint mode).
    pub solve: Option<SolveReport>,
    /// P1..PN with the gripper state after each.
    pub steps: Vec<PoseStep>,
    /// Other P1..PN sequences that meet the constraints as well as `steps`: the solved motion
    /// turned about the vertical through the held part's point (the freedom that constraints such
    /// as heights, distances and "parallel to the table" leave), nearest turn first. Execution
    /// planning tries them in order when `steps` cannot be reached.
    pub alternatives: Vec<Vec<PoseStep>>,
}

impl MotionOutcome {
    /// The same motion for an object that sits `in_hand` away from where the grasp put it:
    /// `in_hand` maps the held object's assumed pose in the hand frame to its measured one
    /// (`hand_from_object_measured = in_hand * hand_from_object_assumed`, see
    /// [`crate::hold::measure_hold`]). P1 (of the steps and of each alternative) is moved so
    /// that the object, held as it is, reaches the pose the solve found for it; the follow-up
    /// actions are then applied again to the hand as it now holds the object, since they are
    /// motions of the hand: a tilt turns about the horizontal axis across the hand's closing line
    /// as it is (an object squared up between the fingers tips along its own side, not along
    /// the line the grasp closed on), a turn is about the hand's approach as it is. Moves along
    /// world axes come out as the same poses moved.
    #[must_use]
    pub fn held_moved(&self, in_hand: &Isometry3<f64>) -> MotionOutcome {
        self.hands_moved(&in_hand.inverse())
    }

    /// P1 of the steps and of each alternative post-multiplied by `change`, a motion of the hand
    /// frame, and the follow-up actions applied again from it; a sequence that was not built
    /// from the actions (no constraint set) has every pose post-multiplied.
    pub(crate) fn hands_moved(&self, change: &Isometry3<f64>) -> MotionOutcome {
        let mut out = self.clone();
        let actions = self
            .constraints
            .as_ref()
            .map_or(&[][..], |c| c.actions.as_slice());
        for steps in std::iter::once(&mut out.steps).chain(out.alternatives.iter_mut()) {
            match steps.first() {
                Some(first) if steps.len() == actions.len() + 1 => {
                    *steps = pose_sequence(&(first.world_from_hand * change), actions);
                }
                _ => {
                    for step in steps.iter_mut() {
                        step.world_from_hand *= change;
                    }
                }
            }
        }
        out
    }
}

/// Turns about the vertical tried for [`MotionOutcome::alternatives`]: every 15 degrees.
const TURN_STEP_DEG: f64 = 15.0;

/// The solved motion turned about the vertical through `pivot` by each multiple of
/// [`TURN_STEP_DEG`], nearest first, kept when the paper's loss stays within `max_loss`.
fn turned_alternatives(
    problem: &Problem,
    transform: &Isometry3<f64>,
    hand: &Isometry3<f64>,
    pivot: &Point3<f64>,
    actions: &[copa_constraints::Action],
    max_loss: f64,
) -> Vec<Vec<PoseStep>> {
    let n = (180.0 / TURN_STEP_DEG).round() as i32;
    let mut out = Vec::new();
    for k in 1..=n {
        for sign in [1.0, -1.0] {
            if k == n && sign < 0.0 {
                continue; // +180 and -180 are the same turn
            }
            let angle = sign * f64::from(k) * TURN_STEP_DEG.to_radians();
            let turn = Translation3::from(pivot.coords)
                * UnitQuaternion::from_axis_angle(&nalgebra::Vector3::z_axis(), angle)
                * Translation3::from(-pivot.coords);
            let t = turn * transform;
            if problem.paper_loss(&t) <= max_loss {
                out.push(pose_sequence(&(t * hand), actions));
            }
        }
    }
    out
}

/// The point of the first held element a position constraint places (inside a box, above the
/// table, along a vector, at a distance, on a plane).
fn placed_point(set: &ConstraintSet, elements: &[TaskElement]) -> Option<Point3<f64>> {
    use copa_constraints::ConstraintKind as K;
    set.constraints.iter().find_map(|c| {
        let a = match &c.kind {
            K::AlongVector { a, .. }
            | K::AboveTable { a, .. }
            | K::AtLeastAboveTable { a, .. }
            | K::PointInBox { a, .. }
            | K::PointDistance { a, .. }
            | K::PointOnPlane { a, .. } => a,
            _ => return None,
        };
        elements
            .iter()
            .find(|e| e.grasped && e.id == a.id)
            .map(|e| e.element.point())
    })
}

/// Runs the motion module (see the [module docs](self)).
///
/// # Errors
/// [`PipelineError::NothingFound`] when no task-relevant part can be modelled,
/// [`PipelineError::Vlm`] when the model fails or answers unusably twice,
/// [`PipelineError::Unsatisfiable`] when the solver cannot meet the constraints,
/// [`PipelineError::Input`] when the rule-based mode does not know the instruction.
pub fn task_aware_motion<V: Vlm>(
    vlm: &Blocking<V>,
    instruction: &str,
    view: &View,
    grasp: &GraspOutcome,
    same_view: bool,
    settings: &MotionSettings,
    trace: &mut Trace,
) -> Result<MotionOutcome, PipelineError> {
    let after = if same_view {
        After::SameView
    } else {
        After::Observed {
            world_from_hand: grasp.grasp.world_from_hand,
        }
    };
    task_aware_motion_after(vlm, instruction, view, grasp, &after, settings, trace)
}

/// What O1 is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum After {
    /// O0 with the grasp applied: the grasp's own view, the hand at P0.
    SameView,
    /// A view taken after the grasp with the hand at `world_from_hand` (TCP), holding the
    /// object: after the lift, say. Pass the view with the robot's pixels left out
    /// ([`View::ignoring`]) so the arm is not taken for an object; the held object is the one
    /// with the most points near the hand.
    Observed {
        /// The hand (TCP) pose when the view was taken.
        world_from_hand: Isometry3<f64>,
    },
}

/// How far beyond the box around a part's own points the other cameras' points may lie and
/// still be the part's (its far side), metres.
const FUSION_MARGIN: f64 = 0.015;

/// Distance from the hand (TCP) within which points count toward the held object in a view
/// taken after the grasp, metres.
const HELD_RADIUS: f64 = 0.04;

/// O1 as the motion module uses it: the objects, which one is held, and where the hand is.
struct Observed<'a> {
    objects: std::borrow::Cow<'a, ObjectMarks>,
    same_view: bool,
    hand: Isometry3<f64>,
    held_mark: Option<usize>,
    held_mask: copa_geom::mask::Mask,
}

fn observe<'a>(
    view: &View,
    grasp: &'a GraspOutcome,
    after: &After,
    settings: &MotionSettings,
) -> Result<Observed<'a>, PipelineError> {
    let g = &settings.grounding;
    let overlap = |objects: &ObjectMarks| {
        objects
            .marks
            .iter()
            .max_by_key(|m| m.mask.and(&grasp.object_mask).count())
            .map(|m| m.number)
    };
    match after {
        After::SameView => Ok(Observed {
            held_mark: overlap(&grasp.objects),
            objects: std::borrow::Cow::Borrowed(&grasp.objects),
            same_view: true,
            hand: grasp.grasp.world_from_hand,
            held_mask: grasp.object_mask.clone(),
        }),
        After::Observed { world_from_hand } => {
            let objects = object_marks(view, &g.objects, &g.grounding, &g.som, Stage::TaskParts)?;
            let tcp = Point3::from(world_from_hand.translation.vector);
            let pts = view.cloud.points();
            let near = |m: &crate::grounding::ObjectMarks| {
                m.marks
                    .iter()
                    .map(|mark| {
                        let n = mark
                            .mask
                            .data()
                            .iter()
                            .zip(pts)
                            .filter(|&(&on, p)| on && (p - tcp).norm() <= HELD_RADIUS)
                            .count();
                        (mark.number, n)
                    })
                    .filter(|&(_, n)| n > 0)
                    .max_by_key(|&(k, n)| (n, std::cmp::Reverse(k)))
                    .map(|(k, _)| k)
            };
            let held_mark = near(&objects).or_else(|| overlap(&objects));
            let held_mask = held_mark
                .and_then(|k| objects.get(k))
                .map_or_else(|| grasp.object_mask.clone(), |m| m.mask.clone());
            Ok(Observed {
                objects: std::borrow::Cow::Owned(objects),
                same_view: false,
                hand: *world_from_hand,
                held_mark,
                held_mask,
            })
        }
    }
}

/// Runs the motion module on O1 as `after` says (see the [module docs](self)).
///
/// # Errors
/// As [`task_aware_motion`].
pub fn task_aware_motion_after<V: Vlm>(
    vlm: &Blocking<V>,
    instruction: &str,
    view: &View,
    grasp: &GraspOutcome,
    after: &After,
    settings: &MotionSettings,
    trace: &mut Trace,
) -> Result<MotionOutcome, PipelineError> {
    let t = Instant::now();
    let o1 = observe(view, grasp, after, settings)?;
    trace.time(Stage::TaskParts, t);
    let hand = o1.hand;
    if settings.source == PoseSource::Rules {
        return rule_poses(instruction, view, &o1, trace);
    }
    let elements = ground_task_elements(vlm, instruction, view, grasp, &o1, settings, trace)?;

    let t = Instant::now();
    let annotated = draw_part_elements(
        &view.rgb,
        &elements
            .iter()
            .map(|e| (e.id.clone(), e.element))
            .collect::<Vec<_>>(),
        &view.camera,
        &view.world_from_camera,
    );
    let file = "constraints_elements.png".to_owned();
    let image = png_image(&annotated)?;
    trace.image(Stage::Constraints, file.clone(), annotated);
    let grasped = format!("object {} (held at part {})", grasp.object, grasp.part);

    if settings.source == PoseSource::Direct {
        let scene = describe_cm(&elements);
        let q = prompts::direct_pose(instruction, &grasped, &scene, &image).map_err(|source| {
            PipelineError::Vlm {
                stage: Stage::Constraints,
                source,
            }
        })?;
        let answer = ask(vlm, trace, Stage::Constraints, &q, &[file])?;
        let [rx, ry, rz] = answer.rotation_rad;
        let rotation = Rotation3::from_axis_angle(&nalgebra::Vector3::z_axis(), rz)
            * Rotation3::from_axis_angle(&nalgebra::Vector3::y_axis(), ry)
            * Rotation3::from_axis_angle(&nalgebra::Vector3::x_axis(), rx);
        let [x, y, z] = answer.translation_m;
        let pose = Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_rotation_matrix(&rotation),
        );
        trace.time(Stage::Constraints, t);
        return Ok(MotionOutcome {
            elements,
            constraints: None,
            solve: None,
            steps: pose_sequence(&pose, &[]),
            alternatives: Vec::new(),
        });
    }

    let mut problem_elements = Vec::with_capacity(elements.len());
    for e in &elements {
        let owner = if e.grasped {
            Owner::Grasped
        } else {
            Owner::Scene
        };
        let el = match &e.element {
            PartElement::Vector { tail, tip, .. } => {
                Element::vector(&e.id, (*tail).into(), (*tip).into())
            }
            PartElement::Surface { centre, normal, .. } => {
                Element::surface(&e.id, (*centre).into(), normal.into_inner().into())
            }
        }
        .map_err(|err| PipelineError::component(Stage::Modelling, err))?;
        problem_elements.push(el.owned_by(owner));
    }
    let mut set_elements = Elements::new(problem_elements)
        .map_err(|err| PipelineError::component(Stage::Modelling, err))?
        .with_hand(hand);
    if let Some(table) = &grasp.table {
        let up = grasp.up();
        // The point of the table plane under the grasp.
        let c = grasp.grasp.centre();
        let on_table = c - table.plane.normal.into_inner() * table.plane.signed_distance(&c);
        set_elements = set_elements
            .with_table(on_table.into(), up.into())
            .map_err(|err| PipelineError::component(Stage::Modelling, err))?;
    }
    let list = describe(&elements);
    let parser = ConstraintParser {
        elements: set_elements.clone(),
    };
    let q =
        prompts::constraints(instruction, &grasped, &list, &image, parser).map_err(|source| {
            PipelineError::Vlm {
                stage: Stage::Constraints,
                source,
            }
        })?;
    let set = ask(vlm, trace, Stage::Constraints, &q, &[file])?;
    trace.time(Stage::Constraints, t);

    let t = Instant::now();
    let problem = Problem::new(&set, &set_elements)
        .map_err(|err| PipelineError::component(Stage::Solve, err))?;
    let solver =
        Solver::new(settings.solver).map_err(|err| PipelineError::component(Stage::Solve, err))?;
    let report = solver.solve(&problem);
    // The paper's loss decides: an iteration cap hit at a negligible loss is still a solution.
    let numerical = matches!(
        report.status,
        copa_constraints::SolveStatus::NumericalError { .. }
    );
    if numerical || !report.loss.is_finite() || report.loss > settings.max_loss {
        let residuals = report
            .residuals
            .iter()
            .map(|r| {
                let mut s = format!("constraint {}: loss {:.4}", r.index + 1, r.loss);
                if let Some(p) = r.position_m {
                    s.push_str(&format!(", {:.1} mm", p * 1e3));
                }
                if let Some(a) = r.angle_rad {
                    s.push_str(&format!(", {:.1} deg", a.to_degrees()));
                }
                s
            })
            .collect::<Vec<_>>()
            .join("; ");
        return Err(PipelineError::Unsatisfiable {
            loss: report.loss,
            residuals,
        });
    }
    let steps = pose_sequence(&report.world_from_hand, &set.actions);
    // The held point the constraints place (else the held part's point) where the solve puts
    // it: turning about the vertical through it keeps it where it was placed.
    let pivot = report.transform
        * placed_point(&set, &elements)
            .or_else(|| {
                elements
                    .iter()
                    .find(|e| e.grasped)
                    .map(|e| e.element.point())
            })
            .unwrap_or_else(|| grasp.grasp.centre());
    let alternatives = turned_alternatives(
        &problem,
        &report.transform,
        &hand,
        &pivot,
        &set.actions,
        settings.max_loss,
    );
    trace.time(Stage::Solve, t);
    Ok(MotionOutcome {
        elements,
        constraints: Some(set),
        solve: Some(report),
        steps,
        alternatives,
    })
}

/// Grounds the task-relevant objects and their parts and models each part.
fn ground_task_elements<V: Vlm>(
    vlm: &Blocking<V>,
    instruction: &str,
    view: &View,
    grasp: &GraspOutcome,
    o1: &Observed<'_>,
    settings: &MotionSettings,
    trace: &mut Trace,
) -> Result<Vec<TaskElement>, PipelineError> {
    let t = Instant::now();
    let g = &settings.grounding;
    let objects: &ObjectMarks = &o1.objects;
    let same_view = o1.same_view;
    let grasped_mark = o1.held_mark;
    let grasped_desc = format!("object {}", grasped_mark.unwrap_or(grasp.object));
    let mut chosen: Vec<(usize, Vec<usize>, crate::grounding::PartMarks)> = Vec::new();
    if g.coarse_to_fine {
        let file = "task_objects.png".to_owned();
        let image = png_image(&objects.image)?;
        trace.image(Stage::TaskParts, file.clone(), objects.image.clone());
        let q = prompts::task_objects(
            instruction,
            &grasped_desc,
            &image,
            count(objects.marks.len()),
        )
        .map_err(|source| PipelineError::Vlm {
            stage: Stage::TaskParts,
            source,
        })?;
        let answer = ask(vlm, trace, Stage::TaskParts, &q, &[file])?;
        let mut labels: Vec<usize> = answer.labels.iter().map(|&l| l as usize).collect();
        if let Some(gm) = grasped_mark
            && !labels.contains(&gm)
        {
            labels.insert(0, gm);
        }
        for object in labels {
            if objects.get(object).is_none() {
                return Err(missing_mark(Stage::TaskParts, object));
            }
            let parts = match (&grasp.parts, same_view && object == grasp.object) {
                (Some(p), true) => p.clone(),
                _ => part_marks(
                    view,
                    objects.pieces_of(object),
                    &g.parts,
                    &g.som,
                    g.crop_margin,
                    Stage::TaskParts,
                )?,
            };
            let picked = ask_task_parts(
                vlm,
                trace,
                instruction,
                &format!("object {object}"),
                &parts,
                format!("task_parts_{object}.png"),
            )?;
            chosen.push((object, picked, parts));
        }
    } else {
        // The ablation: every object's parts at once on the whole image, one question.
        let all: Vec<_> = objects.pieces.iter().flatten().cloned().collect();
        let parts = part_marks(
            view,
            &all,
            &g.parts,
            &g.som,
            f64::INFINITY,
            Stage::TaskParts,
        )?;
        let picked = ask_task_parts(
            vlm,
            trace,
            instruction,
            &format!("the scene (the robot holds {grasped_desc})"),
            &parts,
            "task_parts_all.png".to_owned(),
        )?;
        // Each chosen part belongs to the object it overlaps most.
        let mut by_object: Vec<(usize, Vec<usize>)> = Vec::new();
        for p in picked {
            let mask = parts
                .mask(p)
                .ok_or_else(|| missing_mark(Stage::TaskParts, p))?;
            let object = objects
                .marks
                .iter()
                .max_by_key(|m| m.mask.and(mask).count())
                .map_or(0, |m| m.number);
            match by_object.iter_mut().find(|(o, _)| *o == object) {
                Some((_, v)) => v.push(p),
                None => by_object.push((object, vec![p])),
            }
        }
        for (object, picked) in by_object {
            chosen.push((object, picked, parts.clone()));
        }
    }
    trace.time(Stage::TaskParts, t);

    let t = Instant::now();
    let view_info = PartView {
        camera: &view.camera,
        world_from_camera: view.world_from_camera,
        robot_base: Point3::origin(),
    };
    let mut elements = Vec::new();
    for (object, picked, parts) in &chosen {
        for &p in picked {
            let Some(mask) = parts.mask(p) else { continue };
            let name = format!("object {object}, part {p}");
            // The other cameras' points of the part (its far side) join the fits.
            let table = grasp
                .table
                .as_ref()
                .map(|t| (t.plane.normal.into_inner(), t.plane.d));
            let extra = view.fused_points(
                mask,
                FUSION_MARGIN,
                table.as_ref().map(|(n, d)| (n, *d)),
                settings.grounding.objects.min_height,
            );
            let model = model_part_with(
                &name,
                mask,
                &view.cloud,
                &view_info,
                &settings.modelling,
                &extra,
            )
            .map_err(|e| PipelineError::component(Stage::Modelling, e))?;
            let grasped = Some(*object) == grasped_mark;
            let element = if grasped {
                let rest = objects
                    .get(*object)
                    .and_then(|m| rest_of_object(view, &m.mask, mask, grasp));
                let hand_point = Point3::from(o1.hand.translation.vector);
                held_vector(model.element, rest.as_ref(), &hand_point)
            } else {
                model.element
            };
            elements.push(TaskElement {
                id: (elements.len() + 1).to_string(),
                object: *object,
                part: p,
                grasped,
                element,
            });
        }
    }
    trace.time(Stage::Modelling, t);
    if elements.is_empty() {
        return Err(PipelineError::NothingFound {
            stage: Stage::TaskParts,
            what: "task-relevant parts",
            detail: " (the model chose none)".to_owned(),
        });
    }
    if !elements.iter().any(|e| e.grasped) {
        return Err(PipelineError::NothingFound {
            stage: Stage::TaskParts,
            what: "parts of the grasped object",
            detail: " among the task-relevant parts: a constraint needs one".to_owned(),
        });
    }
    Ok(elements)
}

/// Pixels of the rest of an object (besides one part) needed to orient a held part's vector by
/// it.
const MIN_REST_PIXELS: usize = 40;

/// The centroid of the points of `object` outside `part` (above the table), when enough of
/// them are seen.
fn rest_of_object(
    view: &View,
    object: &copa_geom::mask::Mask,
    part: &copa_geom::mask::Mask,
    grasp: &GraspOutcome,
) -> Option<Point3<f64>> {
    if !object.same_size(part) || object.width() != view.cloud.width() {
        return None;
    }
    let (table_point, up) = crate::execute::table_frame(grasp);
    let w = object.width();
    let (mut sum, mut n) = (nalgebra::Vector3::zeros(), 0usize);
    for (i, p) in view.cloud.points().iter().enumerate() {
        let (u, v) = (i % w, i / w);
        if object.get(u, v)
            && !part.get(u, v)
            && copa_geom::cloud::is_finite(p)
            && (p - table_point).dot(&up) > 0.005
        {
            sum += p.coords;
            n += 1;
        }
    }
    (n >= MIN_REST_PIXELS).then(|| Point3::from(sum / n as f64))
}

/// A held part's vector oriented by the object's structure, so that the same part of the same
/// object points the same way however it was grasped: away from the rest of the object (`rest`,
/// the centroid of its other parts: a stem away from its blossom, a spoon's handle away from its
/// bowl, a hammer's handle away from its head), or, for an object seen as one part or one whose
/// rest lies along the part's middle third (a kettle's body under its handle, the lenses behind
/// a frame: no end is nearer it), by [`pointing_away`] from the hand.
fn held_vector(
    element: PartElement,
    rest: Option<&Point3<f64>>,
    hand: &Point3<f64>,
) -> PartElement {
    match (element, rest) {
        (PartElement::Vector { tail, tip, .. }, Some(rest))
            if !beside_middle(&tail, &tip, rest) =>
        {
            if (tip - rest).norm() < (tail - rest).norm() {
                reversed(element)
            } else {
                element
            }
        }
        _ => pointing_away(element, hand),
    }
}

/// Whether `p` projects onto the middle third of the segment from `tail` to `tip`.
fn beside_middle(tail: &Point3<f64>, tip: &Point3<f64>, p: &Point3<f64>) -> bool {
    (1.0 / 3.0..=2.0 / 3.0).contains(&fraction_along(tail, tip, p))
}

/// Where `p` projects on the line from `tail` (0) to `tip` (1); the middle, 0.5, for a segment
/// of no length.
fn fraction_along(tail: &Point3<f64>, tip: &Point3<f64>, p: &Point3<f64>) -> f64 {
    let along = tip - tail;
    let len2 = along.norm_squared();
    if len2 > 0.0 {
        (p - tail).dot(&along) / len2
    } else {
        0.5
    }
}

/// A vector element turned end for end (a surface as it is).
fn reversed(element: PartElement) -> PartElement {
    match element {
        PartElement::Vector {
            tail,
            tip,
            direction,
            tail_pixel,
            tip_pixel,
        } => PartElement::Vector {
            tail: tip,
            tip: tail,
            direction: -direction,
            tail_pixel: tip_pixel,
            tip_pixel: tail_pixel,
        },
        surface => surface,
    }
}

/// A vector of the held object held near its tip (the hand within the last third of it, along
/// its line) turned to point away from the hand, so that its tip (the element's point) is the
/// free end a tool works with (a stick's end). Held nearer the middle, it keeps pointing away
/// from the robot. Surfaces are returned as they are.
fn pointing_away(element: PartElement, hand: &Point3<f64>) -> PartElement {
    match element {
        PartElement::Vector { tail, tip, .. } if fraction_along(&tail, &tip, hand) > 2.0 / 3.0 => {
            reversed(element)
        }
        other => other,
    }
}

/// Asks which parts matter on a part-level image (written to the trace as `file`); the chosen
/// marks, each checked to be on the image.
fn ask_task_parts<V: Vlm>(
    vlm: &Blocking<V>,
    trace: &mut Trace,
    instruction: &str,
    object: &str,
    parts: &crate::grounding::PartMarks,
    file: String,
) -> Result<Vec<usize>, PipelineError> {
    let image = png_image(&parts.image)?;
    trace.image(Stage::TaskParts, file.clone(), parts.image.clone());
    let q = prompts::task_parts(instruction, object, &image, count(parts.parts.len())).map_err(
        |source| PipelineError::Vlm {
            stage: Stage::TaskParts,
            source,
        },
    )?;
    let answer = ask(vlm, trace, Stage::TaskParts, &q, &[file])?;
    let picked: Vec<usize> = answer.labels.iter().map(|&l| l as usize).collect();
    if let Some(&p) = picked.iter().find(|&&p| parts.mask(p).is_none()) {
        return Err(missing_mark(Stage::TaskParts, p));
    }
    Ok(picked)
}

/// One line per element for the constraint prompt.
fn describe(elements: &[TaskElement]) -> String {
    elements
        .iter()
        .map(|e| {
            let owner = if e.grasped {
                "on the grasped object, moves with the hand"
            } else {
                "in the scene, static"
            };
            format!(
                "{}: part {} of object {} ({owner})",
                e.label(),
                e.part,
                e.object
            )
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The elements with their coordinates in centimetres, for the direct-pose prompt.
fn describe_cm(elements: &[TaskElement]) -> String {
    let cm = |p: &Point3<f64>| {
        format!(
            "[{:.1}, {:.1}, {:.1}]",
            p.x * 100.0,
            p.y * 100.0,
            p.z * 100.0
        )
    };
    elements
        .iter()
        .map(|e| match &e.element {
            PartElement::Vector { tail, tip, .. } => {
                format!("{}: from {} cm to {} cm", e.label(), cm(tail), cm(tip))
            }
            PartElement::Surface { centre, normal, .. } => format!(
                "{}: centre {} cm, normal [{:.2}, {:.2}, {:.2}]",
                e.label(),
                cm(centre),
                normal.x,
                normal.y,
                normal.z
            ),
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The rule-based poses (no foundation model): the held point is the grasped object's point
/// farthest from the grasp, the target the top centre of the largest other object.
fn rule_poses(
    instruction: &str,
    view: &View,
    o1: &Observed<'_>,
    trace: &mut Trace,
) -> Result<MotionOutcome, PipelineError> {
    let t = Instant::now();
    let task = RuleTask::parse(instruction).map_err(|e| PipelineError::Input {
        stage: Stage::Solve,
        message: e.to_string(),
    })?;
    let objects: &ObjectMarks = &o1.objects;
    let hand = o1.hand;
    let centre = Point3::from(hand.translation.vector);
    let points = |mask: &copa_geom::mask::Mask| -> Vec<Point3<f64>> {
        mask.data()
            .iter()
            .enumerate()
            .filter(|&(_, &on)| on)
            .filter_map(|(i, _)| view.cloud.points().get(i).copied())
            .filter(|p| p.coords.iter().all(|c| c.is_finite()))
            .collect()
    };
    let held = points(&o1.held_mask)
        .into_iter()
        .max_by(|a, b| (a - centre).norm().total_cmp(&(b - centre).norm()))
        .ok_or_else(|| PipelineError::NothingFound {
            stage: Stage::TaskParts,
            what: "3D points on the grasped object",
            detail: String::new(),
        })?;
    let target_mark = objects
        .marks
        .iter()
        .filter(|m| {
            Some(m.number) != o1.held_mark && m.mask.and(&o1.held_mask).count() * 2 < m.pixels
        })
        .max_by_key(|m| m.pixels)
        .ok_or_else(|| PipelineError::NothingFound {
            stage: Stage::TaskParts,
            what: "target objects",
            detail: " besides the grasped one".to_owned(),
        })?;
    let target_points = points(&target_mark.mask);
    let n = target_points.len().max(1) as f64;
    let mut target = Point3::from(
        target_points
            .iter()
            .map(|p| p.coords)
            .sum::<nalgebra::Vector3<f64>>()
            / n,
    );
    target.z = target_points
        .iter()
        .map(|p| p.z)
        .fold(f64::NEG_INFINITY, f64::max);
    let steps = task.poses(&hand, &held, &target);
    trace.time(Stage::Solve, t);
    Ok(MotionOutcome {
        elements: Vec::new(),
        constraints: None,
        solve: None,
        steps,
        alternatives: Vec::new(),
    })
}

/// Reads a constraint answer (the JSON form or the reference's text blocks) and checks it
/// against the modelled elements, so that a reference to a missing element is re-asked.
#[derive(Debug, Clone)]
struct ConstraintParser {
    elements: Elements,
}

impl AnswerParser for ConstraintParser {
    type Output = ConstraintSet;

    fn schema_name(&self) -> &str {
        "copa_constraints"
    }

    fn schema(&self) -> Value {
        let mut s = copa_constraints::schema();
        if let Some(props) = s.get_mut("properties").and_then(Value::as_object_mut) {
            props.insert("reasoning".into(), serde_json::json!({"type": "string"}));
        }
        if let Some(req) = s.get_mut("required").and_then(Value::as_array_mut) {
            req.insert(0, Value::from("reasoning"));
        }
        s
    }

    fn parse(&self, raw: &str) -> Result<ConstraintSet, String> {
        let set = match extract_json(raw) {
            Some(Value::Object(mut map)) if map.contains_key("constraints") => {
                map.remove("reasoning");
                map.remove("analysis");
                copa_constraints::parse_json(&Value::Object(map).to_string())
            }
            _ => copa_constraints::parse_text(raw),
        }
        .map_err(|e| e.to_string())?;
        Problem::new(&set, &self.elements).map_err(|e| e.to_string())?;
        Ok(set)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point2, Unit, Vector3};

    fn vector(tail: [f64; 3], tip: [f64; 3]) -> PartElement {
        let (tail, tip) = (Point3::from(tail), Point3::from(tip));
        PartElement::Vector {
            tail,
            tip,
            direction: Unit::new_normalize(tip - tail),
            tail_pixel: Point2::new(1.0, 2.0),
            tip_pixel: Point2::new(3.0, 4.0),
        }
    }

    #[test]
    fn a_motion_moved_in_the_hand_tilts_across_the_closing_line_it_has() {
        use copa_constraints::{Action, Direction};
        use nalgebra::{Translation3, UnitQuaternion};
        // A hand straight down over a kettle, closing along world +y, tilts it 120 degrees left.
        let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let p1 = Isometry3::from_parts(Translation3::new(0.42, 0.1, 0.3), down);
        let actions = vec![
            Action::Tilt {
                direction: Direction::Left,
                angle: 120f64.to_radians(),
            },
            Action::Move {
                direction: Direction::Down,
                distance: 0.02,
            },
        ];
        let set = ConstraintSet {
            constraints: Vec::new(),
            actions: actions.clone(),
        };
        let steps = pose_sequence(&p1, &actions);
        let motion = MotionOutcome {
            elements: Vec::new(),
            constraints: Some(set),
            solve: None,
            steps: steps.clone(),
            alternatives: vec![steps.clone()],
        };
        // The object turned 10 degrees about the approach in the fingers: the hand is turned
        // back to put it where the solve did, and the tilt is across the hand's closing line
        // as the hand now is.
        let in_hand = Isometry3::from_parts(
            Translation3::new(0.004, -0.002, 0.01),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 10f64.to_radians()),
        );
        let moved = motion.held_moved(&in_hand);
        let c1 = p1 * in_hand.inverse();
        let want = pose_sequence(&c1, &actions);
        for seq in std::iter::once(&moved.steps).chain(&moved.alternatives) {
            assert_eq!(seq.len(), 3);
            for (a, b) in seq.iter().zip(&want) {
                let d = (a.world_from_hand.to_homogeneous() - b.world_from_hand.to_homogeneous())
                    .abs()
                    .max();
                assert!(d < 1e-12, "{d}");
                assert_eq!(a.gripper, b.gripper);
                assert_eq!(a.action, b.action);
            }
        }
        // The tilted hand's x axis (across the closing line) stays level: the object tips along
        // its side. Moving the tilted pose instead would tip it askew by the 10 degrees.
        let x = moved.steps[1].world_from_hand.rotation * Vector3::x();
        assert!(x.z.abs() < 1e-9, "{x}");
        let askew = (steps[1].world_from_hand * in_hand.inverse()).rotation * Vector3::x();
        assert!(askew.z.abs() > 0.1, "{askew}");
        // Held 1 cm deeper, the first pose is 1 cm higher, and the move down stays 2 cm.
        let drop = moved.steps[2].world_from_hand.translation.vector
            - moved.steps[1].world_from_hand.translation.vector;
        assert!((drop - Vector3::new(0.0, 0.0, -0.02)).norm() < 1e-12);
        // Without a constraint set (a pose written directly), every pose is moved.
        let direct = MotionOutcome {
            constraints: None,
            ..motion.clone()
        };
        let moved = direct.held_moved(&in_hand);
        for (a, b) in moved.steps.iter().zip(&steps) {
            let want = b.world_from_hand * in_hand.inverse();
            let d = (a.world_from_hand.to_homogeneous() - want.to_homogeneous())
                .abs()
                .max();
            assert!(d < 1e-12);
        }
    }

    #[test]
    fn a_vector_held_near_its_tip_turns_to_point_away_from_the_hand() {
        let v = vector([0.3, 0.0, 0.05], [0.5, 0.0, 0.05]);
        // Held 2 cm from the tip: the tip becomes the end away from the hand.
        match pointing_away(v, &Point3::new(0.48, 0.0, 0.06)) {
            PartElement::Vector {
                tail,
                tip,
                direction,
                tail_pixel,
                tip_pixel,
            } => {
                assert_eq!(tip, Point3::new(0.3, 0.0, 0.05));
                assert_eq!(tail, Point3::new(0.5, 0.0, 0.05));
                assert!((direction.into_inner() + Vector3::x()).norm() < 1e-12);
                assert_eq!(tip_pixel, Point2::new(1.0, 2.0));
                assert_eq!(tail_pixel, Point2::new(3.0, 4.0));
            }
            other => panic!("{other:?}"),
        }
        // Held in the middle or near the tail: unchanged.
        assert_eq!(pointing_away(v, &Point3::new(0.4, 0.0, 0.06)), v);
        assert_eq!(pointing_away(v, &Point3::new(0.31, 0.0, 0.06)), v);
        let s = PartElement::Surface {
            centre: Point3::new(0.5, 0.0, 0.0),
            normal: Vector3::z_axis(),
            centre_pixel: Point2::new(0.0, 0.0),
            inlier_fraction: 1.0,
        };
        assert_eq!(pointing_away(s, &Point3::new(0.5, 0.0, 0.0)), s);
    }

    #[test]
    fn a_held_vector_points_away_from_the_rest_of_its_object() {
        let v = vector([0.3, 0.0, 0.05], [0.5, 0.0, 0.05]);
        let flipped = vector([0.5, 0.0, 0.05], [0.3, 0.0, 0.05]);
        let (flipped_tail, flipped_tip) = match flipped {
            PartElement::Vector { tail, tip, .. } => (tail, tip),
            PartElement::Surface { .. } => unreachable!(),
        };
        // The rest of the object (a bowl, a blossom) beyond the tip: turned, wherever the hand.
        let bowl = Point3::new(0.55, 0.0, 0.02);
        for hand in [0.31, 0.4, 0.48] {
            match held_vector(v, Some(&bowl), &Point3::new(hand, 0.0, 0.06)) {
                PartElement::Vector { tail, tip, .. } => {
                    assert_eq!((tail, tip), (flipped_tail, flipped_tip), "hand at {hand}");
                }
                other => panic!("{other:?}"),
            }
            // Beyond the tail: kept.
            let head = Point3::new(0.25, 0.0, 0.02);
            assert_eq!(
                held_vector(v, Some(&head), &Point3::new(hand, 0.0, 0.06)),
                v
            );
        }
        // Without the rest, the hand decides.
        let near_tip = Point3::new(0.48, 0.0, 0.06);
        assert_eq!(held_vector(v, None, &near_tip), pointing_away(v, &near_tip));
        assert_ne!(held_vector(v, None, &near_tip), v);
        // The rest beside the middle third (a kettle's body under its handle, a little nearer
        // the tip): no end is nearer it, so the hand decides too.
        let body = Point3::new(0.42, 0.0, -0.03);
        assert_eq!(
            held_vector(v, Some(&body), &near_tip),
            pointing_away(v, &near_tip)
        );
        assert_ne!(held_vector(v, Some(&body), &near_tip), v);
        let middle = Point3::new(0.4, 0.0, 0.06);
        assert_eq!(held_vector(v, Some(&body), &middle), v);
        // Just outside the middle third, the rest decides again.
        let past = Point3::new(0.44, 0.0, -0.03);
        match held_vector(v, Some(&past), &Point3::new(0.31, 0.0, 0.06)) {
            PartElement::Vector { tail, tip, .. } => {
                assert_eq!((tail, tip), (flipped_tail, flipped_tip));
            }
            other => panic!("{other:?}"),
        }
    }
}
