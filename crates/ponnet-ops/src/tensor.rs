//! The tensor-level calls: one function per op for every device, routed to the extension on
//! Flex and to Burn's own ops elsewhere (an extension called on an unlisted backend panics).

use std::cell::Cell;

use burn::backend::ops::ConvOptions;
use burn::backend::{Dispatch, DispatchDevice};
use burn::tensor::activation::relu;
use burn::tensor::ops::MaxPoolOptions;
use burn::tensor::{Device, Tensor};

use crate::adam::AdamStep;
use crate::backend::{PonNetOps, PoolWindow, burn_adam_step};
use crate::conv::{ConvGeometry, takes_transformed_kernels};

thread_local! {
    /// Set inside [`with_burn_ops`].
    static BURN_OPS: Cell<bool> = const { Cell::new(false) };
}

/// Runs `f` with this thread's calls of [`conv2d`], [`batch_norm_train`], [`max_pool_relu`] and
/// [`adam_step`] on Burn's own ops whatever the device: the reference the ops are tested and
/// benchmarked against. (A backward pass follows the path its forward took.)
pub fn with_burn_ops<R>(f: impl FnOnce() -> R) -> R {
    struct Restore(bool);
    impl Drop for Restore {
        fn drop(&mut self) {
            BURN_OPS.set(self.0);
        }
    }
    let _restore = Restore(BURN_OPS.replace(true));
    f()
}

/// Whether a call on `device` runs the extension (Flex, with or without autodiff, outside
/// [`with_burn_ops`]) rather than Burn's own ops.
pub fn runs_extension(device: &Device) -> bool {
    if BURN_OPS.get() {
        return false;
    }
    #[allow(unreachable_patterns)] // Flex is the only variant in a Flex-only build.
    match device.as_dispatch() {
        DispatchDevice::Flex(_) => true,
        #[cfg(feature = "autodiff")]
        DispatchDevice::Autodiff(inner) => matches!(**inner, DispatchDevice::Flex(_)),
        _ => false,
    }
}

/// What a fused op does to its result before writing it: `relu(y + residual)`, each part
/// optional. The end of a ResNet block is `Fused::residual_relu(identity)`.
#[derive(Debug, Clone)]
pub struct Fused<const D: usize> {
    /// Added element-wise; the result's shape.
    pub residual: Option<Tensor<D>>,
    /// Whether ReLU follows.
    pub relu: bool,
}

impl<const D: usize> Fused<D> {
    /// Nothing: the op's own result.
    pub fn none() -> Self {
        Self::relu_if(false)
    }

    /// ReLU of the result.
    pub fn relu() -> Self {
        Self::relu_if(true)
    }

    /// ReLU of the result when `relu`.
    pub fn relu_if(relu: bool) -> Self {
        Self {
            residual: None,
            relu,
        }
    }

    /// `y + residual`.
    pub fn residual(residual: Tensor<D>) -> Self {
        Self {
            residual: Some(residual),
            relu: false,
        }
    }

    /// `relu(y + residual)`.
    pub fn residual_relu(residual: Tensor<D>) -> Self {
        Self {
            residual: Some(residual),
            relu: true,
        }
    }

    /// On Burn's ops: `y [+ residual]`, then ReLU if asked (where an op does not fuse it,
    /// and after an evaluation-mode BatchNorm).
    pub fn apply(self, y: Tensor<D>) -> Tensor<D> {
        let y = match self.residual {
            Some(r) => y + r,
            None => y,
        };
        if self.relu { relu(y) } else { y }
    }
}

/// `conv2d(x, weight, bias)`, then `then` (residual, ReLU).
///
/// `x` `[B, C_in, H, W]`, `weight` `[C_out, C_in, kh, kw]`, `bias` `[C_out]`, the residual
/// and the result `[B, C_out, OH, OW]`. On Flex without autodiff the bias, residual and ReLU
/// are applied in the convolution's own pass.
pub fn conv2d(
    x: Tensor<4>,
    weight: Tensor<4>,
    bias: Option<Tensor<1>>,
    options: ConvOptions<2>,
    then: Fused<4>,
) -> Tensor<4> {
    fused_conv(x, weight, None, bias, options, then)
}

