//! Rigid registration of two point clouds: point-to-plane ICP with a point-to-point finish.
//!
//! [`icp`] finds the rigid transform that lays a source cloud onto a target cloud, starting from a
//! guess that is already close (a few centimetres, a few degrees). Each iteration pairs every moved
//! source point with its nearest target point (kd-tree), keeps the pairs closer than a gate that
//! shrinks from [`IcpSettings::max_distance`] to [`IcpSettings::min_distance`] over the first half
//! of the iterations, and takes one damped Gauss-Newton step of the point-to-plane error
//! `sum (n_q . (T p - q))^2` in the left perturbation `T <- exp(xi) T` (see [`crate::lie`]).
//! The damping keeps directions the surfaces leave free (sliding along a cylinder's axis) where
//! the guess put them. A few closest-point (Kabsch) steps at the final gate then finish the fit:
//! normals estimated across the edges of a thin part are tilted, and the point-to-plane pairs
//! there pull it sideways.

use std::num::NonZero;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{
    Isometry3, Matrix3, Matrix6, Point3, Rotation3, Translation3, UnitQuaternion, Vector3, Vector6,
};

use crate::GeomError;
use crate::cloud::{NormalSettings, estimate_normals, is_finite};
use crate::lie::se3;

/// Settings of [`icp`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IcpSettings {
    /// Iterations at most.
    pub max_iterations: usize,
    /// The pairing gate of the first iteration (metres).
    pub max_distance: f64,
    /// The pairing gate from half the iterations on (metres).
    pub min_distance: f64,
    /// Stop once a step moves the source by less than this (metres, at its extent) after the
    /// gate has shrunk.
    pub tolerance: f64,
    /// Neighbours of the target's normal estimates.
    pub normal_neighbours: usize,
    /// Damping of the Gauss-Newton step, relative to the mean diagonal of the normal equations.
    pub damping: f64,
    /// Point-to-point (closest point, Kabsch) iterations after the point-to-plane ones, at the
    /// final gate.
    pub point_iterations: usize,
}

impl Default for IcpSettings {
    fn default() -> Self {
        IcpSettings {
            max_iterations: 40,
            max_distance: 0.03,
            min_distance: 0.006,
            tolerance: 1e-5,
            normal_neighbours: 8,
            damping: 1e-3,
            point_iterations: 20,
        }
    }
}

impl IcpSettings {
    /// Checks every field.
    ///
    /// # Errors
    /// [`GeomError::InvalidParameter`] naming the first field out of range.
    pub fn validate(&self) -> Result<(), GeomError> {
        let bad = |what: &str, value: f64, why: &str| {
            Err(GeomError::InvalidParameter {
                what: format!("icp {what}"),
                value,
                why: why.into(),
            })
        };
        if self.max_iterations == 0 {
            return bad("max_iterations", 0.0, "must be at least 1");
        }
        if !(self.min_distance.is_finite() && self.min_distance > 0.0) {
            return bad("min_distance", self.min_distance, "must be positive");
        }
        if !(self.max_distance.is_finite() && self.max_distance >= self.min_distance) {
            return bad(
                "max_distance",
                self.max_distance,
                "must be finite and at least min_distance",
            );
        }
        if !(self.tolerance.is_finite() && self.tolerance >= 0.0) {
            return bad("tolerance", self.tolerance, "must be non-negative");
        }
        if self.normal_neighbours < 3 {
            return bad(
                "normal_neighbours",
                self.normal_neighbours as f64,
                "must be at least 3",
            );
        }
        if !(self.damping.is_finite() && self.damping >= 0.0) {
            return bad("damping", self.damping, "must be non-negative");
        }
        Ok(())
    }
}

/// What [`icp`] found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Registration {
    /// `target_from_source`: the source cloud moved by it lies on the target.
    pub transform: Isometry3<f64>,
    /// Root mean square point-to-plane distance of the final pairs (metres).
    pub rms: f64,
    /// Source points paired within the final gate.
    pub inliers: usize,
    /// `inliers` over the source's finite points.
    pub inlier_fraction: f64,
    /// Iterations run.
    pub iterations: usize,
    /// Whether the last step fell below the tolerance (rather than the iterations running out).
    pub converged: bool,
}

/// The fewest pairs a step is taken from.
const MIN_PAIRS: usize = 6;

/// A target cloud prepared for [`icp_to`]: its points with a normal estimate each and their
/// kd-tree, built once for as many registrations as there are starting guesses.
#[derive(Debug)]
pub struct IcpTarget {
    points: Vec<Point3<f64>>,
    normals: Vec<Vector3<f64>>,
    tree: ImmutableKdTree<f64, 3>,
}

