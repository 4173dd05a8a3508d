//! Fitting conservative collision spheres to link meshes.
//!
//! The surface of a link is cut into small triangles (edges no longer than
//! [`FitSettings::spacing`]); a small triangle is *covered* when all three corners lie in one sphere,
//! and then, a sphere being convex, the whole small triangle does. Candidate spheres are centred
//! inside the mesh, each with radius `distance to the surface + tolerance`, so that no point of a
//! candidate lies more than `tolerance` beyond the surface (the segment from the centre to any point
//! of the sphere leaves the mesh at least `distance` from the centre). Centres come from two
//! sources: a grid over the mesh's bounding box (kept where inside), and points spread over every
//! triangle stepped inward along its normal by 0.5 to 16 tolerances, which puts tight spheres along
//! edges and corners where grid points are too far in. A greedy set cover picks candidates by the
//! number of still-uncovered small triangles and interior grid points (a spatial grid limits each
//! candidate to the elements near it); whatever no candidate covers gets a small sphere of its own.
//! Redundant spheres are then dropped. The union therefore contains every vertex and the whole
//! surface of the mesh.
//!
//! The excess is reported two ways, both in metres: [`measure_excess`] spreads points at most
//! [`FitSettings::excess_spacing`] apart over every sphere's surface and measures those on the
//! boundary of the union and outside the mesh to the mesh surface (honest to about half the
//! spacing); [`excess_bound`] is a guaranteed bound from each sphere's radius and the depth of its
//! centre. [`surface_points_outside`] checks coverage on seeded random surface points.

use std::collections::BinaryHeap;
use std::path::{Path, PathBuf};

use nalgebra::{Point3, Vector3};

use crate::collision::{CollisionSpheres, LinkSpheres, SPHERES_FORMAT, Sphere};
use crate::error::{Result, RobotError};
use crate::mesh::TriMesh;
use crate::model::{Robot, Shape};
use crate::sample;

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
    /// Fewest points per sphere for measuring the excess.
    pub excess_samples: usize,
    /// Largest spacing of the points spread over each sphere to measure the excess (metres).
    pub excess_spacing: f64,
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
            excess_spacing: 5e-4,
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
        positive("excess_spacing", self.excess_spacing)?;
        Ok(())
    }
}

/// The result of fitting one mesh.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshFit {
    /// The spheres, whose union contains the mesh surface.
    pub spheres: Vec<Sphere>,
    /// The measured worst excess (metres), see [`measure_excess`].
    pub worst_excess: f64,
    /// A guaranteed bound on the excess (metres), see [`excess_bound`].
    pub excess_bound: f64,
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

/// A uniform grid of cells over a box, each listing the items whose anchor point falls in it, for
/// "what lies near this sphere" queries.
struct Grid {
    lo: Point3<f64>,
    cell: f64,
    dims: [usize; 3],
    cells: Vec<Vec<u32>>,
}

impl Grid {
    fn new(lo: Point3<f64>, hi: Point3<f64>, cell: f64) -> Self {
        let dims = [0, 1, 2].map(|k| (((hi[k] - lo[k]) / cell).floor() as usize + 1).min(512));
        Self {
            lo,
            cell,
            dims,
            cells: vec![Vec::new(); dims[0] * dims[1] * dims[2]],
        }
    }

    fn coord(&self, x: f64, k: usize) -> usize {
        (((x - self.lo[k]) / self.cell).floor().max(0.0) as usize).min(self.dims[k] - 1)
    }

    fn insert(&mut self, p: &Point3<f64>, item: u32) {
        let (i, j, k) = (self.coord(p.x, 0), self.coord(p.y, 1), self.coord(p.z, 2));
        self.cells[(i * self.dims[1] + j) * self.dims[2] + k].push(item);
    }

