//! `OUT/results.jsonl`: one line per finished (row, trial), appended and synced as each
//! ends, so a killed or time-limited ablation loses at most the trial that was running.
//!
//! Every line names the plan it belongs to (dataset, scale, input size, epochs): lines of
//! several machines that ran different `--rows` of one plan can be concatenated into one
//! file, and a line of another plan is an error instead of a silently mixed table.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use ponnet_data::CollisionType;
use serde::{Deserialize, Serialize};

use super::AblationError;

use crate::metrics::{Confusion, HeadUnits};
use crate::schedule::LrSchedule;

/// The results file's name in the ablation folder.
pub const RESULTS: &str = "results.jsonl";

/// The row name of the plane-detection baseline.
pub const BASELINE_ROW: &str = "plane";

/// What makes two results comparable: the same dataset, scale, input size, epochs,
/// training samples, warm-up, flips and learning-rate schedule.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PlanKey {
    /// The dataset's fingerprint (files, labels, preprocessing), hex.
    pub dataset: String,
    /// `small` or `paper`.
    pub scale: String,
    /// Input size of the models.
    pub input_size: usize,
    /// Epochs per run.
    pub epochs: usize,
    /// Training samples per run (the first of the train split), when cut: a learning
    /// curve's point. Absent in lines written before learning curves.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub train_samples: Option<usize>,
    /// Steps of the learning-rate warm-up ([`TrainConfig::warmup_steps`]); absent (0) in
    /// lines written before it existed.
    ///
    /// [`TrainConfig::warmup_steps`]: crate::TrainConfig::warmup_steps
    #[serde(default, skip_serializing_if = "is_zero")]
    pub warmup_steps: usize,
    /// Random horizontal flips in training ([`TrainConfig::flip`]); absent (off) in lines
    /// written before it was an ablation setting.
    ///
    /// [`TrainConfig::flip`]: crate::TrainConfig::flip
    #[serde(default, skip_serializing_if = "is_false")]
    pub flip: bool,
    /// The learning rate after the warm-up; absent (constant) in lines written before it
    /// was an ablation setting.
    #[serde(default, skip_serializing_if = "LrSchedule::is_constant")]
    pub lr_schedule: LrSchedule,
}

impl PlanKey {
    /// How the rows were trained, apart from the data and its cut: the line of a learning
    /// curve this plan's trials belong to.
    pub fn recipe(&self) -> Recipe {
        Recipe {
            scale: self.scale.clone(),
            input_size: self.input_size,
            epochs: self.epochs,
            warmup_steps: self.warmup_steps,
            flip: self.flip,
            lr_schedule: self.lr_schedule,
        }
    }
}

impl fmt::Display for PlanKey {
    /// The recipe with the cut: `small, 64², 3 epochs, 10000 training samples, cosine
    /// learning rate` (the dataset's key left out).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.recipe().write(f, self.train_samples)
    }
}

/// The training settings of a [`PlanKey`] without the dataset and the training cut: runs of
/// one recipe on growing cuts make one line of a learning curve.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct Recipe {
    /// `small` or `paper`.
    pub scale: String,
    /// Input size of the models.
    pub input_size: usize,
    /// Epochs per run.
    pub epochs: usize,
    /// Steps of the learning-rate warm-up.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub warmup_steps: usize,
    /// Random horizontal flips in training.
    #[serde(default, skip_serializing_if = "is_false")]
    pub flip: bool,
    /// The learning rate after the warm-up.
    #[serde(default, skip_serializing_if = "LrSchedule::is_constant")]
    pub lr_schedule: LrSchedule,
}

impl Recipe {
    /// `small, 64², 3 epochs`, then `cut` as `, N training samples` and the settings that
    /// are not the paper's (warm-up, flips, a decaying rate).
    fn write(&self, f: &mut fmt::Formatter<'_>, cut: Option<usize>) -> fmt::Result {
        write!(
            f,
            "{}, {}², {} epochs",
            self.scale, self.input_size, self.epochs
        )?;
        if let Some(n) = cut {
            write!(f, ", {n} training samples")?;
        }
        if self.warmup_steps > 0 {
            write!(f, ", warm-up {} steps", self.warmup_steps)?;
        }
        if self.flip {
            f.write_str(", flips")?;
        }
        if !self.lr_schedule.is_constant() {
            write!(f, ", {} learning rate", self.lr_schedule)?;
        }
        Ok(())
    }
}

