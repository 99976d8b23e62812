//! Evaluation of a model on a dataset: loss, accuracies, confusion matrices, and the
//! per-sample predictions (for overlays and reports).

use burn::data::dataloader::batcher::Batcher;
use burn::data::dataset::Dataset;
use burn::tensor::{Device, Int, Tensor};
use ponnet_data::{CollisionType, DataError, PonNetBatch, PonNetBatcher, PonNetSample, prefetch};
use ponnet_model::{InferencePonNet, PonNetOutput};
use serde::Serialize;

use crate::metrics::{Confusion, SplitMetrics};
use crate::trainer::TrainError;

/// One sample's prediction.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SamplePrediction {
    /// Index in the dataset.
    pub index: usize,
    /// Sample id.
    pub id: String,
    /// True label (1 = DC).
    pub truth: u8,
    /// p(DC) at the model's temperature.
    pub p_dc: f32,
    /// The logit margin `z_DC − z_NDC` (what calibration rescales).
    pub margin: f32,
}

impl SamplePrediction {
    /// Whether the output's class (the larger logit, as the accuracy counts it) is the truth.
    pub fn is_correct(&self) -> bool {
        (self.margin > 0.0) as u8 == self.truth
    }
}

fn host_i64(t: Tensor<1, Int>) -> Vec<i64> {
    t.into_data()
        .convert::<i64>()
        .try_into_vec()
        .expect("int data")
}

/// The values of `t` on the host; `what` names it in the error.
fn host_f32(t: &Tensor<2>, what: &'static str) -> Result<Vec<f32>, TrainError> {
    t.clone()
        .into_data()
        .convert::<f32>()
        .try_into_vec()
        .map_err(|e| TrainError::conversion(what, &e))
}

fn argmax(logits: &Tensor<2>) -> Vec<usize> {
    host_i64(logits.clone().argmax(1).flatten(0, 1))
        .into_iter()
        .map(|v| v as usize)
        .collect()
}

/// Adds one batch's outputs to `m` (`loss` = the batch's mean `J_total`).
pub fn accumulate(
    m: &mut SplitMetrics,
    out: &PonNetOutput,
    batch: &PonNetBatch,
    loss: f32,
) -> Result<(), TrainError> {
    let truth = host_i64(batch.targets.any.clone());
    let b = truth.len();
    m.loss = ((m.loss as f64 * m.samples as f64 + loss as f64 * b as f64)
        / (m.samples + b as u64) as f64) as f32;
    m.samples += b as u64;
    let add = |c: &mut Confusion, pred: Vec<usize>| {
        for (t, p) in truth.iter().zip(pred) {
            c.add(*t as usize, p);
        }
    };
    add(&mut m.perception, argmax(&out.logits_p));
    let [_, width] = out.head_hidden.dims();
    m.head
        .add(&host_f32(&out.head_hidden, "head activations")?, width);
    if let Some(l) = &out.logits_r {
        add(m.rgb.get_or_insert_with(Confusion::default), argmax(l));
    }
    if let Some(l) = &out.logits_d {
        add(m.depth.get_or_insert_with(Confusion::default), argmax(l));
    }
    if let (Some(logits), Some(types)) = (&out.logits_types, &batch.targets.types) {
        let [bb, t, k] = logits.dims();
        let pred = argmax(&logits.clone().reshape([bb * t, k]));
        let truth_t = host_i64(types.clone().reshape([bb * t]));
        for (i, kind) in CollisionType::ALL.into_iter().enumerate() {
            let c = m.types.entry(kind).or_default();
            for s in 0..bb {
                c.add(truth_t[s * t + i] as usize, pred[s * t + i]);
            }
        }
    }
    Ok(())
}

/// Evaluates `model` (in eval mode: call it with `model.valid()` or on a plain device) on
/// every sample of `dataset`. A non-finite loss or probability is an error naming the
/// sample: a broken checkpoint or input never turns into a silent "no collision".
pub fn evaluate<D: Dataset<PonNetSample, DataError> + Sync>(
    model: &InferencePonNet,
    dataset: &D,
    batch_size: usize,
    device: &Device,
    mut on_batch: impl FnMut(usize),
) -> Result<(SplitMetrics, Vec<SamplePrediction>), TrainError> {
    let mut m = SplitMetrics::default();
    let mut preds = Vec::with_capacity(dataset.len());
    let indices: Vec<usize> = (0..dataset.len()).collect();
    let make = |chunk: &[usize], samples: Vec<PonNetSample>| {
        (chunk.to_vec(), PonNetBatcher.batch(samples, device))
    };
    let run = |batches: &mut dyn Iterator<Item = Result<(Vec<usize>, PonNetBatch), DataError>>| {
        for batch in batches {
            let (chunk, batch) = batch?;
            let out = model.forward(batch.input.clone());
            let loss: f32 = model.loss(&out, &batch.targets).total.into_scalar();
            let logits = host_f32(&out.logits_p, "model output")?;
            let margins: Vec<f32> = logits.chunks_exact(2).map(|z| z[1] - z[0]).collect();
            let t = model.config().temperature;
            let p: Vec<f32> = margins
                .iter()
                .map(|m| crate::calibration::probability(*m, t) as f32)
                .collect();
            if let Some(k) = p
                .iter()
                .position(|v| !v.is_finite())
                .or((!loss.is_finite()).then_some(0))
            {
                return Err(TrainError::NonFiniteOutput {
                    id: batch.ids[k].clone(),
                    p_dc: p[k],
                    loss,
                });
            }
            accumulate(&mut m, &out, &batch, loss)?;
            let truth = host_i64(batch.targets.any.clone());
            for (k, &i) in chunk.iter().enumerate() {
                preds.push(SamplePrediction {
                    index: i,
                    id: batch.ids[k].clone(),
                    truth: truth[k] as u8,
                    p_dc: p[k],
                    margin: margins[k],
                });
            }
            on_batch(chunk.len());
        }
        Ok(())
    };
    prefetch(dataset, &indices, batch_size, make, run)?;
    Ok((m, preds))
}
