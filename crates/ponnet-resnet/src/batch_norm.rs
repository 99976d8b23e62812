//! Batch normalisation with PyTorch's running-statistics convention.
//!
//! Burn's stock `BatchNorm` updates `running_var` with the biased batch variance; PyTorch
//! uses the unbiased one (× n/(n−1)). With few values per channel (layer3 at 64² input) the
//! two drift apart, so a model trained here would behave differently in PyTorch. This layer
//! normalises exactly like both (biased variance in the forward) and updates its running
//! variance like PyTorch. The struct is named `BatchNorm` with Burn's field names so that
//! burn-store's PyTorch adapter maps `weight`/`bias` onto `gamma`/`beta`.

use burn::config::Config;
use burn::module::{Flag, Module, Param, RunningState};
use burn::nn::Initializer;
use burn::tensor::{Device, Tensor};
use ponnet_ops::Fused;

/// Configuration of a [`BatchNorm`] layer (PyTorch defaults: eps 1e-5, momentum 0.1).
#[derive(Config, Debug)]
pub struct BatchNormConfig {
    /// Number of channels (dimension 1 of the input).
    pub num_features: usize,
    /// Added to the variance for numerical stability.
    #[config(default = 1e-5)]
    pub epsilon: f64,
    /// Weight of the new batch statistic in the running average.
    #[config(default = 0.1)]
    pub momentum: f64,
}

/// Batch normalisation over `[B, C, ...]` whose running variance is updated with the
/// unbiased batch variance, as in `torch.nn.BatchNorm2d`.
#[derive(Module, Debug)]
pub struct BatchNorm {
    /// Learnable scale γ (PyTorch `weight`).
    pub gamma: Param<Tensor<1>>,
    /// Learnable shift β (PyTorch `bias`).
    pub beta: Param<Tensor<1>>,
    /// Whether batch statistics are used on an autodiff device (off after `valid()`).
    pub training: Param<Flag>,
    /// Running mean used in evaluation.
    pub running_mean: RunningState<Tensor<1>>,
    /// Running (unbiased) variance used in evaluation.
    pub running_var: RunningState<Tensor<1>>,
    /// Running mean of the second (depth) stream of a shared backbone whose streams keep
    /// their own statistics ([`crate::stream_statistics`]); `None` otherwise.
    pub running_mean_depth: Option<RunningState<Tensor<1>>>,
    /// Running variance of that second stream.
    pub running_var_depth: Option<RunningState<Tensor<1>>>,
    /// Weight of the new batch statistic in the running average.
    pub momentum: f64,
    /// Added to the variance for numerical stability.
    pub epsilon: f64,
    /// Re-estimation mode: normalise with the batch's statistics on any device and store
    /// them as the running ones (momentum 1). The end-of-epoch re-estimation sets it through
    /// [`crate::running_statistics::with_statistics_estimation`] on a copy of the model
    /// without autodiff (no graph is built) and averages what each batch stored.
    pub batch_statistics: Param<Flag>,
}

impl BatchNormConfig {
    /// Creates the layer with γ = 1, β = 0, running mean 0 and running variance 1.
    pub fn init(&self, device: &Device) -> BatchNorm {
        let n = self.num_features;
        BatchNorm {
            gamma: Initializer::Ones.init([n], device),
            beta: Initializer::Zeros.init([n], device),
            training: Param::from_bool(true),
            running_mean: RunningState::new(Tensor::zeros([n], device)),
            running_var: RunningState::new(Tensor::ones([n], device)),
            running_mean_depth: None,
            running_var_depth: None,
            momentum: self.momentum,
            epsilon: self.epsilon,
            batch_statistics: Param::from_bool(false),
        }
    }
}

impl BatchNorm {
    /// Normalises `input` `[B, C, ...]`: with batch statistics (and a running-statistics
    /// update) on an autodiff device in training mode, with the running statistics otherwise.
    pub fn forward<const D: usize>(&self, input: Tensor<D>) -> Tensor<D> {
        self.forward_act(input, Fused::none())
    }

    /// `forward(input)`, then `then` (residual, ReLU): with batch statistics the sum and
    /// the ReLU are part of the normalisation's own pass (forward and backward).
    pub fn forward_act<const D: usize>(&self, input: Tensor<D>, then: Fused<D>) -> Tensor<D> {
        if self.uses_batch_statistics(&input.device()) {
            return self.forward_train(input, then);
        }
        let device = input.device();
        let y = burn::tensor::module::batch_norm(
            input,
            self.gamma.val(),
            self.beta.val(),
            self.running_mean.value().to_device(&device),
            self.running_var.value().to_device(&device),
            self.epsilon,
        );
        then.apply(y)
    }

    /// Whether a forward on `device` normalises with batch statistics (and updates the
    /// running ones) rather than with the running statistics.
    pub fn uses_batch_statistics(&self, device: &Device) -> bool {
        self.batch_statistics.is_enabled() || (device.is_autodiff() && self.training.is_enabled())
    }

    fn forward_train<const D: usize>(&self, input: Tensor<D>, then: Fused<D>) -> Tensor<D> {
        let dims = input.dims();
        let count: usize = dims
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != 1)
            .map(|(_, d)| *d)
            .product();
        let device = input.device();
        // Closed-form forward and backward on Flex, Burn's op elsewhere.
        let result = ponnet_ops::batch_norm_train(
            input,
            self.gamma.val(),
            self.beta.val(),
            self.epsilon,
            then,
        );
        // PyTorch: running_var uses the unbiased variance σ²·n/(n−1).
        let unbiased = if count > 1 {
            count as f64 / (count as f64 - 1.0)
        } else {
            1.0
        };
        let m = if self.batch_statistics.is_enabled() {
            1.0
        } else {
            self.momentum
        };
        let mean = self
            .running_mean
            .value_sync()
            .to_device(&device)
            .mul_scalar(1.0 - m)
            .add(result.mean.detach().mul_scalar(m));
        let var = self
            .running_var
            .value_sync()
            .to_device(&device)
            .mul_scalar(1.0 - m)
            .add(result.variance.detach().mul_scalar(m * unbiased));
        self.running_mean.update(mean.detach());
        self.running_var.update(var.detach());
        result.output
    }

    /// The evaluation-mode map as a per-channel affine `y = scale · x + shift`, with
    /// `scale = γ / sqrt(running_var + ε)` and `shift = β − running_mean · scale`.
    pub fn affine(&self) -> (Tensor<1>, Tensor<1>) {
        let scale = self.gamma.val().inner()
            / self
                .running_var
                .value()
                .inner()
                .add_scalar(self.epsilon)
                .sqrt();
        let shift = self.beta.val().inner() - self.running_mean.value().inner() * scale.clone();
        (scale, shift)
    }

    /// Number of channels this layer normalises.
    pub fn num_features(&self) -> usize {
        self.gamma.dims()[0]
    }
}
