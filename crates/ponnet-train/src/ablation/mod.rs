//! The paper's Table "results" as a reproducible experiment: the plane-detection baseline,
//! then each model row trained `trials` times (seeds 0..trials) and scored on one fixed,
//! paired test split at its best validation epoch.
//!
//! - [`log`]: `OUT/results.jsonl`, one synced line per finished (row, trial), so that a
//!   killed or time-limited run resumes where it stopped (`--resume`) and several machines
//!   can split the rows (`--rows`) and concatenate their files.
//! - [`compare`](mod@compare): a row of one ablation against a row of another, on the same
//!   test samples.
//! - [`curve`]: a learning curve from ablations that differ in `--train-samples`.
//! - [`table`]: mean ± std per row, a paired bootstrap against PonNet, the majority rate,
//!   per-collision-type detection, per-type heads, per-branch confusion matrices
//!   (`OUT/table.md`, `OUT/table.json`).

pub mod compare;
pub mod curve;
mod error;
pub mod log;
pub mod table;

use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use std::time::{Duration, Instant};

use burn::tensor::Device;
use ponnet_data::{Split, Splits};
use ponnet_model::Preset;

use crate::config::TrainConfig;
use crate::progress::TrainEvent;
use crate::schedule::LrSchedule;
use crate::trainer::{SPLIT_SEED, TrainOptions, train};
pub use compare::{Comparison, RowSelection, SelectedRow, compare, per_sample_on};
pub use curve::{Crossing, CurvePoint, LearningCurve};
pub use error::AblationError;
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
            warmup_steps: plan.warmup_steps,
            flip: plan.flip,
            lr_schedule: plan.lr_schedule,
            ..cfg
        }
    }
}

ponnet_data::closed_names!(AblationScale, "scale", Small => "small", Paper => "paper");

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
    /// Steps of a linear learning-rate warm-up in every trial (0: none).
    pub warmup_steps: usize,
    /// Random horizontal flips in every trial's training (off in the paper's recipe).
    pub flip: bool,
    /// The learning rate after the warm-up in every trial (held in the paper's recipe).
    pub lr_schedule: LrSchedule,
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
            warmup_steps: 0,
            flip: false,
            lr_schedule: LrSchedule::Constant,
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
) -> Result<AblationTable, AblationError> {
    let rows: Vec<Preset> = match plan.rows.is_empty() {
        true => Preset::paper_rows().collect(),
        false => plan.rows.clone(),
    };
    if plan.trials == 0 {
        return Err(AblationError::NoTrials);
    }
    std::fs::create_dir_all(out).map_err(|e| AblationError::file(out, e))?;
    let splits = Splits::open(data, SPLIT_SEED)?;
    let key = plan_key(&splits, plan)?;
    let results = log::results_path(out);
    let mut done = open_results(&results, &key, plan.resume, progress)?;
    let test = splits.require(Split::Test, "the ablation scores every row on test")?;
    let test_ids: Vec<&str> = test.iter().map(|(_, r)| r.id.as_str()).collect();
    let run = Run {
        data,
        out,
        plan,
        key: &key,
        test_ids: &test_ids,
        device,
    };
    if !done.contains_key(&(BASELINE_ROW.to_string(), 0)) {
        let record = run.baseline(&splits)?;
        log::append_result(&results, &record)?;
        done.insert((BASELINE_ROW.into(), 0), record);
    }
    let pending = run.trials(&rows, &results, &mut done, progress)?;
    let order: Vec<String> = rows.iter().map(|r| r.name().to_string()).collect();
    let table = AblationTable::build(&done, &order, test, pending);
    for (name, body) in [
        ("table.md", table.markdown()),
        (
            "table.json",
            serde_json::to_string_pretty(&table).expect("a table serialises"),
        ),
    ] {
        let path = out.join(name);
        ponnet_fs::write_bytes_atomic(&path, body)
            .map_err(|e| AblationError::file(e.path, e.source))?;
    }
    Ok(table)
}

