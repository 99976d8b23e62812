//! The end-of-epoch BatchNorm re-estimation. Its own test binary: it seeds and initialises a
//! model, and Burn's random generator is shared by every thread of a process, so beside
//! another test's run it would change that run's initial weights.

mod common;

use burn::data::dataset::Dataset;
use burn::tensor::Device;
use common::tiny_dataset;
use ponnet_model::Preset;
use ponnet_train::*;

/// The running means of every BatchNorm, flattened.
fn running_means(model: &mut ponnet_model::PonNet) -> Vec<f32> {
    model
        .batch_norms_mut()
        .into_iter()
        .flat_map(|bn| {
            let mut v: Vec<f32> = bn
                .running_mean
                .value_sync()
                .into_data()
                .try_into_vec()
                .unwrap();
            if let Some(d) = &bn.running_mean_depth {
                v.extend(d.value_sync().into_data().try_into_vec::<f32>().unwrap());
            }
            v
        })
        .collect()
}

#[test]
fn batch_norm_recalibration_forgets_the_old_statistics() {
    let data = tempfile::tempdir().unwrap();
    tiny_dataset(data.path());
    let device = Device::flex().autodiff();
    let train_set = open_split(data.path(), ponnet_data::Split::Train, 32, None).unwrap();
    let cfg = TrainConfig {
        seed: 3,
        ..TrainConfig::short_run(Preset::Tiny.config(), 1)
    };
    let fresh = init_model(&cfg, &device, None).unwrap();
    // The same weights with every running mean moved by 5.
    let mut shifted = fresh.clone();
    shifted = {
        let mut m = shifted;
        for bn in m.batch_norms_mut() {
            bn.running_mean =
                burn::module::RunningState::new(bn.running_mean.value_sync().add_scalar(5.0));
        }
        m
    };
    let order: Vec<usize> = (0..train_set.len()).collect();
    let recal = |m| {
        recalibrate::recalibrate_batch_norm(m, &train_set, &order, 8, 3, &Device::flex()).unwrap()
    };
    let mut before = fresh.clone();
    let before = running_means(&mut before);
    let (mut a, mut b) = (recal(fresh.clone()), recal(shifted));
    let (ma, mb) = (running_means(&mut a), running_means(&mut b));
    let diff = ma
        .iter()
        .zip(&mb)
        .map(|(x, y)| (x - y).abs())
        .fold(0f32, f32::max);
    assert!(diff < 1e-4, "the old statistics leaked in: max diff {diff}");
    let moved = before
        .iter()
        .zip(&ma)
        .map(|(x, y)| (x - y).abs())
        .fold(0f32, f32::max);
    assert!(moved > 1e-3, "recalibration changed nothing");
    assert!(a.batch_norms_mut().iter().all(|bn| bn.momentum == 0.1));
}
