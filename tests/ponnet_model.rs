//! PonNet's structure: parameter counts, gradients reaching every parameter, every preset
//! running, a tiny batch overfit, prediction outputs.

mod common;

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::{AdamConfig, GradientsParams, SgdConfig};
use burn::tensor::Gradients;
use burn::tensor::{Device, Distribution, Int, Tensor};
use common::values;
use ponnet_model::{PonNetConfig, PonNetInput, PonNetTargets};
use ponnet_resnet::trainable_param_count;

fn batch(b: usize, size: usize, device: &Device, seed_shift: f64) -> (PonNetInput, PonNetTargets) {
    let x_r: Tensor<4> = Tensor::random(
        [b, 3, size, size],
        Distribution::Normal(seed_shift, 1.0),
        device,
    );
    let x_d: Tensor<4> = Tensor::random(
        [b, 3, size, size],
        Distribution::Normal(-seed_shift, 1.0),
        device,
    );
    let x_h: Tensor<2> = Tensor::random([b, 4], Distribution::Uniform(0.0, 1.0), device);
    let labels: Vec<i64> = (0..b as i64).map(|i| i % 2).collect();
    let any = Tensor::<1, Int>::from_ints(labels.as_slice(), device);
    let types = Tensor::<1, Int>::from_ints(labels.repeat(4).as_slice(), device)
        .reshape([4, b])
        .transpose();
    (
        PonNetInput { x_r, x_d, x_h },
        PonNetTargets {
            any,
            types: Some(types),
        },
    )
}

#[test]
fn parameter_counts_match_the_spec() {
    let device = Device::flex();
    assert_eq!(
        trainable_param_count(&PonNetConfig::new().init(&device)),
        18_728_106
    );
    assert_eq!(
        trainable_param_count(
            &PonNetConfig::new()
                .with_shared_backbone(false)
                .init(&device)
        ),
        29_904_618
    );
}

struct ZeroGradFinder<'a> {
    grads: &'a Gradients,
    checked: usize,
    without: Vec<String>,
    path: Vec<String>,
}

impl ModuleVisitor for ZeroGradFinder<'_> {
    fn enter_module(&mut self, name: &str, _container: &str) {
        self.path.push(name.to_string());
    }
    fn exit_module(&mut self, _name: &str, _container: &str) {
        self.path.pop();
    }
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if !param.is_require_grad() {
            return;
        }
        self.checked += 1;
        let nonzero = param
            .val()
            .grad(self.grads)
            .map(|g| g.abs().max().into_scalar::<f32>() > 0.0);
        if nonzero != Some(true) {
            self.without
                .push(format!("{} ({})", self.path.join("."), param.id));
        }
    }
}

#[test]
fn one_backward_reaches_every_trainable_parameter() {
    let device = Device::flex().autodiff();
    for preset in ["ponnet", "ponnet-types"] {
        let model = PonNetConfig::preset(preset)
            .unwrap()
            .with_input_size(64)
            .init(&device);
        let (x, y) = batch(4, 64, &device, 0.3);
        let out = model.forward(x);
        let grads = model.loss(&out, &y).total.backward();
        let mut finder = ZeroGradFinder {
            grads: &grads,
            checked: 0,
            without: vec![],
            path: vec![],
        };
        model.visit(&mut finder);
        assert!(
            finder.checked > 100,
            "{preset}: visited {} parameters",
            finder.checked
        );
        assert!(
            finder.without.is_empty(),
            "{preset}: no gradient for {:?}",
            finder.without
        );
    }
}

#[test]
fn every_preset_runs_a_forward_and_a_loss_at_64() {
    let device = Device::flex();
    for name in PonNetConfig::preset_names() {
        let config = PonNetConfig::preset(name).unwrap().with_input_size(64);
        let model = config.init(&device);
        let (x, y) = batch(2, 64, &device, 0.0);
        let out = model.forward(x);
        assert_eq!(out.logits_p.dims(), [2, 2], "{name}");
        let loss: f32 = model.loss(&out, &y).total.into_scalar();
        assert!(loss.is_finite() && loss > 0.0, "{name}: loss {loss}");
        let two = config.two_stream();
        assert_eq!(
            out.alpha.is_some(),
            two && *name != "type4",
            "{name}: alpha"
        );
        assert_eq!(
            out.att_r.is_some() || out.att_d.is_some(),
            !name.starts_with("type1") && !name.starts_with("type2"),
            "{name}: maps"
        );
        if let Some(t) = &out.logits_types {
            assert_eq!(t.dims(), [2, 4, 2]);
        }
    }
    assert!(PonNetConfig::preset("type9").is_none());
    assert!(PonNetConfig::preset("type1-infrared").is_none());
}

