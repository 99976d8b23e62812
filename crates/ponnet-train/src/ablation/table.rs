//! The ablation table from the trial records: mean ± std per row, paired bootstrap against
//! PonNet, the majority rate, per-collision-type detection, per-type heads and per-branch
//! confusion matrices.

use std::collections::BTreeMap;

use ponnet_data::{CollisionType, SampleRecord};
use serde::Serialize;

use super::log::{BASELINE_ROW, TrialRecord};
use crate::metrics::Confusion;
use crate::stats::{PairedTest, RESAMPLES, paired_bootstrap};

/// The row every other is compared with.
pub const REFERENCE_ROW: &str = "ponnet";

/// One row of the table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AblationRow {
    /// A preset's name, or `plane` for the baseline.
    pub row: String,
    /// Test accuracy of each finished trial, by trial index.
    pub accuracies: Vec<f64>,
    /// Their mean.
    pub mean: f64,
    /// Their sample standard deviation (`None` below two trials).
    pub std: Option<f64>,
    /// This row minus PonNet, paired over test samples (`None` for PonNet itself or
    /// without a PonNet row).
    pub vs_ponnet: Option<PairedTest>,
    /// Share of the test samples with each collision type that the row called DC
    /// (averaged over trials); types the dataset does not label are absent.
    pub detection: BTreeMap<CollisionType, f64>,
    /// Share of the NDC test samples called NDC.
    pub ndc_accuracy: f64,
    /// Accuracy of each per-type head, mean over trials (rows with per-type heads).
    pub type_heads: BTreeMap<CollisionType, f64>,
    /// Output, RGB-branch and depth-branch confusion matrices summed over trials.
    pub perception: Confusion,
    /// RGB branch (rows with one).
    pub rgb: Option<Confusion>,
    /// Depth branch (rows with one).
    pub depth: Option<Confusion>,
    /// Trials whose output called every test sample one class (a collapsed run: their
    /// figures stay in the row, as the protocol drops no seed after the fact).
    pub constant_trials: Vec<usize>,
}

/// The table; also written as `OUT/table.md` and `OUT/table.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AblationTable {
    /// Test samples (the same for every row).
    pub test_samples: usize,
    /// Accuracy of always answering the test set's majority class.
    pub majority_rate: f64,
    /// Baseline first, then the model rows in the plan's order.
    pub rows: Vec<AblationRow>,
    /// (row, trial) of the plan not finished yet.
    pub pending: Vec<(String, usize)>,
}

/// Mean and sample standard deviation.
pub fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len().max(1) as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    (m, var.sqrt())
}

/// Per test sample, the share of `trials` that got it right.
pub(crate) fn per_sample(trials: &[&TrialRecord], n: usize) -> Vec<f64> {
    let mut acc = vec![0.0; n];
    for t in trials {
        for (a, c) in acc.iter_mut().zip(t.correct.bytes()) {
            *a += (c == b'1') as u8 as f64 / trials.len() as f64;
        }
    }
    acc
}

fn summed(cs: impl Iterator<Item = Confusion>) -> Confusion {
    cs.fold(Confusion::default(), |mut a, c| {
        a.merge(&c);
        a
    })
}

