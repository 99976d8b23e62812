//! The stem's `maxpool(relu(·))` on the CPU inference path: one pass of the host kernel
//! [`ponnet_ops::pool::max_pool_relu`] (at this CPU's vector width).
//!
//! Flex's max-pool is scalar with NaN checks on every comparison; after BN folding the stem
//! is `maxpool(relu(conv1 x))`, and since `relu(max(window)) = max(0, window)` the ReLU
//! comes free as the initial value of the running maximum.

use burn::nn::PaddingConfig2d;
use burn::nn::pool::MaxPool2d;
use burn::tensor::{Tensor, TensorData};
use ponnet_ops::pool::{self, PoolGeometry};

use burn::backend::DispatchDevice;

/// Whether `x` lives where the CPU kernel may run: a Flex or NdArray device, no autodiff.
fn on_cpu_for_inference(x: &Tensor<4>) -> bool {
    let device = x.device();
    #[allow(unreachable_patterns)] // Flex is the only variant in a Flex-only build.
    let cpu = match device.as_dispatch() {
        DispatchDevice::Flex(_) => true,
        #[cfg(feature = "ndarray")]
        DispatchDevice::NdArray(_) => true,
        _ => false,
    };
    !device.is_autodiff() && cpu
}

/// The tensor's values on the host (no copy when the tensor is not shared).
fn host(t: Tensor<4>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .expect("a float tensor converted to f32 holds f32 values")
}

/// `maxpool(relu(x))` through the CPU kernel when `x` is on a CPU inference device and the
/// pool is one it covers (symmetric explicit padding, no dilation, floor mode); otherwise
/// `x` comes back as the error, for the caller to use Burn's ops.
pub fn max_pool_relu(pool: &MaxPool2d, x: Tensor<4>) -> Result<Tensor<4>, Tensor<4>> {
    let pad = match &pool.padding {
        PaddingConfig2d::Explicit(t, l, b, r) if t == b && l == r => [*t, *l],
        PaddingConfig2d::Valid => [0, 0],
        _ => return Err(x),
    };
    if pool.dilation != [1, 1] || pool.ceil_mode || !on_cpu_for_inference(&x) {
        return Err(x);
    }
    let [b, c, h, w] = x.dims();
    let [kh, kw] = pool.kernel_size;
    let [sh, sw] = pool.stride;
    let geometry = PoolGeometry {
        planes: b * c,
        input: [h, w],
        kernel: [kh, kw],
        stride: [sh, sw],
        padding: pad,
    };
    let Some([oh, ow]) = geometry.output() else {
        return Err(x);
    };
    let device = x.device();
    let out = pool::max_pool_relu(&geometry, &host(x));
    Ok(Tensor::from_data(
        TensorData::new(out, [b, c, oh, ow]),
        &device,
    ))
}

#[cfg(test)]
mod tests {
    use burn::nn::pool::MaxPool2dConfig;
    use burn::tensor::activation::relu;
    use burn::tensor::{Device, Distribution};

    use super::*;

    #[test]
    fn matches_burn_max_pool_of_relu() {
        let device = Device::flex();
        let pool = MaxPool2dConfig::new([3, 3])
            .with_strides([2, 2])
            .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
            .init();
        for hw in [[112, 112], [9, 7], [2, 2]] {
            let x = Tensor::<4>::random(
                [2, 3, hw[0], hw[1]],
                Distribution::Normal(0.0, 1.0),
                &device,
            );
            let want = pool.forward(relu(x.clone()));
            let got = max_pool_relu(&pool, x).expect("the ResNet stem pool is covered");
            assert_eq!(got.dims(), want.dims());
            let diff: f32 = (got - want).abs().max().into_scalar();
            assert_eq!(diff, 0.0, "{hw:?}");
        }
        let ad = Device::flex().autodiff();
        let x = Tensor::<4>::zeros([1, 1, 4, 4], &ad);
        assert!(max_pool_relu(&pool, x).is_err());
    }
}

#[cfg(test)]
mod training_tests {
    //! The stem's max pool in training (Burn's pool under autodiff, what the trainer runs on
    //! every device) against its definition: each window's gradient goes to its maximum.

    use burn::nn::pool::MaxPool2dConfig;
    use burn::tensor::{Device, Distribution};

    use super::*;

    #[test]
    fn stem_pool_gradient_goes_to_each_windows_maximum_on_odd_and_even_maps() {
        let pool = MaxPool2dConfig::new([3, 3])
            .with_strides([2, 2])
            .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
            .init();
        let ad = Device::flex().autodiff();
        for [h, w] in [[16, 16], [17, 15], [11, 12], [2, 3]] {
            let x = Tensor::<4>::random([2, 3, h, w], Distribution::Normal(0.0, 1.0), &ad)
                .require_grad();
            let y = pool.forward(x.clone());
            let [_, _, oh, ow] = y.dims();
            let r = Tensor::<4>::random(y.dims(), Distribution::Normal(0.0, 1.0), &ad);
            let grads = (y * r.clone()).sum().backward();
            let got = host(x.grad(&grads).expect("x is tracked"));
            let (xs, rs) = (host(x.inner()), host(r.inner()));
            let mut want = vec![0f64; xs.len()];
            for plane in 0..6 {
                for (oy, ox) in (0..oh).flat_map(|y| (0..ow).map(move |x| (y, x))) {
                    // The window's rows and columns, clipped to the map (padding is −∞).
                    let rows = (2 * oy).saturating_sub(1)..(2 * oy + 2).min(h);
                    let cols = (2 * ox).saturating_sub(1)..(2 * ox + 2).min(w);
                    let at = rows
                        .flat_map(|y| cols.clone().map(move |x| plane * h * w + y * w + x))
                        .max_by(|&a, &b| xs[a].total_cmp(&xs[b]))
                        .expect("every window holds a pixel");
                    want[at] += rs[plane * oh * ow + oy * ow + ox] as f64;
                }
            }
            for (i, (g, e)) in got.iter().zip(&want).enumerate() {
                assert!(
                    (*g as f64 - e).abs() <= 1e-5,
                    "{h}x{w}: dx[{i}] = {g}, want {e}"
                );
            }
        }
    }
}
