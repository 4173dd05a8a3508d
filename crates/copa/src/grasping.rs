//! Task-oriented grasping, `P0 = f(instruction, O0)`: the VLM picks the object on a Set-of-Mark
//! image of the view, then the part on a marked crop of that object; grasps proposed on the
//! object are kept when their centre falls inside the part (the mask dilated when fewer than five
//! survive; proposed on the part itself too when fewer than five survive even then), and the best
//! one is the grasp pose P0.

use std::time::Instant;

use copa_geom::mask::Mask;
use copa_perception::grasp::{
    AntipodalSampler, AntipodalSettings, FilterSettings, Grasp, GraspInput, GraspProposer,
    OtherView, filter_by_mask,
};
use copa_perception::segment::{ObjectSettings, PartSettings, Table};
use copa_perception::som::SomSettings;
use copa_vlm::{Blocking, Vlm, prompts};
use nalgebra::{Isometry3, Translation3, Vector3};

use crate::error::{PipelineError, Stage};
use crate::grounding::{GroundingSettings, ObjectMarks, PartMarks, object_marks, part_marks};
use crate::trace::{Trace, ask, png_image};
use crate::view::View;

/// Settings of the grasping module.
#[derive(Debug, Clone)]
pub struct GraspSettings {
    /// Object segmentation.
    pub objects: ObjectSettings,
    /// Part segmentation.
    pub parts: PartSettings,
    /// Merging of touching pieces into objects.
    pub grounding: GroundingSettings,
    /// Set-of-Mark drawing.
    pub som: SomSettings,
    /// Margin of the part-level crop around the object, as a fraction of its size.
    pub crop_margin: f64,
    /// The grasp sampler.
    pub sampler: AntipodalSettings,
    /// The part filter (dilate and retry while fewer than five survive).
    pub filter: FilterSettings,
    /// How far the pre-grasp pose backs off along the approach, metres.
    pub pre_grasp_distance: f64,
    /// How far the hand lifts the object after closing, metres ([`lift_offset`]).
    pub lift_distance: f64,
    /// Coarse-to-fine grounding (object first, then its parts on a crop); off, the part is chosen
    /// directly among the parts of every object on the whole image (the paper's ablation).
    pub coarse_to_fine: bool,
}

impl Default for GraspSettings {
    fn default() -> Self {
        GraspSettings {
            objects: ObjectSettings::default(),
            parts: PartSettings::default(),
            grounding: GroundingSettings::default(),
            som: SomSettings::default(),
            crop_margin: 0.15,
            sampler: AntipodalSettings::default(),
            filter: FilterSettings::default(),
            pre_grasp_distance: 0.10,
            lift_distance: 0.10,
            coarse_to_fine: true,
        }
    }
}

impl GraspSettings {
    /// The same settings with every random choice seeded by `seed`.
    #[must_use]
    pub fn seeded(mut self, seed: u64) -> Self {
        self.objects.ransac.seed = seed;
        self.sampler.seed = seed;
        self
    }
}

/// The grasp P0 and how it was chosen.
#[derive(Debug, Clone)]
pub struct GraspOutcome {
    /// The object's mark number on the object-level image.
    pub object: usize,
    /// The object's segment name.
    pub object_name: String,
    /// The object's pixels.
    pub object_mask: Mask,
    /// The chosen part's mark number on the part-level image.
    pub part: usize,
    /// The chosen part's segment name.
    pub part_name: String,
    /// The chosen part's pixels (full image).
    pub part_mask: Mask,
    /// The table under the objects, when found.
    pub table: Option<Table>,
    /// The grasp P0.
    pub grasp: Grasp,
    /// Every grasp proposed on the object (and on the part, when none of those fell inside
    /// it), best first.
    pub candidates: Vec<Grasp>,
    /// How many candidates fell inside the part (after the dilations).
    pub kept: usize,
    /// The candidates inside the part, as indices into `candidates`, best first: the grasp
    /// and the fall-backs the execution tries when it cannot reach it.
    pub kept_candidates: Vec<usize>,
    /// Which of `candidates` the grasp is.
    pub chosen: usize,
    /// Dilations of the part mask needed.
    pub dilations: usize,
    /// The pre-grasp pose: P0 backed off along its approach.
    pub pre_grasp: Isometry3<f64>,
    /// The lift pose: P0 raised along the table's up, or backed off along the approach for a
    /// side grasp ([`lift_offset`]).
    pub lift: Isometry3<f64>,
    /// The object-level segmentation and marks of the view (reused by the motion module when it
    /// looks at the same view).
    pub objects: ObjectMarks,
    /// The grasped object's part marks (coarse-to-fine grounding), reused likewise.
    pub parts: Option<crate::grounding::PartMarks>,
}

