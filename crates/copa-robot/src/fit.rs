//! Fitting conservative collision spheres to link meshes.
//!
//! The surface of a link is cut into small triangles (edges no longer than
//! [`FitSettings::spacing`]); a small triangle is *covered* when all three corners lie in one sphere,
//! and then, a sphere being convex, the whole small triangle does. Candidate spheres sit on a grid
//! of points inside the mesh, each with radius `distance to the surface + tolerance`, so that no
//! point of a candidate lies more than `tolerance` beyond the surface (the segment from the centre
//! to any point of the sphere leaves the mesh at least `distance` from the centre). A greedy set
//! cover picks candidates by the number of still-uncovered small triangles and interior grid points;
//! whatever no candidate covers gets a small sphere of its own. Redundant spheres are then dropped.
//! The union therefore contains every vertex and the whole surface of the mesh.
//!
//! The reported excess is measured, not assumed: points spread over every sphere's surface that are
//! on the boundary of the union and outside the mesh are measured to the mesh surface.

use std::collections::BinaryHeap;
use std::path::{Path, PathBuf};

use nalgebra::{Point3, Vector3};

use crate::collision::{CollisionSpheres, LinkSpheres, SPHERES_FORMAT, Sphere};
use crate::error::{Result, RobotError};
use crate::mesh::TriMesh;
use crate::model::{Robot, Shape};

/// Settings of the sphere fit.
#[derive(Debug, Clone, PartialEq)]
pub struct FitSettings {
    /// How far a fine sphere may reach beyond the surface (metres).
    pub tolerance: f64,
    /// The same for the coarse level (metres).
    pub coarse_tolerance: f64,
    /// Longest edge of the small triangles the surface is cut into (metres); `None` for the
    /// tolerance.
    pub spacing: Option<f64>,
    /// Points per sphere for measuring the excess.
    pub excess_samples: usize,
    /// Sides of the prism that stands in for a URDF cylinder.
    pub cylinder_sides: u32,
}

impl Default for FitSettings {
    /// A 5 mm tolerance for the fine spheres, 25 mm for the coarse ones.
    fn default() -> Self {
        Self {
            tolerance: 0.005,
            coarse_tolerance: 0.025,
            spacing: None,
            excess_samples: 400,
            cylinder_sides: 24,
        }
    }
}

impl FitSettings {
    fn validate(&self) -> Result<()> {
        let positive = |name: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(RobotError::BadSetting {
                    name,
                    value: v.to_string(),
                    message: "must be a finite positive number (metres)".into(),
                })
            }
        };
        positive("tolerance", self.tolerance)?;
        positive("coarse_tolerance", self.coarse_tolerance)?;
        if let Some(s) = self.spacing {
            positive("spacing", s)?;
        }
        Ok(())
    }
}

/// The result of fitting one mesh.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshFit {
    /// The spheres, whose union contains the mesh surface.
    pub spheres: Vec<Sphere>,
    /// The measured worst excess (metres).
    pub worst_excess: f64,
}

/// Points spread evenly over the unit sphere (a Fibonacci lattice).
fn unit_sphere_points(n: usize) -> Vec<Vector3<f64>> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let a = golden * i as f64;
            Vector3::new(r * a.cos(), r * a.sin(), z)
        })
        .collect()
}

/// Cuts every triangle into `m^2` small ones with edges no longer than `h`; returns the points and
/// the small triangles as point indices.
fn refine(mesh: &TriMesh, h: f64) -> (Vec<Point3<f64>>, Vec<[usize; 3]>) {
    let mut points = Vec::new();
    let mut tris = Vec::new();
    for k in 0..mesh.triangles.len() {
        let [a, b, c] = mesh.corners(k);
        let longest = (b - a).norm().max((c - b).norm()).max((a - c).norm());
        // Bounded so that a huge triangle with a tiny spacing cannot exhaust memory.
        let m = ((longest / h).ceil() as usize).clamp(1, 400);
        let base = points.len();
        let idx = |i: usize, j: usize| base + i * (m + 1) - i * (i.saturating_sub(1)) / 2 + j;
        for i in 0..=m {
            for j in 0..=(m - i) {
                let (u, v) = (i as f64 / m as f64, j as f64 / m as f64);
                points.push(a + (b - a) * u + (c - a) * v);
            }
        }
        // Row i holds m + 1 - i points; the index formula above follows that layout.
        for i in 0..m {
            for j in 0..(m - i) {
                tris.push([idx(i, j), idx(i + 1, j), idx(i, j + 1)]);
                if j + 1 < m - i {
                    tris.push([idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)]);
                }
            }
        }
    }
    (points, tris)
}

