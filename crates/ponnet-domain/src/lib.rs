//! PonNet's dataset domain, without Burn: what the simulator writes, the baseline reads and
//! the data pipeline turns into tensors.
//!
//! - [`collision`]: the four collision types (one enum for labels, heads and reports).
//! - [`confusion`]: the 2×2 confusion matrix of every report.
//! - [`format`](mod@format): the native dataset format (`dataset.json` + `manifest.jsonl`): records,
//!   labels, intrinsics, ROI, its reader and writer; documented in `docs/dataset-format.md`.
//! - [`decode`]: RGB (PNG/JPEG) and depth (16-bit PNG or raw f32) frames, checked.
//! - [`privileged`]: what the simulator knows and a camera cannot label, for auxiliary heads.
//! - [`split`]: the seeded 10:1:1 split and [`Splits`], a manifest read once and split.
//!
//! Every failure is a [`DataError`] naming the file (and manifest line) and the problem.

#![warn(missing_docs)]

pub mod collision;
pub mod confusion;
pub mod decode;
mod error;
pub mod format;
pub mod parse;
pub mod privileged;
pub mod split;

pub use collision::CollisionType;
pub use confusion::Confusion;
pub use decode::{
    DepthFrame, InstanceMask, RgbFrame, image_size, load_depth, load_mask, load_record_depth,
    load_record_images, load_rgb,
};
pub use error::{DataError, InvalidReason};
pub use format::{
    DatasetInfo, DatasetWriter, DepthEncoding, FolderLock, Intrinsics, Labels, Manifest, Roi,
    SampleRecord, Split, TargetSize, WriteMode,
};
pub use parse::{ParseError, parse_camera_height};
pub use privileged::{DcPhase, Privileged};
pub use split::{DEFAULT_SPLIT_SEED, SplitCounts, SplitMix64, Splits, shuffle, split_records};
