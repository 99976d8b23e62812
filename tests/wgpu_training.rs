//! A few training steps of the `small` preset on `wgpu.autodiff()`: the loss falls, and it
//! follows Flex's step by step from the same weights and batch.

mod common;

use std::path::Path;

use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Int, Tensor, TensorData};
use common::wgpu_device;
use ponnet::{PonNet, PonNetInput, PonNetTargets, Preset};

const STEPS: usize = 4;
const BATCH: usize = 4;
const SIZE: usize = 32;

/// A fixed batch whose values are a function of the index (no RNG: the same on every device).
fn batch(device: &Device) -> (PonNetInput, PonNetTargets) {
    let image = |phase: f32| {
        let n = BATCH * 3 * SIZE * SIZE;
        let v: Vec<f32> = (0..n).map(|i| (i as f32 * 0.013 + phase).sin()).collect();
        Tensor::<4>::from_data(TensorData::new(v, [BATCH, 3, SIZE, SIZE]), device)
    };
    let x_h = vec![
        0.1, 0.05, 0.2, 1.0, 0.07, 0.15, 0.07, 0.75, 0.2, 0.1, 0.1, 0.9, 0.05, 0.05, 0.3, 1.2,
    ];
    (
        PonNetInput {
            x_r: image(0.0),
            x_d: image(1.3),
            x_h: Tensor::from_data(TensorData::new(x_h, [BATCH, 4]), device),
        },
        PonNetTargets {
            any: Tensor::<1, Int>::from_data(TensorData::new(vec![0i64, 1, 1, 0], [BATCH]), device),
            types: None,
            privileged: None,
            involved: None,
        },
    )
}

/// The training loss before each of `STEPS` Adam steps on one fixed batch.
fn losses(checkpoint: &Path, device: &Device) -> Vec<f32> {
    let ad = device.clone().autodiff();
    let mut model = PonNet::from_checkpoint(checkpoint, None, &ad).expect("checkpoint loads");
    let mut optim = AdamConfig::new().init();
    let (x, y) = batch(&ad);
    let mut out = Vec::new();
    for _ in 0..STEPS {
        let forward = model.forward(x.clone());
        let loss = model.loss(&forward, &y).total;
        out.push(loss.clone().into_scalar());
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        model = optim.step(1e-3, model, grads);
    }
    out
}

#[test]
fn small_trains_on_wgpu_and_follows_flex() {
    let Some(wgpu) = wgpu_device("small training steps") else {
        return;
    };
    // Same weights on both devices: initialised once on Flex, read back through a checkpoint
    // (parameters are lazy, so moving an uninitialised module would re-draw them).
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("small.safetensors");
    let cpu = Device::flex();
    cpu.seed(11);
    let mut cfg = Preset::Small.config();
    cfg.input_size = SIZE;
    cfg.init(&cpu).save_reference(&path).unwrap();

    let flex = losses(&path, &cpu);
    let gpu = losses(&path, &wgpu.device);
    common::notice(&format!(
        "small {SIZE}², batch {BATCH}: flex losses {flex:?}, wgpu losses {gpu:?}"
    ));
    assert!(gpu.iter().all(|l| l.is_finite()), "{gpu:?}");
    assert!(
        gpu[STEPS - 1] < gpu[0],
        "the wgpu loss did not fall over {STEPS} steps: {gpu:?}"
    );
    // Step 0 is a plain forward (same tolerance as the parity tests); Adam's normalised steps
    // amplify the devices' different float rounding, so later steps get 1 % (measured: 0.1 %).
    for (step, (g, f)) in gpu.iter().zip(&flex).enumerate() {
        let tol = if step == 0 { 1e-3 } else { 1e-2 } * f.abs().max(1e-3);
        assert!(
            (g - f).abs() <= tol,
            "step {step}: wgpu {g} vs flex {f} (tolerance {tol:e})"
        );
    }
}
