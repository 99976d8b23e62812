//! # ponnet-ros2
//!
//! PonNet as a ROS 2 node on [`ros2_client`] (pure Rust, RustDDS: no ROS installation
//! needed to build or run it). It subscribes to an RGB and a registered depth
//! `sensor_msgs/Image` and the RGB `CameraInfo`, pairs RGB and depth by nearest stamp, and
//! for each pair publishes the calibrated p(damaging collision) with the decision at the
//! checkpoint's operating point (`ponnet_msgs/CollisionRisk`, see `ponnet_msgs/msg/CollisionRisk.msg`)
//! and the two attention maps as `mono8` images (optionally blended over the ROI). What is
//! placed where comes from the command line or a `ponnet_msgs/PlacingRequest` message.
//!
//! - [`msg`]: the messages, as serde structs in the ROS field order;
//! - [`convert`]: images and camera info → checked frames and intrinsics, maps → images;
//! - [`sync`]: pairing two streams by nearest stamp within a tolerance;
//! - [`risk`]: the node's work without the transport ([`RiskNode`]);
//! - [`node`]: the transport ([`RosRiskNode`]), loopback-only or LAN DDS;
//! - [`ros_args`]: `--ros-args -p …`, `--params-file` and `-r __node:=` as the node's flags.

#![warn(missing_docs)]

pub mod convert;
pub mod msg;
pub mod node;
pub mod risk;
pub mod ros_args;
pub mod sync;

pub use convert::ConvertError;
pub use msg::{CameraInfo, CollisionRisk, Header, Image, PlacingRequest, RegionOfInterest, Time};
pub use node::{InputQos, Network, NodeError, NodeEvent, RosRiskNode, Topics, context};
pub use risk::{PlacingParams, RiskError, RiskMessages, RiskNode};
pub use sync::StampSync;
