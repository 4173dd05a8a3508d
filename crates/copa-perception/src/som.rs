//! Set-of-Mark images: numbered, tinted masks for the VLM, the crop of the fine stage, and the
//! annotation of part elements for the constraint stage.
//!
//! Marks are numbered by area (the largest mask is 1). Each mask is tinted with its own colour at low
//! alpha, outlined in the same colour, and its number is written in white on a dark box of that colour
//! at the mask's deepest point (maximum of the L2 distance transform).

use copa_geom::camera::PinholeCamera;
use copa_geom::mask::Mask;
use copa_geom::part::PartElement;
use nalgebra::{Isometry3, Point2};
use serde::Serialize;

use crate::PerceptionError;
use crate::font;
use crate::segment::Segment;

/// One numbered mark.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Mark {
    /// The number shown (1 = largest mask).
    pub number: usize,
    /// The segment's name.
    pub name: String,
    /// Where the number sits: the mask's deepest pixel `(u, v)`.
    pub anchor: (usize, usize),
    /// Area in pixels.
    pub pixels: usize,
    /// The colour of the mask's tint and outline.
    pub colour: [u8; 3],
    /// The mask.
    #[serde(skip)]
    pub mask: Mask,
}

/// Settings of [`draw_marks`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SomSettings {
    /// Opacity of the mask tint, 0..1 (the reference uses about 0.1 to 0.3).
    pub alpha: f32,
    /// Draw each mask's outline.
    pub outline: bool,
    /// Font scale (pixels per font pixel); 0 picks one from the image size.
    pub scale: u32,
}

impl Default for SomSettings {
    fn default() -> Self {
        SomSettings {
            alpha: 0.25,
            outline: true,
            scale: 0,
        }
    }
}

/// A distinct, saturated colour for the `k`-th mark (golden-angle hue steps).
pub fn mark_colour(k: usize) -> [u8; 3] {
    let hue = (k as f64 * 0.618_033_988_75).fract() * 6.0;
    let (s, v) = (0.85, 0.95);
    let c = v * s;
    let x = c * (1.0 - (hue % 2.0 - 1.0).abs());
    let (r, g, b) = match hue as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [r, g, b].map(|t| ((t + m) * 255.0).round() as u8)
}

/// Numbers segments by area, largest first (ties by name); empty segments get no mark.
pub fn number_segments(segments: &[Segment]) -> Vec<Mark> {
    let mut order: Vec<&Segment> = segments.iter().filter(|s| s.pixels > 0).collect();
    order.sort_by(|a, b| b.pixels.cmp(&a.pixels).then_with(|| a.name.cmp(&b.name)));
    order
        .into_iter()
        .enumerate()
        .filter_map(|(k, s)| {
            let anchor = local_deepest_point(&s.mask)?;
            Some(Mark {
                number: k + 1,
                name: s.name.clone(),
                anchor,
                pixels: s.pixels,
                colour: mark_colour(k),
                mask: s.mask.clone(),
            })
        })
        .collect()
}

/// The mask's deepest point, computed on its bounding box grown by one pixel (same result as on the
/// full image, much cheaper for small masks).
fn local_deepest_point(mask: &Mask) -> Option<(usize, usize)> {
    let crop = Crop::around(mask, 0.0)?.grown(1, mask.width(), mask.height());
    let (u, v) = crop.mask(mask).deepest_point()?;
    Some((u + crop.u0, v + crop.v0))
}

pub(crate) fn put(img: &mut image::RgbImage, x: i64, y: i64, c: [u8; 3]) {
    if x >= 0 && y >= 0 && x < i64::from(img.width()) && y < i64::from(img.height()) {
        img.put_pixel(x as u32, y as u32, image::Rgb(c));
    }
}