    /// Calls `f` with every item anchored within the box `centre +- reach`.
    fn near(&self, centre: &Point3<f64>, reach: f64, mut f: impl FnMut(u32)) {
        let lo = [0, 1, 2].map(|k| self.coord(centre[k] - reach, k));
        let hi = [0, 1, 2].map(|k| self.coord(centre[k] + reach, k));
        for i in lo[0]..=hi[0] {
            for j in lo[1]..=hi[1] {
                for k in lo[2]..=hi[2] {
                    for &item in &self.cells[(i * self.dims[1] + j) * self.dims[2] + k] {
                        f(item);
                    }
                }
            }
        }
    }
}

/// Candidate centres near the surface: from points spread over every triangle, steps of
/// `depths` along the inward normal, kept when inside the mesh.
fn offset_centres(mesh: &TriMesh, spacing: f64, depths: &[f64]) -> Vec<Point3<f64>> {
    // Outward normals when the signed volume is positive (counter-clockwise seen from outside).
    let volume: f64 = (0..mesh.triangles.len())
        .map(|k| {
            let [a, b, c] = mesh.corners(k);
            a.coords.dot(&b.coords.cross(&c.coords))
        })
        .sum();
    let inward = if volume >= 0.0 { -1.0 } else { 1.0 };
    let mut out = Vec::new();
    for k in 0..mesh.triangles.len() {
        let [a, b, c] = mesh.corners(k);
        let n = (b - a).cross(&(c - a));
        let Some(n) = n.try_normalize(1e-18) else {
            continue;
        };
        let longest = (b - a).norm().max((c - b).norm()).max((a - c).norm());
        let m = ((longest / spacing).ceil() as usize).clamp(1, 200);
        for i in 0..=m {
            for j in 0..=(m - i) {
                let (u, v) = (i as f64 / m as f64, j as f64 / m as f64);
                let p = a + (b - a) * u + (c - a) * v;
                for &d in depths {
                    let centre = p + n * (inward * d);
                    if mesh.contains(&centre) {
                        out.push(centre);
                    }
                }
            }
        }
    }
    out
}

