//! Two rows of finished ablations compared on the same test samples, wherever they were
//! logged: a row of one plan against a row of another (PonNet at 96² against PonNet at 64²,
//! with and without a warm-up) — the paired bootstrap the ablation table uses within one
//! log, over the trials chosen.

use std::collections::BTreeMap;
use std::collections::btree_map::Entry;
use std::fmt;
use std::path::PathBuf;
use std::str::FromStr;

use ponnet_data::{ParseError, Split, Splits};
use serde::Serialize;

use super::log::{BASELINE_ROW, PlanKey, TrialRecord, read_any, results_path};
use super::table::{mean_std, per_sample};
use super::{AblationError, data_key};
use crate::stats::{PairedTest, RESAMPLES, paired_bootstrap};

/// Which trials of which row of which results log: `LOG:ROW` (every trial) or
/// `LOG:ROW:T,T` (those trials), where `LOG` is an ablation folder or its `results.jsonl`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct RowSelection {
    /// The ablation folder or results file.
    pub log: PathBuf,
    /// The row's name (a preset, or `plane`).
    pub row: String,
    /// The trials to take, in any order; `None`: every trial the log has.
    pub trials: Option<Vec<usize>>,
}

impl FromStr for RowSelection {
    type Err = ParseError;

    /// `LOG:ROW` or `LOG:ROW:TRIALS` (comma-separated trial indices); a `LOG` with colons
    /// of its own is read from the right.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        const EXPECTED: &str = "LOG:ROW or LOG:ROW:TRIALS (an ablation folder or its results.jsonl, a row name, trial indices such as 0,1)";
        let trials = |t: &str| -> Option<Vec<usize>> {
            t.split(',').map(|i| i.trim().parse().ok()).collect()
        };
        let (log, row, trials) = match s.rsplitn(3, ':').collect::<Vec<_>>()[..] {
            [last, row, log] if trials(last).is_some() => (log.to_string(), row, trials(last)),
            [row, middle, log] => (format!("{log}:{middle}"), row, None),
            [row, log] => (log.to_string(), row, None),
            _ => return Err(ParseError::layout(s, EXPECTED)),
        };
        if log.is_empty() || row.is_empty() {
            return Err(ParseError::layout(s, EXPECTED));
        }
        Ok(Self {
            log: PathBuf::from(log),
            row: row.to_string(),
            trials,
        })
    }
}

impl RowSelection {
    /// The results file: `LOG` itself when it is a file, else `LOG/results.jsonl`.
    pub fn results_file(&self) -> PathBuf {
        if self.log.is_file() {
            self.log.clone()
        } else {
            results_path(&self.log)
        }
    }
}

impl fmt::Display for RowSelection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}", self.log.display(), self.row)?;
        if let Some(t) = &self.trials {
            let t: Vec<String> = t.iter().map(usize::to_string).collect();
            write!(f, ":{}", t.join(","))?;
        }
        Ok(())
    }
}

/// The trials a [`RowSelection`] named, read from its log.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SelectedRow {
    /// What was asked for.
    pub selection: RowSelection,
    /// The plan the trials ran under.
    pub plan: PlanKey,
    /// Their indices, ascending.
    pub trials: Vec<usize>,
    /// Their test accuracies, in that order.
    pub accuracies: Vec<f64>,
    /// Their mean.
    pub mean: f64,
}

/// `a − b` on the same test samples.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Comparison {
    /// The first row.
    pub a: SelectedRow,
    /// The second row.
    pub b: SelectedRow,
    /// Test samples both were scored on.
    pub test_samples: usize,
    /// `a − b`, per-sample accuracies averaged over each row's trials, paired bootstrap with
    /// [`RESAMPLES`] resamples, seed 0 (as in the ablation table).
    pub test: PairedTest,
}

