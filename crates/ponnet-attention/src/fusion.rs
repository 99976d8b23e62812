//! Self-attention fusion of the two modality features (Hori et al. 2017), PonNet's
//! perception-branch fusion.

use burn::config::Config;
use burn::module::Module;
use burn::nn::{Linear, LinearConfig};
use burn::tensor::activation::{softmax, tanh};
use burn::tensor::{Device, Tensor};

/// Configuration of a [`SelfAttentionFusion`].
#[derive(Config, Debug)]
pub struct SelfAttentionFusionConfig {
    /// Width of each modality feature `o_k` and of the fused `m`.
    #[config(default = 256)]
    pub features: usize,
}

/// What the fusion gives.
#[derive(Debug, Clone)]
pub struct FusionOutput {
    /// `m = α_r o_r + α_d o_d`. `[B, F]`
    pub fused: Tensor<2>,
    /// `α = softmax([e_r, e_d])`; column 0 = α_r, column 1 = α_d. `[B, 2]`
    pub alpha: Tensor<2>,
}

/// `e_k = V · tanh(W_k o_k + b_k)`, `α = softmax(e)`, `m = Σ_k α_k o_k` (paper, Eq. of the
/// perception branch): a learned, per-sample weighting of RGB against depth.
#[derive(Module, Debug)]
pub struct SelfAttentionFusion {
    /// `W_r`, `b_r`.
    pub w_rgb: Linear,
    /// `W_d`, `b_d`.
    pub w_depth: Linear,
    /// The shared scoring vector `V` (no bias).
    pub v: Linear,
}

impl SelfAttentionFusionConfig {
    /// Builds the fusion with PyTorch's default Linear initialisation.
    pub fn init(&self, device: &Device) -> SelfAttentionFusion {
        let f = self.features;
        SelfAttentionFusion {
            w_rgb: LinearConfig::new(f, f).init(device),
            w_depth: LinearConfig::new(f, f).init(device),
            v: LinearConfig::new(f, 1).with_bias(false).init(device),
        }
    }
}

impl SelfAttentionFusion {
    /// `o_r`, `o_d` `[B, F]` → fused `[B, F]` and weights `[B, 2]`.
    pub fn forward(&self, o_r: Tensor<2>, o_d: Tensor<2>) -> FusionOutput {
        let e_r = self.v.forward(tanh(self.w_rgb.forward(o_r.clone()))); // [B, 1]
        let e_d = self.v.forward(tanh(self.w_depth.forward(o_d.clone()))); // [B, 1]
        let alpha = softmax(Tensor::cat(vec![e_r, e_d], 1), 1); // [B, 2]
        let a_r = alpha.clone().narrow(1, 0, 1);
        let a_d = alpha.clone().narrow(1, 1, 1);
        FusionOutput {
            fused: o_r * a_r + o_d * a_d,
            alpha,
        }
    }
}

#[cfg(test)]
mod tests {
    use burn::tensor::Distribution;

    use super::*;

    #[test]
    fn the_weights_are_a_softmax_and_the_output_their_mixture() {
        let device = Device::flex();
        let fusion = SelfAttentionFusionConfig::new()
            .with_features(6)
            .init(&device);
        let normal = Distribution::Normal(0.0, 1.0);
        let (o_r, o_d) = (
            Tensor::<2>::random([3, 6], normal, &device),
            Tensor::<2>::random([3, 6], normal, &device),
        );
        let out = fusion.forward(o_r.clone(), o_d.clone());
        assert_eq!((out.fused.dims(), out.alpha.dims()), ([3, 6], [3, 2]));
        let alpha: Vec<f32> = out.alpha.clone().into_data().try_to_vec().unwrap();
        for row in alpha.chunks_exact(2) {
            assert!(row.iter().all(|a| *a > 0.0) && (row[0] + row[1] - 1.0).abs() < 1e-6);
        }
        // m = α_r o_r + α_d o_d, per sample.
        let a_r = out.alpha.clone().slice([0..3, 0..1]);
        let a_d = out.alpha.slice([0..3, 1..2]);
        let want: Vec<f32> = (o_r * a_r + o_d * a_d).into_data().try_to_vec().unwrap();
        let got: Vec<f32> = out.fused.into_data().try_to_vec().unwrap();
        for (g, w) in got.iter().zip(&want) {
            assert!((g - w).abs() <= 1e-5, "{g} vs {w}");
        }
    }
}
