//! Segmentation: the [`Segmenter`] trait, the geometric object and part segmenters.
//!
//! Both segmenters work on the organised cloud, so neighbourhoods are pixel neighbourhoods and no
//! spatial index is needed:
//! - [`ObjectSegmenter`]: RANSAC table plane, then region growing over the pixels above it (two
//!   neighbouring pixels join when their 3D points are closer than a tolerance). A cluster is an
//!   object on the table when the table encloses it in the image (it does not reach the image
//!   border through pixels that are not table) and it comes down to the table or rests on an
//!   object that does; this leaves out a robot's grippers reaching into view and clutter beyond
//!   the table's edge. Then, optionally, a colour split of clusters that hold two differently
//!   coloured objects touching each other.
//! - [`PartSegmenter`]: an object mask is cut into cells of a few pixels (a grid of supervoxels); each
//!   cell gets a centroid and a normal, neighbouring cells are merged unless the edge between them is
//!   concave (locally-convex connected patches), so a hammer's handle and head come apart where the
//!   handle meets the head. An elongated object that stays in one piece is then cut across its
//!   main axis where its width or height changes ([`AxisSplit`]): a flashlight's body and head.

// Grid code indexes several parallel arrays by cell or pixel; index loops read best there.
#![allow(clippy::needless_range_loop)]

use std::collections::VecDeque;

use copa_geom::cloud::OrganizedCloud;
use copa_geom::fit::{Plane, RansacSettings, ransac_plane};
use copa_geom::mask::Mask;
use nalgebra::{Point3, Vector3};
use serde::Serialize;

use crate::PerceptionError;
use crate::error::positive;

/// What a segmenter looks at: one camera view with its colour image and world-frame cloud.
#[derive(Debug, Clone, Copy)]
pub struct SceneInput<'a> {
    /// The colour image, registered to the cloud (same size).
    pub rgb: &'a image::RgbImage,
    /// The organised world-frame cloud (one point per pixel, NaN without a reading).
    pub cloud: &'a OrganizedCloud,
    /// The camera centre in the world frame (normals are turned toward it).
    pub viewpoint: Point3<f64>,
    /// Only pixels of this mask are segmented (for example one object, for the part level).
    pub region: Option<&'a Mask>,
}

impl SceneInput<'_> {
    /// Checks that the image, cloud and region have the same size.
    pub fn validate(&self) -> Result<(), PerceptionError> {
        let (w, h) = (self.cloud.width(), self.cloud.height());
        if (self.rgb.width() as usize, self.rgb.height() as usize) != (w, h) {
            return Err(PerceptionError::Size {
                what: "colour image vs cloud".into(),
                expected: format!("{w}x{h}"),
                got: format!("{}x{}", self.rgb.width(), self.rgb.height()),
            });
        }
        if let Some(r) = self.region
            && (r.width(), r.height()) != (w, h)
        {
            return Err(PerceptionError::Size {
                what: "region mask vs cloud".into(),
                expected: format!("{w}x{h}"),
                got: format!("{}x{}", r.width(), r.height()),
            });
        }
        Ok(())
    }

    fn in_region(&self, i: usize) -> bool {
        self.region.is_none_or(|r| r.data()[i])
    }
}

/// One segmented region.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    /// A name: `object_3`, `part_1`, or the imported mask's name.
    pub name: String,
    /// The region's pixels (full image size).
    pub mask: Mask,
    /// Number of set pixels in `mask`.
    pub pixels: usize,
}

impl Segment {
    /// A segment from a name and a mask (the pixel count is computed).
    pub fn new(name: impl Into<String>, mask: Mask) -> Segment {
        let pixels = mask.count();
        Segment {
            name: name.into(),
            mask,
            pixels,
        }
    }
}

/// Anything that cuts a view into regions: the geometric segmenters here, imported SAM masks, or a
/// learned model a user plugs in.
pub trait Segmenter {
    /// The regions found in `input` (within `input.region` if set), largest first.
    ///
    /// # Errors
    /// Input of mismatched sizes or invalid settings; finding nothing is an empty list.
    fn segment(&self, input: &SceneInput<'_>) -> Result<Vec<Segment>, PerceptionError>;
}

/// Settings of [`ObjectSegmenter`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ObjectSettings {
    /// Table plane RANSAC (threshold 7.5 mm as in the reference).
    #[serde(skip)]
    pub ransac: RansacSettings,
    /// The table plane is fitted on every n-th pixel in both directions (1 = all pixels).
    pub ransac_stride: usize,
    /// Points less than this far above the table (metres) belong to the table.
    pub min_height: f64,
    /// Points more than this far above the table (metres) are ignored.
    pub max_height: f64,
    /// Two neighbouring pixels join one cluster when their points are closer than this (metres).
    pub cluster_tolerance: f64,
    /// Neighbourhood radius on the pixel grid (Chebyshev, pixels); 2 bridges single missing readings.
    pub reach: usize,
    /// Clusters with fewer pixels are dropped.
    pub min_pixels: usize,
    /// Clusters that do not come down to the table are not objects on it (a robot's gripper
    /// hovering above it): a cluster is dropped when the 2nd percentile of its heights above the
    /// table exceeds this (metres), unless it rests on a cluster that does come down (an object on
    /// another, see `min_resting_pixels`).
    pub max_base_height: f64,
    /// A cluster rests on another that stands on the table when at least this many of its pixels
    /// lie within `4 * (reach + 1)` pixels of the other's, and the other's top (98th percentile
    /// of its heights) reaches this one's base (2nd percentile) within `max_base_height`.
    pub min_resting_pixels: usize,
    /// Objects on a table are enclosed by it in the image. Flooding from the image border through
    /// every pixel that is not table (within the RANSAC threshold of the plane), a cluster is
    /// dropped when less than this fraction of its pixels is out of the flood's reach: a robot's
    /// gripper reaching into view, things beyond the table's edge, objects cut by the image
    /// border (0 = no test).
    pub min_enclosed_fraction: f64,
    /// Split a cluster by colour when it holds two large regions of different chromaticity.
    pub colour_split: bool,
    /// Largest chromaticity difference (`rgb / (r + g + b)`, Euclidean) inside one colour region.
    pub colour_tolerance: f64,
    /// A colour region must hold at least this fraction of its cluster to split it off.
    pub colour_min_fraction: f64,
    /// Side of the square closing applied to each mask to fill holes of missing depth (0 = none).
    pub close: usize,
    /// Pixels whose distance from the camera differs from a neighbour's (8-neighbourhood) by more
    /// than this (metres) sit on a depth edge; they are not clustered (0 = keep them). Depth
    /// sensors return mixed readings between the two sides of an edge ("flying pixels") that would
    /// otherwise chain a hovering object down to the table.
    pub max_range_jump: f64,
}

