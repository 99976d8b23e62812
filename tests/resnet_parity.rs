//! ResNet-18 against torchvision (fixtures `resnet18*.safetensors`), on Flex, NdArray and
//! wgpu (when the machine has an adapter),
//! plus torchvision checkpoint round trips and loader errors.

mod common;

use burn::tensor::{Device, Tensor};
use common::{Fixture, assert_close, cpu_devices, fixture_path, values, wgpu_device};
use ponnet_resnet::{Norm, ResNet, ResNetConfig, TorchvisionLoad, WeightsError};

/// ResNet-18 in eval mode on `device`, plain and with BatchNorm folded into the convolutions
/// (the project's convolution op on Flex, Burn's convolution elsewhere).
fn check_resnet18_eval(name: &str, device: &Device) {
    let io = Fixture::open("resnet18_io.safetensors");
    let model = ResNetConfig::resnet18()
        .init(device)
        .load_torchvision(
            &fixture_path("resnet18.safetensors"),
            &TorchvisionLoad::strict(),
        )
        .expect("torchvision checkpoint loads strictly");
    check_outputs(name, "plain", &model, &io, device);
    check_outputs(name, "folded", &model.fold_batch_norm(), &io, device);
}

/// layer3 and the logits of `model` against the fixture.
fn check_outputs<N: Norm>(
    name: &str,
    variant: &str,
    model: &ResNet<N>,
    io: &Fixture,
    device: &Device,
) {
    let input: Tensor<4> = io.tensor("input", device);
    let layer3 = model.forward_pre(input.clone());
    let logits = model.forward(input);
    assert_eq!(layer3.dims(), [2, 256, 14, 14]);
    assert_eq!(logits.dims(), [2, 1000]);
    assert_close(
        &format!("{name} {variant} layer3"),
        &values(layer3),
        &io.f32("layer3").1,
        1e-3,
        1e-3,
    );
    assert_close(
        &format!("{name} {variant} logits"),
        &values(logits),
        &io.f32("logits").1,
        1e-3,
        1e-3,
    );
}

#[test]
fn resnet18_eval_matches_torchvision_on_every_cpu_device() {
    for (name, device) in cpu_devices() {
        check_resnet18_eval(name, &device);
    }
}

#[test]
fn resnet18_eval_matches_torchvision_on_wgpu() {
    if let Some(wgpu) = wgpu_device("resnet18 eval parity") {
        check_resnet18_eval("wgpu", &wgpu.device);
    }
}

#[test]
fn torchvision_round_trip_keeps_names_and_outputs() {
    let device = burn::tensor::Device::flex();
    let src = fixture_path("resnet18.safetensors");
    let model = ResNetConfig::resnet18()
        .init(&device)
        .load_torchvision(&src, &TorchvisionLoad::strict())
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("rt.safetensors");
    model.save_torchvision(&out).unwrap();
    assert_eq!(
        Fixture::open_path(&out).keys(),
        Fixture::open("resnet18.safetensors").keys()
    );
    let back = ResNetConfig::resnet18()
        .init(&device)
        .load_torchvision(&out, &TorchvisionLoad::strict())
        .unwrap();
    let x: Tensor<4> = Tensor::random([1, 3, 64, 64], burn::tensor::Distribution::Default, &device);
    assert_eq!(values(model.forward(x.clone())), values(back.forward(x)));
}

/// Writes a copy of the torchvision fixture with `edit` applied to its tensor list.
fn edited_checkpoint(
    dir: &std::path::Path,
    edit: impl Fn(&mut Vec<(String, Vec<usize>, Vec<u8>, safetensors::Dtype)>),
) -> std::path::PathBuf {
    let bytes = std::fs::read(fixture_path("resnet18.safetensors")).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let mut tensors: Vec<_> = st
        .tensors()
        .into_iter()
        .map(|(k, v)| (k, v.shape().to_vec(), v.data().to_vec(), v.dtype()))
        .collect();
    edit(&mut tensors);
    let views: Vec<_> = tensors
        .iter()
        .map(|(k, s, d, t)| {
            (
                k.clone(),
                safetensors::tensor::TensorView::new(*t, s.clone(), d).unwrap(),
            )
        })
        .collect();
    let path = dir.join("edited.safetensors");
    safetensors::serialize_to_file(views, None, &path).unwrap();
    path
}

fn mismatch(err: WeightsError) -> (Vec<String>, Vec<String>, Vec<String>, String) {
    let text = err.to_string();
    match err {
        WeightsError::Mismatch {
            missing,
            unexpected,
            mis_shaped,
            ..
        } => (missing, unexpected, mis_shaped, text),
        other => panic!("expected a key mismatch, got {other}"),
    }
}

