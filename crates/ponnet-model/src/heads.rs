//! The heuristic head: `[m, x_h]` → 256 → ReLU → 16 → ReLU → 2, optionally with per-type
//! outputs or auxiliary heads on the simulator's privileged labels from its 16-d hidden
//! layer (beyond the paper). Reference names `head.{0,2,4}.*`, `type_heads.*` and
//! `privileged_heads.*` ([`crate::reference_key_map`] adds the `heads.` prefix).

use burn::module::Module;
use burn::nn::{Linear, LinearConfig};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};
use ponnet_domain::{CollisionType, DcPhase};

/// The head of a PonNet variant.
#[derive(Module, Debug)]
pub enum Heads {
    /// p(any damaging collision) only (the paper's).
    Any(AnyHead),
    /// And logits per collision type.
    PerType(PerTypeHeads),
    /// And auxiliary outputs on the simulator's privileged labels.
    Privileged(PrivilegedHeads),
}

/// The paper's head.
#[derive(Module, Debug)]
pub struct AnyHead {
    /// The three layers.
    pub head: Vec<Linear>,
}

/// The paper's head with per-type outputs.
#[derive(Module, Debug)]
pub struct PerTypeHeads {
    /// The three layers.
    pub head: Vec<Linear>,
    /// 16 → 4 × 2, in [`CollisionType::ALL`] order.
    pub type_heads: Linear,
}

/// The paper's head with auxiliary heads on the privileged labels.
#[derive(Module, Debug)]
pub struct PrivilegedHeads {
    /// The three layers.
    pub head: Vec<Linear>,
    /// 16 → [`PRIVILEGED_OUTPUTS`]: 4 peak speeds, 2 swept-path logits, 1 travel, 6 phase
    /// logits.
    pub privileged_heads: Linear,
}

/// Width of the auxiliary output: 4 + 2 + 1 + [`DcPhase::ALL`]`.len()`.
pub const PRIVILEGED_OUTPUTS: usize = 4 + 2 + 1 + DcPhase::ALL.len();

/// What the auxiliary heads predict (training only), in [`crate::PrivilegedTargets`]'s units.
#[derive(Debug, Clone)]
pub struct PrivilegedOutput {
    /// Scaled peak speed per type. `[B, 4]`
    pub peak_speeds: Tensor<2>,
    /// Swept-path hit logits. `[B, 2]`
    pub swept_path_hit: Tensor<2>,
    /// Scaled travel of the most-displaced obstacle. `[B]`
    pub max_displacement: Tensor<1>,
    /// Phase logits, [`DcPhase::ALL`] order. `[B, 6]`
    pub dc_phase: Tensor<2>,
}

/// What the heads give: perception logits and the optional outputs of the variant.
#[derive(Debug, Clone)]
pub struct HeadsOutput {
    /// Perception logits. `[B, 2]`
    pub logits_p: Tensor<2>,
    /// Per-type logits. `[B, 4, 2]`
    pub logits_types: Option<Tensor<3>>,
    /// Auxiliary outputs.
    pub privileged: Option<PrivilegedOutput>,
    /// The 16-d hidden layer after its ReLU: a unit at 0 on every input of a split is dead
    /// (no gradient reaches it again), and when all are, the output ignores the input.
    /// `[B, 16]`
    pub hidden: Tensor<2>,
}

/// Width of the head's hidden layer (`head.2`), the paper's 16.
pub const HEAD_HIDDEN: usize = 16;

/// The three layers of the head over `input` features.
pub fn head_layers(input: usize, device: &Device) -> Vec<Linear> {
    vec![
        LinearConfig::new(input, 256).init(device),
        LinearConfig::new(256, HEAD_HIDDEN).init(device),
        LinearConfig::new(HEAD_HIDDEN, 2).init(device),
    ]
}

impl Heads {
    /// The three layers of the head (`[m, x_h]` → 256 → 16 → 2).
    pub fn layers(&self) -> &[Linear] {
        match self {
            Heads::Any(h) => &h.head,
            Heads::PerType(h) => &h.head,
            Heads::Privileged(h) => &h.head,
        }
    }

    /// The perception logits and the variant's other outputs.
    pub fn forward(&self, m: Tensor<2>, x_h: Tensor<2>) -> HeadsOutput {
        let layers = self.layers();
        let z = Tensor::cat(vec![m, x_h], 1); // [B, F + 4]
        let z = relu(layers[0].forward(z)); // [B, 256]
        let hidden = relu(layers[1].forward(z)); // [B, 16]
        let [b, _] = hidden.dims();
        let (logits_types, privileged) = match self {
            Heads::Any(_) => (None, None),
            Heads::PerType(h) => {
                let t = h.type_heads.forward(hidden.clone());
                (Some(t.reshape([b, CollisionType::ALL.len(), 2])), None) // [B, 4, 2]
            }
            Heads::Privileged(h) => {
                let a = h.privileged_heads.forward(hidden.clone()); // [B, 13]
                let out = PrivilegedOutput {
                    peak_speeds: a.clone().narrow(1, 0, 4),
                    swept_path_hit: a.clone().narrow(1, 4, 2),
                    max_displacement: a.clone().narrow(1, 6, 1).reshape([b]),
                    dc_phase: a.narrow(1, 7, DcPhase::ALL.len()),
                };
                (None, Some(out))
            }
        };
        HeadsOutput {
            logits_p: layers[2].forward(hidden.clone()),
            logits_types,
            privileged,
            hidden,
        }
    }
}

#[cfg(test)]
mod tests {
    use burn::tensor::Distribution;

    use super::*;

    #[test]
    fn the_hidden_layer_is_the_relu_the_perception_logits_are_read_from() {
        let device = Device::flex();
        let heads = Heads::Any(AnyHead {
            head: head_layers(6, &device),
        });
        let m = Tensor::random([5, 2], Distribution::Normal(0.0, 3.0), &device);
        let x_h = Tensor::random([5, 4], Distribution::Normal(0.0, 3.0), &device);
        let out = heads.forward(m, x_h);
        assert_eq!(out.hidden.dims(), [5, HEAD_HIDDEN]);
        let min: f32 = out.hidden.clone().min().into_scalar();
        assert!(min >= 0.0, "after the ReLU: {min}");
        let again = heads.layers()[2].forward(out.hidden);
        // The same kernel on the same numbers: the same logits.
        out.logits_p.into_data().assert_eq(&again.into_data(), true);
    }
}
