//! Triangle meshes for collision fitting: STL input, tessellated URDF primitives, point-to-surface
//! distance and an inside test by winding number.

use std::path::Path;

use nalgebra::{Isometry3, Point3, Vector3};

use crate::error::{Result, RobotError};

/// A triangle mesh (metres, in whatever frame its user states).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TriMesh {
    /// Vertex positions.
    pub vertices: Vec<Point3<f64>>,
    /// Triangles as indices into `vertices`, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
}

impl TriMesh {
    /// Reads a binary or ASCII STL file.
    ///
    /// # Errors
    /// [`RobotError::Io`] when the file cannot be opened, [`RobotError::Mesh`] when it is not STL,
    /// holds no triangle, or has non-finite coordinates.
    pub fn from_stl_file(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|source| RobotError::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::from_stl_bytes(&bytes).map_err(|message| RobotError::Mesh {
            path: path.to_owned(),
            message,
        })
    }

    /// Parses STL data (binary or ASCII); the error is a description of the problem.
    ///
    /// # Errors
    /// A message when the data is not STL, holds no triangle, or has non-finite coordinates.
    pub fn from_stl_bytes(bytes: &[u8]) -> std::result::Result<Self, String> {
        let mut cursor = std::io::Cursor::new(bytes);
        let stl = stl_io::read_stl(&mut cursor).map_err(|e| e.to_string())?;
        if stl.faces.is_empty() {
            return Err("no triangles".into());
        }
        let vertices: Vec<Point3<f64>> = stl
            .vertices
            .iter()
            .map(|v| Point3::new(f64::from(v[0]), f64::from(v[1]), f64::from(v[2])))
            .collect();
        if !vertices
            .iter()
            .all(|p| p.coords.iter().all(|x| x.is_finite()))
        {
            return Err("non-finite vertex coordinates".into());
        }
        let mut triangles = Vec::with_capacity(stl.faces.len());
        for (k, f) in stl.faces.iter().enumerate() {
            let mut t = [0u32; 3];
            for (slot, &i) in t.iter_mut().zip(&f.vertices) {
                if i >= vertices.len() {
                    return Err(format!(
                        "triangle {k} names vertex {i} of {}",
                        vertices.len()
                    ));
                }
                *slot = u32::try_from(i).map_err(|_| "too many vertices".to_owned())?;
            }
            triangles.push(t);
        }
        Ok(Self {
            vertices,
            triangles,
        })
    }

    /// An axis-aligned box centred on the origin.
    #[must_use]
    pub fn cuboid(half: &Vector3<f64>) -> Self {
        let mut vertices = Vec::with_capacity(8);
        for k in 0..8 {
            let sx = if k & 1 == 0 { -1.0 } else { 1.0 };
            let sy = if k & 2 == 0 { -1.0 } else { 1.0 };
            let sz = if k & 4 == 0 { -1.0 } else { 1.0 };
            vertices.push(Point3::new(sx * half.x, sy * half.y, sz * half.z));
        }
        let triangles = vec![
            [0, 2, 1],
            [1, 2, 3],
            [4, 5, 6],
            [5, 7, 6],
            [0, 1, 4],
            [1, 5, 4],
            [2, 6, 3],
            [3, 6, 7],
            [0, 4, 2],
            [2, 4, 6],
            [1, 3, 5],
            [3, 7, 5],
        ];
        Self {
            vertices,
            triangles,
        }
    }

    /// A prism about z circumscribing the cylinder of `radius` and `length` (so it contains it).
    #[must_use]
    pub fn cylinder(radius: f64, length: f64, sides: u32) -> Self {
        let n = sides.max(3);
        let r = radius / (std::f64::consts::PI / f64::from(n)).cos();
        let h = 0.5 * length;
        let mut vertices = Vec::new();
        for z in [-h, h] {
            for k in 0..n {
                let a = std::f64::consts::TAU * f64::from(k) / f64::from(n);
                vertices.push(Point3::new(r * a.cos(), r * a.sin(), z));
            }
        }
        vertices.push(Point3::new(0.0, 0.0, -h));
        vertices.push(Point3::new(0.0, 0.0, h));
        let (bottom, top) = (2 * n, 2 * n + 1);
        let mut triangles = Vec::new();
        for k in 0..n {
            let k1 = (k + 1) % n;
            triangles.push([k, k1, n + k1]);
            triangles.push([k, n + k1, n + k]);
            triangles.push([bottom, k1, k]);
            triangles.push([top, n + k, n + k1]);
        }
        Self {
            vertices,
            triangles,
        }
    }

