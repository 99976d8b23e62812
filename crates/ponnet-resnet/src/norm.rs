//! The normalisation slot of a layer: a trained [`BatchNorm`], or [`Folded`] once its affine
//! map is part of the neighbouring convolution ([`crate::fold`]); [`NoNorm`] for a
//! convolution that has none (which folds to a [`Folded`] all the same: its kernels).
//!
//! Every network type is generic over it (`ResNet<N = BatchNorm>`, …): one forward path,
//! and the folded (inference-only) network is its own type, `ResNet<Folded>`, with no
//! training, statistics or saving API.

use burn::module::{Module, ModuleDisplay};
use burn::nn::conv::Conv2d;
use burn::tensor::{Device, Tensor};
use ponnet_ops::Fused;

use crate::batch_norm::BatchNorm;
use crate::conv_bn::{conv_forward, conv_forward_transformed, conv_options};

/// What a layer applies to a convolution's output (or, before a 1×1 convolution, to its
/// input).
pub trait Norm: Module + ModuleDisplay + core::fmt::Debug + Sync {
    /// The slot of a convolution with no norm after it, in this form of the network:
    /// [`NoNorm`] where the norm is a [`BatchNorm`], [`Folded`] (kernels transformed once)
    /// in a folded network.
    type Bare: Norm;

    /// `norm(conv(x))`, then `then` (residual, ReLU).
    fn conv_norm(&self, conv: &Conv2d, x: Tensor<4>, then: Fused<4>) -> Tensor<4>;

    /// `norm(x)`, then `then`; by default (a slot that normalises nothing) `then` alone.
    fn norm_act(&self, x: Tensor<4>, then: Fused<4>) -> Tensor<4> {
        then.apply(x)
    }

    /// Whether a forward on `device` normalises with batch statistics (and updates the
    /// running ones); by default no (no statistics).
    fn uses_batch_statistics(&self, _device: &Device) -> bool {
        false
    }

    /// Whether the layer keeps a second (depth-stream) set of running statistics; by
    /// default no.
    fn has_depth_statistics(&self) -> bool {
        false
    }

    /// Makes the depth-stream statistics the running ones (see
    /// [`crate::stream_statistics`]); nothing without them (the default).
    fn use_depth_statistics(&mut self) {}
}

impl Norm for BatchNorm {
    type Bare = NoNorm;

    fn conv_norm(&self, conv: &Conv2d, x: Tensor<4>, then: Fused<4>) -> Tensor<4> {
        self.forward_act(conv_forward(conv, x, Fused::none()), then)
    }

    fn norm_act(&self, x: Tensor<4>, then: Fused<4>) -> Tensor<4> {
        self.forward_act(x, then)
    }

    fn uses_batch_statistics(&self, device: &Device) -> bool {
        BatchNorm::uses_batch_statistics(self, device)
    }

    fn has_depth_statistics(&self) -> bool {
        self.running_mean_depth.is_some()
    }

    fn use_depth_statistics(&mut self) {
        if let (Some(mean), Some(var)) = (
            self.running_mean_depth.take(),
            self.running_var_depth.take(),
        ) {
            self.running_mean = mean;
            self.running_var = var;
        }
    }
}

/// A BatchNorm folded into its convolution: the identity, so the unit is one fused
/// convolution (bias, residual and ReLU in its output loop on Flex).
///
/// A folded network has no saving API (its convolutions carry biases torchvision's
/// layout does not):
///
/// ```compile_fail
/// use burn::tensor::Device;
/// use ponnet_resnet::ResNetConfig;
///
/// let folded = ResNetConfig::resnet18().init(&Device::flex()).fold_batch_norm();
/// folded.save_torchvision("resnet18.safetensors".as_ref()); // ResNet<Folded>: no such method
/// ```
#[derive(Module, Debug)]
pub struct Folded {
    /// The folded convolution's kernels transformed once for Winograd's path
    /// ([`ponnet_ops::transform_kernels`]: a 3×3 stride-1 convolution on Flex), so that
    /// no forward transforms them again; `None` where no forward would read them. A
    /// constant of the module (no parameter: a `ModuleMapper` does not reach it), so a walk
    /// that changes the folded weights must fold again.
    kernels: Option<Tensor<3>>,
}

impl Folded {
    /// The slot of `conv` once a BatchNorm is folded into it (`conv` is the folded
    /// convolution, whose weights no longer change).
    pub fn of(conv: &Conv2d) -> Self {
        let kernels = conv_options(conv)
            .and_then(|options| ponnet_ops::transform_kernels(&conv.weight.val(), &options));
        Self { kernels }
    }

    /// Whether the slot holds its convolution's transformed kernels (a forward on Flex of a
    /// 3×3 stride-1 convolution with at least 16 channels reads them).
    pub fn holds_kernels(&self) -> bool {
        self.kernels.is_some()
    }
}

impl Norm for Folded {
    type Bare = Folded;

    fn conv_norm(&self, conv: &Conv2d, x: Tensor<4>, then: Fused<4>) -> Tensor<4> {
        match &self.kernels {
            Some(kernels) => conv_forward_transformed(conv, kernels.clone(), x, then),
            None => conv_forward(conv, x, then),
        }
    }
}

/// No norm: the slot of a convolution whose output goes on as it is (the second
/// convolution of a pre-activation block). It holds nothing, so a trainable network's
/// records and checkpoints are those of the network without it.
#[derive(Module, Debug, Default)]
pub struct NoNorm {}

impl Norm for NoNorm {
    type Bare = NoNorm;

    fn conv_norm(&self, conv: &Conv2d, x: Tensor<4>, then: Fused<4>) -> Tensor<4> {
        conv_forward(conv, x, then)
    }
}