/// Compares `a` with `b`. Errors name the log and the rule: a row or trial the log lacks,
/// trials of one row under two plans, logs of two datasets or test splits. Logs of one
/// dataset cut to two training sizes (two points of a learning curve, whose data keys differ
/// by the cut) compare when both hold the plane baseline with the same outcome on every test
/// sample, the rule `ponnet curve` holds its points to.
pub fn compare(a: &RowSelection, b: &RowSelection) -> Result<Comparison, AblationError> {
    let (ra, ta, plane_a) = select(a)?;
    let (rb, tb, plane_b) = select(b)?;
    let same_count = ta[0].correct.len() == tb[0].correct.len();
    // Both logs' plane baselines, with the same outcome on every test sample: the same test
    // split, as far as the logs can tell.
    let same_plane = plane_a.is_some() && plane_a == plane_b;
    let same_data = ra.plan.dataset == rb.plan.dataset
        || (ra.plan.train_samples != rb.plan.train_samples && same_plane);
    if !(same_count && same_data) {
        return Err(AblationError::Compare {
            log: b.results_file(),
            rule: format!(
                "its {} trials were scored on another dataset or test split than {a}'s ({} test samples of dataset {} vs {} of {}; two training cuts of one dataset compare when both logs hold the plane baseline with the same test outcomes)",
                b.row,
                tb[0].correct.len(),
                rb.plan.dataset,
                ta[0].correct.len(),
                ra.plan.dataset
            ),
        });
    }
    let n = ta[0].correct.len();
    let acc = |t: &[TrialRecord]| per_sample(&t.iter().collect::<Vec<_>>(), n);
    let test = paired_bootstrap(&acc(&ta), &acc(&tb), RESAMPLES, 0).ok_or_else(|| {
        AblationError::Compare {
            log: a.results_file(),
            rule: "no test samples to compare".into(),
        }
    })?;
    Ok(Comparison {
        a: ra,
        b: rb,
        test_samples: n,
        test,
    })
}

/// The per-sample test accuracy of the trials each selection names (averaged over them) in
/// the order of `splits`' test records, once each log is checked to be of `splits` (its
/// plan's data key made on them again, once per training cut).
pub fn per_sample_on(
    selections: &[RowSelection],
    splits: &Splits,
) -> Result<Vec<(SelectedRow, Vec<f64>)>, AblationError> {
    let mut keys: BTreeMap<Option<usize>, String> = BTreeMap::new();
    let mut rows = Vec::with_capacity(selections.len());
    let n = splits.records(Split::Test).len();
    for s in selections {
        let (row, trials, _) = select(s)?;
        let cut = row.plan.train_samples;
        check_cut(s, cut, splits)?;
        let key = match keys.entry(cut) {
            Entry::Occupied(known) => known.get().clone(),
            Entry::Vacant(new) => new.insert(data_key(splits, cut)?).clone(),
        };
        if key != row.plan.dataset || trials[0].correct.len() != n {
            return Err(AblationError::Compare {
                log: s.results_file(),
                rule: format!(
                    "its {} trials were scored on another dataset or test split than {} (data key {} vs {key}, {} test samples vs {n})",
                    s.row,
                    splits.root().display(),
                    row.plan.dataset,
                    trials[0].correct.len()
                ),
            });
        }
        let accuracy = per_sample(&trials.iter().collect::<Vec<_>>(), n);
        rows.push((row, accuracy));
    }
    Ok(rows)
}

/// A log trained on more samples than `splits`' train split holds is not of `splits`.
fn check_cut(s: &RowSelection, cut: Option<usize>, splits: &Splits) -> Result<(), AblationError> {
    let train = splits.records(Split::Train).len();
    match cut.filter(|c| *c > train) {
        Some(cut) => Err(AblationError::Compare {
            log: s.results_file(),
            rule: format!(
                "its {} trials trained on the first {cut} training samples; {} has {train}",
                s.row,
                splits.root().display()
            ),
        }),
        None => Ok(()),
    }
}

/// The trials `s` names, their records, and the per-sample outcomes of the log's plane
/// baseline when it holds one.
type Selected = (SelectedRow, Vec<TrialRecord>, Option<String>);

