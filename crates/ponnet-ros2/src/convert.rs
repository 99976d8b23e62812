//! ROS images and camera info → the checked frames and intrinsics of `ponnet-data`, and
//! attention maps back to ROS images.

use ponnet_data::{DepthFrame, Intrinsics, InvalidReason, RgbFrame, Roi, unit_byte};

use crate::msg::{Header, Image, RegionOfInterest};

/// Why a message cannot be used; each names the topic's role, the value and the rule.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConvertError {
    /// The image's encoding is not one this stream accepts.
    #[error("{stream} image: encoding {encoding:?} is not supported (supported: {supported})")]
    Encoding {
        /// `RGB` or `depth`.
        stream: &'static str,
        /// The message's encoding.
        encoding: String,
        /// The accepted encodings.
        supported: &'static str,
    },
    /// `step`, `height` and the data length disagree, or the buffer is malformed.
    #[error("{stream} image ({width}x{height}, step {step}, {len} bytes): {reason}")]
    Layout {
        /// `RGB` or `depth`.
        stream: &'static str,
        /// Columns.
        width: u32,
        /// Rows.
        height: u32,
        /// Row stride in bytes.
        step: u32,
        /// Data length in bytes.
        len: usize,
        /// What is wrong.
        reason: String,
    },
    /// The decoded values break a rule of the data path (size limits, negative depth, …).
    #[error("{stream} image: {reason}")]
    Invalid {
        /// `RGB` or `depth`.
        stream: &'static str,
        /// The rule broken.
        reason: InvalidReason,
    },
    /// The camera info has no usable intrinsic matrix.
    #[error("camera info: {0}")]
    CameraInfo(String),
}

/// The `stream` of the errors about RGB images.
pub const RGB_STREAM: &str = "RGB";
/// The `stream` of the errors about depth images.
pub const DEPTH_STREAM: &str = "depth";

/// Accepted RGB encodings.
pub const RGB_ENCODINGS: &str = "rgb8, bgr8, rgba8, bgra8";
/// Accepted depth encodings.
pub const DEPTH_ENCODINGS: &str = "16UC1 / mono16 (millimetres), 32FC1 (metres)";

/// Rows of `bytes_per_pixel × width` bytes, `step` apart, checked against the data length.
fn rows<'a>(
    image: &'a Image,
    stream: &'static str,
    bytes_per_pixel: usize,
) -> Result<impl Iterator<Item = &'a [u8]>, ConvertError> {
    let layout = |reason: String| ConvertError::Layout {
        stream,
        width: image.width,
        height: image.height,
        step: image.step,
        len: image.data.len(),
        reason,
    };
    let row = image.width as usize * bytes_per_pixel;
    let step = image.step as usize;
    if step < row {
        return Err(layout(format!(
            "step is below width × {bytes_per_pixel} bytes per pixel ({row})"
        )));
    }
    // Checked before any allocation: a header may claim any size.
    let needed = step
        .checked_mul(image.height.saturating_sub(1) as usize)
        .and_then(|v| v.checked_add(row));
    match needed {
        Some(n) if image.height == 0 || image.data.len() >= n => {}
        Some(n) => return Err(layout(format!("{n} bytes needed"))),
        None => return Err(layout("the size overflows".into())),
    }
    Ok((0..image.height as usize).map(move |y| &image.data[y * step..y * step + row]))
}

/// An RGB frame from an `rgb8`, `bgr8`, `rgba8` or `bgra8` image (row padding allowed).
pub fn rgb_frame(image: &Image) -> Result<RgbFrame, ConvertError> {
    const STREAM: &str = RGB_STREAM;
    let (channels, order): (usize, [usize; 3]) = match image.encoding.as_str() {
        "rgb8" => (3, [0, 1, 2]),
        "bgr8" => (3, [2, 1, 0]),
        "rgba8" => (4, [0, 1, 2]),
        "bgra8" => (4, [2, 1, 0]),
        other => {
            return Err(ConvertError::Encoding {
                stream: STREAM,
                encoding: other.to_string(),
                supported: RGB_ENCODINGS,
            });
        }
    };
    let rows = rows(image, STREAM, channels)?;
    let mut data = Vec::with_capacity(image.data.len() / channels * 3);
    for row in rows {
        for px in row.chunks_exact(channels) {
            data.extend(order.map(|c| px[c]));
        }
    }
    RgbFrame::new(image.width, image.height, data).map_err(|reason| ConvertError::Invalid {
        stream: STREAM,
        reason,
    })
}

