//! Binary image masks: morphology, boundaries and the exact Euclidean distance transform.
//!
//! A [`Mask`] is a row-major grid of booleans. Pixel `(u, v)` is column `u`, row `v`, with the origin
//! at the top-left corner, as everywhere in copa. Everything outside the image counts as unset: reads
//! outside return `false`, erosion treats the outside as background, and the distance transform
//! measures distances to the outside as well as to unset pixels inside.
//!
//! ```
//! use copa_geom::mask::Mask;
//!
//! // A 7 x 5 mask with a 5 x 3 block in the middle and a speck in the corner.
//! let mut m = Mask::from_fn(7, 5, |u, v| (1..6).contains(&u) && (1..4).contains(&v));
//! m.set(0, 0, true);
//! let opened = m.open(3);
//! assert!(!opened.get(0, 0)); // the speck is gone
//! assert_eq!(opened.count(), 15); // the block survives
//! assert_eq!(m.deepest_point(), Some((3, 2)));
//! ```

use crate::GeomError;

/// A binary image stored row-major: pixel `(u, v)` (column, row) is `data[v * width + u]`.
///
/// The size is fixed at construction. Reads outside the image return `false` and writes outside it
/// are ignored, so callers can probe neighbourhoods without bounds checks.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Mask {
    width: usize,
    height: usize,
    data: Vec<bool>,
}

impl Mask {
    /// A `width` x `height` mask with every pixel unset.
    ///
    /// # Panics
    /// Only if `width * height` booleans cannot be allocated (the product overflows `usize` or
    /// memory is exhausted), like any `Vec` allocation.
    pub fn new(width: usize, height: usize) -> Mask {
        let len = width
            .checked_mul(height)
            .unwrap_or_else(|| panic!("mask size {width} x {height} overflows usize"));
        Mask {
            width,
            height,
            data: vec![false; len],
        }
    }

    /// A `width` x `height` mask whose pixel `(u, v)` is `f(u, v)`; `f` is called in row-major order.
    ///
    /// # Panics
    /// As [`Mask::new`].
    pub fn from_fn(width: usize, height: usize, mut f: impl FnMut(usize, usize) -> bool) -> Mask {
        let mut mask = Mask::new(width, height);
        for v in 0..height {
            for u in 0..width {
                mask.data[v * width + u] = f(u, v);
            }
        }
        mask
    }

    /// A mask over row-major `data`.
    ///
    /// # Errors
    /// [`GeomError::SizeMismatch`] when `data.len() != width * height` (or the product overflows).
    pub fn from_vec(width: usize, height: usize, data: Vec<bool>) -> Result<Mask, GeomError> {
        match width.checked_mul(height) {
            Some(len) if len == data.len() => Ok(Mask {
                width,
                height,
                data,
            }),
            _ => Err(GeomError::SizeMismatch {
                what: "Mask::from_vec data length".to_string(),
                expected: format!("{width} x {height}"),
                got: data.len().to_string(),
            }),
        }
    }

    /// Number of columns.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Number of rows.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Whether the mask has the same width and height as `other`.
    pub fn same_size(&self, other: &Mask) -> bool {
        self.width == other.width && self.height == other.height
    }

    /// Pixel `(u, v)`; `false` outside the image.
    pub fn get(&self, u: usize, v: usize) -> bool {
        u < self.width && v < self.height && self.data[v * self.width + u]
    }

    /// Pixel `(u, v)` for signed coordinates; `false` outside the image (including negative ones).
    pub fn get_signed(&self, u: i64, v: i64) -> bool {
        match (usize::try_from(u), usize::try_from(v)) {
            (Ok(u), Ok(v)) => self.get(u, v),
            _ => false,
        }
    }

    /// Sets pixel `(u, v)`; writes outside the image are ignored.
    pub fn set(&mut self, u: usize, v: usize, value: bool) {
        if u < self.width && v < self.height {
            self.data[v * self.width + u] = value;
        }
    }

    /// Number of set pixels.
    pub fn count(&self) -> usize {
        self.data.iter().filter(|&&b| b).count()
    }

    /// Whether no pixel is set (also true for a zero-sized mask).
    pub fn is_empty(&self) -> bool {
        !self.data.iter().any(|&b| b)
    }

    /// The row-major pixel data.
    pub fn data(&self) -> &[bool] {
        &self.data
    }

    /// Coordinates `(u, v)` of the set pixels, in row-major order (row by row, left to right).
    pub fn pixels(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        let w = self.width;
        self.data
            .iter()
            .enumerate()
            .filter(|(_, b)| **b)
            .map(move |(i, _)| (i % w, i / w))
    }

