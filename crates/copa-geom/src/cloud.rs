//! Point clouds: organised clouds from depth images, voxel downsampling and normals.
//!
//! An [`OrganizedCloud`] keeps one 3D point per pixel (row-major, world frame, metres) and NaN where the
//! depth image had no reading, so that image masks index it directly.

use std::collections::BTreeMap;
use std::num::NonZero;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Isometry3, Matrix3, Point3, SymmetricEigen, Unit, Vector3};

use crate::GeomError;
use crate::camera::PinholeCamera;
use crate::mask::Mask;

/// A pixel `(u, v)` with its 3D point.
pub type PixelPoint = ((usize, usize), Point3<f64>);

/// One world-frame point per pixel of a depth image; NaN coordinates where there is no reading.
#[derive(Debug, Clone, PartialEq)]
pub struct OrganizedCloud {
    width: usize,
    height: usize,
    points: Vec<Point3<f64>>,
}

fn nan_point() -> Point3<f64> {
    Point3::new(f64::NAN, f64::NAN, f64::NAN)
}

impl OrganizedCloud {
    /// Back-projects a depth image (row-major, `f32` metres along the optical axis, NaN / 0 / negative
    /// for "no reading") through `camera` and maps the points into the world with `world_from_camera`.
    pub fn from_depth(
        depth: &[f32],
        camera: &PinholeCamera,
        world_from_camera: &Isometry3<f64>,
    ) -> Result<OrganizedCloud, GeomError> {
        camera.validate()?;
        if depth.len() != camera.pixel_count() {
            return Err(GeomError::SizeMismatch {
                what: "depth image vs camera".into(),
                expected: format!(
                    "{}x{} = {} pixels",
                    camera.width,
                    camera.height,
                    camera.pixel_count()
                ),
                got: format!("{} pixels", depth.len()),
            });
        }
        let rays = camera.ray_table();
        let points = depth
            .iter()
            .zip(&rays)
            .map(|(&d, ray)| {
                if d.is_finite() && d > 0.0 {
                    world_from_camera * Point3::from(ray * f64::from(d))
                } else {
                    nan_point()
                }
            })
            .collect();
        Ok(OrganizedCloud {
            width: camera.width as usize,
            height: camera.height as usize,
            points,
        })
    }

    /// Wraps per-pixel points (row-major); non-finite points mean "no reading".
    pub fn from_points(
        width: usize,
        height: usize,
        points: Vec<Point3<f64>>,
    ) -> Result<OrganizedCloud, GeomError> {
        if points.len() != width * height {
            return Err(GeomError::SizeMismatch {
                what: "organised cloud".into(),
                expected: format!("{width}x{height} = {} points", width * height),
                got: format!("{} points", points.len()),
            });
        }
        Ok(OrganizedCloud {
            width,
            height,
            points,
        })
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Every point, row-major, NaN where there is no reading.
    pub fn points(&self) -> &[Point3<f64>] {
        &self.points
    }

    /// The point at pixel `(u, v)`, `None` outside the image or where there is no reading.
    pub fn get(&self, u: usize, v: usize) -> Option<Point3<f64>> {
        if u >= self.width || v >= self.height {
            return None;
        }
        let p = self.points[v * self.width + u];
        is_finite(&p).then_some(p)
    }

    /// The valid points, in row-major order.
    pub fn valid_points(&self) -> Vec<Point3<f64>> {
        self.points.iter().copied().filter(is_finite).collect()
    }

    /// Number of pixels with a reading.
    pub fn valid_count(&self) -> usize {
        self.points.iter().filter(|p| is_finite(p)).count()
    }

    /// The valid points under a mask of the same size, with their pixels `(u, v)`.
    pub fn masked(&self, mask: &Mask) -> Result<Vec<PixelPoint>, GeomError> {
        if mask.width() != self.width || mask.height() != self.height {
            return Err(GeomError::SizeMismatch {
                what: "mask vs organised cloud".into(),
                expected: format!("{}x{}", self.width, self.height),
                got: format!("{}x{}", mask.width(), mask.height()),
            });
        }
        Ok(mask
            .pixels()
            .filter_map(|(u, v)| self.get(u, v).map(|p| ((u, v), p)))
            .collect())
    }
}

/// Whether all three coordinates are finite.
pub fn is_finite(p: &Point3<f64>) -> bool {
    p.x.is_finite() && p.y.is_finite() && p.z.is_finite()
}

/// Replaces the points in each cubic voxel of edge `voxel` (metres) by their centroid.
///
/// Non-finite points are dropped. The output is ordered by voxel index (z, then y, then x), so it does
/// not depend on the input order.
pub fn voxel_downsample(points: &[Point3<f64>], voxel: f64) -> Result<Vec<Point3<f64>>, GeomError> {
    if !(voxel.is_finite() && voxel > 0.0) {
        return Err(GeomError::InvalidParameter {
            what: "voxel size".into(),
            value: voxel,
            why: "must be positive and finite".into(),
        });
    }
    let mut cells: BTreeMap<(i64, i64, i64), (Vector3<f64>, usize)> = BTreeMap::new();
    for p in points.iter().filter(|p| is_finite(p)) {
        let key = (
            (p.z / voxel).floor() as i64,
            (p.y / voxel).floor() as i64,
            (p.x / voxel).floor() as i64,
        );
        let cell = cells.entry(key).or_insert((Vector3::zeros(), 0));
        cell.0 += p.coords;
        cell.1 += 1;
    }
    Ok(cells
        .into_values()
        .map(|(sum, n)| Point3::from(sum / n as f64))
        .collect())
}

/// Settings of [`estimate_normals`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NormalSettings {
    /// Number of neighbours (including the point itself) in each local PCA.
    pub neighbours: usize,
    /// Neighbours farther than this (metres) are ignored; `f64::INFINITY` for none.
    pub max_radius: f64,
    /// Normals are flipped to point toward this point (usually the camera centre in the world).
    pub viewpoint: Option<Point3<f64>>,
}

