//! The attention branch of ABN (Fukui et al. 2019) as PonNet uses it, one per modality.

use burn::config::Config;
use burn::module::{Module, Param};
use burn::nn::PaddingConfig2d;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::tensor::activation::sigmoid;
use burn::tensor::{Device, Tensor};
use ponnet_resnet::{
    BatchNorm, BatchNormConfig, Folded, Fused, NoNorm, Norm, conv_bn, conv_forward, fold_conv_bn,
    global_avg_pool,
};

fn conv(channels: [usize; 2], kernel: usize, device: &Device) -> Conv2d {
    let p = kernel / 2;
    Conv2dConfig::new(channels, [kernel, kernel])
        .with_padding(PaddingConfig2d::Explicit(p, p, p, p))
        .with_bias(false)
        .init(device)
}

/// A 1×1 convolution `k → k` initialised to the identity: each class's logit starts as the
/// pooled value of its own channel of `h`. With PyTorch's random initialisation both columns
/// often favour one class; `h` is non-negative (a ReLU), so the branch then answers that
/// class for every input and, in 3 of 6 trials on the simulated benchmark, never recovered
/// (its accuracy stuck at the minority rate).
fn identity_conv(k: usize, device: &Device) -> Conv2d {
    let mut c = conv([k, k], 1, device);
    let eye: Tensor<2> = Tensor::eye(k, device);
    c.weight = Param::from_tensor(eye.reshape([k, k, 1, 1]));
    c
}

/// A full pre-activation residual block (He et al. 2016), stride 1, width preserved:
/// `y = x + conv2(relu(bn2(conv1(relu(bn1(x))))))`. `bn1` follows a residual sum and a
/// ReLU sits between it and `conv1`, so it stays a BatchNorm in the folded block.
#[derive(Module, Debug)]
pub struct PreActBlock<N: Norm = BatchNorm> {
    /// BN before `conv1`.
    pub bn1: BatchNorm,
    /// First 3×3 convolution.
    pub conv1: Conv2d,
    /// BN before `conv2`.
    pub bn2: N,
    /// Second 3×3 convolution.
    pub conv2: Conv2d,
    /// What follows `conv2`: no norm ([`NoNorm`]); in the folded block a [`Folded`] that
    /// holds `conv2`'s kernels transformed once, as every other folded convolution does.
    pub after_conv2: N::Bare,
}

impl PreActBlock {
    /// A block of `channels` → `channels`.
    pub fn new(channels: usize, device: &Device) -> Self {
        Self {
            bn1: BatchNormConfig::new(channels).init(device),
            conv1: conv([channels, channels], 3, device),
            bn2: BatchNormConfig::new(channels).init(device),
            conv2: conv([channels, channels], 3, device),
            after_conv2: NoNorm::default(),
        }
    }

    /// The block with `bn2` folded into `conv1` (inference only).
    pub fn fold_batch_norm(self) -> PreActBlock<Folded> {
        let conv1 = fold_conv_bn(self.conv1, &self.bn2);
        PreActBlock {
            bn1: self.bn1,
            bn2: Folded::of(&conv1),
            conv1,
            after_conv2: Folded::of(&self.conv2),
            conv2: self.conv2,
        }
    }
}

impl<N: Norm> PreActBlock<N> {
    /// `[B, C, H, W]` → `[B, C, H, W]`.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let h = self.bn1.forward_act(x.clone(), Fused::relu());
        let h = conv_bn(&self.conv1, &self.bn2, h, Fused::relu());
        conv_bn(&self.conv2, &self.after_conv2, h, Fused::residual(x))
    }
}

/// Configuration of an [`AttentionBranch`].
#[derive(Config, Debug)]
pub struct AttentionBranchConfig {
    /// Channels of the feature map `f` (256 after ResNet-18's layer3, 1024 for ResNet-50).
    #[config(default = 256)]
    pub channels: usize,
    /// Classes of the branch output (2: NDC / DC).
    #[config(default = 2)]
    pub num_classes: usize,
    /// Pre-activation residual blocks before the attention head.
    #[config(default = 3)]
    pub blocks: usize,
}

