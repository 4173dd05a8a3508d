//! Reading colour images, depth images (16-bit PNG or `.npy`) and binary masks.

use std::path::Path;

use copa_geom::mask::Mask;

use crate::CaptureError;

/// An 8-bit RGB image, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct RgbImage {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `width * height * 3` bytes, R G B per pixel.
    pub data: Vec<u8>,
}

fn image_error(path: &Path, e: impl std::fmt::Display) -> CaptureError {
    CaptureError::Image {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

fn decode_image(path: &Path, bytes: &[u8]) -> Result<image::DynamicImage, CaptureError> {
    image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|source| CaptureError::Io {
            path: path.to_path_buf(),
            source,
        })?
        .decode()
        .map_err(|e| image_error(path, e))
}

fn read_bytes(path: &Path) -> Result<Vec<u8>, CaptureError> {
    std::fs::read(path).map_err(|source| CaptureError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Reads a colour image (PNG or JPEG; grey and alpha are converted to RGB).
pub fn read_rgb(path: &Path) -> Result<RgbImage, CaptureError> {
    let img = decode_image(path, &read_bytes(path)?)?.to_rgb8();
    Ok(RgbImage {
        width: img.width() as usize,
        height: img.height() as usize,
        data: img.into_raw(),
    })
}

/// A depth image: width, height and row-major `f32` metres with NaN for no reading.
pub type DepthImage = (usize, usize, Vec<f32>);

/// Reads a depth image as `f32` metres with NaN for no reading.
///
/// - `.npy`: float32 or float64 metres, or uint16 multiplied by `scale`; shape `(H, W)` or `(H, W, 1)`;
///   0, negative and non-finite values mean no reading.
/// - `.png` (or any other image): 16-bit single channel, multiplied by `scale` (0.001 for millimetres);
///   0 means no reading.
pub fn read_depth(path: &Path, scale: f64) -> Result<DepthImage, CaptureError> {
    let bytes = read_bytes(path)?;
    if path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("npy"))
    {
        decode_depth_npy(path, &bytes, scale)
    } else {
        decode_depth_image(path, &bytes, scale)
    }
}

fn no_reading_to_nan(raw: impl Iterator<Item = f32>) -> Vec<f32> {
    raw.map(|d| {
        if d.is_finite() && d > 0.0 {
            d
        } else {
            f32::NAN
        }
    })
    .collect()
}

/// Decodes a 16-bit single-channel depth image (PNG, TIFF...) held in memory; `path` names it in errors.
pub fn decode_depth_image(
    path: &Path,
    bytes: &[u8],
    scale: f64,
) -> Result<DepthImage, CaptureError> {
    let img = match decode_image(path, bytes)? {
        image::DynamicImage::ImageLuma16(img) => img,
        other => {
            return Err(image_error(
                path,
                format!(
                    "depth images must be 16-bit single-channel, this one is {:?}",
                    other.color()
                ),
            ));
        }
    };
    let (w, h) = (img.width() as usize, img.height() as usize);
    let depth = no_reading_to_nan(
        img.into_raw()
            .into_iter()
            .map(|d| (f64::from(d) * scale) as f32),
    );
    Ok((w, h, depth))
}

/// Decodes a `.npy` depth array held in memory; `path` names it in errors.
pub fn decode_depth_npy(path: &Path, bytes: &[u8], scale: f64) -> Result<DepthImage, CaptureError> {
    let npy_error = |message: String| CaptureError::Npy {
        path: path.to_path_buf(),
        message,
    };
    // Check the header length against the file before the npy reader allocates it (a corrupt length
    // would otherwise ask for gigabytes).
    let header_end = match bytes {
        [0x93, b'N', b'U', b'M', b'P', b'Y', 1, _, l0, l1, ..] => {
            10 + u16::from_le_bytes([*l0, *l1]) as usize
        }
        [
            0x93,
            b'N',
            b'U',
            b'M',
            b'P',
            b'Y',
            2 | 3,
            _,
            l0,
            l1,
            l2,
            l3,
            ..,
        ] => 12usize.saturating_add(u32::from_le_bytes([*l0, *l1, *l2, *l3]) as usize),
        _ => {
            return Err(npy_error(
                "not a .npy file (no NUMPY magic or unknown version)".into(),
            ));
        }
    };
    if header_end > bytes.len() {
        return Err(npy_error(format!(
            "truncated: the header claims {header_end} bytes, the file has {}",
            bytes.len()
        )));
    }
    // Depth arrays have a flat header: one dict, one shape tuple, no lists. Rejecting anything else up
    // front keeps nested brackets (structured dtypes) away from the header parser, whose backtracking
    // is exponential in the nesting depth.
    let header_start = if bytes[6] == 1 { 10 } else { 12 };
    let header = &bytes[header_start..header_end];
    let count_of = |c: u8| header.iter().filter(|&&b| b == c).count();
    if count_of(b'[') > 0 || count_of(b'{') != 1 || count_of(b'(') > 1 {
        return Err(npy_error(
            "unsupported header: depth must be a plain (H, W) or (H, W, 1) array, not a structured dtype".into(),
        ));
    }
    let npy = npyz::NpyFile::new(bytes).map_err(|e| npy_error(format!("not a .npy file: {e}")))?;
    let shape: Vec<u64> = npy.shape().to_vec();
    let (h, w) = match shape.as_slice() {
        [h, w] | [h, w, 1] => (*h, *w),
        other => {
            return Err(npy_error(format!(
                "expected shape (H, W) or (H, W, 1), got {other:?}"
            )));
        }
    };
    let count = h
        .checked_mul(w)
        .filter(|&n| n <= 1 << 28)
        .ok_or_else(|| npy_error(format!("shape ({h}, {w}) is too large for a depth image")))?
        as usize;
    let available = bytes.len() as u64;
    if npy.order() != npyz::Order::C {
        return Err(npy_error(
            "Fortran-ordered arrays are not supported; save with C order".into(),
        ));
    }
    let dtype = npy.dtype().descr();
    let item = match dtype.as_str() {
        "'<f4'" => 4,
        "'<f8'" => 8,
        "'<u2'" => 2,
        other => {
            return Err(npy_error(format!(
                "unsupported dtype {other}: depth must be float32 / float64 metres or uint16"
            )));
        }
    };
    if (count as u64) * item > available {
        return Err(npy_error(format!(
            "shape ({h}, {w}) needs {} bytes of data, the file has {available}",
            count as u64 * item
        )));
    }
    let values: Vec<f32> = match item {
        4 => npy
            .into_vec::<f32>()
            .map_err(|e| npy_error(e.to_string()))?,
        8 => npy
            .into_vec::<f64>()
            .map_err(|e| npy_error(e.to_string()))?
            .into_iter()
            .map(|d| d as f32)
            .collect(),
        _ => npy
            .into_vec::<u16>()
            .map_err(|e| npy_error(e.to_string()))?
            .into_iter()
            .map(|d| (f64::from(d) * scale) as f32)
            .collect(),
    };
    if values.len() != count {
        return Err(npy_error(format!(
            "shape says {count} values, file holds {}",
            values.len()
        )));
    }
    Ok((
        w as usize,
        h as usize,
        no_reading_to_nan(values.into_iter()),
    ))
}

/// Reads a mask image: every non-zero pixel (any channel) is set.
pub fn read_mask(path: &Path) -> Result<Mask, CaptureError> {
    decode_mask(path, &read_bytes(path)?)
}

/// Decodes a mask image held in memory; `path` names it in errors.
pub fn decode_mask(path: &Path, bytes: &[u8]) -> Result<Mask, CaptureError> {
    let img = decode_image(path, bytes)?.to_luma8();
    let (w, h) = (img.width() as usize, img.height() as usize);
    let data = img.into_raw().into_iter().map(|p| p != 0).collect();
    Ok(Mask::from_vec(w, h, data)?)
}

/// Reads a label image (8- or 16-bit single channel): one mask per distinct non-zero label, sorted by
/// label.
pub fn read_label_masks(path: &Path) -> Result<Vec<(u16, Mask)>, CaptureError> {
    let img = decode_image(path, &read_bytes(path)?)?;
    if img.color().channel_count() != 1 {
        return Err(image_error(
            path,
            "a label image must have a single channel",
        ));
    }
    let img = img.to_luma16();
    let (w, h) = (img.width() as usize, img.height() as usize);
    let raw = img.into_raw();
    let mut labels: Vec<u16> = raw.iter().copied().filter(|&l| l != 0).collect();
    labels.sort_unstable();
    labels.dedup();
    labels
        .into_iter()
        .map(|l| {
            Ok((
                l,
                Mask::from_vec(w, h, raw.iter().map(|&p| p == l).collect())?,
            ))
        })
        .collect()
}