/// A depth frame in metres from a `16UC1` / `mono16` image in millimetres (0 = no depth) or
/// a `32FC1` image in metres. In `32FC1`, NaN and ±∞ mean "no measurement" (REP 118) and
/// become 0; a negative depth is an error.
pub fn depth_frame(image: &Image) -> Result<DepthFrame, ConvertError> {
    const STREAM: &str = DEPTH_STREAM;
    let big = image.is_bigendian != 0;
    let mut data = Vec::new();
    match image.encoding.as_str() {
        "16UC1" | "mono16" => {
            for row in rows(image, STREAM, 2)? {
                data.extend(row.chunks_exact(2).map(|b| {
                    let b = [b[0], b[1]];
                    let mm = if big {
                        u16::from_be_bytes(b)
                    } else {
                        u16::from_le_bytes(b)
                    };
                    mm as f32 * 0.001
                }));
            }
        }
        "32FC1" => {
            for row in rows(image, STREAM, 4)? {
                data.extend(row.chunks_exact(4).map(|b| {
                    let b = [b[0], b[1], b[2], b[3]];
                    let m = if big {
                        f32::from_be_bytes(b)
                    } else {
                        f32::from_le_bytes(b)
                    };
                    if m.is_finite() { m } else { 0.0 }
                }));
            }
        }
        other => {
            return Err(ConvertError::Encoding {
                stream: STREAM,
                encoding: other.to_string(),
                supported: DEPTH_ENCODINGS,
            });
        }
    }
    DepthFrame::new(image.width, image.height, data).map_err(|reason| ConvertError::Invalid {
        stream: STREAM,
        reason,
    })
}

/// The intrinsics of a `CameraInfo`'s `k` for images of `width × height`: the calibration
/// must be of that size (or 0 × 0, unknown) and its focal lengths positive.
pub fn intrinsics(
    info: &crate::msg::CameraInfo,
    width: u32,
    height: u32,
) -> Result<Intrinsics, ConvertError> {
    if (info.width, info.height) != (0, 0) && (info.width, info.height) != (width, height) {
        return Err(ConvertError::CameraInfo(format!(
            "calibrated for {}x{} but the images are {width}x{height}",
            info.width, info.height
        )));
    }
    if info.binning_x > 1 || info.binning_y > 1 {
        return Err(ConvertError::CameraInfo(format!(
            "binning {}x{} is not supported (1x1 only)",
            info.binning_x, info.binning_y
        )));
    }
    let k = info.k;
    let intrinsics = Intrinsics {
        fx: k[0] as f32,
        fy: k[4] as f32,
        cx: k[2] as f32,
        cy: k[5] as f32,
    };
    intrinsics
        .check()
        .map_err(|e| ConvertError::CameraInfo(format!("k = {k:?}: {e}")))?;
    Ok(intrinsics)
}

impl From<Roi> for RegionOfInterest {
    fn from(roi: Roi) -> Self {
        Self {
            x_offset: roi.x,
            y_offset: roi.y,
            height: roi.h,
            width: roi.w,
            do_rectify: false,
        }
    }
}

impl From<RegionOfInterest> for Roi {
    fn from(r: RegionOfInterest) -> Self {
        Roi {
            x: r.x_offset,
            y: r.y_offset,
            w: r.width,
            h: r.height,
        }
    }
}

/// A `mono8` image of a `size × size` map with values in [0, 1] (0 → 0, 1 → 255).
pub fn mono8(header: &Header, map: &[f32], size: usize) -> Image {
    Image {
        header: header.clone(),
        height: size as u32,
        width: size as u32,
        encoding: "mono8".into(),
        is_bigendian: 0,
        step: size as u32,
        data: map.iter().copied().map(unit_byte).collect(),
    }
}

