//! A learning curve: several ablations of one dataset that differ in `--train-samples`,
//! read from their `results.jsonl` and summarised per line (a row trained by one
//! [`Recipe`]) and training-set size — the mean test accuracy, its 95 % interval, the
//! paired difference to the plane baseline (the same test samples) and the CPU time of a
//! trial — as Markdown and as a plot.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use ponnet_model::Preset;
use serde::{Deserialize, Serialize};

use super::AblationError;
use super::log::{BASELINE_ROW, Recipe, TrialRecord, read_any, results_path};
use super::table::{mean_std, per_sample};
use crate::plots::{Series, xy_plot};
use crate::stats::{PairedTest, RESAMPLES, bootstrap_interval, paired_bootstrap};

/// (x, y) points of one plotted line.
type Points = Vec<(f64, f64)>;
/// (recipe, training samples) → the trials of that ablation.
type BySize = BTreeMap<(Recipe, usize), Vec<TrialRecord>>;

/// One row of one recipe at one training-set size.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CurvePoint {
    /// A preset's name.
    pub row: String,
    /// How its runs were trained (input size, epochs, schedule, ...).
    pub recipe: Recipe,
    /// Training samples of its runs.
    pub train_samples: usize,
    /// Test accuracy of each trial.
    pub accuracies: Vec<f64>,
    /// Their mean.
    pub mean: f64,
    /// 95 % bootstrap interval of the mean over the test samples.
    pub interval: (f64, f64),
    /// The row minus the plane baseline, paired over the test samples.
    pub vs_plane: Option<PairedTest>,
    /// Mean wall time of a trial (training and evaluation), seconds.
    pub seconds: f64,
}

/// The curve of every row found, with the plane baseline they are compared with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LearningCurve {
    /// Test samples (the same in every ablation).
    pub test_samples: usize,
    /// Test accuracy of the plane baseline.
    pub plane: f64,
    /// By row, then recipe, then training samples.
    pub points: Vec<CurvePoint>,
}

impl LearningCurve {
    /// The curve of the ablations in `dirs`, each cut to its own `--train-samples`; the
    /// ablations of one recipe make one line per row. Errors name the folder and the rule:
    /// a folder without a cut, two of one recipe and size, ablations whose plane baselines
    /// disagree (so not the same test split).
    pub fn read(dirs: &[PathBuf]) -> Result<Self, AblationError> {
        let mut by_size = BySize::new();
        let mut plane: Option<(PathBuf, TrialRecord)> = None;
        for dir in dirs {
            let records = read_any(&results_path(dir))?;
            let Some(first) = records.iter().find(|r| r.row != BASELINE_ROW) else {
                continue;
            };
            let recipe = first.plan.recipe();
            let Some(size) = first.plan.train_samples else {
                return Err(AblationError::Curve {
                    dir: dir.clone(),
                    rule: "an ablation without --train-samples is not a learning curve's point"
                        .into(),
                });
            };
            let other = records
                .iter()
                .find(|r| r.row != BASELINE_ROW && r.plan.recipe() != recipe)
                .or_else(|| records.iter().find(|r| r.plan.train_samples != Some(size)));
            if let Some(r) = other {
                return Err(AblationError::Curve {
                    dir: dir.clone(),
                    rule: format!(
                        "its trials ran under two plans ({} and {}): one folder is one point",
                        first.plan, r.plan
                    ),
                });
            }
            if by_size.contains_key(&(recipe.clone(), size)) {
                return Err(AblationError::Curve {
                    dir: dir.clone(),
                    rule: format!("a second ablation at {size} training samples ({recipe})"),
                });
            }
            let (base, rows): (Vec<_>, Vec<_>) =
                records.into_iter().partition(|r| r.row == BASELINE_ROW);
            for b in base {
                match &plane {
                    Some((first, p)) if p.correct != b.correct => {
                        return Err(AblationError::Curve {
                            dir: dir.clone(),
                            rule: format!(
                                "its plane baseline differs from that of {}: not the same test split",
                                first.display()
                            ),
                        });
                    }
                    Some(_) => {}
                    None => plane = Some((dir.clone(), b)),
                }
            }
            by_size.insert((recipe, size), rows);
        }
        let Some((_, plane)) = plane else {
            return Err(AblationError::EmptyCurve);
        };
        Ok(Self::build(&plane, &by_size))
    }

