//! The node's work without the transport: camera info and RGB / depth images in,
//! time-synchronised pairs scored by PonNet, answer messages out.

use burn::tensor::Device;
use ponnet_data::format::check_camera_height;
use ponnet_data::{Frame, InvalidReason, Roi, TargetSize, blend_heat, map_values, prepare_frame};
use ponnet_model::InferencePonNet;

use crate::convert::{self, ConvertError};
use crate::msg::{CameraInfo, CollisionRisk, Header, Image, PlacingRequest};
use crate::sync::StampSync;

/// What the robot is about to do: the node's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlacingParams {
    /// The placing area in the RGB image.
    pub roi: Roi,
    /// The target's width, height and length (metres).
    pub target: TargetSize,
    /// Camera height above the floor (metres).
    pub camera_height: f32,
}

impl PlacingParams {
    /// Checks the target size and camera height (the ROI is checked against each frame).
    pub fn check(&self) -> Result<(), InvalidReason> {
        if self.roi.w == 0 || self.roi.h == 0 {
            return Err(InvalidReason::Value(format!(
                "ROI {:?} is empty",
                [self.roi.x, self.roi.y, self.roi.w, self.roi.h]
            )));
        }
        self.target.check()?;
        check_camera_height(self.camera_height)
    }
}

impl From<&PlacingParams> for PlacingRequest {
    /// The request a planner sends for `p`.
    fn from(p: &PlacingParams) -> Self {
        PlacingRequest {
            roi: p.roi.into(),
            target_width: p.target.w,
            target_height: p.target.h,
            target_length: p.target.l,
            camera_height: p.camera_height,
        }
    }
}

impl TryFrom<&PlacingRequest> for PlacingParams {
    type Error = InvalidReason;

    /// The request's parameters, checked.
    fn try_from(r: &PlacingRequest) -> Result<Self, InvalidReason> {
        let params = PlacingParams {
            roi: r.roi.into(),
            target: TargetSize {
                w: r.target_width,
                h: r.target_height,
                l: r.target_length,
            },
            camera_height: r.camera_height,
        };
        params.check()?;
        Ok(params)
    }
}

/// Why a pair got no answer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RiskError {
    /// An image or the camera info cannot be used.
    #[error(transparent)]
    Convert(#[from] ConvertError),
    /// A pair arrived before any camera info.
    #[error("no camera info received yet: the intrinsics are unknown")]
    NoCameraInfo,
    /// A pair arrived before the node knew what is placed where.
    #[error(
        "no placing request yet: start the node with --roi, --target and --camera-height, or publish a PlacingRequest"
    )]
    NoPlacingRequest,
    /// The frame breaks a rule of preprocessing (sizes differ, ROI outside, no depth in it).
    #[error("frame {stamp_ns} ns: {reason}")]
    Frame {
        /// The RGB image's stamp.
        stamp_ns: i64,
        /// The rule broken.
        reason: InvalidReason,
    },
    /// The model gave a NaN or infinite probability (a broken checkpoint).
    #[error("p(DC) = {0} is not finite: no answer")]
    NonFinite(f32),
}

/// The answer to one RGB-D pair: the risk and, for models with attention, the maps.
#[derive(Debug, Clone, PartialEq)]
pub struct RiskMessages {
    /// p(DC) and the decision.
    pub risk: CollisionRisk,
    /// RGB attention over the ROI, `mono8`, `S × S` (0 = none, 255 = full).
    pub attention_rgb: Option<Image>,
    /// Depth attention over the ROI, likewise.
    pub attention_depth: Option<Image>,
    /// The ROI's RGB crop blended with its attention heat map (`rgb8`), if asked for.
    pub overlay_rgb: Option<Image>,
    /// The ROI's surface-normal image blended with the depth attention, if asked for.
    pub overlay_depth: Option<Image>,
}

/// PonNet behind two synchronised image streams and a camera info stream.
pub struct RiskNode {
    model: InferencePonNet,
    device: Device,
    params: Option<PlacingParams>,
    overlays: bool,
    sync: StampSync<Image, Image>,
    camera_info: Option<CameraInfo>,
}

impl RiskNode {
    /// A node scoring with `model` on `device` the placement `params` (or, if `None`, the
    /// one of the first [`PlacingRequest`]); RGB and depth images pair when their stamps
    /// are at most `sync_tolerance_ns` apart; `overlays` adds the blended images to each
    /// answer.
    pub fn new(
        model: InferencePonNet,
        params: Option<PlacingParams>,
        sync_tolerance_ns: i64,
        overlays: bool,
        device: &Device,
    ) -> Result<Self, InvalidReason> {
        params.as_ref().map(PlacingParams::check).transpose()?;
        if sync_tolerance_ns < 0 {
            return Err(InvalidReason::Value(format!(
                "sync tolerance {sync_tolerance_ns} ns is negative"
            )));
        }
        Ok(Self {
            model,
            device: device.clone(),
            params,
            overlays,
            // A few frames of each stream: enough for a depth image a frame late.
            sync: StampSync::new(sync_tolerance_ns, 4),
            camera_info: None,
        })
    }