fn blend(img: &mut image::RgbImage, x: u32, y: u32, c: [u8; 3], alpha: f32) {
    let p = img.get_pixel_mut(x, y);
    for (channel, &target) in p.0.iter_mut().zip(&c) {
        let v = f32::from(*channel) * (1.0 - alpha) + f32::from(target) * alpha;
        *channel = v.round().clamp(0.0, 255.0) as u8;
    }
}

fn auto_scale(img: &image::RgbImage, scale: u32) -> u32 {
    if scale > 0 {
        scale
    } else {
        (img.width().min(img.height()) / 200).clamp(1, 6)
    }
}

/// Writes `text` in white on a dark box of `colour`, centred at `(x, y)` and kept inside the image.
pub fn label_box(
    img: &mut image::RgbImage,
    x: f64,
    y: f64,
    text: &str,
    colour: [u8; 3],
    scale: u32,
) {
    let scale = auto_scale(img, scale);
    let (tw, th) = font::text_size(text, scale);
    let pad = i64::from(scale) * 2;
    let (bw, bh) = (i64::from(tw) + 2 * pad, i64::from(th) + 2 * pad);
    let x0 = (x.round() as i64 - bw / 2).clamp(0, (i64::from(img.width()) - bw).max(0));
    let y0 = (y.round() as i64 - bh / 2).clamp(0, (i64::from(img.height()) - bh).max(0));
    // Dark enough that white text stands out whatever the mark's colour.
    let lum =
        0.299 * f64::from(colour[0]) + 0.587 * f64::from(colour[1]) + 0.114 * f64::from(colour[2]);
    let k = if lum > 90.0 { 90.0 / lum } else { 1.0 };
    let dark = colour.map(|c| (f64::from(c) * k) as u8);
    for yy in y0..y0 + bh {
        for xx in x0..x0 + bw {
            put(img, xx, yy, dark);
        }
    }
    font::draw_text(img, x0 + pad, y0 + pad, text, scale, [255, 255, 255]);
}

/// Draws the marks on a copy of `rgb`. The marks' masks must have the image's size.
pub fn draw_marks(
    rgb: &image::RgbImage,
    marks: &[Mark],
    settings: &SomSettings,
) -> Result<image::RgbImage, PerceptionError> {
    if !(0.0..=1.0).contains(&settings.alpha) {
        return Err(PerceptionError::InvalidParameter {
            what: "SomSettings::alpha".into(),
            value: f64::from(settings.alpha),
            why: "must be in [0, 1]".into(),
        });
    }
    let mut img = rgb.clone();
    for m in marks {
        if (m.mask.width(), m.mask.height()) != (img.width() as usize, img.height() as usize) {
            return Err(PerceptionError::Size {
                what: format!("mark {} ({})", m.number, m.name),
                expected: format!("{}x{}", img.width(), img.height()),
                got: format!("{}x{}", m.mask.width(), m.mask.height()),
            });
        }
        let Some((u0, v0, u1, v1)) = m.mask.bounding_box() else {
            continue;
        };
        for v in v0..=v1 {
            for u in u0..=u1 {
                if m.mask.get(u, v) {
                    blend(&mut img, u as u32, v as u32, m.colour, settings.alpha);
                }
            }
        }
        if settings.outline
            && let Some(crop) = Crop::around(&m.mask, 0.0)
        {
            let crop = crop.grown(1, m.mask.width(), m.mask.height());
            for (u, v) in crop.mask(&m.mask).boundary().pixels() {
                put(
                    &mut img,
                    (u + crop.u0) as i64,
                    (v + crop.v0) as i64,
                    m.colour,
                );
            }
        }
    }
    // Numbers last so that no tint covers them.
    for m in marks {
        label_box(
            &mut img,
            m.anchor.0 as f64,
            m.anchor.1 as f64,
            &m.number.to_string(),
            m.colour,
            settings.scale,
        );
    }
    Ok(img)
}

/// A crop of the full image: its top-left corner and size, in full-image pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Crop {
    /// Column of the crop's left edge in the full image.
    pub u0: usize,
    /// Row of the crop's top edge in the full image.
    pub v0: usize,
    /// Crop width.
    pub width: usize,
    /// Crop height.
    pub height: usize,
}

