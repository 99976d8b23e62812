//! ResNet in torchvision's layout, callable whole or as `pre` (conv1 … layer3) and
//! `post` (layer4), the split PonNet's attention branches sit in.

use burn::config::Config;
use burn::module::Module;
use burn::nn::conv::Conv2d;
use burn::nn::pool::{MaxPool2d, MaxPool2dConfig};
use burn::nn::{Linear, LinearConfig, PaddingConfig2d};
use burn::tensor::{Device, Tensor};

use crate::batch_norm::BatchNorm;
use crate::block::{BasicBlock, Bottleneck, ResidualBlock, bn, conv};
use crate::conv_bn::conv_bn;
use crate::norm::Norm;
use crate::stem_pool::max_pool_relu;
use ponnet_ops::Fused;

/// Which torchvision ResNet.
#[derive(Config, Debug, Copy, PartialEq, Eq)]
pub enum ResNetDepth {
    /// `resnet18`: BasicBlocks [2, 2, 2, 2], 512 features.
    ResNet18,
    /// `resnet50`: Bottlenecks [3, 4, 6, 3], 2048 features.
    ResNet50,
}

impl ResNetDepth {
    /// Blocks per layer.
    pub fn blocks(self) -> [usize; 4] {
        match self {
            Self::ResNet18 => [2, 2, 2, 2],
            Self::ResNet50 => [3, 4, 6, 3],
        }
    }

    /// Channels of the block output per layer (`layer3` output = `pre` output channels).
    pub fn widths(self) -> [usize; 4] {
        let e = self.expansion();
        [64 * e, 128 * e, 256 * e, 512 * e]
    }

    fn expansion(self) -> usize {
        match self {
            Self::ResNet18 => 1,
            Self::ResNet50 => Bottleneck::EXPANSION,
        }
    }

    /// Channels out of `pre` (layer3): 256 for ResNet-18, 1024 for ResNet-50.
    pub fn pre_channels(self) -> usize {
        self.widths()[2]
    }

    /// Channels out of `post` (layer4): 512 or 2048.
    pub fn features(self) -> usize {
        self.widths()[3]
    }
}

/// Configuration of a [`ResNet`].
#[derive(Config, Debug)]
pub struct ResNetConfig {
    /// Depth (18 or 50).
    pub depth: ResNetDepth,
    /// Input channels of `conv1`: 3 for RGB, 6 for the paper's RGBD early fusion.
    #[config(default = 3)]
    pub in_channels: usize,
    /// Classes of the `fc` classifier; `None` builds the backbone without it.
    #[config(default = "Some(1000)")]
    pub num_classes: Option<usize>,
}

/// torchvision's ResNet: `conv1 → bn1 → relu → maxpool → layer1..4 → avgpool → fc`.
///
/// `N` is the normalisation of every layer: [`BatchNorm`] (trainable, the default) or
/// [`crate::Folded`] (inference only, [`ResNet::fold_batch_norm`]).
#[derive(Module, Debug)]
pub struct ResNet<N: Norm = BatchNorm> {
    /// 7×7/2 stem convolution.
    pub conv1: Conv2d,
    /// BN of the stem.
    pub bn1: N,
    /// 3×3/2 max pool.
    pub maxpool: MaxPool2d,
    /// Stride-1 layer at 56² (224 input).
    pub layer1: Vec<ResidualBlock<N>>,
    /// Stride-2 layer at 28².
    pub layer2: Vec<ResidualBlock<N>>,
    /// Stride-2 layer at 14²; its output is PonNet's feature map `f`.
    pub layer3: Vec<ResidualBlock<N>>,
    /// Stride-2 layer at 7², the `post` stage.
    pub layer4: Vec<ResidualBlock<N>>,
    /// Classifier after global average pooling (absent in backbone-only use).
    pub fc: Option<Linear>,
}

impl ResNetConfig {
    /// ResNet-18 with torchvision's 1000-class head.
    pub fn resnet18() -> Self {
        Self::new(ResNetDepth::ResNet18)
    }