/// Fits spheres to one closed mesh (see the module docs).
#[allow(clippy::needless_range_loop)] // elements are indexed in several arrays at once
///
/// # Errors
/// [`RobotError::BadSetting`] for unusable settings.
pub fn fit_mesh(mesh: &TriMesh, settings: &FitSettings) -> Result<MeshFit> {
    settings.validate()?;
    if mesh.triangles.is_empty() {
        return Ok(MeshFit {
            spheres: Vec::new(),
            worst_excess: 0.0,
        });
    }
    let tol = settings.tolerance;
    let (lo, hi) = mesh.bounds();
    let extent = hi - lo;
    let h = settings.spacing.unwrap_or(tol).max(extent.max() / 300.0);
    let (points, tris) = refine(mesh, h);

    // Interior grid: candidate centres, and points the spheres must cover too.
    // The grid follows the mesh's size, not the tolerance: thin parts still get candidates.
    let g = (extent.max() / 40.0).max(5e-4);
    let counts = extent.map(|e| ((e / g).floor() as usize).max(1));
    let mut interior: Vec<(Point3<f64>, f64)> = Vec::new();
    for i in 0..counts.x {
        for j in 0..counts.y {
            for k in 0..counts.z {
                let c = lo
                    + Vector3::new(
                        (i as f64 + 0.5) * extent.x / counts.x as f64,
                        (j as f64 + 0.5) * extent.y / counts.y as f64,
                        (k as f64 + 0.5) * extent.z / counts.z as f64,
                    );
                if mesh.contains(&c) {
                    interior.push((c, mesh.distance(&c)));
                }
            }
        }
    }

    // Elements to cover: small triangles, then interior points (as one-point elements).
    let n_tri = tris.len();
    let n_elem = n_tri + interior.len();
    let element_points = |e: usize| -> [Point3<f64>; 3] {
        if e < n_tri {
            let t = tris[e];
            [points[t[0]], points[t[1]], points[t[2]]]
        } else {
            let p = interior[e - n_tri].0;
            [p, p, p]
        }
    };
    let candidates: Vec<Sphere> = interior
        .iter()
        .map(|&(c, d)| Sphere {
            center: c,
            radius: d + tol,
        })
        .collect();
    let mut cover_lists: Vec<Vec<u32>> = Vec::with_capacity(candidates.len());
    let mut inside = vec![false; points.len()];
    for s in &candidates {
        let r2 = s.radius * s.radius;
        for (flag, p) in inside.iter_mut().zip(&points) {
            *flag = (p - s.center).norm_squared() <= r2;
        }
        let mut list = Vec::new();
        for (e, t) in tris.iter().enumerate() {
            if inside[t[0]] && inside[t[1]] && inside[t[2]] {
                list.push(e as u32);
            }
        }
        for (k, (p, _)) in interior.iter().enumerate() {
            if (p - s.center).norm_squared() <= r2 {
                list.push((n_tri + k) as u32);
            }
        }
        cover_lists.push(list);
    }

    // Lazy greedy set cover: a candidate's gain only shrinks as elements get covered.
    let mut covered = vec![false; n_elem];
    let mut chosen: Vec<Sphere> = Vec::new();
    let mut heap: BinaryHeap<(usize, usize)> = cover_lists
        .iter()
        .enumerate()
        .map(|(i, l)| (l.len(), i))
        .collect();
    while let Some((gain, i)) = heap.pop() {
        if gain == 0 {
            break;
        }
        let fresh = cover_lists[i]
            .iter()
            .filter(|&&e| !covered[e as usize])
            .count();
        if fresh == 0 {
            continue;
        }
        if heap.peek().is_some_and(|&(g2, _)| g2 > fresh) {
            heap.push((fresh, i));
            continue;
        }
        for &e in &cover_lists[i] {
            covered[e as usize] = true;
        }
        chosen.push(candidates[i]);
    }
    // Whatever is left gets a sphere through its own corners.
    for e in 0..n_elem {
        if covered[e]
            || chosen
                .iter()
                .any(|s| element_points(e).iter().all(|p| s.contains(p)))
        {
            continue;
        }
        let pts = element_points(e);
        let center = Point3::from((pts[0].coords + pts[1].coords + pts[2].coords) / 3.0);
        let radius = pts.iter().map(|p| (p - center).norm()).fold(0.0, f64::max);
        chosen.push(Sphere { center, radius });
    }

    // Drop spheres whose every element another chosen sphere also covers, smallest first.
    let contains_elem = |s: &Sphere, e: usize| element_points(e).iter().all(|p| s.contains(p));
    let mut order: Vec<usize> = (0..chosen.len()).collect();
    order.sort_by(|&a, &b| chosen[a].radius.total_cmp(&chosen[b].radius));
    let mut count = vec![0u32; n_elem];
    let mut members: Vec<Vec<u32>> = Vec::with_capacity(chosen.len());
    for s in &chosen {
        let list: Vec<u32> = (0..n_elem)
            .filter(|&e| contains_elem(s, e))
            .map(|e| e as u32)
            .collect();
        for &e in &list {
            count[e as usize] += 1;
        }
        members.push(list);
    }
    let mut keep = vec![true; chosen.len()];
    for &i in &order {
        if members[i].iter().all(|&e| count[e as usize] >= 2) {
            keep[i] = false;
            for &e in &members[i] {
                count[e as usize] -= 1;
            }
        }
    }
    let spheres: Vec<Sphere> = chosen
        .into_iter()
        .zip(keep)
        .filter_map(|(s, k)| k.then_some(s))
        .collect();
    let worst_excess = measure_excess(mesh, &spheres, settings.excess_samples);
    Ok(MeshFit {
        spheres,
        worst_excess,
    })
}