    /// Erosion by a `k` x `k` square centred on each pixel: a pixel stays set only if every pixel of
    /// its window is set. The outside of the image counts as unset, so erosion also clears pixels
    /// within `k / 2` of the border.
    ///
    /// The window has half-size `k / 2` (integer division): an even `k` acts as `k + 1`, and `k` of
    /// 0 or 1 returns a copy. Runs in O(width * height) independent of `k` (separable running counts
    /// along rows, then columns).
    pub fn erode(&self, k: usize) -> Mask {
        self.morph(k / 2, true)
    }

    /// Dilation by a `k` x `k` square centred on each pixel: a pixel becomes set if any pixel of its
    /// window is set. Sizes are interpreted as in [`Mask::erode`].
    pub fn dilate(&self, k: usize) -> Mask {
        self.morph(k / 2, false)
    }

    /// Opening: [`erode`](Mask::erode) then [`dilate`](Mask::dilate) with the same `k`. Removes specks
    /// and thin protrusions narrower than the window.
    pub fn open(&self, k: usize) -> Mask {
        self.erode(k).dilate(k)
    }

    /// Closing: [`dilate`](Mask::dilate) then [`erode`](Mask::erode) with the same `k`. Fills holes and
    /// gaps narrower than the window. Because erosion treats the outside as unset, closing also
    /// clears set pixels within `k / 2` of the image border (a full mask loses its outer frame).
    pub fn close(&self, k: usize) -> Mask {
        self.dilate(k).erode(k)
    }

    /// Separable square min (`erode == true`) or max filter of half-size `r`.
    fn morph(&self, r: usize, erode: bool) -> Mask {
        if r == 0 || self.data.is_empty() {
            return self.clone();
        }
        let (w, h) = (self.width, self.height);
        let full = 2 * r + 1;
        // Whether a window holding `count` set in-image pixels produces a set pixel. For erosion the
        // window must be entirely inside the image and entirely set; a clipped window has fewer than
        // `full` in-image pixels, which implements "outside counts as unset".
        let keep = |count: usize| if erode { count == full } else { count > 0 };

        // Pass 1: along rows, with a running count of set pixels in [u - r, u + r].
        let mut rows = vec![false; w * h];
        for v in 0..h {
            let line = &self.data[v * w..(v + 1) * w];
            let out = &mut rows[v * w..(v + 1) * w];
            let mut count = line[..r.min(w)].iter().filter(|&&b| b).count();
            for u in 0..w {
                if u + r < w && line[u + r] {
                    count += 1;
                }
                if u > r && line[u - r - 1] {
                    count -= 1;
                }
                out[u] = keep(count);
            }
        }

        // Pass 2: along columns, sliding one running count per column down the image so that memory
        // is read row by row.
        let mut counts = vec![0usize; w];
        for row in rows.chunks_exact(w).take(r.min(h)) {
            for (c, &b) in counts.iter_mut().zip(row) {
                *c += usize::from(b);
            }
        }
        let mut data = vec![false; w * h];
        for v in 0..h {
            if v + r < h {
                let add = &rows[(v + r) * w..(v + r + 1) * w];
                for (c, &b) in counts.iter_mut().zip(add) {
                    *c += usize::from(b);
                }
            }
            if v > r {
                let sub = &rows[(v - r - 1) * w..(v - r) * w];
                for (c, &b) in counts.iter_mut().zip(sub) {
                    *c -= usize::from(b);
                }
            }
            for (o, &c) in data[v * w..(v + 1) * w].iter_mut().zip(&counts) {
                *o = keep(c);
            }
        }
        Mask {
            width: w,
            height: h,
            data,
        }
    }

    /// The set pixels that have at least one 4-neighbour that is unset or outside the image.
    pub fn boundary(&self) -> Mask {
        let (w, h) = (self.width, self.height);
        Mask::from_fn(w, h, |u, v| {
            self.get(u, v)
                && (u == 0
                    || v == 0
                    || !self.get(u - 1, v)
                    || !self.get(u + 1, v)
                    || !self.get(u, v - 1)
                    || !self.get(u, v + 1))
        })
    }