/// The trials `s` names, their records and the log's plane outcomes ([`Selected`]).
fn select(s: &RowSelection) -> Result<Selected, AblationError> {
    let path = s.results_file();
    let rule = |rule: String| AblationError::Compare {
        log: path.clone(),
        rule,
    };
    if !path.is_file() {
        return Err(rule(
            "no such results file (an ablation folder holds results.jsonl)".into(),
        ));
    }
    let records = read_any(&path)?;
    let plane = records
        .iter()
        .find(|r| r.row == BASELINE_ROW)
        .map(|r| r.correct.clone());
    let (mut of_row, others): (Vec<TrialRecord>, _) =
        records.into_iter().partition(|r| r.row == s.row);
    if of_row.is_empty() {
        return Err(rule(format!(
            "no trial of row '{}' (rows: {})",
            s.row,
            rows(&others)
        )));
    }
    if let Some(wanted) = &s.trials {
        if let Some(t) = wanted
            .iter()
            .find(|t| !of_row.iter().any(|r| r.trial == **t))
        {
            return Err(rule(format!("row '{}' has no trial {t}", s.row)));
        }
        of_row.retain(|r| wanted.contains(&r.trial));
    }
    of_row.sort_by_key(|r| r.trial);
    if let Some(other) = of_row.iter().find(|r| r.plan != of_row[0].plan) {
        return Err(rule(format!(
            "row '{}' trials {} and {} ran under different plans: choose trials",
            s.row, of_row[0].trial, other.trial
        )));
    }
    let accuracies: Vec<f64> = of_row.iter().map(|r| r.accuracy).collect();
    let row = SelectedRow {
        selection: s.clone(),
        plan: of_row[0].plan.clone(),
        trials: of_row.iter().map(|r| r.trial).collect(),
        mean: mean_std(&accuracies).0,
        accuracies,
    };
    Ok((row, of_row, plane))
}

/// The distinct row names of `records`, comma-separated.
fn rows(records: &[TrialRecord]) -> String {
    let mut names: Vec<&str> = records.iter().map(|r| r.row.as_str()).collect();
    names.sort_unstable();
    names.dedup();
    names.join(", ")
}

impl fmt::Display for SelectedRow {
    /// `LOG:ROW trials 0,1 (64², 3 epochs, 10000 train samples): 84.53 %`; the plane baseline
    /// as `LOG:plane (the rule): 83.10 %`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.selection.row == BASELINE_ROW {
            // A rule tuned on valid: the plan's training settings do not apply to it.
            let log = self.selection.log.display();
            return write!(
                f,
                "{log}:{BASELINE_ROW} (the rule): {:.2} %",
                100.0 * self.mean
            );
        }
        let trials: Vec<String> = self.trials.iter().map(usize::to_string).collect();
        write!(
            f,
            "{}:{} trials {} ({}",
            self.selection.log.display(),
            self.selection.row,
            trials.join(","),
            self.plan
        )?;
        write!(f, "): {:.2} %", 100.0 * self.mean)
    }
}

impl fmt::Display for Comparison {
    /// Both rows, then `a − b: +1.25 (-0.50, +3.00) points, p = 0.1612`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (delta, _) = self.test.markdown();
        writeln!(f, "a: {}", self.a)?;
        writeln!(f, "b: {}", self.b)?;
        write!(
            f,
            "a − b: {delta} points, {} (paired bootstrap over {} test samples, {RESAMPLES} resamples)",
            self.test.p_clause(),
            self.test_samples
        )
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;
    use crate::ablation::log::append_result;

    fn record(dataset: &str, size: usize, row: &str, trial: usize, correct: &str) -> TrialRecord {
        let plan = PlanKey {
            dataset: dataset.into(),
            scale: "small".into(),
            input_size: size,
            epochs: 3,
            train_samples: Some(1000),
            warmup_steps: 0,
            flip: false,
            lr_schedule: Default::default(),
        };
        TrialRecord::scored(plan, row, trial, correct)
    }

    /// Two ablation folders of one dataset at input 64 and 96, two PonNet trials each.
    fn logs() -> (tempfile::TempDir, PathBuf, PathBuf) {
        let root = tempfile::tempdir().unwrap();
        let write = |name: &str, size: usize, trials: [&str; 2]| {
            let dir = root.path().join(name);
            std::fs::create_dir_all(&dir).unwrap();
            for (t, c) in trials.iter().enumerate() {
                append_result(&results_path(&dir), &record("d", size, "ponnet", t, c)).unwrap();
            }
            dir
        };
        let s64 = write("s64", 64, ["1111111100", "1111111000"]);
        let s96 = write("s96", 96, ["1111100000", "1111110000"]);
        (root, s64, s96)
    }

    fn sel(log: &Path, row: &str, trials: Option<Vec<usize>>) -> RowSelection {
        RowSelection {
            log: log.to_path_buf(),
            row: row.into(),
            trials,
        }
    }