/// What an attention branch gives: its own logits, the attention map and the re-weighted
/// features passed on to the perception branch.
#[derive(Debug, Clone)]
pub struct AttentionOutput {
    /// Branch logits `GAP(att_conv2(h))`, trained with the branch loss `J_k`. `[B, 2]`
    pub logits: Tensor<2>,
    /// Attention map `a_k = sigmoid(bn_att3(att_conv3(h)))`. `[B, 1, H, W]`
    pub map: Tensor<4>,
    /// Weighted features `w_k = (1 + a_k) ⊙ f_k` (paper's attention mechanism). `[B, C, H, W]`
    pub weighted: Tensor<4>,
}

/// ABN's attention branch: three pre-activation blocks, then
/// `h = relu(bn_att2(att_conv(bn_att(·))))` feeding both the branch logits and the map.
/// `N`: [`BatchNorm`] (trainable) or [`Folded`] ([`AttentionBranch::fold_batch_norm`]).
#[derive(Module, Debug)]
pub struct AttentionBranch<N: Norm = BatchNorm> {
    /// The three pre-activation residual blocks.
    pub blocks: Vec<PreActBlock<N>>,
    /// BN before `att_conv`; it follows a residual sum and stays a BatchNorm in the folded
    /// branch (one pass over the small `[B, C, S/16, S/16]` map).
    pub bn_att: BatchNorm,
    /// 1×1 conv C → classes.
    pub att_conv: Conv2d,
    /// BN after `att_conv`.
    pub bn_att2: N,
    /// 1×1 conv classes → classes, then GAP: the branch logits.
    pub att_conv2: Conv2d,
    /// 3×3 conv classes → 1: the attention map before BN and sigmoid.
    pub att_conv3: Conv2d,
    /// BN of the map.
    pub bn_att3: N,
}

impl AttentionBranchConfig {
    /// Builds the branch with PyTorch's default initialisation of conv weights.
    pub fn init(&self, device: &Device) -> AttentionBranch {
        let (c, k) = (self.channels, self.num_classes);
        AttentionBranch {
            blocks: (0..self.blocks)
                .map(|_| PreActBlock::new(c, device))
                .collect(),
            bn_att: BatchNormConfig::new(c).init(device),
            att_conv: conv([c, k], 1, device),
            bn_att2: BatchNormConfig::new(k).init(device),
            att_conv2: identity_conv(k, device),
            att_conv3: conv([k, 1], 3, device),
            bn_att3: BatchNormConfig::new(1).init(device),
        }
    }
}

impl AttentionBranch {
    /// The same branch with every foldable BatchNorm folded into a convolution (inference
    /// only): `bn2` of each block, `bn_att2` into `att_conv`, `bn_att3` into `att_conv3`.
    pub fn fold_batch_norm(self) -> AttentionBranch<Folded> {
        let att_conv = fold_conv_bn(self.att_conv, &self.bn_att2);
        let att_conv3 = fold_conv_bn(self.att_conv3, &self.bn_att3);
        AttentionBranch {
            blocks: self
                .blocks
                .into_iter()
                .map(PreActBlock::fold_batch_norm)
                .collect(),
            bn_att: self.bn_att,
            bn_att2: Folded::of(&att_conv),
            att_conv,
            att_conv2: self.att_conv2,
            bn_att3: Folded::of(&att_conv3),
            att_conv3,
        }
    }
}