    /// The points of `by_size`'s records against `plane`.
    fn build(plane: &TrialRecord, by_size: &BySize) -> Self {
        let reference = per_sample(&[plane], plane.correct.len());
        let mut points = Vec::new();
        for ((recipe, size), records) in by_size {
            let mut rows: Vec<&str> = records.iter().map(|r| r.row.as_str()).collect();
            rows.dedup();
            for row in rows {
                let trials: Vec<&TrialRecord> = records.iter().filter(|r| r.row == row).collect();
                let acc = per_sample(&trials, reference.len());
                let accuracies: Vec<f64> = trials.iter().map(|t| t.accuracy).collect();
                points.push(CurvePoint {
                    row: row.to_string(),
                    recipe: recipe.clone(),
                    train_samples: *size,
                    mean: mean_std(&accuracies).0,
                    interval: bootstrap_interval(&acc, RESAMPLES, 0).unwrap_or((0.0, 1.0)),
                    vs_plane: paired_bootstrap(&acc, &reference, RESAMPLES, 0),
                    seconds: mean_std(&trials.iter().map(|t| t.seconds).collect::<Vec<_>>()).0,
                    accuracies,
                });
            }
        }
        points.sort_by(|a, b| {
            (&a.row, &a.recipe, a.train_samples).cmp(&(&b.row, &b.recipe, b.train_samples))
        });
        Self {
            test_samples: reference.len(),
            plane: plane.accuracy,
            points,
        }
    }

    /// Only the points of `rows` (the plane baseline stays the reference); an error when
    /// none of them is on the curve.
    pub fn keep_rows(&mut self, rows: &[Preset]) -> Result<(), AblationError> {
        self.points
            .retain(|p| rows.iter().any(|r| r.name() == p.row));
        if self.points.is_empty() {
            let names: Vec<&str> = rows.iter().map(|r| r.name()).collect();
            return Err(AblationError::NoRowsOnCurve {
                rows: names.join(", "),
            });
        }
        Ok(())
    }

    /// The curve's lines, (row, recipe), in the order of [`points`](Self::points).
    pub fn lines(&self) -> Vec<(&str, &Recipe)> {
        let mut lines: Vec<(&str, &Recipe)> = self
            .points
            .iter()
            .map(|p| (p.row.as_str(), &p.recipe))
            .collect();
        lines.dedup();
        lines
    }

    /// The recipe every point shares, when the curve has one only.
    pub fn one_recipe(&self) -> Option<&Recipe> {
        let first = &self.points.first()?.recipe;
        self.points
            .iter()
            .all(|p| &p.recipe == first)
            .then_some(first)
    }

    /// A line's name in tables and legends: the row, and its recipe where the curve has
    /// more than one (else the table's header states it).
    pub fn line_name(&self, row: &str, recipe: &Recipe) -> String {
        if self.one_recipe().is_some() {
            row.to_string()
        } else {
            format!("{row} ({recipe})")
        }
    }

    /// The points of `row` trained by `recipe`, by training samples.
    fn of_line(&self, row: &str, recipe: &Recipe) -> Vec<&CurvePoint> {
        self.points
            .iter()
            .filter(|p| p.row == row && &p.recipe == recipe)
            .collect()
    }

