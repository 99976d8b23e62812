//! The weighted loss `J_total = λ_r J_r + λ_d J_d + λ_p J_p` (paper, Eq. of the loss;
//! λ = 1, 1, 0.3), each `J` the batch-mean cross-entropy.

use burn::tensor::activation::log_softmax;
use burn::tensor::{Int, Tensor};

use crate::heads::PrivilegedOutput;
use crate::input::{PonNetTargets, PrivilegedTargets};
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
        PonNetLoss {
            total,
            perception,
            rgb,
            depth,
            types,
            privileged,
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