impl IcpTarget {
    /// Estimates the normals of `target` (with `settings`' neighbours, within its first gate)
    /// and indexes the points that have one; non-finite points are left out.
    ///
    /// # Errors
    /// [`GeomError::InvalidParameter`] for bad settings, [`GeomError::TooFewPoints`] with
    /// fewer than six usable points.
    pub fn new(target: &[Point3<f64>], settings: &IcpSettings) -> Result<IcpTarget, GeomError> {
        settings.validate()?;
        let normals = estimate_normals(
            target,
            &NormalSettings {
                neighbours: settings.normal_neighbours,
                max_radius: settings.max_distance,
                viewpoint: None,
            },
        )?;
        let (points, normals): (Vec<Point3<f64>>, Vec<Vector3<f64>>) = target
            .iter()
            .zip(&normals)
            .filter_map(|(p, n)| n.map(|n| (*p, n.normal.into_inner())))
            .unzip();
        if points.len() < MIN_PAIRS {
            return Err(GeomError::TooFewPoints {
                what: "icp target".into(),
                needed: MIN_PAIRS,
                got: points.len(),
            });
        }
        let coords: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
        let tree = ImmutableKdTree::new_from_slice(&coords);
        Ok(IcpTarget {
            points,
            normals,
            tree,
        })
    }

    /// The points kept (those with a normal estimate).
    #[must_use]
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether no point was kept (never, for a target [`IcpTarget::new`] accepted).
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
}

/// Registers `source` to `target` from `initial` (`target_from_source`) by point-to-plane ICP:
/// [`IcpTarget::new`] then [`icp_to`].
///
/// Non-finite points of either cloud are ignored, as are target points without a normal
/// estimate.
///
/// # Errors
/// [`GeomError::InvalidParameter`] for bad settings, [`GeomError::TooFewPoints`] when either
/// cloud has fewer than six usable points, [`GeomError::Degenerate`] when the guess pairs fewer
/// than six points within the first gate.
pub fn icp(
    source: &[Point3<f64>],
    target: &[Point3<f64>],
    initial: &Isometry3<f64>,
    settings: &IcpSettings,
) -> Result<Registration, GeomError> {
    icp_to(
        source,
        &IcpTarget::new(target, settings)?,
        initial,
        settings,
    )
}

/// Registers `source` to a prepared `target` from `initial` (see [`icp`]); `settings` should be
/// those the target was prepared with.
///
/// # Errors
/// As [`icp`].
pub fn icp_to(
    source: &[Point3<f64>],
    target: &IcpTarget,
    initial: &Isometry3<f64>,
    settings: &IcpSettings,
) -> Result<Registration, GeomError> {
    settings.validate()?;
    let source: Vec<Point3<f64>> = source.iter().copied().filter(is_finite).collect();
    if source.len() < MIN_PAIRS {
        return Err(GeomError::TooFewPoints {
            what: "icp source".into(),
            needed: MIN_PAIRS,
            got: source.len(),
        });
    }
    let IcpTarget {
        points,
        normals,
        tree,
    } = target;
    let one = NonZero::new(1).expect("1 is not zero");
    let centre = source.iter().map(|p| p.coords).sum::<Vector3<f64>>() / source.len() as f64;
    let extent = source
        .iter()
        .map(|p| (p.coords - centre).norm())
        .fold(0.0, f64::max)
        .max(1e-3);

    let mut t = *initial;
    let half = settings.max_iterations.div_ceil(2).max(1);
    let mut last = (0.0, 0usize);
    let mut converged = false;
    let mut iterations = 0;
    for it in 0..settings.max_iterations {
        iterations = it + 1;
        let gate = if it >= half {
            settings.min_distance
        } else {
            let f = it as f64 / half as f64;
            settings.max_distance + (settings.min_distance - settings.max_distance) * f
        };
        let (h, g, sum, n) = normal_equations(&source, &t, tree, points, normals, gate, one);
        last = (sum, n);
        if n < MIN_PAIRS {
            if it == 0 {
                return Err(GeomError::Degenerate {
                    what: "icp".into(),
                    why: format!(
                        "only {n} source points lie within {:.3} m of the target at the initial guess",
                        settings.max_distance
                    ),
                });
            }
            break;
        }
        let mean_diag = (0..6).map(|i| h[(i, i)]).sum::<f64>() / 6.0;
        let damped = h + Matrix6::identity() * (settings.damping * mean_diag).max(1e-12);
        let Some(xi) = damped.cholesky().map(|c| c.solve(&(-g))) else {
            break;
        };
        t = se3::exp(&xi) * t;
        let moved = xi.fixed_rows::<3>(0).norm() * extent + xi.fixed_rows::<3>(3).norm();
        if it >= half && moved < settings.tolerance {
            converged = true;
            break;
        }
    }
    // Point-to-point refinement: normals estimated across a thin part's edges are tilted, and
    // point-to-plane pairs there pull the fit sideways; closest points do not.
    for _ in 0..settings.point_iterations {
        let Some(delta) = closest_point_step(&source, &t, tree, points, settings.min_distance, one)
        else {
            break;
        };
        t = delta * t;
        iterations += 1;
        let moved = delta.rotation.angle() * extent + delta.translation.vector.norm();
        if moved < settings.tolerance {
            break;
        }
    }
    // The final pairs at the final pose.
    let (_, _, sum, n) = normal_equations(
        &source,
        &t,
        tree,
        points,
        normals,
        settings.min_distance,
        one,
    );
    let (sum, n) = if n > 0 { (sum, n) } else { last };
    Ok(Registration {
        transform: t,
        rms: if n > 0 {
            (sum / n as f64).sqrt()
        } else {
            f64::NAN
        },
        inliers: n,
        inlier_fraction: n as f64 / source.len() as f64,
        iterations,
        converged,
    })
}