    /// Squared exact Euclidean distance (in pixels squared) from each set pixel to the nearest unset
    /// pixel, where everything outside the image counts as unset; 0 for unset pixels. The values are
    /// integers stored exactly in `f64`.
    ///
    /// Separable algorithm: a linear scan along each column gives the distance to the nearest unset
    /// pixel in that column, then the lower envelope of parabolas (Felzenszwalb and Huttenlocher) along
    /// each row combines the columns. O(width * height).
    pub fn distance_transform_squared(&self) -> Vec<f64> {
        let (w, h) = (self.width, self.height);
        let n = w * h;
        if n == 0 {
            return Vec::new();
        }
        // Column pass: g[u, v] = squared distance to the nearest unset pixel in column u, counting
        // rows -1 and h (outside) as unset. Forward then backward scan of integer distances.
        let mut g = vec![0f64; n];
        let mut dist = vec![0usize; h];
        for u in 0..w {
            let mut last = 0usize; // distance to the nearest unset pixel above (row -1 is unset)
            for (v, dv) in dist.iter_mut().enumerate() {
                last = if self.data[v * w + u] { last + 1 } else { 0 };
                *dv = last;
            }
            let mut next = 0usize; // distance to the nearest unset pixel below (row h is unset)
            for v in (0..h).rev() {
                next = if self.data[v * w + u] { next + 1 } else { 0 };
                let d = dist[v].min(next) as f64;
                g[v * w + u] = d * d;
            }
        }
        // Row pass: lower envelope of the parabolas (x - q)^2 + g[q]. Columns -1 and w (outside,
        // g = 0) are handled by clamping with their parabolas afterwards.
        let mut out = vec![0f64; n];
        let mut env = Envelope::with_capacity(w);
        for v in 0..h {
            let f = &g[v * w..(v + 1) * w];
            let d = &mut out[v * w..(v + 1) * w];
            env.transform(f, d);
            for (u, (dv, &set)) in d.iter_mut().zip(&self.data[v * w..(v + 1) * w]).enumerate() {
                if set {
                    let left = (u + 1) as f64;
                    let right = (w - u) as f64;
                    *dv = dv.min(left * left).min(right * right);
                } else {
                    *dv = 0.0;
                }
            }
        }
        out
    }

    /// Exact Euclidean distance (in pixels) from each set pixel to the nearest unset pixel, where
    /// everything outside the image counts as unset; 0 for unset pixels. Row-major, like
    /// [`Mask::data`]. A set pixel next to an unset one (or on the border) has distance 1.
    ///
    /// See [`Mask::distance_transform_squared`] for the algorithm.
    pub fn distance_transform(&self) -> Vec<f64> {
        let mut d = self.distance_transform_squared();
        for x in &mut d {
            *x = x.sqrt();
        }
        d
    }

    /// The set pixel farthest from the unset pixels and the image border (the argmax of the distance
    /// transform); `None` if no pixel is set.
    ///
    /// When several pixels share the maximum, the result is the one nearest (Euclidean, ties broken by
    /// row-major order) to the point (median u, median v) of that maximal set, where an even count
    /// takes the mean of the two middle values. The result therefore always lies in the mask even
    /// when the maximal set is not convex (two equal blobs, a ridge along an L-shape).
    pub fn deepest_point(&self) -> Option<(usize, usize)> {
        // The transform on the mask's bounding box alone gives the same distances there: outside
        // the box every pixel is unset, and the box's own border stands in for them (a pixel
        // beyond it is never nearer than the border pixel clamped toward it).
        let (u0, v0, u1, v1) = self.bounding_box()?;
        let w = u1 - u0 + 1;
        let boxed = Mask::from_fn(w, v1 - v0 + 1, |u, v| self.get(u0 + u, v0 + v));
        let d = boxed.distance_transform_squared();
        let max = d.iter().copied().fold(0.0f64, f64::max);
        if max <= 0.0 {
            return None;
        }
        let best: Vec<(usize, usize)> = d
            .iter()
            .enumerate()
            .filter(|(_, x)| **x == max)
            .map(|(i, _)| (u0 + i % w, v0 + i / w))
            .collect();
        if best.len() == 1 {
            return best.first().copied();
        }
        let median = |mut xs: Vec<usize>| -> f64 {
            xs.sort_unstable();
            let m = xs.len() / 2;
            if xs.len() % 2 == 1 {
                xs[m] as f64
            } else {
                (xs[m - 1] + xs[m]) as f64 / 2.0
            }
        };
        let mu = median(best.iter().map(|p| p.0).collect());
        let mv = median(best.iter().map(|p| p.1).collect());
        let mut pick = None;
        let mut pick_d = f64::INFINITY;
        for &(u, v) in &best {
            let du = u as f64 - mu;
            let dv = v as f64 - mv;
            let dd = du * du + dv * dv;
            if dd < pick_d {
                pick_d = dd;
                pick = Some((u, v));
            }
        }
        pick
    }

    /// The inclusive bounding box `(u_min, v_min, u_max, v_max)` of the set pixels; `None` if empty.
    pub fn bounding_box(&self) -> Option<(usize, usize, usize, usize)> {
        let w = self.width;
        if w == 0 {
            return None;
        }
        let rows: Vec<&[bool]> = self.data.chunks_exact(w).collect();
        let v0 = rows.iter().position(|r| r.contains(&true))?;
        let v1 = rows.iter().rposition(|r| r.contains(&true))?;
        let (mut u0, mut u1) = (w, 0);
        for r in &rows[v0..=v1] {
            if let Some(a) = r.iter().position(|&b| b) {
                u0 = u0.min(a);
            }
            if let Some(b) = r.iter().rposition(|&b| b) {
                u1 = u1.max(b);
            }
        }
        Some((u0, v0, u1, v1))
    }