impl<N: Norm> AttentionBranch<N> {
    /// `f` `[B, C, S/16, S/16]` (layer3 of an `S × S` input) → logits `[B, 2]`, map
    /// `[B, 1, S/16, S/16]`, weighted features.
    pub fn forward(&self, f: Tensor<4>) -> AttentionOutput {
        let mut x = f.clone();
        for block in &self.blocks {
            x = block.forward(x);
        }
        let h = conv_bn(
            &self.att_conv,
            &self.bn_att2,
            self.bn_att.forward(x),
            Fused::relu(),
        ); // [B, 2, H, W]
        let pre_map = conv_bn(&self.att_conv3, &self.bn_att3, h.clone(), Fused::none()); // [B, 1, H, W]
        let logits = global_avg_pool(conv_forward(&self.att_conv2, h, Fused::none())); // [B, 2]
        let map = sigmoid(pre_map); // [B, 1, H, W]
        let weighted = f * (map.clone() + 1.0); // broadcast over channels
        AttentionOutput {
            logits,
            map,
            weighted,
        }
    }
}

#[cfg(test)]
mod tests {
    use burn::tensor::{Distribution, Tensor, TensorData};

    use super::*;

    fn host<const D: usize>(t: Tensor<D>) -> Vec<f32> {
        t.into_data().try_to_vec().unwrap()
    }

    /// The folded branch's map and weighted features (and logits, where `logits`) are the
    /// plain branch's to 1e-4 relative.
    fn assert_folding_kept(plain: AttentionOutput, folded: AttentionOutput, logits: bool) {
        let mut pairs = vec![
            (host(plain.map), host(folded.map)),
            (host(plain.weighted), host(folded.weighted)),
        ];
        if logits {
            pairs.push((host(plain.logits), host(folded.logits)));
        }
        for (a, b) in pairs {
            for (x, y) in a.iter().zip(&b) {
                assert!((x - y).abs() <= 1e-4 * x.abs().max(1.0), "{x} vs {y}");
            }
        }
    }

    #[test]
    fn the_branch_keeps_the_map_size_and_weights_by_one_plus_the_map() {
        let device = Device::flex();
        let branch = AttentionBranchConfig::new().with_channels(8).init(&device);
        let f = Tensor::<4>::random([2, 8, 5, 7], Distribution::Normal(0.0, 1.0), &device);
        let out = branch.forward(f.clone());
        assert_eq!(out.logits.dims(), [2, 2]);
        assert_eq!(out.map.dims(), [2, 1, 5, 7]);
        assert_eq!(out.weighted.dims(), [2, 8, 5, 7]);
        let map = host(out.map.clone());
        assert!(map.iter().all(|a| (0.0..=1.0).contains(a)), "a sigmoid map");
        // w = (1 + a) ⊙ f, the map broadcast over channels.
        let want = host(f * (out.map + 1.0));
        for (w, v) in host(out.weighted).iter().zip(&want) {
            assert!((w - v).abs() <= 1e-6 * v.abs().max(1.0));
        }
    }

    #[test]
    fn folding_a_fresh_branch_keeps_its_outputs() {
        let device = Device::flex();
        let branch = AttentionBranchConfig::new().with_channels(8).init(&device);
        let f = Tensor::<4>::from_data(
            TensorData::new(
                (0..2 * 8 * 4 * 4)
                    .map(|i| (i % 13) as f32 / 6.0 - 1.0)
                    .collect(),
                [2, 8, 4, 4],
            ),
            &device,
        );
        let plain = branch.forward(f.clone());
        let folded = branch.fold_batch_norm().forward(f);
        assert_folding_kept(plain, folded, true);
    }

    #[test]
    fn a_folded_wide_branch_transforms_both_block_kernels_once_and_keeps_its_outputs() {
        // 16 channels: the smallest width whose 3×3 convolutions take Winograd's path.
        let device = Device::flex();
        let branch = AttentionBranchConfig::new().with_channels(16).init(&device);
        let f = Tensor::<4>::random([1, 16, 6, 6], Distribution::Normal(0.0, 1.0), &device);
        let plain = branch.forward(f.clone());
        let folded = branch.fold_batch_norm();
        for block in &folded.blocks {
            assert!(block.bn2.holds_kernels(), "conv1's kernels transformed");
            assert!(
                block.after_conv2.holds_kernels(),
                "conv2's kernels transformed"
            );
        }
        assert_folding_kept(plain, folded.forward(f), false);
    }
}
