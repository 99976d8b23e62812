//! torchvision's residual blocks: `BasicBlock` (ResNet-18/34) and `Bottleneck` (ResNet-50+).

use burn::module::Module;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{Initializer, PaddingConfig2d};
use burn::tensor::{Device, Tensor};

use crate::batch_norm::{BatchNorm, BatchNormConfig};
use crate::conv_bn::conv_bn;
use crate::norm::Norm;
use ponnet_ops::Fused;

/// torchvision's conv initialisation: Kaiming normal, fan-out, ReLU gain, no bias.
pub(crate) fn conv(
    channels: [usize; 2],
    kernel: usize,
    stride: usize,
    padding: usize,
    device: &Device,
) -> Conv2d {
    Conv2dConfig::new(channels, [kernel, kernel])
        .with_stride([stride, stride])
        .with_padding(PaddingConfig2d::Explicit(
            padding, padding, padding, padding,
        ))
        .with_bias(false)
        .with_initializer(Initializer::KaimingNormal {
            gain: 2f64.sqrt(),
            fan_out_only: true,
        })
        .init(device)
}

pub(crate) fn bn(channels: usize, device: &Device) -> BatchNorm {
    BatchNormConfig::new(channels).init(device)
}

/// The shortcut projection `conv1x1/stride + BN` (torchvision `downsample.0`, `downsample.1`).
#[derive(Module, Debug)]
pub struct Downsample<N: Norm = BatchNorm> {
    /// 1×1 projection convolution (`downsample.0`).
    pub conv: Conv2d,
    /// Its BatchNorm (`downsample.1`).
    pub bn: N,
}

impl Downsample {
    fn new(channels: [usize; 2], stride: usize, device: &Device) -> Self {
        Self {
            conv: conv(channels, 1, stride, 0, device),
            bn: bn(channels[1], device),
        }
    }
}

impl<N: Norm> Downsample<N> {
    /// `[B, C_in, H, W]` → `[B, C_out, H/s, W/s]`.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        conv_bn(&self.conv, &self.bn, x, Fused::none())
    }
}

/// The residual branch's input: projected when the block changes shape, else `x` itself.
fn shortcut<N: Norm>(downsample: Option<&Downsample<N>>, x: &Tensor<4>) -> Tensor<4> {
    match downsample {
        Some(d) => d.forward(x.clone()),
        None => x.clone(),
    }
}

/// Two 3×3 convolutions with a residual connection (expansion 1).
#[derive(Module, Debug)]
pub struct BasicBlock<N: Norm = BatchNorm> {
    /// First 3×3 convolution, carries the stride.
    pub conv1: Conv2d,
    /// BN after `conv1`.
    pub bn1: N,
    /// Second 3×3 convolution.
    pub conv2: Conv2d,
    /// BN after `conv2`.
    pub bn2: N,
    /// Projection of the shortcut when the shape changes.
    pub downsample: Option<Downsample<N>>,
}

impl BasicBlock {
    /// A block from `in_channels` to `out_channels` with the given stride.
    pub fn new(in_channels: usize, out_channels: usize, stride: usize, device: &Device) -> Self {
        let downsample = (stride != 1 || in_channels != out_channels)
            .then(|| Downsample::new([in_channels, out_channels], stride, device));
        Self {
            conv1: conv([in_channels, out_channels], 3, stride, 1, device),
            bn1: bn(out_channels, device),
            conv2: conv([out_channels, out_channels], 3, 1, 1, device),
            bn2: bn(out_channels, device),
            downsample,
        }
    }
}

impl<N: Norm> BasicBlock<N> {
    /// `relu(bn2(conv2(relu(bn1(conv1 x)))) + shortcut(x))`.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let identity = shortcut(self.downsample.as_ref(), &x);
        let out = conv_bn(&self.conv1, &self.bn1, x, Fused::relu());
        conv_bn(&self.conv2, &self.bn2, out, Fused::residual_relu(identity))
    }
}

/// 1×1 → 3×3 (strided, torchvision "v1.5") → 1×1 ×4 with a residual connection.
#[derive(Module, Debug)]
pub struct Bottleneck<N: Norm = BatchNorm> {
    /// 1×1 reduction.
    pub conv1: Conv2d,
    /// BN after `conv1`.
    pub bn1: N,
    /// 3×3 convolution, carries the stride.
    pub conv2: Conv2d,
    /// BN after `conv2`.
    pub bn2: N,
    /// 1×1 expansion to 4× the width.
    pub conv3: Conv2d,
    /// BN after `conv3`.
    pub bn3: N,
    /// Projection of the shortcut when the shape changes.
    pub downsample: Option<Downsample<N>>,
}

impl Bottleneck {
    /// Output width = 4 × `width`.
    pub const EXPANSION: usize = 4;

    /// A block from `in_channels` to `4·width` with the given stride.
    pub fn new(in_channels: usize, width: usize, stride: usize, device: &Device) -> Self {
        let out = width * Self::EXPANSION;
        let downsample = (stride != 1 || in_channels != out)
            .then(|| Downsample::new([in_channels, out], stride, device));
        Self {
            conv1: conv([in_channels, width], 1, 1, 0, device),
            bn1: bn(width, device),
            conv2: conv([width, width], 3, stride, 1, device),
            bn2: bn(width, device),
            conv3: conv([width, out], 1, 1, 0, device),
            bn3: bn(out, device),
            downsample,
        }
    }
}

impl<N: Norm> Bottleneck<N> {
    /// The bottleneck residual function plus the shortcut, then ReLU.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let identity = shortcut(self.downsample.as_ref(), &x);
        let out = conv_bn(&self.conv1, &self.bn1, x, Fused::relu());
        let out = conv_bn(&self.conv2, &self.bn2, out, Fused::relu());
        conv_bn(&self.conv3, &self.bn3, out, Fused::residual_relu(identity))
    }
}

/// One residual block of either kind; a layer is a `Vec` of these.
#[derive(Module, Debug)]
pub enum ResidualBlock<N: Norm = BatchNorm> {
    /// ResNet-18/34 block.
    Basic(BasicBlock<N>),
    /// ResNet-50+ block.
    Bottleneck(Bottleneck<N>),
}

impl<N: Norm> ResidualBlock<N> {
    /// Runs the block.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        match self {
            Self::Basic(b) => b.forward(x),
            Self::Bottleneck(b) => b.forward(x),
        }
    }
}