    /// Appends `other` transformed by `pose`.
    pub fn append(&mut self, other: &Self, pose: &Isometry3<f64>) {
        let base = u32::try_from(self.vertices.len()).unwrap_or(u32::MAX);
        self.vertices
            .extend(other.vertices.iter().map(|p| pose * p));
        self.triangles.extend(
            other
                .triangles
                .iter()
                .map(|t| [t[0] + base, t[1] + base, t[2] + base]),
        );
    }

    /// Scales every vertex per axis (a negative scale mirrors; the triangle order is then flipped
    /// so that normals still point out).
    pub fn scale(&mut self, s: &Vector3<f64>) {
        for p in &mut self.vertices {
            p.coords.component_mul_assign(s);
        }
        if s.x * s.y * s.z < 0.0 {
            for t in &mut self.triangles {
                t.swap(1, 2);
            }
        }
    }

    /// The three corners of triangle `k`.
    #[must_use]
    pub fn corners(&self, k: usize) -> [Point3<f64>; 3] {
        let t = self.triangles[k];
        [
            self.vertices[t[0] as usize],
            self.vertices[t[1] as usize],
            self.vertices[t[2] as usize],
        ]
    }

    /// Smallest and largest coordinates of the vertices.
    #[must_use]
    pub fn bounds(&self) -> (Point3<f64>, Point3<f64>) {
        let mut lo = Point3::from(Vector3::repeat(f64::INFINITY));
        let mut hi = Point3::from(Vector3::repeat(f64::NEG_INFINITY));
        for p in &self.vertices {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        (lo, hi)
    }

    /// Distance from `p` to the nearest point of the surface.
    #[must_use]
    pub fn distance(&self, p: &Point3<f64>) -> f64 {
        (0..self.triangles.len())
            .map(|k| {
                let [a, b, c] = self.corners(k);
                (closest_on_triangle(p, &a, &b, &c) - p).norm_squared()
            })
            .fold(f64::INFINITY, f64::min)
            .sqrt()
    }

    /// The generalised winding number of the surface around `p`: about 1 inside a closed mesh, 0
    /// outside, and a fraction near holes.
    #[must_use]
    pub fn winding_number(&self, p: &Point3<f64>) -> f64 {
        let mut total = 0.0;
        for k in 0..self.triangles.len() {
            let [a, b, c] = self.corners(k);
            total += solid_angle(p, &a, &b, &c);
        }
        total / (4.0 * std::f64::consts::PI)
    }

    /// Whether `p` is inside (winding number above one half in magnitude, so that a mesh whose
    /// triangles all face inward still works).
    #[must_use]
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        self.winding_number(p).abs() > 0.5
    }

    /// Total surface area (square metres).
    #[must_use]
    pub fn area(&self) -> f64 {
        (0..self.triangles.len())
            .map(|k| {
                let [a, b, c] = self.corners(k);
                0.5 * (b - a).cross(&(c - a)).norm()
            })
            .sum()
    }
}

/// The signed solid angle of triangle `abc` seen from `p` (Van Oosterom and Strackee).
fn solid_angle(p: &Point3<f64>, a: &Point3<f64>, b: &Point3<f64>, c: &Point3<f64>) -> f64 {
    let (a, b, c) = (a - p, b - p, c - p);
    let (la, lb, lc) = (a.norm(), b.norm(), c.norm());
    let num = a.dot(&b.cross(&c));
    let den = la * lb * lc + a.dot(&b) * lc + b.dot(&c) * la + c.dot(&a) * lb;
    2.0 * num.atan2(den)
}

