//! The difficulty report of a dataset: label rates, dropped scenes, the peak-speed
//! histogram, and the test-split accuracy of reference rules, from the simplest (majority
//! class) to an oracle with the true geometry. A benchmark where a rule reading one number
//! scores as well as PonNet cannot show what images, attention or fusion add.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use ponnet_domain::{CollisionType, DataError, SampleRecord, Split, Splits};
use rayon::prelude::*;
use serde::Serialize;

use crate::depth_stats::{DepthStats, TALL};
use crate::free_area::{FreeAreaRule, MARGINS, Placement};
use crate::rules::{ABOVE_PLANE, Logistic, Threshold};
use crate::run::frame_scores;

/// Width of a peak-speed histogram bin, m/s.
pub const BIN: f32 = 0.025;
/// Bins below the overflow bin.
pub const BINS: usize = 20;
/// The speed band around the paper's v_DC = 0.1 m/s where the threshold decides, m/s.
pub const NEAR_THRESHOLD: (f32, f32) = (0.05, 0.15);

/// One reference rule's result on the test split.
#[derive(Debug, Clone, Serialize)]
pub struct RuleResult {
    /// The rule.
    pub rule: &'static str,
    /// Test accuracy; `None` when the dataset lacks what the rule reads.
    pub accuracy: Option<f64>,
    /// How it was fit, or why it could not be.
    pub detail: String,
}

/// One histogram bin: samples whose highest peak contact speed lies in `[from, to)`.
#[derive(Debug, Clone, Serialize)]
pub struct Bin {
    /// Lower edge, m/s.
    pub from: f32,
    /// Upper edge, m/s (infinite for the overflow bin).
    pub to: f32,
    /// Samples.
    pub samples: usize,
}

/// The report (`difficulty.json` beside a simulated dataset's manifest).
#[derive(Debug, Clone, Serialize)]
pub struct DifficultyReport {
    /// Samples in the manifest.
    pub samples: usize,
    /// Samples per split.
    pub splits: BTreeMap<String, usize>,
    /// Fraction of DC samples.
    pub dc_rate: f64,
    /// Fraction of samples with each collision type (AO, TO, OO, OD).
    pub type_rates: BTreeMap<String, f64>,
    /// Drawn scenes dropped as invalid, per reason (from the records' `rejected` extra).
    pub rejected: BTreeMap<String, u64>,
    /// Highest peak contact speed per sample (from the `max_speed` extra), in bins of
    /// [`BIN`]; empty without it.
    pub peak_histogram: Vec<Bin>,
    /// Fraction of samples whose highest peak lies within [`NEAR_THRESHOLD`].
    pub near_threshold: Option<f64>,
    /// Reference rules on the test split.
    pub rules: Vec<RuleResult>,
}

fn accuracy(decisions: impl Iterator<Item = (bool, u8)>) -> Option<f64> {
    let (mut ok, mut n) = (0usize, 0usize);
    for (d, y) in decisions {
        ok += (d == (y == 1)) as usize;
        n += 1;
    }
    (n > 0).then(|| ok as f64 / n as f64)
}

/// The main label (1 = DC) of each record.
fn any_labels(records: &[&SampleRecord]) -> Vec<u8> {
    records.iter().map(|r| r.labels.any).collect()
}

fn peak_of(r: &SampleRecord) -> Option<f32> {
    let speeds = r.extras.get("max_speed")?.as_object()?;
    Some(
        speeds
            .values()
            .filter_map(|v| v.as_f64())
            .fold(0.0, f64::max) as f32,
    )
}

fn kinds_of(r: &SampleRecord) -> Option<(String, Vec<String>)> {
    let target = r.extras.get("target_kind")?.as_str()?.to_string();
    let obstacles = r
        .extras
        .get("obstacles")?
        .as_array()?
        .iter()
        .map(|v| v.as_str().map(str::to_string))
        .collect::<Option<Vec<_>>>()?;
    Some((target, obstacles))
}

/// How many depth frames [`difficulty`] reads (and calls its `progress` for): the first
/// [`DEPTH_FIT_SAMPLES`] training samples, the validation and the test split; none where a
/// split is empty (the depth rules are then not computed).
pub fn frames_read(splits: &Splits) -> usize {
    let [train, valid, test] = [Split::Train, Split::Valid, Split::Test].map(|s| splits.records(s));
    depth_frames([train, valid, test]).map_or(0, |frames| frames.iter().map(|f| f.len()).sum())
}