impl fmt::Display for Recipe {
    /// `small, 64², 3 epochs, cosine learning rate`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.write(f, None)
    }
}

fn is_zero(v: &usize) -> bool {
    *v == 0
}

fn is_false(v: &bool) -> bool {
    !*v
}

/// One finished (row, trial): its test figures and per-sample correctness.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialRecord {
    /// The plan this trial ran under.
    pub plan: PlanKey,
    /// A preset's name, or [`BASELINE_ROW`].
    pub row: String,
    /// Trial index (the training seed); 0 for the deterministic baseline.
    pub trial: usize,
    /// Epoch of the best validation accuracy (the evaluated model); none for the baseline.
    pub best_epoch: Option<usize>,
    /// Test accuracy.
    pub accuracy: f64,
    /// Test confusion matrix of the output.
    pub perception: Confusion,
    /// Of the RGB attention branch, when the row has one.
    pub rgb: Option<Confusion>,
    /// Of the depth attention branch.
    pub depth: Option<Confusion>,
    /// Of each per-type head, for rows with them.
    #[serde(default)]
    pub types: BTreeMap<CollisionType, Confusion>,
    /// `1` where the test sample (in the split's order) was classified right, else `0`.
    pub correct: String,
    /// Wall time of the trial, seconds: its epochs as the run's history records them (across
    /// resumes) and the test evaluation.
    pub seconds: f64,
    /// Which hidden units of the head fired on test (absent in older lines and the
    /// baseline's).
    #[serde(default, skip_serializing_if = "HeadUnits::is_unknown")]
    pub head: HeadUnits,
}

#[cfg(test)]
impl TrialRecord {
    /// A record of `row`'s `trial` under `plan` whose test outcomes are `correct`: its
    /// accuracy read from them, best epoch 1 (none for the baseline), one second, no
    /// confusion matrices. For the ablation modules' tests.
    pub(crate) fn scored(plan: PlanKey, row: &str, trial: usize, correct: &str) -> Self {
        let right = correct.bytes().filter(|&c| c == b'1').count();
        Self {
            plan,
            row: row.into(),
            trial,
            best_epoch: (row != BASELINE_ROW).then_some(1),
            accuracy: right as f64 / correct.len() as f64,
            perception: Confusion::default(),
            rgb: None,
            depth: None,
            types: Default::default(),
            correct: correct.into(),
            seconds: 1.0,
            head: Default::default(),
        }
    }
}

/// The results read from a file, and whether a torn last line was cut off.
#[derive(Debug, Default)]
pub struct ResultsLog {
    /// Finished trials by (row, trial).
    pub records: BTreeMap<(String, usize), TrialRecord>,
    /// Whether the file ended in an incomplete line (a kill while writing), now removed.
    pub repaired: bool,
}

/// Every record of `path` (missing = empty), whatever its plan, by (row, trial): for readers
/// of finished ablations (a learning curve). A torn last line is skipped, not cut off; the
/// other rules are [`read_results`]'s.
pub fn read_any(path: &Path) -> Result<Vec<TrialRecord>, AblationError> {
    let log = ponnet_fs::read_record_lines(path, ponnet_fs::TornTail::Skip)?;
    Ok(parse(path, &log.lines, None)?.into_values().collect())
}

/// Reads `path` (missing = empty), cutting a torn last line off the file. Every line must
/// belong to `plan`; the same (row, trial) twice must be the same record (concatenated
/// files may repeat one). Errors name the file, the line and the rule.
pub fn read_results(path: &Path, plan: &PlanKey) -> Result<ResultsLog, AblationError> {
    let log = ponnet_fs::read_record_lines(path, ponnet_fs::TornTail::Cut)?;
    let records = parse(path, &log.lines, Some(plan))?;
    Ok(ResultsLog {
        records,
        repaired: log.torn,
    })
}

