//! Part modelling (CoPa, paper appendix F): a task-relevant part becomes a vector or a surface element.
//!
//! Given a part's image mask and the organised world-frame point cloud of the same view:
//! 1. the mask is opened (5x5 by default) to drop specks and ragged edges;
//! 2. the minimum-area rotated rectangle of the opened mask gives the aspect ratio; above the threshold
//!    (default 3) the part is slender and becomes a **vector**, otherwise a **surface**;
//! 3. vector: a total-least-squares line through the mask pixels (robust for near-vertical parts, unlike
//!    regressing v on u) is cut by the mask's extent, both ends are pulled 5% inward, and each end is lifted
//!    to 3D where its camera ray passes closest to a 3D line fitted to the part's points (so depth holes at
//!    the ends do not matter). The end nearer the robot base is the tail, the other the tip; the element's
//!    point is the tip;
//! 4. surface: a seeded RANSAC plane (0.005 m, 1000 iterations) on the part's points; the centre is the
//!    inlier mean and the normal is flipped to face the camera.
//!
//! All outputs are in the world frame (metres); pixels are `(u, v)` = (column, row).

use nalgebra::{Isometry3, Point2, Point3, Unit, Vector2, Vector3};
use serde::Serialize;

use crate::GeomError;
use crate::camera::PinholeCamera;
use crate::cloud::OrganizedCloud;
use crate::fit::{RansacSettings, fit_line_2d, fit_line_3d, fit_plane_lsq, ransac_plane};
use crate::hull::{RotatedRect, mask_min_area_rect};
use crate::mask::Mask;

/// Settings of [`model_part`]; the defaults are the reference implementation's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PartSettings {
    /// Side of the square kernel of the morphological opening applied to the mask first.
    pub open_kernel: usize,
    /// A part whose rotated rectangle is longer than `aspect_threshold` times its width is a vector.
    pub aspect_threshold: f64,
    /// A part whose 3D points spread along their main axis more than `extent_threshold` times
    /// as far as along the next one ([`PartModel::extent_ratio`]) is a vector too: a stem
    /// pointing at the camera is short in the image but long in space.
    pub extent_threshold: f64,
    /// Fraction of the vector's length by which each end is pulled inward.
    pub end_inset: f64,
    /// RANSAC for surfaces.
    pub ransac: RansacSettings,
    /// A mask with fewer valid 3D points than this is an error.
    pub min_points: usize,
}

impl Default for PartSettings {
    fn default() -> Self {
        PartSettings {
            open_kernel: 5,
            aspect_threshold: 3.0,
            extent_threshold: 4.0,
            end_inset: 0.05,
            ransac: RansacSettings {
                threshold: 0.005,
                iterations: 1000,
                seed: 0,
                refit: true,
            },
            min_points: 20,
        }
    }
}

impl PartSettings {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), GeomError> {
        if !(self.extent_threshold.is_finite() && self.extent_threshold >= 1.0) {
            return Err(GeomError::InvalidParameter {
                what: "extent_threshold".into(),
                value: self.extent_threshold,
                why: "must be finite and at least 1".into(),
            });
        }
        if !(self.aspect_threshold.is_finite() && self.aspect_threshold >= 1.0) {
            return Err(GeomError::InvalidParameter {
                what: "aspect_threshold".into(),
                value: self.aspect_threshold,
                why: "must be finite and at least 1".into(),
            });
        }
        if !(0.0..0.5).contains(&self.end_inset) {
            return Err(GeomError::InvalidParameter {
                what: "end_inset".into(),
                value: self.end_inset,
                why: "must be in [0, 0.5)".into(),
            });
        }
        if self.min_points < 3 {
            return Err(GeomError::InvalidParameter {
                what: "min_points".into(),
                value: self.min_points as f64,
                why: "at least 3 points are needed to fit anything".into(),
            });
        }
        self.ransac.validate()
    }
}