impl GraspOutcome {
    /// The table's upward unit normal (world z without a table).
    #[must_use]
    pub fn up(&self) -> Vector3<f64> {
        table_up(self.table.as_ref())
    }
}

impl GraspOutcome {
    /// The same outcome with candidate `index` (into `candidates`) as the grasp: its pre-grasp
    /// pose backed off along its own approach and its lift (see [`lift_offset`]) by the same
    /// distances as the chosen grasp's. `None` for an index out of range.
    #[must_use]
    pub fn with_candidate(&self, index: usize) -> Option<GraspOutcome> {
        let grasp = self.candidates.get(index)?.clone();
        let old = self.grasp.world_from_hand.translation.vector;
        let back = (self.pre_grasp.translation.vector - old).norm();
        let distance = (self.lift.translation.vector - old).norm();
        let mut out = self.clone();
        out.pre_grasp = Translation3::from(-grasp.approach() * back) * grasp.world_from_hand;
        out.lift = Translation3::from(lift_offset(&grasp.approach(), &self.up(), distance))
            * grasp.world_from_hand;
        out.grasp = grasp;
        out.chosen = index;
        Some(out)
    }
}

impl GraspOutcome {
    /// The same outcome with the hand poses (grasp, pre-grasp and lift) moved as
    /// [`MotionOutcome::held_moved`](crate::motion::MotionOutcome::held_moved) moves a motion's:
    /// the poses at which the object, seen where the grasp's view saw it, would be held as it
    /// is measured to be held. The held object the planner attaches follows.
    #[must_use]
    pub fn held_moved(&self, in_hand: &Isometry3<f64>) -> GraspOutcome {
        let back = in_hand.inverse();
        let mut out = self.clone();
        out.grasp.world_from_hand = self.grasp.world_from_hand * back;
        out.pre_grasp = self.pre_grasp * back;
        out.lift = self.lift * back;
        out
    }
}

/// How the hand moves from the grasp to the lift pose: `distance` along `up`, or, for a side
/// grasp (an approach within 60 degrees of horizontal), `distance` back along the approach: a
/// handle held from the side may belong to a drawer or a door, which give way when pulled and
/// not when raised.
#[must_use]
pub fn lift_offset(approach: &Vector3<f64>, up: &Vector3<f64>, distance: f64) -> Vector3<f64> {
    if approach.dot(up).abs() < 0.5 {
        -approach.normalize() * distance
    } else {
        up * distance
    }
}

pub(crate) fn table_up(table: Option<&Table>) -> Vector3<f64> {
    table.map_or_else(Vector3::z, |t| {
        let n = t.plane.normal.into_inner();
        if n.z < 0.0 { -n } else { n }
    })
}

