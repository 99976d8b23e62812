//! The weighted loss `J_total = λ_r J_r + λ_d J_d + λ_p J_p` (paper, Eq. of the loss;
//! λ = 1, 1, 0.3), each `J` the batch-mean cross-entropy; beyond the paper, the per-type,
//! privileged and attention-supervision terms their configurations ask for.

use burn::tensor::activation::log_softmax;
use burn::tensor::module::adaptive_avg_pool2d;
use burn::tensor::{Int, Tensor};

use crate::heads::PrivilegedOutput;
use crate::input::{InvolvedTargets, PonNetTargets, PrivilegedTargets};
use crate::ponnet::{PonNet, PonNetOutput};

/// The total loss and its parts (each unweighted).
#[derive(Debug, Clone)]
pub struct PonNetLoss {
    /// `J_total`, the scalar to differentiate. `[1]`
    pub total: Tensor<1>,
    /// `J_p`, perception. `[1]`
    pub perception: Tensor<1>,
    /// `J_r`, RGB attention branch. `[1]`
    pub rgb: Option<Tensor<1>>,
    /// `J_d`, depth attention branch. `[1]`
    pub depth: Option<Tensor<1>>,
    /// Sum of the per-type cross-entropies. `[1]`
    pub types: Option<Tensor<1>>,
    /// Sum of the auxiliary heads' losses: mean squared errors of the scaled peak speeds
    /// and travel, cross-entropies of the swept-path hit and the phase. `[1]`
    pub privileged: Option<Tensor<1>>,
    /// Sum over the attention maps of their supervision loss ([`attention_loss`]), when
    /// `lambda_attention` > 0. `[1]`
    pub attention: Option<Tensor<1>>,
}

/// Batch-mean cross-entropy of `logits` `[B, C]` against class indices `y` `[B]`.
pub fn cross_entropy(logits: Tensor<2>, y: Tensor<1, Int>) -> Tensor<1> {
    let [b, _] = logits.dims();
    log_softmax(logits, 1)
        .gather(1, y.reshape([b, 1]))
        .mean()
        .neg()
        .reshape([1])
}

impl<N: ponnet_resnet::Norm> PonNet<N> {
    /// `J_total` of an output against the targets, with the λ of the configuration.
    ///
    /// With per-type heads and `targets.types` given, `λ_type Σ_t J_t` is added.
    pub fn loss(&self, out: &PonNetOutput, targets: &PonNetTargets) -> PonNetLoss {
        let c = self.config();
        let perception = cross_entropy(out.logits_p.clone(), targets.any.clone());
        let mut total = perception.clone().mul_scalar(c.lambda_p);
        let rgb = out
            .logits_r
            .clone()
            .map(|l| cross_entropy(l, targets.any.clone()));
        let depth = out
            .logits_d
            .clone()
            .map(|l| cross_entropy(l, targets.any.clone()));
        if let Some(j) = &rgb {
            total = total + j.clone().mul_scalar(c.lambda_r);
        }
        if let Some(j) = &depth {
            total = total + j.clone().mul_scalar(c.lambda_d);
        }
        let types = match (&out.logits_types, &targets.types) {
            (Some(logits), Some(y)) => {
                let [b, t, k] = logits.dims();
                let per_type = cross_entropy(
                    logits.clone().reshape([b * t, k]),
                    y.clone().reshape([b * t]),
                );
                // mean over B·T samples × T = Σ_t (mean over B)
                Some(per_type.mul_scalar(t as f64))
            }
            _ => None,
        };
        if let Some(j) = &types {
            total = total + j.clone().mul_scalar(c.lambda_type);
        }
        let privileged = match (&out.privileged, &targets.privileged) {
            (Some(o), Some(y)) => Some(privileged_loss(o, y)),
            _ => None,
        };
        if let Some(j) = &privileged {
            total = total + j.clone().mul_scalar(c.lambda_privileged);
        }
        let maps = [&out.att_r, &out.att_d];
        let attention = match (c.lambda_attention > 0.0, &targets.involved) {
            (true, Some(y)) => maps
                .into_iter()
                .flatten()
                .map(|map| attention_loss(map.clone(), y))
                .reduce(|a, b| a + b),
            _ => None,
        };
        if let Some(j) = &attention {
            total = total + j.clone().mul_scalar(c.lambda_attention);
        }
        PonNetLoss {
            total,
            perception,
            rgb,
            depth,
            types,
            privileged,
            attention,
        }
    }
}

