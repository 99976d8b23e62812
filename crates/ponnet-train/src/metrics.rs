//! Accuracy and confusion matrices (the paper's Table "conf" layout: rows = true NDC/DC,
//! columns = predicted NDC/DC), per output and per collision type.

use std::collections::BTreeMap;

use ponnet_data::CollisionType;
use serde::{Deserialize, Serialize};

/// A 2×2 confusion matrix: `m[true][predicted]`, 0 = NDC, 1 = DC.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Confusion {
    /// Counts.
    pub m: [[u64; 2]; 2],
}

impl Confusion {
    /// Adds one prediction.
    pub fn add(&mut self, truth: usize, predicted: usize) {
        self.m[truth.min(1)][predicted.min(1)] += 1;
    }

    /// Samples counted.
    pub fn total(&self) -> u64 {
        self.m.iter().flatten().sum()
    }

    /// Fraction correct (0 when empty).
    pub fn accuracy(&self) -> f64 {
        let t = self.total();
        if t == 0 {
            0.0
        } else {
            (self.m[0][0] + self.m[1][1]) as f64 / t as f64
        }
    }

    /// Adds another matrix.
    pub fn merge(&mut self, other: &Confusion) {
        for i in 0..2 {
            for j in 0..2 {
                self.m[i][j] += other.m[i][j];
            }
        }
    }

    /// Markdown table.
    pub fn markdown(&self, title: &str) -> String {
        format!(
            "| {title} | pred. NDC | pred. DC |\n|---|---:|---:|\n| true NDC | {} | {} |\n| true DC | {} | {} |\n",
            self.m[0][0], self.m[0][1], self.m[1][0], self.m[1][1]
        )
    }
}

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
        let t = self.perception.total();
        if t == 0 {
            return 0.0;
        }
        let dc = self.perception.m[1][0] + self.perception.m[1][1];
        dc.max(t - dc) as f64 / t as f64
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
