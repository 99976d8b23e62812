//! Decoding RGB and depth files into plain buffers, with errors naming the file.

use std::path::Path;

use crate::error::{DataError, InvalidReason};
use crate::format::{DepthEncoding, Roi, SampleRecord};

/// An 8-bit RGB frame, row-major, interleaved.
#[derive(Debug, Clone, PartialEq)]
pub struct RgbFrame {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width × height × 3` bytes.
    pub data: Vec<u8>,
}

impl RgbFrame {
    /// A frame from `width × height × 3` interleaved bytes, checked: size within the limits,
    /// buffer length exact.
    pub fn new(width: u32, height: u32, data: Vec<u8>) -> Result<Self, InvalidReason> {
        let frame = Self {
            width,
            height,
            data,
        };
        frame.check()?;
        Ok(frame)
    }

    /// A frame from rows `stride` bytes apart (≥ `width × 3`; camera drivers pad rows).
    pub fn from_strided(
        width: u32,
        height: u32,
        stride: usize,
        data: &[u8],
    ) -> Result<Self, InvalidReason> {
        let rows = strided_rows(
            width as usize * 3,
            height as usize,
            stride,
            data.len(),
            "RGB",
        )?;
        Self::new(
            width,
            height,
            rows.flat_map(|r| &data[r]).copied().collect(),
        )
    }

    /// Checks that `data` holds exactly `width × height × 3` bytes.
    pub fn check(&self) -> Result<(), InvalidReason> {
        check_frame_size(self.width, self.height)?;
        check_len("RGB", self.data.len(), self.width, self.height, 3)
    }
}

impl DepthFrame {
    /// A frame from `width × height` distances in metres, checked: size within the limits,
    /// buffer length exact, every value finite and ≥ 0 (0 = no depth).
    pub fn new(width: u32, height: u32, data: Vec<f32>) -> Result<Self, InvalidReason> {
        let frame = Self {
            width,
            height,
            data,
        };
        frame.check()?;
        Ok(frame)
    }

    /// A frame from rows `stride` values apart (≥ `width`).
    pub fn from_strided(
        width: u32,
        height: u32,
        stride: usize,
        data: &[f32],
    ) -> Result<Self, InvalidReason> {
        let rows = strided_rows(width as usize, height as usize, stride, data.len(), "depth")?;
        Self::new(
            width,
            height,
            rows.flat_map(|r| &data[r]).copied().collect(),
        )
    }

    /// A frame from 16-bit values (e.g. a `16UC1` image in millimetres) times `scale` metres.
    pub fn from_u16(
        width: u32,
        height: u32,
        data: &[u16],
        scale: f32,
    ) -> Result<Self, InvalidReason> {
        check_depth_scale(scale)?;
        Self::new(
            width,
            height,
            data.iter().map(|v| *v as f32 * scale).collect(),
        )
    }

    /// Checks the size, the buffer length and that every value is finite and ≥ 0.
    pub fn check(&self) -> Result<(), InvalidReason> {
        check_frame_size(self.width, self.height)?;
        check_len("depth", self.data.len(), self.width, self.height, 1)?;
        check_finite_non_negative(&self.data)
    }

    /// Whether any pixel of `roi` has a depth (> 0); the part of `roi` outside the frame
    /// has none.
    pub fn has_depth_in(&self, roi: Roi) -> bool {
        let rows = roi.y..roi.y.saturating_add(roi.h).min(self.height);
        let cols = roi.x..roi.x.saturating_add(roi.w).min(self.width);
        rows.into_iter().any(|v| {
            cols.clone()
                .any(|u| self.data[(v * self.width + u) as usize] > 0.0)
        })
    }
}

/// Checks a depth scale (metres per stored unit): finite and positive.
pub fn check_depth_scale(scale: f32) -> Result<(), InvalidReason> {
    if scale.is_finite() && scale > 0.0 {
        Ok(())
    } else {
        Err(InvalidReason::Value(format!(
            "depth_scale {scale} must be finite and positive"
        )))
    }
}

/// Rejects NaN/∞ and negative distances (0 = no depth is fine).
fn check_finite_non_negative(depth: &[f32]) -> Result<(), InvalidReason> {
    let non_finite = depth.iter().filter(|v| !v.is_finite()).count();
    if non_finite > 0 {
        return Err(InvalidReason::NonFiniteDepth { count: non_finite });
    }
    let negative = depth.iter().filter(|v| **v < 0.0).count();
    if negative > 0 {
        return Err(InvalidReason::NegativeDepth { count: negative });
    }
    Ok(())
}

fn check_len(
    what: &str,
    len: usize,
    width: u32,
    height: u32,
    channels: usize,
) -> Result<(), InvalidReason> {
    let expected = width as usize * height as usize * channels;
    if len == expected {
        Ok(())
    } else {
        Err(InvalidReason::Value(format!(
            "{what} buffer has {len} values, expected {expected} for {width}x{height}x{channels}"
        )))
    }
}

/// The index ranges of `height` rows of `row` values, `stride` apart, in a buffer of `len`.
fn strided_rows(
    row: usize,
    height: usize,
    stride: usize,
    len: usize,
    what: &str,
) -> Result<impl Iterator<Item = std::ops::Range<usize>>, InvalidReason> {
    let needed = height
        .checked_sub(1)
        .map_or(Some(0), |h| h.checked_mul(stride)?.checked_add(row));
    if stride < row || needed.is_none_or(|n| n > len) {
        return Err(InvalidReason::Value(format!(
            "{what} buffer of {len} values cannot hold {height} rows of {row} values {stride} apart"
        )));
    }
    Ok((0..height).map(move |y| y * stride..y * stride + row))
}

/// A depth frame in metres, row-major; 0 = no depth.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthFrame {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width × height` distances (metres).
    pub data: Vec<f32>,
}

