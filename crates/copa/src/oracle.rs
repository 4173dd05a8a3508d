//! An answerer that knows the truth: it answers copa's real questions from ground-truth part
//! masks, in the answer format a real model uses.
//!
//! For evaluation on labelled data (a simulator's segmentation, hand-drawn masks): the oracle is
//! given the view, the pipeline's settings and one mask per named part (`hammer_handle`,
//! `hammer_head`, `nail`), and a [`OracleTask`] naming the part to grasp, the task-relevant parts
//! and a constraint template. It redraws the same marks the pipeline drew (the segmentation is
//! deterministic for a given view and seed) and picks the marks that overlap the named parts most.
//! Wrap it in [`copa_vlm::Recorder`] to write a transcript that replays offline.

use std::sync::Arc;

use copa_geom::mask::Mask;
use copa_perception::segment::Segment;
use copa_vlm::{Reply, Request, Scripted, VlmError};

use crate::error::Stage;
use crate::grasping::GraspSettings;
use crate::grounding::{ObjectMarks, object_marks, part_marks};
use crate::view::View;

/// The constraint template of the shipped hammer example (`fixtures/captures/tabletop`): the
/// head flat, 13 cm above the table and 9 cm from the top of the nail's block (so right above
/// the nail, clear of its 9 cm tall tip), then a 4 cm strike down.
pub const HAMMER_CONSTRAINTS: &str = "<Start Constraint>
1. Surface {hammer_head.id} is parallel to the table surface.
2. Point {hammer_head.id} is 13 cm above the table surface.
3. Point {hammer_head.id} is 9 cm from Point {nail.id}.
<End Constraint>
<Start Subsequent Actions>
1. Move down 4 cm.
<End Subsequent Actions>";

/// What the oracle should answer for one task.
#[derive(Debug, Clone)]
pub struct OracleTask {
    /// The ground-truth part to grasp (`hammer_handle`).
    pub grasp_part: String,
    /// The task-relevant ground-truth parts (`hammer_head`, `nail`), the grasped object's first.
    pub task_parts: Vec<String>,
    /// The constraint answer, in the reference's text form, with `{name}` standing for a part's
    /// element label (`Vector 2`, `Surface 1`) and `{name.id}` for its bare id (`2`), as in
    /// `Point {hammer_head.id} is 10 cm above the table surface.`
    pub constraints: String,
}

/// The oracle's view of the scene.
#[derive(Debug)]
struct Truth {
    view: View,
    settings: GraspSettings,
    parts: Vec<Segment>,
    task: OracleTask,
    objects: ObjectMarks,
    /// Whether the task parts were asked on the whole image (then part numbers index every
    /// object's parts at once).
    whole: std::sync::atomic::AtomicBool,
}

impl Truth {
    fn part(&self, name: &str) -> Result<&Mask, String> {
        self.parts
            .iter()
            .find(|s| s.name == name)
            .map(|s| &s.mask)
            .ok_or_else(|| format!("no ground-truth mask named '{name}'"))
    }

    /// The object mark that overlaps `mask` most (at least one pixel).
    fn object_of(&self, mask: &Mask) -> Option<usize> {
        best_overlap(self.objects.marks.iter().map(|m| (m.number, &m.mask)), mask)
    }

    /// The part marks of object `n`, as the pipeline draws them.
    fn parts_of(&self, n: usize) -> Result<Vec<Mask>, String> {
        if self.objects.get(n).is_none() {
            return Err(format!(
                "the question names object {n}, which is not marked"
            ));
        }
        let marks = part_marks(
            &self.view,
            self.objects.pieces_of(n),
            &self.settings.parts,
            &self.settings.som,
            self.settings.crop_margin,
            Stage::TaskParts,
        )
        .map_err(|e| e.to_string())?;
        Ok(marks.parts.into_iter().map(|s| s.mask).collect())
    }

    /// Every object's parts on the whole image (the ablation without coarse-to-fine grounding).
    fn parts_all(&self) -> Result<Vec<Mask>, String> {
        let all: Vec<Segment> = self.objects.pieces.iter().flatten().cloned().collect();
        let marks = part_marks(
            &self.view,
            &all,
            &self.settings.parts,
            &self.settings.som,
            f64::INFINITY,
            Stage::TaskParts,
        )
        .map_err(|e| e.to_string())?;
        Ok(marks.parts.into_iter().map(|s| s.mask).collect())
    }