impl Default for ObjectSettings {
    fn default() -> Self {
        ObjectSettings {
            ransac: RansacSettings::table(),
            ransac_stride: 3,
            min_height: 0.008,
            max_height: 0.5,
            cluster_tolerance: 0.008,
            reach: 2,
            min_pixels: 150,
            max_base_height: 0.03,
            min_resting_pixels: 20,
            min_enclosed_fraction: 0.5,
            colour_split: true,
            colour_tolerance: 0.06,
            colour_min_fraction: 0.15,
            close: 3,
            max_range_jump: 0.0,
        }
    }
}

impl ObjectSettings {
    /// Checks ranges.
    pub fn validate(&self) -> Result<(), PerceptionError> {
        self.ransac.validate()?;
        positive("ObjectSettings::cluster_tolerance", self.cluster_tolerance)?;
        positive("ObjectSettings::colour_tolerance", self.colour_tolerance)?;
        positive("ObjectSettings::max_base_height", self.max_base_height)?;
        if !(self.min_height.is_finite() && self.max_height > self.min_height) {
            return Err(PerceptionError::InvalidParameter {
                what: "ObjectSettings::max_height".into(),
                value: self.max_height,
                why: format!("must exceed min_height = {}", self.min_height),
            });
        }
        if self.reach == 0 || self.reach > 8 {
            return Err(PerceptionError::InvalidParameter {
                what: "ObjectSettings::reach".into(),
                value: self.reach as f64,
                why: "must be 1..=8 pixels".into(),
            });
        }
        for (what, value) in [
            ("ObjectSettings::max_range_jump", self.max_range_jump),
            (
                "ObjectSettings::min_enclosed_fraction",
                self.min_enclosed_fraction,
            ),
        ] {
            if !(value.is_finite() && value >= 0.0) || (what.ends_with("fraction") && value > 1.0) {
                return Err(PerceptionError::InvalidParameter {
                    what: what.into(),
                    value,
                    why: "must be finite and not negative (a fraction at most 1)".into(),
                });
            }
        }
        if !(0.0..=0.5).contains(&self.colour_min_fraction) {
            return Err(PerceptionError::InvalidParameter {
                what: "ObjectSettings::colour_min_fraction".into(),
                value: self.colour_min_fraction,
                why: "must be in [0, 0.5]".into(),
            });
        }
        Ok(())
    }
}

/// The table found by [`ObjectSegmenter::segment_scene`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Table {
    /// The plane, normal turned toward the camera.
    pub plane: Plane,
    /// Fraction of the valid points (in the region) within the RANSAC threshold.
    pub inlier_fraction: f64,
    /// RMS distance of the inliers, metres.
    pub rms: f64,
}

/// Objects and the table they stand on.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectSegmentation {
    /// The table plane; `None` when the view holds fewer than 3 points.
    pub table: Option<Table>,
    /// The objects above the table, largest first, named `object_1`, `object_2`, ...
    pub objects: Vec<Segment>,
}

/// Geometric object segmentation: table removal, Euclidean clustering, colour split.
#[derive(Debug, Clone, Default)]
pub struct ObjectSegmenter {
    /// The settings.
    pub settings: ObjectSettings,
}

impl ObjectSegmenter {
    /// A segmenter with validated settings.
    pub fn new(settings: ObjectSettings) -> Result<ObjectSegmenter, PerceptionError> {
        settings.validate()?;
        Ok(ObjectSegmenter { settings })
    }

    /// Finds the table and the objects above it.
    pub fn segment_scene(
        &self,
        input: &SceneInput<'_>,
    ) -> Result<ObjectSegmentation, PerceptionError> {
        self.segment_scene_with(input, None)
    }

    /// Finds the table and the objects above it in a view where a robot holds things: `holder`
    /// marks the robot's pixels (for example from
    /// [`ArmModel`](crate::arm::ArmModel)). Those pixels are left out like pixels outside the
    /// region (they count as table for the enclosure test, and belong to no object), and a
    /// cluster next to them counts as held up, like one resting on a standing object (at least
    /// `min_resting_pixels` of its pixels within `4 * (reach + 1)` pixels of the holder): an
    /// object lifted in the gripper stays an object.
    ///
    /// # Errors
    /// As [`ObjectSegmenter::segment_scene`], and a `holder` of another size than the image.
    pub fn segment_scene_held(
        &self,
        input: &SceneInput<'_>,
        holder: &Mask,
    ) -> Result<ObjectSegmentation, PerceptionError> {
        self.segment_scene_with(input, Some(holder))
    }

