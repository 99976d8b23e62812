//! The ops as a Burn backend extension: declared once, implemented on Flex's host storage
//! and, for training, on Burn's autodiff decorator with hand-written backward passes.
//!
//! Each method's default body is Burn's own op, so the trait also states what the op
//! computes; Flex overrides every method with the host kernels of [`crate::conv`],
//! [`crate::norm`], [`crate::adam`] and [`crate::pool`] (falling back to the default for
//! what they do not cover: other dtypes, groups, dilation).

use burn::backend::flex::FlexTensor;
use burn::backend::ops::{ConvOptions, ModuleOps};
use burn::backend::tensor::FloatTensor;
use burn::backend::{
    Backend, DType, ExtensionType, Flex, TensorMetadata, backend_extension,
    get_or_init_device_settings,
};
use burn::tensor::{Shape, TensorData};

use crate::adam::{self, AdamStep};
use crate::conv::{self, ConvGeometry, Epilogue};
use crate::norm::{self, NormGeometry};
use crate::pool::{self, PoolGeometry};

/// A tensor argument that may be absent (the extension macro takes no `Option` of a tensor).
#[derive(ExtensionType, Debug)]
pub enum OptionalTensor<B: Backend> {
    /// The tensor.
    Present(FloatTensor<B>),
    /// No tensor.
    Absent,
}

impl<B: Backend> OptionalTensor<B> {
    /// `Some` when present.
    pub fn into_option(self) -> Option<FloatTensor<B>> {
        match self {
            Self::Present(t) => Some(t),
            Self::Absent => None,
        }
    }

    /// The tensor when it is present.
    pub fn as_option(&self) -> Option<&FloatTensor<B>> {
        match self {
            Self::Present(t) => Some(t),
            Self::Absent => None,
        }
    }
}

impl<B: Backend> From<Option<FloatTensor<B>>> for OptionalTensor<B> {
    fn from(t: Option<FloatTensor<B>>) -> Self {
        t.map_or(Self::Absent, Self::Present)
    }
}

/// Convolution, BatchNorm, the Adam step and the stem's `maxpool(relu(·))`, with their
/// backward passes, per backend.
#[backend_extension(Flex, Autodiff: cfg(feature = "autodiff"))]
pub trait PonNetOps: Backend {
    /// `act(conv2d(x, weight) + bias + residual)`, `act` = ReLU when `relu`.
    fn conv_forward(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        #[extension_type] bias: OptionalTensor<Self>,
        #[extension_type] residual: OptionalTensor<Self>,
        options: ConvOptions<2>,
        relu: bool,
    ) -> FloatTensor<Self> {
        let y = Self::conv2d(x, weight, bias.into_option(), options);
        epilogue::<Self>(y, residual.into_option(), relu)
    }

    /// A 3×3 convolution's `weight` `[C_out, C_in, 3, 3]` in the domain of Winograd's
    /// F(2×2, 3×3), `[16, C_out, C_in]`, and for kernels of at most 128² channel pairs also of
    /// F(4×4, 3×3) after them (`[52, C_out, C_in]`): `(G ⊗ G) · w` per kernel (see
    /// [`crate::conv::transform_kernels`]).
    fn transform_kernels(weight: FloatTensor<Self>) -> FloatTensor<Self> {
        burn_transform_kernels::<Self>(weight)
    }

    /// [`PonNetOps::conv_forward`] with `kernels` = [`PonNetOps::transform_kernels`] of
    /// `weight`, which a backend may use instead of transforming `weight` itself (Flex does,
    /// on maps large enough for Winograd's path); the same result.
    #[allow(clippy::too_many_arguments)]
    fn conv_forward_transformed(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        kernels: FloatTensor<Self>,
        #[extension_type] bias: OptionalTensor<Self>,
        #[extension_type] residual: OptionalTensor<Self>,
        options: ConvOptions<2>,
        relu: bool,
    ) -> FloatTensor<Self> {
        drop(kernels);
        Self::conv_forward(x, weight, bias, residual, options, relu)
    }

    /// The gradient of `conv2d(x, weight)` with respect to `x`, given the output's `grad`.
    fn conv_input_backward(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        options: ConvOptions<2>,
    ) -> FloatTensor<Self> {
        Self::conv2d_x_backward(x, weight, grad, options)
    }

