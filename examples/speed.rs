//! Times one PonNet case on a device (Flex by default) and prints one JSON line: the Burn half of the
//! side-by-side comparison with PyTorch (`benches/pytorch/compare.py`).
//!
//! ```text
//! cargo run --release --example speed -- forward 1 224 [--reps 10] [--variant folded]
//! cargo run --release --example speed -- train 8 64 [--reps 10]
//! cargo run --release --example speed -- matmul 1 2048
//! ```
//!
//! `forward`: eval-mode PonNet (paper configuration) on a batch of B images of S²; variants
//! `plain` (the model as built: both streams through the shared backbone as one batch of
//! 2B), `folded` (`PonNet::into_inference`, the inference path of `ponnet predict`) and
//! `two-calls` (the backbone called once per stream instead of once on the 2B batch: what
//! the batching gains). `train`: one step = train-mode forward, weighted loss, backward and
//! an Adam update (the trainer's `FusedAdam`), on `device.autodiff()`, with freed buffers
//! kept as the trainer keeps them (`ponnet::ops::keep_freed_buffers`). Variant `burn-ops`
//! (both cases) runs every convolution and BatchNorm on Burn's own ops instead of the
//! project's (`ponnet::ops`), and Burn's own Adam.
//! `matmul`: B products of two S×S matrices (the GEMM rate the convolutions stand on).
//! `--isa avx2|baseline` runs the project's own loops at that instruction set or narrower
//! (`ponnet::ops::limit_isa`; gemm picks its kernels itself). Two warm-up repetitions are
//! not timed.

use std::time::Instant;

use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Distribution, Int};
use ponnet::device::DeviceChoice;
use ponnet::ops::Isa;
use ponnet::{Device, PonNetConfig, PonNetInput, Tensor};
use ponnet_model::PonNetTargets;

fn usage() -> ! {
    eprintln!(
        "usage: speed forward|train|matmul BATCH SIZE [--reps N] [--variant plain|folded|two-calls|burn-ops] [--device flex|ndarray|wgpu[:N]] [--isa avx512|avx2|baseline]"
    );
    std::process::exit(2)
}

