//! Image messages to copa's pixels: [`RgbImage`] colour and `f32` metre depth (NaN = no reading).

use crate::images::RgbImage;
use crate::messages::{CompressedImageMsg, ImageMsg};

/// The largest image copa accepts, in pixels.
pub const MAX_PIXELS: usize = 1 << 28;

/// Whether a raw-image encoding is a depth encoding (`16UC1`, `mono16`, `32FC1`).
pub fn is_depth_encoding(encoding: &str) -> bool {
    matches!(
        encoding.to_ascii_lowercase().as_str(),
        "16uc1" | "mono16" | "32fc1"
    )
}

/// Whether a compressed image holds depth (ROS's `compressedDepth` transport, or a 16-bit format).
pub fn is_depth_format(format: &str) -> bool {
    let f = format.to_ascii_lowercase();
    f.contains("compresseddepth") || f.starts_with("16uc1") || f.starts_with("32fc1")
}

fn rows(m: &ImageMsg, bytes_per_pixel: usize) -> Result<Vec<&[u8]>, String> {
    let (w, h) = (m.width as usize, m.height as usize);
    let pixels = w
        .checked_mul(h)
        .filter(|&n| n <= MAX_PIXELS)
        .ok_or_else(|| format!("{w}x{h} is too large"))?;
    if pixels == 0 {
        return Err(format!("image is empty ({w}x{h})"));
    }
    let row = w * bytes_per_pixel;
    let step = m.step as usize;
    if step < row {
        return Err(format!(
            "step {step} is shorter than a row of {w} {} pixels ({row} bytes)",
            m.encoding
        ));
    }
    let need = step
        .checked_mul(h - 1)
        .and_then(|n| n.checked_add(row))
        .ok_or_else(|| "step * height overflows".to_string())?;
    if m.data.len() < need {
        return Err(format!(
            "{w}x{h} {} with step {step} needs {need} bytes, the message has {}",
            m.encoding,
            m.data.len()
        ));
    }
    Ok((0..h).map(|v| &m.data[v * step..v * step + row]).collect())
}

/// Converts a raw colour image (`rgb8`, `bgr8`, `rgba8`, `bgra8`, `mono8`/`8UC1`, `8UC3` as RGB).
pub fn image_to_rgb(m: &ImageMsg) -> Result<RgbImage, String> {
    let enc = m.encoding.to_ascii_lowercase();
    let (bpp, order): (usize, [usize; 3]) = match enc.as_str() {
        "rgb8" | "8uc3" => (3, [0, 1, 2]),
        "bgr8" => (3, [2, 1, 0]),
        "rgba8" | "8uc4" => (4, [0, 1, 2]),
        "bgra8" => (4, [2, 1, 0]),
        "mono8" | "8uc1" => (1, [0, 0, 0]),
        other => {
            return Err(format!(
                "colour encoding `{other}` is not supported (expected rgb8, bgr8, rgba8, bgra8 or mono8)"
            ));
        }
    };
    // Sizes are checked against the message before anything is allocated.
    let rows = rows(m, bpp)?;
    let mut data = Vec::with_capacity(m.width as usize * m.height as usize * 3);
    for row in rows {
        for px in row.chunks_exact(bpp) {
            data.extend(order.iter().map(|&i| px[i]));
        }
    }
    Ok(RgbImage {
        width: m.width as usize,
        height: m.height as usize,
        data,
    })
}

fn valid(d: f32) -> f32 {
    if d.is_finite() && d > 0.0 {
        d
    } else {
        f32::NAN
    }
}

/// Converts a raw depth image: `16UC1`/`mono16` times `scale` metres per unit (0 = no reading),
/// `32FC1` metres (0, negative and non-finite = no reading).
pub fn image_to_depth(m: &ImageMsg, scale: f64) -> Result<Vec<f32>, String> {
    let enc = m.encoding.to_ascii_lowercase();
    let big = m.is_bigendian;
    let bpp = match enc.as_str() {
        "16uc1" | "mono16" => 2,
        "32fc1" => 4,
        other => {
            return Err(format!(
                "depth encoding `{other}` is not supported (expected 16UC1 millimetres or 32FC1 metres)"
            ));
        }
    };
    // Sizes are checked against the message before anything is allocated.
    let rows = rows(m, bpp)?;
    let mut out = Vec::with_capacity(m.width as usize * m.height as usize);
    match bpp {
        2 => {
            for row in rows {
                out.extend(row.chunks_exact(2).map(|b| {
                    let raw = if big {
                        u16::from_be_bytes([b[0], b[1]])
                    } else {
                        u16::from_le_bytes([b[0], b[1]])
                    };
                    valid((f64::from(raw) * scale) as f32)
                }));
            }
        }
        _ => {
            for row in rows {
                out.extend(row.chunks_exact(4).map(|b| {
                    let a = [b[0], b[1], b[2], b[3]];
                    valid(if big {
                        f32::from_be_bytes(a)
                    } else {
                        f32::from_le_bytes(a)
                    })
                }));
            }
        }
    }
    Ok(out)
}

fn decode(bytes: &[u8]) -> Result<image::DynamicImage, String> {
    let mut reader = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| e.to_string())?;
    let mut limits = image::Limits::default();
    limits.max_alloc = Some(2 << 30);
    reader.limits(limits);
    let img = reader.decode().map_err(|e| e.to_string())?;
    if (img.width() as usize) * (img.height() as usize) > MAX_PIXELS {
        return Err(format!("{}x{} is too large", img.width(), img.height()));
    }
    Ok(img)
}

/// Decodes a compressed colour image (JPEG or PNG).
pub fn compressed_to_rgb(m: &CompressedImageMsg) -> Result<RgbImage, String> {
    let img = decode(&m.data)
        .map_err(|e| {
            format!(
                "cannot decode `{}` image (copa reads JPEG and PNG): {e}",
                m.format
            )
        })?
        .to_rgb8();
    Ok(RgbImage {
        width: img.width() as usize,
        height: img.height() as usize,
        data: img.into_raw(),
    })
}

/// Decodes a compressed depth image: a 16-bit PNG (times `scale` metres per unit), after the 12-byte
/// header of ROS's `compressedDepth` transport when there is one. Returns width, height, metres.
pub fn compressed_to_depth(
    m: &CompressedImageMsg,
    scale: f64,
) -> Result<(usize, usize, Vec<f32>), String> {
    const PNG: &[u8] = b"\x89PNG";
    let start = if m.data.starts_with(PNG) {
        0
    } else if m.data.len() > 12 && m.data[12..].starts_with(PNG) {
        12
    } else {
        return Err(format!(
            "compressed depth `{}` is not a 16-bit PNG (only PNG compressed depth is supported)",
            m.format
        ));
    };
    match decode(&m.data[start..])? {
        image::DynamicImage::ImageLuma16(img) => {
            let (w, h) = (img.width() as usize, img.height() as usize);
            let d = img
                .into_raw()
                .into_iter()
                .map(|v| valid((f64::from(v) * scale) as f32))
                .collect();
            Ok((w, h, d))
        }
        other => Err(format!(
            "compressed depth must be a 16-bit single-channel PNG, this is {:?}",
            other.color()
        )),
    }
}