    /// The gradient of `conv2d(x, weight)` with respect to `weight`, given the output's `grad`.
    fn conv_weight_backward(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        options: ConvOptions<2>,
    ) -> FloatTensor<Self> {
        Self::conv2d_weight_backward(x, weight, grad, options)
    }

    /// The gradient of the bias (`[C_out]`), the output's `grad` summed over all but dim 1.
    fn conv_bias_backward(grad: FloatTensor<Self>) -> FloatTensor<Self> {
        sum_but_channels::<Self>(grad)
    }

    /// One Adam step: `(param, first moment, second moment)` after it (see [`crate::adam`]).
    fn adam_step(
        param: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        moment_1: FloatTensor<Self>,
        moment_2: FloatTensor<Self>,
        step: AdamStep,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        burn_adam_step::<Self>(param, grad, moment_1, moment_2, step)
    }

    /// BatchNorm with batch statistics, then `+ residual` and ReLU when asked:
    /// `(act(bn(x) + residual), mean, biased variance)`.
    fn norm_train(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        beta: FloatTensor<Self>,
        #[extension_type] residual: OptionalTensor<Self>,
        epsilon: f64,
        relu: bool,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        burn_norm_train::<Self>(x, gamma, beta, residual.into_option(), epsilon, relu)
    }

    /// The gradients `(dx, dγ, dβ, dz)` of [`PonNetOps::norm_train`] given its output's
    /// `grad`: `dz` is the gradient of `bn(x) + residual` (the residual's gradient), `grad`
    /// masked by `relu_output > 0` when the forward ended in a ReLU (`relu_output` is then
    /// its output), `grad` itself otherwise.
    #[allow(clippy::type_complexity)]
    fn norm_train_backward(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        mean: FloatTensor<Self>,
        variance: FloatTensor<Self>,
        #[extension_type] relu_output: OptionalTensor<Self>,
        epsilon: f64,
        grad: FloatTensor<Self>,
    ) -> (
        FloatTensor<Self>,
        FloatTensor<Self>,
        FloatTensor<Self>,
        FloatTensor<Self>,
    ) {
        let relu_output = relu_output.into_option();
        burn_norm_train_backward::<Self>(x, gamma, mean, variance, relu_output, epsilon, grad)
    }

    /// `maxpool(relu(x))`, `x` `[B, C, H, W]`, over the windows of `pool` (no dilation,
    /// floor mode).
    fn max_pool_relu(x: FloatTensor<Self>, pool: PoolWindow) -> FloatTensor<Self> {
        burn_max_pool_relu::<Self>(x, pool)
    }

    /// The gradient of [`PonNetOps::max_pool_relu`] with respect to `x` given its output's
    /// `grad`: each output's gradient at its window's first maximum (row-major), where that
    /// maximum is positive.
    fn max_pool_relu_backward(
        x: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        pool: PoolWindow,
    ) -> FloatTensor<Self> {
        burn_max_pool_relu_backward::<Self>(x, grad, pool)
    }
}

/// A max pool's windows: `kernel` rows and columns every `stride`, `padding` on each side
/// (rows, columns); no dilation, floor mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PoolWindow {
    /// Window rows and columns.
    pub kernel: [usize; 2],
    /// Stride along rows and columns.
    pub stride: [usize; 2],
    /// Padding on each side, rows and columns.
    pub padding: [usize; 2],
}

impl PoolWindow {
    /// The host kernels' geometry for `x` `[B, C, H, W]`; `None` where they do not cover it:
    /// not 4-D, no output, or a padding over half the window (a window of padding alone,
    /// whose maximum is −∞ in Burn's pool).
    pub fn geometry(&self, shape: &Shape) -> Option<PoolGeometry> {
        let half = (0..2).all(|i| 2 * self.padding[i] <= self.kernel[i]);
        let g = (shape.num_dims() == 4 && half).then(|| PoolGeometry {
            planes: shape[0] * shape[1],
            input: [shape[2], shape[3]],
            kernel: self.kernel,
            stride: self.stride,
            padding: self.padding,
        })?;
        g.output().map(|_| g)
    }
}

