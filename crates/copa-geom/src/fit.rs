//! Fitting planes and lines to points: total least squares and seeded RANSAC.
//!
//! Every fitter skips non-finite points (any NaN or infinite coordinate). Indices in results always
//! refer to the caller's slice, so skipped points simply never appear among the inliers.
//!
//! Sign conventions: fitted plane normals and line directions are oriented so that their component of
//! largest magnitude is positive (the first such component on exact ties). A table fitted in the
//! world frame (z up) therefore gets an upward normal; use [`Plane::oriented_towards`] or
//! [`Plane::flipped`] for other orientations.
//!
//! ```
//! use copa_geom::fit::{ransac_plane, RansacSettings};
//! use nalgebra::Point3;
//!
//! let mut pts: Vec<Point3<f64>> = (0..400)
//!     .map(|i| Point3::new((i % 20) as f64 * 0.05, (i / 20) as f64 * 0.05, 0.7))
//!     .collect();
//! pts.push(Point3::new(0.3, 0.3, 1.5)); // an outlier
//! let fit = ransac_plane(&pts, &RansacSettings::default()).expect("enough points");
//! assert_eq!(fit.inliers.len(), 400);
//! assert!((fit.plane.normal.z - 1.0).abs() < 1e-9 && (fit.plane.d + 0.7).abs() < 1e-9);
//! ```

use nalgebra::{Matrix2, Matrix3, Point2, Point3, SymmetricEigen, Unit, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};

use crate::GeomError;

/// Largest number of points used to score RANSAC hypotheses; see [`ransac_plane`].
pub const RANSAC_SCORING_POINTS: usize = 20_000;

/// Confidence of the adaptive RANSAC stopping rule.
pub const RANSAC_CONFIDENCE: f64 = 0.999;

/// RANSAC gives up after this many consecutive degenerate samples, so that a huge `iterations` on
/// degenerate input cannot loop for long.
const MAX_DEGENERATE_STREAK: usize = 10_000;

/// Relative spread below which a point set is treated as degenerate: a plane needs the second
/// principal standard deviation to exceed this fraction of the first, a line needs the points to
/// spread more than this fraction of their distance from the origin (plus one metre).
const DEGENERATE_RATIO: f64 = 1e-9;

/// `a > b`, false when either is NaN.
fn exceeds(a: f64, b: f64) -> bool {
    a.partial_cmp(&b) == Some(std::cmp::Ordering::Greater)
}

fn finite3(p: &Point3<f64>) -> bool {
    p.x.is_finite() && p.y.is_finite() && p.z.is_finite()
}

fn finite2(p: &Point2<f64>) -> bool {
    p.x.is_finite() && p.y.is_finite()
}

/// Flips `v` so that its component of largest magnitude is positive (first on ties).
fn canonical_sign<const D: usize>(v: nalgebra::SVector<f64, D>) -> nalgebra::SVector<f64, D> {
    let mut best = 0;
    for i in 1..D {
        if v[i].abs() > v[best].abs() {
            best = i;
        }
    }
    if v[best] < 0.0 { -v } else { v }
}

/// A plane: the points `p` with `normal.dot(p) + d == 0`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Plane {
    /// Unit normal; [`Plane::signed_distance`] is positive on the side it points to.
    pub normal: Unit<Vector3<f64>>,
    /// Offset: minus the distance from the origin along `normal`.
    pub d: f64,
}

impl Plane {
    /// The plane through `p` with normal `n`.
    pub fn from_point_normal(p: &Point3<f64>, n: &Unit<Vector3<f64>>) -> Plane {
        Plane {
            normal: *n,
            d: -n.dot(&p.coords),
        }
    }

    /// Signed distance of `p` from the plane, positive on the side `normal` points to.
    pub fn signed_distance(&self, p: &Point3<f64>) -> f64 {
        self.normal.dot(&p.coords) + self.d
    }

    /// Orthogonal projection of `p` onto the plane.
    pub fn project(&self, p: &Point3<f64>) -> Point3<f64> {
        p - self.normal.into_inner() * self.signed_distance(p)
    }

