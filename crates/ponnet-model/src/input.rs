//! What goes into PonNet, and the labels that come with a training batch.

use burn::tensor::{Int, Tensor};

/// One batch of model input (docs/model.md "Inputs").
#[derive(Debug, Clone)]
pub struct PonNetInput {
    /// RGB of the placing area, ImageNet-normalised. `[B, 3, S, S]`
    pub x_r: Tensor<4>,
    /// Surface-normal image of the depth, ImageNet-normalised. `[B, 3, S, S]`
    pub x_d: Tensor<4>,
    /// Heuristic vector: target width, height, length, camera height (metres). `[B, 4]`
    pub x_h: Tensor<2>,
}

/// Labels of a batch. Class 0 = NDC, 1 = DC.
#[derive(Debug, Clone)]
pub struct PonNetTargets {
    /// Any damaging collision. `[B]`
    pub any: Tensor<1, Int>,
    /// AO, TO, OO, OD labels, for models with per-type heads. `[B, 4]`
    pub types: Option<Tensor<2, Int>>,
}
