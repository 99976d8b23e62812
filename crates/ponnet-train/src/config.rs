//! Training configuration (saved in the run folder and in every checkpoint).

use serde::{Deserialize, Serialize};

use ponnet_model::PonNetConfig;

use crate::schedule::LrSchedule;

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
    /// After each epoch, re-estimate every BatchNorm's running statistics over this many
    /// training batches with the epoch's final weights (a plain average, no update of the
    /// weights; "precise BN"); 0 keeps the running averages of the training steps.
    #[serde(default = "default_bn_recalibration")]
    pub bn_recalibration_batches: usize,
    /// Train on the first this many training samples only (a learning curve's point);
    /// `None`: the whole train split. Valid and test are never cut.
    #[serde(default)]
    pub train_samples: Option<usize>,
    /// Optimiser steps of a linear learning-rate warm-up at the start of the run (0: none,
    /// the paper's recipe). Adam moves every weight by about the rate each step, and the
    /// head's 16 ReLU units see only non-negative inputs, so early steps shift a unit's
    /// input coherently and can switch it off for good ([`crate::HeadUnits`]).
    #[serde(default)]
    pub warmup_steps: usize,
    /// What the learning rate does after the warm-up (held, as in the paper, by default).
    #[serde(default, skip_serializing_if = "LrSchedule::is_constant")]
    pub lr_schedule: LrSchedule,
}

/// Training batches of the end-of-epoch BatchNorm re-estimation by default.
pub const BN_RECALIBRATION_BATCHES: usize = 20;

fn default_bn_recalibration() -> usize {
    BN_RECALIBRATION_BATCHES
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
            bn_recalibration_batches: BN_RECALIBRATION_BATCHES,
            train_samples: None,
            warmup_steps: 0,
            lr_schedule: LrSchedule::Constant,
        }
    }

    /// The learning rate of optimiser step `step` (0-based over a run of `total` steps):
    /// `(step + 1) / warmup_steps` of the rate during the warm-up, then as
    /// [`Self::lr_schedule`] says.
    pub fn learning_rate_at(&self, step: usize, total: usize) -> f64 {
        self.lr_schedule
            .rate_at(self.learning_rate, self.warmup_steps, step, total)
    }

    /// A short run from random weights (the quickstart, `ablate --scale small`): the
    /// paper's recipe with Adam's usual betas and learning rate, since β1 = 0.99, β2 = 0.9
    /// suit 150 epochs from ImageNet weights, not a few epochs from scratch.
    pub fn short_run(model: PonNetConfig, epochs: usize) -> Self {
        Self {
            epochs,
            beta_1: 0.9,
            beta_2: 0.999,
            learning_rate: 1e-3,
            ..Self::paper(model)
        }
    }
}

/// A training setting that breaks its rule; names the setting, its value and its flag.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum InvalidTrainConfig {
    /// The model's configuration.
    #[error("model: {0} (--size, --preset)")]
    Model(#[from] ponnet_model::InvalidConfig),
    /// A training setting.
    #[error("{setting} {value} {rule} ({flag})")]
    Setting {
        /// The setting, in words.
        setting: &'static str,
        /// Its value, as written.
        value: String,
        /// The rule it breaks.
        rule: &'static str,
        /// Where it is set.
        flag: &'static str,
    },
}

impl TrainConfig {
    /// Checks every number before a run starts; the error names the setting and its flag.
    pub fn check(&self) -> Result<(), InvalidTrainConfig> {
        self.model.check()?;
        let bad = |setting, value: &dyn std::fmt::Display, rule, flag| {
            Err(InvalidTrainConfig::Setting {
                setting,
                value: value.to_string(),
                rule,
                flag,
            })
        };
        if !(1..=1_000_000).contains(&self.epochs) {
            return bad("epochs", &self.epochs, "is outside 1..=1000000", "--epochs");
        }
        if !(1..=4096).contains(&self.batch_size) {
            return bad(
                "batch size",
                &self.batch_size,
                "is outside 1..=4096",
                "--batch",
            );
        }
        let lr = self.learning_rate;
        if !(lr.is_finite() && lr > 0.0 && lr <= 1.0) {
            return bad("learning rate", &lr, "must be finite, > 0 and ≤ 1", "--lr");
        }
        if self.train_samples == Some(0) {
            return bad("train samples", &0, "is below 1", "--train-samples");
        }
        for (name, b) in [("Adam beta_1", self.beta_1), ("Adam beta_2", self.beta_2)] {
            if !(b.is_finite() && (0.0..1.0).contains(&b)) {
                return bad(name, &b, "must be within [0, 1)", "config.json");
            }
        }
        Ok(())
    }

    /// Whether two configurations describe the same run (compared through their JSON, as
    /// Burn configs do not implement `PartialEq`).
    pub fn same_as(&self, other: &TrainConfig) -> bool {
        serde_json::to_value(self).ok() == serde_json::to_value(other).ok()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_warm_up_rises_linearly_to_the_rate_then_holds_it() {
        let mut c = TrainConfig::short_run(ponnet_model::Preset::Tiny.config(), 2);
        assert_eq!(
            c.learning_rate_at(0, 6),
            c.learning_rate,
            "no warm-up by default"
        );
        c.warmup_steps = 4;
        let rates: Vec<f64> = (0..6)
            .map(|s| c.learning_rate_at(s, 6) / c.learning_rate)
            .collect();
        assert_eq!(rates, [0.25, 0.5, 0.75, 1.0, 1.0, 1.0]);
        c.lr_schedule = LrSchedule::Cosine;
        assert!(c.learning_rate_at(5, 6) < c.learning_rate_at(4, 6));
    }

    #[test]
    fn a_configuration_saved_before_the_warm_up_existed_reads_as_none() {
        let c = TrainConfig::short_run(ponnet_model::Preset::Tiny.config(), 2);
        let mut json = serde_json::to_value(&c).unwrap();
        assert!(
            json.get("lr_schedule").is_none(),
            "the paper's schedule is not written"
        );
        json.as_object_mut().unwrap().remove("warmup_steps");
        let back: TrainConfig = serde_json::from_value(json).unwrap();
        assert!(back.same_as(&c) && back.warmup_steps == 0);
        assert_eq!(back.lr_schedule, LrSchedule::Constant);
    }
}