/// Runs the grasping module on one view (see the [module docs](self)).
///
/// # Errors
/// [`PipelineError::NothingFound`] when the view holds no object, [`PipelineError::Vlm`] when
/// the model fails or answers unusably twice, [`PipelineError::NoGrasp`] when no grasp survives
/// the part filter, [`PipelineError::Component`] for invalid settings.
pub fn task_oriented_grasp<V: Vlm>(
    vlm: &Blocking<V>,
    instruction: &str,
    view: &View,
    settings: &GraspSettings,
    trace: &mut Trace,
) -> Result<GraspOutcome, PipelineError> {
    let t = Instant::now();
    let objects = object_marks(
        view,
        &settings.objects,
        &settings.grounding,
        &settings.som,
        Stage::GraspObject,
    )?;
    let mut object_parts = None;
    let (object, part, part_mask) = if settings.coarse_to_fine {
        let object = ask_object(vlm, instruction, &objects, trace)?;
        trace.time(Stage::GraspObject, t);
        let t = Instant::now();
        if objects.get(object).is_none() {
            return Err(missing_mark(Stage::GraspObject, object));
        }
        let parts = part_marks(
            view,
            objects.pieces_of(object),
            &settings.parts,
            &settings.som,
            settings.crop_margin,
            Stage::GraspPart,
        )?;
        let (part, mask) = ask_grasp_part(
            vlm,
            trace,
            instruction,
            &format!("object {object}"),
            &parts,
            format!("grasp_parts_{object}.png"),
        )?;
        object_parts = Some(parts);
        trace.time(Stage::GraspPart, t);
        (object, part, mask)
    } else {
        // The ablation: every object's parts at once on the whole image.
        let all: Vec<_> = objects.pieces.iter().flatten().cloned().collect();
        let parts = part_marks(
            view,
            &all,
            &settings.parts,
            &settings.som,
            f64::INFINITY,
            Stage::GraspPart,
        )?;
        let (part, mask) = ask_grasp_part(
            vlm,
            trace,
            instruction,
            "the object to grasp",
            &parts,
            "grasp_parts_all.png".to_owned(),
        )?;
        let object = objects
            .marks
            .iter()
            .max_by_key(|m| m.mask.and(&mask).count())
            .map_or(1, |m| m.number);
        trace.time(Stage::GraspPart, t);
        (object, part, mask)
    };
    let mark = objects
        .get(object)
        .ok_or_else(|| missing_mark(Stage::GraspObject, object))?
        .clone();

    let t = Instant::now();
    let sampler = AntipodalSampler::new(settings.sampler.clone())
        .map_err(|e| PipelineError::component(Stage::GraspProposal, e))?;
    let up = table_up(objects.scene.table.as_ref());
    // The other cameras see what this one cannot behind the object; the fingers must miss it.
    let others: Vec<OtherView<'_>> = view
        .others
        .iter()
        .map(|o| OtherView {
            cloud: &o.cloud,
            camera: &o.camera,
            world_from_camera: o.world_from_camera,
        })
        .collect();
    let propose_on = |target: &Mask| {
        sampler
            .propose(&GraspInput {
                cloud: &view.cloud,
                camera: &view.camera,
                world_from_camera: view.world_from_camera,
                target,
                up,
                others: &others,
            })
            .map_err(|e| PipelineError::component(Stage::GraspProposal, e))
    };
    let mut candidates = propose_on(&mark.mask)?;
    let filter = |candidates: &[Grasp]| {
        filter_by_mask(
            candidates,
            &part_mask,
            &view.camera,
            &view.world_from_camera,
            &settings.filter,
        )
    };
    let mut selection = filter(&candidates);
    if selection.kept.len() < settings.filter.min_survivors && part_mask.count() > 0 {
        // A small part of a large object (a drawer's handle) may get few seed points of the
        // object's samples, or only grasps that close across more than the part, so that even
        // the dilated part keeps fewer than the filter asks for: propose on the part itself too
        // (what lies around it is still checked for collisions).
        let mut on_part = propose_on(&part_mask)?;
        if !on_part.is_empty() {
            candidates.append(&mut on_part);
            candidates.sort_by(|a, b| b.score.total_cmp(&a.score));
            selection = filter(&candidates);
        }
    }
    square_to_slender_part(&candidates, &mut selection, &view.cloud, &part_mask);
    let part_name = format!("object {object}, part {part}");
    let Some(best) = selection.best else {
        return Err(PipelineError::NoGrasp {
            object,
            part: part_name,
            proposed: candidates.len(),
            dilations: selection.dilations,
        });
    };
    let grasp = candidates[best].clone();
    let approach = grasp.approach();
    let pre_grasp =
        Translation3::from(-approach * settings.pre_grasp_distance) * grasp.world_from_hand;
    let lift = Translation3::from(lift_offset(&approach, &up, settings.lift_distance))
        * grasp.world_from_hand;
    trace.image(
        Stage::GraspProposal,
        "grasp.png",
        crate::draw::grasps(&objects.image, &candidates, &selection.kept, best, view),
    );
    trace.time(Stage::GraspProposal, t);
    Ok(GraspOutcome {
        object,
        object_name: mark.name.clone(),
        object_mask: mark.mask.clone(),
        part,
        part_name,
        part_mask,
        table: objects.scene.table,
        grasp,
        candidates,
        kept: selection.kept.len(),
        kept_candidates: selection.kept.clone(),
        chosen: best,
        dilations: selection.dilations,
        pre_grasp,
        lift,
        objects,
        parts: object_parts,
    })
}