/// The largest distance from a point on the boundary of the union of `spheres` that lies outside
/// `mesh` to the mesh surface, over `samples` points per sphere.
#[must_use]
pub fn measure_excess(mesh: &TriMesh, spheres: &[Sphere], samples: usize) -> f64 {
    let dirs = unit_sphere_points(samples.max(1));
    let mut worst = 0.0f64;
    for (i, s) in spheres.iter().enumerate() {
        for d in &dirs {
            let p = s.center + d * s.radius;
            let buried = spheres.iter().enumerate().any(|(j, t)| {
                j != i && (p - t.center).norm_squared() < (t.radius * t.radius) * (1.0 - 1e-12)
            });
            if buried || mesh.contains(&p) {
                continue;
            }
            worst = worst.max(mesh.distance(&p));
        }
    }
    worst
}

/// The collision geometry of one link, gathered into one mesh in the link frame, plus the URDF's
/// own spheres (kept as they are).
#[derive(Debug, Clone, Default)]
pub struct LinkGeometry {
    /// The link's name.
    pub link: String,
    /// Meshes, boxes and cylinders of the link as one triangle mesh in the link frame.
    pub mesh: TriMesh,
    /// Spheres (and capsule caps) given by the URDF, in the link frame.
    pub spheres: Vec<Sphere>,
}

/// Gathers the collision geometry of every link that has some, resolving mesh files with
/// [`Robot::resolve_mesh`].
///
/// # Errors
/// [`RobotError::MeshNotFound`], [`RobotError::Io`] and [`RobotError::Mesh`] for mesh files.
pub fn link_geometry(
    robot: &Robot,
    urdf_dir: Option<&Path>,
    mesh_dirs: &[PathBuf],
    settings: &FitSettings,
) -> Result<Vec<LinkGeometry>> {
    let mut out = Vec::new();
    for link in robot.links() {
        if link.collision.is_empty() {
            continue;
        }
        let mut g = LinkGeometry {
            link: link.name.clone(),
            ..LinkGeometry::default()
        };
        for c in &link.collision {
            let pose = c.link_from_shape;
            match &c.shape {
                Shape::Box { half_extents } => g.mesh.append(&TriMesh::cuboid(half_extents), &pose),
                Shape::Cylinder { radius, length } => g.mesh.append(
                    &TriMesh::cylinder(*radius, *length, settings.cylinder_sides),
                    &pose,
                ),
                Shape::Sphere { radius } => g.spheres.push(Sphere {
                    center: pose * Point3::origin(),
                    radius: *radius,
                }),
                Shape::Capsule { radius, length } => {
                    // Spheres along the axis, spaced so that the gaps bulge by at most the tolerance.
                    let step = (2.0 * (2.0 * radius * settings.tolerance).sqrt()).max(1e-4);
                    let n = ((length / step).ceil() as usize).clamp(1, 1000);
                    let inflate = (radius * radius + (0.5 * length / n as f64).powi(2)).sqrt();
                    for k in 0..=n {
                        let z = -0.5 * length + length * k as f64 / n as f64;
                        g.spheres.push(Sphere {
                            center: pose * Point3::new(0.0, 0.0, z),
                            radius: inflate,
                        });
                    }
                }
                Shape::Mesh { filename, scale } => {
                    let path = Robot::resolve_mesh(&link.name, filename, urdf_dir, mesh_dirs)?;
                    let mut m = TriMesh::from_stl_file(&path)?;
                    m.scale(scale);
                    g.mesh.append(&m, &pose);
                }
            }
        }
        out.push(g);
    }
    Ok(out)
}

