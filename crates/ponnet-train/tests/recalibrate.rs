//! The end-of-epoch BatchNorm re-estimation. Its own test binary: it seeds and initialises a
//! model, and Burn's random generator is shared by every thread of a process, so beside
//! another test's run it would change that run's initial weights.

mod common;

use burn::data::dataset::Dataset;
use burn::tensor::Device;
use common::tiny_dataset;
use ponnet_model::Preset;
use ponnet_train::*;

/// The running means of every BatchNorm (both streams' of a shared backbone), flattened.
fn running_means(model: &ponnet_model::PonNet) -> Vec<f32> {
    ponnet_resnet::running_statistics(model)
        .into_iter()
        .filter(|(path, _)| path.contains("running_mean"))
        .flat_map(|(_, v)| {
            v.into_data()
                .convert::<f32>()
                .try_into_vec::<f32>()
                .unwrap()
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
    let order: Vec<usize> = (0..train_set.len()).collect();
    let recal = |m| {
        recalibrate::recalibrate_batch_norm(m, &train_set, &order, 8, 3, &Device::flex()).unwrap()
    };
    // Values are copied out at each step: a model's clones share its running statistics.
    let before = running_means(&fresh);
    let a = recal(fresh);
    let ma = running_means(&a);
    // The same weights with every running statistic moved by 5, recalibrated again.
    let moved: ponnet_resnet::RunningStatistics = ponnet_resnet::running_statistics(&a)
        .into_iter()
        .map(|(path, v)| (path, v.add_scalar(5.0)))
        .collect();
    let (shifted, written) = ponnet_resnet::with_running_statistics(a, &moved);
    assert_eq!(written, moved.len());
    let ms = running_means(&shifted);
    assert!(ms.iter().zip(&ma).all(|(s, m)| (s - m - 5.0).abs() < 1e-4));
    let mb = running_means(&recal(shifted));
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
}
