//! End-of-epoch re-estimation of BatchNorm running statistics ("precise BN", Wu & Johnson
//! 2021): the running averages kept during training mix statistics of weights from many
//! steps ago, which at a high learning rate no longer match the final weights; evaluation
//! then normalises with the wrong numbers. A few forward passes in training mode with the
//! final weights, averaged with equal weight, give the statistics the model now produces.

use burn::data::dataloader::batcher::Batcher;
use burn::data::dataset::Dataset;
use burn::module::{Module, RunningState};
use burn::tensor::{Device, Tensor};
use ponnet_data::{DataError, PonNetBatcher, PonNetSample, prefetch};
use ponnet_model::PonNet;

use crate::trainer::TrainError;

/// Replaces every BatchNorm's running statistics of `model` (an autodiff model) by their
/// average over the first `batches` batches of `order` in `data`: batch `k` enters with
/// momentum `1 / (k + 1)`, an equal-weight mean. The forward passes run on a copy without
/// autodiff on `device` (the inner device: forward-only passes on autodiff would leave
/// graphs that are never consumed); the weights are not touched. No-op for 0 batches.
pub fn recalibrate_batch_norm<D>(
    mut model: PonNet,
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
    let mut inner = model.valid();
    for bn in inner.batch_norms_mut() {
        bn.batch_statistics = true;
    }
    let make = |_: &[usize], samples: Vec<PonNetSample>| PonNetBatcher.batch(samples, device);
    prefetch(data, &order[..take], batch_size, make, |batches| {
        for (k, batch) in batches.enumerate() {
            let batch = batch?;
            for bn in inner.batch_norms_mut() {
                bn.momentum = 1.0 / (k as f64 + 1.0);
            }
            let _ = inner.forward(batch.input);
        }
        Ok::<(), TrainError>(())
    })?;
    let lift = |s: &RunningState<Tensor<1>>| RunningState::new(Tensor::from_inner(s.value_sync()));
    for (bn, fresh) in model
        .batch_norms_mut()
        .into_iter()
        .zip(inner.batch_norms_mut())
    {
        bn.running_mean = lift(&fresh.running_mean);
        bn.running_var = lift(&fresh.running_var);
        bn.running_mean_depth = fresh.running_mean_depth.as_ref().map(lift);
        bn.running_var_depth = fresh.running_var_depth.as_ref().map(lift);
    }
    Ok(model)
}