    /// The same plane with the opposite normal.
    pub fn flipped(&self) -> Plane {
        Plane {
            normal: -self.normal,
            d: -self.d,
        }
    }

    /// The point of the plane closest to the origin, `-d * normal`.
    pub fn point(&self) -> Point3<f64> {
        Point3::from(self.normal.into_inner() * -self.d)
    }

    /// The same plane, with the normal flipped if needed so that `viewpoint` has a non-negative
    /// signed distance (for example a camera centre, to get normals facing the camera).
    pub fn oriented_towards(&self, viewpoint: &Point3<f64>) -> Plane {
        if self.signed_distance(viewpoint) < 0.0 {
            self.flipped()
        } else {
            *self
        }
    }

    /// Angle in radians between the normals of `self` and `other`, ignoring orientation (in
    /// `[0, pi/2]`).
    pub fn angle_to(&self, other: &Plane) -> f64 {
        self.normal.dot(&other.normal).abs().min(1.0).acos()
    }
}

/// Mean and scatter matrix (sum of outer products about the mean) of finite points.
fn moments3<'a>(
    points: impl Iterator<Item = &'a Point3<f64>> + Clone,
) -> (usize, Vector3<f64>, Matrix3<f64>) {
    let mut n = 0usize;
    let mut sum = Vector3::zeros();
    for p in points.clone() {
        n += 1;
        sum += p.coords;
    }
    if n == 0 {
        return (0, sum, Matrix3::zeros());
    }
    let mean = sum / n as f64;
    let mut scatter = Matrix3::zeros();
    for p in points {
        let d = p.coords - mean;
        scatter += d * d.transpose();
    }
    (n, mean, scatter)
}

/// Plane through the mean with the scatter's smallest principal direction as normal.
fn plane_from_moments(
    n: usize,
    mean: &Vector3<f64>,
    scatter: &Matrix3<f64>,
    what: &str,
) -> Result<Plane, GeomError> {
    if n < 3 {
        return Err(GeomError::TooFewPoints {
            what: what.to_string(),
            needed: 3,
            got: n,
        });
    }
    let eig = SymmetricEigen::new(*scatter);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let (lo, mid, hi) = (order[0], order[1], order[2]);
    let l_mid = eig.eigenvalues[mid].max(0.0);
    let l_hi = eig.eigenvalues[hi].max(0.0);
    if !exceeds(l_hi, 0.0) || l_mid <= DEGENERATE_RATIO * DEGENERATE_RATIO * l_hi {
        return Err(GeomError::Degenerate {
            what: what.to_string(),
            why: "the points are collinear or coincident".to_string(),
        });
    }
    let normal = canonical_sign(eig.eigenvectors.column(lo).into_owned());
    let normal = Unit::new_normalize(normal);
    Ok(Plane {
        normal,
        d: -normal.dot(mean),
    })
}

/// Total-least-squares plane through the finite points: it passes through their centroid, and its
/// normal is the eigenvector of the smallest eigenvalue of their covariance, so it minimises the sum
/// of squared orthogonal distances. The normal follows the module's sign convention.
///
/// # Errors
/// [`GeomError::TooFewPoints`] with fewer than 3 finite points; [`GeomError::Degenerate`] when they
/// are collinear or coincident.
pub fn fit_plane_lsq(points: &[Point3<f64>]) -> Result<Plane, GeomError> {
    let (n, mean, scatter) = moments3(points.iter().filter(|p| finite3(p)));
    plane_from_moments(n, &mean, &scatter, "fit_plane_lsq")
}

/// Settings of [`ransac_plane`] (and the RANSAC line fitters).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RansacSettings {
    /// Inlier threshold on the absolute orthogonal distance, in metres (inclusive).
    pub threshold: f64,
    /// Maximum number of hypotheses; the adaptive stopping rule may use fewer.
    pub iterations: usize,
    /// Seed of the random generator (`Pcg64`): same input and seed, same result.
    pub seed: u64,
    /// Whether to refine the winning hypothesis by least squares on its inliers.
    pub refit: bool,
}