/// [`PonNetOps::max_pool_relu`] on Burn's ops of `B` (its default and Flex's fallback).
fn burn_max_pool_relu<B: Backend>(x: FloatTensor<B>, pool: PoolWindow) -> FloatTensor<B> {
    let PoolWindow {
        kernel,
        stride,
        padding,
    } = pool;
    B::max_pool2d(B::relu(x), kernel, stride, padding, [1, 1], false)
}

/// [`PonNetOps::max_pool_relu_backward`] on Burn's ops of `B` (its default and Flex's
/// fallback): Burn's pool with indices on `relu(x)`, its backward, masked by the ReLU.
fn burn_max_pool_relu_backward<B: Backend>(
    x: FloatTensor<B>,
    grad: FloatTensor<B>,
    pool: PoolWindow,
) -> FloatTensor<B> {
    let PoolWindow {
        kernel,
        stride,
        padding,
    } = pool;
    let y = B::relu(x);
    let int = get_or_init_device_settings::<B>(&y.device()).int_dtype;
    let r = B::max_pool2d_with_indices(y.clone(), kernel, stride, padding, [1, 1], false, int);
    let d = B::max_pool2d_with_indices_backward(
        y.clone(),
        kernel,
        stride,
        padding,
        [1, 1],
        false,
        grad,
        r.indices,
    );
    B::relu_backward(y, d.x_grad)
}

/// `act(y + residual)`, `act` = ReLU when `relu`, on Burn's ops of `B`.
pub(crate) fn epilogue<B: Backend>(
    y: FloatTensor<B>,
    residual: Option<FloatTensor<B>>,
    relu: bool,
) -> FloatTensor<B> {
    let y = match residual {
        Some(r) => B::float_add(y, r),
        None => y,
    };
    if relu { B::relu(y) } else { y }
}

/// [`PonNetOps::norm_train`] on Burn's ops of `B` (its default and Flex's fallback).
fn burn_norm_train<B: Backend>(
    x: FloatTensor<B>,
    gamma: FloatTensor<B>,
    beta: FloatTensor<B>,
    residual: Option<FloatTensor<B>>,
    epsilon: f64,
    relu: bool,
) -> (FloatTensor<B>, FloatTensor<B>, FloatTensor<B>) {
    let r = B::batch_norm_train(x, gamma, beta, epsilon);
    (epilogue::<B>(r.output, residual, relu), r.mean, r.variance)
}

/// [`PonNetOps::norm_train_backward`] on Burn's ops of `B` (its default and Flex's fallback).
#[allow(clippy::type_complexity)]
fn burn_norm_train_backward<B: Backend>(
    x: FloatTensor<B>,
    gamma: FloatTensor<B>,
    mean: FloatTensor<B>,
    variance: FloatTensor<B>,
    relu_output: Option<FloatTensor<B>>,
    epsilon: f64,
    grad: FloatTensor<B>,
) -> (
    FloatTensor<B>,
    FloatTensor<B>,
    FloatTensor<B>,
    FloatTensor<B>,
) {
    let dz = match relu_output {
        Some(y) => B::relu_backward(y, grad),
        None => grad,
    };
    let r = B::batch_norm_train_backward(x, gamma, mean, variance, epsilon, dz.clone());
    (r.x_grad, r.gamma_grad, r.beta_grad, dz)
}

/// One Adam step on Burn's ops of `B` (the default of [`PonNetOps::adam_step`]).
pub(crate) fn burn_adam_step<B: Backend>(
    param: FloatTensor<B>,
    grad: FloatTensor<B>,
    moment_1: FloatTensor<B>,
    moment_2: FloatTensor<B>,
    step: AdamStep,
) -> (FloatTensor<B>, FloatTensor<B>, FloatTensor<B>) {
    let (c, eps) = step.factors();
    let (b1, b2) = (step.beta_1, step.beta_2);
    let m = B::float_add(
        B::float_mul_scalar(moment_1, b1.into()),
        B::float_mul_scalar(grad.clone(), (1.0 - b1).into()),
    );
    let g2 = B::float_mul(grad.clone(), grad);
    let v = B::float_add(
        B::float_mul_scalar(moment_2, b2.into()),
        B::float_mul_scalar(g2, (1.0 - b2).into()),
    );
    let denom = B::float_add_scalar(B::float_sqrt(v.clone()), eps.into());
    let update = B::float_div(B::float_mul_scalar(m.clone(), c.into()), denom);
    let p = B::float_sub(param, B::float_mul_scalar(update, step.lr.into()));
    (p, m, v)
}