/// For a slender part (its points' principal spread at least three times the next), the kept
/// grasps ranked by score times the squared cosine of how far their closing axis leans from
/// square across the part's axis: a grip askew to a stem or a handle squares the part up
/// between the fingers, turning it in the hand. Other parts keep the order by score.
fn square_to_slender_part(
    candidates: &[Grasp],
    selection: &mut copa_perception::grasp::GraspSelection,
    cloud: &copa_geom::cloud::OrganizedCloud,
    part: &Mask,
) {
    let pts: Vec<Vector3<f64>> = cloud
        .points()
        .iter()
        .zip(part.data())
        .filter(|(p, m)| **m && p.x.is_finite() && p.y.is_finite() && p.z.is_finite())
        .map(|(p, _)| p.coords)
        .collect();
    if pts.len() < 10 || selection.kept.len() < 2 {
        return;
    }
    let mean = pts.iter().sum::<Vector3<f64>>() / pts.len() as f64;
    let cov = pts
        .iter()
        .map(|p| (p - mean) * (p - mean).transpose())
        .sum::<nalgebra::Matrix3<f64>>()
        / pts.len() as f64;
    let eig = nalgebra::SymmetricEigen::new(cov);
    let mut order = [0, 1, 2];
    order.sort_by(|&i, &j| eig.eigenvalues[j].total_cmp(&eig.eigenvalues[i]));
    if eig.eigenvalues[order[0]] < 9.0 * eig.eigenvalues[order[1]] {
        return;
    }
    let axis = eig.eigenvectors.column(order[0]).into_owned();
    let square = |i: usize| {
        let c = candidates[i].closing().dot(&axis);
        candidates[i].score * (1.0 - c * c)
    };
    selection
        .kept
        .sort_by(|&i, &j| square(j).total_cmp(&square(i)));
    selection.best = selection.kept.first().copied();
}

/// Asks which part to grasp on a part-level image (written to the trace as `file`); the chosen
/// mark and its full-image mask.
fn ask_grasp_part<V: Vlm>(
    vlm: &Blocking<V>,
    trace: &mut Trace,
    instruction: &str,
    object: &str,
    parts: &PartMarks,
    file: String,
) -> Result<(usize, Mask), PipelineError> {
    let image = png_image(&parts.image)?;
    trace.image(Stage::GraspPart, file.clone(), parts.image.clone());
    let q = prompts::grasp_part(instruction, object, &image, count(parts.parts.len())).map_err(
        |source| PipelineError::Vlm {
            stage: Stage::GraspPart,
            source,
        },
    )?;
    let answer = ask(vlm, trace, Stage::GraspPart, &q, &[file])?;
    let part = first_label(&answer.labels, Stage::GraspPart)?;
    let mask = parts
        .mask(part)
        .ok_or_else(|| missing_mark(Stage::GraspPart, part))?
        .clone();
    Ok((part, mask))
}