impl AblationTable {
    /// The table of `records` for the rows `order` (the baseline first when present),
    /// on the test split `test` (in the order the records' `correct` strings follow).
    pub fn build(
        records: &BTreeMap<(String, usize), TrialRecord>,
        order: &[String],
        test: &[(usize, SampleRecord)],
        pending: Vec<(String, usize)>,
    ) -> Self {
        let n = test.len();
        let trials_of = |row: &str| -> Vec<&TrialRecord> {
            records.values().filter(|r| r.row == row).collect()
        };
        let reference = per_sample(&trials_of(REFERENCE_ROW), n);
        let has_reference = !trials_of(REFERENCE_ROW).is_empty();
        let mut rows = Vec::new();
        for name in std::iter::once(BASELINE_ROW).chain(order.iter().map(String::as_str)) {
            let trials = trials_of(name);
            if trials.is_empty() || rows.iter().any(|r: &AblationRow| r.row == name) {
                continue;
            }
            let accuracies: Vec<f64> = trials.iter().map(|t| t.accuracy).collect();
            let (mean, std) = mean_std(&accuracies);
            let acc = per_sample(&trials, n);
            let share = |pick: &dyn Fn(&SampleRecord) -> bool| {
                let picked: Vec<f64> = test
                    .iter()
                    .zip(&acc)
                    .filter(|((_, r), _)| pick(r))
                    .map(|(_, a)| *a)
                    .collect();
                (!picked.is_empty()).then(|| picked.iter().sum::<f64>() / picked.len() as f64)
            };
            let detection = CollisionType::ALL
                .into_iter()
                .filter_map(|t| share(&|r| r.labels.get(t) == Some(1)).map(|v| (t, v)))
                .collect();
            let type_heads = CollisionType::ALL
                .into_iter()
                .filter_map(|t| {
                    let v: Vec<f64> = trials
                        .iter()
                        .filter_map(|r| r.types.get(&t))
                        .map(Confusion::accuracy)
                        .collect();
                    (!v.is_empty()).then(|| (t, mean_std(&v).0))
                })
                .collect();
            let optional = |get: &dyn Fn(&TrialRecord) -> Option<Confusion>| {
                let cs: Vec<Confusion> = trials.iter().filter_map(|t| get(t)).collect();
                (!cs.is_empty()).then(|| summed(cs.into_iter()))
            };
            rows.push(AblationRow {
                row: name.to_string(),
                vs_ponnet: (has_reference && name != REFERENCE_ROW)
                    .then(|| paired_bootstrap(&acc, &reference, RESAMPLES, 0))
                    .flatten(),
                std: (accuracies.len() > 1).then_some(std),
                accuracies,
                mean,
                detection,
                ndc_accuracy: share(&|r| r.labels.any == 0).unwrap_or(f64::NAN),
                type_heads,
                perception: summed(trials.iter().map(|t| t.perception)),
                rgb: optional(&|t| t.rgb),
                depth: optional(&|t| t.depth),
                constant_trials: trials
                    .iter()
                    .filter(|t| name != BASELINE_ROW && t.perception.one_class().is_some())
                    .map(|t| t.trial)
                    .collect(),
            });
        }
        let dc = test.iter().filter(|(_, r)| r.labels.any == 1).count();
        AblationTable {
            test_samples: n,
            majority_rate: dc.max(n - dc) as f64 / n.max(1) as f64,
            rows,
            pending,
        }
    }