/// [`PonNetOps::transform_kernels`] on Burn's ops of `B`: `(G ⊗ G) · w` of each 3×3 kernel.
fn burn_transform_kernels<B: Backend>(weight: FloatTensor<B>) -> FloatTensor<B> {
    let s = weight.shape();
    let (c_out, c_in) = (s[0], s[1]);
    let entries = crate::winograd::entries(c_out * c_in);
    let coefficients = crate::winograd::transform_coefficients(c_out * c_in);
    let g = TensorData::new(coefficients, [entries, 9]);
    let g = B::float_from_data(g, &weight.device());
    let w = B::float_reshape(weight, Shape::new([c_out * c_in, 9]));
    let u = B::float_matmul(g, B::float_transpose(w)); // [entries, C_out·C_in]
    B::float_reshape(u, Shape::new([entries, c_out, c_in]))
}

/// `grad` `[B, C, …]` summed over every dimension but 1, on Burn's ops of `B`: `[C]`.
fn sum_but_channels<B: Backend>(grad: FloatTensor<B>) -> FloatTensor<B> {
    let dims = grad.shape();
    let c = dims[1];
    let g = B::float_swap_dims(grad, 0, 1);
    let g = B::float_reshape(g, Shape::new([c, dims.num_elements() / c]));
    B::float_reshape(B::float_sum_dim(g, 1), Shape::new([c]))
}

/// The tensor's `f32` values, contiguous (a copy only when the layout is strided).
fn values(t: &FlexTensor) -> std::borrow::Cow<'_, [f32]> {
    match t.as_slice::<f32>() {
        Some(s) => s.into(),
        None => t
            .to_contiguous()
            .into_data()
            .try_into_vec::<f32>()
            .expect("an f32 tensor holds f32 values")
            .into(),
    }
}

fn tensor(values: Vec<f32>, shape: impl Into<Shape>) -> FlexTensor {
    FlexTensor::from_data(TensorData::new(values, shape.into()))
}

fn all_f32(tensors: &[Option<&FlexTensor>]) -> bool {
    tensors.iter().flatten().all(|t| t.dtype() == DType::F32)
}

/// The kernels' geometry for `x` `[B, C_in, H, W]` and `weight` `[C_out, C_in, kh, kw]`;
/// `None` for what they do not cover (groups, dilation, mismatched channels, empty output).
fn geometry(x: &FlexTensor, weight: &FlexTensor, options: &ConvOptions<2>) -> Option<ConvGeometry> {
    let (xs, ws) = (x.shape(), weight.shape());
    if xs.num_dims() != 4 || ws.num_dims() != 4 || options.groups != 1 {
        return None;
    }
    if options.dilation != [1, 1] || xs[1] != ws[1] {
        return None;
    }
    let [(pt, pb), (pl, pr)] = options.padding;
    let g = ConvGeometry {
        batch: xs[0],
        c_in: xs[1],
        c_out: ws[0],
        input: [xs[2], xs[3]],
        kernel: [ws[2], ws[3]],
        stride: options.stride,
        padding: [pt, pl, pb, pr],
    };
    g.output().map(|_| g)
}

/// [`geometry`] for the backward ops, `None` also when an input is not `f32`.
fn backward_geometry(
    x: &FlexTensor,
    weight: &FlexTensor,
    grad: &FlexTensor,
    options: &ConvOptions<2>,
) -> Option<ConvGeometry> {
    geometry(x, weight, options).filter(|_| all_f32(&[Some(x), Some(weight), Some(grad)]))
}

fn norm_geometry(x: &FlexTensor) -> Option<NormGeometry> {
    let s = x.shape();
    (s.num_dims() >= 2 && s[1] > 0).then(|| NormGeometry {
        batch: s[0],
        channels: s[1],
        plane: s.num_elements() / (s[0] * s[1]).max(1),
    })
}

/// `t` as a contiguous `f32` tensor whose whole buffer is its values (a copy when it is a
/// strided or narrowed view), so that `storage_mut` writes exactly them (copying first when
/// the buffer is shared).
fn owned(t: FlexTensor) -> FlexTensor {
    let n = t.shape().num_elements();
    let exact = t.layout().contiguous_offsets() == Some((0, n)) && t.bytes().len() == 4 * n;
    if exact {
        t
    } else {
        tensor(values(&t).into_owned(), t.shape())
    }
}