/// Asks which object to grasp on the object-level image.
fn ask_object<V: Vlm>(
    vlm: &Blocking<V>,
    instruction: &str,
    objects: &ObjectMarks,
    trace: &mut Trace,
) -> Result<usize, PipelineError> {
    let file = "grasp_objects.png".to_owned();
    let image = png_image(&objects.image)?;
    trace.image(Stage::GraspObject, file.clone(), objects.image.clone());
    let q = prompts::grasp_object(instruction, &image, count(objects.marks.len())).map_err(
        |source| PipelineError::Vlm {
            stage: Stage::GraspObject,
            source,
        },
    )?;
    let answer = ask(vlm, trace, Stage::GraspObject, &q, &[file])?;
    first_label(&answer.labels, Stage::GraspObject)
}

pub(crate) fn count(n: usize) -> u32 {
    u32::try_from(n).unwrap_or(u32::MAX)
}

pub(crate) fn first_label(labels: &[u32], stage: Stage) -> Result<usize, PipelineError> {
    labels
        .first()
        .map(|&l| l as usize)
        .ok_or(PipelineError::NothingFound {
            stage,
            what: "labels",
            detail: " in the model's answer".to_owned(),
        })
}

pub(crate) fn missing_mark(stage: Stage, n: usize) -> PipelineError {
    PipelineError::Input {
        stage,
        message: format!("the model chose mark {n}, which is not on the image"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grasps_square_across_a_slender_part_rank_above_askew_ones() {
        use copa_geom::cloud::OrganizedCloud;
        use copa_perception::grasp::GraspSelection;
        use nalgebra::{Point3, UnitQuaternion};
        // A stem along world x (20 cm by 1.6 cm), a 40 x 4 grid of points, all of the part.
        let (w, h) = (40, 4);
        let pts: Vec<Point3<f64>> = (0..w * h)
            .map(|i| Point3::new(0.4 + 0.005 * (i % w) as f64, 0.004 * (i / w) as f64, 0.05))
            .collect();
        let cloud = OrganizedCloud::from_points(w, h, pts).expect("cloud");
        let part = Mask::from_fn(w, h, |_, _| true);
        // Top-down grasps closing along world y turned about the vertical by `deg`.
        let grasp = |deg: f64, score: f64| {
            let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
            let turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), deg.to_radians());
            Grasp {
                world_from_hand: Isometry3::from_parts(
                    Translation3::new(0.45, 0.006, 0.05),
                    turn * down,
                ),
                width: 0.03,
                score,
                object_id: None,
            }
        };
        // By score alone the askew grasp leads; square across the stem, the square one wins
        // (0.8 * cos^2 25deg = 0.66 < 0.7) and the order of the rest follows the same rule.
        let candidates = vec![grasp(25.0, 0.8), grasp(0.0, 0.7), grasp(60.0, 0.75)];
        let by_score = || GraspSelection {
            kept: vec![0, 1, 2],
            dilations: 0,
            best: Some(0),
        };
        let mut sel = by_score();
        square_to_slender_part(&candidates, &mut sel, &cloud, &part);
        assert_eq!(sel.kept, vec![1, 0, 2]);
        assert_eq!(sel.best, Some(1));
        // A part as wide as it is long keeps the order by score.
        let square = Mask::from_fn(w, h, |u, _| u < 4);
        let mut sel = by_score();
        square_to_slender_part(&candidates, &mut sel, &cloud, &square);
        assert_eq!(sel.kept, vec![0, 1, 2]);
        assert_eq!(sel.best, Some(0));
    }

    #[test]
    fn a_side_grasp_backs_off_and_a_top_grasp_lifts() {
        let up = Vector3::z();
        let top = lift_offset(&Vector3::new(0.1, 0.0, -1.0).normalize(), &up, 0.1);
        assert!((top - up * 0.1).norm() < 1e-12, "{top}");
        let side = lift_offset(&Vector3::y(), &up, 0.1);
        assert!((side + Vector3::y() * 0.1).norm() < 1e-12, "{side}");
        // 45 degrees down is still a top grasp.
        let steep = lift_offset(&Vector3::new(1.0, 0.0, -1.0).normalize(), &up, 0.1);
        assert!((steep - up * 0.1).norm() < 1e-12, "{steep}");
    }
}
