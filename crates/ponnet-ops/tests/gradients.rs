//! The ops' forward and backward passes against Burn's own ops under Burn's generic autodiff,
//! on every convolution geometry of ResNet-18 and PonNet's branches, at batch 1 and 3.

use burn::backend::ops::ConvOptions;
use burn::tensor::activation::relu;
use burn::tensor::{Device, Distribution, Tensor};
use ponnet_ops::Fused;

/// Largest |a − b| over the largest |b|, the scale floored at 1 (a tensor of one or two
/// values can be near 0 by cancellation, where a relative error says nothing).
fn rel_diff<const D: usize>(a: Tensor<D>, b: Tensor<D>) -> f32 {
    assert_eq!(a.dims(), b.dims());
    let scale: f32 = b.clone().abs().max().into_scalar();
    let diff: f32 = (a - b).abs().max().into_scalar();
    diff / scale.max(1.0)
}

fn random<const D: usize>(shape: [usize; D], device: &Device) -> Tensor<D> {
    Tensor::random(shape, Distribution::Normal(0.0, 1.0), device)
}

/// `(name, [C_in, C_out], kernel, stride, padding, [H, W])`.
type Geometry = (&'static str, [usize; 2], usize, usize, usize, [usize; 2]);

#[rustfmt::skip]
const GEOMETRIES: [Geometry; 11] = [
    ("stem 7x7/2", [3, 8], 7, 2, 3, [20, 18]),
    ("3x3", [8, 8], 3, 1, 1, [9, 11]),
    ("strided 3x3", [8, 16], 3, 2, 1, [9, 10]),
    ("strided 1x1", [8, 16], 1, 2, 0, [9, 10]),
    ("1x1", [16, 2], 1, 1, 0, [5, 5]),
    ("3x3 on 1x1 map", [2, 1], 3, 1, 1, [1, 1]),
    ("3x3 on 2x2 map", [4, 3], 3, 1, 1, [2, 2]),
    ("strided 3x3 on 4x4 map", [4, 6], 3, 2, 1, [4, 4]), // layer4 at 64²
    ("3x3 on 4x4 map", [8, 16], 3, 1, 1, [4, 4]), // layer4 at 128²: one GEMM over the batch
    // Maps of at least 1024 pixels take the per-image GEMMs (images over the threads).
    ("3x3 on a 34x32 map", [2, 3], 3, 1, 1, [34, 32]),
    // 16+ channels on a 12²+ map: Winograd forward, and the input gradient as a Winograd
    // convolution of dy with the turned kernel.
    ("3x3 Winograd", [16, 24], 3, 1, 1, [14, 12]),
];

/// The gradients of `Σ r·act(conv(x, w) + b + res)` for `x`, `w`, `b`, `res`, computed by
/// `conv` under autodiff, and the forward output.
fn conv_grads(
    conv: impl Fn(Tensor<4>, Tensor<4>, Tensor<1>, Tensor<4>) -> Tensor<4>,
    inputs: &[Tensor<4>; 4],
    bias: &Tensor<1>,
) -> (Tensor<4>, [Tensor<4>; 3], Tensor<1>) {
    let [x, w, res, r] = inputs.clone().map(Tensor::autodiff);
    let (x, w, res) = (x.require_grad(), w.require_grad(), res.require_grad());
    let b = bias.clone().autodiff().require_grad();
    let y = conv(x.clone(), w.clone(), b.clone(), res.clone());
    let grads = (y.clone() * r).sum().backward();
    let g4 = |t: &Tensor<4>| t.grad(&grads).expect("tracked input has a gradient");
    (
        y.inner(),
        [g4(&x), g4(&w), g4(&res)],
        b.grad(&grads).expect("bias gradient"),
    )
}

#[test]
fn conv2d_forward_and_backward_match_burn_on_every_geometry() {
    let device = Device::flex();
    device.seed(42);
    for &(name, [c_in, c_out], kernel, stride, padding, [h, w]) in &GEOMETRIES {
        let options = ConvOptions::new([stride; 2], [padding; 2], [1, 1], 1);
        for batch in [1, 3] {
            let x = random([batch, c_in, h, w], &device);
            let wt = random([c_out, c_in, kernel, kernel], &device);
            let bias = random([c_out], &device);
            let want = burn::tensor::module::conv2d(x.clone(), wt.clone(), None, options.clone());
            let res = random(want.dims(), &device);
            let r = random(want.dims(), &device);
            let inputs = [x, wt, res, r];
            for act in [false, true] {
                let ours = |x, w, b, res| {
                    ponnet_ops::conv2d(
                        x,
                        w,
                        Some(b),
                        options.clone(),
                        Fused {
                            residual: Some(res),
                            relu: act,
                        },
                    )
                };
                let burn = |x, w, b, res| {
                    let y = burn::tensor::module::conv2d(x, w, Some(b), options.clone()) + res;
                    if act { relu(y) } else { y }
                };
                let (y, [dx, dw, dres], db) = conv_grads(ours, &inputs, &bias);
                let (y0, [dx0, dw0, dres0], db0) = conv_grads(burn, &inputs, &bias);
                let case = format!("{name} b{batch} relu {act}");
                for (what, got, want) in [("y", y, y0), ("dx", dx, dx0), ("dW", dw, dw0)] {
                    let d = rel_diff(got, want);
                    assert!(d <= 1e-4, "{case}: {what} off by {d}");
                }
                let d = rel_diff(dres, dres0);
                assert!(d <= 1e-4, "{case}: d(residual) off by {d}");
                let d = rel_diff(db, db0);
                assert!(d <= 1e-4, "{case}: d(bias) off by {d}");

                // Inference (no autodiff): the fused pass gives the same output.
                let [x, w, res, _] = inputs.clone();
                let fused = ours(x.clone(), w.clone(), bias.clone(), res.clone());
                let d = rel_diff(fused, burn(x, w, bias.clone(), res));
                assert!(d <= 1e-5, "{case}: fused forward off by {d}");
            }
        }
    }
}

#[test]
fn conv2d_without_bias_tracks_only_what_requires_a_gradient() {
    // A frozen weight (no gradient) and no bias: only dx flows, and it matches Burn's.
    let ad = Device::flex().autodiff();
    let options = ConvOptions::new([2, 2], [1, 1], [1, 1], 1);
    let x0 = random([2, 4, 7, 6], &ad);
    let w = random([5, 4, 3, 3], &ad);
    let mut dxs = Vec::new();
    for ours in [true, false] {
        let x = x0.clone().detach().require_grad();
        let y = if ours {
            ponnet_ops::conv2d(x.clone(), w.clone(), None, options.clone(), Fused::none())
        } else {
            burn::tensor::module::conv2d(x.clone(), w.clone(), None, options.clone())
        };
        let grads = y.powi_scalar(2).sum().backward();
        assert!(
            w.grad(&grads).is_none(),
            "the frozen weight gets no gradient"
        );
        dxs.push(x.grad(&grads).expect("dx"));
    }
    let d = rel_diff(dxs[0].clone(), dxs[1].clone());
    assert!(d <= 1e-4, "dx off by {d}");
}

#[test]
fn batch_norm_train_matches_burns_ops_with_and_without_residual_and_relu() {
    // BatchNorm alone, and a ResNet block's end `relu(bn(x) + identity)` as one op: output,
    // batch statistics and every input's gradient against Burn's BatchNorm, sum and ReLU
    // under its generic autodiff.
    let ad = Device::flex().autodiff();
    for (batch, c, h, w) in [(1, 3, 4, 5), (3, 8, 7, 7), (8, 4, 1, 1), (2, 16, 13, 11)] {
        let shape = [batch, c, h, w];
        let x0 = random(shape, &ad).mul_scalar(3.0).add_scalar(1.5);
        let res0 = random(shape, &ad);
        let gamma0 = random([c], &ad);
        let beta0 = random([c], &ad);
        let r = random(shape, &ad);
        let combinations = [(false, false), (true, true), (false, true), (true, false)];
        for (with_residual, act) in combinations {
            let mut results = Vec::new();
            for ours in [true, false] {
                let x = x0.clone().detach().require_grad();
                let res = res0.clone().detach().require_grad();
                let gamma = gamma0.clone().detach().require_grad();
                let beta = beta0.clone().detach().require_grad();
                let residual = with_residual.then(|| res.clone());
                let (y, mean, var) = if ours {
                    let o = ponnet_ops::batch_norm_train(
                        x.clone(),
                        gamma.clone(),
                        beta.clone(),
                        1e-5,
                        Fused {
                            residual,
                            relu: act,
                        },
                    );
                    (o.output, o.mean, o.variance)
                } else {
                    let o = burn::tensor::module::batch_norm_train(
                        x.clone(),
                        gamma.clone(),
                        beta.clone(),
                        1e-5,
                    );
                    let z = match residual {
                        Some(res) => o.output + res,
                        None => o.output,
                    };
                    (if act { relu(z) } else { z }, o.mean, o.variance)
                };
                let grads = (y.clone() * r.clone()).sum().backward();
                results.push((
                    [y.inner(), x.grad(&grads).expect("dx")],
                    [
                        mean.inner(),
                        var.inner(),
                        gamma.grad(&grads).expect("dgamma"),
                        beta.grad(&grads).expect("dbeta"),
                    ],
                    res.grad(&grads),
                ));
            }
            let (b, a) = (results.pop().unwrap(), results.pop().unwrap());
            let case = format!("{shape:?}, residual {with_residual}, relu {act}");
            for (what, (ours, burn)) in ["y", "dx"].iter().zip(a.0.into_iter().zip(b.0)) {
                let d = rel_diff(ours, burn);
                assert!(d <= 1e-4, "{case}: {what} off by {d}");
            }
            let names = ["mean", "variance", "dgamma", "dbeta"];
            for (what, (ours, burn)) in names.iter().zip(a.1.into_iter().zip(b.1)) {
                let d = rel_diff(ours, burn);
                assert!(d <= 1e-4, "{case}: {what} off by {d}");
            }
            match (a.2, b.2) {
                (Some(ours), Some(burn)) => {
                    let d = rel_diff(ours, burn);
                    assert!(d <= 1e-4, "{case}: dresidual off by {d}");
                }
                (None, None) => assert!(!with_residual, "{case}: no residual gradient"),
                _ => panic!("{case}: the residual's gradient is missing on one side"),
            }
        }
    }
}

#[test]
#[allow(deprecated)] // NdArray stands for every device the extension does not list.
fn other_devices_take_burns_ops_through_the_same_call() {
    let flex = Device::flex();
    let nd = Device::ndarray();
    assert!(ponnet_ops::runs_extension(&flex));
    assert!(ponnet_ops::runs_extension(&flex.clone().autodiff()));
    assert!(!ponnet_ops::runs_extension(&nd));
    assert!(!ponnet_ops::runs_extension(&nd.clone().autodiff()));
    let options = ConvOptions::new([1, 1], [1, 1], [1, 1], 1);
    let x = random([2, 3, 6, 6], &flex);
    let w = random([4, 3, 3, 3], &flex);
    let on_flex = ponnet_ops::conv2d(x.clone(), w.clone(), None, options.clone(), Fused::relu());
    let x_nd = x.to_device(&nd).autodiff().require_grad();
    let on_nd = ponnet_ops::conv2d(x_nd.clone(), w.to_device(&nd), None, options, Fused::relu());
    assert!(on_nd.is_autodiff());
    let grads = on_nd.clone().sum().backward();
    assert!(
        x_nd.grad(&grads).is_some(),
        "NdArray's autodiff tracks Burn's op"
    );
    let d = rel_diff(on_nd.inner().to_device(&flex), on_flex);
    assert!(d <= 1e-5, "NdArray off by {d}");
    let bn = ponnet_ops::batch_norm_train(
        random([2, 3, 4, 4], &nd),
        random([3], &nd),
        random([3], &nd),
        1e-5,
        Fused::relu(),
    );
    assert_eq!(bn.mean.dims(), [3]);
}

#[test]
fn runs_from_inside_rayon_tasks() {
    // Robot code may call the model from its own rayon pool: a worker that steals a second
    // convolution while its own waits must not trip over its scratch buffer.
    use rayon::prelude::*;
    let device = Device::flex();
    let options = ConvOptions::new([1, 1], [1, 1], [1, 1], 1);
    let x = random([1, 4, 30, 30], &device);
    let w = random([6, 4, 3, 3], &device);
    let want = burn::tensor::module::conv2d(x.clone(), w.clone(), None, options.clone());
    let outs: Vec<Tensor<4>> = (0..8)
        .into_par_iter()
        .map(|_| ponnet_ops::conv2d(x.clone(), w.clone(), None, options.clone(), Fused::none()))
        .collect();
    for got in outs {
        let d = rel_diff(got, want.clone());
        assert!(d <= 1e-5, "{d}");
    }
}

#[test]
fn with_burn_ops_routes_flex_to_burns_ops_and_restores() {
    let device = Device::flex();
    assert!(ponnet_ops::runs_extension(&device));
    let inside = ponnet_ops::with_burn_ops(|| ponnet_ops::runs_extension(&device));
    assert!(!inside);
    assert!(
        ponnet_ops::runs_extension(&device),
        "restored after the closure"
    );
}

#[test]
fn max_pool_relu_forward_and_backward_match_burns_pool_of_relu() {
    use ponnet_ops::PoolWindow;
    let device = Device::flex();
    device.seed(7);
    let windows = [
        ([3, 3], [2, 2], [1, 1], [20, 18]), // the stem's pool, even and odd maps
        ([3, 3], [2, 2], [1, 1], [9, 11]),
        ([2, 2], [2, 2], [0, 0], [7, 8]),
        ([3, 2], [1, 2], [1, 1], [6, 9]),
    ];
    for (kernel, stride, padding, [h, w]) in windows {
        let window = PoolWindow {
            kernel,
            stride,
            padding,
        };
        let x = random([3, 4, h, w], &device);
        let grads_of = |burn: bool| {
            let x = x.clone().autodiff().require_grad();
            let run = || ponnet_ops::max_pool_relu(x.clone(), window);
            let y = if burn {
                ponnet_ops::with_burn_ops(run)
            } else {
                run()
            };
            let r = Tensor::<4>::ones(y.dims(), &y.device()) + y.clone().inner().autodiff();
            let grads = (y.clone() * r).sum().backward();
            (y.inner(), x.grad(&grads).expect("x is tracked"))
        };
        let ((y, dx), (want_y, want_dx)) = (grads_of(false), grads_of(true));
        assert_eq!(rel_diff(y, want_y), 0.0, "{window:?} forward");
        let d = rel_diff(dx, want_dx);
        assert!(d <= 1e-6, "{window:?} backward off by {d}");
    }
}
