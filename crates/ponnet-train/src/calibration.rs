//! Calibration of p(DC) and the operating point: temperature scaling fit on validation,
//! expected calibration error and reliability bins, ROC and PR curves with their areas, and
//! the threshold that keeps the false-negative rate (missed damaging collisions) under a
//! target.

use serde::Serialize;

use crate::evaluate::SamplePrediction;

/// p(DC) of a logit margin `z₁ − z₀` at temperature `t`: `σ((z₁ − z₀) / t)`.
pub fn probability(margin: f32, t: f64) -> f64 {
    1.0 / (1.0 + (-(margin as f64) / t).exp())
}

/// Mean negative log-likelihood of the labels at temperature `t`.
pub fn nll(preds: &[SamplePrediction], t: f64) -> f64 {
    let eps = 1e-12;
    let sum: f64 = preds
        .iter()
        .map(|p| {
            let q = probability(p.margin, t).clamp(eps, 1.0 - eps);
            if p.truth == 1 {
                -q.ln()
            } else {
                -(1.0 - q).ln()
            }
        })
        .sum();
    sum / preds.len().max(1) as f64
}

/// The temperature in [0.05, 20] that minimises the validation NLL (golden-section search
/// over log t; the NLL of one scalar temperature is unimodal there in practice). 1.0 when
/// there are no predictions.
pub fn fit_temperature(preds: &[SamplePrediction]) -> f64 {
    if preds.is_empty() {
        return 1.0;
    }
    let f = |log_t: f64| nll(preds, log_t.exp());
    let (mut a, mut b) = (0.05f64.ln(), 20f64.ln());
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let (mut c, mut d) = (b - g * (b - a), a + g * (b - a));
    let (mut fc, mut fd) = (f(c), f(d));
    for _ in 0..80 {
        if fc < fd {
            (b, d, fd) = (d, c, fc);
            c = b - g * (b - a);
            fc = f(c);
        } else {
            (a, c, fc) = (c, d, fd);
            d = a + g * (b - a);
            fd = f(d);
        }
    }
    let t = ((a + b) / 2.0).exp();
    // Never worse than leaving the model as it is.
    if nll(preds, t) <= nll(preds, 1.0) {
        t
    } else {
        1.0
    }
}

/// One bin of a reliability diagram over p(DC).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ReliabilityBin {
    /// Lower edge of the bin.
    pub lo: f64,
    /// Upper edge of the bin.
    pub hi: f64,
    /// Samples in it.
    pub count: usize,
    /// Their mean p(DC).
    pub mean_p: f64,
    /// Their fraction of damaging collisions.
    pub fraction_dc: f64,
}

/// `bins` equal-width bins of p(DC) (the last one closed).
pub fn reliability(scored: &[(f64, u8)], bins: usize) -> Vec<ReliabilityBin> {
    let bins = bins.max(1);
    let mut out: Vec<ReliabilityBin> = (0..bins)
        .map(|i| ReliabilityBin {
            lo: i as f64 / bins as f64,
            hi: (i + 1) as f64 / bins as f64,
            count: 0,
            mean_p: 0.0,
            fraction_dc: 0.0,
        })
        .collect();
    for &(p, y) in scored {
        let i = ((p * bins as f64) as usize).min(bins - 1);
        out[i].count += 1;
        out[i].mean_p += p;
        out[i].fraction_dc += y as f64;
    }
    for bin in &mut out {
        if bin.count > 0 {
            bin.mean_p /= bin.count as f64;
            bin.fraction_dc /= bin.count as f64;
        }
    }
    out
}

/// Expected calibration error of p(DC): `Σ_b (n_b / N) · |mean p_b − fraction DC_b|` over
/// `bins` equal-width bins.
pub fn ece(scored: &[(f64, u8)], bins: usize) -> f64 {
    let n = scored.len().max(1) as f64;
    reliability(scored, bins)
        .iter()
        .map(|b| b.count as f64 / n * (b.mean_p - b.fraction_dc).abs())
        .sum()
}

/// False-negative and false-positive rates when `p ≥ threshold` is called DC.
pub fn rates(scored: &[(f64, u8)], threshold: f64) -> (f64, f64) {
    let (mut fn_, mut pos, mut fp, mut neg) = (0usize, 0usize, 0usize, 0usize);
    for &(p, y) in scored {
        if y == 1 {
            pos += 1;
            fn_ += (p < threshold) as usize;
        } else {
            neg += 1;
            fp += (p >= threshold) as usize;
        }
    }
    (
        fn_ as f64 / pos.max(1) as f64,
        fp as f64 / neg.max(1) as f64,
    )
}

