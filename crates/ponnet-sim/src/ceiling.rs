//! The accuracy no model of the picture can beat: from samples placed again at a grid of
//! hand speeds ([`Relabelled`]), how often the label is fixed by the scene, and the Bayes
//! accuracy of a predictor that knows the settled scene exactly but not the speed — an upper
//! bound for any predictor of the camera's frame, which sees less than the scene.

use std::fmt;

use serde::Serialize;

use crate::relabel::Relabelled;

/// A share with its normal-approximation 95 % interval over samples.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Share {
    /// The mean.
    pub mean: f64,
    /// Half the 95 % interval's width (1.96 standard errors).
    pub half_width: f64,
}

impl Share {
    fn of(values: impl Iterator<Item = f64>) -> Self {
        let v: Vec<f64> = values.collect();
        let n = v.len().max(1) as f64;
        let mean = v.iter().sum::<f64>() / n;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
        Self {
            mean,
            half_width: 1.96 * (var / n).sqrt(),
        }
    }
}

impl fmt::Display for Share {
    /// `84.70 ± 1.55 %`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{:.2} ± {:.2} %",
            100.0 * self.mean,
            100.0 * self.half_width
        )
    }
}

/// The label's spread over a set of samples.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LabelCeiling {
    /// Samples placed again.
    pub samples: usize,
    /// Speeds per sample.
    pub speeds: usize,
    /// Samples safe at every speed of the grid.
    pub always_safe: usize,
    /// Samples damaging at every speed.
    pub always_dc: usize,
    /// Mean over samples of max(p, 1 − p), p the grid's share of DC speeds: the Bayes
    /// accuracy given the settled scene (biased up by the grid's finite size, so still a
    /// bound).
    pub ceiling: Share,
    /// That predictor (DC when p > 1/2, a coin at 1/2) scored against the recorded labels,
    /// whose speeds are independent draws beside the grid: what it achieves, not a bound.
    pub scene_oracle: Share,
}

impl LabelCeiling {
    /// The summary of `samples` (all on one grid).
    pub fn of(samples: &[Relabelled]) -> Self {
        let p = |s: &Relabelled| s.p_dc();
        Self {
            samples: samples.len(),
            speeds: samples.first().map_or(0, |s| s.speeds.len()),
            always_safe: samples.iter().filter(|s| p(s) == 0.0).count(),
            always_dc: samples.iter().filter(|s| p(s) == 1.0).count(),
            ceiling: Share::of(samples.iter().map(|s| p(s).max(1.0 - p(s)))),
            scene_oracle: Share::of(samples.iter().map(|s| {
                let vote = p(s) - 0.5;
                match (vote == 0.0, (vote > 0.0) == s.recorded_dc) {
                    (true, _) => 0.5,
                    (false, true) => 1.0,
                    (false, false) => 0.0,
                }
            })),
        }
    }

    /// Samples whose label changes with the speed.
    pub fn ambiguous(&self) -> usize {
        self.samples - self.always_safe - self.always_dc
    }
}

/// A model's per-sample test accuracy split by whether the speed can change the label.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AgainstCeiling {
    /// What was scored (e.g. `LOG:ROW`).
    pub name: String,
    /// Its accuracy over all samples.
    pub all: Share,
    /// Over the samples whose label the speed does not change.
    pub fixed: Share,
    /// Over the samples whose label it does.
    pub ambiguous: Share,
    /// The share of its errors on the ambiguous samples.
    pub errors_on_ambiguous: f64,
}

