//! The unit every layer is built of: a convolution, its BatchNorm, optionally a residual sum
//! and a ReLU, computed through the project's ops ([`ponnet_ops::conv2d`]) on every device.
//!
//! With the BatchNorm folded into the convolution ([`crate::fold`], [`Folded`]) the unit is
//! one fused pass (bias, residual and ReLU applied in the convolution's own output loop on
//! Flex).

use burn::backend::ops::ConvOptions;
use burn::nn::PaddingConfig2d;
use burn::nn::conv::Conv2d;
use burn::tensor::Tensor;
use ponnet_ops::Fused;

#[cfg(doc)]
use crate::norm::Folded;
use crate::norm::Norm;

/// Burn's options of `conv` (asymmetric explicit padding as `(begin, end)` pairs); `None`
/// for `Same` padding, which depends on the input's size.
pub(crate) fn conv_options(conv: &Conv2d) -> Option<ConvOptions<2>> {
    let padding = match &conv.padding {
        PaddingConfig2d::Valid => [(0, 0), (0, 0)],
        PaddingConfig2d::Explicit(top, left, bottom, right) => [(*top, *bottom), (*left, *right)],
        PaddingConfig2d::Same => return None,
    };
    Some(ConvOptions {
        stride: conv.stride,
        padding,
        dilation: conv.dilation,
        groups: conv.groups,
    })
}

/// `conv(x)`, then `then` (residual, ReLU).
pub fn conv_forward(conv: &Conv2d, x: Tensor<4>, then: Fused<4>) -> Tensor<4> {
    let Some(options) = conv_options(conv) else {
        // `Same` padding: Burn's module computes it from the input size.
        return then.apply(conv.forward(x));
    };
    let bias = conv.bias.as_ref().map(|b| b.val());
    ponnet_ops::conv2d(x, conv.weight.val(), bias, options, then)
}

/// [`conv_forward`] with `kernels` = [`ponnet_ops::transform_kernels`] of `conv`'s weight.
pub fn conv_forward_transformed(
    conv: &Conv2d,
    kernels: Tensor<3>,
    x: Tensor<4>,
    then: Fused<4>,
) -> Tensor<4> {
    let Some(options) = conv_options(conv) else {
        return conv_forward(conv, x, then);
    };
    let bias = conv.bias.as_ref().map(|b| b.val());
    ponnet_ops::conv2d_transformed(x, conv.weight.val(), kernels, bias, options, then)
}

/// `norm(conv(x))`, then `then`: one fused convolution once the norm is [`Folded`].
pub fn conv_bn<N: Norm>(conv: &Conv2d, norm: &N, x: Tensor<4>, then: Fused<4>) -> Tensor<4> {
    norm.conv_norm(conv, x, then)
}
