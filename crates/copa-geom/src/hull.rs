//! Planar convex hulls and minimum-area enclosing rectangles.
//!
//! Orientation words ("counter-clockwise", "left") are meant in a y-up frame. In image coordinates
//! (`v` grows downwards) the same vertex order looks clockwise on screen; the algebra (positive cross
//! products between consecutive edges) is identical.
//!
//! ```
//! use copa_geom::hull::{convex_hull, min_area_rect};
//! use nalgebra::Point2;
//!
//! let pts = [
//!     Point2::new(0.0, 0.0),
//!     Point2::new(4.0, 0.0),
//!     Point2::new(4.0, 1.0),
//!     Point2::new(0.0, 1.0),
//!     Point2::new(2.0, 0.5),
//! ];
//! assert_eq!(convex_hull(&pts).len(), 4);
//! let r = min_area_rect(&pts).expect("non-empty input");
//! assert!((r.length - 4.0).abs() < 1e-12 && (r.width - 1.0).abs() < 1e-12);
//! ```

use nalgebra::{Point2, Unit, Vector2};
use serde::{Deserialize, Serialize};

use crate::mask::Mask;

/// z component of `(a - o) x (b - o)`: positive when `o -> a -> b` turns left (y-up).
fn cross(o: &Point2<f64>, a: &Point2<f64>, b: &Point2<f64>) -> f64 {
    (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x)
}

/// The convex hull of the finite points, by Andrew's monotone chain in O(n log n).
///
/// The vertices are returned counter-clockwise in a y-up frame (clockwise as seen on an image whose
/// `v` axis points down), starting from the point with the smallest x (then smallest y). Duplicate
/// points and points lying on a hull edge are not included, so consecutive edges always turn strictly
/// left. Non-finite points are skipped. Degenerate inputs give short outputs: no points -> empty, one
/// distinct point -> that point, all points collinear -> the two extreme points.
pub fn convex_hull(points: &[Point2<f64>]) -> Vec<Point2<f64>> {
    let mut pts: Vec<Point2<f64>> = points
        .iter()
        .filter(|p| p.x.is_finite() && p.y.is_finite())
        .copied()
        .collect();
    pts.sort_unstable_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    // Normalise -0.0 versus 0.0 duplicates as well: compare by value, not by bits.
    pts.dedup_by(|a, b| a.x == b.x && a.y == b.y);
    if pts.len() <= 2 {
        return pts;
    }
    let mut hull: Vec<Point2<f64>> = Vec::with_capacity(pts.len() + 1);
    // Lower hull, left to right.
    for p in &pts {
        while hull.len() >= 2 && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], p) <= 0.0 {
            hull.pop();
        }
        hull.push(*p);
    }
    // Upper hull, right to left; `lower` points are never popped.
    let lower = hull.len() + 1;
    for p in pts.iter().rev().skip(1) {
        while hull.len() >= lower && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], p) <= 0.0 {
            hull.pop();
        }
        hull.push(*p);
    }
    // The last point repeats the first.
    hull.pop();
    hull
}

/// A rectangle in the plane with arbitrary orientation.
///
/// `axis` runs along the long side, so `length >= width`. Its sign is canonical: `axis.x > 0`, or
/// `axis.x == 0` and `axis.y > 0`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RotatedRect {
    /// Centre of the rectangle.
    pub center: Point2<f64>,
    /// Unit direction of the long side.
    pub axis: Unit<Vector2<f64>>,
    /// Extent along `axis` (the long side).
    pub length: f64,
    /// Extent perpendicular to `axis` (the short side).
    pub width: f64,
}

impl RotatedRect {
    /// `length / width`; `f64::INFINITY` if `width == 0` (a segment or a point).
    pub fn aspect_ratio(&self) -> f64 {
        if self.width == 0.0 {
            f64::INFINITY
        } else {
            self.length / self.width
        }
    }

    /// Unit direction of the short side: `axis` turned a quarter turn counter-clockwise (y-up).
    pub fn minor_axis(&self) -> Unit<Vector2<f64>> {
        Unit::new_unchecked(Vector2::new(-self.axis.y, self.axis.x))
    }

    /// Angle of `axis` from the x axis, `atan2(axis.y, axis.x)`, in `(-pi/2, pi/2]`.
    pub fn angle(&self) -> f64 {
        self.axis.y.atan2(self.axis.x)
    }

    /// The four corners, counter-clockwise in a y-up frame, starting at `center - axis * length / 2 -
    /// minor_axis * width / 2`.
    pub fn corners(&self) -> [Point2<f64>; 4] {
        let a = self.axis.into_inner() * (self.length / 2.0);
        let b = self.minor_axis().into_inner() * (self.width / 2.0);
        let c = self.center;
        [c - a - b, c + a - b, c + a + b, c - a + b]
    }

    /// `length * width`.
    pub fn area(&self) -> f64 {
        self.length * self.width
    }

    /// Whether `p` lies in the rectangle grown by `eps` on every side (`eps` may be negative to test
    /// for strict interior).
    pub fn contains(&self, p: &Point2<f64>, eps: f64) -> bool {
        let d = p - self.center;
        d.dot(&self.axis).abs() <= self.length / 2.0 + eps
            && d.dot(&self.minor_axis()).abs() <= self.width / 2.0 + eps
    }
}