    #[test]
    fn selections_parse_from_the_right_and_print_back() {
        let s: RowSelection = "curve/n10000-s96:ponnet:0,1".parse().unwrap();
        assert_eq!(
            s,
            sel(Path::new("curve/n10000-s96"), "ponnet", Some(vec![0, 1]))
        );
        assert_eq!(s.to_string(), "curve/n10000-s96:ponnet:0,1");
        let s: RowSelection = "runs/a.jsonl:type2-depth".parse().unwrap();
        assert_eq!(s, sel(Path::new("runs/a.jsonl"), "type2-depth", None));
        let s: RowSelection = "c:/x:plane".parse().unwrap();
        assert_eq!(s, sel(Path::new("c:/x"), "plane", None));
        for bad in ["ponnet", ":ponnet", "curve:", ""] {
            assert!(bad.parse::<RowSelection>().is_err(), "{bad}");
        }
    }

    #[test]
    fn rows_of_two_logs_are_compared_sample_by_sample() {
        let (_root, s64, s96) = logs();
        let c = compare(&sel(&s96, "ponnet", None), &sel(&s64, "ponnet", None)).unwrap();
        assert_eq!(c.test_samples, 10);
        assert_eq!((c.a.plan.input_size, c.b.plan.input_size), (96, 64));
        assert_eq!(c.a.trials, [0, 1]);
        // 96²: 0.5 and 0.6; 64²: 0.8 and 0.7 → −0.2.
        assert!((c.a.mean - 0.55).abs() < 1e-12 && (c.b.mean - 0.75).abs() < 1e-12);
        assert!((c.test.difference + 0.2).abs() < 1e-12);
        assert!(c.test.ci_high <= 0.0, "{:?}", c.test);
        // One trial each: the same seed.
        let one = compare(
            &sel(&s96, "ponnet", Some(vec![1])),
            &sel(&s64, "ponnet", Some(vec![1])),
        );
        let one = one.unwrap();
        assert!((one.test.difference + 0.1).abs() < 1e-12);
        let text = one.to_string();
        assert!(
            text.contains("96², 3 epochs, 1000 training samples): 60.00 %"),
            "{text}"
        );
        assert!(text.contains("a − b: -10.00"), "{text}");
    }

    #[test]
    fn missing_rows_trials_and_other_test_sets_are_errors_naming_the_log() {
        let (root, s64, s96) = logs();
        let err = compare(&sel(&s96, "type2-depth", None), &sel(&s64, "ponnet", None));
        let err = err.unwrap_err().to_string();
        assert!(
            err.contains("s96") && err.contains("no trial of row 'type2-depth' (rows: ponnet)"),
            "{err}"
        );
        let err = compare(
            &sel(&s96, "ponnet", Some(vec![2])),
            &sel(&s64, "ponnet", None),
        );
        assert!(err.unwrap_err().to_string().contains("has no trial 2"));
        let gone = root.path().join("gone");
        let err = compare(&sel(&gone, "ponnet", None), &sel(&s64, "ponnet", None));
        let err = err.unwrap_err().to_string();
        assert!(
            err.contains("gone/results.jsonl: no such results file"),
            "{err}"
        );
        let other = root.path().join("other.jsonl");
        append_result(&other, &record("e", 64, "ponnet", 0, "1111111111")).unwrap();
        let err = compare(&sel(&s64, "ponnet", None), &sel(&other, "ponnet", None));
        let err = err.unwrap_err().to_string();
        assert!(
            err.contains("other.jsonl") && err.contains("another dataset"),
            "{err}"
        );
        // One row under two plans in one (concatenated) file.
        let mixed = root.path().join("mixed.jsonl");
        append_result(&mixed, &record("d", 64, "ponnet", 0, "1111111111")).unwrap();
        append_result(&mixed, &record("d", 96, "ponnet", 1, "1111111111")).unwrap();
        let err = compare(&sel(&mixed, "ponnet", None), &sel(&s64, "ponnet", None));
        assert!(err.unwrap_err().to_string().contains("different plans"));
        assert!(
            compare(
                &sel(&mixed, "ponnet", Some(vec![1])),
                &sel(&s64, "ponnet", None)
            )
            .is_ok()
        );
    }

