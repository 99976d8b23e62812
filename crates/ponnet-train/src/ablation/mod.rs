//! The paper's Table "results" as a reproducible experiment: the plane-detection baseline,
//! then each model row trained `trials` times (seeds 0..trials) and scored on one fixed,
//! paired test split at its best validation epoch.
//!
//! - [`log`]: `OUT/results.jsonl`, one synced line per finished (row, trial), so that a
//!   killed or time-limited run resumes where it stopped (`--resume`) and several machines
//!   can split the rows (`--rows`) and concatenate their files.
//! - [`curve`]: a learning curve from ablations that differ in `--train-samples`.
//! - [`table`]: mean ± std per row, a paired bootstrap against PonNet, the majority rate,
//!   per-collision-type detection, per-type heads, per-branch confusion matrices
//!   (`OUT/table.md`, `OUT/table.json`).

pub mod curve;
pub mod log;
pub mod table;

use std::collections::HashMap;
use std::fmt;
use std::path::Path;
use std::str::FromStr;
use std::time::{Duration, Instant};

use burn::tensor::Device;
use ponnet_data::{Split, Splits};
use ponnet_model::Preset;

use crate::config::TrainConfig;
use crate::progress::TrainEvent;
use crate::trainer::{SPLIT_SEED, TrainOptions, train};
pub use curve::{Crossing, CurvePoint, LearningCurve};
pub use log::{BASELINE_ROW, PlanKey, TrialRecord};
pub use table::{AblationRow, AblationTable, mean_std};

/// The scale of an ablation's runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AblationScale {
    /// 64² input, 4 epochs, batch 16, a short run from random weights: CPU-sized.
    Small,
    /// 224² input, the paper's recipe (150 epochs, batch 48).
    Paper,
}

impl AblationScale {
    /// Input size, epochs and batch size of the scale.
    fn defaults(self) -> (usize, usize, usize) {
        match self {
            Self::Small => (64, 4, 16),
            Self::Paper => (224, 150, 48),
        }
    }