/// Fits spheres to one closed mesh (see the module docs).
///
/// # Errors
/// [`RobotError::BadSetting`] for unusable settings.
#[allow(clippy::needless_range_loop)] // elements are indexed in several arrays at once
pub fn fit_mesh(mesh: &TriMesh, settings: &FitSettings) -> Result<MeshFit> {
    settings.validate()?;
    if mesh.triangles.is_empty() {
        return Ok(MeshFit {
            spheres: Vec::new(),
            worst_excess: 0.0,
            excess_bound: 0.0,
        });
    }
    let tol = settings.tolerance;
    let (lo, hi) = mesh.bounds();
    let extent = hi - lo;
    let size = extent.max();
    let h = settings.spacing.unwrap_or(tol).max(size / 300.0);
    let (points, tris) = refine(mesh, h);

    // Interior grid: candidate centres, and points the spheres must cover too.
    // The grid follows the mesh's size, not the tolerance: thin parts still get candidates.
    let g = (size / 40.0).max(5e-4);
    let counts = extent.map(|e| ((e / g).floor() as usize).max(1));
    let mut interior: Vec<Point3<f64>> = Vec::new();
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
                    interior.push(c);
                }
            }
        }
    }
    // Centres near the surface, where tight spheres must sit (by edges and corners above all).
    let depths: Vec<f64> = [0.5, 1.0, 2.0, 4.0, 8.0, 16.0]
        .iter()
        .map(|f| f * tol)
        .filter(|&d| d < 0.5 * size)
        .collect();
    let mut centres = offset_centres(mesh, (2.0 * tol).max(size / 150.0), &depths);
    centres.extend_from_slice(&interior);
    let candidates: Vec<Sphere> = centres
        .iter()
        .map(|&c| Sphere {
            center: c,
            radius: mesh.distance(&c) + tol,
        })
        .collect();

    // Elements to cover: small triangles, then interior points (as one-point elements), anchored
    // in a grid by their first corner.
    let n_tri = tris.len();
    let n_elem = n_tri + interior.len();
    let element_points = |e: usize| -> [Point3<f64>; 3] {
        if e < n_tri {
            let t = tris[e];
            [points[t[0]], points[t[1]], points[t[2]]]
        } else {
            let p = interior[e - n_tri];
            [p, p, p]
        }
    };
    let pad = Vector3::repeat(2.0 * h);
    let mut grid = Grid::new(lo - pad, hi + pad, (4.0 * tol).max(size / 60.0));
    for e in 0..n_elem {
        grid.insert(&element_points(e)[0], e as u32);
    }
    let contains_elem = |s: &Sphere, e: usize| element_points(e).iter().all(|p| s.contains(p));
    let members_of = |s: &Sphere| -> Vec<u32> {
        let mut list = Vec::new();
        grid.near(&s.center, s.radius, |e| {
            if contains_elem(s, e as usize) {
                list.push(e);
            }
        });
        list
    };
    let cover_lists: Vec<Vec<u32>> = candidates.iter().map(members_of).collect();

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
        if covered[e] {
            continue;
        }
        let pts = element_points(e);
        let center = Point3::from((pts[0].coords + pts[1].coords + pts[2].coords) / 3.0);
        let radius = pts.iter().map(|p| (p - center).norm()).fold(0.0, f64::max);
        let s = Sphere { center, radius };
        for m in members_of(&s) {
            covered[m as usize] = true;
        }
        covered[e] = true;
        chosen.push(s);
    }

    // Drop spheres whose every element another chosen sphere also covers, smallest first.
    let mut order: Vec<usize> = (0..chosen.len()).collect();
    order.sort_by(|&a, &b| chosen[a].radius.total_cmp(&chosen[b].radius));
    let mut count = vec![0u32; n_elem];
    let members: Vec<Vec<u32>> = chosen.iter().map(members_of).collect();
    for list in &members {
        for &e in list {
            count[e as usize] += 1;
        }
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
    let worst_excess = measure_excess(
        mesh,
        &spheres,
        settings.excess_spacing,
        settings.excess_samples,
    );
    let excess_bound = excess_bound(mesh, &spheres);
    Ok(MeshFit {
        spheres,
        worst_excess,
        excess_bound,
    })
}

/// A guaranteed upper bound on how far the union of `spheres` reaches beyond `mesh`: for a sphere
/// whose centre is inside at depth `d`, no point of it lies farther than `radius - d` from the
/// surface (the segment from the centre leaves the mesh at least `d` from the centre); for a
/// centre outside at distance `d`, `radius + d`. The largest of these over all spheres.
#[must_use]
pub fn excess_bound(mesh: &TriMesh, spheres: &[Sphere]) -> f64 {
    spheres
        .iter()
        .map(|s| {
            let d = mesh.distance(&s.center);
            if mesh.contains(&s.center) {
                s.radius - d
            } else {
                s.radius + d
            }
        })
        .fold(0.0, f64::max)
}

