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

fn open_image(path: &Path) -> Result<image::DynamicImage, CaptureError> {
    let reader = image::ImageReader::open(path)
        .map_err(|source| CaptureError::Io {
            path: path.to_path_buf(),
            source,
        })?
        .with_guessed_format()
        .map_err(|source| CaptureError::Io {
            path: path.to_path_buf(),
            source,
        })?;
    reader.decode().map_err(|e| image_error(path, e))
}

/// Reads a colour image (PNG or JPEG; grey and alpha are converted to RGB).
pub fn read_rgb(path: &Path) -> Result<RgbImage, CaptureError> {
    let img = open_image(path)?.to_rgb8();
    Ok(RgbImage {
        width: img.width() as usize,
        height: img.height() as usize,
        data: img.into_raw(),
    })
}

/// Reads a depth image as `f32` metres with NaN for no reading.
///
/// - `.npy`: float32 or float64 metres, or uint16 multiplied by `scale`; shape `(H, W)` or `(H, W, 1)`;
///   0, negative and non-finite values mean no reading.
/// - `.png` (or any other image): 16-bit (or 8-bit) single channel, multiplied by `scale` (0.001 for
///   millimetres); 0 means no reading.
pub fn read_depth(path: &Path, scale: f64) -> Result<(usize, usize, Vec<f32>), CaptureError> {
    let is_npy = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("npy"));
    let (w, h, raw) = if is_npy {
        read_npy(path, scale)?
    } else {
        let img = match open_image(path)? {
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
        (
            w,
            h,
            img.into_raw()
                .into_iter()
                .map(|d| (f64::from(d) * scale) as f32)
                .collect(),
        )
    };
    let depth = raw
        .into_iter()
        .map(|d| {
            if d.is_finite() && d > 0.0 {
                d
            } else {
                f32::NAN
            }
        })
        .collect();
    Ok((w, h, depth))
}

fn read_npy(path: &Path, scale: f64) -> Result<(usize, usize, Vec<f32>), CaptureError> {
    let npy_error = |message: String| CaptureError::Npy {
        path: path.to_path_buf(),
        message,
    };
    let bytes = std::fs::read(path).map_err(|source| CaptureError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let npy =
        npyz::NpyFile::new(&bytes[..]).map_err(|e| npy_error(format!("not a .npy file: {e}")))?;
    let shape: Vec<u64> = npy.shape().to_vec();
    let (h, w) = match shape.as_slice() {
        [h, w] | [h, w, 1] => (*h as usize, *w as usize),
        other => {
            return Err(npy_error(format!(
                "expected shape (H, W) or (H, W, 1), got {other:?}"
            )));
        }
    };
    if npy.order() != npyz::Order::C {
        return Err(npy_error(
            "Fortran-ordered arrays are not supported; save with C order".into(),
        ));
    }
    let dtype = npy.dtype().descr();
    let values: Vec<f32> = match dtype.as_str() {
        "'<f4'" | "'|f4'" => npy
            .into_vec::<f32>()
            .map_err(|e| npy_error(e.to_string()))?,
        "'<f8'" => npy
            .into_vec::<f64>()
            .map_err(|e| npy_error(e.to_string()))?
            .into_iter()
            .map(|d| d as f32)
            .collect(),
        "'<u2'" => npy
            .into_vec::<u16>()
            .map_err(|e| npy_error(e.to_string()))?
            .into_iter()
            .map(|d| (f64::from(d) * scale) as f32)
            .collect(),
        other => {
            return Err(npy_error(format!(
                "unsupported dtype {other}: depth must be float32 / float64 metres or uint16"
            )));
        }
    };
    if values.len() != w * h {
        return Err(npy_error(format!(
            "shape says {} values, file holds {}",
            w * h,
            values.len()
        )));
    }
    Ok((w, h, values))
}

/// Reads a mask image: every non-zero pixel (any channel) is set.
pub fn read_mask(path: &Path) -> Result<Mask, CaptureError> {
    let img = open_image(path)?.to_luma8();
    let (w, h) = (img.width() as usize, img.height() as usize);
    let data = img.into_raw().into_iter().map(|p| p != 0).collect();
    Ok(Mask::from_vec(w, h, data)?)
}

/// Reads a label image (8- or 16-bit single channel): one mask per distinct non-zero label, sorted by
/// label.
pub fn read_label_masks(path: &Path) -> Result<Vec<(u16, Mask)>, CaptureError> {
    let img = open_image(path)?;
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
