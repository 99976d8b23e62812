//! Decoding RGB and depth files into plain buffers, with errors naming the file.

use std::path::Path;

use crate::error::{DataError, InvalidReason};
use crate::format::DepthEncoding;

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

fn read_bytes(path: &Path) -> Result<Vec<u8>, DataError> {
    std::fs::read(path).map_err(|e| DataError::Missing {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

fn decode_image(path: &Path) -> Result<image::DynamicImage, DataError> {
    let bytes = read_bytes(path)?;
    image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| DataError::Decode {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?
        .decode()
        .map_err(|e| DataError::Decode {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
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
            if !(scale.is_finite() && scale > 0.0) {
                return Err(invalid(InvalidReason::Value(format!(
                    "depth_scale {scale} must be positive"
                ))));
            }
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
            let bytes = read_bytes(path)?;
            let expected = size.0 as usize * size.1 as usize * 4;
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
    let non_finite = depth.iter().filter(|v| !v.is_finite()).count();
    if non_finite > 0 {
        return Err(InvalidReason::NonFiniteDepth { count: non_finite });
    }
    let negative = depth.iter().filter(|v| **v < 0.0).count();
    if negative > 0 {
        return Err(InvalidReason::NegativeDepth { count: negative });
    }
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
    let img = image::ImageBuffer::<image::Luma<u16>, _>::from_raw(depth.width, depth.height, raw)
        .expect("buffer size matches the frame");
    img.save(path)
}