/// The measured worst excess of `spheres` over `mesh`: every sphere's surface is sampled with
/// points no farther than `spacing` apart (a Fibonacci lattice, at least `min_samples` points), and each sample that lies on the
/// boundary of the union (inside no other sphere) and outside the mesh is measured to the mesh
/// surface. The true worst excess exceeds this by at most about `spacing / 2` (distance to the mesh
/// changes no faster than position); [`excess_bound`] gives a guaranteed bound.
#[must_use]
pub fn measure_excess(mesh: &TriMesh, spheres: &[Sphere], spacing: f64, min_samples: usize) -> f64 {
    if spheres.is_empty() {
        return 0.0;
    }
    let spacing = if spacing.is_finite() && spacing > 0.0 {
        spacing
    } else {
        1e-3
    };
    let all: Vec<Sphere> = spheres.to_vec();
    let Some(bound) = Sphere::enclosing(&all) else {
        return 0.0;
    };
    let r_max = spheres.iter().map(|s| s.radius).fold(0.0, f64::max);
    let reach = Vector3::repeat(bound.radius);
    let mut grid = Grid::new(
        bound.center - reach,
        bound.center + reach,
        (2.0 * r_max).max(bound.radius / 100.0).max(1e-4),
    );
    for (i, s) in spheres.iter().enumerate() {
        grid.insert(&s.center, i as u32);
    }
    let mut worst = 0.0f64;
    for (i, s) in spheres.iter().enumerate() {
        // Samples spaced at most `spacing`: area per point 4 pi r^2 / n <= spacing^2.
        let area = 4.0 * std::f64::consts::PI * s.radius * s.radius;
        let n = ((area / (spacing * spacing)).ceil() as usize).clamp(min_samples.max(16), 400_000);
        for d in unit_sphere_points(n) {
            let p = s.center + d * s.radius;
            let mut buried = false;
            grid.near(&p, r_max, |j| {
                let t = &spheres[j as usize];
                if j as usize != i
                    && (p - t.center).norm_squared() < (t.radius * t.radius) * (1.0 - 1e-12)
                {
                    buried = true;
                }
            });
            if buried || mesh.contains(&p) {
                continue;
            }
            worst = worst.max(mesh.distance(&p));
        }
    }
    worst
}

/// How many of `per_triangle` seeded random points on every triangle of `mesh` lie outside the
/// union of `spheres` (0 for a covering set); a check of the fit beyond the mesh vertices.
#[must_use]
pub fn surface_points_outside(
    mesh: &TriMesh,
    spheres: &[Sphere],
    per_triangle: usize,
    seed: u64,
) -> usize {
    let mut rng = sample::generator(seed);
    let mut outside = 0;
    for k in 0..mesh.triangles.len() {
        let [a, b, c] = mesh.corners(k);
        for _ in 0..per_triangle {
            let p = sample::triangle_point(&mut rng, &a, &b, &c);
            if !spheres.iter().any(|s| s.contains(&p)) {
                outside += 1;
            }
        }
    }
    outside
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
            coarse_excess_bound: up(coarse_fit.excess_bound),
            spheres,
            worst_excess: up(fit.worst_excess),
            excess_bound: up(fit.excess_bound),
            mesh_vertices: g.mesh.vertices.len(),
        });
    }
    Ok(CollisionSpheres {
        format: SPHERES_FORMAT.to_owned(),
        robot: robot.name().to_owned(),
        tolerance: settings.tolerance,
        coarse_tolerance: settings.coarse_tolerance.max(settings.tolerance),
        links,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn excess_of_a_known_sphere_is_measured_and_bounded() {
        // One sphere of radius 0.07 around a cube of half side 0.04 (corners 0.069 out) reaches
        // 0.07 - 0.04 = 0.03 beyond the face centres, its farthest.
        let mesh = TriMesh::cuboid(&Vector3::new(0.04, 0.04, 0.04));
        let s = [Sphere {
            center: Point3::origin(),
            radius: 0.07,
        }];
        let measured = measure_excess(&mesh, &s, 5e-4, 64);
        assert!((measured - 0.03).abs() < 5e-4, "{measured}");
        assert!((excess_bound(&mesh, &s) - 0.03).abs() < 1e-12);
        assert_eq!(surface_points_outside(&mesh, &s, 20, 1), 0);
        let small = [Sphere {
            center: Point3::origin(),
            radius: 0.05,
        }];
        assert!(surface_points_outside(&mesh, &small, 20, 1) > 0);
    }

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
            excess_spacing: 1e-3,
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
        assert!(fit.excess_bound <= settings.tolerance + 1e-9);
        // The measure is honest: the spheres do reach out, close to the allowed excess.
        assert!(
            fit.worst_excess > 0.5 * settings.tolerance,
            "{}",
            fit.worst_excess
        );
        assert_eq!(surface_points_outside(&mesh, &fit.spheres, 200, 3), 0);
        assert!(fit.spheres.len() < 600, "{} spheres", fit.spheres.len());
    }
}
