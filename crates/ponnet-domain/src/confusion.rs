//! The 2×2 confusion matrix every report uses (trainer, evaluation, baseline, CLI), in the
//! paper's Table "conf" layout: rows = true NDC/DC, columns = predicted NDC/DC.

use serde::{Deserialize, Serialize};

/// A 2×2 confusion matrix: `m[true][predicted]`, 0 = NDC, 1 = DC.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Confusion {
    /// Counts.
    pub m: [[u64; 2]; 2],
}

impl Confusion {
    /// Adds one prediction.
    pub fn add(&mut self, truth: usize, predicted: usize) {
        self.m[truth.min(1)][predicted.min(1)] += 1;
    }

    /// Samples counted.
    pub fn total(&self) -> u64 {
        self.m.iter().flatten().sum()
    }

    /// Fraction correct (0 when empty).
    pub fn accuracy(&self) -> f64 {
        let t = self.total();
        if t == 0 {
            0.0
        } else {
            (self.m[0][0] + self.m[1][1]) as f64 / t as f64
        }
    }

    /// Accuracy of the majority true class (what a constant guess scores; 0 when empty).
    pub fn majority_rate(&self) -> f64 {
        let t = self.total();
        if t == 0 {
            return 0.0;
        }
        let dc = self.m[1][0] + self.m[1][1];
        dc.max(t - dc) as f64 / t as f64
    }

    /// The class every counted sample was called, when all were called one (0 = NDC, 1 =
    /// DC): a constant answer, whatever its accuracy. `None` when empty or when both occur.
    pub fn one_class(&self) -> Option<usize> {
        let called = |c: usize| self.m[0][c] + self.m[1][c];
        match (called(0), called(1)) {
            (0, 0) => None,
            (_, 0) => Some(0),
            (0, _) => Some(1),
            _ => None,
        }
    }

    /// Adds another matrix.
    pub fn merge(&mut self, other: &Confusion) {
        for i in 0..2 {
            for j in 0..2 {
                self.m[i][j] += other.m[i][j];
            }
        }
    }

    /// Markdown table.
    pub fn markdown(&self, title: &str) -> String {
        format!(
            "| {title} | pred. NDC | pred. DC |\n|---|---:|---:|\n| true NDC | {} | {} |\n| true DC | {} | {} |\n",
            self.m[0][0], self.m[0][1], self.m[1][0], self.m[1][1]
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_class_names_a_constant_answer_only() {
        assert_eq!(Confusion::default().one_class(), None);
        assert_eq!(
            Confusion {
                m: [[0, 962], [0, 1038]]
            }
            .one_class(),
            Some(1)
        );
        assert_eq!(
            Confusion {
                m: [[5, 0], [7, 0]]
            }
            .one_class(),
            Some(0)
        );
        assert_eq!(
            Confusion {
                m: [[5, 1], [7, 0]]
            }
            .one_class(),
            None
        );
    }
}
