//! Kernels transformed once (`transform_kernels`) and the convolution that reads them
//! (`conv2d_transformed`): the same result as `conv2d`, made only where a forward reads them.

use burn::backend::ops::ConvOptions;
use burn::tensor::{Device, Distribution, Tensor, TensorData};
use ponnet_ops::{Fused, conv2d, conv2d_transformed, transform_kernels};

fn random<const D: usize>(shape: [usize; D], device: &Device) -> Tensor<D> {
    Tensor::random(shape, Distribution::Normal(0.0, 1.0), device)
}

fn same_padding() -> ConvOptions<2> {
    ConvOptions::new([1, 1], [1, 1], [1, 1], 1)
}

#[test]
fn the_transformed_convolution_gives_conv2d_s_values_on_winograd_and_im2col_maps() {
    let device = Device::flex();
    // 14×12 takes F(2×2)'s path, 26×30 and 24×25 F(4×4)'s; 8×8 is too small for Winograd
    // (im2col, the kernels unread).
    let maps = [
        (16, 24, [14, 12]),
        (16, 16, [8, 8]),
        (32, 16, [13, 15]),
        (16, 24, [26, 30]),
        (17, 16, [24, 25]),
    ];
    for (c_in, c_out, [h, w]) in maps {
        let x = random([2, c_in, h, w], &device);
        let weight = random([c_out, c_in, 3, 3], &device);
        let bias = random([c_out], &device);
        let residual = random([2, c_out, h, w], &device);
        let kernels = transform_kernels(&weight, &same_padding()).expect("a Winograd convolution");
        // F(2×2)'s 16 kernels, then F(4×4)'s 36 (at most 128² channel pairs).
        assert_eq!(kernels.dims(), [16 + 36, c_out, c_in]);
        let then = || Fused::residual_relu(residual.clone());
        let want = conv2d(
            x.clone(),
            weight.clone(),
            Some(bias.clone()),
            same_padding(),
            then(),
        );
        let got = conv2d_transformed(x, weight, kernels, Some(bias), same_padding(), then());
        // The same arithmetic in the same order: equal to the bit.
        let (got, want) = (got.into_data(), want.into_data());
        assert_eq!(got, want, "{c_in} → {c_out} on {h}×{w}");
    }
}

#[test]
fn kernels_are_g_g_transposed_per_kernel_in_xi_output_input_order() {
    let device = Device::flex();
    let (c_out, c_in) = (16, 17);
    // Kernel (o, i) is the centre tap alone, valued o + i / 100.
    let mut values = vec![0f32; c_out * c_in * 9];
    for o in 0..c_out {
        for i in 0..c_in {
            values[(o * c_in + i) * 9 + 4] = o as f32 + i as f32 / 100.0;
        }
    }
    let weight = Tensor::<4>::from_data(TensorData::new(values, [c_out, c_in, 3, 3]), &device);
    let u = transform_kernels(&weight, &same_padding()).expect("a Winograd convolution");
    let u = u.into_data().try_to_vec::<f32>().expect("f32 values");
    // G's middle column is (0, ½, −½, 0) in F(2×2) and (0, −⅙, ⅙, 1⁄12, −1⁄12, 0) in
    // F(4×4): G e₄ Gᵀ is its outer product with itself, F(2×2)'s 16 entries first.
    let small = [0.0, 0.5, -0.5, 0.0];
    let large = [0.0, -1.0 / 6.0, 1.0 / 6.0, 1.0 / 12.0, -1.0 / 12.0, 0.0];
    assert_eq!(u.len(), (16 + 36) * c_out * c_in);
    for xi in 0..16 + 36 {
        let (column, at, side): (&[f32], _, _) = if xi < 16 {
            (&small, xi, 4)
        } else {
            (&large, xi - 16, 6)
        };
        for o in 0..c_out {
            for i in 0..c_in {
                let want = column[at / side] * column[at % side] * (o as f32 + i as f32 / 100.0);
                let got = u[(xi * c_out + o) * c_in + i];
                assert!(
                    (got - want).abs() <= 1e-6 * want.abs().max(1.0),
                    "ξ {xi}, kernel ({o}, {i}): {got} vs {want}"
                );
            }
        }
    }
}

#[test]
#[allow(deprecated)] // NdArray stands for every device the extension does not list.
fn kernels_exist_only_where_a_forward_reads_them() {
    let flex = Device::flex();
    let weight = random([16, 16, 3, 3], &flex);
    assert!(transform_kernels(&weight, &same_padding()).is_some());
    // Past 128² channel pairs only F(2×2)'s 16 kernels are kept (F(4×4) takes no such conv).
    let wide = random([160, 128, 3, 3], &flex);
    let wide = transform_kernels(&wide, &same_padding()).expect("a Winograd convolution");
    assert_eq!(wide.dims(), [16, 160, 128]);
    let strided = ConvOptions::new([2, 2], [1, 1], [1, 1], 1);
    assert!(transform_kernels(&weight, &strided).is_none(), "stride 2");
    let unpadded = ConvOptions::new([1, 1], [0, 0], [1, 1], 1);
    assert!(
        transform_kernels(&weight, &unpadded).is_none(),
        "no padding"
    );
    let one_by_one = random([16, 16, 1, 1], &flex);
    let options = ConvOptions::new([1, 1], [0, 0], [1, 1], 1);
    assert!(transform_kernels(&one_by_one, &options).is_none(), "1×1");
    let few = random([16, 2, 3, 3], &flex);
    assert!(
        transform_kernels(&few, &same_padding()).is_none(),
        "2 input channels"
    );
    let nd = weight.clone().to_device(&Device::ndarray());
    assert!(transform_kernels(&nd, &same_padding()).is_none(), "NdArray");
    let tracked = weight.autodiff();
    assert!(
        transform_kernels(&tracked, &same_padding()).is_none(),
        "autodiff"
    );
}