impl Default for RansacSettings {
    /// Threshold 5 mm, 1000 iterations, seed 0, refit on.
    fn default() -> Self {
        RansacSettings {
            threshold: 0.005,
            iterations: 1000,
            seed: 0,
            refit: true,
        }
    }
}

impl RansacSettings {
    /// Settings for a tabletop seen by a depth camera: threshold 7.5 mm, 1000 iterations, seed 0,
    /// refit on.
    pub fn table() -> Self {
        RansacSettings {
            threshold: 0.0075,
            ..RansacSettings::default()
        }
    }

    /// Checks that `threshold` is finite and positive and `iterations` is at least 1.
    ///
    /// # Errors
    /// [`GeomError::InvalidParameter`] naming the offending field.
    pub fn validate(&self) -> Result<(), GeomError> {
        if !(self.threshold.is_finite() && exceeds(self.threshold, 0.0)) {
            return Err(GeomError::InvalidParameter {
                what: "RansacSettings::threshold".to_string(),
                value: self.threshold,
                why: "must be finite and positive".to_string(),
            });
        }
        if self.iterations == 0 {
            return Err(GeomError::InvalidParameter {
                what: "RansacSettings::iterations".to_string(),
                value: 0.0,
                why: "must be at least 1".to_string(),
            });
        }
        Ok(())
    }
}

/// The result of [`ransac_plane`].
#[derive(Debug, Clone, PartialEq)]
pub struct PlaneFit {
    /// The fitted plane (refined by least squares if the settings ask for it).
    pub plane: Plane,
    /// Indices into the input slice of the points within the threshold of `plane`, ascending.
    pub inliers: Vec<usize>,
    /// Root-mean-square distance of the inliers from `plane`, in metres.
    pub rms: f64,
    /// Number of hypotheses drawn (degenerate samples included).
    pub iterations: usize,
}

/// Number of hypotheses needed to draw at least one all-inlier sample of `sample_size` points with
/// probability [`RANSAC_CONFIDENCE`], given the inlier ratio `ratio`.
fn adaptive_iterations(ratio: f64, sample_size: i32) -> f64 {
    let good = ratio.clamp(0.0, 1.0).powi(sample_size);
    if good >= 1.0 {
        return 0.0;
    }
    if good <= 0.0 {
        return f64::INFINITY;
    }
    ((1.0 - RANSAC_CONFIDENCE).ln() / (1.0 - good).ln()).ceil()
}

/// Draws `k` distinct positions in `0..n` (`k <= n`, small `k`) by rejection.
fn sample_distinct<const K: usize>(rng: &mut Pcg64, n: usize) -> [usize; K] {
    let mut out = [0usize; K];
    let mut filled = 0;
    while filled < K {
        let c = rng.random_range(0..n);
        if !out[..filled].contains(&c) {
            out[filled] = c;
            filled += 1;
        }
    }
    out
}

/// The positions (into the finite list) used to score hypotheses: all of them, or a fixed random
/// subset of [`RANSAC_SCORING_POINTS`] when there are more.
fn scoring_subset(rng: &mut Pcg64, n: usize) -> Vec<usize> {
    if n <= RANSAC_SCORING_POINTS {
        (0..n).collect()
    } else {
        let mut s = rand::seq::index::sample(rng, n, RANSAC_SCORING_POINTS).into_vec();
        s.sort_unstable();
        s
    }
}

