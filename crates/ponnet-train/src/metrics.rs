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
    /// Which hidden units of the head fired on the pass (empty in records of older runs).
    #[serde(default, skip_serializing_if = "HeadUnits::is_unknown")]
    pub head: HeadUnits,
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

/// Which of the head's hidden units (`head.2`, after its ReLU) were above 0 on at least one
/// sample of a pass. A unit that never fires gets no gradient again; with none left the
/// output is one constant whatever the input: a collapsed run, not a model.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct HeadUnits {
    /// One flag per unit: fired on some sample.
    pub fired: Vec<bool>,
}

impl HeadUnits {
    /// Adds a batch of hidden activations, `[B, width]` row-major.
    pub fn add(&mut self, hidden: &[f32], width: usize) {
        if self.fired.len() != width {
            self.fired = vec![false; width];
        }
        for row in hidden.chunks_exact(width) {
            for (f, v) in self.fired.iter_mut().zip(row) {
                *f |= *v > 0.0;
            }
        }
    }

    /// Units that fired.
    pub fn live(&self) -> usize {
        self.fired.iter().filter(|f| **f).count()
    }

    /// Units of the layer (0 when not recorded).
    pub fn width(&self) -> usize {
        self.fired.len()
    }

    /// Recorded, and no unit fired: the output no longer depends on the input.
    pub fn collapsed(&self) -> bool {
        !self.fired.is_empty() && self.live() == 0
    }

    /// Not recorded (a record of an older run).
    pub fn is_unknown(&self) -> bool {
        self.fired.is_empty()
    }
}

impl std::fmt::Display for HeadUnits {
    /// `live/width` (`?` when not recorded).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.is_unknown() {
            true => f.write_str("?"),
            false => write!(f, "{}/{}", self.live(), self.width()),
        }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn head_units_count_a_unit_live_once_it_fires_on_any_sample() {
        let mut h = HeadUnits::default();
        assert!(h.is_unknown() && !h.collapsed() && h.to_string() == "?");
        h.add(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0], 3);
        assert!(h.collapsed(), "no unit fired on either sample");
        h.add(&[0.0, 0.5, 0.0, -0.0, 0.0, 0.0], 3);
        assert_eq!((h.live(), h.width(), h.collapsed()), (1, 3, false));
        assert_eq!(h.to_string(), "1/3");
    }

    #[test]
    fn records_of_older_runs_without_head_units_still_read() {
        let m = SplitMetrics::default();
        let json = serde_json::to_string(&m).unwrap();
        assert!(
            !json.contains("head"),
            "unknown units are not written: {json}"
        );
        let back: SplitMetrics = serde_json::from_str(&json).unwrap();
        assert!(back.head.is_unknown());
    }
}
