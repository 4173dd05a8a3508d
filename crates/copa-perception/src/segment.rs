//! Segmentation: the [`Segmenter`] trait, the geometric object and part segmenters.
//!
//! Both segmenters work on the organised cloud, so neighbourhoods are pixel neighbourhoods and no
//! spatial index is needed:
//! - [`ObjectSegmenter`]: RANSAC table plane, then region growing over the pixels above it (two
//!   neighbouring pixels join when their 3D points are closer than a tolerance), then, optionally, a
//!   colour split of clusters that hold two differently coloured objects touching each other.
//! - [`PartSegmenter`]: an object mask is cut into cells of a few pixels (a grid of supervoxels); each
//!   cell gets a centroid and a normal, neighbouring cells are merged unless the edge between them is
//!   concave (locally-convex connected patches), so a hammer's handle and head come apart where the
//!   handle meets the head.

// Grid code indexes several parallel arrays by cell or pixel; index loops read best there.
#![allow(clippy::needless_range_loop)]

use std::collections::VecDeque;

use copa_geom::cloud::OrganizedCloud;
use copa_geom::fit::{Plane, RansacSettings, ransac_plane};
use copa_geom::mask::Mask;
use nalgebra::{Matrix3, Point3, SymmetricEigen, Vector3};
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
    /// hovering above it, things beyond its edge): a cluster is dropped when the 2nd percentile of
    /// its heights above the table exceeds this (metres).
    pub max_base_height: f64,
    /// Split a cluster by colour when it holds two large regions of different chromaticity.
    pub colour_split: bool,
    /// Largest chromaticity difference (`rgb / (r + g + b)`, Euclidean) inside one colour region.
    pub colour_tolerance: f64,
    /// A colour region must hold at least this fraction of its cluster to split it off.
    pub colour_min_fraction: f64,
    /// Side of the square closing applied to each mask to fill holes of missing depth (0 = none).
    pub close: usize,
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
            colour_split: true,
            colour_tolerance: 0.06,
            colour_min_fraction: 0.15,
            close: 3,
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
        let (mut inliers, mut ss) = (0usize, 0.0);
        for p in &usable {
            let d = plane.signed_distance(p);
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
        let candidate: Vec<bool> = usable
            .iter()
            .map(|p| {
                let d = plane.signed_distance(p);
                d.is_finite() && d > s.min_height && d < s.max_height
            })
            .collect();
        let (labels, count) = grow_regions(w, h, &candidate, s.reach, |a, b| {
            (points[a] - points[b]).norm_squared() < s.cluster_tolerance * s.cluster_tolerance
        });
        let mut clusters: Vec<Vec<usize>> = vec![Vec::new(); count];
        for (i, &l) in labels.iter().enumerate() {
            if l != usize::MAX {
                clusters[l].push(i);
            }
        }
        let standing = |c: &Vec<usize>| {
            let mut hs: Vec<f64> = c
                .iter()
                .map(|&i| plane.signed_distance(&points[i]))
                .collect();
            let k = hs.len() / 50;
            hs.select_nth_unstable_by(k, f64::total_cmp);
            hs[k] <= s.max_base_height
        };
        let mut regions = Vec::new();
        for cluster in clusters
            .into_iter()
            .filter(|c| c.len() >= s.min_pixels && standing(c))
        {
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

impl Segmenter for ObjectSegmenter {
    fn segment(&self, input: &SceneInput<'_>) -> Result<Vec<Segment>, PerceptionError> {
        Ok(self.segment_scene(input)?.objects)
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
}

impl Default for PartSettings {
    fn default() -> Self {
        PartSettings {
            cell: 4,
            min_cell_points: 5,
            max_gap: 0.012,
            concavity_tolerance: 12f64.to_radians(),
            min_part_fraction: 0.06,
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

/// Unit normal of a point set by PCA (smallest-eigenvalue eigenvector); `None` below 3 points.
pub(crate) fn pca_normal(points: &[Vector3<f64>]) -> Option<Vector3<f64>> {
    if points.len() < 3 {
        return None;
    }
    let n = points.len() as f64;
    let mean = points.iter().sum::<Vector3<f64>>() / n;
    let mut cov = Matrix3::zeros();
    for p in points {
        let d = p - mean;
        cov += d * d.transpose();
    }
    let eig = SymmetricEigen::new(cov / n);
    let (imin, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    let normal = eig.eigenvectors.column(imin).into_owned();
    let len = normal.norm();
    (len.is_finite() && len > 0.5).then(|| normal / len)
}
