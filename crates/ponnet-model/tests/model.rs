//! PonNet's structure: parameter counts, gradients reaching every parameter, every preset
//! running, a tiny batch overfit, prediction outputs.

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::{AdamConfig, GradientsParams, SgdConfig};
use burn::tensor::Gradients;
use burn::tensor::{Device, Distribution, Int, Tensor};
use ponnet_domain::{DcPhase, Privileged};
use ponnet_model::{
    InvolvedTargets, PonNet, PonNetConfig, PonNetInput, PonNetTargets, Preset, PrivilegedTargets,
};
use ponnet_resnet::trainable_param_count;

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .expect("f32 data")
}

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
    // Privileged labels that follow the class (a DC sample hit in the lowering phase).
    let privileged: Vec<Privileged> = (0..b)
        .map(|i| Privileged {
            peak_speeds: [0.2 * (i % 2) as f32, 0.01, 0.0, 0.05 * i as f32],
            swept_path_hit: i % 2 == 1,
            max_displacement: 0.02 * (i % 2) as f32,
            dc_phase: if i % 2 == 1 {
                DcPhase::Lower
            } else {
                DcPhase::None
            },
        })
        .collect();
    let square = involved_square(size);
    let masks: Vec<Option<&[bool]>> = (0..b)
        .map(|i| (i % 2 == 1).then_some(&square[..]))
        .collect();
    (
        PonNetInput { x_r, x_d, x_h },
        PonNetTargets {
            any,
            types: Some(types),
            privileged: Some(PrivilegedTargets::of(&privileged, device)),
            involved: Some(InvolvedTargets::of(&masks, size, device)),
        },
    )
}

/// An `S × S` mask whose top-left quarter shows the involved body.
fn involved_square(size: usize) -> Vec<bool> {
    (0..size * size)
        .map(|i| i / size < size / 2 && i % size < size / 2)
        .collect()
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

/// Every trainable parameter's module path and gradient (`None` where the backward pass did
/// not reach it), in visit order.
fn param_grads(model: &PonNet, grads: &Gradients) -> Vec<(String, Option<Vec<f32>>)> {
    struct Collect<'a> {
        grads: &'a Gradients,
        path: Vec<String>,
        out: Vec<(String, Option<Vec<f32>>)>,
    }
    impl ModuleVisitor for Collect<'_> {
        fn enter_module(&mut self, name: &str, _container: &str) {
            self.path.push(name.to_string());
        }
        fn exit_module(&mut self, _name: &str, _container: &str) {
            self.path.pop();
        }
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            if param.is_require_grad() {
                let g = param.val().grad(self.grads).map(values);
                self.out
                    .push((format!("{} ({})", self.path.join("."), param.id), g));
            }
        }
    }
    let mut collect = Collect {
        grads,
        path: vec![],
        out: vec![],
    };
    model.visit(&mut collect);
    collect.out
}

/// The gradients [`param_grads`] found, without the parameters it did not reach.
fn reached(grads: Vec<(String, Option<Vec<f32>>)>) -> Vec<(String, Vec<f32>)> {
    grads
        .into_iter()
        .filter_map(|(n, g)| Some((n, g?)))
        .collect()
}

#[test]
fn one_backward_reaches_every_trainable_parameter() {
    let device = Device::flex().autodiff();
    for preset in [
        Preset::PonNet,
        Preset::PonNetTypes,
        Preset::PonNetPrivileged,
    ] {
        let model = preset.config().with_input_size(64).init(&device);
        let (x, y) = batch(4, 64, &device, 0.3);
        let out = model.forward(x);
        let grads = model.loss(&out, &y).total.backward();
        let all = param_grads(&model, &grads);
        let without: Vec<&String> = all
            .iter()
            .filter(|(_, g)| {
                !g.as_ref().is_some_and(|g| {
                    g.iter().all(|v| !v.is_nan()) && g.iter().any(|v| v.abs() > 0.0)
                })
            })
            .map(|(name, _)| name)
            .collect();
        assert!(
            all.len() > 100,
            "{preset}: visited {} parameters",
            all.len()
        );
        assert!(without.is_empty(), "{preset}: no gradient for {without:?}");
    }
}

