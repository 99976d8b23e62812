//! PonNet against the independent PyTorch reference: eval outputs (`ponnet_io`) and one
//! train-mode forward + backward (`ponnet_train_io` and the project's fixtures of more seeds
//! and sizes in `tests/fixtures/train`: loss, gradients, running statistics).

mod common;

use burn::module::Module;
use burn::tensor::{Device, Tensor};
use common::{
    Fixture, assert_close, cpu_devices, fixture_path, grads_by_torch_name, values, wgpu_device,
};
use ponnet_model::{PonNet, PonNetConfig, PonNetInput, PonNetTargets, reference_key_map};
use ponnet_resnet::LoadOptions;

/// The reference checkpoint in the default configuration: its one set of BatchNorm
/// statistics becomes both streams' (per-stream statistics), so evaluation matches PyTorch.
fn reference_model(device: &Device) -> PonNet {
    reference_model_with(PonNetConfig::new(), device)
}

/// The reference checkpoint with one set of running statistics blended by both streams, as
/// the PyTorch reference's `BatchNorm2d` keeps them (train-step buffers, the file's keys).
fn reference_model_one_set(device: &Device) -> PonNet {
    reference_model_with(
        PonNetConfig::new().with_per_stream_statistics(false),
        device,
    )
}

fn reference_model_with(config: PonNetConfig, device: &Device) -> PonNet {
    PonNet::from_checkpoint(&fixture_path("ponnet.safetensors"), Some(&config), device)
        .expect("reference checkpoint loads strictly")
}

fn input(io: &Fixture, device: &Device) -> (PonNetInput, PonNetTargets) {
    (
        PonNetInput {
            x_r: io.tensor("x_r", device),
            x_d: io.tensor("x_d", device),
            x_h: io.tensor("x_h", device),
        },
        PonNetTargets {
            any: io.int("y", device),
            types: None,
            privileged: None,
            involved: None,
        },
    )
}

/// Eval outputs on `device`: the shared backbone runs both streams as one batch of 2B; the
/// folded model (BatchNorm folded into its convolutions) must give the same numbers.
fn check_eval(name: &str, device: &Device) {
    let io = Fixture::open("ponnet_io.safetensors");
    let plain = reference_model(device);
    let folded = plain.clone().into_inference();
    let (x, y) = input(&io, device);
    let plain_out = plain.forward(x.clone());
    let plain_loss = plain.loss(&plain_out, &y);
    let folded_out = folded.forward(x);
    let folded_loss = folded.loss(&folded_out, &y);
    let runs = [
        ("plain", plain_out, plain_loss),
        ("inference", folded_out, folded_loss),
    ];
    for (variant, out, loss) in runs {
        let check = |label: &str, got: Option<Vec<f32>>| {
            let got = got.unwrap_or_else(|| panic!("{label} missing from the output"));
            assert_close(
                &format!("{name} {variant} {label}"),
                &got,
                &io.f32(label).1,
                1e-3,
                1e-3,
            );
        };
        check("logits_p", Some(values(out.logits_p.clone())));
        check("logits_r", out.logits_r.clone().map(values));
        check("logits_d", out.logits_d.clone().map(values));
        check("att_r", out.att_r.clone().map(values));
        check("att_d", out.att_d.clone().map(values));
        check("alpha", out.alpha.clone().map(values));
        check("loss_total", Some(values(loss.total)));
    }
}

#[test]
fn eval_outputs_match_the_reference_on_every_cpu_device() {
    for (name, device) in cpu_devices() {
        check_eval(name, &device);
    }
}

#[test]
fn eval_outputs_match_the_reference_on_wgpu() {
    if let Some(wgpu) = wgpu_device("ponnet eval parity") {
        check_eval("wgpu", &wgpu.device);
    }
}

/// The train-step fixtures: the shared one (seed 7, 64², ten gradients, five buffers) and the
/// project's own of more seeds and sizes (`tests/fixtures/train`, made by
/// `benches/pytorch/train_fixture.py` from the same weights; every parameter's gradient and
/// every running statistic).
fn train_fixtures() -> Vec<(String, Fixture)> {
    let mut all = vec![(
        "shared seed7-64".to_string(),
        Fixture::open("ponnet_train_io.safetensors"),
    )];
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/train");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "safetensors"))
        .collect();
    files.sort();
    for path in files {
        let name = path.file_stem().unwrap().to_string_lossy().into_owned();
        all.push((name, Fixture::open_path(&path)));
    }
    assert!(
        all.len() >= 8,
        "the shared fixture and the project's own ({})",
        dir.display()
    );
    all
}