/// A bounding-volume hierarchy over the triangles of a mesh, for queries that look at the
/// triangles near a point only.
///
/// - Distances are those of [`TriMesh::distance`]: a box is passed over only when it lies
///   farther than the best distance by more than rounding could account for.
/// - Winding numbers are those of [`TriMesh::winding_number`], up to rounding. A node's
///   triangles `S`, seen from outside its box, subtend the solid angle of the cone `F` from the
///   box's centre over their boundary edges: `S - F` is closed, and lies in the box, so its
///   winding number there is 0. The cone has as many triangles as `S` has boundary edges
///   (after opposite edges cancel), far fewer than `S` has triangles on a fine mesh.
#[derive(Debug)]
pub(crate) struct TriangleTree<'a> {
    mesh: &'a TriMesh,
    /// Triangle indices, each node's a contiguous range.
    order: Vec<u32>,
    nodes: Vec<TreeNode>,
    /// The boundary edges of every node (directed vertex pairs, repeated by multiplicity),
    /// each node's a contiguous range.
    edges: Vec<[u32; 2]>,
}

#[derive(Debug, Clone, Copy)]
struct TreeNode {
    lo: [f64; 3],
    hi: [f64; 3],
    /// A leaf's range in `order`; for an inner node `len` is 0 and `start` is its first child
    /// (the second follows it).
    start: u32,
    len: u32,
    /// Triangles under the node.
    triangles: u32,
    /// The node's range in `edges`.
    edge_start: u32,
    edge_len: u32,
}

/// Most triangles in a leaf.
const LEAF: usize = 4;

/// A last-in first-out stack that lives on the call stack up to a depth no balanced tree of a
/// real mesh reaches, and on the heap beyond it.
struct Stack<T: Copy + Default> {
    fixed: [T; 64],
    top: usize,
    spill: Vec<T>,
}

impl<T: Copy + Default> Stack<T> {
    fn new() -> Self {
        Self {
            fixed: [T::default(); 64],
            top: 0,
            spill: Vec::new(),
        }
    }

    fn push(&mut self, x: T) {
        if self.top < self.fixed.len() {
            self.fixed[self.top] = x;
            self.top += 1;
        } else {
            self.spill.push(x);
        }
    }

    fn pop(&mut self) -> Option<T> {
        if let Some(x) = self.spill.pop() {
            return Some(x);
        }
        self.top = self.top.checked_sub(1)?;
        Some(self.fixed[self.top])
    }
}

impl<'a> TriangleTree<'a> {
    pub(crate) fn new(mesh: &'a TriMesh) -> Self {
        let n = mesh.triangles.len();
        let mut boxes = Vec::with_capacity(n);
        for k in 0..n {
            let [a, b, c] = mesh.corners(k);
            let lo = a.inf(&b).inf(&c);
            let hi = a.sup(&b).sup(&c);
            boxes.push(([lo.x, lo.y, lo.z], [hi.x, hi.y, hi.z]));
        }
        let mut tree = Self {
            mesh,
            order: (0..n as u32).collect(),
            nodes: Vec::with_capacity(2 * n.div_ceil(LEAF) + 1),
            edges: Vec::new(),
        };
        if n > 0 {
            tree.nodes.push(TreeNode {
                lo: [0.0; 3],
                hi: [0.0; 3],
                start: 0,
                len: 0,
                triangles: 0,
                edge_start: 0,
                edge_len: 0,
            });
            tree.build(0, 0, n, &boxes);
            tree.boundary(0);
        }
        tree
    }

    /// Fills in the boundary edges of node `at` and those under it, and returns them.
    fn boundary(&mut self, at: usize) -> Vec<[u32; 2]> {
        let n = self.nodes[at];
        let mut parts: Vec<[u32; 2]> = Vec::new();
        if n.len > 0 {
            for &k in &self.order[n.start as usize..(n.start + n.len) as usize] {
                let t = self.mesh.triangles[k as usize];
                parts.extend([[t[0], t[1]], [t[1], t[2]], [t[2], t[0]]]);
            }
        } else {
            parts = self.boundary(n.start as usize);
            parts.extend(self.boundary(n.start as usize + 1));
        }
        // Net count of each undirected edge, positive along (low, high).
        let mut net: std::collections::HashMap<[u32; 2], i64> = std::collections::HashMap::new();
        for [a, b] in parts {
            let (key, s) = if a <= b { ([a, b], 1) } else { ([b, a], -1) };
            *net.entry(key).or_insert(0) += s;
        }
        let mut out: Vec<[u32; 2]> = Vec::new();
        for ([a, b], c) in net {
            let e = if c > 0 { [a, b] } else { [b, a] };
            for _ in 0..c.unsigned_abs() {
                out.push(e);
            }
        }
        // Deterministic order, whatever the map's.
        out.sort_unstable();
        let node = &mut self.nodes[at];
        node.edge_start = self.edges.len() as u32;
        node.edge_len = out.len() as u32;
        self.edges.extend_from_slice(&out);
        out
    }