/// `weight` `[C_out, C_in, 3, 3]` transformed once into the domain of Winograd's
/// F(2×2, 3×3), `[16, C_out, C_in]` — with F(4×4, 3×3)'s 36 entries after them for kernels
/// of at most 128² channel pairs, `[52, C_out, C_in]` (see [`crate::conv::transform_kernels`])
/// — for [`conv2d_transformed`]: for a network whose weights
/// no longer change (the folded inference type), this saves every forward's transform of
/// the kernels. `None` where no forward would read it: a device other than Flex without
/// autodiff, or a convolution other than 3×3, stride 1, padding 1, no dilation or groups,
/// with 16 channels or more in and out.
pub fn transform_kernels(weight: &Tensor<4>, options: &ConvOptions<2>) -> Option<Tensor<3>> {
    let flex = !BURN_OPS.get() && matches!(weight.device().as_dispatch(), DispatchDevice::Flex(_));
    let [c_out, c_in, kh, kw] = weight.dims();
    let [(top, bottom), (left, right)] = options.padding;
    let geometry = ConvGeometry {
        batch: 1,
        c_in,
        c_out,
        input: [kh, kw], // not read by takes_transformed_kernels
        kernel: [kh, kw],
        stride: options.stride,
        padding: [top, left, bottom, right],
    };
    let plain = options.dilation == [1, 1] && options.groups == 1;
    (flex && plain && takes_transformed_kernels(&geometry)).then(|| {
        let u = <Dispatch as PonNetOps>::transform_kernels(weight.clone().into_dispatch());
        Tensor::from_dispatch(u)
    })
}

/// [`conv2d`] with `kernels` = [`transform_kernels`] of the same `weight`: the same result,
/// without transforming the kernels again on Flex (elsewhere `kernels` is not read).
pub fn conv2d_transformed(
    x: Tensor<4>,
    weight: Tensor<4>,
    kernels: Tensor<3>,
    bias: Option<Tensor<1>>,
    options: ConvOptions<2>,
    then: Fused<4>,
) -> Tensor<4> {
    fused_conv(x, weight, Some(kernels), bias, options, then)
}

/// [`conv2d`] and [`conv2d_transformed`]: the extension on Flex (with the transformed
/// kernels where given), Burn's convolution and [`Fused::apply`] elsewhere.
fn fused_conv(
    x: Tensor<4>,
    weight: Tensor<4>,
    kernels: Option<Tensor<3>>,
    bias: Option<Tensor<1>>,
    options: ConvOptions<2>,
    then: Fused<4>,
) -> Tensor<4> {
    if !runs_extension(&x.device()) {
        return then.apply(burn::tensor::module::conv2d(x, weight, bias, options));
    }
    let (x, weight) = (x.into_dispatch(), weight.into_dispatch());
    let bias = bias.map(Tensor::into_dispatch).into();
    let residual = then.residual.map(Tensor::into_dispatch).into();
    let y = match kernels {
        Some(k) => <Dispatch as PonNetOps>::conv_forward_transformed(
            x,
            weight,
            k.into_dispatch(),
            bias,
            residual,
            options,
            then.relu,
        ),
        None => {
            <Dispatch as PonNetOps>::conv_forward(x, weight, bias, residual, options, then.relu)
        }
    };
    Tensor::from_dispatch(y)
}

/// The output and batch statistics of BatchNorm in training mode.
#[derive(Debug, Clone)]
pub struct BatchNormTrain<const D: usize> {
    /// The normalised input, `[B, C, …]`.
    pub output: Tensor<D>,
    /// The batch mean per channel, `[C]` (not tracked).
    pub mean: Tensor<1>,
    /// The biased batch variance per channel, `[C]` (not tracked).
    pub variance: Tensor<1>,
}