    fn segment_scene_with(
        &self,
        input: &SceneInput<'_>,
        holder: Option<&Mask>,
    ) -> Result<ObjectSegmentation, PerceptionError> {
        let region;
        let input = &match holder {
            Some(hm) => {
                if (hm.width(), hm.height()) != (input.cloud.width(), input.cloud.height()) {
                    return Err(PerceptionError::Size {
                        what: "holder mask vs cloud".into(),
                        expected: format!("{}x{}", input.cloud.width(), input.cloud.height()),
                        got: format!("{}x{}", hm.width(), hm.height()),
                    });
                }
                let free = hm.not();
                region = match input.region {
                    Some(r) => r.and(&free),
                    None => free,
                };
                SceneInput {
                    region: Some(&region),
                    ..*input
                }
            }
            None => *input,
        };
        self.settings.validate()?;
        input.validate()?;
        let s = &self.settings;
        let cloud = input.cloud;
        let (w, h) = (cloud.width(), cloud.height());
        let points = cloud.points();
        let nan = Point3::new(f64::NAN, f64::NAN, f64::NAN);
        let usable: Vec<Point3<f64>> = (0..w * h)
            .map(|i| if input.in_region(i) { points[i] } else { nan })
            .collect();
        let valid = usable.iter().filter(|p| p.x.is_finite()).count();
        // The plane is fitted on every `ransac_stride`-th pixel in both directions (the table has
        // hundreds of thousands of points; a quarter of them pins the plane just as well); inliers
        // are then counted on every pixel.
        let k = s.ransac_stride.max(1);
        let sample: Vec<Point3<f64>> = (0..h)
            .step_by(k)
            .flat_map(|v| (0..w).step_by(k).map(move |u| v * w + u))
            .map(|i| usable[i])
            .collect();
        let fit = match ransac_plane(&sample, &s.ransac) {
            Ok(fit) => fit,
            Err(copa_geom::GeomError::TooFewPoints { .. }) => {
                return Ok(ObjectSegmentation {
                    table: None,
                    objects: Vec::new(),
                });
            }
            Err(e) => return Err(e.into()),
        };
        let plane = fit.plane.oriented_towards(&input.viewpoint);
        // Heights above the plane (NaN without a reading or outside the region).
        let (normal, offset) = (plane.normal.into_inner(), plane.d);
        let heights: Vec<f64> = usable
            .iter()
            .map(|p| normal.dot(&p.coords) + offset)
            .collect();
        let (mut inliers, mut ss) = (0usize, 0.0);
        for &d in &heights {
            if d.abs() <= s.ransac.threshold {
                inliers += 1;
                ss += d * d;
            }
        }
        let table = Table {
            plane,
            inlier_fraction: inliers as f64 / valid.max(1) as f64,
            rms: if inliers > 0 {
                (ss / inliers as f64).sqrt()
            } else {
                0.0
            },
        };
        let above: Vec<bool> = heights
            .iter()
            .map(|&d| d > s.min_height && d < s.max_height)
            .collect();
        let mut candidate = above.clone();
        if s.max_range_jump > 0.0 {
            drop_range_jumps(
                w,
                h,
                &usable,
                &input.viewpoint,
                s.max_range_jump,
                &mut candidate,
            );
        }
        let (labels, count) = grow_regions(w, h, &candidate, s.reach, |a, b| {
            (points[a] - points[b]).norm_squared() < s.cluster_tolerance * s.cluster_tolerance
        });
        let mut clusters: Vec<Vec<usize>> = vec![Vec::new(); count];
        for (i, &l) in labels.iter().enumerate() {
            if l != usize::MAX {
                clusters[l].push(i);
            }
        }
        let clusters: Vec<Vec<usize>> = clusters
            .into_iter()
            .filter(|c| c.len() >= s.min_pixels)
            .collect();
        let keep = self.on_the_table(input, &heights, &clusters, holder);
        let mut clusters: Vec<Vec<usize>> = clusters
            .into_iter()
            .zip(keep)
            .filter_map(|(c, k)| k.then_some(c))
            .collect();
        // The objects take back their pixels on depth edges (their outlines), where those join
        // them within the cluster tolerance.
        let (reclaimed, _) = if s.max_range_jump <= 0.0 {
            (Vec::new(), ())
        } else {
            let mut owner = vec![usize::MAX; w * h];
            let mut queue = VecDeque::new();
            for (k, c) in clusters.iter().enumerate() {
                for &i in c {
                    owner[i] = k;
                    queue.push_back(i);
                }
            }
            let r = s.reach as i64;
            let tol2 = s.cluster_tolerance * s.cluster_tolerance;
            while let Some(i) = queue.pop_front() {
                let (u, v) = ((i % w) as i64, (i / w) as i64);
                for nv in (v - r).max(0)..=(v + r).min(h as i64 - 1) {
                    for nu in (u - r).max(0)..=(u + r).min(w as i64 - 1) {
                        let j = nv as usize * w + nu as usize;
                        if above[j]
                            && !candidate[j]
                            && owner[j] == usize::MAX
                            && (points[i] - points[j]).norm_squared() < tol2
                        {
                            owner[j] = owner[i];
                            queue.push_back(j);
                        }
                    }
                }
            }
            (owner, ())
        };
        for (i, &o) in reclaimed.iter().enumerate() {
            if o != usize::MAX && !candidate[i] {
                clusters[o].push(i);
            }
        }
        let mut regions = Vec::new();
        for cluster in clusters {
            if s.colour_split {
                regions.extend(colour_split(w, h, input.rgb, &cluster, s));
            } else {
                regions.push(cluster);
            }
        }
        let mut masks: Vec<Mask> = regions
            .into_iter()
            .map(|px| {
                let mut m = Mask::new(w, h);
                for i in px {
                    m.set(i % w, i / w, true);
                }
                match crate::som::Crop::around(&m, 0.0) {
                    Some(c) if s.close > 1 => {
                        let c = c.grown(s.close, w, h);
                        c.uncrop(&c.mask(&m).close(s.close), w, h)
                    }
                    _ => m,
                }
            })
            .collect();
        masks.sort_by_key(|m| std::cmp::Reverse(m.count()));
        let objects = masks
            .into_iter()
            .enumerate()
            .map(|(k, m)| Segment::new(format!("object_{}", k + 1), m))
            .collect();
        Ok(ObjectSegmentation {
            table: Some(table),
            objects,
        })
    }
}