impl Default for NormalSettings {
    fn default() -> Self {
        NormalSettings {
            neighbours: 16,
            max_radius: f64::INFINITY,
            viewpoint: None,
        }
    }
}

/// A normal estimate: the unit normal and the surface variation `lambda_min / (sum of eigenvalues)`
/// (0 on a plane, up to 1/3 for isotropic scatter).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Normal {
    /// Unit normal.
    pub normal: Unit<Vector3<f64>>,
    /// Surface variation, a curvature measure.
    pub curvature: f64,
}

/// Estimates a normal at every point by PCA over its nearest neighbours (kd-tree).
///
/// Returns `None` for non-finite points and for points with fewer than three usable neighbours.
pub fn estimate_normals(
    points: &[Point3<f64>],
    settings: &NormalSettings,
) -> Result<Vec<Option<Normal>>, GeomError> {
    let k = NonZero::new(settings.neighbours)
        .filter(|k| k.get() >= 3)
        .ok_or_else(|| GeomError::InvalidParameter {
            what: "normal neighbours".into(),
            value: settings.neighbours as f64,
            why: "at least 3 neighbours are needed".into(),
        })?;
    if settings.max_radius.is_nan() || settings.max_radius <= 0.0 {
        return Err(GeomError::InvalidParameter {
            what: "normal max_radius".into(),
            value: settings.max_radius,
            why: "must be positive".into(),
        });
    }
    let valid: Vec<usize> = (0..points.len())
        .filter(|&i| is_finite(&points[i]))
        .collect();
    let coords: Vec<[f64; 3]> = valid
        .iter()
        .map(|&i| [points[i].x, points[i].y, points[i].z])
        .collect();
    let mut out = vec![None; points.len()];
    if coords.len() < 3 {
        return Ok(out);
    }
    let tree: ImmutableKdTree<f64, 3> = ImmutableKdTree::new_from_slice(&coords);
    let r2 = settings.max_radius * settings.max_radius;
    for (slot, query) in valid.iter().zip(&coords) {
        let neighbours = tree.nearest_n::<SquaredEuclidean>(query, k);
        let near: Vec<Vector3<f64>> = neighbours
            .iter()
            .filter(|n| n.distance <= r2)
            .map(|n| {
                let c = coords[n.item as usize];
                Vector3::new(c[0], c[1], c[2])
            })
            .collect();
        if near.len() < 3 {
            continue;
        }
        let Some((normal, curvature)) = pca_normal(&near) else {
            continue;
        };
        let mut normal = normal;
        if let Some(view) = settings.viewpoint
            && normal.dot(&(view - points[*slot])) < 0.0
        {
            normal = -normal;
        }
        out[*slot] = Some(Normal {
            normal: Unit::new_normalize(normal),
            curvature,
        });
    }
    Ok(out)
}