/// Flex's convolution with its epilogue; with `kernels` (the transformed weights of
/// [`PonNetOps::transform_kernels`]) where given and `f32`.
#[allow(clippy::too_many_arguments)]
fn flex_conv(
    x: FlexTensor,
    weight: FlexTensor,
    kernels: Option<FlexTensor>,
    bias: OptionalTensor<Flex>,
    residual: OptionalTensor<Flex>,
    options: ConvOptions<2>,
    relu: bool,
) -> FlexTensor {
    let (bias, residual) = (bias.into_option(), residual.into_option());
    let g = geometry(&x, &weight, &options);
    let tensors = [Some(&x), Some(&weight), bias.as_ref(), residual.as_ref()];
    let Some(g) = g.filter(|_| all_f32(&tensors)) else {
        return epilogue::<Flex>(Flex::conv2d(x, weight, bias, options), residual, relu);
    };
    let [oh, ow] = g.output().expect("checked by geometry");
    let shape = [g.batch, g.c_out, oh, ow];
    let (b, r) = (bias.as_ref().map(values), residual.as_ref().map(values));
    if let Some(r) = &r {
        assert_eq!(r.len(), shape.iter().product::<usize>(), "residual shape");
    }
    let epilogue = Epilogue {
        bias: b.as_deref(),
        residual: r.as_deref(),
        relu,
    };
    let (x, w) = (values(&x), values(&weight));
    let kernels = kernels.filter(|k| all_f32(&[Some(k)]) && conv::takes_transformed_kernels(&g));
    let y = match kernels {
        Some(k) => conv::forward_transformed(&g, &x, &w, &values(&k), epilogue),
        None => conv::forward(&g, &x, &w, epilogue),
    };
    tensor(y, shape)
}

impl PonNetOps for Flex {
    fn conv_forward(
        x: FlexTensor,
        weight: FlexTensor,
        bias: OptionalTensor<Self>,
        residual: OptionalTensor<Self>,
        options: ConvOptions<2>,
        relu: bool,
    ) -> FlexTensor {
        flex_conv(x, weight, None, bias, residual, options, relu)
    }

    fn transform_kernels(weight: FlexTensor) -> FlexTensor {
        let s = weight.shape();
        if weight.dtype() != DType::F32 || s.num_dims() != 4 || (s[2], s[3]) != (3, 3) {
            return burn_transform_kernels::<Self>(weight);
        }
        let u = conv::transform_kernels(&values(&weight));
        let entries = u.len() / (s[0] * s[1]);
        tensor(u, [entries, s[0], s[1]])
    }

    fn conv_forward_transformed(
        x: FlexTensor,
        weight: FlexTensor,
        kernels: FlexTensor,
        bias: OptionalTensor<Self>,
        residual: OptionalTensor<Self>,
        options: ConvOptions<2>,
        relu: bool,
    ) -> FlexTensor {
        flex_conv(x, weight, Some(kernels), bias, residual, options, relu)
    }

    fn conv_input_backward(
        x: FlexTensor,
        weight: FlexTensor,
        grad: FlexTensor,
        options: ConvOptions<2>,
    ) -> FlexTensor {
        match backward_geometry(&x, &weight, &grad, &options) {
            Some(g) => {
                let dx = conv::input_grad(&g, &values(&weight), &values(&grad));
                tensor(dx, x.shape())
            }
            None => Self::conv2d_x_backward(x, weight, grad, options),
        }
    }

    fn conv_weight_backward(
        x: FlexTensor,
        weight: FlexTensor,
        grad: FlexTensor,
        options: ConvOptions<2>,
    ) -> FlexTensor {
        match backward_geometry(&x, &weight, &grad, &options) {
            Some(g) => {
                let dw = conv::weight_grad(&g, &values(&x), &values(&grad));
                tensor(dw, weight.shape())
            }
            None => Self::conv2d_weight_backward(x, weight, grad, options),
        }
    }

    fn conv_bias_backward(grad: FlexTensor) -> FlexTensor {
        let s = grad.shape();
        if s.num_dims() != 4 || grad.dtype() != DType::F32 {
            return sum_but_channels::<Self>(grad);
        }
        let dims = [s[0], s[1], s[2] * s[3]];
        tensor(conv::bias_grad(&values(&grad), dims), [s[1]])
    }