/// Rounds a sphere outward to micrometres so that a written file still contains what it did.
fn round_out(s: &Sphere) -> Sphere {
    let q = |x: f64| (x * 1e6).round() / 1e6;
    Sphere {
        center: s.center.map(q),
        radius: ((s.radius + 2e-6) * 1e6).ceil() / 1e6,
    }
}

/// Fits every link of `robot` (see [`link_geometry`] for how meshes are found).
///
/// # Errors
/// The errors of [`link_geometry`] and [`fit_mesh`].
pub fn fit_robot(
    robot: &Robot,
    urdf_dir: Option<&Path>,
    mesh_dirs: &[PathBuf],
    settings: &FitSettings,
) -> Result<CollisionSpheres> {
    settings.validate()?;
    let mut links = Vec::new();
    for g in link_geometry(robot, urdf_dir, mesh_dirs, settings)? {
        let fit = fit_mesh(&g.mesh, settings)?;
        let coarse_settings = FitSettings {
            tolerance: settings.coarse_tolerance.max(settings.tolerance),
            ..settings.clone()
        };
        let coarse_fit = fit_mesh(&g.mesh, &coarse_settings)?;
        let level = |fit: &MeshFit| {
            let mut v: Vec<Sphere> = fit
                .spheres
                .iter()
                .chain(&g.spheres)
                .map(round_out)
                .collect();
            v.sort_by(|a, b| b.radius.total_cmp(&a.radius));
            v
        };
        let spheres = level(&fit);
        let coarse = level(&coarse_fit);
        let all: Vec<Sphere> = spheres.iter().chain(&coarse).copied().collect();
        let Some(bound) = Sphere::enclosing(&all) else {
            continue;
        };
        let up = |x: f64| (x * 1e6).ceil() / 1e6;
        links.push(LinkSpheres {
            link: g.link,
            bound: round_out(&bound),
            coarse,
            coarse_excess: up(coarse_fit.worst_excess),
            spheres,
            worst_excess: up(fit.worst_excess),
            mesh_vertices: g.mesh.vertices.len(),
        });
    }
    Ok(CollisionSpheres {
        format: SPHERES_FORMAT.to_owned(),
        robot: robot.name().to_owned(),
        tolerance: settings.tolerance,
        links,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refine_covers_the_triangle_exactly() {
        let mesh = TriMesh::cuboid(&Vector3::new(0.05, 0.05, 0.05));
        let (points, tris) = refine(&mesh, 0.02);
        let area: f64 = tris
            .iter()
            .map(|t| {
                0.5 * (points[t[1]] - points[t[0]])
                    .cross(&(points[t[2]] - points[t[0]]))
                    .norm()
            })
            .sum();
        assert!(
            (area - mesh.area()).abs() < 1e-12,
            "{area} vs {}",
            mesh.area()
        );
    }

    #[test]
    fn a_box_is_covered_with_bounded_excess() {
        let mesh = TriMesh::cuboid(&Vector3::new(0.04, 0.02, 0.1));
        let settings = FitSettings {
            tolerance: 0.004,
            excess_samples: 200,
            ..FitSettings::default()
        };
        let fit = fit_mesh(&mesh, &settings).expect("fit");
        for v in &mesh.vertices {
            assert!(
                fit.spheres.iter().any(|s| s.contains(v)),
                "vertex {v} outside"
            );
        }
        assert!(
            fit.worst_excess <= settings.tolerance + 1e-9,
            "excess {}",
            fit.worst_excess
        );
        assert!(fit.spheres.len() < 600, "{} spheres", fit.spheres.len());
    }
}