/// The largest frame side accepted (pixels): above any RGB-D sensor. Checked from the
/// image header, before decoding.
pub const MAX_FRAME_SIDE: u32 = 8192;
/// The largest frame accepted (pixels, 4096 × 4096). Preprocessing holds ≈ 35 bytes per
/// pixel (decoded images, f32 planes, normals), so one frame stays under 600 MB.
pub const MAX_FRAME_PIXELS: u64 = 1 << 24;
/// The largest file read (bytes): a raw f32 depth of [`MAX_FRAME_PIXELS`].
pub const MAX_FILE_BYTES: u64 = 4 * MAX_FRAME_PIXELS;

/// Opens `path` for reading if it is a regular file (the type first: opening a FIFO would
/// block until something writes to it).
pub(crate) fn open_regular(path: &Path) -> Result<std::fs::File, DataError> {
    let missing = |message: String| DataError::Missing {
        path: path.to_path_buf(),
        message,
    };
    let kind = std::fs::metadata(path).map_err(|e| missing(e.to_string()))?;
    if !kind.is_file() {
        return Err(missing("not a regular file".into()));
    }
    std::fs::File::open(path).map_err(|e| missing(e.to_string()))
}

/// Reads a regular file of at most [`MAX_FILE_BYTES`] (a FIFO, a device such as
/// `/dev/zero` or a folder is an error, not a hang or an out-of-memory abort).
pub fn read_file_bounded(path: &Path) -> Result<Vec<u8>, DataError> {
    use std::io::Read;
    let missing = |message: String| DataError::Missing {
        path: path.to_path_buf(),
        message,
    };
    let file = open_regular(path)?;
    let meta = file.metadata().map_err(|e| missing(e.to_string()))?;
    if meta.len() > MAX_FILE_BYTES {
        return Err(missing(format!(
            "{} bytes, more than the {MAX_FILE_BYTES} bytes a frame file may have",
            meta.len()
        )));
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    file.take(MAX_FILE_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| missing(e.to_string()))?;
    if bytes.len() as u64 > MAX_FILE_BYTES {
        return Err(missing(format!(
            "grew past {MAX_FILE_BYTES} bytes while read"
        )));
    }
    Ok(bytes)
}

/// Checks a frame size against [`MAX_FRAME_SIDE`] and [`MAX_FRAME_PIXELS`].
pub fn check_frame_size(width: u32, height: u32) -> Result<(), InvalidReason> {
    let pixels = width as u64 * height as u64;
    if width == 0
        || height == 0
        || width > MAX_FRAME_SIDE
        || height > MAX_FRAME_SIDE
        || pixels > MAX_FRAME_PIXELS
    {
        return Err(InvalidReason::Value(format!(
            "frame size {width}x{height} is outside 1..={MAX_FRAME_SIDE} per side and {MAX_FRAME_PIXELS} pixels"
        )));
    }
    Ok(())
}

/// An image reader over `bytes` of `path`, with the format guessed from the content.
fn image_reader<'a>(
    path: &Path,
    bytes: &'a [u8],
) -> Result<image::ImageReader<std::io::Cursor<&'a [u8]>>, DataError> {
    image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| decode_error(path, &e))
}

