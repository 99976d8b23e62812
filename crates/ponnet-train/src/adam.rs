//! The trainer's optimiser: Adam with Burn's update rule and state (so checkpoints keep Burn's
//! Adam record), each parameter updated by the project's fused step
//! ([`ponnet_ops::adam_step`]: one pass on Flex instead of a dozen tensor ops).

use burn::optim::{AdamState, AdaptiveMomentumState, LearningRate, ModuleOptimizer, Optimizer};
use burn::tensor::{Device, Tensor};
use ponnet_ops::AdamStep;

/// Adam's hyper-parameters (Burn's defaults: β₁ 0.9, β₂ 0.999, ε 1e-5).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FusedAdam {
    /// Decay of the first moment.
    pub beta_1: f32,
    /// Decay of the second moment.
    pub beta_2: f32,
    /// Added to `√v`.
    pub epsilon: f32,
}

impl Default for FusedAdam {
    fn default() -> Self {
        Self {
            beta_1: 0.9,
            beta_2: 0.999,
            epsilon: 1e-5,
        }
    }
}

impl FusedAdam {
    /// Adam with the given moment decays and Burn's ε.
    pub fn new(beta_1: f32, beta_2: f32) -> Self {
        Self {
            beta_1,
            beta_2,
            ..Self::default()
        }
    }

    /// The module optimiser (`optim.step(lr, model, grads)`, records like Burn's Adam).
    pub fn init(self) -> ModuleOptimizer {
        ModuleOptimizer::from(self)
    }
}

impl Optimizer for FusedAdam {
    type State<const D: usize> = AdamState<D>;

    fn step<const D: usize>(
        &self,
        lr: LearningRate,
        tensor: Tensor<D>,
        grad: Tensor<D>,
        state: Option<Self::State<D>>,
    ) -> (Tensor<D>, Option<Self::State<D>>) {
        let (m, v, time) = match state {
            Some(s) => (
                s.momentum.moment_1,
                s.momentum.moment_2,
                s.momentum.time + 1,
            ),
            None => (grad.zeros_like(), grad.zeros_like(), 1),
        };
        let step = AdamStep {
            lr,
            beta_1: self.beta_1,
            beta_2: self.beta_2,
            epsilon: self.epsilon,
            time,
        };
        let (tensor, m, v) = ponnet_ops::adam_step(tensor, grad, m, v, step);
        let momentum = AdaptiveMomentumState::new(time, m, v);
        (tensor, Some(AdamState::new(momentum)))
    }

    fn to_device<const D: usize>(mut state: Self::State<D>, device: &Device) -> Self::State<D> {
        state.momentum = state.momentum.to_device(device);
        state
    }
}

#[cfg(test)]
mod tests {
    use burn::nn::LinearConfig;
    use burn::optim::{AdamConfig, GradientsParams};
    use burn::tensor::Distribution;

    use super::*;

    /// Ten steps of a linear layer: the fused step follows Burn's Adam.
    #[test]
    fn follows_burns_adam() {
        let device = Device::flex().autodiff();
        device.seed(7);
        let init = LinearConfig::new(5, 3).init(&device);
        let host = Device::flex();
        let xs: Vec<Tensor<2>> = (0..10)
            .map(|i| Tensor::random([4, 5], Distribution::Normal(i as f64 * 0.1, 1.0), &host))
            .collect();
        let mut results = Vec::new();
        for fused in [true, false] {
            let mut optim = if fused {
                FusedAdam::new(0.99, 0.9).init()
            } else {
                AdamConfig::new().with_beta_1(0.99).with_beta_2(0.9).init()
            };
            let mut model = init.clone();
            for x in &xs {
                let x = x.clone().autodiff();
                let loss = model.forward(x).powi_scalar(2).mean();
                let grads = GradientsParams::from_grads(loss.backward(), &model);
                model = optim.step(1e-2, model, grads);
            }
            let w: Vec<f32> = model.weight.val().into_data().try_into_vec().unwrap();
            results.push(w);
        }
        let diff = results[0]
            .iter()
            .zip(&results[1])
            .fold(0f32, |m, (a, b)| m.max((a - b).abs()));
        assert!(diff < 1e-5, "fused vs Burn's Adam after 10 steps: {diff}");
        let moved = init.weight.val().into_data().try_into_vec::<f32>().unwrap();
        let moved = moved
            .iter()
            .zip(&results[0])
            .fold(0f32, |m, (a, b)| m.max((a - b).abs()));
        assert!(moved > 1e-2, "the weights moved ({moved})");
    }
}