/// Builds the canonical [`RotatedRect`] from a direction and the extents along it and its normal.
fn make_rect(center: Point2<f64>, dir: Vector2<f64>, along: f64, across: f64) -> RotatedRect {
    let (mut axis, length, width) = if along >= across {
        (dir, along, across)
    } else {
        (Vector2::new(-dir.y, dir.x), across, along)
    };
    if axis.x < 0.0 || (axis.x == 0.0 && axis.y < 0.0) {
        axis = -axis;
    }
    RotatedRect {
        center,
        axis: Unit::new_normalize(axis),
        length,
        width,
    }
}

/// The minimum-area rectangle enclosing the finite points; `None` if there are none.
///
/// Rotating calipers over the edges of the [`convex_hull`]: one side of an optimal rectangle is
/// collinear with a hull edge, and the extreme points in the edge direction and its normal advance
/// monotonically around the hull, so the search is O(h) after the O(n log n) hull. Ties between
/// edges keep the first edge in hull order. A single point gives a rectangle of zero length and
/// width; collinear points give width 0 and the extent of the segment as length.
pub fn min_area_rect(points: &[Point2<f64>]) -> Option<RotatedRect> {
    let hull = convex_hull(points);
    match hull.as_slice() {
        [] => None,
        [p] => Some(make_rect(*p, Vector2::x(), 0.0, 0.0)),
        [a, b] => {
            let d = b - a;
            let len = d.norm();
            Some(make_rect(nalgebra::center(a, b), d / len, len, 0.0))
        }
        _ => Some(calipers(&hull)),
    }
}

/// Rotating calipers over a strictly convex counter-clockwise polygon with at least 3 vertices.
fn calipers(hull: &[Point2<f64>]) -> RotatedRect {
    let n = hull.len();
    // Work relative to the first vertex for precision with large coordinates.
    let o = hull[0];
    let rel: Vec<Vector2<f64>> = hull.iter().map(|p| p - o).collect();
    let at = |i: usize| rel[i % n];
    let dir = |i: usize| {
        let e = at(i + 1) - at(i);
        e / e.norm()
    };
    let argmax = |d: &Vector2<f64>| {
        let mut best = 0;
        for i in 1..n {
            if rel[i].dot(d) > rel[best].dot(d) {
                best = i;
            }
        }
        best
    };
    let e0 = dir(0);
    let n0 = Vector2::new(-e0.y, e0.x);
    // Extreme vertices along +e (front), +n (top: the normal points into the polygon) and -e (back).
    let mut front = argmax(&e0);
    let mut top = argmax(&n0);
    let mut back = argmax(&-e0);
    let mut best: Option<(f64, RotatedRect)> = None;
    for i in 0..n {
        let e = dir(i);
        let nrm = Vector2::new(-e.y, e.x);
        let advance = |k: &mut usize, d: &Vector2<f64>| {
            // The projection onto a direction is unimodal around a convex polygon, and the directions
            // rotate counter-clockwise with `i`, so each extreme only moves forward. The step count is
            // bounded to guard against rounding in nearly degenerate hulls.
            for _ in 0..n {
                if at(*k + 1).dot(d) > at(*k).dot(d) {
                    *k = (*k + 1) % n;
                } else {
                    break;
                }
            }
        };
        advance(&mut front, &e);
        advance(&mut top, &nrm);
        let neg = -e;
        advance(&mut back, &neg);
        let base = at(i);
        let e_max = at(front).dot(&e);
        let e_min = at(back).dot(&e);
        let n_min = base.dot(&nrm);
        let n_max = at(top).dot(&nrm).max(n_min);
        let along = (e_max - e_min).max(0.0);
        let across = n_max - n_min;
        let area = along * across;
        if best.as_ref().is_none_or(|(a, _)| area < *a) {
            let c = e * ((e_max + e_min) / 2.0) + nrm * ((n_max + n_min) / 2.0);
            best = Some((area, make_rect(o + c, e, along, across)));
        }
    }
    match best {
        Some((_, r)) => r,
        // n >= 3, so the loop ran; keep a total fallback anyway.
        None => make_rect(o, Vector2::x(), 0.0, 0.0),
    }
}

/// The minimum-area rectangle enclosing the set pixels of `mask`, treating each pixel `(u, v)` as the
/// unit square `[u - 0.5, u + 0.5] x [v - 0.5, v + 0.5]`; `None` for an empty mask.
///
/// Only the corners of boundary pixels matter; this uses the leftmost and rightmost set pixel of each
/// row, whose squares span the same convex hull as all pixel squares. A 1-pixel-wide line of `n`
/// pixels therefore gives `length == n`, `width == 1`, and a single pixel a unit square.
pub fn mask_min_area_rect(mask: &Mask) -> Option<RotatedRect> {
    let w = mask.width();
    let mut corners = Vec::new();
    for (v, row) in mask.data().chunks_exact(w.max(1)).enumerate() {
        let first = row.iter().position(|&b| b);
        let last = row.iter().rposition(|&b| b);
        if let (Some(a), Some(b)) = (first, last) {
            let (vf, af, bf) = (v as f64, a as f64, b as f64);
            corners.push(Point2::new(af - 0.5, vf - 0.5));
            corners.push(Point2::new(af - 0.5, vf + 0.5));
            corners.push(Point2::new(bf + 0.5, vf - 0.5));
            corners.push(Point2::new(bf + 0.5, vf + 0.5));
        }
    }
    min_area_rect(&corners)
}
