//! Inference for robot code: p(DC), the decision and attention maps at input resolution.

use burn::tensor::activation::softmax;
use burn::tensor::module::interpolate;
use burn::tensor::ops::{InterpolateMode, InterpolateOptions};
use burn::tensor::{Bool, Tensor};

use crate::input::PonNetInput;
use crate::ponnet::{PonNet, PonNetOutput};

/// A prediction for each sample of a batch.
#[derive(Debug, Clone)]
pub struct Prediction {
    /// p(damaging collision) in [0, 1], at the configuration's temperature. `[B]`
    pub p_dc: Tensor<1>,
    /// `p_dc ≥ threshold` of the configuration. `[B]`
    pub is_dc: Tensor<1, Bool>,
    /// RGB attention map, bilinearly upsampled to the input size, in [0, 1]. `[B, 1, S, S]`
    pub att_r: Option<Tensor<4>>,
    /// Depth attention map, upsampled likewise. `[B, 1, S, S]`
    pub att_d: Option<Tensor<4>>,
    /// The raw forward output.
    pub output: PonNetOutput,
}

impl<N: ponnet_resnet::Norm> PonNet<N> {
    /// Runs the model and turns the output into probabilities and overlay-ready maps.
    ///
    /// Call it on a model in evaluation mode (`model.valid()` or a non-autodiff device).
    pub fn predict(&self, input: PonNetInput) -> Prediction {
        let [_, _, h, w] = input.x_r.dims();
        let output = self.forward(input);
        let [b, _] = output.logits_p.dims();
        // Calibrated: softmax(logits / T) with the configuration's temperature.
        let p_dc = softmax(
            output
                .logits_p
                .clone()
                .div_scalar(self.config().temperature),
            1,
        )
        .narrow(1, 1, 1)
        .reshape([b]);
        let is_dc = p_dc.clone().greater_equal_elem(self.config().threshold);
        let up = |m: Tensor<4>| {
            interpolate(
                m,
                InterpolateOptions::new(InterpolateMode::Bilinear)
                    .with_align_corners(false)
                    .with_output_size([h, w]),
            )
            .clamp(0.0, 1.0)
        };
        Prediction {
            p_dc,
            is_dc,
            att_r: output.att_r.clone().map(up),
            att_d: output.att_d.clone().map(up),
            output,
        }
    }
}
