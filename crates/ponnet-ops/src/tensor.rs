//! The tensor-level calls: one function per op for every device, routed to the extension on
//! Flex and to Burn's own ops elsewhere (an extension called on an unlisted backend panics).

use std::cell::Cell;

use burn::backend::ops::ConvOptions;
use burn::backend::{Dispatch, DispatchDevice};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};

use crate::adam::AdamStep;
use crate::backend::{PonNetOps, burn_adam_step};

thread_local! {
    /// Set inside [`with_burn_ops`].
    static BURN_OPS: Cell<bool> = const { Cell::new(false) };
}

/// Runs `f` with this thread's calls of [`conv2d`], [`batch_norm_train`] and [`adam_step`] on
/// Burn's own ops whatever the device: the reference the ops are tested and benchmarked against. (A
/// backward pass follows the path its forward took.)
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

/// `conv2d(x, weight, bias) + residual`, then ReLU when `act`.
///
/// `x` `[B, C_in, H, W]`, `weight` `[C_out, C_in, kh, kw]`, `bias` `[C_out]`, `residual` and
/// the result `[B, C_out, OH, OW]`. On Flex without autodiff the bias, residual and ReLU are
/// applied in the convolution's own pass.
pub fn conv2d(
    x: Tensor<4>,
    weight: Tensor<4>,
    bias: Option<Tensor<1>>,
    options: ConvOptions<2>,
    residual: Option<Tensor<4>>,
    act: bool,
) -> Tensor<4> {
    if runs_extension(&x.device()) {
        let y = <Dispatch as PonNetOps>::conv_forward(
            x.into_dispatch(),
            weight.into_dispatch(),
            bias.map(Tensor::into_dispatch).into(),
            residual.map(Tensor::into_dispatch).into(),
            options,
            act,
        );
        return Tensor::from_dispatch(y);
    }
    add_relu(
        burn::tensor::module::conv2d(x, weight, bias, options),
        residual,
        act,
    )
}

/// `y [+ residual]`, then ReLU when `act`, on Burn's ops (the epilogue of [`conv2d`] and
/// [`batch_norm_train`] where it is not fused, and of an evaluation-mode BatchNorm).
pub fn add_relu<const D: usize>(y: Tensor<D>, residual: Option<Tensor<D>>, act: bool) -> Tensor<D> {
    let y = match residual {
        Some(r) => y + r,
        None => y,
    };
    if act { relu(y) } else { y }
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
/// then `+ residual` and ReLU when `act`: one pass forward and one backward on Flex (the
/// end of a ResNet block, `relu(bn(·) + identity)`), Burn's ops elsewhere.
pub fn batch_norm_train<const D: usize>(
    x: Tensor<D>,
    gamma: Tensor<1>,
    beta: Tensor<1>,
    epsilon: f64,
    residual: Option<Tensor<D>>,
    act: bool,
) -> BatchNormTrain<D> {
    if runs_extension(&x.device()) {
        let (output, mean, variance) = <Dispatch as PonNetOps>::norm_train(
            x.into_dispatch(),
            gamma.into_dispatch(),
            beta.into_dispatch(),
            residual.map(Tensor::into_dispatch).into(),
            epsilon,
            act,
        );
        return BatchNormTrain {
            output: Tensor::from_dispatch(output),
            mean: Tensor::from_dispatch(mean),
            variance: Tensor::from_dispatch(variance),
        };
    }
    let r = burn::tensor::module::batch_norm_train(x, gamma, beta, epsilon);
    BatchNormTrain {
        output: add_relu(r.output, residual, act),
        mean: r.mean,
        variance: r.variance,
    }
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