    #[test]
    fn two_training_cuts_of_one_dataset_compare_only_on_the_same_plane_outcomes() {
        let root = tempfile::tempdir().unwrap();
        let write = |name: &str, key: &str, cut: usize, plane: Option<&str>| {
            let path = root.path().join(name);
            let mut r = record(key, 64, "ponnet", 0, "1111100000");
            r.plan.train_samples = Some(cut);
            append_result(&path, &r).unwrap();
            if let Some(plane) = plane {
                let b = TrialRecord::scored(r.plan.clone(), BASELINE_ROW, 0, plane);
                append_result(&path, &b).unwrap();
            }
            sel(&path, "ponnet", None)
        };
        let small = write("n1000.jsonl", "k1", 1000, Some("1010101010"));
        let big = write("n3000.jsonl", "k3", 3000, Some("1010101010"));
        let c = compare(&big, &small).unwrap();
        assert_eq!(c.test_samples, 10);
        let plane = compare(&big, &sel(&big.log, BASELINE_ROW, None)).unwrap();
        let text = plane.to_string();
        assert!(
            text.contains("n3000.jsonl:plane (the rule): 50.00 %"),
            "{text}"
        );
        assert_eq!(c.b.plan.train_samples, Some(1000));
        let other_split = write("other.jsonl", "k4", 3000, Some("0101010101"));
        let no_plane = write("bare.jsonl", "k5", 3000, None);
        let same_cut = write("same.jsonl", "k6", 1000, Some("1010101010"));
        for b in [other_split, no_plane, same_cut] {
            let err = compare(&small, &b).unwrap_err().to_string();
            assert!(
                err.contains(b.log.file_name().unwrap().to_str().unwrap())
                    && err.contains("another dataset or test split")
                    && err.contains("same test outcomes"),
                "{err}"
            );
        }
    }

    #[test]
    fn per_sample_accuracy_is_read_only_for_the_data_the_log_was_scored_on() {
        let root = tempfile::tempdir().unwrap();
        let data = |name: &str, seed: u64| {
            let dir = root.path().join(name);
            let cfg = ponnet_sim::SimConfig {
                width: 96,
                height: 72,
                ..Default::default()
            };
            ponnet_sim::generate(
                &dir,
                12,
                seed,
                (0, 1),
                &cfg,
                ponnet_sim::WriteMode::New,
                |_| {},
            )
            .unwrap();
            Splits::open(&dir, crate::SPLIT_SEED).unwrap()
        };
        let (ours, other) = (data("ours", 9), data("other", 8));
        let n = ours.records(Split::Test).len();
        assert!(n >= 1);
        // Trials on the first 8 training samples.
        let key = data_key(&ours, Some(8)).unwrap();
        let log = root.path().join("log.jsonl");
        for (trial, correct) in [(0, "1".repeat(n)), (1, format!("0{}", "1".repeat(n - 1)))] {
            let mut r = record(&key, 64, "ponnet", trial, &correct);
            r.plan.train_samples = Some(8);
            append_result(&log, &r).unwrap();
        }
        let both = [
            sel(&log, "ponnet", None),
            sel(&log, "ponnet", Some(vec![1])),
        ];
        let mut rows = per_sample_on(&both, &ours).unwrap();
        assert_eq!(rows.len(), 2);
        let (one, acc1) = rows.pop().unwrap();
        assert_eq!((one.trials, acc1[0]), (vec![1], 0.0));
        let (row, acc) = rows.pop().unwrap();
        assert_eq!(row.trials, [0, 1]);
        assert_eq!(acc.len(), n);
        assert_eq!(acc[0], 0.5);
        assert!(acc[1..].iter().all(|a| *a == 1.0));
        let mut more = record(&key, 64, "ponnet", 0, &"1".repeat(n));
        more.plan.train_samples = Some(11);
        let big = root.path().join("big.jsonl");
        append_result(&big, &more).unwrap();
        let err = per_sample_on(&[sel(&big, "ponnet", None)], &ours).unwrap_err();
        assert!(
            err.to_string().contains("first 11 training samples"),
            "{err}"
        );
        let err = per_sample_on(&[sel(&log, "ponnet", None)], &other).unwrap_err();
        let err = err.to_string();
        assert!(
            err.contains("log.jsonl") && err.contains("another dataset") && err.contains("other"),
            "{err}"
        );
    }
}