    /// Pixel-wise AND. The result has `self`'s size; pixels of `other` outside its own image count as
    /// unset, so a size mismatch never panics (check [`Mask::same_size`] first if it matters, or use
    /// [`Mask::try_and`]).
    pub fn and(&self, other: &Mask) -> Mask {
        self.zip_with(other, |a, b| a && b)
    }

    /// Pixel-wise OR. The result has `self`'s size; pixels of `other` outside its own image count as
    /// unset, and pixels of `other` outside `self`'s image are dropped.
    pub fn or(&self, other: &Mask) -> Mask {
        self.zip_with(other, |a, b| a || b)
    }

    /// Pixel-wise NOT (same size).
    pub fn not(&self) -> Mask {
        Mask {
            width: self.width,
            height: self.height,
            data: self.data.iter().map(|&b| !b).collect(),
        }
    }

    /// Pixel-wise AND that requires equal sizes.
    ///
    /// # Errors
    /// [`GeomError::SizeMismatch`] when the sizes differ.
    pub fn try_and(&self, other: &Mask) -> Result<Mask, GeomError> {
        self.check_size(other, "Mask::try_and")?;
        Ok(self.and(other))
    }

    /// Pixel-wise OR that requires equal sizes.
    ///
    /// # Errors
    /// [`GeomError::SizeMismatch`] when the sizes differ.
    pub fn try_or(&self, other: &Mask) -> Result<Mask, GeomError> {
        self.check_size(other, "Mask::try_or")?;
        Ok(self.or(other))
    }

    fn check_size(&self, other: &Mask, what: &str) -> Result<(), GeomError> {
        if self.same_size(other) {
            Ok(())
        } else {
            Err(GeomError::SizeMismatch {
                what: what.to_string(),
                expected: format!("{} x {}", self.width, self.height),
                got: format!("{} x {}", other.width, other.height),
            })
        }
    }

    fn zip_with(&self, other: &Mask, op: impl Fn(bool, bool) -> bool) -> Mask {
        if self.same_size(other) {
            return Mask {
                width: self.width,
                height: self.height,
                data: self
                    .data
                    .iter()
                    .zip(&other.data)
                    .map(|(&a, &b)| op(a, b))
                    .collect(),
            };
        }
        Mask::from_fn(self.width, self.height, |u, v| {
            op(self.get(u, v), other.get(u, v))
        })
    }
}

/// Scratch space for the 1-D squared distance transform (lower envelope of parabolas).
struct Envelope {
    /// Abscissae of the parabolas in the envelope.
    vertex: Vec<usize>,
    /// Boundaries between consecutive envelope parabolas (`boundary[i]..boundary[i + 1]` belongs to
    /// `vertex[i]`).
    boundary: Vec<f64>,
}

impl Envelope {
    fn with_capacity(n: usize) -> Envelope {
        Envelope {
            vertex: Vec::with_capacity(n),
            boundary: Vec::with_capacity(n + 1),
        }
    }

    /// `d[x] = min_q (x - q)^2 + f[q]` for finite `f`; `d.len() == f.len()`.
    fn transform(&mut self, f: &[f64], d: &mut [f64]) {
        self.vertex.clear();
        self.boundary.clear();
        if f.is_empty() {
            return;
        }
        self.vertex.push(0);
        self.boundary.push(f64::NEG_INFINITY);
        for (q, &fq) in f.iter().enumerate().skip(1) {
            let qf = q as f64;
            // Pop the parabolas hidden by parabola q, then append q with its left boundary s. The
            // first parabola has boundary -inf, which no finite intersection undercuts, so the stack
            // never empties in practice; if it did, q would start a fresh envelope.
            let mut s = f64::NEG_INFINITY;
            while let Some(&p) = self.vertex.last() {
                let pf = p as f64;
                s = ((fq + qf * qf) - (f[p] + pf * pf)) / (2.0 * (qf - pf));
                let last_boundary = self.boundary.last().copied().unwrap_or(f64::NEG_INFINITY);
                if s > last_boundary {
                    break;
                }
                self.vertex.pop();
                self.boundary.pop();
                s = f64::NEG_INFINITY;
            }
            self.vertex.push(q);
            self.boundary.push(s);
        }
        let mut k = 0usize;
        for (x, dx) in d.iter_mut().enumerate() {
            let xf = x as f64;
            while k + 1 < self.vertex.len() && self.boundary[k + 1] < xf {
                k += 1;
            }
            let p = self.vertex[k];
            let dp = xf - p as f64;
            *dx = dp * dp + f[p];
        }
    }
}
