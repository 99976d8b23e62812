//! ResNet-18 and ResNet-50 in torchvision's layout, the backbone of PonNet.
//!
//! The network is callable whole ([`ResNet::forward`]) or in the two halves PonNet uses:
//! [`ResNet::forward_pre`] (conv1 … layer3, the feature map the attention branches read)
//! and [`ResNet::forward_post`] (layer4). Weights load from and save to torchvision
//! checkpoints ([`ResNet::load_torchvision`], [`ResNet::save_torchvision`]); for inference
//! [`ResNet::fold_batch_norm`] folds every BatchNorm into its convolution, giving the
//! inference-only `ResNet<Folded>` ([`norm`]). [`batch_norm_paths`] finds every BatchNorm
//! of any module by Burn's own walk of its tree, and
//! [`running_statistics`](mod@running_statistics) reads, replaces and re-estimates every
//! BatchNorm's running statistics through Burn's walks.
//!
//! ```no_run
//! use burn::tensor::{Device, Tensor};
//! use ponnet_resnet::{ResNetConfig, TorchvisionLoad};
//!
//! let device = Device::flex();
//! let model = ResNetConfig::resnet18()
//!     .init(&device)
//!     .load_torchvision("resnet18.safetensors".as_ref(), &TorchvisionLoad::strict())
//!     .expect("checkpoint fits");
//! let logits = model.forward(Tensor::zeros([1, 3, 224, 224], &device)); // [1, 1000]
//! # let _ = logits;
//! ```

#![warn(missing_docs)]

mod batch_norm;
mod block;
pub mod census;
mod conv_bn;
pub mod fold;
pub mod norm;
mod resnet;
pub mod running_statistics;
pub mod stem_pool;
pub mod stream_statistics;
pub mod torch_io;
mod weights;

pub use batch_norm::{BatchNorm, BatchNormConfig};
pub use block::{BasicBlock, Bottleneck, Downsample, ResidualBlock};
pub use census::batch_norm_paths;
pub use conv_bn::{conv_bn, conv_forward};
pub use fold::fold_conv_bn;
pub use norm::{Folded, NoNorm, Norm};
/// What follows a convolution in its own pass (residual, ReLU): the `then` of [`conv_bn`].
pub use ponnet_ops::Fused;
pub use resnet::{ResNet, ResNetConfig, ResNetDepth, global_avg_pool};
pub use running_statistics::{
    RunningStatistics, running_statistics, with_running_statistics, with_statistics_estimation,
};
pub use torch_io::{KeyMap, LoadOptions, WeightsError, trainable_param_count};
pub use weights::{TorchvisionLoad, torchvision_key_map};