#[test]
fn every_preset_runs_a_forward_and_a_loss_at_64() {
    let device = Device::flex();
    for preset in Preset::all() {
        let name = preset.name();
        let config = preset.config().with_input_size(64);
        let model = config.init(&device);
        let (x, y) = batch(2, 64, &device, 0.0);
        let out = model.forward(x);
        assert_eq!(out.logits_p.dims(), [2, 2], "{name}");
        let loss: f32 = model.loss(&out, &y).total.into_scalar();
        assert!(loss.is_finite() && loss > 0.0, "{name}: loss {loss}");
        let two = config.two_stream();
        assert_eq!(
            out.alpha.is_some(),
            two && preset != Preset::Type4,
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
        let loss = model.loss(&out, &y);
        let privileged = preset == Preset::PonNetPrivileged;
        assert_eq!(out.privileged.is_some(), privileged, "{name}");
        assert_eq!(loss.privileged.is_some(), privileged, "{name}");
        let supervised = preset == Preset::PonNetAttSupervised;
        assert_eq!(loss.attention.is_some(), supervised, "{name}");
        if let Some(j) = &loss.attention {
            let j = j.clone().into_scalar::<f32>();
            assert!(j > 0.0, "{name}: attention loss {j}");
        }
        // J_total = λ_r J_r + λ_d J_d + λ_p J_p (+ λ_type J_type + λ_priv J_priv + λ_att J_att).
        let c = &config;
        let part = |t: &Option<Tensor<1>>| t.clone().map_or(0.0, |t| t.into_scalar::<f32>()) as f64;
        let want = c.lambda_r * part(&loss.rgb)
            + c.lambda_d * part(&loss.depth)
            + c.lambda_p * loss.perception.clone().into_scalar::<f32>() as f64
            + c.lambda_type * part(&loss.types)
            + c.lambda_privileged * part(&loss.privileged)
            + c.lambda_attention * part(&loss.attention);
        let got: f32 = loss.total.clone().into_scalar();
        assert!((got as f64 - want).abs() < 1e-4, "{name}: {got} vs {want}");
        if let Some(p) = &out.privileged {
            assert_eq!(
                (p.peak_speeds.dims(), p.swept_path_hit.dims()),
                ([2, 4], [2, 2])
            );
            assert_eq!(
                (p.max_displacement.dims(), p.dc_phase.dims()),
                ([2], [2, DcPhase::ALL.len()])
            );
        }
    }
}

/// A configuration written before the auxiliary heads and the attention supervision (no
/// `lambda_privileged`, no `lambda_attention`) still reads, with the default weights, and
/// builds the model it describes.
#[test]
fn a_configuration_from_before_the_privileged_heads_still_loads() {
    let mut json: serde_json::Value = serde_json::from_str(&PonNetConfig::new().to_json()).unwrap();
    json.as_object_mut().unwrap().remove("lambda_privileged");
    json.as_object_mut().unwrap().remove("lambda_attention");
    assert!(serde_json::from_value::<PonNetConfig>(json.clone()).is_err());
    let old = PonNetConfig::from_json_value(json).unwrap();
    assert_eq!(old.lambda_privileged, PonNetConfig::new().lambda_privileged);
    assert_eq!(
        old.lambda_attention, 0.0,
        "unsupervised, as the paper's model"
    );
    assert_eq!(old.to_json(), PonNetConfig::new().to_json());
}

/// The share of a map's mass in its top-left quarter (where [`involved_square`] puts the
/// involved body), averaged over the DC samples (odd indices) of the batch.
fn mass_on_the_square(map: Tensor<4>) -> f32 {
    let [b, _, h, w] = map.dims();
    let v = values(map);
    let share = |i: usize| {
        let m = &v[i * h * w..(i + 1) * h * w];
        let on: f32 = (0..h * w)
            .filter(|k| k / w < h / 2 && k % w < w / 2)
            .map(|k| m[k])
            .sum();
        on / m.iter().sum::<f32>()
    };
    let dc: Vec<f32> = (0..b).filter(|i| i % 2 == 1).map(share).collect();
    dc.iter().sum::<f32>() / dc.len() as f32
}

/// Supervising the maps moves them onto the involved body: with only the supervision's
/// loss, 40 Adam steps on a tiny batch lower it and raise both maps' share of mass on the
/// involved quarter of the DC samples above the quarter a flat map puts there.
#[test]
fn supervised_maps_move_onto_the_involved_body() {
    let device = Device::flex().autodiff();
    device.seed(2);
    let config = Preset::Tiny
        .config()
        .with_input_size(64)
        .with_lambda_attention(1.0);
    let mut model = config.init(&device);
    let mut optim = AdamConfig::new().init();
    let (x, y) = batch(4, 64, &device, 0.3);
    let mut losses = Vec::new();
    for _ in 0..40 {
        let out = model.forward(x.clone());
        let j = model.loss(&out, &y).attention.expect("supervised");
        losses.push(j.clone().into_scalar::<f32>());
        let grads = GradientsParams::from_grads(j.backward(), &model);
        model = optim.step(1e-2, model, grads);
    }
    let out = model.forward(x);
    let (r, d) = (out.att_r.unwrap(), out.att_d.unwrap());
    let (share_r, share_d) = (mass_on_the_square(r), mass_on_the_square(d));
    eprintln!(
        "J_att {} -> {}; mass on the body {share_r}, {share_d}",
        losses[0], losses[39]
    );
    assert!(
        losses[39] < 0.5 * losses[0],
        "J_att {} -> {}",
        losses[0],
        losses[39]
    );
    assert!(
        share_r > 0.5 && share_d > 0.5,
        "shares {share_r}, {share_d} (flat: 0.25)"
    );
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
    let mut model = Preset::Tiny.config().init(&device);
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
    let model = Preset::Tiny.config().init(&device);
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
    for preset in Preset::all() {
        let (name, c) = (preset.name(), preset.config());
        let back: PonNetConfig = serde_json::from_str(&c.to_json()).unwrap();
        assert_eq!(back.to_json(), c.to_json(), "{name}");
    }
}

fn norm(v: impl Iterator<Item = f32>) -> f32 {
    v.map(|x| x * x).sum::<f32>().sqrt()
}

/// Training on the project's ops (Flex: its own convolutions, Winograd's included, and
/// BatchNorm backward passes) computes what training on Burn's own ops computes
/// (`ponnet_ops::with_burn_ops`, same device), along a few SGD steps: at each step both paths
/// take the loss and every gradient at the same parameters, and the step follows Burn's
/// gradients. Losses agree within 1e-4; each parameter's gradient lies within 1e-2 of its
/// norm of Burn's, plus twice the distance between Burn's ops on Flex and on NdArray for the
/// same parameters (the float-rounding noise of that gradient); the trained model's
/// evaluation outputs agree within 1e-3.
///
/// Compared step by step, not as two trajectories: with BatchNorm over 16 values per channel
/// (layer4 at 64², batch 4) float-rounding differences of the forward grow into gradient
/// differences (measured at step 0: layer3.1's `bn2.beta` 1.1 % off on the ops and 1.1 % on
/// Burn's NdArray, both against Burn's Flex; the branches' `bn_att.beta`, whose true gradient
/// is 0 — `bn_att2` removes any shift — more than 100 %), and trajectories part within three
/// steps (losses 1.5399 / 1.5385 after one step at lr 0.05, 1.7014 / 1.6769 after two). Not
/// Adam: its first steps move every parameter by ±lr whatever its gradient's size.
#[test]
#[allow(deprecated)] // NdArray: the second Burn backend, the rounding yardstick
fn training_on_the_fast_path_tracks_burns_path() {
    let host = Device::flex();
    host.seed(3);
    let init = Preset::Tiny.config().init(&host);
    let batches: Vec<_> = (0..3)
        .map(|i| batch(4, 64, &host, 0.2 * i as f64))
        .collect();
    let ad = host.clone().autodiff();
    let mut model = init.fork(&host).train();
    let mut optim = SgdConfig::new().init();
    for (step, (x, y)) in batches.iter().enumerate() {
        let x = PonNetInput {
            x_r: x.x_r.clone().autodiff(),
            x_d: x.x_d.clone().autodiff(),
            x_h: x.x_h.clone().autodiff(),
        };
        let y = PonNetTargets {
            any: y.any.clone().to_device(&ad),
            types: y.types.clone().map(|t| t.to_device(&ad)),
            privileged: None,
            involved: None,
        };
        let gradients = |model: &ponnet_model::PonNet| {
            let total = model.loss(&model.forward(x.clone()), &y).total;
            let loss = total.clone().into_scalar::<f32>();
            let grads = total.backward();
            let found = reached(param_grads(model, &grads));
            (loss, found, GradientsParams::from_grads(grads, model))
        };
        let (fast_loss, fast, _) = gradients(&model);
        let (burn_loss, burn, params) = ponnet_ops::with_burn_ops(|| gradients(&model));
        // The same step on NdArray (Burn's ops): the rounding noise of each gradient.
        let nd_host = Device::ndarray();
        let nd = nd_host.clone().autodiff();
        let on_nd = |t: &Tensor<4>| t.clone().inner().to_device(&nd_host).autodiff();
        let x_nd = PonNetInput {
            x_r: on_nd(&x.x_r),
            x_d: on_nd(&x.x_d),
            x_h: x.x_h.clone().inner().to_device(&nd_host).autodiff(),
        };
        let y_nd = PonNetTargets {
            any: y.any.clone().to_device(&nd),
            types: y.types.clone().map(|t| t.to_device(&nd)),
            privileged: None,
            involved: None,
        };
        let model_nd = model.clone().fork(&nd);
        let total = model_nd.loss(&model_nd.forward(x_nd), &y_nd).total;
        let noise = reached(param_grads(&model_nd, &total.backward()));
        assert!(
            (fast_loss - burn_loss).abs() <= 1e-4 * burn_loss.abs().max(1.0),
            "step {step}: loss {fast_loss} on the ops vs {burn_loss} on Burn's path"
        );
        assert_eq!(
            fast.len(),
            burn.len(),
            "step {step}: gradients of different parameters"
        );
        assert_eq!(noise.len(), burn.len(), "step {step}: NdArray's gradients");
        assert!(fast.len() > 100, "step {step}: {} gradients", fast.len());
        for (((name, a), (_, b)), (_, c)) in fast.iter().zip(&burn).zip(&noise) {
            let diff = norm(a.iter().zip(b).map(|(a, b)| a - b));
            let size = norm(b.iter().copied());
            let rounding = norm(c.iter().zip(b).map(|(c, b)| c - b));
            assert!(
                diff <= 1e-2 * size + 2.0 * rounding + 1e-6,
                "step {step}: gradient of {name} off by {diff} (norm {size}, NdArray off by \
                 {rounding})"
            );
        }
        model = optim.step(0.05, model, params);
    }
    let eval = model.valid();
    let fast_out = values(eval.forward(batches[0].0.clone()).logits_p);
    let burn_out = values(ponnet_ops::with_burn_ops(|| {
        eval.forward(batches[0].0.clone()).logits_p
    }));
    let scale = burn_out.iter().fold(1f32, |m, v| m.max(v.abs()));
    for (a, b) in fast_out.iter().zip(&burn_out) {
        assert!(
            (a - b).abs() <= 1e-3 * scale,
            "after training: logit {a} vs {b} (scale {scale})"
        );
    }
}