/// The highest threshold whose false-negative rate on `scored` is at most `max_fnr` (the
/// fewest false alarms under that constraint); `None` without any DC sample.
pub fn operating_point(scored: &[(f64, u8)], max_fnr: f64) -> Option<f64> {
    let mut positives: Vec<f64> = scored.iter().filter(|s| s.1 == 1).map(|s| s.0).collect();
    if positives.is_empty() {
        return None;
    }
    positives.sort_by(|a, b| a.total_cmp(b));
    // Calling DC at p ≥ positives[k] misses the k lowest: allow k ≤ max_fnr · n.
    let k = ((max_fnr.clamp(0.0, 1.0) * positives.len() as f64).floor() as usize)
        .min(positives.len() - 1);
    Some(positives[k])
}

/// ROC points `(FPR, TPR)` from the highest threshold down, and the area under them.
pub fn roc(scored: &[(f64, u8)]) -> (Vec<(f64, f64)>, f64) {
    let (pos, neg) = counts(scored);
    let mut points = vec![(0.0, 0.0)];
    let (mut tp, mut fp) = (0usize, 0usize);
    for group in sorted_groups(scored) {
        tp += group.iter().filter(|s| s.1 == 1).count();
        fp += group.iter().filter(|s| s.1 == 0).count();
        points.push((fp as f64 / neg.max(1) as f64, tp as f64 / pos.max(1) as f64));
    }
    let auc = points
        .windows(2)
        .map(|w| (w[1].0 - w[0].0) * (w[1].1 + w[0].1) / 2.0)
        .sum();
    (points, auc)
}

/// Precision–recall points `(recall, precision)` from the highest threshold down, and the
/// average precision `Σ (R_k − R_{k−1}) · P_k`.
pub fn precision_recall(scored: &[(f64, u8)]) -> (Vec<(f64, f64)>, f64) {
    let (pos, _) = counts(scored);
    let mut points = Vec::new();
    let (mut tp, mut all, mut ap, mut last_recall) = (0usize, 0usize, 0.0, 0.0);
    for group in sorted_groups(scored) {
        tp += group.iter().filter(|s| s.1 == 1).count();
        all += group.len();
        let (recall, precision) = (tp as f64 / pos.max(1) as f64, tp as f64 / all as f64);
        ap += (recall - last_recall) * precision;
        last_recall = recall;
        points.push((recall, precision));
    }
    (points, ap)
}

fn counts(scored: &[(f64, u8)]) -> (usize, usize) {
    let pos = scored.iter().filter(|s| s.1 == 1).count();
    (pos, scored.len() - pos)
}

/// Samples by descending p, tied values together (a threshold cannot split them).
fn sorted_groups(scored: &[(f64, u8)]) -> Vec<Vec<(f64, u8)>> {
    let mut s = scored.to_vec();
    s.sort_by(|a, b| b.0.total_cmp(&a.0));
    s.chunk_by(|a, b| a.0 == b.0).map(<[_]>::to_vec).collect()
}

/// `(p(DC) at temperature t, truth)` of each prediction.
pub fn scored(preds: &[SamplePrediction], t: f64) -> Vec<(f64, u8)> {
    preds
        .iter()
        .map(|p| (probability(p.margin, t), p.truth))
        .collect()
}

/// What `ponnet evaluate` and `ponnet calibrate` report about the probabilities of a split.
#[derive(Debug, Clone, Serialize)]
pub struct CalibrationReport {
    /// Temperature the probabilities were computed at.
    pub temperature: f64,
    /// Mean negative log-likelihood.
    pub nll: f64,
    /// Expected calibration error (15 bins).
    pub ece: f64,
    /// Area under the ROC curve.
    pub roc_auc: f64,
    /// Average precision (area under the PR curve).
    pub pr_auc: f64,
    /// Decision threshold on p(DC).
    pub threshold: f64,
    /// False-negative rate at the threshold (missed DCs / DCs).
    pub fnr: f64,
    /// False-positive rate at the threshold.
    pub fpr: f64,
}

/// Bins of the reported ECE.
pub const ECE_BINS: usize = 15;

impl CalibrationReport {
    /// The report of `preds` at temperature `t` and decision threshold `threshold`.
    pub fn of(preds: &[SamplePrediction], t: f64, threshold: f64) -> Self {
        let s = scored(preds, t);
        let (fnr, fpr) = rates(&s, threshold);
        Self {
            temperature: t,
            nll: nll(preds, t),
            ece: ece(&s, ECE_BINS),
            roc_auc: roc(&s).1,
            pr_auc: precision_recall(&s).1,
            threshold,
            fnr,
            fpr,
        }
    }
}