fn input(b: usize, s: usize, device: &Device) -> PonNetInput {
    let normal = Distribution::Normal(0.0, 1.0);
    PonNetInput {
        x_r: Tensor::random([b, 3, s, s], normal, device),
        x_d: Tensor::random([b, 3, s, s], normal, device),
        x_h: Tensor::random([b, 4], Distribution::Uniform(0.0, 1.0), device),
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 3 {
        usage();
    }
    let case = args[0].as_str();
    let (Ok(b), Ok(s)) = (args[1].parse::<usize>(), args[2].parse::<usize>()) else {
        usage()
    };
    let flag = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let reps: usize = flag("--reps").map_or(10, |v| v.parse().unwrap_or_else(|_| usage()));
    let variant = flag("--variant").unwrap_or_else(|| "plain".into());
    let choice: DeviceChoice = flag("--device")
        .map_or(Ok(DeviceChoice::Flex), |v| v.parse())
        .unwrap_or_else(|e| {
            eprintln!("{e}");
            usage()
        });
    let device = match ponnet::device::open(&choice) {
        Ok(open) => {
            eprintln!("device: {}", open.describe());
            open.device
        }
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1)
        }
    };
    let isa = match flag("--isa").as_deref() {
        None | Some("avx512") => ponnet::ops::limit_isa(Isa::Avx512),
        Some("avx2") => ponnet::ops::limit_isa(Isa::Avx2),
        Some("baseline") => ponnet::ops::limit_isa(Isa::Baseline),
        Some(other) => {
            eprintln!("--isa {other}: expected avx512, avx2 or baseline");
            usage()
        }
    };
    let config = PonNetConfig::new();
    let run = || {
        match case {
            "forward" => {
                let model = config.init(&device);
                let forward: Box<dyn Fn(PonNetInput) -> Tensor<2>> = match variant.as_str() {
                    "plain" | "burn-ops" => Box::new(move |x| model.forward(x).logits_p),
                    "two-calls" => Box::new(move |x| two_calls(&model, x)),
                    "folded" => {
                        let model = model.into_inference();
                        Box::new(move |x| model.forward(x).logits_p)
                    }
                    _ => usage(),
                };
                let x = input(b, s, &device);
                timed(reps, || {
                    let _ = forward(x.clone()).into_data();
                })
            }
            "train" => {
                // What the trainer does before its first step.
                ponnet::ops::keep_freed_buffers();
                let ad = device.clone().autodiff();
                // Taken out for each step (the optimiser consumes it) and put back updated.
                let mut slot = Some(config.init(&ad));
                // The paper's β as `TrainConfig` sets them, with the trainer's optimiser;
                // `burn-ops` takes Burn's own Adam.
                let mut optim = if variant == "burn-ops" {
                    AdamConfig::new().with_beta_1(0.99).with_beta_2(0.9).init()
                } else {
                    ponnet::train::FusedAdam::new(0.99, 0.9).init()
                };
                let x = input(b, s, &ad);
                let y = PonNetTargets {
                    any: Tensor::<1, Int>::from_ints(
                        (0..b as i64).map(|i| i % 2).collect::<Vec<_>>().as_slice(),
                        &ad,
                    ),
                    types: None,
                    privileged: None,
                    involved: None,
                };
                timed(reps, || {
                    let model = slot.take().expect("put back by the step before");
                    let out = model.forward(x.clone());
                    let loss = model.loss(&out, &y);
                    let grads = GradientsParams::from_grads(loss.total.backward(), &model);
                    let model = slot.insert(optim.step(5e-4, model, grads));
                    // Force the update to finish before the clock stops.
                    let _ = model.heads.layers()[2].weight.val().inner().into_data();
                })
            }
            "matmul" => {
                // The machine's GEMM floor as Flex runs it (gemm's kernels): B products of S×S.
                let normal = Distribution::Normal(0.0, 1.0);
                let a = Tensor::<3>::random([b, s, s], normal, &device);
                let c = Tensor::<3>::random([b, s, s], normal, &device);
                timed(reps, || {
                    let _ = a.clone().matmul(c.clone()).into_data();
                })
            }
            _ => usage(),
        }
    };
    // `burn-ops`: every convolution and BatchNorm on Burn's own ops (what the project's ops buy).
    let times = match variant.as_str() {
        "burn-ops" => ponnet::ops::with_burn_ops(run),
        _ => run(),
    };
    let mut sorted = times.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    println!(
        "{{\"impl\":\"burn-{choice}\",\"case\":\"{case}\",\"batch\":{b},\"size\":{s},\"variant\":\"{variant}\",\"isa\":\"{isa:?}\",\"median_ms\":{median:.2},\"min_ms\":{:.2},\"max_ms\":{:.2},\"reps\":{reps}}}",
        sorted[0],
        sorted[sorted.len() - 1]
    );
}

/// Milliseconds of each of `reps` calls of `call`, after two untimed warm-up calls.
fn timed(reps: usize, mut call: impl FnMut()) -> Vec<f64> {
    (0..reps + 2)
        .filter_map(|i| {
            let t = Instant::now();
            call();
            (i >= 2).then(|| t.elapsed().as_secs_f64() * 1e3)
        })
        .collect()
}

/// The eval forward with one backbone call per stream (the path before the 2B batching).
fn two_calls(model: &ponnet::PonNet, x: PonNetInput) -> Tensor<2> {
    use ponnet::model::{Backbones, Fusion, Streams};
    use ponnet::resnet::global_avg_pool;
    let Streams::Two(s) = &model.streams else {
        panic!("the speed example times PonNet (two streams)");
    };
    let (Backbones::Shared(backbone), Fusion::SelfAttention(fusion)) = (&s.backbone, &s.fusion)
    else {
        panic!("the speed example times PonNet (one backbone, self-attention fusion)");
    };
    let a_r = s.att_rgb.forward(backbone.forward_pre(x.x_r));
    let a_d = s.att_depth.forward(backbone.forward_pre(x.x_d));
    let o_r = s
        .fc_rgb
        .forward(global_avg_pool(backbone.forward_post(a_r.weighted)));
    let o_d = s
        .fc_depth
        .forward(global_avg_pool(backbone.forward_post(a_d.weighted)));
    let m = fusion.forward(o_r, o_d).fused;
    model.heads.forward(m, x.x_h).logits_p
}