impl ObjectSegmenter {
    /// Which clusters are objects on the table (see [`ObjectSettings::min_enclosed_fraction`] and
    /// [`ObjectSettings::max_base_height`]).
    fn on_the_table(
        &self,
        input: &SceneInput<'_>,
        heights: &[f64],
        clusters: &[Vec<usize>],
        holder: Option<&Mask>,
    ) -> Vec<bool> {
        let s = &self.settings;
        let cloud = input.cloud;
        let (w, h) = (cloud.width(), cloud.height());
        // Enclosure: flood from the image border through everything that is not table; pixels
        // outside the region count as table.
        let enclosed: Option<Vec<bool>> = (s.min_enclosed_fraction > 0.0).then(|| {
            let open: Vec<bool> = (0..w * h)
                .map(|i| {
                    let d = heights[i].abs();
                    input.in_region(i) && (d.is_nan() || d > s.ransac.threshold)
                })
                .collect();
            let mut outside = vec![false; w * h];
            let mut queue = VecDeque::new();
            for i in (0..w)
                .chain((h - 1) * w..h * w)
                .chain((0..h).flat_map(|v| [v * w, v * w + w - 1]))
            {
                if open[i] && !outside[i] {
                    outside[i] = true;
                    queue.push_back(i);
                }
            }
            while let Some(i) = queue.pop_front() {
                let (u, v) = (i % w, i / w);
                let mut visit = |j: usize| {
                    if open[j] && !outside[j] {
                        outside[j] = true;
                        queue.push_back(j);
                    }
                };
                if u > 0 {
                    visit(i - 1);
                }
                if u + 1 < w {
                    visit(i + 1);
                }
                if v > 0 {
                    visit(i - w);
                }
                if v + 1 < h {
                    visit(i + w);
                }
            }
            outside.iter().map(|o| !o).collect()
        });
        let mut keep: Vec<bool> = clusters
            .iter()
            .map(|c| {
                enclosed.as_ref().is_none_or(|e| {
                    c.iter().filter(|&&i| e[i]).count() as f64
                        >= s.min_enclosed_fraction * c.len() as f64
                })
            })
            .collect();
        // Standing on the table: the 2nd percentile of the heights is near it.
        let (base, top): (Vec<f64>, Vec<f64>) = clusters
            .iter()
            .map(|c| {
                let mut hs: Vec<f64> = c.iter().map(|&i| heights[i]).collect();
                let n = hs.len() - 1;
                let low = *hs.select_nth_unstable_by(n / 50, f64::total_cmp).1;
                let high = *hs.select_nth_unstable_by(n - n / 50, f64::total_cmp).1;
                (low, high)
            })
            .unzip();
        let mut standing: Vec<bool> = base.iter().map(|b| *b <= s.max_base_height).collect();
        // Resting on a standing object: enough pixels next to its pixels in the image, and that
        // object reaching up to this one's base; repeated until nothing changes.
        let mut owner = vec![usize::MAX; w * h];
        for (k, c) in clusters.iter().enumerate() {
            for &i in c {
                owner[i] = k;
            }
        }
        let r = 2 * (s.reach + 1) as i64;
        // Held up by the robot: enough pixels next to the holder's pixels.
        if let Some(hm) = holder {
            let near = hm.dilate(2 * r as usize + 1);
            for (k, c) in clusters.iter().enumerate() {
                if !standing[k] {
                    let next = c.iter().filter(|&&i| near.data()[i]).count();
                    standing[k] = next >= s.min_resting_pixels;
                }
            }
        }
        loop {
            let mut changed = false;
            for (k, c) in clusters.iter().enumerate() {
                if standing[k] || !keep[k] {
                    continue;
                }
                let holds = |o: usize| {
                    o != usize::MAX
                        && o != k
                        && standing[o]
                        && keep[o]
                        && top[o] >= base[k] - s.max_base_height
                };
                let mut touching = 0;
                'pixels: for &i in c {
                    let (u, v) = ((i % w) as i64, (i / w) as i64);
                    for nv in (v - r).max(0)..=(v + r).min(h as i64 - 1) {
                        for nu in (u - r).max(0)..=(u + r).min(w as i64 - 1) {
                            if holds(owner[nv as usize * w + nu as usize]) {
                                touching += 1;
                                continue 'pixels;
                            }
                        }
                    }
                }
                if touching >= s.min_resting_pixels {
                    standing[k] = true;
                    changed = true;
                }
            }
            if !changed {
                break;
            }
        }
        for (k, st) in keep.iter_mut().zip(&standing) {
            *k = *k && *st;
        }
        keep
    }
}

impl Segmenter for ObjectSegmenter {
    fn segment(&self, input: &SceneInput<'_>) -> Result<Vec<Segment>, PerceptionError> {
        Ok(self.segment_scene(input)?.objects)
    }
}

/// Clears `keep` at pixels whose range from `viewpoint` differs from one of their 8 neighbours'
/// by more than `jump`; neighbours without a reading do not count.
fn drop_range_jumps(
    w: usize,
    h: usize,
    points: &[Point3<f64>],
    viewpoint: &Point3<f64>,
    jump: f64,
    keep: &mut [bool],
) {
    let range: Vec<f64> = points.iter().map(|p| (p - viewpoint).norm()).collect();
    let mut edge = Vec::new();
    for v in 0..h {
        for u in 0..w {
            let i = v * w + u;
            if !keep[i] {
                continue;
            }
            let (u0, u1) = (u.saturating_sub(1), (u + 1).min(w - 1));
            let (v0, v1) = (v.saturating_sub(1), (v + 1).min(h - 1));
            // A neighbour without a reading gives NaN, and NaN comparisons are false.
            let jumps = (v0..=v1)
                .any(|nv| (u0..=u1).any(|nu| (range[i] - range[nv * w + nu]).abs() > jump));
            if jumps {
                edge.push(i);
            }
        }
    }
    for i in edge {
        keep[i] = false;
    }
}

/// Region growing on the pixel grid: pixels with `active` set are joined to neighbours within
/// Chebyshev distance `reach` for which `join` holds. Returns a label per pixel (`usize::MAX` for
/// inactive pixels) and the number of regions.
pub(crate) fn grow_regions(
    w: usize,
    h: usize,
    active: &[bool],
    reach: usize,
    join: impl Fn(usize, usize) -> bool,
) -> (Vec<usize>, usize) {
    let mut labels = vec![usize::MAX; w * h];
    let r = reach as i64;
    let mut queue = VecDeque::new();
    let mut next = 0;
    for seed in 0..w * h {
        if !active[seed] || labels[seed] != usize::MAX {
            continue;
        }
        labels[seed] = next;
        queue.push_back(seed);
        while let Some(i) = queue.pop_front() {
            let (u, v) = ((i % w) as i64, (i / w) as i64);
            for dv in -r..=r {
                for du in -r..=r {
                    let (nu, nv) = (u + du, v + dv);
                    if (du == 0 && dv == 0) || nu < 0 || nv < 0 || nu >= w as i64 || nv >= h as i64
                    {
                        continue;
                    }
                    let j = nv as usize * w + nu as usize;
                    if active[j] && labels[j] == usize::MAX && join(i, j) {
                        labels[j] = next;
                        queue.push_back(j);
                    }
                }
            }
        }
        next += 1;
    }
    (labels, next)
}