/// Robust plane fit by RANSAC with a seeded `Pcg64` generator.
///
/// Each hypothesis is the plane through 3 distinct finite points drawn uniformly (collinear samples
/// are skipped but still count as iterations; after 10 000 consecutive degenerate samples the search
/// stops). A hypothesis is scored by the number of points within `threshold`; the first best
/// hypothesis wins ties. For speed, scoring uses a fixed random subset of at most
/// [`RANSAC_SCORING_POINTS`] finite points drawn once per call (all of them for smaller clouds);
/// the winner's inliers are then collected over all points. The loop stops early once the adaptive
/// count `log(1 - 0.999) / log(1 - w^3)` is reached, `w` being the best inlier ratio so far (on the
/// scoring subset); this depends only on the input and seed, so results stay deterministic.
///
/// With `refit`, the winning plane is replaced by the [`fit_plane_lsq`] plane of its inliers (over
/// the whole cloud), and the inliers are recomputed for that plane. This is done once: `plane` is
/// the least-squares plane of the hypothesis' inliers, `inliers` are the points within `threshold`
/// of `plane`. Without `refit`, `plane` is the winning 3-point hypothesis itself.
///
/// # Errors
/// [`GeomError::InvalidParameter`] for invalid settings (see [`RansacSettings::validate`]),
/// [`GeomError::TooFewPoints`] with fewer than 3 finite points, [`GeomError::Degenerate`] when every
/// sample drawn was degenerate (for example all points collinear).
pub fn ransac_plane(
    points: &[Point3<f64>],
    settings: &RansacSettings,
) -> Result<PlaneFit, GeomError> {
    const WHAT: &str = "ransac_plane";
    settings.validate()?;
    let finite: Vec<usize> = (0..points.len()).filter(|&i| finite3(&points[i])).collect();
    if finite.len() < 3 {
        return Err(GeomError::TooFewPoints {
            what: WHAT.to_string(),
            needed: 3,
            got: finite.len(),
        });
    }
    let mut rng = Pcg64::seed_from_u64(settings.seed);
    let score_pts: Vec<Point3<f64>> = scoring_subset(&mut rng, finite.len())
        .into_iter()
        .map(|s| points[finite[s]])
        .collect();
    let thr = settings.threshold;

    let mut best: Option<(usize, Plane)> = None;
    let mut drawn = 0usize;
    let mut needed = f64::INFINITY;
    let mut streak = 0usize;
    while drawn < settings.iterations && (drawn as f64) < needed {
        drawn += 1;
        let [a, b, c] = sample_distinct::<3>(&mut rng, finite.len());
        let (pa, pb, pc) = (points[finite[a]], points[finite[b]], points[finite[c]]);
        let (ab, ac) = (pb - pa, pc - pa);
        let nrm = ab.cross(&ac);
        let len = nrm.norm();
        if !exceeds(len, DEGENERATE_RATIO * ab.norm() * ac.norm()) {
            streak += 1;
            if streak >= MAX_DEGENERATE_STREAK {
                break;
            }
            continue;
        }
        streak = 0;
        let normal = Unit::new_unchecked(nrm / len);
        let d = -normal.dot(&pa.coords);
        let count = score_pts
            .iter()
            .filter(|p| (normal.dot(&p.coords) + d).abs() <= thr)
            .count();
        if best.as_ref().is_none_or(|(c, _)| count > *c) {
            best = Some((count, Plane { normal, d }));
            needed = adaptive_iterations(count as f64 / score_pts.len() as f64, 3);
        }
    }
    let Some((_, hypothesis)) = best else {
        return Err(GeomError::Degenerate {
            what: WHAT.to_string(),
            why: format!("all {drawn} samples were collinear"),
        });
    };

    let inliers_of = |plane: &Plane| -> Vec<usize> {
        finite
            .iter()
            .copied()
            .filter(|&i| plane.signed_distance(&points[i]).abs() <= thr)
            .collect()
    };
    let n = hypothesis.normal.into_inner();
    let mut plane = if canonical_sign(n) == n {
        hypothesis
    } else {
        hypothesis.flipped()
    };
    let mut inliers = inliers_of(&plane);
    if settings.refit {
        let (n, mean, scatter) = moments3(inliers.iter().map(|&i| &points[i]));
        // The inliers of a valid hypothesis include its 3 non-collinear sample points, so the refit
        // only fails for pathological rounding; the hypothesis is kept then.
        if let Ok(refined) = plane_from_moments(n, &mean, &scatter, WHAT) {
            plane = refined;
            inliers = inliers_of(&plane);
        }
    }
    let rms = if inliers.is_empty() {
        0.0
    } else {
        let ss: f64 = inliers
            .iter()
            .map(|&i| plane.signed_distance(&points[i]).powi(2))
            .sum();
        (ss / inliers.len() as f64).sqrt()
    };
    Ok(PlaneFit {
        plane,
        inliers,
        rms,
        iterations: drawn,
    })
}

