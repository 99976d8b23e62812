//! Training configuration (saved in the run folder and in every checkpoint).

use serde::{Deserialize, Serialize};

use ponnet_model::PonNetConfig;

/// How to train; defaults are the paper's recipe (Adam, lr 5e-4, β1 0.99, β2 0.9 as printed,
/// batch 48, 150 epochs).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TrainConfig {
    /// The model.
    pub model: PonNetConfig,
    /// Epochs.
    pub epochs: usize,
    /// Batch size.
    pub batch_size: usize,
    /// Adam learning rate.
    pub learning_rate: f64,
    /// Adam β1.
    pub beta_1: f32,
    /// Adam β2.
    pub beta_2: f32,
    /// Seed of initialisation, data order and augmentation.
    pub seed: u64,
    /// Random horizontal flips (normal x channel negated with them).
    pub flip: bool,
    /// Build a preprocessed cache of each split in the run folder before training.
    pub cache: bool,
}

impl TrainConfig {
    /// The paper's recipe for `model`.
    pub fn paper(model: PonNetConfig) -> Self {
        Self {
            model,
            epochs: 150,
            batch_size: 48,
            learning_rate: 5e-4,
            beta_1: 0.99,
            beta_2: 0.9,
            seed: 0,
            flip: false,
            cache: true,
        }
    }
}

impl TrainConfig {
    /// Whether two configurations describe the same run (compared through their JSON, as
    /// Burn configs do not implement `PartialEq`).
    pub fn same_as(&self, other: &TrainConfig) -> bool {
        serde_json::to_value(self).ok() == serde_json::to_value(other).ok()
    }
}