fn chroma(rgb: &image::RgbImage, i: usize, w: usize) -> [f64; 3] {
    let p = rgb.get_pixel((i % w) as u32, (i / w) as u32).0;
    let sum = f64::from(p[0]) + f64::from(p[1]) + f64::from(p[2]) + 30.0;
    [
        f64::from(p[0]) / sum,
        f64::from(p[1]) / sum,
        f64::from(p[2]) / sum,
    ]
}

/// Splits one geometric cluster into colour regions when it holds at least two large ones; the
/// remaining pixels go to the nearest large region (breadth-first through the cluster). Works on the
/// cluster's bounding box.
fn colour_split(
    w: usize,
    _h: usize,
    rgb: &image::RgbImage,
    cluster: &[usize],
    s: &ObjectSettings,
) -> Vec<Vec<usize>> {
    let (mut u0, mut v0, mut u1, mut v1) = (usize::MAX, usize::MAX, 0, 0);
    for &i in cluster {
        let (u, v) = (i % w, i / w);
        u0 = u0.min(u);
        v0 = v0.min(v);
        u1 = u1.max(u);
        v1 = v1.max(v);
    }
    let (bw, bh) = (u1 - u0 + 1, v1 - v0 + 1);
    let local = |i: usize| (i / w - v0) * bw + (i % w - u0);
    let global = |j: usize| (j / bw + v0) * w + (j % bw + u0);
    let mut active = vec![false; bw * bh];
    for &i in cluster {
        active[local(i)] = true;
    }
    let raw: Vec<[f64; 3]> = (0..bw * bh)
        .map(|j| {
            if active[j] {
                chroma(rgb, global(j), w)
            } else {
                [0.0; 3]
            }
        })
        .collect();
    // Chromaticity smoothed over the 3x3 neighbourhood inside the cluster, against sensor noise.
    let mut smooth = vec![[0.0f64; 3]; bw * bh];
    for j in (0..bw * bh).filter(|&j| active[j]) {
        let (u, v) = ((j % bw) as i64, (j / bw) as i64);
        let mut acc = [0.0; 3];
        let mut n = 0.0;
        for dv in -1..=1i64 {
            for du in -1..=1i64 {
                let (nu, nv) = (u + du, v + dv);
                if nu < 0 || nv < 0 || nu >= bw as i64 || nv >= bh as i64 {
                    continue;
                }
                let k = nv as usize * bw + nu as usize;
                if active[k] {
                    for c in 0..3 {
                        acc[c] += raw[k][c];
                    }
                    n += 1.0;
                }
            }
        }
        smooth[j] = acc.map(|a| a / n);
    }
    let tol2 = s.colour_tolerance * s.colour_tolerance;
    let (labels, count) = grow_regions(bw, bh, &active, 1, |a, b| {
        let (ca, cb) = (smooth[a], smooth[b]);
        (0..3).map(|k| (ca[k] - cb[k]).powi(2)).sum::<f64>() < tol2
    });
    let mut sizes = vec![0usize; count];
    for j in (0..bw * bh).filter(|&j| active[j]) {
        sizes[labels[j]] += 1;
    }
    let big = (s.colour_min_fraction * cluster.len() as f64)
        .ceil()
        .max(s.min_pixels as f64) as usize;
    let seeds: Vec<usize> = (0..count).filter(|&l| sizes[l] >= big).collect();
    if seeds.len() < 2 {
        return vec![cluster.to_vec()];
    }
    let mut owner = vec![usize::MAX; bw * bh];
    let mut queue = VecDeque::new();
    for j in (0..bw * bh).filter(|&j| active[j]) {
        if let Some(k) = seeds.iter().position(|&l| l == labels[j]) {
            owner[j] = k;
            queue.push_back(j);
        }
    }
    flood_owners(bw, bh, &active, &mut owner, queue);
    let mut out = vec![Vec::new(); seeds.len()];
    for j in (0..bw * bh).filter(|&j| active[j]) {
        if owner[j] != usize::MAX {
            out[owner[j]].push(global(j));
        }
    }
    out
}

/// Multi-source breadth-first fill: every active pixel without an owner takes the owner of the
/// nearest (4-connected path) owned pixel.
fn flood_owners(
    w: usize,
    h: usize,
    active: &[bool],
    owner: &mut [usize],
    mut queue: VecDeque<usize>,
) {
    while let Some(i) = queue.pop_front() {
        let (u, v) = (i % w, i / w);
        let mut visit = |j: usize| {
            if active[j] && owner[j] == usize::MAX {
                owner[j] = owner[i];
                queue.push_back(j);
            }
        };
        if u > 0 {
            visit(i - 1);
        }
        if u + 1 < w {
            visit(i + 1);
        }
        if v > 0 {
            visit(i - w);
        }
        if v + 1 < h {
            visit(i + w);
        }
    }
}

/// Settings of [`PartSegmenter`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PartSettings {
    /// Side of a cell (supervoxel) in pixels.
    pub cell: usize,
    /// Cells with fewer valid points are not used (their pixels join a neighbouring part).
    pub min_cell_points: usize,
    /// Neighbouring cells whose centroids are farther apart (metres) are never merged.
    pub max_gap: f64,
    /// Edges whose normals differ by less than this (radians) count as flat, even if concave.
    pub concavity_tolerance: f64,
    /// Parts with fewer pixels than this fraction of the object merge into their best neighbour.
    pub min_part_fraction: f64,
    /// When the convex merging leaves one part, split an elongated object where its thickness
    /// changes along its main axis (see [`AxisSplit`]).
    pub axis_split: bool,
    /// The rules of the split along the axis.
    pub axis: AxisSplit,
}

