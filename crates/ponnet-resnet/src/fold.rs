//! Inference-time folding of BatchNorm into the neighbouring convolution.
//!
//! In evaluation a BatchNorm is a per-channel affine map `y = s·x + t`. Folded into the
//! convolution before it (`W' = s·W`, `b' = s·b + t`) or, for a 1×1 unpadded convolution,
//! the one after it (`W' = W·s`, `b' = b + W·t`), the network computes the same function with
//! one pass over the activations fewer per layer. A folded model is for inference only: it
//! cannot be trained (the BatchNorm is gone) nor saved in torchvision's layout (the
//! convolutions carry biases torchvision's do not). A folded unit is one fused pass of
//! [`ponnet_ops::conv2d`] ([`crate::conv_bn`]).

use burn::module::Param;
use burn::nn::PaddingConfig2d;
use burn::nn::conv::Conv2d;
use burn::tensor::Tensor;

use crate::batch_norm::BatchNorm;
use crate::block::{BasicBlock, Bottleneck, ResidualBlock};
use crate::resnet::ResNet;

/// Folds `bn(conv(x))` into `conv` and turns `bn` into the identity.
///
/// Uses the running statistics, so the result equals the evaluation-mode composition.
pub fn fold_conv_bn(conv: &mut Conv2d, bn: &mut BatchNorm) {
    if bn.folded {
        return;
    }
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
    bn.folded = true;
}

/// Folds `conv(bn(x))` into `conv` when `conv` is 1×1, stride-independent and unpadded
/// (where a padded border would see `t` instead of 0 the fold would not be exact).
///
/// Returns whether it folded; `bn` is the identity afterwards only then.
pub fn fold_bn_conv(bn: &mut BatchNorm, conv: &mut Conv2d) -> bool {
    if bn.folded {
        return true;
    }
    let unpadded = match &conv.padding {
        PaddingConfig2d::Valid => true,
        PaddingConfig2d::Explicit(a, b, c, d) => [a, b, c, d].iter().all(|p| **p == 0),
        PaddingConfig2d::Same => false,
    };
    if conv.kernel_size != [1, 1] || conv.groups != 1 || !unpadded {
        return false;
    }
    let (scale, shift) = bn.affine(); // [C_in]
    let weight = conv.weight.val().inner(); // [C_out, C_in, 1, 1]
    let [co, ci, ..] = weight.dims();
    let w2: Tensor<2> = weight.clone().reshape([co, ci]);
    let extra = w2.matmul(shift.reshape([ci, 1])).reshape([co]); // Σ_ci W·t
    let weight = weight * scale.reshape([1, ci, 1, 1]);
    let bias = match &conv.bias {
        Some(b) => b.val().inner() + extra,
        None => extra,
    };
    conv.weight = Param::from_tensor(weight);
    conv.bias = Some(Param::from_tensor(bias));
    bn.folded = true;
    true
}

/// The error of saving a folded (inference-only) network.
pub fn folded_save_error(path: &std::path::Path) -> crate::WeightsError {
    crate::WeightsError::Write {
        path: path.to_path_buf(),
        message: "the model's BatchNorms are folded into its convolutions (an inference-only \
                  model); save the model before calling fold_batch_norm"
            .into(),
    }
}

impl BasicBlock {
    /// Folds `bn1` into `conv1`, `bn2` into `conv2` and the shortcut's BN into its conv.
    pub fn fold_batch_norm(&mut self) {
        fold_conv_bn(&mut self.conv1, &mut self.bn1);
        fold_conv_bn(&mut self.conv2, &mut self.bn2);
        if let Some(d) = &mut self.downsample {
            d.fold_batch_norm();
        }
    }
}

impl crate::block::Downsample {
    /// Folds the BN into the 1×1 projection.
    pub fn fold_batch_norm(&mut self) {
        fold_conv_bn(&mut self.conv, &mut self.bn);
    }
}

impl Bottleneck {
    /// Folds each BN into the convolution before it (shortcut included).
    pub fn fold_batch_norm(&mut self) {
        fold_conv_bn(&mut self.conv1, &mut self.bn1);
        fold_conv_bn(&mut self.conv2, &mut self.bn2);
        fold_conv_bn(&mut self.conv3, &mut self.bn3);
        if let Some(d) = &mut self.downsample {
            d.fold_batch_norm();
        }
    }
}

impl ResNet {
    /// The same network in evaluation mode with every BatchNorm folded into its convolution:
    /// inference only (see the module documentation).
    pub fn fold_batch_norm(mut self) -> Self {
        fold_conv_bn(&mut self.conv1, &mut self.bn1);
        for block in self.blocks_mut() {
            match block {
                ResidualBlock::Basic(b) => b.fold_batch_norm(),
                ResidualBlock::Bottleneck(b) => b.fold_batch_norm(),
            }
        }
        self
    }

    /// Whether any BatchNorm of this network was folded (then it is inference-only).
    pub fn is_folded(&self) -> bool {
        self.bn1.folded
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
        let mut conv = crate::block::conv([5, 7], 3, 2, 1, &device);
        let mut bn = random_bn(7, &device);
        let x = Tensor::<4>::random([2, 5, 9, 9], Distribution::Normal(0.0, 1.0), &device);
        let before = bn.forward(conv.forward(x.clone()));
        fold_conv_bn(&mut conv, &mut bn);
        assert!(bn.folded && conv.bias.is_some());
        let after = bn.forward(conv.forward(x));
        assert!(max_diff(before, after) < 1e-5);
    }

    #[test]
    fn folding_before_a_1x1_conv_keeps_the_output_and_refuses_padded_kernels() {
        let device = Device::flex();
        let mut conv = crate::block::conv([6, 2], 1, 1, 0, &device);
        let mut bn = random_bn(6, &device);
        let x = Tensor::<4>::random([2, 6, 5, 5], Distribution::Normal(0.0, 1.0), &device);
        let before = conv.forward(bn.forward(x.clone()));
        assert!(fold_bn_conv(&mut bn, &mut conv));
        let after = conv.forward(bn.forward(x));
        assert!(max_diff(before, after) < 1e-5);

        let mut padded = crate::block::conv([6, 2], 3, 1, 1, &device);
        let mut bn = random_bn(6, &device);
        assert!(!fold_bn_conv(&mut bn, &mut padded));
        assert!(!bn.folded);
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
            let model = model.fold_batch_norm();
            assert!(model.is_folded());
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