impl Crop {
    /// The bounding box of `mask` grown by `margin` times its size on every side (0.1 in the
    /// reference), clamped to the image; `None` for an empty mask.
    pub fn around(mask: &Mask, margin: f64) -> Option<Crop> {
        let (u0, v0, u1, v1) = mask.bounding_box()?;
        let m = if margin.is_finite() {
            margin.max(0.0)
        } else {
            0.0
        };
        let du = ((u1 - u0 + 1) as f64 * m).round() as usize;
        let dv = ((v1 - v0 + 1) as f64 * m).round() as usize;
        let (a, b) = (u0.saturating_sub(du), v0.saturating_sub(dv));
        let c = (u1 + du).min(mask.width() - 1);
        let d = (v1 + dv).min(mask.height() - 1);
        Some(Crop {
            u0: a,
            v0: b,
            width: c - a + 1,
            height: d - b + 1,
        })
    }

    /// The crop grown by `pixels` on every side, clamped to an image of `width x height`.
    pub fn grown(&self, pixels: usize, width: usize, height: usize) -> Crop {
        let (u0, v0) = (
            self.u0.saturating_sub(pixels),
            self.v0.saturating_sub(pixels),
        );
        let u1 = (self.u0 + self.width + pixels).min(width);
        let v1 = (self.v0 + self.height + pixels).min(height);
        Crop {
            u0,
            v0,
            width: u1.saturating_sub(u0),
            height: v1.saturating_sub(v0),
        }
    }

    /// The crop of an organised cloud (it must contain the crop).
    pub fn cloud(
        &self,
        cloud: &copa_geom::cloud::OrganizedCloud,
    ) -> copa_geom::cloud::OrganizedCloud {
        let w = cloud.width();
        let mut pts = Vec::with_capacity(self.width * self.height);
        for v in self.v0..self.v0 + self.height {
            pts.extend_from_slice(&cloud.points()[v * w + self.u0..v * w + self.u0 + self.width]);
        }
        copa_geom::cloud::OrganizedCloud::from_points(self.width, self.height, pts)
            .expect("the crop's point count matches its size")
    }

    /// A crop pixel in full-image coordinates.
    pub fn to_full(&self, p: Point2<f64>) -> Point2<f64> {
        Point2::new(p.x + self.u0 as f64, p.y + self.v0 as f64)
    }

    /// A full-image pixel in crop coordinates (may lie outside the crop).
    pub fn from_full(&self, p: Point2<f64>) -> Point2<f64> {
        Point2::new(p.x - self.u0 as f64, p.y - self.v0 as f64)
    }

    /// The crop of an image (it must contain the crop).
    pub fn image(&self, img: &image::RgbImage) -> image::RgbImage {
        image::imageops::crop_imm(
            img,
            self.u0 as u32,
            self.v0 as u32,
            self.width as u32,
            self.height as u32,
        )
        .to_image()
    }

    /// The crop of a mask (pixels outside the mask's image are unset).
    pub fn mask(&self, mask: &Mask) -> Mask {
        Mask::from_fn(self.width, self.height, |u, v| {
            mask.get_signed((u + self.u0) as i64, (v + self.v0) as i64)
        })
    }

    /// A crop-sized mask placed back into a full image of `width x height`.
    pub fn uncrop(&self, mask: &Mask, width: usize, height: usize) -> Mask {
        Mask::from_fn(width, height, |u, v| {
            u >= self.u0
                && v >= self.v0
                && mask.get_signed((u - self.u0) as i64, (v - self.v0) as i64)
        })
    }
}