/// When [`PartSegmenter`] cuts an elongated object across its main axis.
///
/// The object's points are put in the frame of their principal axes: `s1` along the object (the
/// largest spread), `s2` across it, `s3` toward the camera. Along `s1`, the object is cut into
/// slices; each slice has a width (the 5th to 95th percentile of `s2`) and a top (the 90th
/// percentile of `s3`). The cut is the one step that best explains both profiles (least squares
/// of two constant pieces); it is made when the two pieces really differ.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AxisSplit {
    /// The object's length (2nd to 98th percentile of `s1`) must be at least this times its width.
    pub min_elongation: f64,
    /// Number of slices along the axis.
    pub slices: usize,
    /// Each piece must hold at least this fraction of the length.
    pub min_piece_fraction: f64,
    /// The wider piece's mean width over the narrower one's must reach this ratio, or the tops
    /// must differ by `min_top_step`.
    pub min_width_ratio: f64,
    /// Smallest difference of the two pieces' mean widths, metres.
    pub min_width_step: f64,
    /// Smallest difference of the two pieces' mean tops, metres.
    pub min_top_step: f64,
    /// The two-piece fit must leave at most this fraction of the profiles' variance.
    pub max_residual: f64,
}

impl Default for AxisSplit {
    fn default() -> Self {
        AxisSplit {
            min_elongation: 1.8,
            slices: 24,
            min_piece_fraction: 0.12,
            min_width_ratio: 1.3,
            min_width_step: 0.008,
            min_top_step: 0.006,
            max_residual: 0.4,
        }
    }
}

impl Default for PartSettings {
    fn default() -> Self {
        PartSettings {
            cell: 4,
            min_cell_points: 5,
            max_gap: 0.012,
            concavity_tolerance: 12f64.to_radians(),
            min_part_fraction: 0.06,
            axis_split: true,
            axis: AxisSplit::default(),
        }
    }
}

impl PartSettings {
    /// Checks ranges.
    pub fn validate(&self) -> Result<(), PerceptionError> {
        positive("PartSettings::max_gap", self.max_gap)?;
        positive(
            "PartSettings::concavity_tolerance",
            self.concavity_tolerance,
        )?;
        if self.cell == 0 || self.cell > 64 {
            return Err(PerceptionError::InvalidParameter {
                what: "PartSettings::cell".into(),
                value: self.cell as f64,
                why: "must be 1..=64 pixels".into(),
            });
        }
        if !(0.0..0.5).contains(&self.min_part_fraction) {
            return Err(PerceptionError::InvalidParameter {
                what: "PartSettings::min_part_fraction".into(),
                value: self.min_part_fraction,
                why: "must be in [0, 0.5)".into(),
            });
        }
        self.axis.validate()
    }
}

impl AxisSplit {
    /// Checks ranges.
    pub fn validate(&self) -> Result<(), PerceptionError> {
        positive("AxisSplit::min_elongation", self.min_elongation)?;
        positive("AxisSplit::min_width_ratio", self.min_width_ratio)?;
        positive("AxisSplit::min_width_step", self.min_width_step)?;
        positive("AxisSplit::min_top_step", self.min_top_step)?;
        positive("AxisSplit::max_residual", self.max_residual)?;
        if !(4..=1000).contains(&self.slices) {
            return Err(PerceptionError::InvalidParameter {
                what: "AxisSplit::slices".into(),
                value: self.slices as f64,
                why: "must be 4..=1000".into(),
            });
        }
        if !(self.min_piece_fraction > 0.0 && self.min_piece_fraction < 0.5) {
            return Err(PerceptionError::InvalidParameter {
                what: "AxisSplit::min_piece_fraction".into(),
                value: self.min_piece_fraction,
                why: "must be in (0, 0.5)".into(),
            });
        }
        Ok(())
    }
}

/// Geometric part segmentation by locally-convex merging of grid cells.
#[derive(Debug, Clone, Default)]
pub struct PartSegmenter {
    /// The settings.
    pub settings: PartSettings,
}

struct Cell {
    centroid: Vector3<f64>,
    normal: Vector3<f64>,
}

fn find(parent: &mut [usize], mut a: usize) -> usize {
    while parent[a] != a {
        parent[a] = parent[parent[a]];
        a = parent[a];
    }
    a
}

impl PartSegmenter {
    /// A segmenter with validated settings.
    pub fn new(settings: PartSettings) -> Result<PartSegmenter, PerceptionError> {
        settings.validate()?;
        Ok(PartSegmenter { settings })
    }
}

impl Segmenter for PartSegmenter {
    /// Parts of the region (usually one object's mask; the whole image without one), largest first,
    /// named `part_1`, `part_2`, ...
    fn segment(&self, input: &SceneInput<'_>) -> Result<Vec<Segment>, PerceptionError> {
        self.settings.validate()?;
        input.validate()?;
        let Some(region) = input.region else {
            return self.segment_all(input);
        };
        // Work on the region's bounding box only.
        let (w, h) = (input.cloud.width(), input.cloud.height());
        let Some(crop) = crate::som::Crop::around(region, 0.0) else {
            return Ok(Vec::new());
        };
        let crop = crop.grown(self.settings.cell, w, h);
        let cloud = crop.cloud(input.cloud);
        let mask = crop.mask(region);
        let rgb = crop.image(input.rgb);
        let local = SceneInput {
            rgb: &rgb,
            cloud: &cloud,
            viewpoint: input.viewpoint,
            region: Some(&mask),
        };
        Ok(self
            .segment_all(&local)?
            .into_iter()
            .map(|s| Segment::new(s.name, crop.uncrop(&s.mask, w, h)))
            .collect())
    }
}

