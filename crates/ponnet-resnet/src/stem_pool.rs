//! The stem's `maxpool(relu(·))`: one op of `ponnet-ops` ([`ponnet_ops::max_pool_relu`]) in
//! training and inference alike — on Flex one pass of its host kernel each way (Flex's own
//! pool is scalar with a NaN check on every comparison), Burn's ReLU and pool elsewhere.
//!
//! BatchNorm (or, folded, the convolution) hands the pool its output without a ReLU: since
//! `relu(max(window)) = max(0, window)`, the ReLU comes free as the running maximum's initial
//! value, and in the backward pass as the rule that a window whose maximum is not positive
//! passes no gradient.

use burn::nn::PaddingConfig2d;
use burn::nn::pool::MaxPool2d;
use burn::tensor::Tensor;
use burn::tensor::activation::relu;
use ponnet_ops::PoolWindow;

/// The op's windows for `pool`, `None` where it does not cover them (asymmetric or computed
/// padding, dilation, ceil mode).
pub fn window(pool: &MaxPool2d) -> Option<PoolWindow> {
    let padding = match &pool.padding {
        PaddingConfig2d::Explicit(t, l, b, r) if t == b && l == r => [*t, *l],
        PaddingConfig2d::Valid => [0, 0],
        _ => return None,
    };
    (pool.dilation == [1, 1] && !pool.ceil_mode).then_some(PoolWindow {
        kernel: pool.kernel_size,
        stride: pool.stride,
        padding,
    })
}

/// `pool(relu(x))`, `[B, C, H, W]` → `[B, C, OH, OW]`: through [`ponnet_ops::max_pool_relu`]
/// where [`window`] covers `pool`, Burn's ReLU and `pool` otherwise.
pub fn max_pool_relu(pool: &MaxPool2d, x: Tensor<4>) -> Tensor<4> {
    match window(pool) {
        Some(window) => ponnet_ops::max_pool_relu(x, window),
        None => pool.forward(relu(x)),
    }
}

#[cfg(test)]
mod tests {
    //! The stem's pool against Burn's `pool(relu(x))` forward, and its gradient against the
    //! definition (each window's gradient at its maximum, where that is positive), on Flex
    //! (the op's kernels) and NdArray (Burn's ops through the same call).

    use burn::nn::pool::MaxPool2dConfig;
    use burn::tensor::{Device, Distribution};

    use super::*;

    fn stem() -> MaxPool2d {
        MaxPool2dConfig::new([3, 3])
            .with_strides([2, 2])
            .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
            .init()
    }

    fn host(t: Tensor<4>) -> Vec<f32> {
        t.into_data()
            .convert::<f32>()
            .try_into_vec::<f32>()
            .unwrap()
    }

    #[test]
    #[allow(deprecated)] // NdArray stands for every device the op's extension does not list.
    fn matches_burns_pool_of_relu_and_covers_only_what_it_can() {
        let pool = stem();
        for device in [Device::flex(), Device::flex().autodiff(), Device::ndarray()] {
            for hw in [[112, 112], [9, 7], [2, 2]] {
                let x = Tensor::<4>::random(
                    [2, 3, hw[0], hw[1]],
                    Distribution::Normal(0.0, 1.0),
                    &device,
                );
                let want = pool.forward(relu(x.clone()));
                let got = max_pool_relu(&pool, x);
                assert_eq!(got.dims(), want.dims());
                assert_eq!(host(got), host(want), "{device:?} {hw:?}");
            }
        }
        let same = MaxPool2dConfig::new([3, 3])
            .with_padding(PaddingConfig2d::Same)
            .init();
        assert_eq!(window(&same), None);
        let ceil = MaxPool2dConfig::new([3, 3]).with_ceil_mode(true).init();
        assert_eq!(window(&ceil), None);
        let x = Tensor::<4>::random(
            [1, 2, 7, 7],
            Distribution::Normal(0.0, 1.0),
            &Device::flex(),
        );
        assert_eq!(
            host(max_pool_relu(&ceil, x.clone())),
            host(ceil.forward(relu(x)))
        );
    }

    #[test]
    #[allow(deprecated)] // NdArray: Burn's pool, through the same call.
    fn the_gradient_goes_to_each_windows_first_positive_maximum_on_odd_and_even_maps() {
        let pool = stem();
        for device in [Device::flex().autodiff(), Device::ndarray().autodiff()] {
            for [h, w] in [[16, 16], [17, 15], [11, 12], [2, 3]] {
                // Values on a grid of halves: ties inside windows, zeros, negative windows.
                let x = Tensor::<4>::random([2, 3, h, w], Distribution::Normal(0.0, 1.0), &device);
                let x = (x * 2.0).round().div_scalar(2.0).detach().require_grad();
                let y = max_pool_relu(&pool, x.clone());
                let [_, _, oh, ow] = y.dims();
                let r = Tensor::<4>::random(y.dims(), Distribution::Normal(0.0, 1.0), &device);
                let grads = (y * r.clone()).sum().backward();
                let got = host(x.grad(&grads).expect("x is tracked"));
                let (xs, rs) = (host(x.inner()), host(r.inner()));
                let mut want = vec![0f64; xs.len()];
                for plane in 0..6 {
                    for (oy, ox) in (0..oh).flat_map(|y| (0..ow).map(move |x| (y, x))) {
                        // The window's pixels inside the map, row-major.
                        let rows = (2 * oy).saturating_sub(1)..(2 * oy + 2).min(h);
                        let cols = (2 * ox).saturating_sub(1)..(2 * ox + 2).min(w);
                        let pixels: Vec<usize> = rows
                            .flat_map(|y| cols.clone().map(move |x| plane * h * w + y * w + x))
                            .collect();
                        let max = pixels.iter().map(|&i| xs[i]).fold(0f32, f32::max);
                        if let Some(&at) = pixels.iter().find(|&&i| max > 0.0 && xs[i] == max) {
                            want[at] += rs[plane * oh * ow + oy * ow + ox] as f64;
                        }
                    }
                }
                for (i, (g, e)) in got.iter().zip(&want).enumerate() {
                    assert!(
                        (*g as f64 - e).abs() <= 1e-5,
                        "{device:?} {h}x{w}: dx[{i}] = {g}, want {e}"
                    );
                }
            }
        }
    }
}
