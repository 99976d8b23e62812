//! End-of-epoch re-estimation of BatchNorm running statistics ("precise BN", Wu & Johnson
//! 2021): the running averages kept during training mix statistics of weights from many
//! steps ago, which at a high learning rate no longer match the final weights; evaluation
//! then normalises with the wrong numbers. A few forward passes in training mode with the
//! final weights, averaged with equal weight, give the statistics the model now produces.

use burn::data::dataloader::batcher::Batcher;
use burn::data::dataset::Dataset;
use burn::module::Module;
use burn::tensor::Device;
use ponnet_data::{DataError, PonNetBatcher, PonNetSample, prefetch};
use ponnet_model::PonNet;
use ponnet_resnet::{
    RunningStatistics, running_statistics, with_running_statistics, with_statistics_estimation,
};

use crate::trainer::TrainError;

/// Replaces every BatchNorm's running statistics of `model` (an autodiff model) by their
/// mean over the first `batches` batches of `order` in `data`, each batch's statistics with
/// equal weight. The forward passes run on a copy without autodiff on `device` (the inner
/// device: forward-only passes on autodiff would leave graphs that are never consumed) in
/// re-estimation mode; the weights are not touched. Every BatchNorm is reached through
/// Burn's walk of the module tree ([`ponnet_resnet::running_statistics()`]). No-op for 0
/// batches.
pub fn recalibrate_batch_norm<D>(
    model: PonNet,
    data: &D,
    order: &[usize],
    batch_size: usize,
    batches: usize,
    device: &Device,
) -> Result<PonNet, TrainError>
where
    D: Dataset<PonNetSample, DataError> + Sync,
{
    let take = (batches * batch_size).min(order.len());
    if take == 0 {
        return Ok(model);
    }
    let inner = with_statistics_estimation(model.valid(), true);
    let mut sums = RunningStatistics::new();
    let mut seen = 0usize;
    let make = |_: &[usize], samples: Vec<PonNetSample>| PonNetBatcher.batch(samples, device);
    prefetch(data, &order[..take], batch_size, make, |batches| {
        for batch in batches {
            let _ = inner.forward(batch?.input);
            // Each forward left its batch's statistics as the running ones.
            for (path, stat) in running_statistics(&inner) {
                let sum = match sums.remove(&path) {
                    Some(sum) => sum + stat,
                    None => stat,
                };
                sums.insert(path, sum);
            }
            seen += 1;
        }
        Ok::<(), TrainError>(())
    })?;
    let means: RunningStatistics = sums
        .into_iter()
        .map(|(path, sum)| (path, sum.div_scalar(seen as f64)))
        .collect();
    let (model, written) = with_running_statistics(model, &means);
    debug_assert_eq!(
        written,
        means.len(),
        "every statistic measured is written back"
    );
    Ok(model)
}
