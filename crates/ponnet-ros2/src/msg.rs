//! The ROS 2 messages the node reads and writes, as serde structs whose fields follow the
//! ROS definitions in order (CDR serialises fields in declaration order, so the layout is
//! the wire format).

use serde::{Deserialize, Serialize};

/// `builtin_interfaces/msg/Time`.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize,
)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds within the second (`< 1e9`).
    pub nanosec: u32,
}

impl Time {
    /// Nanoseconds since the epoch of the clock.
    pub fn as_nanos(self) -> i64 {
        self.sec as i64 * 1_000_000_000 + self.nanosec as i64
    }

    /// The time `nanos` nanoseconds after the epoch (`nanos ≥ 0`, within `i32` seconds).
    pub fn from_nanos(nanos: i64) -> Self {
        Self {
            sec: nanos.div_euclid(1_000_000_000) as i32,
            nanosec: nanos.rem_euclid(1_000_000_000) as u32,
        }
    }
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Header {
    /// Acquisition time of the data.
    pub stamp: Time,
    /// Coordinate frame of the data.
    pub frame_id: String,
}

/// `sensor_msgs/msg/Image`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Image {
    /// Stamp and optical frame.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Pixel encoding (`rgb8`, `16UC1`, … of `sensor_msgs/image_encodings.hpp`).
    pub encoding: String,
    /// 1 if multi-byte values are big-endian.
    pub is_bigendian: u8,
    /// Bytes from one row to the next (≥ width × bytes per pixel).
    pub step: u32,
    /// `step × height` bytes.
    pub data: Vec<u8>,
}

/// `sensor_msgs/msg/RegionOfInterest`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct RegionOfInterest {
    /// Left column.
    pub x_offset: u32,
    /// Top row.
    pub y_offset: u32,
    /// Height in pixels.
    pub height: u32,
    /// Width in pixels.
    pub width: u32,
    /// Whether the region is to be rectified.
    pub do_rectify: bool,
}

/// `sensor_msgs/msg/CameraInfo`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct CameraInfo {
    /// Stamp and optical frame.
    pub header: Header,
    /// Rows of the calibrated image.
    pub height: u32,
    /// Columns of the calibrated image.
    pub width: u32,
    /// Distortion model name (`plumb_bob`, …).
    pub distortion_model: String,
    /// Distortion parameters.
    pub d: Vec<f64>,
    /// Intrinsic matrix `[fx 0 cx; 0 fy cy; 0 0 1]`, row-major.
    pub k: [f64; 9],
    /// Rectification matrix, row-major.
    pub r: [f64; 9],
    /// Projection matrix, row-major.
    pub p: [f64; 12],
    /// Horizontal binning.
    pub binning_x: u32,
    /// Vertical binning.
    pub binning_y: u32,
    /// Region of the full image the calibration refers to.
    pub roi: RegionOfInterest,
}

/// `ponnet_msgs/msg/CollisionRisk` (definition in `ponnet_msgs/msg/CollisionRisk.msg` of this crate):
/// the node's answer for one RGB-D pair.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct CollisionRisk {
    /// The RGB image's header (stamp and frame), so a planner matches answer and frame.
    pub header: Header,
    /// Calibrated p(damaging collision) of placing the target in `roi`, in [0, 1].
    pub p_dc: f32,
    /// `p_dc ≥ threshold`: a damaging collision is likely, do not place here.
    pub damaging_collision: bool,
    /// The checkpoint's operating point.
    pub threshold: f32,
    /// The placing area that was scored, in the RGB image.
    pub roi: RegionOfInterest,
}

/// `ponnet_msgs/msg/PlacingRequest` (definition in `ponnet_msgs/msg/PlacingRequest.msg`): what the
/// robot is about to place and where; it holds for every following frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PlacingRequest {
    /// The placing area in the RGB image.
    pub roi: RegionOfInterest,
    /// Target width (metres).
    pub target_width: f32,
    /// Target height (metres).
    pub target_height: f32,
    /// Target length (metres).
    pub target_length: f32,
    /// Camera height above the floor (metres).
    pub camera_height: f32,
}

impl ros2_client::Message for PlacingRequest {}
impl ros2_client::Message for Image {}
impl ros2_client::Message for CameraInfo {}
impl ros2_client::Message for CollisionRisk {}