    /// Where `row` trained by `recipe` passes the plane baseline: the smallest size with a
    /// higher mean, and the smallest whose paired 95 % interval lies above 0 (a resolved
    /// lead).
    pub fn crossing(&self, row: &str, recipe: &Recipe) -> Crossing<'_> {
        let of_row = self.of_line(row, recipe);
        let ahead = |p: &&CurvePoint| p.vs_plane.is_some_and(|t| t.difference > 0.0);
        let resolved = |p: &&CurvePoint| p.vs_plane.is_some_and(|t| t.ci_low > 0.0);
        Crossing {
            largest: of_row.iter().map(|p| p.train_samples).max(),
            ahead: of_row.iter().copied().find(ahead),
            resolved: of_row.iter().copied().find(resolved),
        }
    }

    /// The curve as a Markdown table (accuracies and differences in percentage points).
    pub fn markdown(&self) -> String {
        let pct = |v: f64| format!("{:.2}", 100.0 * v);
        let mut s = format!(
            "Test split: {} samples; plane baseline {} %. Interval: 95 % bootstrap over test samples; Δ: row − plane, paired.",
            self.test_samples,
            pct(self.plane)
        );
        if let Some(recipe) = self.one_recipe() {
            s += &format!(" Recipe: {recipe}.");
        }
        s += "\n\n";
        s += "| row | training samples | trials | test accuracy % (95 % CI) | Δ vs plane (95 % CI) | p | minutes per trial |\n";
        s += "|---|---:|---:|---:|---:|---:|---:|\n";
        for p in &self.points {
            let vs = p
                .vs_plane
                .map_or(("–".into(), "–".into()), |t| t.markdown());
            s += &format!(
                "| {} | {} | {} | {} ({}–{}) | {} | {} | {:.1} |\n",
                self.line_name(&p.row, &p.recipe),
                p.train_samples,
                p.accuracies.len(),
                pct(p.mean),
                pct(p.interval.0),
                pct(p.interval.1),
                vs.0,
                vs.1,
                p.seconds / 60.0
            );
        }
        s += "\n";
        for (row, recipe) in self.lines() {
            let name = self.line_name(row, recipe);
            s += &format!("- {name}: {}.\n", self.crossing(row, recipe).describe());
        }
        s
    }

    /// Test accuracy against log10(training samples), one line per row and recipe with its
    /// intervals, and the plane baseline as a flat line; a PNG at `path`.
    pub fn plot(&self, path: &Path, title: &str) -> Result<(), crate::plots::PlotError> {
        let names = self.lines();
        // Lines side by side at each size (a small dodge), so that their intervals show.
        let dodge = |k: usize| 0.015 * (k as f64 - (names.len() as f64 - 1.0) / 2.0);
        let lines: Vec<(String, Points, Points)> = names
            .iter()
            .enumerate()
            .map(|(k, &(row, recipe))| {
                let of = self.of_line(row, recipe);
                let xy = of
                    .iter()
                    .map(|p| ((p.train_samples as f64).log10() + dodge(k), p.mean))
                    .collect();
                let iv = of.iter().map(|p| p.interval).collect();
                (self.line_name(row, recipe), xy, iv)
            })
            .collect();
        // Axes on round values: x in halves of a decade, y in steps of 0.05 (ticks at 0.01).
        let xs = self.points.iter().map(|p| (p.train_samples as f64).log10());
        let (x0, x1) = xs.fold((f64::MAX, f64::MIN), |(a, b), x| (a.min(x), b.max(x)));
        let (x0, x1) = (
            ((x0 - 0.1) * 2.0).floor() / 2.0,
            ((x1 + 0.1) * 2.0).ceil() / 2.0,
        );
        let plane = [(x0, self.plane), (x1, self.plane)];
        let mut series: Vec<Series<'_>> = lines
            .iter()
            .map(|(name, xy, iv)| Series {
                name,
                points: xy,
                dots: xy.len() == 1,
                intervals: Some(iv),
            })
            .collect();
        series.push(Series {
            name: "plane baseline",
            points: &plane,
            dots: false,
            intervals: None,
        });
        let low = self
            .points
            .iter()
            .map(|p| p.interval.0)
            .fold(self.plane, f64::min);
        let high = self
            .points
            .iter()
            .map(|p| p.interval.1)
            .fold(self.plane, f64::max);
        let y0 = ((low - 0.01) * 20.0).floor() / 20.0;
        let y = (
            y0.max(0.0),
            (y0 + ((high + 0.01 - y0) * 20.0).ceil() / 20.0).min(1.0),
        );
        xy_plot(
            path,
            title,
            ("log10 training samples", "test accuracy"),
            &series,
            ((x0, x1), y),
        )
    }
}

/// Where a row of a [`LearningCurve`] passes the plane baseline ([`LearningCurve::crossing`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crossing<'a> {
    /// The largest training-set size measured for the row (`None`: the row is absent).
    pub largest: Option<usize>,
    /// The smallest size whose mean is above the plane baseline.
    pub ahead: Option<&'a CurvePoint>,
    /// The smallest size whose paired interval lies above 0.
    pub resolved: Option<&'a CurvePoint>,
}