/// `got` at the fixture's `index.<param>` (a sampled large tensor) or whole.
fn stored_elements(io: &Fixture, param: &str, got: &(Vec<usize>, Vec<f32>)) -> Vec<f32> {
    let index = format!("index.{param}");
    if io.has(&index) {
        return io.ints(&index).iter().map(|&i| got.1[i as usize]).collect();
    }
    assert_eq!(got.0, io.f32(&format!("grad.{param}")).0, "{param} shape");
    got.1.clone()
}

/// `‖got − want‖ / ‖want‖`.
fn relative_l2(got: &[f32], want: &[f32]) -> f64 {
    assert_eq!(got.len(), want.len());
    let (mut d, mut w) = (0f64, 0f64);
    for (g, x) in got.iter().zip(want) {
        assert!(g.is_finite(), "non-finite gradient {g}");
        d += (*g as f64 - *x as f64).powi(2);
        w += (*x as f64).powi(2);
    }
    (d / w).sqrt()
}

/// One train-mode forward + backward of fixture `io` on `device` (autodiff added here): the
/// loss, every stored gradient and every stored running statistic after the step.
fn check_train_step(name: &str, io: &Fixture, device: &Device) {
    let device = device.clone().autodiff();
    let model = reference_model_one_set(&device);
    let (x, y) = input(io, &device);
    let out = model.forward(x);
    let loss = model.loss(&out, &y);
    assert_close(
        &format!("{name} train loss_total"),
        &values(loss.total.clone()),
        &io.f32("loss_total").1,
        1e-3,
        1e-3,
    );
    let grads = loss.total.backward();
    let map = reference_key_map(model.config());
    let got = grads_by_torch_name(&model, &grads, &map);
    // Some gradients are zero by construction (a BatchNorm's β feeding a convolution and
    // another BatchNorm): the reference stores f64 rounding noise there, f32 gives its own.
    // Such a tensor must stay below ZERO of the fixture's largest gradient, both sides.
    const ZERO: f32 = 1e-6;
    const GRAD_L2: f64 = 2e-2;
    let grad_keys: Vec<String> = io
        .keys()
        .into_iter()
        .filter(|k| k.starts_with("grad."))
        .collect();
    let largest = grad_keys
        .iter()
        .flat_map(|k| io.f32(k).1)
        .fold(0f32, |m, v| m.max(v.abs()));
    let mut checked = 0;
    for key in &grad_keys {
        let param = &key["grad.".len()..];
        let g = got
            .get(param)
            .unwrap_or_else(|| panic!("{name}: no gradient for {param}"));
        let g = stored_elements(io, param, g);
        let want = io.f32(key).1;
        let max = |v: &[f32]| v.iter().fold(0f32, |m, x| m.max(x.abs()));
        if max(&want) <= ZERO * largest {
            let floor = ZERO * largest;
            assert!(
                max(&g) <= floor,
                "{name} {key}: zero by construction, got max |{}| > {floor:e}",
                max(&g)
            );
        } else if io.has("index.backbone.layer4.1.conv2.weight")
            || io.has("grad.backbone.bn1.weight")
        {
            // The project's fixtures: f32 rounding still flips a few ReLU switches on the
            // large maps the generator does not screen (one in layer1 of seed15-64 moves
            // that block's BatchNorm β gradient by 1.4 % in L2 on Flex and NdArray alike);
            // on the small maps a single flip moves whole tensors by a few per cent, and
            // the generator keeps every switch there 5e-6 std from flipping. A wrong
            // layer is off by O(1).
            let err = relative_l2(&g, &want);
            eprintln!("{name} {key}: relative L2 error {err:.2e}");
            assert!(
                err <= GRAD_L2,
                "{name} {key}: relative L2 error {err:e} > {GRAD_L2}"
            );
        } else {
            // Fixture README: rtol 1e-2 is acceptable for gradients through batch-stat BN.
            assert_close(&format!("{name} {key}"), &g, &want, 1e-2, 1e-3);
        }
        checked += 1;
    }
    // The shared fixture stores ten gradients; the project's own every parameter's.
    assert!(
        checked == 10 || checked == got.len(),
        "{name}: {checked} of {} gradients",
        got.len()
    );
    // Running statistics after the forward, read back through the checkpoint writer.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("after.safetensors");
    model.valid().save_reference(&path).unwrap(); // valid() syncs the running states
    let after = Fixture::open_path(&path);
    let mut checked = 0;
    for key in io.keys() {
        if let Some(buffer) = key.strip_prefix("after.") {
            assert_close(
                &format!("{name} {key}"),
                &after.f32(buffer).1,
                &io.f32(&key).1,
                1e-3,
                1e-3,
            );
            checked += 1;
        }
    }
    assert!(checked >= 5, "{name}: {checked} buffers compared");
}

