//! Set-of-Mark grounding shared by both modules: numbered object marks on the whole view, then
//! numbered part marks on a crop around one object, with the masks mapped back to the full image.
//!
//! The object segmenter over-segments on purpose (it splits by colour and at depth jumps), so
//! one physical object can come out as several pieces: a hammer's wooden handle and steel head.
//! Pieces whose 3D points come within [`GroundingSettings::merge_distance`] of each other where
//! they meet in the image are merged into one object for the coarse question; at the fine level
//! each piece is split further by the part segmenter, and the parts of all its pieces are the
//! object's parts.

use copa_geom::mask::Mask;
use copa_perception::segment::{
    ObjectSegmentation, ObjectSegmenter, ObjectSettings, PartSegmenter, PartSettings, Segment,
    Segmenter,
};
use copa_perception::som::{Crop, Mark, SomSettings, draw_marks, number_segments};

use crate::error::{PipelineError, Stage};
use crate::view::View;

/// Settings of the grounding step beyond the segmenters'.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundingSettings {
    /// Pieces closer than this in 3D where they touch in the image are one object (metres).
    pub merge_distance: f64,
    /// Width of the band around each piece searched for touching pieces (pixels).
    pub touch_band: usize,
}

impl Default for GroundingSettings {
    fn default() -> Self {
        GroundingSettings {
            merge_distance: 0.02,
            touch_band: 3,
        }
    }
}

/// Part-level crops shorter than this (pixels) are enlarged by a whole factor before the marks
/// are drawn.
pub const MIN_CROP_SIDE: u32 = 320;

/// Objects of a view, numbered.
#[derive(Debug, Clone)]
pub struct ObjectMarks {
    /// The segmentation (table and the segmenter's pieces).
    pub scene: ObjectSegmentation,
    /// The objects' marks (1 = largest); each mask is the union of its pieces.
    pub marks: Vec<Mark>,
    /// The pieces of each mark (`pieces[k]` belongs to `marks[k]`).
    pub pieces: Vec<Vec<Segment>>,
    /// The Set-of-Mark image.
    pub image: image::RgbImage,
}

impl ObjectMarks {
    /// The mark with number `n`.
    #[must_use]
    pub fn get(&self, n: usize) -> Option<&Mark> {
        self.marks.iter().find(|m| m.number == n)
    }

    /// The pieces of mark `n`.
    #[must_use]
    pub fn pieces_of(&self, n: usize) -> &[Segment] {
        self.marks
            .iter()
            .position(|m| m.number == n)
            .and_then(|k| self.pieces.get(k))
            .map_or(&[], Vec::as_slice)
    }
}

/// Whether two pieces touch: some pixel of `b` within the band around `a` lies within
/// `distance` (3D) of a point of `a` in that band.
fn touching(view: &View, a: &Mask, b: &Mask, g: &GroundingSettings) -> bool {
    let k = 2 * g.touch_band + 1;
    let zone = a.dilate(k).and(&b.dilate(k));
    if zone.is_empty() {
        return false;
    }
    let pts = view.cloud.points();
    let w = view.cloud.width();
    let near = |m: &Mask| -> Vec<nalgebra::Point3<f64>> {
        zone.pixels()
            .filter(|&(u, v)| m.get(u, v))
            .filter_map(|(u, v)| pts.get(v * w + u).copied())
            .filter(copa_geom::cloud::is_finite)
            .collect()
    };
    let (pa, pb) = (near(a), near(b));
    let d2 = g.merge_distance * g.merge_distance;
    pa.iter()
        .any(|p| pb.iter().any(|q| (p - q).norm_squared() <= d2))
}

/// Groups touching pieces (union-find over touching pairs), in the pieces' order.
fn group_pieces(view: &View, pieces: &[Segment], g: &GroundingSettings) -> Vec<Vec<usize>> {
    let n = pieces.len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    // Pieces whose boxes are farther apart than the band (twice, one per piece) cannot touch.
    let boxes: Vec<_> = pieces.iter().map(|p| p.mask.bounding_box()).collect();
    let r = 2 * g.touch_band;
    let near = |i: usize, j: usize| match (boxes[i], boxes[j]) {
        (Some(a), Some(b)) => !(a.0 > b.2 + r || b.0 > a.2 + r || a.1 > b.3 + r || b.1 > a.3 + r),
        _ => false,
    };
    for i in 0..n {
        for j in i + 1..n {
            if near(i, j) && touching(view, &pieces[i].mask, &pieces[j].mask, g) {
                let (a, b) = (root(&mut parent, i), root(&mut parent, j));
                parent[a.max(b)] = a.min(b);
            }
        }
    }
    let mut groups: Vec<Vec<usize>> = Vec::new();
    let mut index_of = vec![usize::MAX; n];
    for i in 0..n {
        let r = root(&mut parent, i);
        if index_of[r] == usize::MAX {
            index_of[r] = groups.len();
            groups.push(Vec::new());
        }
        groups[index_of[r]].push(i);
    }
    groups
}

