//! The heuristic head: `[m, x_h]` → 256 → ReLU → 16 → ReLU → 2, optionally with per-type
//! outputs from its 16-d hidden layer (beyond the paper). Reference names `head.{0,2,4}.*`
//! and `type_heads.*` ([`crate::reference_key_map`] adds the `heads.` prefix).

use burn::module::Module;
use burn::nn::{Linear, LinearConfig};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};
use ponnet_domain::CollisionType;

/// The head of a PonNet variant.
#[derive(Module, Debug)]
pub enum Heads {
    /// p(any damaging collision) only (the paper's).
    Any(AnyHead),
    /// And logits per collision type.
    PerType(PerTypeHeads),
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

/// The three layers of the head over `input` features.
pub fn head_layers(input: usize, device: &Device) -> Vec<Linear> {
    vec![
        LinearConfig::new(input, 256).init(device),
        LinearConfig::new(256, 16).init(device),
        LinearConfig::new(16, 2).init(device),
    ]
}

impl Heads {
    /// The three layers of the head (`[m, x_h]` → 256 → 16 → 2).
    pub fn layers(&self) -> &[Linear] {
        match self {
            Heads::Any(h) => &h.head,
            Heads::PerType(h) => &h.head,
        }
    }

    /// `(logits_p, per-type logits)`. `[B, 2]`, `[B, 4, 2]`
    pub fn forward(&self, m: Tensor<2>, x_h: Tensor<2>) -> (Tensor<2>, Option<Tensor<3>>) {
        let layers = self.layers();
        let z = Tensor::cat(vec![m, x_h], 1); // [B, F + 4]
        let z = relu(layers[0].forward(z)); // [B, 256]
        let hidden = relu(layers[1].forward(z)); // [B, 16]
        let types = match self {
            Heads::Any(_) => None,
            Heads::PerType(h) => {
                let [b, _] = hidden.dims();
                let t = h.type_heads.forward(hidden.clone());
                Some(t.reshape([b, CollisionType::ALL.len(), 2])) // [B, 4, 2]
            }
        };
        (layers[2].forward(hidden), types)
    }
}