    /// The table in Markdown (accuracies and differences in percentage points).
    pub fn markdown(&self) -> String {
        let pct = |v: f64| format!("{:.2}", 100.0 * v);
        let label = |row: &str| match row {
            BASELINE_ROW => "Plane detect.".to_string(),
            "ponnet" => "PonNet".to_string(),
            "ponnet-types" => "PonNet, per-type heads".to_string(),
            "ponnet-privileged" => "PonNet + privileged heads".to_string(),
            "ponnet-att-supervised" => "PonNet, attention supervised by masks".to_string(),
            r => r.to_string(),
        };
        let mut md = format!(
            "Test split: {} samples; majority rate {} %. Δ: row − PonNet in points, 95 % interval \
             and two-sided p from a paired bootstrap over test samples ({RESAMPLES} resamples of \
             each sample's accuracy averaged over the row's trials); it measures test-set \
             sampling, the ± the spread over training seeds.\n\n\
             | method | trials | test accuracy % | Δ vs PonNet (95 % CI) | p |\n|---|---:|---:|---:|---:|\n",
            self.test_samples,
            pct(self.majority_rate)
        );
        for r in &self.rows {
            let acc = match r.std {
                Some(sd) => format!("{} ± {}", pct(r.mean), pct(sd)),
                None => pct(r.mean),
            };
            let (delta, p) = r
                .vs_ponnet
                .map_or(("–".into(), "–".into()), |t| t.markdown());
            md += &format!(
                "| {} | {} | {acc} | {delta} | {p} |\n",
                label(&r.row),
                r.accuracies.len()
            );
        }
        let constant: Vec<String> = self
            .rows
            .iter()
            .flat_map(|r| {
                r.constant_trials
                    .iter()
                    .map(move |t| format!("{} #{t}", r.row))
            })
            .collect();
        if !constant.is_empty() {
            md += &format!(
                "\nCollapsed trials, kept in their rows (every test sample called one class: \
                 an output that ignores the input): {}.\n",
                constant.join(", ")
            );
        }
        md += "\n## Per collision type\n\nShare of the test samples with each collision called DC \
               (recall per type; mean over trials), and of the NDC samples called NDC.\n\n\
               | method | AO | TO | OO | OD | NDC |\n|---|---:|---:|---:|---:|---:|\n";
        // One cell per collision type, in AO, TO, OO, OD order.
        let cells = |m: &BTreeMap<CollisionType, f64>| -> String {
            CollisionType::ALL
                .iter()
                .map(|t| m.get(t).map_or("–".into(), |v| pct(*v)))
                .collect::<Vec<_>>()
                .join(" | ")
        };
        for r in &self.rows {
            md += &format!(
                "| {} | {} | {} |\n",
                label(&r.row),
                cells(&r.detection),
                pct(r.ndc_accuracy)
            );
        }
        if self.rows.iter().any(|r| !r.type_heads.is_empty()) {
            md += "\n## Per-type heads\n\nAccuracy of each head on its own label (mean over trials).\n\n\
                   | method | AO | TO | OO | OD |\n|---|---:|---:|---:|---:|\n";
            for r in self.rows.iter().filter(|r| !r.type_heads.is_empty()) {
                md += &format!("| {} | {} |\n", label(&r.row), cells(&r.type_heads));
            }
        }
        md += "\n## Confusion matrices\n\nTest, summed over trials, `[[NDC→NDC, NDC→DC], [DC→NDC, DC→DC]]`.\n\n\
               | method | output | RGB branch | depth branch |\n|---|---|---|---|\n";
        let m = |c: &Confusion| format!("{:?}", c.m);
        for r in &self.rows {
            md += &format!(
                "| {} | {} | {} | {} |\n",
                label(&r.row),
                m(&r.perception),
                r.rgb.as_ref().map_or("–".into(), m),
                r.depth.as_ref().map_or("–".into(), m)
            );
        }
        if !self.pending.is_empty() {
            let list: Vec<String> = self
                .pending
                .iter()
                .map(|(r, t)| format!("{r} #{t}"))
                .collect();
            md += &format!(
                "\nNot finished yet (rerun with `--resume`): {}.\n",
                list.join(", ")
            );
        }
        md
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ablation::log::PlanKey;

    /// A test split of `labels.len()` samples (only the labels matter to the table).
    fn split(labels: &[u8]) -> Vec<(usize, SampleRecord)> {
        labels
            .iter()
            .enumerate()
            .map(|(i, &l)| {
                let json = serde_json::json!({
                    "id": format!("s{i}"), "rgb": "r.png", "depth": "d.png",
                    "depth_encoding": "png16",
                    "intrinsics": {"fx": 1.0, "fy": 1.0, "cx": 0.0, "cy": 0.0},
                    "camera_height": 1.0, "target": {"w": 0.1, "h": 0.1, "l": 0.1},
                    "roi": {"x": 0, "y": 0, "w": 1, "h": 1}, "labels": {"any": l},
                });
                (i, serde_json::from_value(json).unwrap())
            })
            .collect()
    }

    fn trial(row: &str, trial: usize, labels: &[u8], called: &[u8]) -> TrialRecord {
        let mut perception = Confusion::default();
        for (&t, &c) in labels.iter().zip(called) {
            perception.add(t as usize, c as usize);
        }
        let plan = PlanKey {
            dataset: "0".into(),
            scale: "small".into(),
            input_size: 32,
            epochs: 1,
            train_samples: None,
            warmup_steps: 0,
            flip: false,
            lr_schedule: Default::default(),
        };
        let correct: String = labels
            .iter()
            .zip(called)
            .map(|(t, c)| if t == c { '1' } else { '0' })
            .collect();
        TrialRecord {
            perception,
            ..TrialRecord::scored(plan, row, trial, &correct)
        }
    }

    #[test]
    fn a_trial_that_calls_every_test_sample_one_class_is_named_under_the_table() {
        let labels = [0, 1, 1, 0, 1, 1];
        let records: BTreeMap<(String, usize), TrialRecord> = [
            trial(BASELINE_ROW, 0, &labels, &[1, 1, 1, 1, 1, 1]),
            trial("ponnet", 0, &labels, &[0, 1, 1, 0, 0, 1]),
            trial("ponnet", 1, &labels, &[1, 1, 1, 1, 1, 1]),
            trial("type2-rgb", 0, &labels, &[0, 0, 0, 0, 0, 0]),
        ]
        .into_iter()
        .map(|r| ((r.row.clone(), r.trial), r))
        .collect();
        let order = ["type2-rgb".to_string(), "ponnet".to_string()];
        let table = AblationTable::build(&records, &order, &split(&labels), vec![]);
        let constant: Vec<(&str, &[usize])> = table
            .rows
            .iter()
            .map(|r| (r.row.as_str(), r.constant_trials.as_slice()))
            .collect();
        // The plane rule is a rule, not a trained run: never called collapsed.
        assert_eq!(
            constant,
            [
                ("plane", &[][..]),
                ("type2-rgb", &[0][..]),
                ("ponnet", &[1][..])
            ]
        );
        let md = table.markdown();
        assert!(
            md.contains("Collapsed trials") && md.contains("type2-rgb #0, ponnet #1"),
            "{md}"
        );
    }
}