/// Draws a line of the given thickness (pixels).
pub fn draw_line(
    img: &mut image::RgbImage,
    a: Point2<f64>,
    b: Point2<f64>,
    colour: [u8; 3],
    thickness: u32,
) {
    let len = (b - a).norm();
    if !len.is_finite() {
        return;
    }
    let steps = (len.ceil() as usize).clamp(1, 20_000);
    let r = i64::from(thickness / 2);
    for k in 0..=steps {
        let p = a + (b - a) * (k as f64 / steps as f64);
        let (x, y) = (p.x.round() as i64, p.y.round() as i64);
        for dy in -r..=r {
            for dx in -r..=r {
                put(img, x + dx, y + dy, colour);
            }
        }
    }
}

/// Draws an arrow from `tail` to `tip` with a head of about a fifth of its length.
pub fn draw_arrow(
    img: &mut image::RgbImage,
    tail: Point2<f64>,
    tip: Point2<f64>,
    colour: [u8; 3],
    thickness: u32,
) {
    draw_line(img, tail, tip, colour, thickness);
    let d = tail - tip;
    let len = d.norm();
    if !(len.is_finite() && len > 1e-9) {
        return;
    }
    let head = (len * 0.2).clamp(6.0, 25.0);
    let d = d / len * head;
    for angle in [0.45f64, -0.45] {
        let (s, c) = angle.sin_cos();
        let side = nalgebra::Vector2::new(c * d.x - s * d.y, s * d.x + c * d.y);
        draw_line(img, tip, tip + side, colour, thickness);
    }
}

/// Draws a filled disc.
pub fn draw_disc(img: &mut image::RgbImage, centre: Point2<f64>, radius: f64, colour: [u8; 3]) {
    if !(centre.x.is_finite() && centre.y.is_finite()) {
        return;
    }
    let r = if radius.is_finite() {
        radius.clamp(0.0, 100.0)
    } else {
        0.0
    };
    let ri = r.ceil() as i64;
    let (cx, cy) = (centre.x.round() as i64, centre.y.round() as i64);
    for dy in -ri..=ri {
        for dx in -ri..=ri {
            if ((dx * dx + dy * dy) as f64) <= r * r {
                put(img, cx + dx, cy + dy, colour);
            }
        }
    }
}

/// Length of the drawn surface normals, metres.
pub const NORMAL_ARROW_LENGTH: f64 = 0.06;

/// Draws part elements for the constraint stage: a vector as an arrow from its tail to its tip, a
/// surface as a dot at its centre with an arrow along its normal ([`NORMAL_ARROW_LENGTH`] long in
/// the world), each labelled with its id. `world_from_camera` is the pose of the camera that took
/// `rgb`; elements behind the camera are skipped.
pub fn draw_part_elements(
    rgb: &image::RgbImage,
    elements: &[(String, PartElement)],
    camera: &PinholeCamera,
    world_from_camera: &Isometry3<f64>,
) -> image::RgbImage {
    let mut img = rgb.clone();
    let camera_from_world = world_from_camera.inverse();
    let project = |p: &nalgebra::Point3<f64>| camera.project(&(camera_from_world * p));
    let thick = auto_scale(&img, 0).max(2);
    for (k, (id, element)) in elements.iter().enumerate() {
        let colour = mark_colour(k);
        match element {
            PartElement::Vector { tail, tip, .. } => {
                let (Some(a), Some(b)) = (project(tail), project(tip)) else {
                    continue;
                };
                draw_arrow(&mut img, a, b, colour, thick);
                label_box(&mut img, b.x + 12.0, b.y - 12.0, id, colour, 0);
            }
            PartElement::Surface { centre, normal, .. } => {
                let Some(c) = project(centre) else { continue };
                let end = centre + normal.into_inner() * NORMAL_ARROW_LENGTH;
                draw_disc(&mut img, c, f64::from(thick) * 2.5, colour);
                if let Some(e) = project(&end) {
                    draw_arrow(&mut img, c, e, colour, thick);
                }
                label_box(&mut img, c.x + 14.0, c.y + 14.0, id, colour, 0);
            }
        }
    }
    img
}