impl PartSegmenter {
    fn segment_all(&self, input: &SceneInput<'_>) -> Result<Vec<Segment>, PerceptionError> {
        let s = &self.settings;
        let cloud = input.cloud;
        let (w, h) = (cloud.width(), cloud.height());
        let points = cloud.points();
        let active: Vec<bool> = (0..w * h)
            .map(|i| input.in_region(i) && points[i].x.is_finite())
            .collect();
        let total = active.iter().filter(|a| **a).count();
        if total == 0 {
            return Ok(Vec::new());
        }
        let (cw, ch) = (w.div_ceil(s.cell), h.div_ceil(s.cell));
        let cell_of = |i: usize| (i / w / s.cell) * cw + (i % w) / s.cell;
        let mut members: Vec<Vec<usize>> = vec![Vec::new(); cw * ch];
        for i in (0..w * h).filter(|&i| active[i]) {
            members[cell_of(i)].push(i);
        }
        // Centroid of each cell, normal from the points of the cell and its 8 neighbours.
        let mut cells: Vec<Option<Cell>> = Vec::with_capacity(cw * ch);
        for c in 0..cw * ch {
            if members[c].len() < s.min_cell_points {
                cells.push(None);
                continue;
            }
            let centroid = members[c]
                .iter()
                .map(|&i| points[i].coords)
                .sum::<Vector3<f64>>()
                / members[c].len() as f64;
            let (cu, cv) = ((c % cw) as i64, (c / cw) as i64);
            let mut near = Vec::new();
            for dv in -1..=1i64 {
                for du in -1..=1i64 {
                    let (nu, nv) = (cu + du, cv + dv);
                    if nu >= 0 && nv >= 0 && nu < cw as i64 && nv < ch as i64 {
                        near.extend(
                            members[nv as usize * cw + nu as usize]
                                .iter()
                                .map(|&i| points[i].coords)
                                .filter(|p| (p - centroid).norm() < 2.0 * s.max_gap),
                        );
                    }
                }
            }
            let normal = pca_normal(&near).map(|n| {
                if n.dot(&(input.viewpoint.coords - centroid)) < 0.0 {
                    -n
                } else {
                    n
                }
            });
            cells.push(normal.map(|normal| Cell { centroid, normal }));
        }
        let mut parent: Vec<usize> = (0..cw * ch).collect();
        // Every pair of neighbouring used cells, with whether it is within the gap.
        let mut adjacent = Vec::new();
        let cos_tol = s.concavity_tolerance.cos();
        for c in 0..cw * ch {
            let Some(a) = &cells[c] else { continue };
            let (cu, cv) = (c % cw, c / cw);
            for d in [(1usize, 0usize), (0, 1)] {
                let (nu, nv) = (cu + d.0, cv + d.1);
                if nu >= cw || nv >= ch {
                    continue;
                }
                let n = nv * cw + nu;
                let Some(b) = &cells[n] else { continue };
                let gap = a.centroid - b.centroid;
                let close = gap.norm() < s.max_gap;
                adjacent.push((c, n, close));
                let flat = a.normal.dot(&b.normal) > cos_tol;
                let convex = (a.normal - b.normal).dot(&gap) > 0.0;
                if close && (flat || convex) {
                    let (ra, rb) = (find(&mut parent, c), find(&mut parent, n));
                    parent[ra] = rb;
                }
            }
        }
        // Small parts merge into the neighbour they share most edges with (edges within the gap
        // count ten times as much); a small part with no neighbour is given up and its pixels are
        // filled from the surrounding parts.
        let min_pixels = (s.min_part_fraction * total as f64).ceil() as usize;
        loop {
            let mut size = vec![0usize; cw * ch];
            for c in 0..cw * ch {
                if cells[c].is_some() {
                    let r = find(&mut parent, c);
                    size[r] += members[c].len();
                }
            }
            let mut smallest: Option<usize> = None;
            for r in 0..cw * ch {
                if size[r] > 0 && size[r] < min_pixels && smallest.is_none_or(|m| size[r] < size[m])
                {
                    smallest = Some(r);
                }
            }
            let Some(small) = smallest else { break };
            let mut shared: std::collections::BTreeMap<usize, usize> = Default::default();
            for &(a, b, close) in &adjacent {
                let weight = if close { 10 } else { 1 };
                let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
                if ra == small && rb != small {
                    *shared.entry(rb).or_default() += weight;
                } else if rb == small && ra != small {
                    *shared.entry(ra).or_default() += weight;
                }
            }
            match shared
                .iter()
                .max_by_key(|(r, n)| (**n, std::cmp::Reverse(**r)))
            {
                Some((&target, _)) => parent[small] = target,
                None => {
                    if size[small] == total {
                        break;
                    }
                    for c in 0..cw * ch {
                        if cells[c].is_some() && find(&mut parent, c) == small {
                            cells[c] = None;
                        }
                    }
                }
            }
        }
        let mut owner = vec![usize::MAX; w * h];
        let mut queue = VecDeque::new();
        for c in 0..cw * ch {
            if cells[c].is_some() {
                let r = find(&mut parent, c);
                for &i in &members[c] {
                    owner[i] = r;
                    queue.push_back(i);
                }
            }
        }
        let fill: Vec<bool> = (0..w * h).map(|i| input.in_region(i)).collect();
        flood_owners(w, h, &fill, &mut owner, queue);
        let mut roots: Vec<usize> = owner.iter().copied().filter(|&o| o != usize::MAX).collect();
        roots.sort_unstable();
        roots.dedup();
        // One convex piece: an elongated object may still have parts of different thickness
        // along its axis (a flashlight's body and head).
        if roots.len() == 1 && s.axis_split {
            let pixels: Vec<usize> = (0..w * h).filter(|&i| active[i]).collect();
            if let Some(side) = split_along_axis(points, &pixels, &input.viewpoint, s) {
                owner.iter_mut().for_each(|o| *o = usize::MAX);
                let mut queue = VecDeque::new();
                for (&i, &b) in pixels.iter().zip(&side) {
                    owner[i] = usize::from(b);
                    queue.push_back(i);
                }
                flood_owners(w, h, &fill, &mut owner, queue);
                roots = vec![0, 1];
            }
        }
        let mut masks: Vec<Mask> = roots
            .iter()
            .map(|&r| Mask::from_fn(w, h, |u, v| owner[v * w + u] == r))
            .collect();
        masks.sort_by_key(|m| std::cmp::Reverse(m.count()));
        Ok(masks
            .into_iter()
            .enumerate()
            .map(|(k, m)| Segment::new(format!("part_{}", k + 1), m))
            .collect())
    }
}

/// The `q`-quantile (0..1) of `values` (reordered in place); `values` must not be empty.
fn quantile(values: &mut [f64], q: f64) -> f64 {
    let k = ((values.len() - 1) as f64 * q).round() as usize;
    *values.select_nth_unstable_by(k, f64::total_cmp).1
}