    fn answer(&self, req: &Request) -> Result<String, String> {
        let text = req.messages.first().map(|m| m.text()).unwrap_or_default();
        let object_in_question = || -> Result<usize, String> {
            number_after(&text, "object ").ok_or_else(|| "the question names no object".to_owned())
        };
        let labels = |v: &[usize]| {
            let list: Vec<String> = v.iter().map(ToString::to_string).collect();
            format!(
                "{{\"analysis\": \"read from the ground truth\", \"labels\": [{}]}}",
                list.join(", ")
            )
        };
        match req.label.as_str() {
            "grasp_object" => {
                let n = self
                    .object_of(self.part(&self.task.grasp_part)?)
                    .ok_or("the part to grasp is not on any object mark")?;
                Ok(labels(&[n]))
            }
            "grasp_part" => {
                let parts = if text.contains("the object to grasp") {
                    self.parts_all()?
                } else {
                    self.parts_of(object_in_question()?)?
                };
                let target = self.part(&self.task.grasp_part)?;
                let k = best_overlap(parts.iter().enumerate().map(|(k, m)| (k + 1, m)), target)
                    .ok_or("the part to grasp is on no part mark")?;
                Ok(labels(&[k]))
            }
            "task_objects" => {
                let mut out = Vec::new();
                for name in &self.task.task_parts {
                    if let Some(n) = self.object_of(self.part(name)?)
                        && !out.contains(&n)
                    {
                        out.push(n);
                    }
                }
                Ok(labels(&out))
            }
            "task_parts" => {
                let whole = text.contains("close-up of the scene");
                self.whole
                    .store(whole, std::sync::atomic::Ordering::Relaxed);
                let n = if whole { 0 } else { object_in_question()? };
                let parts = if whole {
                    self.parts_all()?
                } else {
                    self.parts_of(n)?
                };
                let mut out = Vec::new();
                for name in &self.task.task_parts {
                    let m = self.part(name)?;
                    if (whole || self.object_of(m) == Some(n))
                        && let Some(k) =
                            best_overlap(parts.iter().enumerate().map(|(k, p)| (k + 1, p)), m)
                        && !out.contains(&k)
                    {
                        out.push(k);
                    }
                }
                Ok(labels(&out))
            }
            "constraints" => self.constraints(&text),
            other => Err(format!("the oracle does not answer '{other}' questions")),
        }
    }

    /// Fills the constraint template from the element list of the question.
    fn constraints(&self, text: &str) -> Result<String, String> {
        let mut answer = self.task.constraints.clone();
        for line in text.lines() {
            // "Vector 2: part 1 of object 3 (...)"
            let Some((label, rest)) = line.split_once(": part ") else {
                continue;
            };
            let Some(id) = label.split_whitespace().nth(1) else {
                continue;
            };
            let (Some(part), Some(object)) = (
                rest.split_whitespace()
                    .next()
                    .and_then(|s| s.parse::<usize>().ok()),
                number_after(rest, "of object "),
            ) else {
                continue;
            };
            let parts = if self.whole.load(std::sync::atomic::Ordering::Relaxed) {
                self.parts_all()?
            } else {
                self.parts_of(object)?
            };
            let Some(mask) = part.checked_sub(1).and_then(|k| parts.get(k)) else {
                continue;
            };
            // The ground-truth part this element shows.
            let Some(name) = self
                .task
                .task_parts
                .iter()
                .filter_map(|n| self.part(n).ok().map(|m| (n, m.and(mask).count())))
                .filter(|(_, c)| *c > 0)
                .max_by_key(|(_, c)| *c)
                .map(|(n, _)| n.clone())
            else {
                continue;
            };
            answer = answer
                .replace(&format!("{{{name}.id}}"), id)
                .replace(&format!("{{{name}}}"), label.trim());
        }
        if let Some(start) = answer.find('{')
            && let Some(len) = answer[start..].find('}')
        {
            return Err(format!(
                "the constraint template's {} matches no element of the question",
                &answer[start..start + len + 1]
            ));
        }
        Ok(format!(
            "Analysis: written from the ground truth.\n{answer}"
        ))
    }
}

/// The number right after the first `prefix` that is followed by a digit.
fn number_after(text: &str, prefix: &str) -> Option<usize> {
    text.match_indices(prefix).find_map(|(i, _)| {
        let digits: String = text[i + prefix.len()..]
            .chars()
            .take_while(char::is_ascii_digit)
            .collect();
        digits.parse().ok()
    })
}

fn best_overlap<'a>(
    candidates: impl Iterator<Item = (usize, &'a Mask)>,
    target: &Mask,
) -> Option<usize> {
    candidates
        .map(|(n, m)| (n, m.and(target).count()))
        .filter(|(_, c)| *c > 0)
        .max_by_key(|(n, c)| (*c, std::cmp::Reverse(*n)))
        .map(|(n, _)| n)
}

/// An oracle for `task` on `view`: a [`Scripted`] client answering from the ground-truth `parts`
/// (one segment per named part, full image size). `settings` must be the grasping settings the
/// pipeline runs with, so that the oracle sees the same marks.
///
/// # Errors
/// [`VlmError::Scripted`] when the view has no objects to mark.
pub fn oracle(
    view: &View,
    settings: &GraspSettings,
    parts: Vec<Segment>,
    task: OracleTask,
) -> Result<Scripted, VlmError> {
    let objects = object_marks(
        view,
        &settings.objects,
        &settings.grounding,
        &settings.som,
        Stage::GraspObject,
    )
    .map_err(|e| VlmError::Scripted {
        reason: e.to_string(),
    })?;
    let truth = Arc::new(Truth {
        view: view.clone(),
        settings: settings.clone(),
        parts,
        task,
        objects,
        whole: std::sync::atomic::AtomicBool::new(false),
    });
    Ok(Scripted::new("oracle", move |req, _| {
        truth
            .answer(req)
            .map(|t| Reply::text(t, "oracle"))
            .map_err(|reason| VlmError::Scripted { reason })
    }))
}