/// The auxiliary heads' loss: MSE of the four scaled peak speeds (averaged) and of the
/// scaled travel, plus the cross-entropies of the swept-path hit and the phase.
pub fn privileged_loss(out: &PrivilegedOutput, y: &PrivilegedTargets) -> Tensor<1> {
    let mse = |a: Tensor<2>, b: Tensor<2>| (a - b).powi_scalar(2).mean().reshape([1]);
    let [b] = y.max_displacement.dims();
    let speeds = mse(out.peak_speeds.clone(), y.peak_speeds.clone());
    let travel = mse(
        out.max_displacement.clone().reshape([b, 1]),
        y.max_displacement.clone().reshape([b, 1]),
    );
    let hit = cross_entropy(out.swept_path_hit.clone(), y.swept_path_hit.clone());
    let phase = cross_entropy(out.dc_phase.clone(), y.dc_phase.clone());
    speeds + travel + hit + phase
}

/// The supervision loss of one attention map `a` `[B, 1, h, w]` (values in (0, 1)): the
/// binary cross-entropy of each cell against `t`, the share of its input pixels that show
/// an involved body (`y.cells` average-pooled to `h × w`, adaptively where `S` is no
/// multiple of `h`), averaged over the cells, then over the supervised samples
/// (`y.weight`; 0 when the batch has none).
pub fn attention_loss(a: Tensor<4>, y: &InvolvedTargets) -> Tensor<1> {
    let [b, _, h, w] = a.dims();
    let t = adaptive_avg_pool2d(y.cells.clone(), [h, w]);
    let a = a.clamp(1e-6, 1.0 - 1e-6);
    let bce = (t.clone() * a.clone().log() + (t.neg() + 1.0) * (a.neg() + 1.0).log()).neg();
    let per_sample = bce.reshape([b, h * w]).mean_dim(1).reshape([b]);
    let supervised = y.weight.clone().sum().clamp_min(1.0);
    (per_sample * y.weight.clone())
        .sum()
        .div(supervised)
        .reshape([1])
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Device, TensorData};

    /// One 2×2 map over a 4×4 input: the loss is the mean BCE of the supervised sample's
    /// cells against the pooled shares; the unsupervised sample does not count.
    #[test]
    fn the_supervision_loss_is_the_bce_against_pooled_shares_of_supervised_samples() {
        let device = Device::flex();
        // Sample 0: involved pixels fill cell (0, 0) and half of cell (1, 1).
        let mut mask = [false; 16];
        for i in [0, 1, 4, 5, 10, 11] {
            mask[i] = true;
        }
        let y = InvolvedTargets::of(&[Some(&mask[..]), None], 4, &device);
        let a = [0.9f32, 0.2, 0.3, 0.6, 0.5, 0.5, 0.5, 0.5];
        let map = Tensor::<4>::from_data(TensorData::new(a.to_vec(), [2, 1, 2, 2]), &device);
        let got: f32 = attention_loss(map, &y).into_scalar();
        let bce = |t: f64, a: f64| -(t * a.ln() + (1.0 - t) * (1.0 - a).ln());
        let want = (bce(1.0, 0.9) + bce(0.0, 0.2) + bce(0.0, 0.3) + bce(0.5, 0.6)) / 4.0;
        assert!((got as f64 - want).abs() < 1e-5, "{got} vs {want}");
        // A side that the map's does not divide (5 pixels over 2 cells): every cell whole.
        let all = [true; 25];
        let y5 = InvolvedTargets::of(&[Some(&all[..]), None], 5, &device);
        let map = Tensor::<4>::from_data(TensorData::new(a.to_vec(), [2, 1, 2, 2]), &device);
        let got: f32 = attention_loss(map, &y5).into_scalar();
        let want = (bce(1.0, 0.9) + bce(1.0, 0.2) + bce(1.0, 0.3) + bce(1.0, 0.6)) / 4.0;
        assert!((got as f64 - want).abs() < 1e-5, "{got} vs {want}");
        let none = InvolvedTargets::of(&[None, None], 4, &device);
        let map = Tensor::<4>::from_data(TensorData::new(a.to_vec(), [2, 1, 2, 2]), &device);
        assert_eq!(attention_loss(map, &none).into_scalar::<f32>(), 0.0);
    }
}