/// The frames the depth rules read from the train, valid and test splits: the first
/// [`DEPTH_FIT_SAMPLES`] of train, the others whole; `None` where a split is empty.
fn depth_frames<T>([train, valid, test]: [&[T]; 3]) -> Option<[&[T]; 3]> {
    let fit_on = &train[..train.len().min(DEPTH_FIT_SAMPLES)];
    let all = [fit_on, valid, test];
    all.iter().all(|f| !f.is_empty()).then_some(all)
}

/// Computes the report of the dataset in `root`; `progress` is called once per depth frame
/// the rules read ([`frames_read`] of them).
pub fn difficulty(
    splits: &Splits,
    progress: impl Fn() + Send + Sync,
) -> Result<DifficultyReport, DataError> {
    let root = splits.root();
    let get =
        |s: Split| -> Vec<&SampleRecord> { splits.records(s).iter().map(|(_, r)| r).collect() };
    let (train, valid, test) = (get(Split::Train), get(Split::Valid), get(Split::Test));
    let all: Vec<&SampleRecord> = splits.manifest().records.iter().map(|(_, r)| r).collect();
    let n = all.len();
    let rate = |f: &dyn Fn(&SampleRecord) -> bool| {
        all.iter().filter(|r| f(r)).count() as f64 / n.max(1) as f64
    };
    let mut type_rates = BTreeMap::new();
    for t in CollisionType::ALL {
        type_rates.insert(t.name().to_string(), rate(&|r| r.labels.get(t) == Some(1)));
    }
    let mut rejected = BTreeMap::new();
    for r in &all {
        if let Some(m) = r.extras.get("rejected").and_then(|v| v.as_object()) {
            for (why, k) in m {
                *rejected.entry(why.clone()).or_insert(0) += k.as_u64().unwrap_or(0);
            }
        }
    }
    let peaks: Vec<f32> = all.iter().filter_map(|r| peak_of(r)).collect();
    let peak_histogram = histogram(&peaks);
    let near_threshold = (!peaks.is_empty()).then(|| {
        peaks
            .iter()
            .filter(|&&p| p >= NEAR_THRESHOLD.0 && p <= NEAR_THRESHOLD.1)
            .count() as f64
            / peaks.len() as f64
    });

    let mut rules = Vec::new();
    let (y_train, y_test) = (any_labels(&train), any_labels(&test));
    // Majority class of train.
    let dc_train = y_train.iter().filter(|&&y| y == 1).count();
    let majority = 2 * dc_train > y_train.len();
    rules.push(RuleResult {
        rule: "majority class",
        accuracy: accuracy(y_test.iter().map(|&y| (majority, y))),
        detail: format!("always {}", if majority { "DC" } else { "NDC" }),
    });
    // x_h only.
    let xh = |r: &&SampleRecord| vec![r.target.w, r.target.h, r.target.l, r.camera_height];
    let fit = Logistic::fit(&train.iter().map(xh).collect::<Vec<_>>(), &y_train);
    rules.push(RuleResult {
        rule: "x_h only",
        accuracy: accuracy(test.iter().map(|r| (fit.decide(&xh(r)), r.labels.any))),
        detail: "logistic regression on target size and camera height, fit on train".into(),
    });
    rules.push(kinds_rule(&all, &train, &test, &y_train));
    rules.extend(depth_rules(root, (&train, &valid, &test), &progress)?);
    // The oracle: the swept path meets an obstacle (true geometry).
    let swept: Option<Vec<bool>> = test
        .iter()
        .map(|r| r.extras.get("swept_path_hit").and_then(|v| v.as_bool()))
        .collect();
    rules.push(RuleResult {
        rule: "oracle: swept path hits an obstacle",
        accuracy: swept.and_then(|s| accuracy(s.into_iter().zip(y_test.iter().copied()))),
        detail: "DC iff the arm, hand and target moved along the reference path intersect a settled obstacle (simulator geometry)".into(),
    });
    Ok(DifficultyReport {
        samples: n,
        splits: [
            ("train", train.len()),
            ("valid", valid.len()),
            ("test", test.len()),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect(),
        dc_rate: rate(&|r| r.labels.any == 1),
        type_rates,
        rejected,
        peak_histogram,
        near_threshold,
        rules,
    })
}

/// The histogram of the peaks (empty without any): [`BINS`] bins of [`BIN`] and an
/// overflow bin.
fn histogram(peaks: &[f32]) -> Vec<Bin> {
    if peaks.is_empty() {
        Vec::new()
    } else {
        (0..=BINS)
            .map(|b| {
                let from = b as f32 * BIN;
                let to = if b == BINS { f32::INFINITY } else { from + BIN };
                Bin {
                    from,
                    to,
                    samples: peaks.iter().filter(|&&p| p >= from && p < to).count(),
                }
            })
            .collect()
    }
}

/// Logistic regression on the target kind and obstacle-kind counts (fit on train).
fn kinds_rule(
    all: &[&SampleRecord],
    train: &[&SampleRecord],
    test: &[&SampleRecord],
    y_train: &[u8],
) -> RuleResult {
    let kinds: Option<Vec<(String, Vec<String>)>> = all.iter().map(|r| kinds_of(r)).collect();
    match kinds {
        None => RuleResult {
            rule: "object kinds only",
            accuracy: None,
            detail: "records lack the target_kind / obstacles extras".into(),
        },
        Some(_) => {
            let mut vocab = BTreeSet::new();
            for r in train {
                if let Some((t, o)) = kinds_of(r) {
                    vocab.insert(format!("target:{t}"));
                    vocab.extend(o.into_iter().map(|k| format!("obstacle:{k}")));
                }
            }
            let vocab: Vec<String> = vocab.into_iter().collect();
            let features = |r: &&SampleRecord| {
                let (t, o) = kinds_of(r).unwrap_or_default();
                vocab
                    .iter()
                    .map(|v| {
                        if *v == format!("target:{t}") {
                            1.0
                        } else {
                            o.iter().filter(|k| *v == format!("obstacle:{k}")).count() as f32
                        }
                    })
                    .collect::<Vec<f32>>()
            };
            let fit = Logistic::fit(&train.iter().map(features).collect::<Vec<_>>(), y_train);
            RuleResult {
                rule: "object kinds only",
                accuracy: accuracy(
                    test.iter()
                        .map(|r| (fit.decide(&features(r)), r.labels.any)),
                ),
                detail: format!(
                    "logistic regression on the target kind and obstacle-kind counts ({} kinds), fit on train",
                    vocab.len()
                ),
            }
        }
    }
}

/// Training samples the depth rules fit on (the first of the train split): segmenting a
/// frame costs tens of milliseconds, and a stump or a regression of a few features is fit
/// as well on this many as on 30,000.
pub const DEPTH_FIT_SAMPLES: usize = 3000;

/// The plane baseline's scores and the depth statistics of each record's frame.
fn depth_features(
    root: &Path,
    recs: &[&SampleRecord],
    progress: &(impl Fn() + Send + Sync),
) -> Result<Vec<([f32; MARGINS.len()], DepthStats)>, DataError> {
    recs.par_iter()
        .map(|r| {
            let (scores, seg, _) = frame_scores(root, r)?;
            let place = Placement {
                roi: r.roi,
                intrinsics: r.intrinsics,
                footprint: (r.target.w, r.target.l),
            };
            progress();
            Ok((scores, DepthStats::of(&seg, &place)))
        })
        .collect()
}

/// The plane baseline and the free distance (tuned on valid, as the paper's baseline is),
/// then the strongest simple depth rules, fit on the first [`DEPTH_FIT_SAMPLES`] training
/// samples: a stump on the whole frame's free distance and logistic regressions on the
/// depth statistics (with and without the target size and camera height); all scored on
/// test.
fn depth_rules(
    root: &Path,
    (train, valid, test): (&[&SampleRecord], &[&SampleRecord], &[&SampleRecord]),
    progress: &(impl Fn() + Send + Sync),
) -> Result<Vec<RuleResult>, DataError> {
    let Some([fit_on, valid, test]) = depth_frames([train, valid, test]) else {
        return Ok(DEPTH_RULES
            .map(|rule| RuleResult {
                rule,
                accuracy: None,
                detail: "needs samples in the train, valid and test splits".into(),
            })
            .into());
    };
    let fit = depth_features(root, fit_on, progress)?;
    let fv = depth_features(root, valid, progress)?;
    let rules = DepthRules::fit((&fit, fit_on), (&fv, valid));
    let ft = depth_features(root, test, progress)?;
    Ok(rules.score(&ft, test))
}

/// The names of [`depth_rules`]' rules, in its order.
const DEPTH_RULES: [&str; 5] = [
    "plane baseline",
    "free distance (depth)",
    "free-distance stump (whole frame)",
    "depth statistics (logistic)",
    "depth statistics + x_h (logistic)",
];

/// One sample's plane-rule scores and depth statistics.
type DepthFeatures = ([f32; MARGINS.len()], DepthStats);

/// [`depth_rules`]' rules once fitted.
struct DepthRules {
    plane: FreeAreaRule,
    cut: Threshold,
    stump: Threshold,
    logistic: Logistic,
    logistic_xh: Logistic,
    /// Training samples the stump and regressions were fit on.
    n: usize,
}

/// The logistic regressions' features: the depth statistics and the plane rule's scores.
fn stats(f: &DepthFeatures) -> Vec<f32> {
    [f.1.row(), f.0.to_vec()].concat()
}

/// [`stats`] with the target size and camera height.
fn with_xh(f: &DepthFeatures, r: &SampleRecord) -> Vec<f32> {
    let xh = [r.target.w, r.target.h, r.target.l, r.camera_height];
    [stats(f), xh.to_vec()].concat()
}

impl DepthRules {
    /// The plane rule and the ROI cut tuned on `valid` (features of `valid_on`), the rest fit
    /// on `fit` (features of `fit_on`).
    fn fit(
        (fit, fit_on): (&[DepthFeatures], &[&SampleRecord]),
        (valid, valid_on): (&[DepthFeatures], &[&SampleRecord]),
    ) -> Self {
        let (y_fit, y_valid) = (any_labels(fit_on), any_labels(valid_on));
        let column = |f: &[DepthFeatures], v: fn(&DepthFeatures) -> f32| -> Vec<f32> {
            f.iter().map(v).collect()
        };
        let rows: Vec<Vec<f32>> = fit.iter().zip(fit_on).map(|(f, r)| with_xh(f, r)).collect();
        DepthRules {
            plane: FreeAreaRule::tune(&valid.iter().map(|f| f.0).collect::<Vec<_>>(), &y_valid),
            cut: Threshold::tune(&column(valid, |f| f.1.free_distance_roi), &y_valid),
            stump: Threshold::tune(&column(fit, |f| f.1.free_distance_frame), &y_fit),
            logistic: Logistic::fit(&fit.iter().map(stats).collect::<Vec<_>>(), &y_fit),
            logistic_xh: Logistic::fit(&rows, &y_fit),
            n: fit_on.len(),
        }
    }

    /// Each rule's accuracy on the test samples `test` (features `ft`) and what it is.
    fn score(&self, ft: &[DepthFeatures], test: &[&SampleRecord]) -> Vec<RuleResult> {
        let y_test = any_labels(test);
        let score = |decide: &dyn Fn(usize) -> bool| {
            accuracy((0..ft.len()).map(|i| (decide(i), y_test[i])))
        };
        let side = |t: &Threshold| if t.below { "closer than" } else { "at least" };
        let (plane, n) = (&self.plane, self.n);
        let results = [
            (
                score(&|i| plane.decide(&ft[i].0)),
                format!(
                    "free-area rule (margin {} m, threshold {}) tuned on valid",
                    plane.margin, plane.threshold
                ),
            ),
            (
                score(&|i| self.cut.decide(ft[i].1.free_distance_roi)),
                format!(
                    "DC when the nearest ROI pixel {ABOVE_PLANE} m above the support plane is {} {:.3} m from the placing point; tuned on valid",
                    side(&self.cut),
                    self.cut.value
                ),
            ),
            (
                score(&|i| self.stump.decide(ft[i].1.free_distance_frame)),
                format!(
                    "DC when the nearest point of the frame {ABOVE_PLANE} m above the support plane is {} {:.3} m from the placing point; tuned on {n} training samples",
                    side(&self.stump),
                    self.stump.value
                ),
            ),
            (
                score(&|i| self.logistic.decide(&stats(&ft[i]))),
                format!(
                    "free distances (frame, ROI), shares of the ROI above {ABOVE_PLANE} and {TALL} m, its highest point, the plane rule's four scores; fit on {n} training samples"
                ),
            ),
            (
                score(&|i| self.logistic_xh.decide(&with_xh(&ft[i], test[i]))),
                format!(
                    "the same with the target size and camera height; fit on {n} training samples"
                ),
            ),
        ];
        DEPTH_RULES
            .into_iter()
            .zip(results)
            .map(|(rule, (accuracy, detail))| RuleResult {
                rule,
                accuracy,
                detail,
            })
            .collect()
    }
}

impl DifficultyReport {
    /// A few human-readable lines.
    pub fn report(&self) -> String {
        let pct = |v: f64| format!("{:.1} %", 100.0 * v);
        let mut s = format!(
            "difficulty: {} samples ({} test); DC {}; types",
            self.samples,
            self.splits.get("test").copied().unwrap_or(0),
            pct(self.dc_rate)
        );
        for (t, r) in &self.type_rates {
            s += &format!(" {t} {}", pct(*r));
        }
        let dropped: u64 = self.rejected.values().sum();
        s += &format!("; invalid scenes dropped {dropped}");
        if let Some(v) = self.near_threshold {
            s += &format!("\npeak contact speed within 0.05–0.15 m/s: {}", pct(v));
        }
        s += "\ntest accuracy of reference rules:";
        for r in &self.rules {
            let a = r.accuracy.map_or("n/a".to_string(), |a| format!("{a:.3}"));
            s += &format!("\n  {:<38} {a}", r.rule);
        }
        s
    }
}