    /// The model's configuration (input size, temperature, threshold).
    pub fn config(&self) -> &ponnet_model::PonNetConfig {
        self.model.config()
    }

    /// A placing request: checked, it replaces the parameters for every following pair; a
    /// bad one is an error and the parameters stay.
    pub fn on_request(&mut self, request: &PlacingRequest) -> Result<(), InvalidReason> {
        self.params = Some(PlacingParams::try_from(request)?);
        Ok(())
    }

    /// The placement the next pair is scored for.
    pub fn params(&self) -> Option<PlacingParams> {
        self.params
    }

    /// The latest camera info is used for every following pair.
    pub fn on_camera_info(&mut self, info: CameraInfo) {
        self.camera_info = Some(info);
    }

    /// An RGB image: the answer if it completes a pair.
    pub fn on_rgb(&mut self, image: Image) -> Option<Result<RiskMessages, RiskError>> {
        let (rgb, depth) = self.pair_rgb(image)?;
        Some(self.process(&rgb, &depth))
    }

    /// A depth image: the answer if it completes a pair.
    pub fn on_depth(&mut self, image: Image) -> Option<Result<RiskMessages, RiskError>> {
        let (rgb, depth) = self.pair_depth(image)?;
        Some(self.process(&rgb, &depth))
    }

    /// An RGB image: the `(rgb, depth)` pair it completes, if any, not yet scored (the
    /// transport scores only the newest of the pairs that queued up during an inference).
    pub fn pair_rgb(&mut self, image: Image) -> Option<(Image, Image)> {
        let stamp = image.header.stamp.as_nanos();
        self.sync.push_a(stamp, image)
    }

    /// A depth image: the pair it completes, if any, not yet scored.
    pub fn pair_depth(&mut self, image: Image) -> Option<(Image, Image)> {
        let stamp = image.header.stamp.as_nanos();
        self.sync.push_b(stamp, image)
    }

    /// The whole path for one pair: decode, preprocess, forward, answer messages.
    pub fn process(&self, rgb: &Image, depth: &Image) -> Result<RiskMessages, RiskError> {
        let rgb_frame = convert::rgb_frame(rgb)?;
        let depth_frame = convert::depth_frame(depth)?;
        let info = self.camera_info.as_ref().ok_or(RiskError::NoCameraInfo)?;
        let intrinsics = convert::intrinsics(info, rgb_frame.width, rgb_frame.height)?;
        let p = self.params.ok_or(RiskError::NoPlacingRequest)?;
        let frame = Frame {
            rgb: &rgb_frame,
            depth: &depth_frame,
            intrinsics,
            roi: p.roi,
            target: p.target,
            camera_height: p.camera_height,
        };
        let size = self.model.config().input_size;
        let prepared = prepare_frame(&frame, size).map_err(|reason| RiskError::Frame {
            stamp_ns: rgb.header.stamp.as_nanos(),
            reason,
        })?;
        let prediction = self.model.predict(prepared.to_input(&self.device));
        let p_dc: f32 = prediction.p_dc.into_scalar();
        if !p_dc.is_finite() {
            return Err(RiskError::NonFinite(p_dc));
        }
        let threshold = self.model.config().threshold;
        let header: &Header = &rgb.header;
        let att_r = map_values(prediction.att_r);
        let att_d = map_values(prediction.att_d);
        let overlay = |image: &[f32], map: &Option<Vec<f32>>| {
            (self.overlays && map.is_some())
                .then(|| convert::rgb8(header, blend_heat(image, map.as_deref(), size), size))
        };
        Ok(RiskMessages {
            risk: CollisionRisk {
                header: header.clone(),
                p_dc,
                damaging_collision: p_dc as f64 >= threshold,
                threshold: threshold as f32,
                roi: p.roi.into(),
            },
            overlay_rgb: overlay(&prepared.rgb, &att_r),
            overlay_depth: overlay(&prepared.normals, &att_d),
            attention_rgb: att_r.map(|m| convert::mono8(header, &m, size)),
            attention_depth: att_d.map(|m| convert::mono8(header, &m, size)),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::RegionOfInterest;

    #[test]
    fn a_request_becomes_checked_parameters() {
        let mut request = PlacingRequest {
            roi: RegionOfInterest {
                x_offset: 1,
                y_offset: 2,
                height: 4,
                width: 3,
                do_rectify: false,
            },
            target_width: 0.07,
            target_height: 0.12,
            target_length: 0.05,
            camera_height: 1.1,
        };
        let p = PlacingParams::try_from(&request).unwrap();
        assert_eq!((p.roi.x, p.roi.y, p.roi.w, p.roi.h), (1, 2, 3, 4));
        assert_eq!((p.target.w, p.target.h, p.target.l), (0.07, 0.12, 0.05));
        request.target_length = f32::NAN;
        assert!(PlacingParams::try_from(&request).is_err());
        request.target_length = 0.05;
        request.roi.width = 0;
        let e = PlacingParams::try_from(&request).unwrap_err();
        assert!(e.to_string().contains("empty"), "{e}");
    }
}