#[test]
fn loader_names_missing_unexpected_and_mis_shaped_keys() {
    let device = burn::tensor::Device::flex();
    let dir = tempfile::tempdir().unwrap();
    let init = || ResNetConfig::resnet18().init(&device);

    let p = edited_checkpoint(dir.path(), |t| {
        t.retain(|(k, ..)| k != "layer2.0.downsample.1.running_var")
    });
    let (missing, unexpected, shaped, text) = mismatch(
        init()
            .load_torchvision(&p, &TorchvisionLoad::strict())
            .unwrap_err(),
    );
    assert_eq!(missing, vec!["layer2.0.downsample.1.running_var"]);
    assert!(unexpected.is_empty() && shaped.is_empty());
    assert!(
        text.contains("edited.safetensors") && text.contains("layer2.0.downsample.1.running_var"),
        "{text}"
    );

    let p = edited_checkpoint(dir.path(), |t| {
        let (_, shape, data, _) = t
            .iter_mut()
            .find(|(k, ..)| k == "layer1.0.conv1.weight")
            .unwrap();
        *shape = vec![64, 64, 9];
        let _ = data;
    });
    let (_, _, shaped, _) = mismatch(
        init()
            .load_torchvision(&p, &TorchvisionLoad::strict())
            .unwrap_err(),
    );
    assert_eq!(shaped.len(), 1);
    assert!(shaped[0].starts_with("layer1.0.conv1.weight"), "{shaped:?}");

    let p = edited_checkpoint(dir.path(), |t| {
        let extra = t.iter().find(|(k, ..)| k == "fc.bias").unwrap().clone();
        t.push(("fc2.bias".into(), extra.1, extra.2, extra.3));
    });
    let (_, unexpected, _, _) = mismatch(
        init()
            .load_torchvision(&p, &TorchvisionLoad::strict())
            .unwrap_err(),
    );
    assert_eq!(unexpected, vec!["fc2.bias"]);
}

#[test]
fn a_conv1_weight_of_the_wrong_rank_is_an_error_not_a_panic() {
    // The RGB → 6-channel filter copy only touches a [C, 3, k, k] tensor; anything else is
    // left to the strict loader, which names the key.
    let dir = tempfile::tempdir().unwrap();
    let device = burn::tensor::Device::flex();
    for shape in [vec![9408], vec![]] {
        let p = edited_checkpoint(dir.path(), |t| {
            let (_, s, data, _) = t.iter_mut().find(|(k, ..)| k == "conv1.weight").unwrap();
            if shape.is_empty() {
                data.truncate(4);
            }
            *s = shape.clone();
        });
        let err = ResNetConfig::resnet18()
            .with_in_channels(6)
            .init(&device)
            .load_torchvision(&p, &TorchvisionLoad::strict().with_conv1_from_rgb())
            .unwrap_err();
        let (_, _, shaped, _) = mismatch(err);
        assert!(
            shaped.iter().any(|k| k.starts_with("conv1.weight")),
            "{shaped:?}"
        );
    }
}

#[test]
fn partial_loading_is_an_explicit_opt_in() {
    let device = burn::tensor::Device::flex();
    let src = fixture_path("resnet18.safetensors");
    // A 10-class model: strict fails on fc, ignoring fc loads the rest.
    let ten = || {
        ResNetConfig::resnet18()
            .with_num_classes(Some(10))
            .init(&device)
    };
    let (_, _, shaped, _) = mismatch(
        ten()
            .load_torchvision(&src, &TorchvisionLoad::strict())
            .unwrap_err(),
    );
    assert_eq!(shaped.len(), 2, "{shaped:?}");
    let model = ten()
        .load_torchvision(&src, &TorchvisionLoad::backbone())
        .unwrap();
    let full = ResNetConfig::resnet18()
        .init(&device)
        .load_torchvision(&src, &TorchvisionLoad::strict())
        .unwrap();
    let x: Tensor<4> = Tensor::random([1, 3, 32, 32], burn::tensor::Distribution::Default, &device);
    assert_eq!(
        values(model.forward_pre(x.clone())),
        values(full.forward_pre(x.clone()))
    );

    // A 6-channel conv1 from RGB filters: the same image twice gives the RGB activations.
    let six = ResNetConfig::resnet18()
        .with_in_channels(6)
        .init(&device)
        .load_torchvision(&src, &TorchvisionLoad::strict().with_conv1_from_rgb())
        .unwrap();
    let x6 = Tensor::cat(vec![x.clone(), x.clone()], 1);
    assert_close(
        "6-channel conv1",
        &values(six.forward(x6)),
        &values(full.forward(x)),
        1e-4,
        1e-5,
    );
}

#[test]
fn unreadable_files_are_errors_naming_the_file() {
    let device = burn::tensor::Device::flex();
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("garbage.safetensors");
    std::fs::write(&bad, b"not a safetensors file at all").unwrap();
    for path in [
        bad,
        dir.path().join("absent.pth"),
        dir.path().join("weights.onnx"),
    ] {
        std::fs::write(dir.path().join("weights.onnx"), b"x").unwrap();
        let err = ResNetConfig::resnet18()
            .init(&device)
            .load_torchvision(&path, &TorchvisionLoad::strict())
            .unwrap_err();
        assert!(matches!(err, WeightsError::Read { .. }), "{err}");
        assert!(
            err.to_string()
                .contains(path.file_name().unwrap().to_str().unwrap()),
            "{err}"
        );
    }
}

#[test]
fn resnet50_has_torchvision_parameter_count_and_shapes() {
    let device = burn::tensor::Device::flex();
    let model = ResNetConfig::resnet50().init(&device);
    // torchvision: resnet50 25,557,032 and resnet18 11,689,512 trainable parameters
    assert_eq!(ponnet_resnet::trainable_param_count(&model), 25_557_032);
    let r18 = ResNetConfig::resnet18().init(&device);
    assert_eq!(ponnet_resnet::trainable_param_count(&r18), 11_689_512);
    let x: Tensor<4> = Tensor::zeros([1, 3, 64, 64], &device);
    assert_eq!(model.forward_pre(x.clone()).dims(), [1, 1024, 4, 4]);
    assert_eq!(model.forward(x).dims(), [1, 1000]);
}