/// An `rgb8` image of `size × size` interleaved bytes.
pub fn rgb8(header: &Header, data: Vec<u8>, size: usize) -> Image {
    Image {
        header: header.clone(),
        height: size as u32,
        width: size as u32,
        encoding: "rgb8".into(),
        is_bigendian: 0,
        step: 3 * size as u32,
        data,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::CameraInfo;

    fn image(encoding: &str, width: u32, height: u32, step: u32, data: Vec<u8>) -> Image {
        Image {
            encoding: encoding.into(),
            width,
            height,
            step,
            data,
            ..Image::default()
        }
    }

    #[test]
    fn colour_orders_and_row_padding() {
        // 2×1 bgra8 with 2 bytes of row padding.
        let img = image("bgra8", 2, 1, 10, vec![3, 2, 1, 255, 6, 5, 4, 255, 9, 9]);
        assert_eq!(rgb_frame(&img).unwrap().data, vec![1, 2, 3, 4, 5, 6]);
        let img = image("rgb8", 1, 2, 4, vec![1, 2, 3, 0, 4, 5, 6, 0]);
        assert_eq!(rgb_frame(&img).unwrap().data, vec![1, 2, 3, 4, 5, 6]);
    }

    #[test]
    fn depth_units_byte_order_and_missing_values() {
        let img = image("16UC1", 2, 1, 4, vec![0xe8, 0x03, 0, 0]);
        assert_eq!(depth_frame(&img).unwrap().data, vec![1.0, 0.0]);
        let mut big = image("16UC1", 1, 1, 2, vec![0x03, 0xe8]);
        big.is_bigendian = 1;
        assert_eq!(depth_frame(&big).unwrap().data, vec![1.0]);
        let floats: Vec<u8> = [1.5f32, f32::NAN, f32::INFINITY]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let img = image("32FC1", 3, 1, 12, floats);
        assert_eq!(depth_frame(&img).unwrap().data, vec![1.5, 0.0, 0.0]);
    }

    #[test]
    fn bad_messages_are_errors_naming_the_rule() {
        let e = rgb_frame(&image("yuv422", 2, 1, 4, vec![0; 4])).unwrap_err();
        assert!(
            e.to_string().contains("\"yuv422\"") && e.to_string().contains("rgb8"),
            "{e}"
        );
        let e = depth_frame(&image("8UC1", 1, 1, 1, vec![0])).unwrap_err();
        assert!(
            matches!(
                e,
                ConvertError::Encoding {
                    stream: DEPTH_STREAM,
                    ..
                }
            ),
            "{e}"
        );
        // Short buffer, step below the row.
        let e = rgb_frame(&image("rgb8", 2, 2, 6, vec![0; 8])).unwrap_err();
        assert!(e.to_string().contains("12 bytes needed"), "{e}");
        // A header claiming 100000 × 100000 pixels over 12 bytes: refused, nothing allocated.
        let e = rgb_frame(&image("rgb8", 100_000, 100_000, 300_000, vec![0; 12])).unwrap_err();
        assert!(e.to_string().contains("bytes needed"), "{e}");
        let e = depth_frame(&image("16UC1", 2, 1, 3, vec![0; 4])).unwrap_err();
        assert!(e.to_string().contains("step is below"), "{e}");
        // A negative metre value.
        let img = image("32FC1", 1, 1, 4, (-1.0f32).to_le_bytes().to_vec());
        assert!(matches!(
            depth_frame(&img),
            Err(ConvertError::Invalid {
                reason: InvalidReason::NegativeDepth { count: 1 },
                ..
            })
        ));
    }

    #[test]
    fn camera_info_must_fit_the_images() {
        let mut info = CameraInfo {
            width: 640,
            height: 480,
            k: [577.0, 0.0, 320.0, 0.0, 577.0, 240.0, 0.0, 0.0, 1.0],
            ..CameraInfo::default()
        };
        let k = intrinsics(&info, 640, 480).unwrap();
        assert_eq!((k.fx, k.fy, k.cx, k.cy), (577.0, 577.0, 320.0, 240.0));
        assert!(
            intrinsics(&info, 320, 240)
                .unwrap_err()
                .to_string()
                .contains("640x480")
        );
        info.k = [0.0; 9];
        assert!(intrinsics(&info, 640, 480).is_err());
    }

    #[test]
    fn maps_become_mono8() {
        let img = mono8(&Header::default(), &[0.0, 0.5, 1.0, 2.0], 2);
        assert_eq!((img.width, img.height, img.step), (2, 2, 2));
        assert_eq!(img.data, vec![0, 128, 255, 255]);
    }
}