/// A tiny batch is overfit. Measured: the perception loss J_p falls to ~0 within 25 Adam steps
/// (lr 1e-3), while the attention-branch losses fall slowly (J_r 0.62 → 0.45, J_d 0.54 → 0.41
/// in 250 steps): their logits come through a 2-channel BatchNorm + ReLU bottleneck and a GAP,
/// so their scale grows only as fast as Adam moves γ and `att_conv2`. The test therefore asks
/// J_p to fall by ≥ 90 % and J_total by ≥ 20 % within 60 steps.
#[test]
fn a_tiny_batch_is_overfit() {
    let device = Device::flex().autodiff();
    device.seed(1);
    let mut model = PonNetConfig::preset("tiny").unwrap().init(&device);
    let mut optim = AdamConfig::new().init();
    let (x, y) = batch(4, 32, &device, 0.5);
    let mut history = Vec::new();
    for _ in 0..60 {
        let out = model.forward(x.clone());
        let parts = model.loss(&out, &y);
        history.push((
            parts.total.clone().into_scalar::<f32>(),
            parts.perception.into_scalar::<f32>(),
        ));
        let grads = GradientsParams::from_grads(parts.total.backward(), &model);
        model = optim.step(1e-3, model, grads);
    }
    let (first, last) = (history[0], history[history.len() - 1]);
    eprintln!(
        "overfit: J_total {} -> {}, J_p {} -> {}",
        first.0, last.0, first.1, last.1
    );
    assert!(
        last.1 <= 0.1 * first.1,
        "J_p went from {} to {}, not down by 90 %",
        first.1,
        last.1
    );
    assert!(
        last.0 <= 0.8 * first.0,
        "J_total went from {} to {}, not down by 20 %",
        first.0,
        last.0
    );
}

#[test]
fn predict_gives_probabilities_and_input_sized_maps() {
    let device = Device::flex();
    let model = PonNetConfig::preset("tiny").unwrap().init(&device);
    let (x, _) = batch(3, 32, &device, 0.0);
    let p = model.predict(x);
    let probs = values(p.p_dc.clone());
    assert_eq!(probs.len(), 3);
    assert!(probs.iter().all(|v| (0.0..=1.0).contains(v)));
    let decisions: Vec<bool> = p.is_dc.into_data().try_into_vec().unwrap();
    assert_eq!(
        decisions,
        probs.iter().map(|v| *v >= 0.5).collect::<Vec<_>>()
    );
    for map in [p.att_r.unwrap(), p.att_d.unwrap()] {
        assert_eq!(map.dims(), [3, 1, 32, 32]);
        assert!(values(map).iter().all(|v| (0.0..=1.0).contains(v)));
    }
}

#[test]
fn config_round_trips_through_json() {
    for name in PonNetConfig::preset_names() {
        let c = PonNetConfig::preset(name).unwrap();
        let back: PonNetConfig = serde_json::from_str(&c.to_json()).unwrap();
        assert_eq!(back.to_json(), c.to_json(), "{name}");
    }
}

/// Training on the project's ops (Flex: its own convolution and BatchNorm backward passes)
/// follows training on Burn's own ops (`ponnet_ops::with_burn_ops`, same device): the same
/// model and batches, a few SGD steps, the losses and the final outputs agree. (Not Adam:
/// its first steps move every parameter by ±lr whatever its gradient's size, so float-level
/// differences in near-zero gradients grow to lr-sized ones. Not NdArray as the reference:
/// Flex and NdArray differ more between themselves, on Burn's ops alone, than the two paths
/// on Flex: measured, after 3 SGD steps at 32² losses 1.65458 / 1.65460 on Flex, 1.67017 on
/// NdArray.)
#[test]
fn training_on_the_fast_path_tracks_burns_path() {
    let host = Device::flex();
    host.seed(3);
    let init = PonNetConfig::preset("tiny").unwrap().init(&host);
    let batches: Vec<_> = (0..3)
        .map(|i| batch(4, 64, &host, 0.2 * i as f64))
        .collect();
    let ad = host.clone().autodiff();
    let run = || {
        let mut model = init.clone().fork(&host).train();
        let mut optim = SgdConfig::new().init();
        let mut losses = Vec::new();
        for (x, y) in &batches {
            let x = PonNetInput {
                x_r: x.x_r.clone().autodiff(),
                x_d: x.x_d.clone().autodiff(),
                x_h: x.x_h.clone().autodiff(),
            };
            let y = PonNetTargets {
                any: y.any.clone().to_device(&ad),
                types: y.types.clone().map(|t| t.to_device(&ad)),
            };
            let parts = model.loss(&model.forward(x), &y);
            losses.push(parts.total.clone().into_scalar::<f32>());
            let grads = GradientsParams::from_grads(parts.total.backward(), &model);
            model = optim.step(0.05, model, grads);
        }
        let logits = values(model.valid().forward(batches[0].0.clone()).logits_p);
        (losses, logits)
    };
    let (fast, fast_out) = run();
    let (burn, burn_out) = ponnet_ops::with_burn_ops(run);
    eprintln!("losses: ops {fast:?}, Burn's ops {burn:?}");
    for (step, (a, b)) in fast.iter().zip(&burn).enumerate() {
        assert!(
            (a - b).abs() <= 1e-3 * b.abs().max(1.0),
            "step {step}: loss {a} on the ops vs {b} on Burn's path"
        );
    }
    let scale = burn_out.iter().fold(1f32, |m, v| m.max(v.abs()));
    for (a, b) in fast_out.iter().zip(&burn_out) {
        assert!(
            (a - b).abs() <= 1e-2 * scale,
            "after training: logit {a} vs {b} (scale {scale})"
        );
    }
}
