//! From a full RGB-D frame to the model's input: normals on the full frame, ROI crop,
//! bilinear resize, `[0, 1]` scaling, ImageNet normalisation, `x_h` assembly.

use burn::tensor::{Device, Tensor, TensorData};
use ponnet_model::PonNetInput;

use crate::decode::{DepthFrame, RgbFrame};
use crate::format::{Intrinsics, Roi, TargetSize, check_camera_height};
use crate::normals::surface_normals;
use ponnet_domain::InvalidReason;

/// ImageNet channel means (RGB), applied to both images (docs/model.md "Inputs").
pub const IMAGENET_MEAN: [f32; 3] = [0.485, 0.456, 0.406];
/// ImageNet channel standard deviations.
pub const IMAGENET_STD: [f32; 3] = [0.229, 0.224, 0.225];

/// One live frame as a robot has it.
#[derive(Debug, Clone, Copy)]
pub struct Frame<'a> {
    /// The RGB image.
    pub rgb: &'a RgbFrame,
    /// Depth in metres, same size as `rgb`.
    pub depth: &'a DepthFrame,
    /// Camera intrinsics of the full frame.
    pub intrinsics: Intrinsics,
    /// Placing area in the frame.
    pub roi: Roi,
    /// Target size (metres).
    pub target: TargetSize,
    /// Camera height (metres).
    pub camera_height: f32,
}

/// A preprocessed sample before ImageNet normalisation: the two `[3, S, S]` images in
/// [0, 1] and `x_h`. This is what the cache stores.
#[derive(Debug, Clone, PartialEq)]
pub struct PreparedFrame {
    /// Side `S` of the square images.
    pub size: usize,
    /// ROI of the RGB image, resized, `[3, S, S]` in [0, 1].
    pub rgb: Vec<f32>,
    /// ROI of the normal image, resized, `[3, S, S]` in [0, 1].
    pub normals: Vec<f32>,
    /// `[target w, h, l, camera height]`.
    pub x_h: [f32; 4],
}

/// The largest model input side accepted (pixels; the paper uses 224).
pub const MAX_INPUT_SIZE: usize = 1024;

/// Checks a model input side: 1..=[`MAX_INPUT_SIZE`].
pub fn check_input_size(size: usize) -> Result<(), InvalidReason> {
    if (1..=MAX_INPUT_SIZE).contains(&size) {
        Ok(())
    } else {
        Err(InvalidReason::Value(format!(
            "input size {size} is outside 1..={MAX_INPUT_SIZE}"
        )))
    }
}

/// Preprocesses one frame to `size × size` (see the module docs). Fails on mismatched
/// sizes, a bad ROI, bad intrinsics or a ROI without any depth.
pub fn prepare_frame(frame: &Frame<'_>, size: usize) -> Result<PreparedFrame, InvalidReason> {
    let mut prepared = prepare_rois(frame, &[frame.roi], size).map_err(|(_, e)| e)?;
    Ok(prepared.remove(0))
}

/// [`prepare_frame`] for several placing areas of one frame (`frame.roi` is not used): the
/// normals and the RGB planes are computed once. A failing candidate is reported with its
/// index in `rois`.
pub fn prepare_rois(
    frame: &Frame<'_>,
    rois: &[Roi],
    size: usize,
) -> Result<Vec<PreparedFrame>, (usize, InvalidReason)> {
    check_frame(frame, size).map_err(|e| (0, e))?;
    let (w, h) = (frame.rgb.width, frame.rgb.height);
    for (i, roi) in rois.iter().enumerate() {
        roi.check_inside(w, h).map_err(|e| (i, e))?;
        if !frame.depth.has_depth_in(*roi) {
            return Err((i, InvalidReason::EmptyDepth));
        }
    }
    let (wu, hu) = (w as usize, h as usize);
    let k = frame.intrinsics;
    let normals = surface_normals(&frame.depth.data, wu, hu, k.fx, k.fy);
    let rgb = rgb_chw(frame.rgb);
    let t = frame.target;
    Ok(rois
        .iter()
        .map(|&roi| PreparedFrame {
            size,
            rgb: crop_resize(&rgb, wu, hu, roi, size),
            normals: crop_resize(&normals, wu, hu, roi, size),
            x_h: [t.w, t.h, t.l, frame.camera_height],
        })
        .collect())
}

/// Everything about a frame except its ROI: input size, buffers, sizes, intrinsics,
/// target and camera height.
fn check_frame(frame: &Frame<'_>, size: usize) -> Result<(), InvalidReason> {
    check_input_size(size)?;
    frame.rgb.check()?;
    frame.depth.check()?;
    let (w, h) = (frame.rgb.width, frame.rgb.height);
    if (frame.depth.width, frame.depth.height) != (w, h) {
        return Err(InvalidReason::SizeMismatch {
            depth: (frame.depth.width, frame.depth.height),
            rgb: (w, h),
        });
    }
    frame.intrinsics.check()?;
    frame.target.check()?;
    check_camera_height(frame.camera_height)
}