/// The geometric element a part is modelled as (world frame).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum PartElement {
    /// A slender part: from `tail` (nearer the robot base) to `tip`.
    Vector {
        /// The end nearer the robot base.
        tail: Point3<f64>,
        /// The far end; the element's point.
        tip: Point3<f64>,
        /// Unit direction from tail to tip.
        direction: Unit<Vector3<f64>>,
        /// Tail in the image.
        tail_pixel: Point2<f64>,
        /// Tip in the image.
        tip_pixel: Point2<f64>,
    },
    /// Any other part: a centre and a unit normal facing the camera.
    Surface {
        /// Mean of the plane's inliers.
        centre: Point3<f64>,
        /// Unit normal, facing the camera.
        normal: Unit<Vector3<f64>>,
        /// The centre projected into the image.
        centre_pixel: Point2<f64>,
        /// Fraction of the part's points within the RANSAC threshold of the plane.
        inlier_fraction: f64,
    },
}

impl PartElement {
    /// The element's point: the tip of a vector, the centre of a surface.
    pub fn point(&self) -> Point3<f64> {
        match self {
            PartElement::Vector { tip, .. } => *tip,
            PartElement::Surface { centre, .. } => *centre,
        }
    }

    /// The element's unit direction: tail-to-tip for a vector, the normal of a surface.
    pub fn direction(&self) -> Unit<Vector3<f64>> {
        match self {
            PartElement::Vector { direction, .. } => *direction,
            PartElement::Surface { normal, .. } => *normal,
        }
    }

    /// `"vector"` or `"surface"`.
    pub fn kind(&self) -> &'static str {
        match self {
            PartElement::Vector { .. } => "vector",
            PartElement::Surface { .. } => "surface",
        }
    }
}

/// A modelled part with the measurements that decided its kind.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PartModel {
    /// The part's name (mask name).
    pub name: String,
    /// The element.
    pub element: PartElement,
    /// Aspect ratio of the opened mask's minimum-area rectangle.
    pub aspect_ratio: f64,
    /// How much farther the part's 3D points (every camera's) spread along their main axis
    /// than along the next: the square root of the ratio of the two largest eigenvalues of
    /// their covariance (infinite for collinear points).
    pub extent_ratio: f64,
    /// Pixels in the mask as given.
    pub mask_pixels: usize,
    /// Pixels of the opened mask with a valid 3D point.
    pub valid_points: usize,
    /// The minimum-area rectangle of the opened mask, in pixels.
    #[serde(skip)]
    pub rect: RotatedRect,
}

/// Where the view was taken from, for lifting and orienting elements.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PartView<'a> {
    /// The camera that took the view.
    pub camera: &'a PinholeCamera,
    /// Its pose in the world.
    pub world_from_camera: Isometry3<f64>,
    /// The robot base in the world (the origin when the world is the base frame).
    pub robot_base: Point3<f64>,
}

/// Models one part: see the [module docs](self).
///
/// Errors: a mask of another size than the cloud, invalid settings, or fewer than
/// `settings.min_points` valid 3D points under the mask (the error names the mask and the count).
pub fn model_part(
    name: &str,
    mask: &Mask,
    cloud: &OrganizedCloud,
    view: &PartView<'_>,
    settings: &PartSettings,
) -> Result<PartModel, GeomError> {
    model_part_with(name, mask, cloud, view, settings, &[])
}

/// [`model_part`] with `extra` world points of the same part seen by other cameras (the far
/// side of a handle, say). They join the 3D fits: a vector's line then runs through the middle
/// of a round part instead of along the surface the camera sees, and a surface's plane is fitted
/// on every camera's points. The image-side steps (the mask's rectangle, a vector's ends) still
/// come from this view. Non-finite extra points are skipped.
///
/// # Errors
/// As [`model_part`].
pub fn model_part_with(
    name: &str,
    mask: &Mask,
    cloud: &OrganizedCloud,
    view: &PartView<'_>,
    settings: &PartSettings,
    extra: &[Point3<f64>],
) -> Result<PartModel, GeomError> {
    settings.validate()?;
    let extra: Vec<Point3<f64>> = extra
        .iter()
        .copied()
        .filter(crate::cloud::is_finite)
        .collect();
    if mask.width() != cloud.width() || mask.height() != cloud.height() {
        return Err(GeomError::SizeMismatch {
            what: format!("part mask '{name}' vs point cloud"),
            expected: format!("{}x{}", cloud.width(), cloud.height()),
            got: format!("{}x{}", mask.width(), mask.height()),
        });
    }
    let too_few = |got: usize| GeomError::TooFewPoints {
        what: format!("part mask '{name}' ({} pixels)", mask.count()),
        needed: settings.min_points,
        got,
    };
    let mut opened = mask.open(settings.open_kernel);
    if opened.count() < 3 {
        // A part thinner than the kernel would vanish; keep it as given.
        opened = mask.clone();
    }
    let points: Vec<Point3<f64>> = cloud.masked(&opened)?.into_iter().map(|(_, p)| p).collect();
    if points.len() < settings.min_points {
        return Err(too_few(points.len()));
    }
    let rect = mask_min_area_rect(&opened).ok_or_else(|| too_few(0))?;
    let aspect_ratio = rect.aspect_ratio();
    let extent_ratio = {
        let mut all = points.clone();
        all.extend_from_slice(&extra);
        extent_ratio_of(&all)
    };
    let element =
        if aspect_ratio > settings.aspect_threshold || extent_ratio > settings.extent_threshold {
            model_vector(name, &opened, cloud, view, settings, &points, &extra)?
        } else {
            let mut all = points.clone();
            all.extend_from_slice(&extra);
            model_surface(name, view, settings, &all)?
        };
    Ok(PartModel {
        name: name.to_string(),
        element,
        aspect_ratio,
        extent_ratio,
        mask_pixels: mask.count(),
        valid_points: points.len(),
        rect,
    })
}