/// A plane normal by principal component analysis: the eigenvector of the smallest eigenvalue of
/// the scatter of `points`, with the surface variation `lambda_min / (sum of eigenvalues)` (0 on a
/// plane, up to 1/3 for isotropic scatter).
///
/// The normal has unit length and no chosen sign (turn it toward a viewpoint as needed). Pass at
/// least three finite points; `None` when the eigenvector cannot be computed (for example from
/// non-finite input).
pub fn pca_normal(points: &[Vector3<f64>]) -> Option<(Vector3<f64>, f64)> {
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
    let total: f64 = eig.eigenvalues.iter().map(|l| l.max(0.0)).sum();
    let normal = eig.eigenvectors.column(imin).into_owned();
    if normal.norm().is_nan() || normal.norm() <= 0.5 {
        return None;
    }
    let curvature = if total > 0.0 {
        eig.eigenvalues[imin].max(0.0) / total
    } else {
        0.0
    };
    Some((normal, curvature))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depth_to_cloud_round_trip_and_holes() {
        let camera = PinholeCamera::new(4, 3, 100.0, 100.0, 1.5, 1.0).expect("camera");
        let world_from_camera = Isometry3::new(
            Vector3::new(0.1, 0.2, 1.0),
            Vector3::new(std::f64::consts::PI, 0.0, 0.0),
        );
        let mut depth = vec![0.5f32; 12];
        depth[5] = f32::NAN;
        depth[6] = 0.0;
        let cloud = OrganizedCloud::from_depth(&depth, &camera, &world_from_camera).expect("cloud");
        assert_eq!(cloud.valid_count(), 10);
        assert!(cloud.get(1, 1).is_none());
        assert!(cloud.get(2, 1).is_none());
        let p = cloud.get(0, 0).expect("reading");
        let p_camera = world_from_camera.inverse() * p;
        assert!((p_camera.z - 0.5).abs() < 1e-7);
        let px = camera.project(&p_camera).expect("in front");
        assert!((px.x - 0.0).abs() < 1e-9 && (px.y - 0.0).abs() < 1e-9);
        // Camera looking down (rotated pi about x): depth goes to -z in the world.
        assert!((p.z - 0.5).abs() < 1e-6);
    }

    #[test]
    fn depth_size_mismatch_is_an_error() {
        let camera = PinholeCamera::new(4, 3, 100.0, 100.0, 1.5, 1.0).expect("camera");
        let err = OrganizedCloud::from_depth(&[1.0; 5], &camera, &Isometry3::identity());
        assert!(matches!(err, Err(GeomError::SizeMismatch { .. })));
    }

    #[test]
    fn voxel_downsampling_merges_cells_deterministically() {
        let pts = vec![
            Point3::new(0.01, 0.01, 0.01),
            Point3::new(0.03, 0.01, 0.01),
            Point3::new(0.11, 0.01, 0.01),
            Point3::new(f64::NAN, 0.0, 0.0),
        ];
        let a = voxel_downsample(&pts, 0.05).expect("ok");
        assert_eq!(a.len(), 2);
        assert!((a[0] - Point3::new(0.02, 0.01, 0.01)).norm() < 1e-12);
        let mut rev = pts.clone();
        rev.reverse();
        assert_eq!(voxel_downsample(&rev, 0.05).expect("ok"), a);
        assert!(voxel_downsample(&pts, 0.0).is_err());
    }

    #[test]
    fn normals_of_a_plane_face_the_viewpoint() {
        let mut pts = Vec::new();
        for i in 0..20 {
            for j in 0..20 {
                let (x, y) = (i as f64 * 0.01, j as f64 * 0.01);
                pts.push(Point3::new(x, y, 0.3 * x - 0.2 * y));
            }
        }
        pts.push(Point3::new(f64::NAN, 0.0, 0.0));
        let settings = NormalSettings {
            viewpoint: Some(Point3::new(0.1, 0.1, 5.0)),
            ..Default::default()
        };
        let normals = estimate_normals(&pts, &settings).expect("ok");
        let truth = Vector3::new(-0.3, 0.2, 1.0).normalize();
        for n in normals.iter().take(400) {
            let n = n.expect("normal");
            assert!(n.normal.dot(&truth) > 1.0 - 1e-9, "{:?}", n.normal);
            assert!(n.curvature < 1e-9);
        }
        assert!(normals[400].is_none());
        assert!(
            estimate_normals(
                &pts,
                &NormalSettings {
                    neighbours: 2,
                    ..settings
                }
            )
            .is_err()
        );
    }
}
