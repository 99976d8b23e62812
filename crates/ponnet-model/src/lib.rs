//! PonNet (Magassouba et al.): predicting whether a robot's placing motion causes a
//! damaging collision, from RGB, colourised depth and four heuristic numbers.
//!
//! - [`PonNetConfig`]: every option of the paper's ablations, with [presets](Preset).
//! - [`PonNet`]: the network, its variant a type: the stream layout ([`Streams`]: plain,
//!   attended, two streams with [`Backbones`] shared or separate and a [`Fusion`]) and the
//!   head ([`Heads`]); [`PonNet::forward`] gives a [`PonNetOutput`],
//!   [`PonNet::predict`] p(DC) and overlay-ready attention maps, [`PonNet::loss`] the
//!   weighted loss.
//! - [`InferencePonNet`] ([`PonNet::into_inference`]): the inference-only model for robots
//!   (BatchNorm folded into the convolutions, each layer one fused pass); not a module, so
//!   it cannot be trained or saved.
//! - Checkpoints in the reference layout: [`PonNet::save_reference`],
//!   [`PonNet::from_checkpoint`].
//!
//! ```
//! use burn::tensor::{Device, Tensor};
//! use ponnet_model::{PonNetInput, Preset};
//!
//! let device = Device::flex();
//! // BatchNorm folded into the convolutions: the same outputs, less work per call.
//! let model = Preset::Tiny.config().init(&device).into_inference();
//! let input = PonNetInput {
//!     x_r: Tensor::zeros([1, 3, 32, 32], &device),
//!     x_d: Tensor::zeros([1, 3, 32, 32], &device),
//!     x_h: Tensor::from_floats([[0.1, 0.05, 0.2, 1.0]], &device),
//! };
//! let prediction = model.predict(input);
//! let p: f32 = prediction.p_dc.into_scalar();
//! assert!((0.0..=1.0).contains(&p));
//! ```

#![warn(missing_docs)]

mod checkpoint;
mod config;
mod heads;
mod inference;
mod input;
mod loss;
mod ponnet;
mod predict;
mod preset;
mod schedule;
mod streams;

pub use checkpoint::{CONFIG_METADATA_KEY, CheckpointError, read_config, reference_key_map};
pub use config::{
    AttentionKind, CollisionHeads, FusionKind, InvalidConfig, Modality, PonNetConfig,
};
pub use heads::{
    AnyHead, HEAD_HIDDEN, Heads, HeadsOutput, PRIVILEGED_OUTPUTS, PerTypeHeads, PrivilegedHeads,
    PrivilegedOutput,
};
pub use inference::InferencePonNet;
pub use input::{
    InvolvedTargets, PRIVILEGED_SCALES, PonNetInput, PonNetTargets, PrivilegedTargets,
};
pub use loss::{PonNetLoss, cross_entropy, privileged_loss};
pub use ponnet::{PonNet, PonNetOutput};
pub use predict::Prediction;
pub use preset::{Preset, UnknownPreset};
pub use streams::{
    AttendedStream, BackbonePair, Backbones, ConcatFusion, Fusion, PlainStream, Streams,
    StreamsOutput, TwoStreams,
};