/// The square root of the ratio of the two largest eigenvalues of the points' covariance
/// (1 for fewer than two distinct points, infinite for collinear ones).
fn extent_ratio_of(points: &[Point3<f64>]) -> f64 {
    if points.len() < 2 {
        return 1.0;
    }
    let n = points.len() as f64;
    let mean = points.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
    let cov = points.iter().fold(nalgebra::Matrix3::zeros(), |a, p| {
        let d = p.coords - mean;
        a + d * d.transpose()
    }) / n;
    let mut ev: Vec<f64> = cov.symmetric_eigenvalues().iter().copied().collect();
    ev.sort_by(|a, b| b.total_cmp(a));
    if ev[0] <= 0.0 {
        return 1.0;
    }
    if ev[1] <= ev[0] * 1e-12 {
        return f64::INFINITY;
    }
    (ev[0] / ev[1]).sqrt()
}

fn model_vector(
    name: &str,
    opened: &Mask,
    cloud: &OrganizedCloud,
    view: &PartView<'_>,
    settings: &PartSettings,
    points: &[Point3<f64>],
    extra: &[Point3<f64>],
) -> Result<PartElement, GeomError> {
    let pixels: Vec<Point2<f64>> = opened
        .pixels()
        .map(|(u, v)| Point2::new(u as f64, v as f64))
        .collect();
    let line = fit_line_2d(&pixels)?;
    let d = line.direction.into_inner();
    let normal = Vector2::new(-d.y, d.x);
    // The line's extent inside the mask: pixels within a pixel of the line.
    let (mut t_min, mut t_max) = (f64::INFINITY, f64::NEG_INFINITY);
    for p in &pixels {
        let offset = p - line.point;
        if offset.dot(&normal).abs() <= 1.0 {
            let t = offset.dot(&d);
            t_min = t_min.min(t);
            t_max = t_max.max(t);
        }
    }
    if t_max.is_nan() || t_min.is_nan() || t_max <= t_min {
        return Err(GeomError::Degenerate {
            what: format!("part mask '{name}'"),
            why: "the fitted line does not cross the mask".into(),
        });
    }
    let inset = settings.end_inset * (t_max - t_min);
    let ends = [
        line.point + d * (t_min + inset),
        line.point + d * (t_max - inset),
    ];

    // A 3D line through the part's points, away from the mask border where depth mixes with the
    // background, with a trim of the worst residuals.
    let inner = opened.erode(3);
    let inner_points: Vec<Point3<f64>> =
        cloud.masked(&inner)?.into_iter().map(|(_, p)| p).collect();
    let mut base = if inner_points.len() >= settings.min_points {
        inner_points
    } else {
        points.to_vec()
    };
    if extra.len() >= settings.min_points {
        // As many points from each side, so the line runs through the middle and not toward the
        // side with more pixels.
        let m = base.len().min(extra.len());
        let every = |v: &[Point3<f64>]| -> Vec<Point3<f64>> {
            (0..m).map(|k| v[k * v.len() / m]).collect()
        };
        let mut both = every(&base);
        both.extend(every(extra));
        base = both;
    }
    let mut line3 = fit_line_3d(&base)?;
    let mut residuals: Vec<f64> = base.iter().map(|p| line3.distance(p)).collect();
    residuals.sort_by(f64::total_cmp);
    let cut = (3.0 * residuals[residuals.len() / 2]).max(0.002);
    let kept: Vec<Point3<f64>> = base
        .iter()
        .copied()
        .filter(|p| line3.distance(p) <= cut)
        .collect();
    if kept.len() >= settings.min_points {
        line3 = fit_line_3d(&kept)?;
    }

    let eye = Point3::from(view.world_from_camera.translation.vector);
    let lift = |pixel: &Point2<f64>| -> Point3<f64> {
        let ray = view
            .world_from_camera
            .transform_vector(&view.camera.ray(pixel))
            .normalize();
        let a = line3.direction.into_inner();
        let w = line3.point - eye;
        let b = a.dot(&ray);
        let denom = 1.0 - b * b;
        if denom < 1e-9 {
            // Looking along the part: fall back to the nearest point on the line to the ray origin.
            return line3.point + a * (-w.dot(&a));
        }
        let s = (b * w.dot(&ray) - w.dot(&a)) / denom;
        line3.point + a * s
    };
    let lifted = [lift(&ends[0]), lift(&ends[1])];
    let (tail_i, tip_i) =
        if (lifted[0] - view.robot_base).norm() <= (lifted[1] - view.robot_base).norm() {
            (0, 1)
        } else {
            (1, 0)
        };
    let (tail, tip) = (lifted[tail_i], lifted[tip_i]);
    let direction = Unit::try_new(tip - tail, 1e-9).ok_or_else(|| GeomError::Degenerate {
        what: format!("part mask '{name}'"),
        why: "the vector's two ends lift to the same 3D point".into(),
    })?;
    Ok(PartElement::Vector {
        tail,
        tip,
        direction,
        tail_pixel: ends[tail_i],
        tip_pixel: ends[tip_i],
    })
}