    /// ResNet-50 with torchvision's 1000-class head.
    pub fn resnet50() -> Self {
        Self::new(ResNetDepth::ResNet50)
    }

    /// Builds the network with torchvision's initialisation (Kaiming-normal convs, BN γ = 1).
    pub fn init(&self, device: &Device) -> ResNet {
        let depth = self.depth;
        let mut in_ch = 64;
        let mut layers = Vec::with_capacity(4);
        for (i, (&n, width)) in depth.blocks().iter().zip([64, 128, 256, 512]).enumerate() {
            let stride = if i == 0 { 1 } else { 2 };
            let blocks: Vec<ResidualBlock> = (0..n)
                .map(|j| {
                    let s = if j == 0 { stride } else { 1 };
                    let block = match depth {
                        ResNetDepth::ResNet18 => {
                            ResidualBlock::Basic(BasicBlock::new(in_ch, width, s, device))
                        }
                        ResNetDepth::ResNet50 => {
                            ResidualBlock::Bottleneck(Bottleneck::new(in_ch, width, s, device))
                        }
                    };
                    in_ch = width * depth.expansion();
                    block
                })
                .collect();
            layers.push(blocks);
        }
        let layer4 = layers.pop().unwrap_or_default();
        let layer3 = layers.pop().unwrap_or_default();
        let layer2 = layers.pop().unwrap_or_default();
        let layer1 = layers.pop().unwrap_or_default();
        ResNet {
            conv1: conv([self.in_channels, 64], 7, 2, 3, device),
            bn1: bn(64, device),
            maxpool: MaxPool2dConfig::new([3, 3])
                .with_strides([2, 2])
                .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
                .init(),
            layer1,
            layer2,
            layer3,
            layer4,
            fc: self
                .num_classes
                .map(|c| LinearConfig::new(depth.features(), c).init(device)),
        }
    }
}

fn run<N: Norm>(blocks: &[ResidualBlock<N>], mut x: Tensor<4>) -> Tensor<4> {
    for b in blocks {
        x = b.forward(x);
    }
    x
}

impl<N: Norm> ResNet<N> {
    /// `pre`: conv1 … layer3. `[B, C_in, H, W]` → `[B, 256, H/16, W/16]` (ResNet-18).
    pub fn forward_pre(&self, x: Tensor<4>) -> Tensor<4> {
        // The stem's ReLU is part of the max pool's pass (forward and backward).
        let x = conv_bn(&self.conv1, &self.bn1, x, Fused::none()); // [B, 64, H/2, W/2]
        let x = max_pool_relu(&self.maxpool, x); // [B, 64, H/4, W/4]
        let x = run(&self.layer1, x);
        let x = run(&self.layer2, x); // [B, 128, H/8, W/8]
        run(&self.layer3, x) // [B, 256, H/16, W/16]
    }

    /// `post`: layer4. `[B, 256, 14, 14]` → `[B, 512, 7, 7]` (ResNet-18).
    pub fn forward_post(&self, f: Tensor<4>) -> Tensor<4> {
        run(&self.layer4, f)
    }

    /// Global-average-pooled features after layer4: `[B, C_in, H, W]` → `[B, 512]`.
    pub fn forward_features(&self, x: Tensor<4>) -> Tensor<2> {
        global_avg_pool(self.forward_post(self.forward_pre(x)))
    }

    /// The full classifier: `[B, C_in, H, W]` → logits `[B, num_classes]`.
    ///
    /// Without an `fc` this returns the pooled features.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<2> {
        let features = self.forward_features(x);
        match &self.fc {
            Some(fc) => fc.forward(features),
            None => features,
        }
    }

    /// Input channels of `conv1`.
    pub fn in_channels(&self) -> usize {
        self.conv1.weight.dims()[1]
    }
}

/// Global average pooling `[B, C, H, W]` → `[B, C]`.
pub fn global_avg_pool(x: Tensor<4>) -> Tensor<2> {
    let [b, c, h, w] = x.dims();
    x.reshape([b, c, h * w]).mean_dim(2).reshape([b, c])
}
