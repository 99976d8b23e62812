//! The ablation of the paper's Table "results": the plane-detection baseline, then each
//! model row trained `trials` times (seeds 0..trials) and scored on the test split at its
//! best validation epoch; mean and sample standard deviation per row.

use std::fmt;
use std::path::Path;
use std::str::FromStr;

use burn::tensor::Device;
use ponnet_data::{Split, Splits};
use ponnet_model::Preset;
use serde::Serialize;

use crate::config::TrainConfig;
use crate::progress::TrainEvent;
use crate::trainer::{SPLIT_SEED, TrainOptions, train};

/// The scale of an ablation's runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AblationScale {
    /// 64² input, 4 epochs, batch 16, a short run from random weights: CPU-sized.
    Small,
    /// 224² input, the paper's recipe (150 epochs, batch 48).
    Paper,
}

impl AblationScale {
    /// The training configuration of `row`'s trial `seed`, `epochs` overriding the scale's.
    pub fn config(self, row: Preset, epochs: Option<usize>, seed: u64) -> TrainConfig {
        let mut model = row.config();
        let (size, default_epochs, batch) = match self {
            Self::Small => (64, 4, 16),
            Self::Paper => (224, 150, 48),
        };
        model.input_size = size;
        let epochs = epochs.unwrap_or(default_epochs);
        let cfg = match self {
            Self::Small => TrainConfig::short_run(model, epochs),
            Self::Paper => TrainConfig {
                epochs,
                ..TrainConfig::paper(model)
            },
        };
        TrainConfig {
            batch_size: batch,
            seed,
            ..cfg
        }
    }
}

impl FromStr for AblationScale {
    type Err = String;

    /// `small` or `paper`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "small" => Ok(Self::Small),
            "paper" => Ok(Self::Paper),
            other => Err(format!("scale '{other}' is not one of small, paper")),
        }
    }
}

impl fmt::Display for AblationScale {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Small => "small",
            Self::Paper => "paper",
        })
    }
}

/// What to run.
#[derive(Debug, Clone)]
pub struct Ablation {
    /// Model rows; empty means every row of the paper's table ([`Preset::paper_rows`]).
    pub rows: Vec<Preset>,
    /// Trials per row (seeds `0..trials`).
    pub trials: usize,
    /// Input size and recipe.
    pub scale: AblationScale,
    /// Epochs per run, overriding the scale's.
    pub epochs: Option<usize>,
}

/// One row of the table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AblationRow {
    /// `Plane detect.` or the preset's name.
    pub row: String,
    /// Test accuracy of each trial.
    pub accuracies: Vec<f64>,
    /// Their mean.
    pub mean: f64,
    /// Their sample standard deviation (`None` for the deterministic baseline).
    pub std: Option<f64>,
}

/// The result of [`ablate`]; also written to `OUT/table.md` and `OUT/table.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(transparent)]
pub struct AblationTable {
    /// Baseline first, then the model rows in order.
    pub rows: Vec<AblationRow>,
}

impl AblationTable {
    /// The table in Markdown (accuracies in %).
    pub fn markdown(&self) -> String {
        let mut md = String::from("| method | trials | test accuracy |\n|---|---:|---:|\n");
        for r in &self.rows {
            md += &match r.std {
                None => format!("| {} | – | {:.2} % |\n", r.row, 100.0 * r.mean),
                Some(sd) => format!(
                    "| PonNet-{} | {} | {:.2} ± {:.2} % |\n",
                    r.row,
                    r.accuracies.len(),
                    100.0 * r.mean,
                    100.0 * sd
                ),
            };
        }
        md
    }
}

/// What [`ablate`] reports while it runs.
#[derive(Debug, Clone, Copy)]
pub enum AblationEvent<'a> {
    /// A trial starts (0-based `trial` of `trials`).
    Trial {
        /// The row.
        row: Preset,
        /// The trial.
        trial: usize,
        /// Trials per row.
        trials: usize,
    },
    /// Progress of the trial's training.
    Train(&'a TrainEvent<'a>),
}

/// Mean and sample standard deviation.
pub fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len().max(1) as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    (m, var.sqrt())
}

/// Runs `plan` on `data` into `out` (one run folder per row and trial, resumed when there;
/// `table.md`, `table.json`), training on `device`.
pub fn ablate(
    data: &Path,
    out: &Path,
    plan: &Ablation,
    device: &Device,
    progress: &mut dyn FnMut(&AblationEvent<'_>),
) -> Result<AblationTable, String> {
    let rows: Vec<Preset> = if plan.rows.is_empty() {
        Preset::paper_rows().collect()
    } else {
        plan.rows.clone()
    };
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let splits = Splits::open(data, SPLIT_SEED).map_err(|e| e.to_string())?;
    let base =
        ponnet_baseline::run_baseline(&splits, Split::Test, |_| {}).map_err(|e| e.to_string())?;
    let mut table = AblationTable {
        rows: vec![AblationRow {
            row: "Plane detect.".into(),
            accuracies: vec![base.accuracy],
            mean: base.accuracy,
            std: None,
        }],
    };
    for &row in &rows {
        let mut accuracies = Vec::new();
        for trial in 0..plan.trials {
            progress(&AblationEvent::Trial {
                row,
                trial,
                trials: plan.trials,
            });
            let cfg = plan.scale.config(row, plan.epochs, trial as u64);
            let run_dir = out.join(format!("{row}-trial{trial}"));
            let opts = TrainOptions {
                resume: true,
                ..Default::default()
            };
            let outcome = train(data, &run_dir, &cfg, device, &opts, &mut |e| {
                progress(&AblationEvent::Train(e))
            })
            .map_err(|e| e.to_string())?;
            let rep = crate::report::finish(data, &run_dir, &outcome.state, device)?;
            accuracies.push(rep.test.accuracy());
        }
        let (mean, std) = mean_std(&accuracies);
        table.rows.push(AblationRow {
            row: row.name().to_string(),
            accuracies,
            mean,
            std: Some(std),
        });
    }
    ponnet_fs::write_bytes_atomic(&out.join("table.md"), table.markdown())?;
    let json = serde_json::to_string_pretty(&table).map_err(|e| e.to_string())?;
    ponnet_fs::write_bytes_atomic(&out.join("table.json"), json)?;
    Ok(table)
}