/// The rigid motion that best lays the moved source points on their closest target points
/// within `gate` (Kabsch), or `None` with fewer than [`MIN_PAIRS`] pairs.
fn closest_point_step(
    source: &[Point3<f64>],
    t: &Isometry3<f64>,
    tree: &ImmutableKdTree<f64, 3>,
    points: &[Point3<f64>],
    gate: f64,
    one: NonZero<usize>,
) -> Option<Isometry3<f64>> {
    let gate2 = gate * gate;
    let mut pairs = Vec::new();
    for p in source {
        let moved = t * p;
        let near = tree.nearest_n::<SquaredEuclidean>(&[moved.x, moved.y, moved.z], one);
        if let Some(best) = near.first()
            && best.distance <= gate2
        {
            pairs.push((moved.coords, points[best.item as usize].coords));
        }
    }
    if pairs.len() < MIN_PAIRS {
        return None;
    }
    let n = pairs.len() as f64;
    let cs = pairs.iter().map(|(a, _)| a).sum::<Vector3<f64>>() / n;
    let ct = pairs.iter().map(|(_, b)| b).sum::<Vector3<f64>>() / n;
    let mut cov = Matrix3::zeros();
    for (a, b) in &pairs {
        cov += (b - ct) * (a - cs).transpose();
    }
    let svd = cov.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let mut d = Matrix3::identity();
    if (u * v_t).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = Rotation3::from_matrix_unchecked(u * d * v_t);
    let translation = ct - r * cs;
    Some(Isometry3::from_parts(
        Translation3::from(translation),
        UnitQuaternion::from_rotation_matrix(&r),
    ))
}

