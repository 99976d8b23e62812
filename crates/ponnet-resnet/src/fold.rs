//! Inference-time folding of BatchNorm into the neighbouring convolution.
//!
//! In evaluation a BatchNorm is a per-channel affine map `y = s·x + t`. Folded into the
//! convolution before it (`W' = s·W`, `b' = s·b + t`), the network computes the same function with
//! one pass over the activations fewer per layer. A folded network is its own type,
//! `ResNet<Folded>` ([`crate::norm`]), for inference only: it has no BatchNorm to train and
//! no torchvision saving (its convolutions carry biases torchvision's do not). A folded unit
//! is one fused pass of [`ponnet_ops::conv2d`] ([`crate::conv_bn`]).

use burn::module::Param;
use burn::nn::conv::Conv2d;

use crate::batch_norm::BatchNorm;
use crate::block::{BasicBlock, Bottleneck, Downsample, ResidualBlock};
use crate::norm::Folded;
use crate::resnet::ResNet;

/// `bn(conv(x))` as one convolution: `W' = s·W`, `b' = s·b + t`.
///
/// Uses the running statistics, so the result equals the evaluation-mode composition.
pub fn fold_conv_bn(mut conv: Conv2d, bn: &BatchNorm) -> Conv2d {
    let (scale, shift) = bn.affine(); // [C_out]
    let weight = conv.weight.val().inner(); // [C_out, C_in, k, k]
    let [co, ..] = weight.dims();
    let weight = weight * scale.clone().reshape([co, 1, 1, 1]);
    let bias = match &conv.bias {
        Some(b) => b.val().inner() * scale + shift,
        None => shift,
    };
    conv.weight = Param::from_tensor(weight);
    conv.bias = Some(Param::from_tensor(bias));
    conv
}

impl Downsample {
    /// The projection with its BN folded into the 1×1 convolution.
    pub fn fold_batch_norm(self) -> Downsample<Folded> {
        let conv = fold_conv_bn(self.conv, &self.bn);
        Downsample {
            bn: Folded::of(&conv),
            conv,
        }
    }
}

impl BasicBlock {
    /// The block with `bn1` folded into `conv1`, `bn2` into `conv2` and the shortcut's BN
    /// into its convolution.
    pub fn fold_batch_norm(self) -> BasicBlock<Folded> {
        let conv1 = fold_conv_bn(self.conv1, &self.bn1);
        let conv2 = fold_conv_bn(self.conv2, &self.bn2);
        BasicBlock {
            bn1: Folded::of(&conv1),
            conv1,
            bn2: Folded::of(&conv2),
            conv2,
            downsample: self.downsample.map(Downsample::fold_batch_norm),
        }
    }
}

impl Bottleneck {
    /// The block with each BN folded into the convolution before it (shortcut included).
    pub fn fold_batch_norm(self) -> Bottleneck<Folded> {
        let conv1 = fold_conv_bn(self.conv1, &self.bn1);
        let conv2 = fold_conv_bn(self.conv2, &self.bn2);
        let conv3 = fold_conv_bn(self.conv3, &self.bn3);
        Bottleneck {
            bn1: Folded::of(&conv1),
            conv1,
            bn2: Folded::of(&conv2),
            conv2,
            bn3: Folded::of(&conv3),
            conv3,
            downsample: self.downsample.map(Downsample::fold_batch_norm),
        }
    }
}

impl ResidualBlock {
    /// The block with every BatchNorm folded into its convolution.
    pub fn fold_batch_norm(self) -> ResidualBlock<Folded> {
        match self {
            Self::Basic(b) => ResidualBlock::Basic(b.fold_batch_norm()),
            Self::Bottleneck(b) => ResidualBlock::Bottleneck(b.fold_batch_norm()),
        }
    }
}

impl ResNet {
    /// The same network in evaluation mode with every BatchNorm folded into its
    /// convolution, with its (RGB) running statistics: the inference-only type (see the
    /// module documentation). For the depth stream of a network with depth statistics, fold
    /// [`ResNet::depth_view`].
    pub fn fold_batch_norm(self) -> ResNet<Folded> {
        let layer = |blocks: Vec<ResidualBlock>| {
            blocks
                .into_iter()
                .map(ResidualBlock::fold_batch_norm)
                .collect()
        };
        let conv1 = fold_conv_bn(self.conv1, &self.bn1);
        ResNet {
            bn1: Folded::of(&conv1),
            conv1,
            maxpool: self.maxpool,
            layer1: layer(self.layer1),
            layer2: layer(self.layer2),
            layer3: layer(self.layer3),
            layer4: layer(self.layer4),
            fc: self.fc,
        }
    }
}

#[cfg(test)]
mod tests {
    use burn::tensor::{Device, Distribution, Tensor};

    use super::*;
    use crate::batch_norm::BatchNormConfig;
    use crate::resnet::{ResNetConfig, ResNetDepth};

    /// A BN with non-trivial running statistics and affine parameters.
    fn random_bn(c: usize, device: &Device) -> BatchNorm {
        let mut bn = BatchNormConfig::new(c).init(device);
        let u = |lo, hi| Tensor::<1>::random([c], Distribution::Uniform(lo, hi), device);
        bn.gamma = Param::from_tensor(u(0.5, 1.5));
        bn.beta = Param::from_tensor(u(-0.5, 0.5));
        bn.running_mean = burn::module::RunningState::new(u(-0.3, 0.3));
        bn.running_var = burn::module::RunningState::new(u(0.2, 2.0));
        bn
    }

    fn max_diff(a: Tensor<4>, b: Tensor<4>) -> f32 {
        (a - b).abs().max().into_scalar()
    }

    #[test]
    fn folding_after_a_conv_keeps_the_output() {
        let device = Device::flex();
        let conv = crate::block::conv([5, 7], 3, 2, 1, &device);
        let bn = random_bn(7, &device);
        let x = Tensor::<4>::random([2, 5, 9, 9], Distribution::Normal(0.0, 1.0), &device);
        let before = bn.forward(conv.forward(x.clone()));
        let conv = fold_conv_bn(conv, &bn);
        assert!(conv.bias.is_some());
        let after = conv.forward(x);
        assert!(max_diff(before, after) < 1e-5);
    }

    #[test]
    fn a_folded_resnet_computes_the_same_logits() {
        let device = Device::flex();
        for depth in [ResNetDepth::ResNet18, ResNetDepth::ResNet50] {
            let mut model = ResNetConfig::new(depth)
                .with_num_classes(Some(10))
                .init(&device);
            model.bn1 = random_bn(64, &device);
            let x = Tensor::<4>::random([1, 3, 32, 32], Distribution::Normal(0.0, 1.0), &device);
            let before: Tensor<2> = model.forward(x.clone());
            let model: ResNet<Folded> = model.fold_batch_norm();
            let after = model.forward(x);
            let diff: f32 = (before.clone() - after).abs().max().into_scalar();
            let scale: f32 = before.abs().max().into_scalar();
            assert!(
                diff <= 1e-5 * scale.max(1.0),
                "{depth:?}: {diff} vs {scale}"
            );
        }
    }
}