    /// The training configuration of `row`'s trial `seed` in `plan`.
    pub fn config(self, row: Preset, plan: &Ablation, seed: u64) -> TrainConfig {
        let (size, epochs, batch) = self.defaults();
        let mut model = row.config();
        model.input_size = plan.input_size.unwrap_or(size);
        let epochs = plan.epochs.unwrap_or(epochs);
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
            train_samples: plan.train_samples,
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
    /// Input size, overriding the scale's.
    pub input_size: Option<usize>,
    /// Train every row on the first this many training samples only (a learning curve's
    /// point); `None`: the whole train split.
    pub train_samples: Option<usize>,
    /// Continue the results (and the unfinished run) already in the output folder; without
    /// it an output folder holding results is an error.
    pub resume: bool,
    /// Start no new trial after this much time (the running one finishes).
    pub time_limit: Option<Duration>,
    /// Stop after this many training steps in all (a simulated kill, for tests).
    pub max_steps: Option<usize>,
}

impl Ablation {
    /// `trials` trials of `rows` at `scale`, nothing overridden, no resume, no limit.
    pub fn new(rows: Vec<Preset>, trials: usize, scale: AblationScale) -> Self {
        Self {
            rows,
            trials,
            scale,
            epochs: None,
            input_size: None,
            train_samples: None,
            resume: false,
            time_limit: None,
            max_steps: None,
        }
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
    /// Something the user should know (a repaired results file, a time limit reached).
    Note(&'a str),
}

/// Runs `plan` on `data` into `out` (one run folder per row and trial, `results.jsonl`,
/// `table.md`, `table.json`), training on `device`. Returns the table of what is finished;
/// its `pending` lists what a `--resume` would still run.
pub fn ablate(
    data: &Path,
    out: &Path,
    plan: &Ablation,
    device: &Device,
    progress: &mut dyn FnMut(&AblationEvent<'_>),
) -> Result<AblationTable, String> {
    let rows: Vec<Preset> = match plan.rows.is_empty() {
        true => Preset::paper_rows().collect(),
        false => plan.rows.clone(),
    };
    if plan.trials == 0 {
        return Err("--trials must be at least 1".into());
    }
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let splits = Splits::open(data, SPLIT_SEED).map_err(|e| e.to_string())?;
    let key = plan_key(&splits, plan)?;
    let results = log::results_path(out);
    if results.exists() && !plan.resume {
        return Err(format!(
            "{} holds the results of an earlier ablation: pass --resume to continue it, or choose another --out",
            results.display()
        ));
    }
    let mut done = log::read_results(&results, &key)?;
    if done.repaired {
        progress(&AblationEvent::Note(&format!(
            "{}: cut off an incomplete last line (a run killed while writing it)",
            results.display()
        )));
    }
    let test = splits
        .require(Split::Test, "the ablation scores every row on test")
        .map_err(|e| e.to_string())?;
    let test_ids: Vec<&str> = test.iter().map(|(_, r)| r.id.as_str()).collect();

    if !done.records.contains_key(&(BASELINE_ROW.to_string(), 0)) {
        let start = Instant::now();
        let base = ponnet_baseline::run_baseline(&splits, Split::Test, |_| {})
            .map_err(|e| e.to_string())?;
        let by_id: HashMap<&str, bool> = base
            .correct
            .iter()
            .map(|(id, c)| (id.as_str(), *c))
            .collect();
        let record = TrialRecord {
            plan: key.clone(),
            row: BASELINE_ROW.into(),
            trial: 0,
            best_epoch: None,
            accuracy: base.accuracy,
            perception: crate::metrics::Confusion { m: base.confusion },
            rgb: None,
            depth: None,
            types: Default::default(),
            correct: correct_string(&test_ids, &by_id)?,
            seconds: start.elapsed().as_secs_f64(),
        };
        log::append_result(&results, &record)?;
        done.records.insert((BASELINE_ROW.into(), 0), record);
    }

    let started = Instant::now();
    let mut steps_left = plan.max_steps;
    let mut pending = Vec::new();
    let mut stopped = false;
    for &row in &rows {
        for trial in 0..plan.trials {
            let name = row.name().to_string();
            if done.records.contains_key(&(name.clone(), trial)) {
                continue;
            }
            let over_time = plan.time_limit.is_some_and(|t| started.elapsed() >= t);
            if stopped || over_time || steps_left == Some(0) {
                if over_time && !stopped {
                    progress(&AblationEvent::Note(
                        "time limit reached: no new trial starts",
                    ));
                }
                stopped = true;
                pending.push((name, trial));
                continue;
            }
            progress(&AblationEvent::Trial {
                row,
                trial,
                trials: plan.trials,
            });
            let start = Instant::now();
            let cfg = plan.scale.config(row, plan, trial as u64);
            let run_dir = out.join(format!("{row}-trial{trial}"));
            let opts = TrainOptions {
                resume: plan.resume,
                max_steps: steps_left,
                ..Default::default()
            };
            let outcome = train(data, &run_dir, &cfg, device, &opts, &mut |e| {
                progress(&AblationEvent::Train(e))
            })
            .map_err(|e| e.to_string())?;
            if let Some(left) = &mut steps_left {
                *left = left.saturating_sub(outcome.steps);
            }
            if !outcome.finished {
                stopped = true;
                pending.push((name, trial));
                continue;
            }
            let rep = crate::report::finish(data, &run_dir, &outcome.state, device)?;
            let by_id: HashMap<&str, bool> = rep
                .predictions
                .iter()
                .map(|p| (p.id.as_str(), p.is_correct()))
                .collect();
            let record = TrialRecord {
                plan: key.clone(),
                row: name.clone(),
                trial,
                best_epoch: Some(rep.best_epoch),
                accuracy: rep.test.accuracy(),
                perception: rep.test.perception,
                rgb: rep.test.rgb,
                depth: rep.test.depth,
                types: rep.test.types.clone(),
                correct: correct_string(&test_ids, &by_id)?,
                seconds: start.elapsed().as_secs_f64(),
            };
            log::append_result(&results, &record)?;
            done.records.insert((name, trial), record);
        }
    }
    let order: Vec<String> = rows.iter().map(|r| r.name().to_string()).collect();
    let table = AblationTable::build(&done.records, &order, test, pending);
    ponnet_fs::write_bytes_atomic(&out.join("table.md"), table.markdown())?;
    let json = serde_json::to_string_pretty(&table).map_err(|e| e.to_string())?;
    ponnet_fs::write_bytes_atomic(&out.join("table.json"), json)?;
    Ok(table)
}

/// What the results of `plan` on `splits` are keyed on: the fingerprint of the data its runs
/// use (the train split cut to `train_samples`, as the trainer cuts it, so that records
/// appended to the manifest later do not change it), scale, input size, epochs and the cut.
pub fn plan_key(splits: &Splits, plan: &Ablation) -> Result<PlanKey, String> {
    let mut used = splits.clone();
    used.limit_train(plan.train_samples)
        .map_err(|e| e.to_string())?;
    let fingerprint = ponnet_data::dataset_fingerprint(&used).map_err(|e| e.to_string())?;
    let (size, epochs, _) = plan.scale.defaults();
    Ok(PlanKey {
        dataset: format!("{fingerprint:016x}"),
        scale: plan.scale.to_string(),
        input_size: plan.input_size.unwrap_or(size),
        epochs: plan.epochs.unwrap_or(epochs),
        train_samples: plan.train_samples,
    })
}

/// `1`/`0` per test id, in the split's order; a missing id is an error (the evaluation
/// and the split disagree).
fn correct_string(ids: &[&str], correct: &HashMap<&str, bool>) -> Result<String, String> {
    ids.iter()
        .map(|id| match correct.get(id) {
            Some(true) => Ok('1'),
            Some(false) => Ok('0'),
            None => Err(format!("test sample '{id}' was not evaluated")),
        })
        .collect()
}