/// The Gauss-Newton normal equations `(J^T J, J^T r)` of the pairs within `gate` at `t`, the
/// sum of squared residuals and the number of pairs.
fn normal_equations(
    source: &[Point3<f64>],
    t: &Isometry3<f64>,
    tree: &ImmutableKdTree<f64, 3>,
    points: &[Point3<f64>],
    normals: &[Vector3<f64>],
    gate: f64,
    one: NonZero<usize>,
) -> (Matrix6<f64>, Vector6<f64>, f64, usize) {
    let mut h = Matrix6::zeros();
    let mut g = Vector6::zeros();
    let mut sum = 0.0;
    let mut n = 0;
    let gate2 = gate * gate;
    for p in source {
        let moved = t * p;
        let near = tree.nearest_n::<SquaredEuclidean>(&[moved.x, moved.y, moved.z], one);
        let Some(best) = near.first() else { continue };
        if best.distance > gate2 {
            continue;
        }
        let k = best.item as usize;
        let normal = normals[k];
        let r = normal.dot(&(moved - points[k]));
        // d r / d(omega, v) for T <- exp(xi) T: (p' x n, n).
        let w = moved.coords.cross(&normal);
        let j = Vector6::new(w.x, w.y, w.z, normal.x, normal.y, normal.z);
        h += j * j.transpose();
        g += j * r;
        sum += r * r;
        n += 1;
    }
    (h, g, sum, n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    /// Points on a box's faces that a camera above and in front of it would see (top and two
    /// sides), 4 mm apart.
    fn box_surface(half: Vector3<f64>) -> Vec<Point3<f64>> {
        let mut out = Vec::new();
        let step = 0.004;
        let n = |h: f64| (2.0 * h / step).round() as i32;
        for i in 0..=n(half.x) {
            for j in 0..=n(half.y) {
                let x = -half.x + f64::from(i) * step;
                let y = -half.y + f64::from(j) * step;
                out.push(Point3::new(x, y, half.z));
            }
        }
        for i in 0..=n(half.x) {
            for k in 0..=n(half.z) {
                let x = -half.x + f64::from(i) * step;
                let z = -half.z + f64::from(k) * step;
                out.push(Point3::new(x, -half.y, z));
            }
        }
        for j in 0..=n(half.y) {
            for k in 0..=n(half.z) {
                let y = -half.y + f64::from(j) * step;
                let z = -half.z + f64::from(k) * step;
                out.push(Point3::new(-half.x, y, z));
            }
        }
        out
    }

    fn error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
        let d = a.inverse() * b;
        (d.translation.vector.norm(), d.rotation.angle())
    }

    #[test]
    fn recovers_a_known_motion_from_a_nearby_guess() {
        let source = box_surface(Vector3::new(0.06, 0.03, 0.02));
        let truth = Isometry3::from_parts(
            Translation3::new(0.4, -0.1, 0.3),
            UnitQuaternion::from_euler_angles(0.3, -0.2, 0.8),
        );
        let target: Vec<Point3<f64>> = source.iter().map(|p| truth * p).collect();
        // A guess 2 cm and 8 degrees off.
        let guess = Isometry3::from_parts(
            Translation3::new(0.012, -0.01, 0.012),
            UnitQuaternion::from_euler_angles(0.08, 0.05, -0.1),
        ) * truth;
        let (dt0, da0) = error(&guess, &truth);
        assert!(
            dt0 > 0.015 && da0 > 0.1,
            "the guess is {dt0} m, {da0} rad off"
        );
        let r = icp(&source, &target, &guess, &IcpSettings::default()).expect("registers");
        let (dt, da) = error(&r.transform, &truth);
        assert!(dt < 5e-4 && da < 5e-3, "off by {dt} m, {da} rad");
        assert!(r.rms < 1e-4, "rms {}", r.rms);
        assert!(r.inlier_fraction > 0.95, "{}", r.inlier_fraction);
        // A target prepared once gives the same fit.
        let prepared = IcpTarget::new(&target, &IcpSettings::default()).expect("target");
        assert_eq!(prepared.len(), target.len());
        let again = icp_to(&source, &prepared, &guess, &IcpSettings::default()).expect("registers");
        assert_eq!(again, r);
    }

    #[test]
    fn a_partial_target_still_registers() {
        // The target sees half the box's top, one side and the upper half of the other (enough
        // to fix every direction), moved by a small turn; the source sees the three faces whole.
        let half = Vector3::new(0.05, 0.02, 0.02);
        let source = box_surface(half);
        let truth = Isometry3::from_parts(
            Translation3::new(0.0, 0.01, -0.008),
            UnitQuaternion::from_euler_angles(0.1, 0.0, 0.05),
        );
        let target: Vec<Point3<f64>> = source
            .iter()
            .filter(|p| (p.x > -half.x + 1e-9 || p.z > 0.0) && (p.z < half.z - 1e-9 || p.y < 0.0))
            .map(|p| truth * p)
            .collect();
        let r = icp(
            &source,
            &target,
            &Isometry3::identity(),
            &IcpSettings::default(),
        )
        .expect("registers");
        let (dt, da) = error(&r.transform, &truth);
        assert!(dt < 2e-3 && da < 0.02, "off by {dt} m, {da} rad");
        assert!(r.inlier_fraction < 0.95 && r.inlier_fraction > 0.5);
    }

    #[test]
    fn bad_input_is_an_error() {
        let source = box_surface(Vector3::new(0.03, 0.03, 0.03));
        let far = Isometry3::translation(1.0, 0.0, 0.0);
        let target: Vec<Point3<f64>> = source.iter().map(|p| far * p).collect();
        assert!(matches!(
            icp(
                &source,
                &target,
                &Isometry3::identity(),
                &IcpSettings::default()
            ),
            Err(GeomError::Degenerate { .. })
        ));
        assert!(matches!(
            icp(&source[..3], &target, &far, &IcpSettings::default()),
            Err(GeomError::TooFewPoints { .. })
        ));
        let nan = vec![Point3::new(f64::NAN, 0.0, 0.0); 50];
        assert!(matches!(
            icp(&nan, &target, &far, &IcpSettings::default()),
            Err(GeomError::TooFewPoints { .. })
        ));
        let bad = IcpSettings {
            min_distance: 0.0,
            ..IcpSettings::default()
        };
        assert!(matches!(
            icp(&source, &target, &far, &bad),
            Err(GeomError::InvalidParameter { .. })
        ));
    }
}