/// A line in the image plane or any 2-D frame: `point + t * direction`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Line2 {
    /// A point on the line (the centroid for fitted lines).
    pub point: Point2<f64>,
    /// Unit direction.
    pub direction: Unit<Vector2<f64>>,
}

impl Line2 {
    /// Orthogonal distance from `p` to the line.
    pub fn distance(&self, p: &Point2<f64>) -> f64 {
        let d = p - self.point;
        (d.x * self.direction.y - d.y * self.direction.x).abs()
    }

    /// Signed parameter `t` of the projection of `p`: `(p - point) . direction`.
    pub fn project_param(&self, p: &Point2<f64>) -> f64 {
        (p - self.point).dot(&self.direction)
    }

    /// The point `point + t * direction`.
    pub fn point_at(&self, t: f64) -> Point2<f64> {
        self.point + self.direction.into_inner() * t
    }

    /// Orthogonal projection of `p` onto the line.
    pub fn project(&self, p: &Point2<f64>) -> Point2<f64> {
        self.point_at(self.project_param(p))
    }
}

/// A line in space: `point + t * direction`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Line3 {
    /// A point on the line (the centroid for fitted lines).
    pub point: Point3<f64>,
    /// Unit direction.
    pub direction: Unit<Vector3<f64>>,
}

impl Line3 {
    /// Orthogonal distance from `p` to the line.
    pub fn distance(&self, p: &Point3<f64>) -> f64 {
        (p - self.point).cross(&self.direction).norm()
    }

    /// Signed parameter `t` of the projection of `p`: `(p - point) . direction`.
    pub fn project_param(&self, p: &Point3<f64>) -> f64 {
        (p - self.point).dot(&self.direction)
    }

    /// The point `point + t * direction`.
    pub fn point_at(&self, t: f64) -> Point3<f64> {
        self.point + self.direction.into_inner() * t
    }

    /// Orthogonal projection of `p` onto the line.
    pub fn project(&self, p: &Point3<f64>) -> Point3<f64> {
        self.point_at(self.project_param(p))
    }
}

fn too_few(what: &str, needed: usize, got: usize) -> GeomError {
    GeomError::TooFewPoints {
        what: what.to_string(),
        needed,
        got,
    }
}

fn coincident(what: &str) -> GeomError {
    GeomError::Degenerate {
        what: what.to_string(),
        why: "all points coincide".to_string(),
    }
}

/// Total-least-squares line through the finite points: through their centroid along the principal
/// direction of their covariance, minimising squared orthogonal distances (so vertical lines are as
/// good as any). The direction follows the module's sign convention. If the points have no preferred
/// direction (isotropic spread) the direction is arbitrary but deterministic.
///
/// # Errors
/// [`GeomError::TooFewPoints`] with fewer than 2 finite points; [`GeomError::Degenerate`] when they
/// all coincide.
pub fn fit_line_2d(points: &[Point2<f64>]) -> Result<Line2, GeomError> {
    const WHAT: &str = "fit_line_2d";
    let pts: Vec<&Point2<f64>> = points.iter().filter(|p| finite2(p)).collect();
    if pts.len() < 2 {
        return Err(too_few(WHAT, 2, pts.len()));
    }
    let mean = pts.iter().map(|p| p.coords).sum::<Vector2<f64>>() / pts.len() as f64;
    let mut scatter = Matrix2::zeros();
    let mut spread = 0.0f64;
    for p in &pts {
        let d = p.coords - mean;
        scatter += d * d.transpose();
        spread = spread.max(d.norm());
    }
    if !exceeds(spread, DEGENERATE_RATIO * (1.0 + mean.norm())) {
        return Err(coincident(WHAT));
    }
    // Principal direction of a symmetric 2x2 matrix in closed form.
    let angle = 0.5 * (2.0 * scatter[(0, 1)]).atan2(scatter[(0, 0)] - scatter[(1, 1)]);
    let direction = canonical_sign(Vector2::new(angle.cos(), angle.sin()));
    Ok(Line2 {
        point: Point2::from(mean),
        direction: Unit::new_normalize(direction),
    })
}