/// BatchNorm with batch statistics, `γ·(x − μ)/√(σ² + ε) + β` per channel (dimension 1),
/// then `then` (residual, ReLU): one pass forward and one backward on Flex (the end of a
/// ResNet block, `relu(bn(·) + identity)`), Burn's ops elsewhere.
pub fn batch_norm_train<const D: usize>(
    x: Tensor<D>,
    gamma: Tensor<1>,
    beta: Tensor<1>,
    epsilon: f64,
    then: Fused<D>,
) -> BatchNormTrain<D> {
    if runs_extension(&x.device()) {
        let (output, mean, variance) = <Dispatch as PonNetOps>::norm_train(
            x.into_dispatch(),
            gamma.into_dispatch(),
            beta.into_dispatch(),
            then.residual.map(Tensor::into_dispatch).into(),
            epsilon,
            then.relu,
        );
        return BatchNormTrain {
            output: Tensor::from_dispatch(output),
            mean: Tensor::from_dispatch(mean),
            variance: Tensor::from_dispatch(variance),
        };
    }
    let r = burn::tensor::module::batch_norm_train(x, gamma, beta, epsilon);
    BatchNormTrain {
        output: then.apply(r.output),
        mean: r.mean,
        variance: r.variance,
    }
}

/// `maxpool(relu(x))`, `x` `[B, C, H, W]` → `[B, C, OH, OW]`, over the windows of `window`:
/// on Flex (with or without autodiff) one pass of [`crate::pool`]'s kernels forward and one
/// backward (each output's gradient at its window's first maximum, where that is positive);
/// Burn's ReLU and max pool elsewhere.
pub fn max_pool_relu(x: Tensor<4>, window: PoolWindow) -> Tensor<4> {
    if runs_extension(&x.device()) {
        let y = <Dispatch as PonNetOps>::max_pool_relu(x.into_dispatch(), window);
        return Tensor::from_dispatch(y);
    }
    let [p0, p1] = window.padding;
    let options = MaxPoolOptions::new(window.kernel)
        .with_stride(window.stride)
        .with_padding_pairs([(p0, p0), (p1, p1)]);
    burn::tensor::module::max_pool2d(relu(x), options)
}

/// One Adam step (see [`crate::adam`]): `(param, first moment, second moment)` after it, all
/// of the same shape. On Flex one fused pass that writes in place what it owns alone; on
/// other devices Burn's tensor ops.
pub fn adam_step<const D: usize>(
    param: Tensor<D>,
    grad: Tensor<D>,
    moment_1: Tensor<D>,
    moment_2: Tensor<D>,
    step: AdamStep,
) -> (Tensor<D>, Tensor<D>, Tensor<D>) {
    let device = param.device();
    let args = (
        param.into_dispatch(),
        grad.into_dispatch(),
        moment_1.into_dispatch(),
        moment_2.into_dispatch(),
    );
    let (p, m, v) = if runs_extension(&device) {
        <Dispatch as PonNetOps>::adam_step(args.0, args.1, args.2, args.3, step)
    } else {
        burn_adam_step::<Dispatch>(args.0, args.1, args.2, args.3, step)
    };
    (
        Tensor::from_dispatch(p),
        Tensor::from_dispatch(m),
        Tensor::from_dispatch(v),
    )
}

#[cfg(test)]
mod tests {
    use burn::tensor::TensorData;

    use super::*;

    fn values(t: Tensor<1>) -> Vec<f32> {
        t.into_data().try_to_vec().unwrap()
    }

    #[test]
    fn fused_adds_the_residual_then_applies_relu() {
        let device = Device::flex();
        let t = |v: [f32; 3]| Tensor::<1>::from_data(TensorData::from(v), &device);
        let (y, r) = (t([-2.0, -0.5, 1.0]), t([1.0, 1.0, -3.0]));
        assert_eq!(values(Fused::none().apply(y.clone())), [-2.0, -0.5, 1.0]);
        assert_eq!(values(Fused::relu().apply(y.clone())), [0.0, 0.0, 1.0]);
        assert_eq!(
            values(Fused::residual(r.clone()).apply(y.clone())),
            [-1.0, 0.5, -2.0]
        );
        assert_eq!(values(Fused::residual_relu(r).apply(y)), [0.0, 0.5, 0.0]);
    }
}