impl AgainstCeiling {
    /// `accuracy[i]` (0..=1, a mean over trials) is the model's on `samples[i]`.
    pub fn of(name: &str, samples: &[Relabelled], accuracy: &[f64]) -> Self {
        let fixed = |s: &Relabelled| s.dc.iter().all(|d| *d == s.dc[0]);
        let pick = |want: bool| {
            samples
                .iter()
                .zip(accuracy)
                .filter(move |(s, _)| fixed(s) == want)
                .map(|(_, a)| *a)
        };
        let errors = |it: &mut dyn Iterator<Item = f64>| it.map(|a| 1.0 - a).sum::<f64>();
        let all_errors = errors(&mut accuracy.iter().copied());
        Self {
            name: name.to_string(),
            all: Share::of(accuracy.iter().copied()),
            fixed: Share::of(pick(true)),
            ambiguous: Share::of(pick(false)),
            errors_on_ambiguous: errors(&mut pick(false)) / all_errors.max(f64::MIN_POSITIVE),
        }
    }
}

/// The report's Markdown: the ceiling, then each model against it.
pub fn markdown(c: &LabelCeiling, against: &[AgainstCeiling]) -> String {
    let pct = |n: usize| 100.0 * n as f64 / c.samples.max(1) as f64;
    let mut md = format!(
        "{} samples, each placed again at {} hand speeds (0.05–0.10 m/s):\n\n\
         | | share |\n|---|---:|\n\
         | safe at every speed | {:.1} % |\n| DC at every speed | {:.1} % |\n\
         | label changes with the speed | {:.1} % |\n\
         | **ceiling**: Bayes accuracy given the settled scene, speed unknown | **{}** |\n\
         | that predictor against the recorded labels | {} |\n",
        c.samples,
        c.speeds,
        pct(c.always_safe),
        pct(c.always_dc),
        pct(c.ambiguous()),
        c.ceiling,
        c.scene_oracle
    );
    if !against.is_empty() {
        md.push_str(
            "\n| model | accuracy | where the speed cannot change the label | where it can | its errors there |\n|---|---:|---:|---:|---:|\n",
        );
        for a in against {
            md.push_str(&format!(
                "| {} | {} | {} | {} | {:.1} % |\n",
                a.name,
                a.all,
                a.fixed,
                a.ambiguous,
                100.0 * a.errors_on_ambiguous
            ));
        }
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(recorded_dc: bool, dc: &[bool]) -> Relabelled {
        Relabelled {
            id: "000000".into(),
            recorded_speed: 0.07,
            recorded_dc,
            speeds: vec![0.06; dc.len()],
            dc: dc.to_vec(),
        }
    }

    #[test]
    fn the_ceiling_averages_the_majority_share() {
        let s = [
            sample(false, &[false, false, false, false]),
            sample(true, &[true, true, true, true]),
            sample(true, &[true, true, true, false]),
            sample(false, &[true, true, false, false]),
        ];
        let c = LabelCeiling::of(&s);
        assert_eq!(
            (c.samples, c.speeds, c.always_safe, c.always_dc),
            (4, 4, 1, 1)
        );
        assert_eq!(c.ambiguous(), 2);
        assert!((c.ceiling.mean - (1.0 + 1.0 + 0.75 + 0.5) / 4.0).abs() < 1e-12);
        // Right, right, right (DC at 3/4), a coin at 1/2.
        assert!((c.scene_oracle.mean - 3.5 / 4.0).abs() < 1e-12);
        assert!(c.ceiling.half_width > 0.0);
    }

    #[test]
    fn a_model_is_split_by_whether_the_speed_matters() {
        let s = [
            sample(false, &[false, false]),
            sample(true, &[true, true]),
            sample(true, &[true, false]),
            sample(false, &[true, false]),
        ];
        let a = AgainstCeiling::of("m", &s, &[1.0, 0.5, 0.0, 1.0]);
        assert!((a.all.mean - 0.625).abs() < 1e-12);
        assert!((a.fixed.mean - 0.75).abs() < 1e-12);
        assert!((a.ambiguous.mean - 0.5).abs() < 1e-12);
        // Errors 0.5 on fixed samples, 1.0 on ambiguous ones.
        assert!((a.errors_on_ambiguous - 1.0 / 1.5).abs() < 1e-12);
        let md = markdown(&LabelCeiling::of(&s), &[a]);
        assert!(md.contains("| m | 62.50 ±"), "{md}");
        assert!(md.contains("50.0 %"), "{md}");
    }
}