    /// Fills node `at` with the triangles `order[start..end]`.
    fn build(&mut self, at: usize, start: usize, end: usize, boxes: &[([f64; 3], [f64; 3])]) {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        let mut clo = [f64::INFINITY; 3];
        let mut chi = [f64::NEG_INFINITY; 3];
        for &k in &self.order[start..end] {
            let (a, b) = boxes[k as usize];
            for d in 0..3 {
                lo[d] = lo[d].min(a[d]);
                hi[d] = hi[d].max(b[d]);
                let c = 0.5 * (a[d] + b[d]);
                clo[d] = clo[d].min(c);
                chi[d] = chi[d].max(c);
            }
        }
        let triangles = (end - start) as u32;
        if end - start <= LEAF {
            self.nodes[at] = TreeNode {
                lo,
                hi,
                start: start as u32,
                len: triangles,
                triangles,
                edge_start: 0,
                edge_len: 0,
            };
            return;
        }
        let axis = (0..3)
            .max_by(|&x, &y| (chi[x] - clo[x]).total_cmp(&(chi[y] - clo[y])))
            .unwrap_or(0);
        let mid = start + (end - start) / 2;
        let centre = |k: &u32| {
            let (a, b) = boxes[*k as usize];
            a[axis] + b[axis]
        };
        self.order[start..end]
            .select_nth_unstable_by(mid - start, |x, y| centre(x).total_cmp(&centre(y)));
        let first = self.nodes.len();
        let blank = self.nodes[at];
        self.nodes.push(blank);
        self.nodes.push(blank);
        self.nodes[at] = TreeNode {
            lo,
            hi,
            start: first as u32,
            len: 0,
            triangles,
            edge_start: 0,
            edge_len: 0,
        };
        self.build(first, start, mid, boxes);
        self.build(first + 1, mid, end, boxes);
    }

    /// Squared distance from `p` to node `i`'s box.
    fn box_distance2(&self, i: usize, p: &Point3<f64>) -> f64 {
        let n = &self.nodes[i];
        (0..3)
            .map(|d| {
                let g = (n.lo[d] - p[d]).max(p[d] - n.hi[d]).max(0.0);
                g * g
            })
            .sum()
    }

    fn triangle_distance2(&self, k: u32, p: &Point3<f64>) -> f64 {
        let [a, b, c] = self.mesh.corners(k as usize);
        (closest_on_triangle(p, &a, &b, &c) - p).norm_squared()
    }

    /// Visits the leaves' triangles nearest first (by box), stopping when `visit` says so or
    /// when every box left is farther than `bound()` (a squared distance), with slack for
    /// rounding.
    fn search(
        &self,
        p: &Point3<f64>,
        mut bound: impl FnMut() -> f64,
        mut visit: impl FnMut(f64) -> bool,
    ) {
        if self.nodes.is_empty() {
            return;
        }
        let beyond = |d2: f64, b: f64| d2 > b * (1.0 + 1e-9) + 1e-18;
        let mut stack = Stack::new();
        stack.push((self.box_distance2(0, p), 0u32));
        while let Some((d2, i)) = stack.pop() {
            if beyond(d2, bound()) {
                continue;
            }
            let n = self.nodes[i as usize];
            if n.len > 0 {
                for &k in &self.order[n.start as usize..(n.start + n.len) as usize] {
                    if visit(self.triangle_distance2(k, p)) {
                        return;
                    }
                }
                continue;
            }
            let (a, b) = (n.start, n.start + 1);
            let (da, db) = (
                self.box_distance2(a as usize, p),
                self.box_distance2(b as usize, p),
            );
            // The nearer child is popped first.
            if da <= db {
                stack.push((db, b));
                stack.push((da, a));
            } else {
                stack.push((da, a));
                stack.push((db, b));
            }
        }
    }

    /// How many nodes have fewer boundary edges than triangles (and so are seen through their
    /// boundary from outside their box).
    #[cfg(test)]
    pub(crate) fn cones(&self) -> usize {
        self.nodes
            .iter()
            .filter(|n| n.len == 0 && n.edge_len < n.triangles)
            .count()
    }

