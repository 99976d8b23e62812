//! Honest statistics of test accuracies: a Wilson interval for one accuracy, and a paired
//! bootstrap over test samples for the difference of two methods on the same test set.
//!
//! In the paired bootstrap each method's trials are reduced to one number per test sample (the fraction of its
//! trials that got the sample right); the samples are resampled with replacement and the
//! difference of the mean accuracies recomputed. The interval and the p-value describe the
//! test-set sampling only: the trials' spread (training seeds) is reported beside them as a
//! standard deviation.

use ponnet_data::SplitMix64;
use serde::{Deserialize, Serialize};

/// Bootstrap resamples of [`paired_bootstrap`] in the ablation table.
pub const RESAMPLES: usize = 10_000;

/// The result of a paired comparison `a − b`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PairedTest {
    /// Mean accuracy of `a` minus that of `b`.
    pub difference: f64,
    /// 2.5 % quantile of the bootstrap differences.
    pub ci_low: f64,
    /// 97.5 % quantile.
    pub ci_high: f64,
    /// Two-sided bootstrap p-value of "no difference" (twice the smaller tail beyond 0,
    /// at most 1; 1/resamples is its resolution).
    pub p_value: f64,
}

impl PairedTest {
    /// The difference and its interval in percentage points, `+1.25 (-1.75, +4.38)`, and the
    /// p-value to the bootstrap's resolution with [`RESAMPLES`] resamples (`< 0.0002`).
    pub fn markdown(&self) -> (String, String) {
        let delta = format!(
            "{:+.2} ({:+.2}, {:+.2})",
            100.0 * self.difference,
            100.0 * self.ci_low,
            100.0 * self.ci_high
        );
        (delta, self.p_text().1)
    }

    /// The p-value as a clause of a sentence: `p = 0.0116`, or `p < 0.0002` below the
    /// bootstrap's resolution.
    pub fn p_clause(&self) -> String {
        match self.p_text() {
            (true, p) => format!("p {p}"),
            (false, p) => format!("p = {p}"),
        }
    }

    /// The p-value to the bootstrap's resolution with [`RESAMPLES`] resamples, and whether
    /// it lies below that resolution (then `< 0.0002`).
    fn p_text(&self) -> (bool, String) {
        let floor = 2.0 / RESAMPLES as f64;
        match self.p_value {
            p if p < floor => (true, format!("< {floor:.4}")),
            p => (false, format!("{p:.4}")),
        }
    }
}

/// The 95 % Wilson score interval of an accuracy of `correct` out of `n` (it stays inside
/// [0, 1] and is honest at small `n` and near 0 or 1, where the normal one is not).
pub fn wilson_interval(correct: u64, n: u64) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let (z, n_f) = (1.959_963_984_540_054_f64, n as f64);
    let p = correct as f64 / n_f;
    let denom = 1.0 + z * z / n_f;
    let centre = (p + z * z / (2.0 * n_f)) / denom;
    let half = z * (p * (1.0 - p) / n_f + z * z / (4.0 * n_f * n_f)).sqrt() / denom;
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// Compares per-sample accuracies `a[i]`, `b[i]` (each in [0, 1], the same samples in the
/// same order) with `resamples` seeded bootstrap resamples. `None` when the inputs are
/// empty or of different lengths.
pub fn paired_bootstrap(a: &[f64], b: &[f64], resamples: usize, seed: u64) -> Option<PairedTest> {
    let n = a.len();
    if n == 0 || n != b.len() || resamples == 0 {
        return None;
    }
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    let difference = d.iter().sum::<f64>() / n as f64;
    let mut rng = SplitMix64(seed);
    let mut means: Vec<f64> = (0..resamples)
        .map(|_| (0..n).map(|_| d[rng.below(n)]).sum::<f64>() / n as f64)
        .collect();
    means.sort_by(f64::total_cmp);
    let quantile = |q: f64| means[((q * resamples as f64) as usize).min(resamples - 1)];
    let at_most_zero = means.iter().filter(|m| **m <= 0.0).count();
    let at_least_zero = means.iter().filter(|m| **m >= 0.0).count();
    let tail = at_most_zero.min(at_least_zero) as f64 / resamples as f64;
    Some(PairedTest {
        difference,
        ci_low: quantile(0.025),
        ci_high: quantile(0.975),
        p_value: (2.0 * tail).min(1.0),
    })
}

/// The 95 % bootstrap interval of the mean of per-sample values `v` (`resamples` seeded
/// resamples of the samples); `None` when `v` is empty.
pub fn bootstrap_interval(v: &[f64], resamples: usize, seed: u64) -> Option<(f64, f64)> {
    let zeros = vec![0.0; v.len()];
    paired_bootstrap(v, &zeros, resamples, seed).map(|t| (t.ci_low, t.ci_high))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identical_methods_do_not_differ_and_a_clear_gap_is_found() {
        let a: Vec<f64> = (0..400).map(|i| (i % 3 != 0) as u8 as f64).collect();
        let same = paired_bootstrap(&a, &a, 2000, 1).unwrap();
        assert_eq!(same.difference, 0.0);
        assert_eq!(same.p_value, 1.0);
        // b is right wherever a is, and on 60 more samples: a 15-point gap.
        let mut b = a.clone();
        let mut flipped = 0;
        for v in b.iter_mut() {
            if *v == 0.0 && flipped < 60 {
                *v = 1.0;
                flipped += 1;
            }
        }
        let t = paired_bootstrap(&b, &a, 2000, 1).unwrap();
        assert!((t.difference - 0.15).abs() < 1e-12);
        assert!(t.ci_low > 0.1 && t.ci_high < 0.2, "{t:?}");
        assert!(t.p_value < 0.001, "{t:?}");
        assert!(paired_bootstrap(&a, &a[1..], 10, 1).is_none());
    }

    #[test]
    fn the_wilson_interval_matches_known_values_and_stays_in_range() {
        // 81 of 100: (0.7222, 0.8749) by the closed form.
        let (lo, hi) = wilson_interval(81, 100);
        assert!(
            (lo - 0.7222).abs() < 1e-3 && (hi - 0.8749).abs() < 1e-3,
            "{lo} {hi}"
        );
        let (lo, hi) = wilson_interval(10, 10);
        assert!(lo > 0.6 && hi > 1.0 - 1e-12 && hi <= 1.0, "{lo} {hi}");
        assert_eq!(wilson_interval(0, 0), (0.0, 1.0));
        // Narrower with more samples at the same rate.
        let (a, b) = wilson_interval(400, 500);
        assert!(b - a < hi - lo && a < 0.8 && b > 0.8);
    }

    #[test]
    fn a_p_value_below_the_resolution_reads_p_less_than_it() {
        let test = |p_value| PairedTest {
            difference: 0.02,
            ci_low: 0.01,
            ci_high: 0.03,
            p_value,
        };
        assert_eq!(test(0.0116).p_clause(), "p = 0.0116");
        let floor = 2.0 / RESAMPLES as f64;
        assert_eq!(test(0.0).p_clause(), format!("p < {floor:.4}"));
        assert_eq!(test(0.0).markdown().1, format!("< {floor:.4}"));
    }

    #[test]
    fn one_disagreeing_sample_in_a_hundred_is_not_significant() {
        let a = vec![1.0; 100];
        let mut b = a.clone();
        b[7] = 0.0;
        let t = paired_bootstrap(&a, &b, 4000, 3).unwrap();
        assert!(t.p_value > 0.05, "{t:?}");
        assert!(t.ci_low <= 0.0, "{t:?}");
    }
}