/// Writes `reliability.png`, `roc.png` and `pr.png` of `preds` (named curves, one per
/// temperature in `temperatures`) into `dir`; returns the files.
pub fn write_plots(
    dir: &std::path::Path,
    preds: &[SamplePrediction],
    temperatures: &[(&str, f64)],
) -> Result<Vec<std::path::PathBuf>, crate::plots::PlotError> {
    use crate::plots::{Series, xy_plot};
    ponnet_fs::create_dir_all(dir)?;
    let unit = ((0.0, 1.0), (0.0, 1.0));
    // Per temperature: its label, then the reliability, ROC and precision-recall points.
    type Points = Vec<(f64, f64)>;
    let curves: Vec<(String, Points, Points, Points)> = temperatures
        .iter()
        .map(|(name, t)| {
            let s = scored(preds, *t);
            let bins: Vec<(f64, f64)> = reliability(&s, ECE_BINS)
                .iter()
                .filter(|b| b.count > 0)
                .map(|b| (b.mean_p, b.fraction_dc))
                .collect();
            let (roc_points, auc) = roc(&s);
            let (pr_points, ap) = precision_recall(&s);
            (
                format!(
                    "{name} T={t:.2} ECE {:.3} AUC {auc:.3} AP {ap:.3}",
                    ece(&s, ECE_BINS)
                ),
                bins,
                roc_points,
                pr_points,
            )
        })
        .collect();
    let diagonal = [(0.0, 0.0), (1.0, 1.0)];
    let mut files = Vec::new();
    for (file, title, labels, pick) in [
        (
            "reliability.png",
            "RELIABILITY DIAGRAM",
            ("MEAN P(DC)", "FRACTION DC"),
            0,
        ),
        (
            "roc.png",
            "ROC CURVE",
            ("FALSE POSITIVE RATE", "TRUE POSITIVE RATE"),
            1,
        ),
        (
            "pr.png",
            "PRECISION-RECALL CURVE",
            ("RECALL", "PRECISION"),
            2,
        ),
    ] {
        let mut series: Vec<Series<'_>> = curves
            .iter()
            .map(|(name, bins, roc_points, pr_points)| Series {
                name,
                points: [bins, roc_points, pr_points][pick],
                dots: pick == 0,
                intervals: None,
            })
            .collect();
        if pick < 2 {
            series.push(Series {
                intervals: None,
                name: "chance / perfect calibration",
                points: &diagonal,
                dots: false,
            });
        }
        let path = dir.join(file);
        xy_plot(&path, title, labels, &series, unit)?;
        files.push(path);
    }
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pred(margin: f32, truth: u8) -> SamplePrediction {
        SamplePrediction {
            index: 0,
            id: String::new(),
            truth,
            p_dc: probability(margin, 1.0) as f32,
            margin,
        }
    }

    #[test]
    fn ece_of_a_known_case() {
        // Bin [0.8, 0.867): 4 samples at p 0.8, 3 DC → |0.8 − 0.75| = 0.05, weight 4/10.
        // Bin [0.2, 0.267): 6 samples at p 0.2, 0 DC → |0.2 − 0| = 0.2, weight 6/10.
        let mut s = vec![(0.8, 1), (0.8, 1), (0.8, 1), (0.8, 0)];
        s.extend(std::iter::repeat_n((0.2, 0), 6));
        assert!((ece(&s, 15) - (0.4 * 0.05 + 0.6 * 0.2)).abs() < 1e-12);
        let perfect = [(0.0, 0), (1.0, 1)];
        assert_eq!(ece(&perfect, 15), 0.0);
    }

    #[test]
    fn temperature_scaling_lowers_the_nll_of_overconfident_logits() {
        // Margins ±4 (p ≈ 0.98) but only 70 % right: the fit must soften them.
        let preds: Vec<SamplePrediction> = (0..100)
            .map(|i| {
                let right = i % 10 < 7;
                let truth = (i % 2) as u8;
                let sign = if (truth == 1) == right { 1.0 } else { -1.0 };
                pred(4.0 * sign, truth)
            })
            .collect();
        let t = fit_temperature(&preds);
        assert!(t > 2.0, "temperature {t}");
        assert!(nll(&preds, t) < nll(&preds, 1.0) - 0.3);
        // The optimum: σ(4/t) = 0.7 → t = 4 / ln(0.7/0.3).
        assert!(
            (t - 4.0 / (0.7f64 / 0.3).ln()).abs() < 1e-3,
            "temperature {t}"
        );
        let s = scored(&preds, t);
        assert!(ece(&s, 15) < ece(&scored(&preds, 1.0), 15));
    }

    #[test]
    fn roc_pr_and_operating_point_on_a_small_case() {
        let s = [(0.9, 1), (0.8, 1), (0.7, 0), (0.6, 1), (0.2, 0)];
        let (_, auc) = roc(&s);
        // 3 positives × 2 negatives = 6 pairs, 5 ordered correctly.
        assert!((auc - 5.0 / 6.0).abs() < 1e-12, "{auc}");
        let (_, ap) = precision_recall(&s);
        assert!(
            (ap - (1.0 / 3.0 + 1.0 / 3.0 + 0.75 / 3.0)).abs() < 1e-12,
            "{ap}"
        );
        // FNR 0: threshold at the lowest positive; FNR ≤ 1/3: the second lowest.
        assert_eq!(operating_point(&s, 0.0), Some(0.6));
        assert_eq!(operating_point(&s, 0.34), Some(0.8));
        assert_eq!(rates(&s, 0.6), (0.0, 0.5));
        assert_eq!(operating_point(&[(0.3, 0)], 0.1), None);
    }
}