fn model_surface(
    name: &str,
    view: &PartView<'_>,
    settings: &PartSettings,
    points: &[Point3<f64>],
) -> Result<PartElement, GeomError> {
    let fit = ransac_plane(points, &settings.ransac)?;
    if fit.inliers.len() < 3 {
        return Err(GeomError::Degenerate {
            what: format!("part mask '{name}'"),
            why: format!(
                "only {} of {} points fit a plane",
                fit.inliers.len(),
                points.len()
            ),
        });
    }
    // Points of a neighbouring face within the threshold near the shared edge bias the least-squares
    // refit; tighten the inlier band to the measured noise (robust sigma from the median residual).
    let mut plane = fit.plane;
    let mut inliers = fit.inliers.clone();
    for _ in 0..3 {
        let mut residuals: Vec<f64> = inliers
            .iter()
            .map(|&i| plane.signed_distance(&points[i]).abs())
            .collect();
        residuals.sort_by(f64::total_cmp);
        let sigma = 1.4826 * residuals[residuals.len() / 2];
        let cut = (3.0 * sigma).clamp(1e-4, settings.ransac.threshold);
        let tight: Vec<usize> = (0..points.len())
            .filter(|&i| plane.signed_distance(&points[i]).abs() <= cut)
            .collect();
        if tight.len() < 3 {
            break;
        }
        let subset: Vec<Point3<f64>> = tight.iter().map(|&i| points[i]).collect();
        match fit_plane_lsq(&subset) {
            Ok(refit) => {
                plane = refit;
                inliers = tight;
            }
            Err(_) => break,
        }
    }
    let centre = Point3::from(
        inliers
            .iter()
            .map(|&i| points[i].coords)
            .sum::<Vector3<f64>>()
            / inliers.len() as f64,
    );
    let eye = Point3::from(view.world_from_camera.translation.vector);
    let mut normal = plane.normal;
    if normal.dot(&(eye - centre)) < 0.0 {
        normal = -normal;
    }
    let centre_pixel = view
        .camera
        .project(&(view.world_from_camera.inverse() * centre))
        .unwrap_or_else(|| Point2::new(f64::NAN, f64::NAN));
    Ok(PartElement::Surface {
        centre,
        normal,
        centre_pixel,
        inlier_fraction: fit.inliers.len() as f64 / points.len() as f64,
    })
}