/// Mean and sum of squared deviations.
fn mean_sse(values: &[f64]) -> (f64, f64) {
    let n = values.len().max(1) as f64;
    let mean = values.iter().sum::<f64>() / n;
    (mean, values.iter().map(|v| (v - mean).powi(2)).sum())
}

/// Splits the points of `pixels` across the main axis where the object's width or top changes
/// (see [`AxisSplit`]); `Some(side)` per pixel when the split is made.
fn split_along_axis(
    points: &[Point3<f64>],
    pixels: &[usize],
    viewpoint: &Point3<f64>,
    settings: &PartSettings,
) -> Option<Vec<bool>> {
    let a = &settings.axis;
    if pixels.len() < 50 || a.slices < 4 {
        return None;
    }
    let n = pixels.len() as f64;
    let mean = pixels
        .iter()
        .map(|&i| points[i].coords)
        .sum::<Vector3<f64>>()
        / n;
    let mut cov = nalgebra::Matrix3::zeros();
    for &i in pixels {
        let d = points[i].coords - mean;
        cov += d * d.transpose();
    }
    let eig = nalgebra::SymmetricEigen::new(cov / n);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&x, &y| eig.eigenvalues[y].total_cmp(&eig.eigenvalues[x]));
    let e1 = eig.eigenvectors.column(order[0]).into_owned();
    let e2 = eig.eigenvectors.column(order[1]).into_owned();
    let mut e3 = eig.eigenvectors.column(order[2]).into_owned();
    if e3.dot(&(viewpoint.coords - mean)) < 0.0 {
        e3 = -e3;
    }
    if !(e1.iter().chain(&e2).chain(&e3).all(|x| x.is_finite())) {
        return None;
    }
    let coords: Vec<[f64; 3]> = pixels
        .iter()
        .map(|&i| {
            let d = points[i].coords - mean;
            [d.dot(&e1), d.dot(&e2), d.dot(&e3)]
        })
        .collect();
    let mut s1: Vec<f64> = coords.iter().map(|c| c[0]).collect();
    let mut s2: Vec<f64> = coords.iter().map(|c| c[1]).collect();
    let (lo, hi) = (quantile(&mut s1, 0.02), quantile(&mut s1, 0.98));
    let width = quantile(&mut s2, 0.95) - quantile(&mut s2, 0.05);
    let length = hi - lo;
    if !(length > 0.0 && length >= a.min_elongation * width) {
        return None;
    }
    // Width and top of each slice along the axis (slices with too few points are left out).
    let step = length / a.slices as f64;
    let mut slices: Vec<Vec<[f64; 3]>> = vec![Vec::new(); a.slices];
    for c in &coords {
        let k = ((c[0] - lo) / step).floor();
        if k >= 0.0 && k < a.slices as f64 {
            slices[k as usize].push(*c);
        }
    }
    let min_points = (pixels.len() / (4 * a.slices)).max(5);
    let mut profile: Vec<(usize, f64, f64)> = Vec::new();
    for (k, sl) in slices.iter().enumerate() {
        if sl.len() < min_points {
            continue;
        }
        let mut across: Vec<f64> = sl.iter().map(|c| c[1]).collect();
        let mut up: Vec<f64> = sl.iter().map(|c| c[2]).collect();
        let w = quantile(&mut across, 0.95) - quantile(&mut across, 0.05);
        profile.push((k, w, quantile(&mut up, 0.9)));
    }
    let min_slices = ((a.min_piece_fraction * a.slices as f64).ceil() as usize).max(2);
    if profile.len() < 2 * min_slices {
        return None;
    }
    let widths: Vec<f64> = profile.iter().map(|p| p.1).collect();
    let tops: Vec<f64> = profile.iter().map(|p| p.2).collect();
    let (_, total_w) = mean_sse(&widths);
    let (_, total_t) = mean_sse(&tops);
    // Both profiles weigh alike: each is scaled by its own total variance.
    let (sw, st) = (total_w.max(1e-12), total_t.max(1e-12));
    let mut best: Option<(f64, usize)> = None;
    for cut in 1..profile.len() {
        // The pieces are counted in slices along the axis, gaps included.
        let (first, last) = (profile[cut - 1].0 + 1, a.slices - profile[cut].0);
        if first < min_slices || last < min_slices {
            continue;
        }
        let (_, lw) = mean_sse(&widths[..cut]);
        let (_, rw) = mean_sse(&widths[cut..]);
        let (_, lt) = mean_sse(&tops[..cut]);
        let (_, rt) = mean_sse(&tops[cut..]);
        let cost = (lw + rw) / sw + (lt + rt) / st;
        if best.is_none_or(|(c, _)| cost < c) {
            best = Some((cost, cut));
        }
    }
    let (_, cut) = best?;
    let (mw_l, rw_l) = mean_sse(&widths[..cut]);
    let (mw_r, rw_r) = mean_sse(&widths[cut..]);
    let (mt_l, rt_l) = mean_sse(&tops[..cut]);
    let (mt_r, rt_r) = mean_sse(&tops[cut..]);
    let width_step = (mw_l - mw_r).abs();
    let width_ratio = mw_l.max(mw_r) / mw_l.min(mw_r).max(1e-6);
    let wider = width_ratio >= a.min_width_ratio
        && width_step >= a.min_width_step
        && (rw_l + rw_r) <= a.max_residual * total_w;
    let taller = (mt_l - mt_r).abs() >= a.min_top_step && (rt_l + rt_r) <= a.max_residual * total_t;
    if !(wider || taller) {
        return None;
    }
    // The cut lies halfway between the last slice of the first piece and the first of the second.
    let at = lo + step * 0.5 * ((profile[cut - 1].0 + 1 + profile[cut].0) as f64);
    Some(coords.iter().map(|c| c[0] >= at).collect())
}

/// Unit normal of a point set (copa-geom's PCA normal); `None` below 3 points.
pub(crate) fn pca_normal(points: &[Vector3<f64>]) -> Option<Vector3<f64>> {
    if points.len() < 3 {
        return None;
    }
    copa_geom::cloud::pca_normal(points).map(|(n, _)| n)
}
