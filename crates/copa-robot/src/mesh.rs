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
            let (a, b, c) = (a - p, b - p, c - p);
            let (la, lb, lc) = (a.norm(), b.norm(), c.norm());
            let num = a.dot(&b.cross(&c));
            let den = la * lb * lc + a.dot(&b) * lc + b.dot(&c) * la + c.dot(&a) * lb;
            total += 2.0 * num.atan2(den);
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