    /// [`TriMesh::winding_number`], the same value up to rounding.
    pub(crate) fn winding_number(&self, p: &Point3<f64>) -> f64 {
        let mut total = 0.0;
        let mut stack = Stack::new();
        if !self.nodes.is_empty() {
            stack.push(0u32);
        }
        while let Some(i) = stack.pop() {
            let n = self.nodes[i as usize];
            if n.len > 0 {
                for &k in &self.order[n.start as usize..(n.start + n.len) as usize] {
                    let [a, b, c] = self.mesh.corners(k as usize);
                    total += solid_angle(p, &a, &b, &c);
                }
                continue;
            }
            let outside = (0..3).any(|d| p[d] < n.lo[d] || p[d] > n.hi[d]);
            if outside && n.edge_len < n.triangles {
                let o = Point3::from([0, 1, 2].map(|d| 0.5 * (n.lo[d] + n.hi[d])));
                let v = &self.mesh.vertices;
                for [a, b] in
                    &self.edges[n.edge_start as usize..(n.edge_start + n.edge_len) as usize]
                {
                    total += solid_angle(p, &o, &v[*a as usize], &v[*b as usize]);
                }
                continue;
            }
            stack.push(n.start);
            stack.push(n.start + 1);
        }
        total / (4.0 * std::f64::consts::PI)
    }

    /// [`TriMesh::distance`], the same value.
    pub(crate) fn distance(&self, p: &Point3<f64>) -> f64 {
        let best = std::cell::Cell::new(f64::INFINITY);
        self.search(
            p,
            || best.get(),
            |d2| {
                best.set(best.get().min(d2));
                false
            },
        );
        best.get().sqrt()
    }

    /// Whether [`TriMesh::distance`] of `p` is below `r` (a distance within a few rounding
    /// steps of `r` may be answered either way).
    pub(crate) fn within(&self, p: &Point3<f64>, r: f64) -> bool {
        let r2 = r * r * (1.0 - 4.0 * f64::EPSILON);
        let mut found = false;
        self.search(
            p,
            || r2,
            |d2| {
                found = d2 <= r2;
                found
            },
        );
        found
    }
}

/// The point of triangle `abc` nearest `p` (by the Voronoi regions of its corners and edges).
#[must_use]
pub fn closest_on_triangle(
    p: &Point3<f64>,
    a: &Point3<f64>,
    b: &Point3<f64>,
    c: &Point3<f64>,
) -> Point3<f64> {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(&ap);
    let d2 = ac.dot(&ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return *a;
    }
    let bp = p - b;
    let d3 = ab.dot(&bp);
    let d4 = ac.dot(&bp);
    if d3 >= 0.0 && d4 <= d3 {
        return *b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return a + ab * v;
    }
    let cp = p - c;
    let d5 = ab.dot(&cp);
    let d6 = ac.dot(&cp);
    if d6 >= 0.0 && d5 <= d6 {
        return *c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return a + ac * w;
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return b + (c - b) * w;
    }
    let denom = va + vb + vc;
    if denom.abs() < f64::MIN_POSITIVE {
        // A degenerate triangle: its nearest corner is close enough.
        return [*a, *b, *c]
            .into_iter()
            .min_by(|x, y| (x - p).norm_squared().total_cmp(&(y - p).norm_squared()))
            .unwrap_or(*a);
    }
    let v = vb / denom;
    let w = vc / denom;
    a + ab * v + ac * w
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cube_inside_outside_and_distance() {
        let m = TriMesh::cuboid(&Vector3::new(0.1, 0.2, 0.3));
        assert!(m.contains(&Point3::origin()));
        assert!((m.winding_number(&Point3::origin()) - 1.0).abs() < 1e-9);
        assert!(!m.contains(&Point3::new(0.2, 0.0, 0.0)));
        assert!((m.distance(&Point3::new(0.3, 0.0, 0.0)) - 0.2).abs() < 1e-12);
        assert!((m.distance(&Point3::new(0.0, 0.0, 0.0)) - 0.1).abs() < 1e-12);
        assert!((m.area() - 2.0 * (0.08 + 0.24 + 0.12)).abs() < 1e-12);
        let c = TriMesh::cylinder(0.05, 0.2, 16);
        assert!((c.winding_number(&Point3::new(0.0, 0.04, 0.05)) - 1.0).abs() < 1e-9);
    }
}
