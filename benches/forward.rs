//! Forward-pass benchmarks at 224²: ResNet-18 (b1, b8) and PonNet eval (b1, b8) on the
//! default CPU device (Flex) and on NdArray; PonNet also with BatchNorm folded
//! (`PonNet::into_inference`, the inference path of `predict` and the CLI).
//!
//! `cargo bench --bench forward` (set `PONNET_BENCH_NDARRAY=0` to skip the slow NdArray rows).

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use ponnet::{Device, PonNetConfig, PonNetInput, ResNetConfig, Tensor};

fn devices() -> Vec<(&'static str, Device)> {
    let mut d = vec![("flex", Device::flex())];
    if std::env::var("PONNET_BENCH_NDARRAY").as_deref() != Ok("0") {
        #[allow(deprecated)] // NdArray is deprecated in Burn 0.22; kept for comparison.
        d.push(("ndarray", Device::ndarray()));
    }
    d
}

fn sync(t: Tensor<2>) {
    let _ = t.into_data();
}

fn resnet18(c: &mut Criterion) {
    let mut group = c.benchmark_group("resnet18_forward_224");
    group.sample_size(10);
    for (name, device) in devices().into_iter().take(1) {
        let model = ResNetConfig::resnet18().init(&device);
        for b in [1, 8] {
            let x: Tensor<4> = Tensor::zeros([b, 3, 224, 224], &device);
            group.bench_with_input(BenchmarkId::new(name, format!("b{b}")), &x, |bench, x| {
                bench.iter(|| sync(model.forward(x.clone())))
            });
        }
    }
    group.finish();
}

fn ponnet(c: &mut Criterion) {
    let mut group = c.benchmark_group("ponnet_forward_224");
    group.sample_size(10);
    type Forward = Box<dyn Fn(PonNetInput) -> Tensor<2>>;
    let mut models: Vec<(String, Device, Forward)> = Vec::new();
    for (name, device) in devices() {
        let model = PonNetConfig::new().init(&device);
        if name == "flex" {
            let folded = model.clone().into_inference();
            let forward: Forward = Box::new(move |x| folded.forward(x).logits_p);
            models.push(("flex-folded".to_string(), device.clone(), forward));
        }
        let forward: Forward = Box::new(move |x| model.forward(x).logits_p);
        models.push((name.to_string(), device, forward));
    }
    for (name, device, forward) in models {
        for b in [1, 8] {
            let input = PonNetInput {
                x_r: Tensor::zeros([b, 3, 224, 224], &device),
                x_d: Tensor::zeros([b, 3, 224, 224], &device),
                x_h: Tensor::zeros([b, 4], &device),
            };
            group.bench_with_input(
                BenchmarkId::new(&name, format!("b{b}")),
                &input,
                |bench, x| bench.iter(|| sync(forward(x.clone()))),
            );
        }
    }
    group.finish();
}

/// One 3×3 256→256 convolution at 14² (layer3 / attention-branch shape), b1: Burn's Flex
/// conv2d vs the project's op (`ponnet::ops::conv2d`, through `ponnet::resnet::conv_forward`).
fn conv_kernel(c: &mut Criterion) {
    use ponnet::resnet::conv_forward;
    let mut group = c.benchmark_group("conv3x3_256_14x14_b1");
    group.sample_size(20);
    let device = Device::flex();
    let conv = burn::nn::conv::Conv2dConfig::new([256, 256], [3, 3])
        .with_padding(burn::nn::PaddingConfig2d::Explicit(1, 1, 1, 1))
        .init(&device);
    let x: Tensor<4> = Tensor::zeros([1, 256, 14, 14], &device);
    group.bench_function("flex-conv2d", |b| {
        b.iter(|| conv.forward(x.clone()).into_data())
    });
    group.bench_function("ponnet-ops-conv", |b| {
        b.iter(|| conv_forward(&conv, x.clone(), ponnet::resnet::Fused::none()).into_data())
    });
    group.finish();
}

criterion_group!(benches, resnet18, ponnet, conv_kernel);
criterion_main!(benches);