/// The records of `lines` (numbered lines of `path`) by (row, trial), each line of `plan`
/// when one is given; a (row, trial) repeated must repeat the same record.
fn parse(
    path: &Path,
    lines: &[(usize, String)],
    plan: Option<&PlanKey>,
) -> Result<BTreeMap<(String, usize), TrialRecord>, AblationError> {
    let record = |line: usize, rule: String| AblationError::Record {
        path: path.to_path_buf(),
        line,
        rule,
    };
    let mut records = BTreeMap::new();
    for (n, line) in lines {
        let n = *n;
        let r: TrialRecord = serde_json::from_str(line)
            .map_err(|e| record(n, format!("not a trial record: {e}")))?;
        if let Some(plan) = plan.filter(|p| **p != r.plan) {
            return Err(record(
                n,
                format!(
                    "made under another plan ({:?}) than this run's ({plan:?}): use another --out, or the same dataset, scale, size and epochs",
                    r.plan
                ),
            ));
        }
        let key = (r.row.clone(), r.trial);
        match records.get(&key) {
            Some(seen) if seen != &r => {
                return Err(record(
                    n,
                    format!(
                        "{} trial {} appears twice with different results",
                        r.row, r.trial
                    ),
                ));
            }
            Some(_) => {}
            None => {
                records.insert(key, r);
            }
        }
    }
    Ok(records)
}

/// Appends `record` to `path` as one synced line.
pub fn append_result(path: &Path, record: &TrialRecord) -> Result<(), AblationError> {
    let line = serde_json::to_vec(record).map_err(|e| AblationError::file(path, e))?;
    ponnet_fs::append_line(path, &line).map_err(|e| AblationError::file(path, e))
}

/// `OUT/results.jsonl`.
pub fn results_path(out: &Path) -> PathBuf {
    out.join(RESULTS)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(flip: bool) -> PlanKey {
        PlanKey {
            dataset: "00ff".into(),
            scale: "small".into(),
            input_size: 64,
            epochs: 3,
            train_samples: Some(10),
            warmup_steps: 0,
            flip,
            lr_schedule: LrSchedule::Constant,
        }
    }

    #[test]
    fn a_line_written_before_flips_and_schedules_reads_as_neither_and_either_is_another_plan() {
        let old =
            r#"{"dataset":"00ff","scale":"small","input_size":64,"epochs":3,"train_samples":10}"#;
        let read: PlanKey = serde_json::from_str(old).unwrap();
        assert_eq!(read, key(false));
        assert_eq!(serde_json::to_string(&key(false)).unwrap(), old);
        let flipped = serde_json::to_string(&key(true)).unwrap();
        assert!(flipped.ends_with(r#","flip":true}"#), "{flipped}");
        assert_ne!(serde_json::from_str::<PlanKey>(&flipped).unwrap(), read);
        let cosine = PlanKey {
            lr_schedule: LrSchedule::Cosine,
            ..key(false)
        };
        let line = serde_json::to_string(&cosine).unwrap();
        assert!(line.ends_with(r#","lr_schedule":"cosine"}"#), "{line}");
    }

    #[test]
    fn a_plan_prints_its_recipe_and_cut_and_the_recipe_leaves_out_data_and_cut() {
        let plan = PlanKey {
            warmup_steps: 625,
            lr_schedule: LrSchedule::Cosine,
            ..key(true)
        };
        assert_eq!(
            plan.to_string(),
            "small, 64², 3 epochs, 10 training samples, warm-up 625 steps, flips, cosine learning rate"
        );
        let other_data = PlanKey {
            dataset: "0a0a".into(),
            train_samples: None,
            ..plan.clone()
        };
        assert_eq!(other_data.recipe(), plan.recipe());
        assert_eq!(key(false).recipe().to_string(), "small, 64², 3 epochs");
        assert!(
            key(false).recipe() < plan.recipe(),
            "the paper's recipe sorts first"
        );
    }
}
