//! Annotated PNGs: an RGB image with overlays the caller describes (marks, lines, boxes, masks).
//!
//! Coordinates are pixels `(u, v)` = (column, row) from the top-left; shapes that leave the image
//! are clipped. Text is not drawn here (there is no font); label a shape with a number in the
//! caller's legend, or draw a [`Overlay::Marker`] at the label's place.

use std::path::Path;

use copa_geom::mask::Mask;

use crate::CaptureError;
use crate::images::RgbImage;

/// An RGB colour.
pub type Rgb = [u8; 3];

/// One overlay.
#[derive(Debug, Clone, PartialEq)]
pub enum Overlay {
    /// A filled disc.
    Marker {
        /// Centre `(u, v)`.
        at: (f64, f64),
        /// Radius, pixels.
        radius: f64,
        /// Colour.
        color: Rgb,
    },
    /// A straight segment.
    Line {
        /// Start `(u, v)`.
        from: (f64, f64),
        /// End `(u, v)`.
        to: (f64, f64),
        /// Width, pixels.
        width: f64,
        /// Colour.
        color: Rgb,
    },
    /// A segment with an arrow head at `to`.
    Arrow {
        /// Tail `(u, v)`.
        from: (f64, f64),
        /// Tip `(u, v)`.
        to: (f64, f64),
        /// Width, pixels.
        width: f64,
        /// Colour.
        color: Rgb,
    },
    /// A closed polygon outline (a rotated rectangle, a hull).
    Polygon {
        /// Corners `(u, v)`.
        points: Vec<(f64, f64)>,
        /// Width, pixels.
        width: f64,
        /// Colour.
        color: Rgb,
    },
    /// An axis-aligned box outline from `min` to `max` (inclusive pixels).
    Box {
        /// Top-left `(u, v)`.
        min: (usize, usize),
        /// Bottom-right `(u, v)`.
        max: (usize, usize),
        /// Colour.
        color: Rgb,
    },
    /// A mask tinted over the image, blended with `alpha` in `[0, 1]`, with an optional outline.
    Mask {
        /// The mask (must have the image's size).
        mask: Mask,
        /// Tint.
        color: Rgb,
        /// Blend weight of the tint.
        alpha: f32,
        /// Draw the mask's boundary pixels in full colour.
        outline: bool,
    },
}

fn blend(img: &mut RgbImage, u: i64, v: i64, c: Rgb, alpha: f32) {
    if u < 0 || v < 0 || u as usize >= img.width || v as usize >= img.height {
        return;
    }
    let i = (v as usize * img.width + u as usize) * 3;
    for (slot, &target) in img.data[i..i + 3].iter_mut().zip(&c) {
        let old = f32::from(*slot);
        *slot = (old + (f32::from(target) - old) * alpha)
            .round()
            .clamp(0.0, 255.0) as u8;
    }
}

fn disc(img: &mut RgbImage, (cu, cv): (f64, f64), r: f64, c: Rgb) {
    if !(cu.is_finite() && cv.is_finite() && r.is_finite()) {
        return;
    }
    let r = r.clamp(0.5, 1e4);
    let (u0, u1) = ((cu - r).floor() as i64, (cu + r).ceil() as i64);
    let (v0, v1) = ((cv - r).floor() as i64, (cv + r).ceil() as i64);
    for v in v0.max(-1)..=v1.min(img.height as i64) {
        for u in u0.max(-1)..=u1.min(img.width as i64) {
            let (du, dv) = (u as f64 - cu, v as f64 - cv);
            if du * du + dv * dv <= r * r {
                blend(img, u, v, c, 1.0);
            }
        }
    }
}

fn segment(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), width: f64, c: Rgb) {
    let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
    if !len.is_finite() {
        return;
    }
    // Stamp discs along the segment; cap the count so a far-off point cannot stall.
    let steps = (len * 2.0).ceil().clamp(1.0, 20_000.0) as usize;
    for i in 0..=steps {
        let t = i as f64 / steps as f64;
        disc(
            img,
            (a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t),
            width / 2.0,
            c,
        );
    }
}