/// Finished trials by (row, trial).
type Done = BTreeMap<(String, usize), TrialRecord>;

/// The records already in `results` for `key` (none when it does not exist); an earlier
/// ablation there without `resume` is an error, a torn last line a note.
fn open_results(
    results: &Path,
    key: &PlanKey,
    resume: bool,
    progress: &mut dyn FnMut(&AblationEvent<'_>),
) -> Result<Done, AblationError> {
    if results.exists() && !resume {
        return Err(AblationError::Exists(results.to_path_buf()));
    }
    let done = log::read_results(results, key)?;
    if done.repaired {
        progress(&AblationEvent::Note(&format!(
            "{}: cut off an incomplete last line (a run killed while writing it)",
            results.display()
        )));
    }
    Ok(done.records)
}

/// What every trial of one ablation shares.
struct Run<'a> {
    data: &'a Path,
    out: &'a Path,
    plan: &'a Ablation,
    key: &'a PlanKey,
    test_ids: &'a [&'a str],
    device: &'a Device,
}

impl Run<'_> {
    /// The plane baseline's record (tuned on valid, scored on test).
    fn baseline(&self, splits: &Splits) -> Result<TrialRecord, AblationError> {
        let start = Instant::now();
        let base = ponnet_baseline::run_baseline(splits, Split::Test, |_| {})?;
        let by_id: HashMap<&str, bool> = base
            .correct
            .iter()
            .map(|(id, c)| (id.as_str(), *c))
            .collect();
        Ok(TrialRecord {
            plan: self.key.clone(),
            row: BASELINE_ROW.into(),
            trial: 0,
            best_epoch: None,
            accuracy: base.accuracy,
            perception: crate::metrics::Confusion { m: base.confusion },
            rgb: None,
            depth: None,
            types: Default::default(),
            correct: correct_string(self.test_ids, &by_id)?,
            seconds: start.elapsed().as_secs_f64(),
            head: Default::default(),
        })
    }

    /// Every trial of `rows` not in `done`, in order, each appended to `results` when it
    /// finishes; after the time or step limit no trial starts. Returns those left.
    fn trials(
        &self,
        rows: &[Preset],
        results: &Path,
        done: &mut Done,
        progress: &mut dyn FnMut(&AblationEvent<'_>),
    ) -> Result<Vec<(String, usize)>, AblationError> {
        let plan = self.plan;
        let started = Instant::now();
        let mut steps_left = plan.max_steps;
        let mut pending = Vec::new();
        let mut stopped = false;
        let todo = rows
            .iter()
            .flat_map(|&row| (0..plan.trials).map(move |t| (row, t)))
            .filter(|(row, t)| !done.contains_key(&(row.name().to_string(), *t)))
            .collect::<Vec<_>>();
        for (row, trial) in todo {
            let over_time = plan.time_limit.is_some_and(|t| started.elapsed() >= t);
            if !stopped && over_time {
                progress(&AblationEvent::Note(
                    "time limit reached: no new trial starts",
                ));
            }
            stopped |= over_time || steps_left == Some(0);
            if stopped {
                pending.push((row.name().to_string(), trial));
                continue;
            }
            let trials = plan.trials;
            progress(&AblationEvent::Trial { row, trial, trials });
            match self.trial(row, trial, &mut steps_left, progress)? {
                Some(record) => {
                    log::append_result(results, &record)?;
                    done.insert((record.row.clone(), trial), record);
                }
                None => {
                    stopped = true;
                    pending.push((row.name().to_string(), trial));
                }
            }
        }
        Ok(pending)
    }

    /// Trains and scores one trial; `None` when the step limit stopped it first.
    fn trial(
        &self,
        row: Preset,
        trial: usize,
        steps_left: &mut Option<usize>,
        progress: &mut dyn FnMut(&AblationEvent<'_>),
    ) -> Result<Option<TrialRecord>, AblationError> {
        let cfg = self.plan.scale.config(row, self.plan, trial as u64);
        let run_dir = self.out.join(format!("{row}-trial{trial}"));
        let opts = TrainOptions {
            resume: self.plan.resume,
            max_steps: *steps_left,
            ..Default::default()
        };
        let outcome = train(self.data, &run_dir, &cfg, self.device, &opts, &mut |e| {
            progress(&AblationEvent::Train(e))
        })?;
        if let Some(left) = steps_left {
            *left = left.saturating_sub(outcome.steps);
        }
        if !outcome.finished {
            return Ok(None);
        }
        let scoring = Instant::now();
        let rep = crate::report::finish(self.data, &run_dir, &outcome.state, self.device)?;
        // A resumed run's epochs ran in earlier processes: count them from its history.
        let epochs: f64 = outcome.state.history.iter().map(|e| e.seconds).sum();
        let seconds = epochs + scoring.elapsed().as_secs_f64();
        let by_id: HashMap<&str, bool> = rep
            .predictions
            .iter()
            .map(|p| (p.id.as_str(), p.is_correct()))
            .collect();
        Ok(Some(TrialRecord {
            plan: self.key.clone(),
            row: row.name().to_string(),
            trial,
            best_epoch: Some(rep.best_epoch),
            accuracy: rep.test.accuracy(),
            perception: rep.test.perception,
            rgb: rep.test.rgb,
            depth: rep.test.depth,
            types: rep.test.types.clone(),
            correct: correct_string(self.test_ids, &by_id)?,
            seconds,
            head: rep.test.head.clone(),
        }))
    }
}

/// [`PlanKey::dataset`] of runs on `splits` whose train split is cut to `train_samples`.
pub(crate) fn data_key(
    splits: &Splits,
    train_samples: Option<usize>,
) -> Result<String, AblationError> {
    let mut used = splits.clone();
    used.limit_train(train_samples)?;
    let fingerprint = ponnet_data::dataset_content_fingerprint(&used)?;
    Ok(format!("{fingerprint:016x}"))
}

/// What the results of `plan` on `splits` are keyed on: the content fingerprint of the data
/// its runs use (the train split cut to `train_samples`, as the trainer cuts it, so that
/// records appended to the manifest later do not change it; the files' bytes, not their
/// times, so that the same data made again matches), scale, input size, epochs, the cut
/// the warm-up, the flips and the schedule.
pub fn plan_key(splits: &Splits, plan: &Ablation) -> Result<PlanKey, AblationError> {
    let (size, epochs, _) = plan.scale.defaults();
    Ok(PlanKey {
        dataset: data_key(splits, plan.train_samples)?,
        scale: plan.scale.to_string(),
        input_size: plan.input_size.unwrap_or(size),
        epochs: plan.epochs.unwrap_or(epochs),
        train_samples: plan.train_samples,
        warmup_steps: plan.warmup_steps,
        flip: plan.flip,
        lr_schedule: plan.lr_schedule,
    })
}

/// `1`/`0` per test id, in the split's order; a missing id is an error (the evaluation
/// and the split disagree).
fn correct_string(ids: &[&str], correct: &HashMap<&str, bool>) -> Result<String, AblationError> {
    ids.iter()
        .map(|id| match correct.get(id) {
            Some(true) => Ok('1'),
            Some(false) => Ok('0'),
            None => Err(AblationError::NotEvaluated(id.to_string())),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_plan_s_flips_and_schedule_reach_every_trial_s_training() {
        let row: Preset = "ponnet".parse().unwrap();
        let mut plan = Ablation::new(vec![row], 1, AblationScale::Small);
        assert!(!AblationScale::Small.config(row, &plan, 0).flip);
        plan.flip = true;
        plan.lr_schedule = LrSchedule::Cosine;
        for scale in [AblationScale::Small, AblationScale::Paper] {
            let cfg = scale.config(row, &plan, 1);
            assert!(cfg.flip, "{scale}");
            assert_eq!(cfg.lr_schedule, LrSchedule::Cosine, "{scale}");
        }
    }
}