impl Crossing<'_> {
    /// One sentence: where the row first leads, whether any size resolves the lead.
    pub fn describe(&self) -> String {
        let at = |p: &CurvePoint| {
            let (d, p_value) = p.vs_plane.map_or(("–".into(), "p = –".into()), |t| {
                (t.markdown().0, t.p_clause())
            });
            format!(
                "{} training samples ({d} points, {p_value})",
                p.train_samples
            )
        };
        let Some(largest) = self.largest else {
            return "the row is not on the curve".into();
        };
        match (self.ahead, self.resolved) {
            (_, Some(r)) => format!(
                "ahead of the plane rule with a resolved lead from {}",
                at(r)
            ),
            (Some(a), None) => format!(
                "first ahead of the plane rule at {}, but no size up to {largest} resolves the lead (its interval includes 0)",
                at(a)
            ),
            (None, None) => format!("not ahead of the plane rule at any size up to {largest}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ablation::log::{PlanKey, append_result};
    use crate::schedule::LrSchedule;

    fn record(row: &str, trial: usize, train_samples: Option<usize>, correct: &str) -> TrialRecord {
        recorded(row, trial, train_samples, LrSchedule::Constant, correct)
    }

    fn recorded(
        row: &str,
        trial: usize,
        train_samples: Option<usize>,
        lr_schedule: LrSchedule,
        correct: &str,
    ) -> TrialRecord {
        let plan = PlanKey {
            dataset: format!("{train_samples:?}"),
            scale: "small".into(),
            input_size: 64,
            epochs: 3,
            train_samples,
            warmup_steps: 0,
            flip: false,
            lr_schedule,
        };
        TrialRecord {
            seconds: 60.0 * (trial + 1) as f64,
            ..TrialRecord::scored(plan, row, trial, correct)
        }
    }

    /// Ablation folders at two sizes sharing one plane baseline.
    fn folders(plane_b: &str) -> (tempfile::TempDir, Vec<PathBuf>) {
        let root = tempfile::tempdir().unwrap();
        let plane = "1100110011";
        let runs = [
            (1000, plane, ["1000110011", "1100100011"]),
            (3000, plane_b, ["1110111011", "1111110111"]),
        ];
        let mut dirs = Vec::new();
        for (n, plane, trials) in runs {
            let dir = root.path().join(format!("n{n}"));
            std::fs::create_dir_all(&dir).unwrap();
            let path = results_path(&dir);
            append_result(&path, &record(BASELINE_ROW, 0, Some(n), plane)).unwrap();
            for (t, c) in trials.iter().enumerate() {
                append_result(&path, &record("ponnet", t, Some(n), c)).unwrap();
            }
            dirs.push(dir);
        }
        (root, dirs)
    }

    #[test]
    fn points_per_size_against_the_shared_plane_baseline() {
        let (_root, dirs) = folders("1100110011");
        let curve = LearningCurve::read(&dirs).unwrap();
        assert_eq!(curve.test_samples, 10);
        assert!((curve.plane - 0.6).abs() < 1e-12);
        let sizes: Vec<usize> = curve.points.iter().map(|p| p.train_samples).collect();
        assert_eq!(sizes, [1000, 3000]);
        let (small, large) = (&curve.points[0], &curve.points[1]);
        assert!((small.mean - 0.5).abs() < 1e-12 && (large.mean - 0.85).abs() < 1e-12);
        assert!(
            (small.seconds - 90.0).abs() < 1e-9,
            "mean of 60 s and 120 s"
        );
        let d = large.vs_plane.unwrap();
        assert!((d.difference - 0.25).abs() < 1e-12, "{d:?}");
        assert!(large.interval.0 <= large.mean && large.mean <= large.interval.1);
        let md = curve.markdown();
        assert!(md.contains("| ponnet | 3000 | 2 | 85.00"), "{md}");
        assert!(md.contains("Recipe: small, 64², 3 epochs."), "{md}");
        let png = _root.path().join("curve.png");
        curve.plot(&png, "test curve").unwrap();
        assert!(png.is_file());
    }

    #[test]
    fn rows_of_one_recipe_are_named_by_row_and_the_header_states_the_recipe() {
        let (_root, dirs) = folders("1100110011");
        let path = results_path(&dirs[1]);
        append_result(&path, &record("type2-depth", 0, Some(3000), "1111111111")).unwrap();
        let curve = LearningCurve::read(&dirs).unwrap();
        assert_eq!(curve.lines().len(), 2);
        assert_eq!(curve.one_recipe(), Some(&curve.points[0].recipe));
        let md = curve.markdown();
        assert!(md.contains("Recipe: small, 64², 3 epochs."), "{md}");
        assert!(md.contains("| type2-depth | 3000 | 1 | 100.00"), "{md}");
    }

    #[test]
    fn the_crossing_names_the_first_lead_and_whether_it_is_resolved() {
        let (_root, dirs) = folders("1100110011");
        let curve = LearningCurve::read(&dirs).unwrap();
        let recipe = curve.points[0].recipe.clone();
        let c = curve.crossing("ponnet", &recipe);
        assert_eq!(c.largest, Some(3000));
        assert_eq!(
            c.ahead.map(|p| p.train_samples),
            Some(3000),
            "1000 is behind"
        );
        let lead = c.ahead.unwrap().vs_plane.unwrap();
        assert_eq!(c.resolved.is_some(), lead.ci_low > 0.0);
        assert!(
            c.describe().contains("3000 training samples (+25.00"),
            "{}",
            c.describe()
        );
        let absent = curve.crossing("type4", &recipe);
        assert_eq!((absent.largest, absent.ahead), (None, None));
        let json = serde_json::to_string(&curve).unwrap();
        let back: LearningCurve = serde_json::from_str(&json).unwrap();
        assert_eq!(back.points.len(), curve.points.len());
    }

    #[test]
    fn ablations_of_another_test_split_or_without_a_cut_are_errors() {
        let (_root, dirs) = folders("1100110010");
        let err = LearningCurve::read(&dirs).unwrap_err();
        assert!(matches!(err, AblationError::Curve { .. }), "{err:?}");
        let err = err.to_string();
        assert!(
            err.contains("not the same test split") && err.contains("n3000"),
            "{err}"
        );

        let uncut = _root.path().join("whole");
        std::fs::create_dir_all(&uncut).unwrap();
        append_result(
            &results_path(&uncut),
            &record("ponnet", 0, None, "1111111111"),
        )
        .unwrap();
        let err = LearningCurve::read(&[dirs[0].clone(), uncut])
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("without --train-samples") && err.contains("whole"),
            "{err}"
        );
    }

    #[test]
    fn each_recipe_is_a_line_of_its_own_and_a_second_ablation_of_one_recipe_and_size_is_an_error() {
        let (root, mut dirs) = folders("1100110011");
        let cosine = root.path().join("n3000-cosine");
        std::fs::create_dir_all(&cosine).unwrap();
        let path = results_path(&cosine);
        let line =
            |row, trial, correct| recorded(row, trial, Some(3000), LrSchedule::Cosine, correct);
        append_result(&path, &line(BASELINE_ROW, 0, "1100110011")).unwrap();
        append_result(&path, &line("ponnet", 0, "1111111111")).unwrap();
        dirs.push(cosine);
        let curve = LearningCurve::read(&dirs).unwrap();
        let lines = curve.lines();
        assert_eq!(lines.len(), 2, "{lines:?}");
        assert_eq!(lines[1].1.lr_schedule, LrSchedule::Cosine);
        let c = curve.crossing("ponnet", lines[1].1);
        assert_eq!(c.largest, Some(3000));
        assert!((c.ahead.unwrap().mean - 1.0).abs() < 1e-12);
        let name = curve.line_name("ponnet", lines[1].1);
        assert_eq!(name, "ponnet (small, 64², 3 epochs, cosine learning rate)");
        let md = curve.markdown();
        assert!(
            md.contains(&format!("| {name} | 3000 | 1 | 100.00")),
            "{md}"
        );
        assert!(!md.contains("Recipe:"), "two recipes: {md}");
        let png = root.path().join("curve.png");
        curve.plot(&png, "two recipes").unwrap();
        assert!(png.is_file());

        let mixed = root.path().join("n3000-mixed");
        std::fs::create_dir_all(&mixed).unwrap();
        let path = results_path(&mixed);
        append_result(&path, &line("ponnet", 0, "1111111111")).unwrap();
        append_result(&path, &record("ponnet", 1, Some(3000), "1111111111")).unwrap();
        let err = LearningCurve::read(&[mixed]).unwrap_err().to_string();
        assert!(
            err.contains("n3000-mixed") && err.contains("two plans"),
            "{err}"
        );

        let again = root.path().join("n3000-again");
        std::fs::create_dir_all(&again).unwrap();
        let path = results_path(&again);
        append_result(&path, &record("ponnet", 0, Some(3000), "1111111111")).unwrap();
        dirs.push(again);
        let err = LearningCurve::read(&dirs).unwrap_err().to_string();
        assert!(
            err.contains("n3000-again")
                && err
                    .contains("a second ablation at 3000 training samples (small, 64², 3 epochs)"),
            "{err}"
        );
    }

    #[test]
    fn the_benchmark_curve_the_quickstart_embeds_reads_and_has_ponnet_lines() {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/results/v5-34k/curve.json");
        let text = std::fs::read_to_string(&path).unwrap();
        let curve: LearningCurve = serde_json::from_str(&text).unwrap();
        let ponnet: Vec<_> = curve
            .lines()
            .into_iter()
            .filter(|l| l.0 == "ponnet")
            .collect();
        assert!(!ponnet.is_empty(), "{}", path.display());
        for (row, recipe) in ponnet {
            let c = curve.crossing(row, recipe);
            assert!(c.largest.is_some() && !c.describe().is_empty());
        }
    }
}