/// Total-least-squares line through the finite points in space: through their centroid along the
/// eigenvector of the largest eigenvalue of their covariance. The direction follows the module's
/// sign convention.
///
/// # Errors
/// [`GeomError::TooFewPoints`] with fewer than 2 finite points; [`GeomError::Degenerate`] when they
/// all coincide.
pub fn fit_line_3d(points: &[Point3<f64>]) -> Result<Line3, GeomError> {
    const WHAT: &str = "fit_line_3d";
    let (n, mean, scatter) = moments3(points.iter().filter(|p| finite3(p)));
    if n < 2 {
        return Err(too_few(WHAT, 2, n));
    }
    let spread = points
        .iter()
        .filter(|p| finite3(p))
        .map(|p| (p.coords - mean).norm())
        .fold(0.0f64, f64::max);
    if !exceeds(spread, DEGENERATE_RATIO * (1.0 + mean.norm())) {
        return Err(coincident(WHAT));
    }
    let eig = SymmetricEigen::new(scatter);
    let hi = eig.eigenvalues.imax();
    let direction = canonical_sign(eig.eigenvectors.column(hi).into_owned());
    Ok(Line3 {
        point: Point3::from(mean),
        direction: Unit::new_normalize(direction),
    })
}

/// The result of [`ransac_line_2d`].
#[derive(Debug, Clone, PartialEq)]
pub struct Line2Fit {
    /// The fitted line (refined by least squares if the settings ask for it).
    pub line: Line2,
    /// Indices into the input slice of the points within the threshold of `line`, ascending.
    pub inliers: Vec<usize>,
    /// Root-mean-square distance of the inliers from `line`.
    pub rms: f64,
    /// Number of hypotheses drawn.
    pub iterations: usize,
}

/// The result of [`ransac_line_3d`].
#[derive(Debug, Clone, PartialEq)]
pub struct Line3Fit {
    /// The fitted line (refined by least squares if the settings ask for it).
    pub line: Line3,
    /// Indices into the input slice of the points within the threshold of `line`, ascending.
    pub inliers: Vec<usize>,
    /// Root-mean-square distance of the inliers from `line`.
    pub rms: f64,
    /// Number of hypotheses drawn.
    pub iterations: usize,
}

