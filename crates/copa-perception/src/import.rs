//! Imported masks: label images, folders of binary masks, and COCO run-length encodings (the JSON
//! that SAM's automatic mask generator writes with `--convert-to-rle`).
//!
//! COCO RLE stores a mask column by column (Fortran order) as alternating run lengths of unset and
//! set pixels, starting with unset. `counts` is either a list of integers or the compressed string
//! form: 6-bit groups offset by 48 (`'0'`), 5 payload bits each, least significant first, bit 5 set
//! while more groups follow, sign taken from bit 4 of the last group; from the third count on, each
//! value is stored as the difference to the count two places before.

use std::path::{Path, PathBuf};

use copa_geom::mask::Mask;
use serde_json::Value;

use crate::PerceptionError;
use crate::segment::{SceneInput, Segment, Segmenter};

/// Largest mask accepted from a file (pixels), against absurd sizes in malformed input.
pub const MAX_PIXELS: usize = 1 << 26;

/// Decodes a label image held in memory: one segment per distinct non-zero value of an 8- or 16-bit
/// single-channel image, or per distinct non-black colour of an RGB(A) image, named `label_N`
/// (grey value, or `0xRRGGBB` for colour images), sorted by label.
pub fn decode_label_image(path: &Path, bytes: &[u8]) -> Result<Vec<Segment>, PerceptionError> {
    let img = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|source| PerceptionError::Io {
            path: path.to_path_buf(),
            source,
        })?;
    let img = img.decode().map_err(|e| PerceptionError::Image {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let (w, h) = (img.width() as usize, img.height() as usize);
    if w.saturating_mul(h) > MAX_PIXELS {
        return Err(PerceptionError::Image {
            path: path.to_path_buf(),
            message: format!("{w}x{h} is larger than {MAX_PIXELS} pixels"),
        });
    }
    let values: Vec<u32> = if img.color().channel_count() <= 2 {
        if img.color().bytes_per_pixel() / img.color().channel_count() > 1 {
            img.to_luma16()
                .into_raw()
                .into_iter()
                .map(u32::from)
                .collect()
        } else {
            img.to_luma8()
                .into_raw()
                .into_iter()
                .map(u32::from)
                .collect()
        }
    } else {
        img.to_rgb8()
            .pixels()
            .map(|p| (u32::from(p[0]) << 16) | (u32::from(p[1]) << 8) | u32::from(p[2]))
            .collect()
    };
    let colour = img.color().channel_count() > 2;
    let mut labels: Vec<u32> = values.iter().copied().filter(|&l| l != 0).collect();
    labels.sort_unstable();
    labels.dedup();
    const MAX_LABELS: usize = 4096;
    if labels.len() > MAX_LABELS {
        return Err(PerceptionError::Image {
            path: path.to_path_buf(),
            message: format!(
                "{} distinct labels (at most {MAX_LABELS}); is this a photo rather than a label image?",
                labels.len()
            ),
        });
    }
    labels
        .into_iter()
        .map(|l| {
            let mask = Mask::from_vec(w, h, values.iter().map(|&p| p == l).collect())?;
            let name = if colour {
                format!("label_0x{l:06x}")
            } else {
                format!("label_{l}")
            };
            Ok(Segment::new(name, mask))
        })
        .collect()
}

/// Reads a label image file; see [`decode_label_image`].
pub fn read_label_image(path: &Path) -> Result<Vec<Segment>, PerceptionError> {
    decode_label_image(path, &read(path)?)
}

fn read(path: &Path) -> Result<Vec<u8>, PerceptionError> {
    std::fs::read(path).map_err(|source| PerceptionError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Reads every `.png` of a folder as a binary mask (non-zero = set), sorted by file name; each
/// segment is named by its file stem. All masks must have the same size.
pub fn read_mask_folder(dir: &Path) -> Result<Vec<Segment>, PerceptionError> {
    let entries = std::fs::read_dir(dir).map_err(|source| PerceptionError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut paths: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("png")))
        .collect();
    paths.sort();
    let mut out: Vec<Segment> = Vec::with_capacity(paths.len());
    for p in paths {
        let mask = copa_capture::images::read_mask(&p)?;
        if let Some(first) = out.first()
            && !first.mask.same_size(&mask)
        {
            return Err(PerceptionError::Size {
                what: format!("mask {}", p.display()),
                expected: format!("{}x{}", first.mask.width(), first.mask.height()),
                got: format!("{}x{}", mask.width(), mask.height()),
            });
        }
        let name = p
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        out.push(Segment::new(name, mask));
    }
    Ok(out)
}

/// Decodes the compressed COCO string form of `counts`.
pub fn decode_rle_string(s: &str) -> Result<Vec<i64>, String> {
    let bytes = s.as_bytes();
    let mut counts: Vec<i64> = Vec::new();
    let mut p = 0;
    while p < bytes.len() {
        let mut x: i64 = 0;
        let mut k = 0u32;
        loop {
            let Some(&byte) = bytes.get(p) else {
                return Err(format!("counts string ends inside a value at byte {p}"));
            };
            if !(48..48 + 64).contains(&byte) {
                return Err(format!("byte {p} ({byte:#04x}) is not an RLE character"));
            }
            if k >= 12 {
                return Err(format!("value at byte {p} is too long"));
            }
            let c = i64::from(byte - 48);
            x |= (c & 0x1f) << (5 * k);
            p += 1;
            k += 1;
            if c & 0x20 == 0 {
                if c & 0x10 != 0 {
                    x |= -1i64 << (5 * k);
                }
                break;
            }
        }
        let m = counts.len();
        if m > 2 {
            x = x
                .checked_add(counts[m - 2])
                .ok_or_else(|| format!("count {m} overflows"))?;
        }
        counts.push(x);
    }
    Ok(counts)
}

/// Encodes run lengths in the compressed COCO string form (the inverse of [`decode_rle_string`]).
pub fn encode_rle_string(counts: &[i64]) -> String {
    let mut out = String::new();
    for (i, &c) in counts.iter().enumerate() {
        let mut x = if i > 2 { c - counts[i - 2] } else { c };
        loop {
            let mut byte = x & 0x1f;
            x >>= 5;
            let more = if byte & 0x10 != 0 { x != -1 } else { x != 0 };
            if more {
                byte |= 0x20;
            }
            out.push(char::from((byte + 48) as u8));
            if !more {
                break;
            }
        }
    }
    out
}

/// Run lengths (column-major, starting with unset) of a mask.
pub fn mask_to_counts(mask: &Mask) -> Vec<i64> {
    let (w, h) = (mask.width(), mask.height());
    let mut counts = Vec::new();
    let mut current = false;
    let mut run = 0i64;
    for u in 0..w {
        for v in 0..h {
            if mask.get(u, v) != current {
                counts.push(run);
                run = 0;
                current = !current;
            }
            run += 1;
        }
    }
    counts.push(run);
    counts
}

/// A mask of `width x height` from column-major run lengths.
pub fn counts_to_mask(width: usize, height: usize, counts: &[i64]) -> Result<Mask, String> {
    let n = width
        .checked_mul(height)
        .filter(|&n| n <= MAX_PIXELS)
        .ok_or_else(|| format!("size {height}x{width} is larger than {MAX_PIXELS} pixels"))?;
    let mut data = vec![false; n];
    let mut pos: usize = 0;
    for (k, &c) in counts.iter().enumerate() {
        let run = usize::try_from(c).map_err(|_| format!("count {k} is negative ({c})"))?;
        let end = pos
            .checked_add(run)
            .filter(|&e| e <= n)
            .ok_or_else(|| format!("counts cover more than the {n} pixels of the mask"))?;
        if k % 2 == 1 {
            for i in pos..end {
                // Column-major index i -> (u, v).
                data[(i % height) * width + i / height] = true;
            }
        }
        pos = end;
    }
    if pos != n {
        return Err(format!("counts cover {pos} of the {n} pixels of the mask"));
    }
    Mask::from_vec(width, height, data).map_err(|e| e.to_string())
}

fn rle_of(value: &Value) -> Option<&Value> {
    match value.get("segmentation") {
        Some(s) => Some(s),
        None => value.get("counts").map(|_| value),
    }
}

/// Decodes COCO RLE JSON held in memory: a list of annotations (SAM's output, COCO results), an
/// object with an `annotations` list (a COCO file), or one bare RLE `{"size": [h, w], "counts": ..}`.
/// Each annotation's `segmentation` is an RLE with string or integer counts; polygons are refused.
/// Segments are named by the annotation's `id` if any, else `mask_K` (K = index in the file).
pub fn decode_coco_rle(path: &Path, text: &str) -> Result<Vec<Segment>, PerceptionError> {
    let root: Value = serde_json::from_str(text).map_err(|e| PerceptionError::Json {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let items: Vec<&Value> = match &root {
        Value::Array(a) => a.iter().collect(),
        Value::Object(o) => match o.get("annotations") {
            Some(Value::Array(a)) => a.iter().collect(),
            Some(_) => {
                return Err(PerceptionError::Json {
                    path: path.to_path_buf(),
                    message: "`annotations` must be a list".into(),
                });
            }
            None => vec![&root],
        },
        _ => {
            return Err(PerceptionError::Json {
                path: path.to_path_buf(),
                message: "expected a list of annotations or an RLE object".into(),
            });
        }
    };
    let rle_err = |index: usize, why: String| PerceptionError::Rle {
        path: path.to_path_buf(),
        index,
        why,
    };
    let mut out: Vec<Segment> = Vec::with_capacity(items.len());
    for (index, item) in items.into_iter().enumerate() {
        let rle = rle_of(item)
            .ok_or_else(|| rle_err(index, "no `segmentation` or `counts` field".into()))?;
        if rle.is_array() {
            return Err(rle_err(
                index,
                "polygon segmentations are not supported; export RLE".into(),
            ));
        }
        let size = rle
            .get("size")
            .and_then(Value::as_array)
            .filter(|s| s.len() == 2)
            .and_then(|s| Some((s[0].as_u64()?, s[1].as_u64()?)))
            .ok_or_else(|| rle_err(index, "`size` must be [height, width]".into()))?;
        let (height, width) = (
            usize::try_from(size.0).unwrap_or(usize::MAX),
            usize::try_from(size.1).unwrap_or(usize::MAX),
        );
        let counts = match rle.get("counts") {
            Some(Value::String(s)) => decode_rle_string(s).map_err(|why| rle_err(index, why))?,
            Some(Value::Array(a)) => a
                .iter()
                .enumerate()
                .map(|(k, c)| {
                    c.as_i64()
                        .ok_or_else(|| rle_err(index, format!("count {k} is not an integer")))
                })
                .collect::<Result<_, _>>()?,
            _ => return Err(rle_err(index, "`counts` must be a string or a list".into())),
        };
        let mask = counts_to_mask(width, height, &counts).map_err(|why| rle_err(index, why))?;
        if let Some(first) = out.first()
            && !first.mask.same_size(&mask)
        {
            return Err(rle_err(
                index,
                format!(
                    "size {height}x{width} differs from the first mask's {}x{}",
                    first.mask.height(),
                    first.mask.width()
                ),
            ));
        }
        let name = match item.get("id") {
            Some(Value::Number(n)) => format!("mask_{n}"),
            Some(Value::String(s)) => s.clone(),
            _ => format!("mask_{index}"),
        };
        out.push(Segment::new(name, mask));
    }
    Ok(out)
}

/// Reads a COCO RLE JSON file; see [`decode_coco_rle`].
pub fn read_coco_rle(path: &Path) -> Result<Vec<Segment>, PerceptionError> {
    let bytes = read(path)?;
    let text = String::from_utf8(bytes).map_err(|e| PerceptionError::Json {
        path: path.to_path_buf(),
        message: format!("not UTF-8: {e}"),
    })?;
    decode_coco_rle(path, &text)
}

/// A [`Segmenter`] that returns masks computed elsewhere (SAM, SEEM, hand-drawn), restricted to the
/// input's region; segments left empty by the restriction are dropped.
#[derive(Debug, Clone, Default)]
pub struct ImportedMasks {
    /// The imported segments.
    pub segments: Vec<Segment>,
}

impl Segmenter for ImportedMasks {
    fn segment(&self, input: &SceneInput<'_>) -> Result<Vec<Segment>, PerceptionError> {
        input.validate()?;
        let (w, h) = (input.cloud.width(), input.cloud.height());
        let mut out = Vec::new();
        for s in &self.segments {
            if (s.mask.width(), s.mask.height()) != (w, h) {
                return Err(PerceptionError::Size {
                    what: format!("imported mask {}", s.name),
                    expected: format!("{w}x{h}"),
                    got: format!("{}x{}", s.mask.width(), s.mask.height()),
                });
            }
            let mask = match input.region {
                Some(r) => s.mask.and(r),
                None => s.mask.clone(),
            };
            if !mask.is_empty() {
                out.push(Segment::new(s.name.clone(), mask));
            }
        }
        out.sort_by_key(|s| std::cmp::Reverse(s.pixels));
        Ok(out)
    }
}
