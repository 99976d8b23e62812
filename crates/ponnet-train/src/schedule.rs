//! The learning rate over a run: an optional linear warm-up, then the rate held (the
//! paper's recipe) or brought down along a half cosine to zero at the run's last step.

use serde::{Deserialize, Serialize};

/// What the learning rate does after the warm-up.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum LrSchedule {
    /// Held at the configured rate (the paper's recipe).
    #[default]
    Constant,
    /// `rate · (1 + cos(π · t)) / 2`, `t` the share of the post-warm-up steps done: a short
    /// run ends on small steps instead of stopping mid-stride.
    Cosine,
}

impl LrSchedule {
    /// Whether this is the paper's constant rate (left out of saved plans and configs).
    pub fn is_constant(&self) -> bool {
        *self == Self::Constant
    }

    /// The rate of optimiser step `step` (0-based) of a run of `total` steps whose first
    /// `warmup` steps ramp up linearly: `(step + 1) / warmup` of `rate` during the warm-up,
    /// then as the schedule says.
    pub fn rate_at(self, rate: f64, warmup: usize, step: usize, total: usize) -> f64 {
        if step < warmup {
            return rate * (step + 1) as f64 / warmup as f64;
        }
        match self {
            Self::Constant => rate,
            Self::Cosine => {
                let span = total.saturating_sub(warmup).max(1);
                let t = ((step - warmup) as f64 / span as f64).min(1.0);
                rate * 0.5 * (1.0 + (std::f64::consts::PI * t).cos())
            }
        }
    }
}

ponnet_data::closed_names!(LrSchedule, "learning-rate schedule", Constant => "constant", Cosine => "cosine");

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_warm_up_rises_linearly_then_the_rate_is_held_or_follows_the_cosine() {
        let rates = |s: LrSchedule, warmup| -> Vec<f64> {
            (0..10).map(|k| s.rate_at(2.0, warmup, k, 10)).collect()
        };
        assert_eq!(rates(LrSchedule::Constant, 0), [2.0; 10]);
        assert_eq!(
            rates(LrSchedule::Constant, 4)[..5],
            [0.5, 1.0, 1.5, 2.0, 2.0]
        );
        let cos = rates(LrSchedule::Cosine, 2);
        assert_eq!(cos[..3], [1.0, 2.0, 2.0]);
        assert!(
            (cos[6] - 1.0).abs() < 1e-12,
            "half way down after 4 of 8 steps"
        );
        assert!(cos[2..].windows(2).all(|w| w[1] < w[0]), "{cos:?}");
        assert!(cos[9] > 0.0 && cos[9] < 0.1, "{cos:?}");
        assert_eq!(
            LrSchedule::Cosine.rate_at(2.0, 0, 12, 10),
            0.0,
            "past the end"
        );
    }

    #[test]
    fn schedules_parse_print_and_name_the_choices() {
        for s in [LrSchedule::Constant, LrSchedule::Cosine] {
            assert_eq!(s.to_string().parse::<LrSchedule>().unwrap(), s);
            assert_eq!(serde_json::to_string(&s).unwrap(), format!("\"{s}\""));
        }
        let err = "linear".parse::<LrSchedule>().unwrap_err().to_string();
        assert!(
            err.contains("linear") && err.contains("constant, cosine"),
            "{err}"
        );
    }
}