    fn adam_step(
        param: FlexTensor,
        grad: FlexTensor,
        moment_1: FlexTensor,
        moment_2: FlexTensor,
        step: AdamStep,
    ) -> (FlexTensor, FlexTensor, FlexTensor) {
        let same = [&grad, &moment_1, &moment_2]
            .iter()
            .all(|t| t.shape() == param.shape());
        if !same || !all_f32(&[Some(&param), Some(&grad), Some(&moment_1), Some(&moment_2)]) {
            return burn_adam_step::<Self>(param, grad, moment_1, moment_2, step);
        }
        let (mut p, mut m, mut v) = (owned(param), owned(moment_1), owned(moment_2));
        adam::step(
            &step,
            p.storage_mut(),
            &values(&grad),
            m.storage_mut(),
            v.storage_mut(),
        );
        (p, m, v)
    }

    fn norm_train(
        x: FlexTensor,
        gamma: FlexTensor,
        beta: FlexTensor,
        residual: OptionalTensor<Self>,
        epsilon: f64,
        relu: bool,
    ) -> (FlexTensor, FlexTensor, FlexTensor) {
        let residual = residual.into_option();
        let tensors = [Some(&x), Some(&gamma), Some(&beta), residual.as_ref()];
        let same = residual.as_ref().is_none_or(|r| r.shape() == x.shape());
        let g = norm_geometry(&x).filter(|_| same && all_f32(&tensors));
        let Some(g) = g else {
            return burn_norm_train::<Self>(x, gamma, beta, residual, epsilon, relu);
        };
        let r = norm::forward(
            &g,
            &values(&x),
            &values(&gamma),
            &values(&beta),
            residual.as_ref().map(values).as_deref(),
            relu,
            epsilon,
        );
        (
            tensor(r.output, x.shape()),
            tensor(r.mean, [g.channels]),
            tensor(r.variance, [g.channels]),
        )
    }

    fn norm_train_backward(
        x: FlexTensor,
        gamma: FlexTensor,
        mean: FlexTensor,
        variance: FlexTensor,
        relu_output: OptionalTensor<Self>,
        epsilon: f64,
        grad: FlexTensor,
    ) -> (FlexTensor, FlexTensor, FlexTensor, FlexTensor) {
        let relu_output = relu_output.into_option();
        let inputs = [
            Some(&x),
            Some(&gamma),
            Some(&mean),
            Some(&variance),
            Some(&grad),
            relu_output.as_ref(),
        ];
        let Some(g) = norm_geometry(&x).filter(|_| all_f32(&inputs)) else {
            return burn_norm_train_backward::<Self>(
                x,
                gamma,
                mean,
                variance,
                relu_output,
                epsilon,
                grad,
            );
        };
        let r = norm::backward(
            &g,
            &values(&x),
            &values(&gamma),
            &values(&mean),
            &values(&variance),
            relu_output.as_ref().map(values).as_deref(),
            epsilon,
            &values(&grad),
        );
        let dz = r.masked.map_or(grad, |m| tensor(m, x.shape()));
        (
            tensor(r.x, x.shape()),
            tensor(r.gamma, [g.channels]),
            tensor(r.beta, [g.channels]),
            dz,
        )
    }

    fn max_pool_relu(x: FlexTensor, window: PoolWindow) -> FlexTensor {
        let Some(g) = window.geometry(&x.shape()).filter(|_| all_f32(&[Some(&x)])) else {
            return burn_max_pool_relu::<Self>(x, window);
        };
        let s = x.shape();
        let [oh, ow] = g.output().expect("checked by geometry");
        tensor(pool::max_pool_relu(&g, &values(&x)), [s[0], s[1], oh, ow])
    }

    fn max_pool_relu_backward(x: FlexTensor, grad: FlexTensor, window: PoolWindow) -> FlexTensor {
        let g = window.geometry(&x.shape());
        let Some(g) = g.filter(|_| all_f32(&[Some(&x), Some(&grad)])) else {
            return burn_max_pool_relu_backward::<Self>(x, grad, window);
        };
        let dx = pool::max_pool_relu_backward(&g, &values(&x), &values(&grad));
        tensor(dx, x.shape())
    }
}
