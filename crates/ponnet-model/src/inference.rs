//! The inference-only model: PonNet with every foldable BatchNorm folded into its
//! convolution, each layer one fused pass of the project's convolution op.
//!
//! [`InferencePonNet`] is not a Burn module: it has no optimiser step, no record, nothing to
//! save or load into (the folded convolutions carry biases the reference layout does not,
//! and a loaded record would have to be folded again). Build it from trained weights with
//! [`PonNet::into_inference`]. Inside it is a `PonNet<Folded>`: the same forward code as
//! the trainable model, with [`Folded`] where the BatchNorms were.

use crate::PonNetConfig;
use crate::input::{PonNetInput, PonNetTargets};
use crate::loss::PonNetLoss;
use crate::ponnet::{PonNet, PonNetOutput};
use crate::predict::Prediction;
use ponnet_resnet::Folded;

/// PonNet for inference: the same outputs as the model it was built from in evaluation mode,
/// with less work per call.
#[derive(Debug, Clone)]
pub struct InferencePonNet {
    /// The folded model (private: its saving and loading API does not apply).
    model: PonNet<Folded>,
}

impl PonNet {
    /// The model in evaluation mode with every foldable BatchNorm folded into a convolution
    /// ([`ponnet_resnet::fold`]): the inference-only type (see [`InferencePonNet`]).
    pub fn into_inference(self) -> InferencePonNet {
        InferencePonNet {
            model: self.fold_batch_norm(),
        }
    }
}

impl InferencePonNet {
    /// The module paths of the BatchNorms left unfolded: those after a residual sum (each
    /// attention branch's pre-activation `bn1`s and `bn_att`), which no convolution
    /// precedes ([`ponnet_resnet::batch_norm_paths`]).
    pub fn unfolded_batch_norms(&self) -> Vec<String> {
        ponnet_resnet::batch_norm_paths(&self.model)
    }

    /// The forward pass (see [`PonNet::forward`]).
    pub fn forward(&self, input: PonNetInput) -> PonNetOutput {
        self.model.forward(input)
    }

    /// p(DC), the decision and attention maps at input resolution (see [`PonNet::predict`]).
    pub fn predict(&self, input: PonNetInput) -> Prediction {
        self.model.predict(input)
    }

    /// The weighted loss of an output, for evaluation (see [`PonNet::loss`]).
    pub fn loss(&self, out: &PonNetOutput, targets: &PonNetTargets) -> PonNetLoss {
        self.model.loss(out, targets)
    }

    /// The configuration of the model (temperature and threshold included).
    pub fn config(&self) -> &PonNetConfig {
        self.model.config()
    }
}
