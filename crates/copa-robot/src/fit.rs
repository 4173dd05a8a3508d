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
//! edges and corners where grid points are too far in. A triangle shorter than the spacing of
//! those points gives its corners and centre, each only where no earlier one with a normal within
//! about 20 degrees lies in the same cell half the spacing wide, so a finely cut mesh gets as many
//! candidates as its area and edges need, not three points at every depth for each triangle. A
//! greedy set cover picks candidates by the number of still-uncovered small triangles and interior
//! grid points (a spatial grid limits each candidate to the elements near it); whatever no
//! candidate covers gets a small sphere of its own. Triangles no longer than a quarter of the
//! spacing are not elements one by one: they are grouped into patches by the cell a quarter of
//! the spacing wide that holds their centre and by their facing, and a patch is covered when all
//! its corners lie in one sphere, so a finely cut mesh (a CAD export of hundreds of thousands of
//! triangles) has as many elements as its area calls for. A candidate's list holds each cell of
//! interior points that lies wholly inside it as one entry.
//! Redundant spheres are then dropped. The union therefore contains every vertex and the whole
//! surface of the mesh.
//!
//! The excess is reported two ways, both in metres: [`measure_excess`] spreads points at most
//! [`FitSettings::excess_spacing`] apart over every sphere's surface and measures those on the
//! boundary of the union and outside the mesh to the mesh surface (honest to about half the
//! spacing); [`excess_bound`] is a guaranteed bound from each sphere's radius and the depth of its
//! centre. [`surface_points_outside`] checks coverage on seeded random surface points.
//!
//! The fit runs on [`FitSettings::threads`] threads (one per core by default) and writes the same
//! spheres whatever their number. Inside tests skip points outside the mesh's bounding box and
//! sum the winding number over far parts of the mesh through their boundary edges, distances
//! look only at nearby triangles (both on a bounding-volume hierarchy), and the excess is
//! measured only at samples farther from the surface than the worst found so far; each gives
//! the answers of the plain computation.

use std::collections::BinaryHeap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};

use nalgebra::{Point3, Vector3};

use crate::collision::{CollisionSpheres, LinkSpheres, SPHERES_FORMAT, Sphere};
use crate::error::{Result, RobotError};
use crate::mesh::{TriMesh, TriangleTree};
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
    /// Threads to fit with; 0 for one per core. The spheres are the same whatever the count.
    pub threads: usize,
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
            threads: 0,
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

/// The number of threads `threads` asks for (0: one per core).
fn thread_count(threads: usize) -> usize {
    if threads > 0 {
        threads
    } else {
        std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
    }
}

/// `items.iter().map(f).collect()` on up to `threads` threads, which take blocks of items as
/// they finish the last (the work per item varies); the results are in the items' order.
fn par_map<T: Sync, R: Send>(items: &[T], threads: usize, f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    const BLOCK: usize = 16;
    let threads = thread_count(threads).min(items.len().div_ceil(BLOCK));
    if threads <= 1 {
        return items.iter().map(f).collect();
    }
    let next = AtomicUsize::new(0);
    let mut blocks: Vec<(usize, Vec<R>)> = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..threads)
            .map(|_| {
                scope.spawn(|| {
                    let mut done = Vec::new();
                    loop {
                        let b = next.fetch_add(BLOCK, Ordering::Relaxed);
                        if b >= items.len() {
                            return done;
                        }
                        let e = (b + BLOCK).min(items.len());
                        done.push((b, items[b..e].iter().map(&f).collect::<Vec<R>>()));
                    }
                })
            })
            .collect();
        workers
            .into_iter()
            .flat_map(|w| w.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
            .collect()
    });
    blocks.sort_unstable_by_key(|b| b.0);
    blocks.into_iter().flat_map(|b| b.1).collect()
}

/// [`TriMesh::contains`] and [`TriMesh::distance`] of one mesh, with the same answers, faster:
/// a point outside the mesh's bounding box is outside its convex hull, where the winding
/// number is below one half whether or not the mesh is closed, so it is not summed there;
/// elsewhere the winding number sums far parts of the mesh through their boundary edges (see
/// [`TriangleTree`]); and distances look only at the triangles near the point.
struct Solid<'a> {
    lo: Point3<f64>,
    hi: Point3<f64>,
    tree: TriangleTree<'a>,
}

impl<'a> Solid<'a> {
    fn new(mesh: &'a TriMesh) -> Self {
        let (lo, hi) = mesh.bounds();
        Self {
            lo,
            hi,
            tree: TriangleTree::new(mesh),
        }
    }

    fn contains(&self, p: &Point3<f64>) -> bool {
        let inside_box = (0..3).all(|k| p[k] >= self.lo[k] && p[k] <= self.hi[k]);
        inside_box && self.tree.winding_number(p).abs() > 0.5
    }

