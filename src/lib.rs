//! # ponnet
//!
//! PonNet in pure Rust on [Burn](https://burn.dev): before a domestic service robot places an
//! object, predict how likely the placing motion is to cause a damaging collision, and show
//! where the risk is (attention maps over the RGB and depth images).
//!
//! This facade re-exports the member crates:
//! - [`ops`]: convolution and BatchNorm as Burn backend-extension ops (Flex kernels with
//!   their own backward passes, Burn's ops on other devices);
//! - [`resnet`]: ResNet-18/50 in torchvision's layout, with torchvision weight I/O;
//! - [`attention`]: the ABN attention branch and self-attention fusion;
//! - [`model`]: PonNet, its configuration and presets, loss, prediction and checkpoints;
//! - [`domain`]: the dataset's domain without Burn: records, labels and collision types,
//!   the dataset format, RGB-D decoding, the seeded split;
//! - [`data`]: RGB-D preprocessing, batching, cache and validation (re-exports `domain`);
//! - [`baseline`]: the paper's plane-detection baseline;
//! - `device` (feature `devices`): the `--device` choice (`flex`, `ndarray`, `wgpu[:N]`) and the
//!   wgpu adapter's name;
//! - `sim` (feature `sim`): the physics simulator that makes BILA-12K-like datasets;
//! - `train` (feature `train`): training, evaluation, checkpoints, reports.
//!
//! The most used types are at the top level:
//!
//! ```
//! use ponnet::{Device, PonNetInput, Preset, Tensor};
//!
//! let device = Device::flex();
//! let model = Preset::Tiny.config().init(&device);
//! let out = model.predict(PonNetInput {
//!     x_r: Tensor::zeros([2, 3, 32, 32], &device),
//!     x_d: Tensor::zeros([2, 3, 32, 32], &device),
//!     x_h: Tensor::zeros([2, 4], &device),
//! });
//! assert_eq!(out.p_dc.dims(), [2]);
//! ```

#![warn(missing_docs)]

pub use ponnet_attention as attention;
pub use ponnet_baseline as baseline;
pub use ponnet_data as data;
#[cfg(feature = "devices")]
pub use ponnet_device as device;
pub use ponnet_domain as domain;
pub use ponnet_model as model;
pub use ponnet_ops as ops;
pub use ponnet_resnet as resnet;
#[cfg(feature = "sim")]
pub use ponnet_sim as sim;
#[cfg(feature = "train")]
pub use ponnet_train as train;

pub use burn::tensor::{Device, Tensor};
/// What a robot feeds the model: a checked RGB-D frame, its intrinsics, the placing area, the
/// target's size, and the frame as the model's input.
pub use ponnet_data::{DepthFrame, Frame, Intrinsics, RgbFrame, Roi, TargetSize, live_input};
pub use ponnet_model::{
    InferencePonNet, PonNet, PonNetConfig, PonNetInput, PonNetLoss, PonNetOutput, PonNetTargets,
    Prediction, Preset,
};
pub use ponnet_resnet::{ResNet, ResNetConfig, WeightsError};