/// Crops `roi` from a `[C, H, W]` image and resizes it to `[C, S, S]`, bilinear with
/// half-pixel centres (PIL / `align_corners = false`), borders clamped inside the ROI.
pub fn crop_resize(image: &[f32], width: usize, height: usize, roi: Roi, size: usize) -> Vec<f32> {
    let plane = width * height;
    let channels = image.len() / plane;
    let (rx, ry, rw, rh) = (
        roi.x as usize,
        roi.y as usize,
        roi.w as usize,
        roi.h as usize,
    );
    // Source coordinate and weights per output index along one axis.
    let taps = |out: usize, len: usize| -> Vec<(usize, usize, f32)> {
        let scale = len as f32 / out as f32;
        (0..out)
            .map(|o| {
                let s = ((o as f32 + 0.5) * scale - 0.5).clamp(0.0, (len - 1) as f32);
                let i0 = s.floor() as usize;
                let i1 = (i0 + 1).min(len - 1);
                (i0, i1, s - i0 as f32)
            })
            .collect()
    };
    let xs = taps(size, rw);
    let ys = taps(size, rh);
    let mut out = vec![0f32; channels * size * size];
    for c in 0..channels {
        let src = &image[c * plane..(c + 1) * plane];
        for (oy, &(y0, y1, fy)) in ys.iter().enumerate() {
            let row0 = (ry + y0) * width + rx;
            let row1 = (ry + y1) * width + rx;
            for (ox, &(x0, x1, fx)) in xs.iter().enumerate() {
                let top = src[row0 + x0] * (1.0 - fx) + src[row0 + x1] * fx;
                let bottom = src[row1 + x0] * (1.0 - fx) + src[row1 + x1] * fx;
                out[c * size * size + oy * size + ox] = top * (1.0 - fy) + bottom * fy;
            }
        }
    }
    out
}

/// An interleaved 8-bit RGB frame as planar `[3, H, W]` values in [0, 1].
pub fn rgb_chw(frame: &RgbFrame) -> Vec<f32> {
    let plane = frame.width as usize * frame.height as usize;
    let mut chw = vec![0f32; 3 * plane];
    for (i, px) in frame.data.chunks_exact(3).enumerate() {
        for c in 0..3 {
            chw[c * plane + i] = px[c] as f32 / 255.0;
        }
    }
    chw
}

/// `(x − mean) / std` per channel of a `[3, S, S]` image, in place.
pub fn normalize_imagenet(image: &mut [f32]) {
    let plane = image.len() / 3;
    for c in 0..3 {
        for v in &mut image[c * plane..(c + 1) * plane] {
            *v = (*v - IMAGENET_MEAN[c]) / IMAGENET_STD[c];
        }
    }
}

impl PreparedFrame {
    /// The mirror image of the scene: both images flipped left–right, and the normal's x
    /// component negated (colour `c → 1 − c`), since mirroring the world mirrors its slopes.
    pub fn flipped(&self) -> Self {
        let s = self.size;
        let flip = |img: &[f32]| -> Vec<f32> {
            let mut out = img.to_vec();
            for row in out.chunks_exact_mut(s) {
                row.reverse();
            }
            out
        };
        let mut normals = flip(&self.normals);
        for v in &mut normals[..s * s] {
            *v = 1.0 - *v;
        }
        Self {
            size: s,
            rgb: flip(&self.rgb),
            normals,
            x_h: self.x_h,
        }
    }

    /// ImageNet-normalised `(x_r, x_d)` as flat `[3, S, S]` buffers.
    pub fn normalized(&self) -> (Vec<f32>, Vec<f32>) {
        let (mut r, mut d) = (self.rgb.clone(), self.normals.clone());
        normalize_imagenet(&mut r);
        normalize_imagenet(&mut d);
        (r, d)
    }

    /// A batch of one on `device`, ready for [`ponnet_model::PonNet::predict`].
    pub fn to_input(&self, device: &Device) -> PonNetInput {
        frames_to_input(std::slice::from_ref(self), device)
    }
}

/// Stacks prepared frames into one normalised model input on `device`.
pub fn frames_to_input(frames: &[PreparedFrame], device: &Device) -> PonNetInput {
    let b = frames.len();
    let s = frames.first().map_or(0, |f| f.size);
    let mut xr = Vec::with_capacity(b * 3 * s * s);
    let mut xd = Vec::with_capacity(b * 3 * s * s);
    let mut xh = Vec::with_capacity(b * 4);
    for f in frames {
        assert_eq!(f.size, s, "all frames of a batch have one size");
        let (r, d) = f.normalized();
        xr.extend(r);
        xd.extend(d);
        xh.extend(f.x_h);
    }
    PonNetInput {
        x_r: Tensor::from_data(TensorData::new(xr, [b, 3, s, s]), device),
        x_d: Tensor::from_data(TensorData::new(xd, [b, 3, s, s]), device),
        x_h: Tensor::from_data(TensorData::new(xh, [b, 4]), device),
    }
}

/// Robot entry point: one live frame → model input of side `size` (batch of one).
pub fn live_input(
    frame: &Frame<'_>,
    size: usize,
    device: &Device,
) -> Result<PonNetInput, InvalidReason> {
    Ok(prepare_frame(frame, size)?.to_input(device))
}