    fn distance(&self, p: &Point3<f64>) -> f64 {
        self.tree.distance(p)
    }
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
#[cfg(test)]
fn refine(mesh: &TriMesh, h: f64) -> (Vec<Point3<f64>>, Vec<[usize; 3]>) {
    refine_where(mesh, h, |_| true)
}

/// Cuts each triangle `k` for which `cut(k)` holds into `m^2` small ones with edges no longer
/// than `h` (`m` from its longest edge, at most 400); returns the points and the small triangles
/// as point indices. Triangles for which `cut(k)` does not hold are left out.
fn refine_where(
    mesh: &TriMesh,
    h: f64,
    cut: impl Fn(usize) -> bool,
) -> (Vec<Point3<f64>>, Vec<[usize; 3]>) {
    let mut points = Vec::new();
    let mut tris = Vec::new();
    for k in (0..mesh.triangles.len()).filter(|&k| cut(k)) {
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

/// Marks an entry of a cover list that stands for a whole cell of interior points.
const WHOLE_CELL: u32 = 1 << 31;

/// The longest edge of triangle `k`.
fn longest_edge(mesh: &TriMesh, k: usize) -> f64 {
    let [a, b, c] = mesh.corners(k);
    (b - a).norm().max((c - b).norm()).max((a - c).norm())
}

/// The unit normal of triangle `k` (`None` for a degenerate one).
fn unit_normal(mesh: &TriMesh, k: usize) -> Option<Vector3<f64>> {
    let [a, b, c] = mesh.corners(k);
    (b - a).cross(&(c - a)).try_normalize(1e-18)
}

/// The cell `cell` wide that holds `p`, and the facing of unit normal `n` (about 20 degrees
/// wide): the key by which points of a fine mesh are thinned and its triangles grouped.
fn cell_and_facing(p: &Point3<f64>, n: &Vector3<f64>, cell: f64) -> [i64; 6] {
    let c = p.coords.map(|x| (x / cell).floor() as i64);
    let f = n.map(|x| (3.0 * x).round() as i64);
    [c.x, c.y, c.z, f.x, f.y, f.z]
}

/// Triangles no longer than a cell, grouped by the cell that holds their centre and by their
/// facing (see [`cell_and_facing`]). A patch is covered when all its corners lie in one sphere,
/// and then, a sphere being convex, so do all its triangles: a finely cut mesh has as many
/// patches as its area calls for, where each of its triangles would be an element of its own.
struct Patches {
    /// The mean of each patch's corners (inside their convex hull, so inside any sphere that
    /// holds them all).
    centre: Vec<Point3<f64>>,
    /// The largest distance from the centre to a corner.
    radius: Vec<f64>,
    /// Patch `i`'s corners are `corners[start[i]..start[i + 1]]`, each once.
    start: Vec<usize>,
    corners: Vec<Point3<f64>>,
}

impl Patches {
    /// The patches of the triangles `k` of `mesh` for which `member(k)` holds, in the order
    /// of their first triangles.
    fn new(mesh: &TriMesh, cell: f64, member: impl Fn(usize) -> bool) -> Self {
        let mut index: std::collections::HashMap<[i64; 6], usize> =
            std::collections::HashMap::new();
        let mut groups: Vec<Vec<Point3<f64>>> = Vec::new();
        for k in (0..mesh.triangles.len()).filter(|&k| member(k)) {
            let Some(n) = unit_normal(mesh, k) else {
                continue;
            };
            let [a, b, c] = mesh.corners(k);
            let mid = Point3::from((a.coords + b.coords + c.coords) / 3.0);
            let next = groups.len();
            let g = *index.entry(cell_and_facing(&mid, &n, cell)).or_insert(next);
            if g == next {
                groups.push(Vec::new());
            }
            groups[g].extend([a, b, c]);
        }
        let mut out = Self {
            centre: Vec::with_capacity(groups.len()),
            radius: Vec::with_capacity(groups.len()),
            start: vec![0],
            corners: Vec::new(),
        };
        for mut g in groups {
            g.sort_by(|p, q| {
                (p.x.to_bits(), p.y.to_bits(), p.z.to_bits()).cmp(&(
                    q.x.to_bits(),
                    q.y.to_bits(),
                    q.z.to_bits(),
                ))
            });
            g.dedup();
            let centre =
                Point3::from(g.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / g.len() as f64);
            let radius = g.iter().map(|p| (p - centre).norm()).fold(0.0, f64::max);
            out.centre.push(centre);
            out.radius.push(radius);
            out.corners.extend_from_slice(&g);
            out.start.push(out.corners.len());
        }
        out
    }

    fn len(&self) -> usize {
        self.centre.len()
    }

    fn corners(&self, i: usize) -> &[Point3<f64>] {
        &self.corners[self.start[i]..self.start[i + 1]]
    }

    /// Whether every corner of patch `i` lies in `s` (the answer of testing each one; the
    /// patch's bounding ball, with room for rounding, settles most at once).
    fn inside(&self, i: usize, s: &Sphere) -> bool {
        let d = (s.center - self.centre[i]).norm();
        let rho = self.radius[i] * (1.0 + 1e-9) + 1e-12;
        if d - rho > s.radius * (1.0 + 1e-9) + 1e-12 {
            return false;
        }
        if d + rho <= s.radius * (1.0 - 1e-9) {
            return true;
        }
        self.corners(i).iter().all(|p| s.contains(p))
    }
}

/// The surface elements of `mesh` for spacing `h`: triangles no longer than a quarter of it in
/// patches, the others cut into small triangles (their points, and the triangles as indices).
fn surface_elements(mesh: &TriMesh, h: f64) -> (Vec<Point3<f64>>, Vec<[usize; 3]>, Patches) {
    let cell = 0.25 * h;
    let patched = |k: usize| longest_edge(mesh, k) <= cell && unit_normal(mesh, k).is_some();
    let (points, tris) = refine_where(mesh, h, |k| !patched(k));
    (points, tris, Patches::new(mesh, cell, patched))
}

/// A uniform grid of cells over a box, each listing the items whose anchor point falls in it, for
/// "what lies near this sphere" queries.
struct Grid<T = u32> {
    lo: Point3<f64>,
    cell: f64,
    dims: [usize; 3],
    cells: Vec<Vec<T>>,
}

impl<T: Copy> Grid<T> {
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

    /// The index of the cell that holds `p` (a border cell for a point off the grid).
    fn cell_of(&self, p: &Point3<f64>) -> usize {
        let (i, j, k) = (self.coord(p.x, 0), self.coord(p.y, 1), self.coord(p.z, 2));
        (i * self.dims[1] + j) * self.dims[2] + k
    }

    fn insert(&mut self, p: &Point3<f64>, item: T) {
        let c = self.cell_of(p);
        self.cells[c].push(item);
    }

    /// Calls `f` with every item anchored within `reach` of `centre`, and some others from the
    /// cells that ball touches (cells wholly outside it are skipped). Items anchored off the
    /// grid sit in its border cells, which are never skipped.
    fn near(&self, centre: &Point3<f64>, reach: f64, mut f: impl FnMut(T)) {
        self.cells_near(centre, reach, |_, items, _| {
            items.iter().for_each(|&i| f(i))
        });
    }

    /// Calls `f` with the index and the items of every cell the ball touches (see
    /// [`Grid::near`]), and whether the cell lies wholly inside the ball, so that every item
    /// anchored in it is within `reach` of `centre` (never said of a border cell).
    fn cells_near(&self, centre: &Point3<f64>, reach: f64, mut f: impl FnMut(usize, &[T], bool)) {
        let lo = [0, 1, 2].map(|k| self.coord(centre[k] - reach, k));
        let hi = [0, 1, 2].map(|k| self.coord(centre[k] + reach, k));
        let border = |i: usize, k: usize| i == 0 || i + 1 == self.dims[k];
        // How far `centre` lies outside cell `i` along axis `k` (0 for a border cell, which
        // also holds the items beyond the grid), and how far its farther side is.
        let gaps = |i: usize, k: usize| {
            let a = self.lo[k] + i as f64 * self.cell;
            let (near, far) = (a - centre[k], centre[k] - (a + self.cell));
            let gap = if border(i, k) {
                0.0
            } else {
                near.max(far).max(0.0)
            };
            (gap, near.abs().max(far.abs()))
        };
        // A little slack both ways, so that rounding in the cell bounds cannot skip an item on
        // the ball nor take in one just outside it.
        let outer = (reach * (1.0 + 1e-9) + 1e-12).powi(2);
        let inner = reach * reach * (1.0 - 1e-9);
        for i in lo[0]..=hi[0] {
            let (gi, fi) = gaps(i, 0);
            for j in lo[1]..=hi[1] {
                let (gj, fj) = gaps(j, 1);
                if gi * gi + gj * gj > outer {
                    continue;
                }
                for k in lo[2]..=hi[2] {
                    let (gk, fk) = gaps(k, 2);
                    if gi * gi + gj * gj + gk * gk > outer {
                        continue;
                    }
                    let whole = fi * fi + fj * fj + fk * fk <= inner
                        && !border(i, 0)
                        && !border(j, 1)
                        && !border(k, 2);
                    let c = (i * self.dims[1] + j) * self.dims[2] + k;
                    f(c, &self.cells[c], whole);
                }
            }
        }
    }
}

/// Candidate centres near the surface: from points spread over every triangle, steps of
/// `depths` along the inward normal, kept when inside the mesh.
fn offset_centres(
    mesh: &TriMesh,
    solid: &Solid<'_>,
    spacing: f64,
    depths: &[f64],
    threads: usize,
) -> Vec<Point3<f64>> {
    // Outward normals when the signed volume is positive (counter-clockwise seen from outside).
    let volume: f64 = (0..mesh.triangles.len())
        .map(|k| {
            let [a, b, c] = mesh.corners(k);
            a.coords.dot(&b.coords.cross(&c.coords))
        })
        .sum();
    let inward = if volume >= 0.0 { -1.0 } else { 1.0 };
    let longest = |k: usize| longest_edge(mesh, k);
    let normal = |k: usize| unit_normal(mesh, k);
    let small_points = |k: usize| {
        let [a, b, c] = mesh.corners(k);
        [
            a,
            b,
            c,
            Point3::from((a.coords + b.coords + c.coords) / 3.0),
        ]
    };
    // A triangle shorter than the spacing gives its corners and centre, each only if no
    // earlier one lies in the same cell half the spacing wide with a normal within about 20
    // degrees: a fine mesh gets as many candidates as its area and its edges call for, not
    // three points at every depth for each triangle.
    let mut seen: std::collections::HashSet<[i64; 6]> = std::collections::HashSet::new();
    let mut kept = vec![[true; 4]; mesh.triangles.len()];
    for (k, keep) in kept.iter_mut().enumerate() {
        let Some(n) = normal(k).filter(|_| longest(k) < spacing) else {
            continue;
        };
        for (slot, p) in keep.iter_mut().zip(small_points(k)) {
            *slot = seen.insert(cell_and_facing(&p, &n, 0.5 * spacing));
        }
    }
    let triangles: Vec<usize> = (0..mesh.triangles.len()).collect();
    let per_triangle = par_map(&triangles, threads, |&k| {
        let mut out = Vec::new();
        let [a, b, c] = mesh.corners(k);
        let Some(n) = normal(k) else {
            return out;
        };
        let points: Vec<Point3<f64>> = if longest(k) < spacing {
            small_points(k)
                .into_iter()
                .zip(kept[k])
                .filter_map(|(p, keep)| keep.then_some(p))
                .collect()
        } else {
            let m = ((longest(k) / spacing).ceil() as usize).clamp(1, 200);
            (0..=m)
                .flat_map(|i| (0..=(m - i)).map(move |j| (i, j)))
                .map(|(i, j)| {
                    let (u, v) = (i as f64 / m as f64, j as f64 / m as f64);
                    a + (b - a) * u + (c - a) * v
                })
                .collect()
        };
        for p in points {
            for &d in depths {
                let centre = p + n * (inward * d);
                if solid.contains(&centre) {
                    out.push(centre);
                }
            }
        }
        out
    });
    per_triangle.concat()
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
    let (points, tris, patches) = surface_elements(mesh, h);

    // Interior grid: candidate centres, and points the spheres must cover too.
    // The grid follows the mesh's size, not the tolerance: thin parts still get candidates.
    let g = (size / 40.0).max(5e-4);
    let counts = extent.map(|e| ((e / g).floor() as usize).max(1));
    let solid = Solid::new(mesh);
    let threads = settings.threads;
    let rows: Vec<(usize, usize)> = (0..counts.x)
        .flat_map(|i| (0..counts.y).map(move |j| (i, j)))
        .collect();
    let interior: Vec<Point3<f64>> = par_map(&rows, threads, |&(i, j)| {
        (0..counts.z)
            .map(|k| {
                lo + Vector3::new(
                    (i as f64 + 0.5) * extent.x / counts.x as f64,
                    (j as f64 + 0.5) * extent.y / counts.y as f64,
                    (k as f64 + 0.5) * extent.z / counts.z as f64,
                )
            })
            .filter(|c| solid.contains(c))
            .collect::<Vec<_>>()
    })
    .concat();
    // Centres near the surface, where tight spheres must sit (by edges and corners above all).
    let depths: Vec<f64> = [0.5, 1.0, 2.0, 4.0, 8.0, 16.0]
        .iter()
        .map(|f| f * tol)
        .filter(|&d| d < 0.5 * size)
        .collect();
    let mut centres = offset_centres(
        mesh,
        &solid,
        (2.0 * tol).max(size / 150.0),
        &depths,
        threads,
    );
    centres.extend_from_slice(&interior);
    let candidates: Vec<Sphere> = par_map(&centres, threads, |&c| Sphere {
        center: c,
        radius: solid.distance(&c) + tol,
    });

    // Elements to cover: small triangles, patches, then interior points (as one-point
    // elements); a triangle is anchored in a grid by its first corner, a patch by its centre.
    let n_tri = tris.len();
    let n_patch_end = n_tri + patches.len();
    let n_elem = n_patch_end + interior.len();
    // An element's points, and the centre of the sphere through them that stands in when no
    // candidate holds it.
    let element_points = |e: usize| -> (Vec<Point3<f64>>, Point3<f64>) {
        if e < n_tri {
            let t = tris[e];
            let pts = [points[t[0]], points[t[1]], points[t[2]]];
            let c = Point3::from((pts[0].coords + pts[1].coords + pts[2].coords) / 3.0);
            (pts.to_vec(), c)
        } else if e < n_patch_end {
            let i = e - n_tri;
            (patches.corners(i).to_vec(), patches.centre[i])
        } else {
            let p = interior[e - n_patch_end];
            (
                vec![p],
                Point3::from((p.coords + p.coords + p.coords) / 3.0),
            )
        }
    };
    // The triangles (with their corners, at hand in the cell), the patches and the points in
    // grids of their own: a point's cell wholly inside a sphere puts the point inside it
    // without a test.
    let pad = Vector3::repeat(2.0 * h);
    let cell = (2.0 * tol).max(size / 60.0);
    let mut tri_grid = Grid::new(lo - pad, hi + pad, cell);
    let mut patch_grid = Grid::new(lo - pad, hi + pad, cell);
    // Cells at most two interior spacings wide, so that a large sphere holds many of them
    // whole; a border of empty cells (a border cell is never whole).
    let point_cell = (2.0 * g).min(cell);
    let border = Vector3::repeat(point_cell);
    let mut point_grid = Grid::new(lo - border, hi + border, point_cell);
    for (e, t) in tris.iter().enumerate() {
        let corners = [points[t[0]], points[t[1]], points[t[2]]];
        tri_grid.insert(&corners[0], (e as u32, corners));
    }
    for (i, c) in patches.centre.iter().enumerate() {
        patch_grid.insert(c, i as u32);
    }
    for (k, p) in interior.iter().enumerate() {
        point_grid.insert(p, (n_patch_end + k) as u32);
    }
    // The elements a sphere holds (in no particular order: the cover below treats them as sets);
    // `compact` gives a cell of interior points wholly inside it as one entry (`WHOLE_CELL`
    // and the cell's index).
    let elements_of = |s: &Sphere, compact: bool| -> Vec<u32> {
        let mut list = Vec::new();
        tri_grid.near(&s.center, s.radius, |(e, corners)| {
            if corners.iter().all(|p| s.contains(p)) {
                list.push(e);
            }
        });
        patch_grid.near(&s.center, s.radius, |i| {
            if patches.inside(i as usize, s) {
                list.push(n_tri as u32 + i);
            }
        });
        point_grid.cells_near(&s.center, s.radius, |c, items, whole| {
            if whole && compact {
                list.push(WHOLE_CELL | c as u32);
            } else if whole {
                list.extend_from_slice(items);
            } else {
                list.extend(
                    items
                        .iter()
                        .filter(|&&e| s.contains(&interior[e as usize - n_patch_end])),
                );
            }
        });
        list
    };
    let members_of = |s: &Sphere| elements_of(s, false);
    // The candidates' elements, with each cell of interior points wholly inside a sphere as
    // one entry for the whole cell: the same sets, in far less memory where spheres are large
    // against the grid (at the coarse level most candidates hold most interior points).
    let cover_lists: Vec<Vec<u32>> = par_map(&candidates, threads, |s| elements_of(s, true));
    let cells = &point_grid.cells;
    let entry_size = |x: u32| {
        if x & WHOLE_CELL == 0 {
            1
        } else {
            cells[(x & !WHOLE_CELL) as usize].len()
        }
    };

    // Lazy greedy set cover: a candidate's gain only shrinks as elements get covered.
    let mut covered = vec![false; n_elem];
    // How many interior points of each cell are still uncovered.
    let mut open_in: Vec<u32> = cells.iter().map(|c| c.len() as u32).collect();
    let cell_of_point: Vec<u32> = interior
        .iter()
        .map(|p| point_grid.cell_of(p) as u32)
        .collect();
    // Covers element `e`, counting an interior point off its cell's open points.
    let cover = |e: u32, covered: &mut [bool], open_in: &mut [u32]| {
        if !covered[e as usize] {
            covered[e as usize] = true;
            if let Some(&c) = cell_of_point.get((e as usize).wrapping_sub(n_patch_end)) {
                open_in[c as usize] -= 1;
            }
        }
    };
    let mut chosen: Vec<Sphere> = Vec::new();
    let mut heap: BinaryHeap<(usize, usize)> = cover_lists
        .iter()
        .enumerate()
        .map(|(i, l)| (l.iter().map(|&x| entry_size(x)).sum(), i))
        .collect();
    while let Some((gain, i)) = heap.pop() {
        if gain == 0 {
            break;
        }
        let fresh: usize = cover_lists[i]
            .iter()
            .map(|&x| {
                if x & WHOLE_CELL == 0 {
                    usize::from(!covered[x as usize])
                } else {
                    open_in[(x & !WHOLE_CELL) as usize] as usize
                }
            })
            .sum();
        if fresh == 0 {
            continue;
        }
        if heap.peek().is_some_and(|&(g2, _)| g2 > fresh) {
            heap.push((fresh, i));
            continue;
        }
        for &x in &cover_lists[i] {
            if x & WHOLE_CELL == 0 {
                cover(x, &mut covered, &mut open_in);
            } else {
                for &e in &cells[(x & !WHOLE_CELL) as usize] {
                    cover(e, &mut covered, &mut open_in);
                }
            }
        }
        chosen.push(candidates[i]);
    }
    // Whatever is left gets a sphere through its own corners, a little larger so that rounding
    // cannot leave a corner out of it (its members must hold its element, or the pruning below
    // could drop the only sphere that covers it).
    for e in 0..n_elem {
        if covered[e] {
            continue;
        }
        let (pts, center) = element_points(e);
        let radius = pts.iter().map(|p| (p - center).norm()).fold(0.0, f64::max);
        let s = Sphere {
            center,
            radius: radius * (1.0 + 1e-9) + 1e-12,
        };
        debug_assert!(pts.iter().all(|p| s.contains(p)));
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
    let members: Vec<Vec<u32>> = par_map(&chosen, threads, members_of);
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
    let worst_excess = measure_excess_on(
        &solid,
        &spheres,
        settings.excess_spacing,
        settings.excess_samples,
        threads,
    );
    let excess_bound = excess_bound_in(&solid, &spheres);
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
    excess_bound_in(&Solid::new(mesh), spheres)
}

/// [`excess_bound`] with the mesh's queries at hand.
fn excess_bound_in(solid: &Solid<'_>, spheres: &[Sphere]) -> f64 {
    spheres
        .iter()
        .map(|s| {
            let d = solid.distance(&s.center);
            if solid.contains(&s.center) {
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
/// The samples are measured on every core.
#[must_use]
pub fn measure_excess(mesh: &TriMesh, spheres: &[Sphere], spacing: f64, min_samples: usize) -> f64 {
    measure_excess_on(&Solid::new(mesh), spheres, spacing, min_samples, 0)
}

/// [`measure_excess`] on `threads` threads (0: one per core), with the mesh's queries at hand.
fn measure_excess_on(
    solid: &Solid<'_>,
    spheres: &[Sphere],
    spacing: f64,
    min_samples: usize,
    threads: usize,
) -> f64 {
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
    let order: Vec<usize> = (0..spheres.len()).collect();
    // The worst excess so far, shared by the threads (the bits of a non-negative float order
    // as the float does).
    let worst_bits = AtomicU64::new(0.0f64.to_bits());
    par_map(&order, threads, |&i| {
        let s = &spheres[i];
        // The spheres that can bury a point of this one's surface: those it overlaps (with a
        // margin for rounding; a few extra are only tested in vain).
        let mut others: Vec<&Sphere> = Vec::new();
        grid.near(&s.center, s.radius + r_max, |j| {
            let t = &spheres[j as usize];
            let reach = s.radius + t.radius;
            if j as usize != i && (s.center - t.center).norm_squared() <= reach * reach * 1.001 {
                others.push(t);
            }
        });
        // Samples spaced at most `spacing`: area per point 4 pi r^2 / n <= spacing^2.
        let area = 4.0 * std::f64::consts::PI * s.radius * s.radius;
        let n = ((area / (spacing * spacing)).ceil() as usize).clamp(min_samples.max(16), 400_000);
        for d in unit_sphere_points(n) {
            let p = s.center + d * s.radius;
            // Neighbouring samples are mostly buried by the same sphere: it moves to the front.
            let burier = others.iter().position(|t| {
                (p - t.center).norm_squared() < (t.radius * t.radius) * (1.0 - 1e-12)
            });
            if let Some(k) = burier {
                others.swap(0, k);
                continue;
            }
            // A sample nearer the surface than the worst so far cannot change it, inside the
            // mesh or out: only the farther ones are measured and tested.
            let worst = f64::from_bits(worst_bits.load(Ordering::Relaxed));
            if solid.tree.within(&p, worst) || solid.contains(&p) {
                continue;
            }
            worst_bits.fetch_max(solid.distance(&p).to_bits(), Ordering::Relaxed);
        }
    });
    f64::from_bits(worst_bits.load(Ordering::Relaxed))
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

/// Where [`fit_robot_with`] is.
#[derive(Debug, Clone, Copy)]
pub enum FitStep<'a> {
    /// Link `index` (counting from 0) of the `links` that have collision geometry is next.
    Begin {
        /// The link's name.
        link: &'a str,
        /// Its place in the order.
        index: usize,
        /// How many links are fitted in all.
        links: usize,
    },
    /// Link `index` is fitted.
    Done {
        /// What it got.
        spheres: &'a LinkSpheres,
        /// Its place in the order.
        index: usize,
        /// How many links are fitted in all.
        links: usize,
    },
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
    fit_robot_with(robot, urdf_dir, mesh_dirs, settings, &mut |_| {})
}

/// [`fit_robot`], telling `progress` as each link begins and ends (a link of a detailed mesh
/// takes seconds).
///
/// # Errors
/// The errors of [`fit_robot`].
pub fn fit_robot_with(
    robot: &Robot,
    urdf_dir: Option<&Path>,
    mesh_dirs: &[PathBuf],
    settings: &FitSettings,
    progress: &mut dyn FnMut(FitStep<'_>),
) -> Result<CollisionSpheres> {
    settings.validate()?;
    let mut links = Vec::new();
    let geometry = link_geometry(robot, urdf_dir, mesh_dirs, settings)?;
    let count = geometry.len();
    for (index, g) in geometry.into_iter().enumerate() {
        progress(FitStep::Begin {
            link: &g.link,
            index,
            links: count,
        });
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
        if let Some(done) = links.last() {
            progress(FitStep::Done {
                spheres: done,
                index,
                links: count,
            });
        }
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
    use rand::{Rng, SeedableRng};

    /// A box and a cylinder prism in one mesh: triangles of many sizes and slants.
    fn two_part_mesh() -> TriMesh {
        let mut mesh = TriMesh::cuboid(&Vector3::new(0.05, 0.03, 0.08));
        let pose =
            nalgebra::Isometry3::new(Vector3::new(0.02, 0.04, 0.1), Vector3::new(0.4, 0.2, 0.0));
        mesh.append(&TriMesh::cylinder(0.03, 0.12, 24), &pose);
        mesh
    }

    /// Seeded points around the mesh's bounding box, grown by `margin`.
    fn points_around(mesh: &TriMesh, margin: f64, n: usize, seed: u64) -> Vec<Point3<f64>> {
        let (lo, hi) = mesh.bounds();
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                Point3::from(Vector3::from_fn(|k, _| {
                    rng.random_range(lo[k] - margin..=hi[k] + margin)
                }))
            })
            .collect()
    }

    #[test]
    fn par_map_keeps_the_order_of_the_items() {
        let items: Vec<u64> = (0..1003).collect();
        let serial: Vec<u64> = items.iter().map(|x| x * x + 1).collect();
        for threads in [1, 2, 3, 8, 5000] {
            assert_eq!(
                par_map(&items, threads, |x| x * x + 1),
                serial,
                "{threads} threads"
            );
        }
        assert!(par_map(&items[..0], 4, |x| *x).is_empty());
    }

    #[test]
    fn the_triangle_tree_gives_the_meshes_own_distances() {
        let mesh = two_part_mesh();
        let tree = TriangleTree::new(&mesh);
        for p in points_around(&mesh, 0.05, 3000, 7) {
            let d = mesh.distance(&p);
            assert_eq!(tree.distance(&p), d, "at {p}");
            assert!(tree.within(&p, d * (1.0 + 1e-6) + 1e-12), "at {p}");
            assert!(!tree.within(&p, d * (1.0 - 1e-6)), "at {p}");
        }
    }

    #[test]
    fn the_trees_winding_number_is_the_meshes_closed_or_open() {
        let closed = two_part_mesh();
        let mut open = closed.clone();
        let kept: Vec<[u32; 3]> = open
            .triangles
            .iter()
            .enumerate()
            .filter(|(k, _)| k % 7 != 3)
            .map(|(_, t)| *t)
            .collect();
        open.triangles = kept;
        for mesh in [&closed, &open] {
            let tree = TriangleTree::new(mesh);
            assert!(tree.cones() > 0, "no node seen through its boundary");
            let mut fractions = 0;
            for p in points_around(mesh, 0.05, 2000, 11) {
                let (w, plain) = (tree.winding_number(&p), mesh.winding_number(&p));
                assert!((w - plain).abs() < 1e-9, "{w} vs {plain} at {p}");
                if (plain.abs() - plain.abs().round()).abs() > 0.01 {
                    fractions += 1;
                }
            }
            // The open mesh has fractional winding numbers near its holes, the closed one none.
            assert_eq!(fractions > 0, std::ptr::eq(mesh, &open), "{fractions}");
        }
    }

    #[test]
    fn the_solids_inside_test_is_the_winding_numbers() {
        let mesh = two_part_mesh();
        let solid = Solid::new(&mesh);
        let points = points_around(&mesh, 0.05, 3000, 8);
        let inside = points.iter().filter(|p| mesh.contains(p)).count();
        // Both answers occur, outside the box and in it.
        assert!(inside > 100 && inside < 2900, "{inside}");
        for p in &points {
            assert_eq!(solid.contains(p), mesh.contains(p), "at {p}");
        }
    }

    #[test]
    fn the_grid_visits_every_item_in_reach_and_whole_cells_only_hold_such_items() {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(9);
        let lo = Point3::new(-0.1, -0.2, 0.0);
        let hi = Point3::new(0.3, 0.1, 0.2);
        let mut grid = Grid::new(lo, hi, 0.013);
        // Some items lie beyond the grid, in its border cells.
        let items: Vec<Point3<f64>> = (0..4000)
            .map(|_| {
                Point3::from(Vector3::from_fn(|k, _| {
                    rng.random_range(lo[k] - 0.05..hi[k] + 0.05)
                }))
            })
            .collect();
        for (i, p) in items.iter().enumerate() {
            grid.insert(p, i as u32);
        }
        let mut wholes = 0;
        for _ in 0..300 {
            let c = Point3::from(Vector3::from_fn(|k, _| {
                rng.random_range(lo[k] - 0.05..hi[k] + 0.05)
            }));
            let reach = rng.random_range(0.0..0.12);
            let mut seen = vec![false; items.len()];
            grid.cells_near(&c, reach, |_, cell, whole| {
                for &i in cell {
                    seen[i as usize] = true;
                    if whole {
                        wholes += 1;
                        assert!(
                            (items[i as usize] - c).norm() <= reach,
                            "item {i} off a whole cell"
                        );
                    }
                }
            });
            for (i, p) in items.iter().enumerate() {
                if (p - c).norm() <= reach {
                    assert!(seen[i], "item {i} within reach not visited");
                }
            }
        }
        assert!(wholes > 1000, "{wholes}");
    }

    /// The excess measured as it is defined, every sample against every other sphere and every
    /// triangle.
    fn plain_excess(mesh: &TriMesh, spheres: &[Sphere], spacing: f64, min_samples: usize) -> f64 {
        let mut worst = 0.0f64;
        for (i, s) in spheres.iter().enumerate() {
            let area = 4.0 * std::f64::consts::PI * s.radius * s.radius;
            let n =
                ((area / (spacing * spacing)).ceil() as usize).clamp(min_samples.max(16), 400_000);
            for d in unit_sphere_points(n) {
                let p = s.center + d * s.radius;
                let buried = spheres.iter().enumerate().any(|(j, t)| {
                    j != i && (p - t.center).norm_squared() < (t.radius * t.radius) * (1.0 - 1e-12)
                });
                if !buried && !mesh.contains(&p) {
                    worst = worst.max(mesh.distance(&p));
                }
            }
        }
        worst
    }

    #[test]
    fn the_measured_excess_is_the_plain_measures() {
        let mesh = two_part_mesh();
        let settings = FitSettings {
            tolerance: 0.01,
            excess_spacing: 2e-3,
            ..FitSettings::default()
        };
        let fit = fit_mesh(&mesh, &settings).expect("fit");
        // Add spheres that reach out farther, some centred outside the mesh.
        let mut spheres = fit.spheres.clone();
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        for p in points_around(&mesh, 0.02, 12, 4) {
            spheres.push(Sphere {
                center: p,
                radius: rng.random_range(0.005..0.03),
            });
        }
        for set in [&fit.spheres, &spheres] {
            let plain = plain_excess(&mesh, set, 2e-3, 64);
            for threads in [1, 3] {
                assert_eq!(
                    measure_excess_on(&Solid::new(&mesh), set, 2e-3, 64, threads),
                    plain
                );
            }
        }
        assert!(plain_excess(&mesh, &spheres, 2e-3, 64) > fit.worst_excess + 1e-3);
    }

    /// A box cut into triangles no longer than `h`.
    fn cut_box(half: Vector3<f64>, h: f64) -> TriMesh {
        let (vertices, tris) = refine(&TriMesh::cuboid(&half), h);
        TriMesh {
            vertices,
            triangles: tris
                .iter()
                .map(|t| t.map(|i| u32::try_from(i).expect("few points")))
                .collect(),
        }
    }

    /// Fits `coarse` and `fine` (the same shape cut finer): at most 15% more spheres for the
    /// fine one, within the tolerance, and every vertex of it covered; the fine fit.
    fn fits_like(coarse: &TriMesh, fine: &TriMesh, settings: &FitSettings) -> MeshFit {
        let (fit_a, fit_b) = (
            fit_mesh(coarse, settings).expect("fit"),
            fit_mesh(fine, settings).expect("fit"),
        );
        assert!(
            fit_b.spheres.len() * 100 <= fit_a.spheres.len() * 115,
            "{} spheres for the fine mesh, {} for the coarse one",
            fit_b.spheres.len(),
            fit_a.spheres.len()
        );
        assert!(fit_b.excess_bound <= settings.tolerance + 1e-9);
        for v in &fine.vertices {
            assert!(
                fit_b.spheres.iter().any(|s| s.contains(v)),
                "vertex {v} outside"
            );
        }
        fit_b
    }

    #[test]
    fn a_patch_holds_its_triangles_and_is_inside_a_sphere_exactly_when_its_corners_are() {
        let mesh = cut_box(Vector3::new(0.02, 0.015, 0.01), 0.001);
        let cell = 0.002;
        let patches = Patches::new(&mesh, cell, |_| true);
        // About one patch per cell of each face, not one per triangle.
        assert!(
            patches.len() * 10 < mesh.triangles.len(),
            "{} patches of {} triangles",
            patches.len(),
            mesh.triangles.len()
        );
        // Every corner of every triangle is a corner of some patch, each patch's corners lie
        // within its radius of its centre, and no patch spans much more than a cell.
        let mut all: Vec<[u64; 3]> = patches
            .corners
            .iter()
            .map(|p| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()])
            .collect();
        all.sort_unstable();
        for k in 0..mesh.triangles.len() {
            for p in mesh.corners(k) {
                let key = [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()];
                assert!(all.binary_search(&key).is_ok(), "corner {p} in no patch");
            }
        }
        for i in 0..patches.len() {
            for p in patches.corners(i) {
                assert!((p - patches.centre[i]).norm() <= patches.radius[i] * (1.0 + 1e-12));
            }
            assert!(
                patches.radius[i] < 2.0 * cell,
                "patch {i}: {}",
                patches.radius[i]
            );
        }
        // The quick tests on the patch's ball give the answer of testing every corner, also for
        // spheres whose surface passes through the patch.
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(11);
        let (mut yes, mut no) = (0, 0);
        for _ in 0..20_000 {
            let i = rng.random_range(0..patches.len());
            let centre = patches.centre[i] + Vector3::from_fn(|_, _| rng.random_range(-0.01..0.01));
            let far = patches
                .corners(i)
                .iter()
                .map(|p| (p - centre).norm())
                .fold(0.0, f64::max);
            let s = Sphere {
                center: centre,
                radius: far * rng.random_range(0.9..1.1),
            };
            let every = patches.corners(i).iter().all(|p| s.contains(p));
            assert_eq!(patches.inside(i, &s), every, "patch {i}, sphere {s:?}");
            if every {
                yes += 1;
            } else {
                no += 1;
            }
        }
        assert!(yes > 1000 && no > 1000, "{yes} inside, {no} not");
    }

    #[test]
    fn a_mesh_cut_finer_than_the_spacing_is_covered_in_patches_by_spheres_like_a_coarse_ones() {
        let half = Vector3::new(0.04, 0.025, 0.02);
        let coarse = TriMesh::cuboid(&half);
        let fine = cut_box(half, 0.001);
        assert!(fine.triangles.len() > 20_000, "{}", fine.triangles.len());
        let settings = FitSettings {
            excess_spacing: 2e-3,
            ..FitSettings::default()
        };
        // Every triangle of the fine mesh is shorter than a quarter of the spacing: all of them
        // are in patches, about one for each cell of a face a quarter of the spacing wide.
        let (_, tris, patches) = surface_elements(&fine, settings.tolerance);
        let cells = 2.0 * (8.0 * 5.0 + 8.0 * 4.0 + 5.0 * 4.0) / (0.125f64 * 0.125);
        assert!(tris.is_empty(), "{} triangles cut", tris.len());
        assert!(
            (patches.len() as f64) < 1.5 * cells,
            "{} patches for {cells} cells",
            patches.len()
        );
        let fit_b = fits_like(&coarse, &fine, &settings);
        assert_eq!(surface_points_outside(&fine, &fit_b.spheres, 2, 5), 0);
    }

    #[test]
    fn a_finely_cut_mesh_gets_candidates_by_its_area_and_spheres_like_a_coarse_one() {
        let half = Vector3::new(0.05, 0.03, 0.02);
        let coarse = TriMesh::cuboid(&half);
        let fine = cut_box(half, 0.003);
        assert!(fine.triangles.len() > 2000, "{}", fine.triangles.len());
        let depths = [0.0025, 0.005, 0.01];
        let a = offset_centres(&coarse, &Solid::new(&coarse), 0.01, &depths, 1).len();
        let b = offset_centres(&fine, &Solid::new(&fine), 0.01, &depths, 1).len();
        // Every corner and centre of every small triangle, at each depth, would be about 70
        // times `a`.
        assert!(
            b < 3 * a,
            "{b} candidates for the fine mesh, {a} for the coarse one"
        );
        let settings = FitSettings {
            excess_spacing: 2e-3,
            ..FitSettings::default()
        };
        fits_like(&coarse, &fine, &settings);
    }

    #[test]
    fn fits_are_the_same_on_any_number_of_threads() {
        let mesh = two_part_mesh();
        let fit = |threads| {
            let settings = FitSettings {
                tolerance: 0.008,
                excess_spacing: 2e-3,
                threads,
                ..FitSettings::default()
            };
            fit_mesh(&mesh, &settings).expect("fit")
        };
        let one = fit(1);
        assert!(one.spheres.len() > 20, "{}", one.spheres.len());
        assert_eq!(fit(2), one);
        assert_eq!(fit(7), one);
    }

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