/// Draws overlays onto a copy of the image.
pub fn annotate(image: &RgbImage, overlays: &[Overlay]) -> Result<RgbImage, CaptureError> {
    let mut img = image.clone();
    for o in overlays {
        match o {
            Overlay::Marker { at, radius, color } => disc(&mut img, *at, *radius, *color),
            Overlay::Line {
                from,
                to,
                width,
                color,
            } => segment(&mut img, *from, *to, *width, *color),
            Overlay::Arrow {
                from,
                to,
                width,
                color,
            } => {
                segment(&mut img, *from, *to, *width, *color);
                let (dx, dy) = (to.0 - from.0, to.1 - from.1);
                let len = (dx * dx + dy * dy).sqrt();
                if len > 1e-9 {
                    let head = (len * 0.25).clamp(4.0, 30.0);
                    let (ux, uy) = (dx / len, dy / len);
                    for s in [-1.0, 1.0] {
                        let (c, sn) = (0.5f64.cos(), s * 0.5f64.sin());
                        let (rx, ry) = (ux * c - uy * sn, ux * sn + uy * c);
                        segment(
                            &mut img,
                            *to,
                            (to.0 - rx * head, to.1 - ry * head),
                            *width,
                            *color,
                        );
                    }
                }
            }
            Overlay::Polygon {
                points,
                width,
                color,
            } => {
                for (i, a) in points.iter().enumerate() {
                    let b = points[(i + 1) % points.len()];
                    segment(&mut img, *a, b, *width, *color);
                }
            }
            Overlay::Box { min, max, color } => {
                let (u0, v0, u1, v1) = (min.0 as i64, min.1 as i64, max.0 as i64, max.1 as i64);
                for u in u0..=u1.min(img.width as i64) {
                    blend(&mut img, u, v0, *color, 1.0);
                    blend(&mut img, u, v1, *color, 1.0);
                }
                for v in v0..=v1.min(img.height as i64) {
                    blend(&mut img, u0, v, *color, 1.0);
                    blend(&mut img, u1, v, *color, 1.0);
                }
            }
            Overlay::Mask {
                mask,
                color,
                alpha,
                outline,
            } => {
                if (mask.width(), mask.height()) != (img.width, img.height) {
                    return Err(CaptureError::Size {
                        path: "overlay mask".into(),
                        expected: format!("{}x{}", img.width, img.height),
                        got: format!("{}x{}", mask.width(), mask.height()),
                    });
                }
                let a = alpha.clamp(0.0, 1.0);
                for v in 0..img.height {
                    for u in 0..img.width {
                        if !mask.get(u, v) {
                            continue;
                        }
                        let edge = *outline
                            && (u == 0
                                || v == 0
                                || u + 1 == img.width
                                || v + 1 == img.height
                                || !mask.get(u - 1, v)
                                || !mask.get(u + 1, v)
                                || !mask.get(u, v - 1)
                                || !mask.get(u, v + 1));
                        blend(
                            &mut img,
                            u as i64,
                            v as i64,
                            *color,
                            if edge { 1.0 } else { a },
                        );
                    }
                }
            }
        }
    }
    Ok(img)
}

/// Writes an RGB image as a PNG.
pub fn write_png(path: &Path, image: &RgbImage) -> Result<(), CaptureError> {
    image::RgbImage::from_raw(image.width as u32, image.height as u32, image.data.clone())
        .ok_or_else(|| CaptureError::Size {
            path: path.to_path_buf(),
            expected: format!("{}x{}x3 bytes", image.width, image.height),
            got: format!("{} bytes", image.data.len()),
        })?
        .save(path)
        .map_err(|e| CaptureError::Image {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
}

/// Draws overlays onto a copy of the image and writes it as a PNG.
pub fn write_annotated_png(
    path: &Path,
    image: &RgbImage,
    overlays: &[Overlay],
) -> Result<(), CaptureError> {
    write_png(path, &annotate(image, overlays)?)
}
