//! Accuracy and confusion matrices (the paper's Table "conf" layout: rows = true NDC/DC,
//! columns = predicted NDC/DC), per output and per collision type.

use std::collections::BTreeMap;

use ponnet_data::CollisionType;
pub use ponnet_data::Confusion;
use serde::{Deserialize, Serialize};

/// Metrics of one pass over a split.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SplitMetrics {
    /// Samples.
    pub samples: u64,
    /// Mean `J_total` (f32: it is computed in f32, and it survives a JSON round trip
    /// exactly, which keeps resumed runs bit-identical).
    pub loss: f32,
    /// Perception output.
    pub perception: Confusion,
    /// RGB attention branch (when the model has one).
    pub rgb: Option<Confusion>,
    /// Depth attention branch.
    pub depth: Option<Confusion>,
    /// Per-type heads (AO, TO, OO, OD).
    pub types: BTreeMap<CollisionType, Confusion>,
}

impl SplitMetrics {
    /// Perception accuracy.
    pub fn accuracy(&self) -> f64 {
        self.perception.accuracy()
    }

    /// Accuracy of the majority class of this split (what a constant guess scores).
    pub fn majority_rate(&self) -> f64 {
        self.perception.majority_rate()
    }
}

/// One line of `metrics.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochRecord {
    /// 1-based epoch.
    pub epoch: usize,
    /// Training-pass metrics (BN in training mode, as the loss was optimised).
    pub train: SplitMetrics,
    /// Validation metrics (eval mode).
    pub valid: SplitMetrics,
    /// Seconds the epoch took.
    pub seconds: f64,
}