fn decode_error(path: &Path, e: &dyn std::fmt::Display) -> DataError {
    DataError::Decode {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// The checked width and height in the header of the image `bytes` of `path`.
fn header_size(path: &Path, bytes: &[u8]) -> Result<(u32, u32), DataError> {
    let (width, height) = image_reader(path, bytes)?
        .into_dimensions()
        .map_err(|e| decode_error(path, &e))?;
    check_frame_size(width, height).map_err(|reason| DataError::Invalid {
        path: path.to_path_buf(),
        reason,
    })?;
    Ok((width, height))
}

/// The width and height of a PNG or JPEG, from its header (nothing is decoded).
pub fn image_size(path: &Path) -> Result<(u32, u32), DataError> {
    header_size(path, &read_file_bounded(path)?)
}

fn decode_image(path: &Path) -> Result<image::DynamicImage, DataError> {
    let bytes = read_file_bounded(path)?;
    // The header first: a frame too large to hold is refused before any allocation.
    header_size(path, &bytes)?;
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(MAX_FRAME_SIDE);
    limits.max_image_height = Some(MAX_FRAME_SIDE);
    limits.max_alloc = Some(8 * MAX_FRAME_PIXELS);
    let mut reader = image_reader(path, &bytes)?;
    reader.limits(limits);
    reader.decode().map_err(|e| decode_error(path, &e))
}

/// Reads a PNG or JPEG as 8-bit RGB (grayscale and alpha are converted).
pub fn load_rgb(path: &Path) -> Result<RgbFrame, DataError> {
    let img = decode_image(path)?.into_rgb8();
    Ok(RgbFrame {
        width: img.width(),
        height: img.height(),
        data: img.into_raw(),
    })
}

/// An instance mask: one body code per pixel (docs/dataset-format.md, `mask`), row-major.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InstanceMask {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width × height` codes.
    pub codes: Vec<u8>,
}

/// Reads an instance mask: an 8-bit grayscale PNG (any other colour type is refused, since
/// converting colours to grey would invent codes).
pub fn load_mask(path: &Path) -> Result<InstanceMask, DataError> {
    let img = decode_image(path)?;
    let image::DynamicImage::ImageLuma8(img) = img else {
        return Err(DataError::Invalid {
            path: path.to_path_buf(),
            reason: InvalidReason::Value(format!(
                "an instance mask must be an 8-bit grayscale PNG, not {:?}",
                img.color()
            )),
        });
    };
    Ok(InstanceMask {
        width: img.width(),
        height: img.height(),
        codes: img.into_raw(),
    })
}

/// Reads a manifest record's RGB and depth files under `root` (the depth at the RGB's size).
pub fn load_record_images(
    root: &Path,
    record: &SampleRecord,
) -> Result<(RgbFrame, DepthFrame), DataError> {
    let rgb = load_rgb(&root.join(&record.rgb))?;
    let depth = record_depth(root, record, (rgb.width, rgb.height))?;
    Ok((rgb, depth))
}

/// Reads a manifest record's depth file under `root` alone: a raw `f32` depth takes its
/// size from the RGB file's header, which is not decoded.
pub fn load_record_depth(root: &Path, record: &SampleRecord) -> Result<DepthFrame, DataError> {
    let size = match record.depth_encoding {
        DepthEncoding::Png16 => (0, 0), // the PNG header has it
        DepthEncoding::F32 => image_size(&root.join(&record.rgb))?,
    };
    record_depth(root, record, size)
}

/// `record`'s depth file under `root`, a raw `f32` one read at `size`.
fn record_depth(
    root: &Path,
    record: &SampleRecord,
    size: (u32, u32),
) -> Result<DepthFrame, DataError> {
    load_depth(
        &root.join(&record.depth),
        record.depth_encoding,
        record.depth_scale,
        size,
    )
}

/// Reads a depth file of the given encoding; `(width, height)` is needed for raw `f32`
/// files and checked against the file length.
pub fn load_depth(
    path: &Path,
    encoding: DepthEncoding,
    scale: f32,
    size: (u32, u32),
) -> Result<DepthFrame, DataError> {
    let invalid = |reason| DataError::Invalid {
        path: path.to_path_buf(),
        reason,
    };
    let frame = match encoding {
        DepthEncoding::Png16 => {
            check_depth_scale(scale).map_err(invalid)?;
            let img = decode_image(path)?;
            let img = match img {
                image::DynamicImage::ImageLuma16(i) => i,
                other => {
                    return Err(DataError::Decode {
                        path: path.to_path_buf(),
                        message: format!(
                            "expected a 16-bit grayscale PNG, found {:?}",
                            other.color()
                        ),
                    });
                }
            };
            DepthFrame {
                width: img.width(),
                height: img.height(),
                data: img
                    .into_raw()
                    .into_iter()
                    .map(|v| v as f32 * scale)
                    .collect(),
            }
        }
        DepthEncoding::F32 => {
            check_frame_size(size.0, size.1).map_err(invalid)?;
            let bytes = read_file_bounded(path)?;
            let expected = size.0 as usize * size.1 as usize * 4; // bounded by the check above
            if bytes.len() != expected {
                return Err(invalid(InvalidReason::Value(format!(
                    "raw f32 depth has {} bytes, expected {expected} for {}x{}",
                    bytes.len(),
                    size.0,
                    size.1
                ))));
            }
            DepthFrame {
                width: size.0,
                height: size.1,
                data: bytes
                    .chunks_exact(4)
                    .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    .collect(),
            }
        }
    };
    check_depth_values(&frame.data).map_err(invalid)?;
    Ok(frame)
}

/// Rejects NaN/∞ and negative depth, and a frame without any valid pixel.
pub fn check_depth_values(depth: &[f32]) -> Result<(), InvalidReason> {
    check_finite_non_negative(depth)?;
    if depth.iter().all(|v| *v == 0.0) {
        return Err(InvalidReason::EmptyDepth);
    }
    Ok(())
}

/// Writes metres as a 16-bit PNG with `scale` metres per unit (values clamp to 0..65535).
pub fn save_depth_png16(path: &Path, depth: &DepthFrame, scale: f32) -> image::ImageResult<()> {
    let raw: Vec<u16> = depth
        .data
        .iter()
        .map(|m| (m / scale).round().clamp(0.0, 65535.0) as u16)
        .collect();
    let Some(img) =
        image::ImageBuffer::<image::Luma<u16>, _>::from_raw(depth.width, depth.height, raw)
    else {
        return Err(image::ImageError::Parameter(
            image::error::ParameterError::from_kind(
                image::error::ParameterErrorKind::DimensionMismatch,
            ),
        ));
    };
    img.save(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_grey_mask_reads_back_and_a_colour_one_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let codes: Vec<u8> = (0..12).map(|i| (i % 4) as u8 * 2).collect();
        let grey = dir.path().join("mask.png");
        image::GrayImage::from_raw(4, 3, codes.clone())
            .unwrap()
            .save(&grey)
            .unwrap();
        let mask = load_mask(&grey).unwrap();
        assert_eq!((mask.width, mask.height, mask.codes), (4, 3, codes));
        let colour = dir.path().join("rgb.png");
        image::RgbImage::new(4, 3).save(&colour).unwrap();
        let err = load_mask(&colour).unwrap_err().to_string();
        assert!(
            err.contains("rgb.png") && err.contains("8-bit grayscale"),
            "{err}"
        );
        assert!(matches!(
            load_mask(&dir.path().join("none.png")),
            Err(DataError::Missing { .. })
        ));
    }
}