/// Shared RANSAC loop for lines: two-point hypotheses, scoring on a fixed subset, adaptive stop,
/// then an optional single least-squares refit on the hypothesis' inliers.
fn ransac_line_generic<P: Copy, L: Copy>(
    points: &[P],
    settings: &RansacSettings,
    what: &str,
    finite: impl Fn(&P) -> bool,
    through: impl Fn(&P, &P) -> Option<L>,
    distance: impl Fn(&L, &P) -> f64,
    refit: impl Fn(&[P]) -> Option<L>,
) -> Result<(L, Vec<usize>, f64, usize), GeomError> {
    settings.validate()?;
    let idx: Vec<usize> = (0..points.len()).filter(|&i| finite(&points[i])).collect();
    if idx.len() < 2 {
        return Err(too_few(what, 2, idx.len()));
    }
    let mut rng = Pcg64::seed_from_u64(settings.seed);
    let score_pts: Vec<P> = scoring_subset(&mut rng, idx.len())
        .into_iter()
        .map(|s| points[idx[s]])
        .collect();
    let thr = settings.threshold;
    let mut best: Option<(usize, L)> = None;
    let mut drawn = 0usize;
    let mut needed = f64::INFINITY;
    let mut streak = 0usize;
    while drawn < settings.iterations && (drawn as f64) < needed {
        drawn += 1;
        let [a, b] = sample_distinct::<2>(&mut rng, idx.len());
        let Some(line) = through(&points[idx[a]], &points[idx[b]]) else {
            streak += 1;
            if streak >= MAX_DEGENERATE_STREAK {
                break;
            }
            continue;
        };
        streak = 0;
        let count = score_pts
            .iter()
            .filter(|p| distance(&line, p) <= thr)
            .count();
        if best.as_ref().is_none_or(|(c, _)| count > *c) {
            best = Some((count, line));
            needed = adaptive_iterations(count as f64 / score_pts.len() as f64, 2);
        }
    }
    let Some((_, mut line)) = best else {
        return Err(coincident(what));
    };
    let inliers_of = |l: &L| -> Vec<usize> {
        idx.iter()
            .copied()
            .filter(|&i| distance(l, &points[i]) <= thr)
            .collect()
    };
    let mut inliers = inliers_of(&line);
    if settings.refit {
        let pts: Vec<P> = inliers.iter().map(|&i| points[i]).collect();
        if let Some(refined) = refit(&pts) {
            line = refined;
            inliers = inliers_of(&line);
        }
    }
    let rms = if inliers.is_empty() {
        0.0
    } else {
        let ss: f64 = inliers
            .iter()
            .map(|&i| distance(&line, &points[i]).powi(2))
            .sum();
        (ss / inliers.len() as f64).sqrt()
    };
    Ok((line, inliers, rms, drawn))
}

/// Robust 2-D line fit by RANSAC: the same procedure as [`ransac_plane`] with two-point hypotheses
/// (adaptive count `log(1 - 0.999) / log(1 - w^2)`) and [`fit_line_2d`] as the refit.
///
/// # Errors
/// [`GeomError::InvalidParameter`] for invalid settings, [`GeomError::TooFewPoints`] with fewer than
/// 2 finite points, [`GeomError::Degenerate`] when every sample drawn had coincident points.
pub fn ransac_line_2d(
    points: &[Point2<f64>],
    settings: &RansacSettings,
) -> Result<Line2Fit, GeomError> {
    let (line, inliers, rms, iterations) = ransac_line_generic(
        points,
        settings,
        "ransac_line_2d",
        finite2,
        |a, b| {
            let d = b - a;
            let len = d.norm();
            (len > DEGENERATE_RATIO * (1.0 + a.coords.norm())).then(|| Line2 {
                point: *a,
                direction: Unit::new_unchecked(canonical_sign(d / len)),
            })
        },
        |l, p| l.distance(p),
        |pts| fit_line_2d(pts).ok(),
    )?;
    Ok(Line2Fit {
        line,
        inliers,
        rms,
        iterations,
    })
}

/// Robust 3-D line fit by RANSAC: the same procedure as [`ransac_plane`] with two-point hypotheses
/// (adaptive count `log(1 - 0.999) / log(1 - w^2)`) and [`fit_line_3d`] as the refit.
///
/// # Errors
/// [`GeomError::InvalidParameter`] for invalid settings, [`GeomError::TooFewPoints`] with fewer than
/// 2 finite points, [`GeomError::Degenerate`] when every sample drawn had coincident points.
pub fn ransac_line_3d(
    points: &[Point3<f64>],
    settings: &RansacSettings,
) -> Result<Line3Fit, GeomError> {
    let (line, inliers, rms, iterations) = ransac_line_generic(
        points,
        settings,
        "ransac_line_3d",
        finite3,
        |a, b| {
            let d = b - a;
            let len = d.norm();
            (len > DEGENERATE_RATIO * (1.0 + a.coords.norm())).then(|| Line3 {
                point: *a,
                direction: Unit::new_unchecked(canonical_sign(d / len)),
            })
        },
        |l, p| l.distance(p),
        |pts| fit_line_3d(pts).ok(),
    )?;
    Ok(Line3Fit {
        line,
        inliers,
        rms,
        iterations,
    })
}