/// Segments the objects of a view and draws their marks.
///
/// # Errors
/// [`PipelineError::Component`] for invalid settings; [`PipelineError::NothingFound`] when no
/// object stands out of the table.
pub fn object_marks(
    view: &View,
    settings: &ObjectSettings,
    grounding: &GroundingSettings,
    som: &SomSettings,
    stage: Stage,
) -> Result<ObjectMarks, PipelineError> {
    let segmenter =
        ObjectSegmenter::new(*settings).map_err(|e| PipelineError::component(stage, e))?;
    let scene = match &view.robot {
        Some(robot) => segmenter.segment_scene_held(&view.input(None), robot),
        None => segmenter.segment_scene(&view.input(None)),
    }
    .map_err(|e| PipelineError::component(stage, e))?;
    if scene.objects.is_empty() {
        let detail = match &scene.table {
            Some(t) => format!(
                " (the table plane holds {:.0}% of the points; nothing stands above it)",
                t.inlier_fraction * 100.0
            ),
            None => " (no table plane either: is the depth empty?)".to_owned(),
        };
        return Err(PipelineError::NothingFound {
            stage,
            what: "objects",
            detail,
        });
    }
    let groups = group_pieces(view, &scene.objects, grounding);
    let merged: Vec<Segment> = groups
        .iter()
        .enumerate()
        .map(|(k, g)| {
            let mask = g.iter().map(|&i| &scene.objects[i].mask).fold(
                Mask::new(view.cloud.width(), view.cloud.height()),
                |acc, m| acc.or(m),
            );
            Segment::new(format!("object_{}", k + 1), mask)
        })
        .collect();
    let marks = number_segments(&merged);
    let pieces = marks
        .iter()
        .map(|m| {
            let k = merged.iter().position(|s| s.name == m.name).unwrap_or(0);
            groups[k]
                .iter()
                .map(|&i| scene.objects[i].clone())
                .collect()
        })
        .collect();
    let image =
        draw_marks(&view.rgb, &marks, som).map_err(|e| PipelineError::component(stage, e))?;
    Ok(ObjectMarks {
        scene,
        marks,
        pieces,
        image,
    })
}

/// Parts of one object, numbered on a crop around it.
#[derive(Debug, Clone)]
pub struct PartMarks {
    /// The crop (maps crop pixels to full-image pixels and back).
    pub crop: Option<Crop>,
    /// The parts with full-image masks, in mark order (index `k` is mark `k + 1`).
    pub parts: Vec<Segment>,
    /// The Set-of-Mark image (the crop, or the whole view without a crop).
    pub image: image::RgbImage,
}

impl PartMarks {
    /// The full-image mask of part mark `n`.
    #[must_use]
    pub fn mask(&self, n: usize) -> Option<&Mask> {
        n.checked_sub(1)
            .and_then(|k| self.parts.get(k))
            .map(|s| &s.mask)
    }
}

/// Splits each of `pieces` into parts and draws the marks of all of them on a crop with `margin`
/// around their union (a fraction of its size; an infinite margin draws on the whole view).
///
/// A piece the part segmenter cannot split is one part (its whole mask).
///
/// # Errors
/// [`PipelineError::Component`] for invalid settings; [`PipelineError::NothingFound`] when no
/// part has any pixel.
pub fn part_marks(
    view: &View,
    pieces: &[Segment],
    settings: &PartSettings,
    som: &SomSettings,
    margin: f64,
    stage: Stage,
) -> Result<PartMarks, PipelineError> {
    let segmenter =
        PartSegmenter::new(*settings).map_err(|e| PipelineError::component(stage, e))?;
    let mut found = Vec::new();
    for piece in pieces {
        let parts = segmenter
            .segment(&view.input(Some(&piece.mask)))
            .map_err(|e| PipelineError::component(stage, e))?;
        let before = found.len();
        for p in parts {
            found.push(Segment::new(format!("{}_{}", piece.name, p.name), p.mask));
        }
        if found.len() == before && piece.pixels > 0 {
            found.push(piece.clone());
        }
    }
    let union = pieces.iter().fold(
        Mask::new(view.cloud.width(), view.cloud.height()),
        |acc, p| acc.or(&p.mask),
    );
    let region = Some(&union);
    if found.is_empty() {
        return Err(PipelineError::NothingFound {
            stage,
            what: "parts",
            detail: String::new(),
        });
    }
    // Number on the full image first, so mark k is parts[k - 1] in both images.
    let full_marks = number_segments(&found);
    let parts: Vec<Segment> = full_marks
        .iter()
        .map(|m| Segment::new(m.name.clone(), m.mask.clone()))
        .collect();
    // An infinite margin means no crop: the marks go on the whole view.
    let crop = if margin.is_finite() {
        region.and_then(|r| Crop::around(r, margin))
    } else {
        None
    };
    let image = match &crop {
        Some(c) => {
            // Small crops are enlarged (whole pixels) so the model sees the parts and numbers.
            let img = c.image(&view.rgb);
            let short = img.width().min(img.height()).max(1);
            let scale = MIN_CROP_SIDE.div_ceil(short).clamp(1, 8);
            let img = if scale > 1 {
                image::imageops::resize(
                    &img,
                    img.width() * scale,
                    img.height() * scale,
                    image::imageops::FilterType::Triangle,
                )
            } else {
                img
            };
            let s = scale as usize;
            let cropped: Vec<Mark> = full_marks
                .iter()
                .map(|m| {
                    let small = c.mask(&m.mask);
                    let mask = if s > 1 {
                        Mask::from_fn(small.width() * s, small.height() * s, |u, v| {
                            small.get(u / s, v / s)
                        })
                    } else {
                        small
                    };
                    let anchor = mask.deepest_point().unwrap_or((0, 0));
                    Mark {
                        anchor,
                        mask,
                        ..m.clone()
                    }
                })
                .collect();
            draw_marks(&img, &cropped, som)
        }
        None => draw_marks(&view.rgb, &full_marks, som),
    }
    .map_err(|e| PipelineError::component(stage, e))?;
    Ok(PartMarks { crop, parts, image })
}