/// Every train-step fixture on every CPU device: Flex (the project's kernels and their
/// backward passes) and NdArray (Burn's own ops).
#[test]
fn train_step_matches_the_reference_loss_gradients_and_running_stats() {
    let fixtures = train_fixtures();
    for (name, device) in cpu_devices() {
        for (fixture, io) in &fixtures {
            check_train_step(&format!("{name} {fixture}"), io, &device);
        }
    }
}

#[test]
fn train_step_matches_the_reference_on_wgpu() {
    if let Some(wgpu) = wgpu_device("ponnet train-mode parity") {
        for (fixture, io) in train_fixtures() {
            check_train_step(&format!("wgpu {fixture}"), &io, &wgpu.device);
        }
    }
}

#[test]
fn parity_fails_when_a_layer_is_wrong() {
    // Break one BatchNorm (its running mean) and the eval output must leave the tolerance.
    let io = Fixture::open("ponnet_io.safetensors");
    let device = Device::flex();
    let mut model = reference_model(&device);
    let ponnet::model::Streams::Two(streams) = &mut model.streams else {
        panic!("the reference model has two streams");
    };
    let bn = &mut streams.att_rgb.bn_att;
    let shifted = bn.running_mean.value().add_scalar(0.5);
    bn.running_mean = burn::module::RunningState::new(shifted);
    let (x, _) = input(&io, &device);
    let got = values(model.forward(x).logits_r.unwrap());
    let want = io.f32("logits_r").1;
    let max_diff = got
        .iter()
        .zip(&want)
        .map(|(g, w)| (g - w).abs())
        .fold(0f32, f32::max);
    assert!(
        max_diff > 1e-2,
        "a broken BN went unnoticed (max diff {max_diff})"
    );
}

#[test]
fn reference_checkpoint_round_trip_and_key_errors() {
    let device = Device::flex();
    let model = reference_model_one_set(&device);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ponnet.safetensors");
    model.save_reference(&path).unwrap();
    // Same key set as the reference file, config read back from the metadata.
    let reference_keys = Fixture::open("ponnet.safetensors").keys();
    assert_eq!(Fixture::open_path(&path).keys(), reference_keys);
    // Per-stream statistics add the depth stream's pair beside each backbone BatchNorm's.
    let per_stream = dir.path().join("per-stream.safetensors");
    reference_model(&device)
        .save_reference(&per_stream)
        .unwrap();
    let extra: Vec<String> = Fixture::open_path(&per_stream)
        .keys()
        .into_iter()
        .filter(|k| !reference_keys.contains(k))
        .collect();
    assert!(!extra.is_empty());
    assert!(extra.iter().all(|k| k.starts_with("backbone.")
        && (k.ends_with(".running_mean_depth") || k.ends_with(".running_var_depth"))));
    let back = PonNet::from_checkpoint(&per_stream, None, &device).unwrap();
    assert!(back.has_depth_statistics());
    let back = PonNet::from_checkpoint(&path, None, &device).unwrap();
    let io = Fixture::open("ponnet_io.safetensors");
    let (x, _) = input(&io, &device);
    let (a, b) = (model.forward(x.clone()), back.forward(x));
    assert_eq!(values(a.logits_p), values(b.logits_p));
    assert_eq!(values(a.att_d.unwrap()), values(b.att_d.unwrap()));

    // One key removed, one tensor mis-shaped: each error names its key.
    let bytes = std::fs::read(&path).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let write = |skip: &str, reshape: &str| {
        let tensors: Vec<_> = st
            .tensors()
            .into_iter()
            .filter(|(k, _)| k != skip)
            .map(|(k, v)| {
                let mut shape = v.shape().to_vec();
                if k == reshape {
                    shape = vec![shape.iter().product()];
                }
                (
                    k,
                    safetensors::tensor::TensorView::new(v.dtype(), shape, v.data()).unwrap(),
                )
            })
            .collect();
        let p = dir.path().join("broken.safetensors");
        safetensors::serialize_to_file(tensors, None, &p).unwrap();
        p
    };
    let p = write("fusion.v.weight", "");
    let err = PonNetConfig::new()
        .init(&device)
        .load_reference(&p, &LoadOptions::strict())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("missing keys (1): fusion.v.weight") && err.contains("broken.safetensors"),
        "{err}"
    );
    let p = write("", "head.2.weight");
    let err = PonNetConfig::new()
        .init(&device)
        .load_reference(&p, &LoadOptions::strict())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("mis-shaped keys (1): head.2.weight: expected [16, 256], found [4096]"),
        "{err}"
    );
    let _ = Tensor::<1>::zeros([1], &device);
}
