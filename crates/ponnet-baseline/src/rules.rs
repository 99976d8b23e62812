//! Reference rules of the difficulty report: a small logistic regression over hand-made
//! features, a one-feature threshold tuned on the validation split, and the depth feature
//! "free distance" (from the placing point to the nearest pixel standing above the support
//! plane).

use crate::depth_stats::DepthStats;
use crate::free_area::Placement;
use crate::planes::Segmentation;

/// A logistic regression over standardised features, fit by gradient descent.
#[derive(Debug, Clone, PartialEq)]
pub struct Logistic {
    mean: Vec<f32>,
    scale: Vec<f32>,
    weights: Vec<f32>,
    bias: f32,
}

impl Logistic {
    /// Fits `y ~ σ(w·x + b)` (L2 1e-3, 500 full-batch steps); every row of `x` has the same
    /// length. An empty `x` fits the constant rule.
    pub fn fit(x: &[Vec<f32>], y: &[u8]) -> Self {
        let d = x.first().map_or(0, Vec::len);
        let n = x.len().max(1) as f32;
        let mean: Vec<f32> = (0..d)
            .map(|j| x.iter().map(|r| r[j]).sum::<f32>() / n)
            .collect();
        let scale: Vec<f32> = (0..d)
            .map(|j| {
                let v = x.iter().map(|r| (r[j] - mean[j]).powi(2)).sum::<f32>() / n;
                if v > 1e-12 { 1.0 / v.sqrt() } else { 0.0 }
            })
            .collect();
        let z: Vec<Vec<f32>> = x
            .iter()
            .map(|r| (0..d).map(|j| (r[j] - mean[j]) * scale[j]).collect())
            .collect();
        let (mut w, mut b) = (vec![0f32; d], 0f32);
        for _ in 0..500 {
            let (mut gw, mut gb) = (vec![0f32; d], 0f32);
            for (r, &t) in z.iter().zip(y) {
                let p = sigmoid(dot(&w, r) + b);
                let e = p - t as f32;
                for j in 0..d {
                    gw[j] += e * r[j];
                }
                gb += e;
            }
            for j in 0..d {
                w[j] -= 0.5 * (gw[j] / n + 1e-3 * w[j]);
            }
            b -= 0.5 * gb / n;
        }
        Self {
            mean,
            scale,
            weights: w,
            bias: b,
        }
    }

    /// p(DC) of one feature row.
    pub fn probability(&self, x: &[f32]) -> f32 {
        let z: Vec<f32> = (0..self.weights.len())
            .map(|j| (x[j] - self.mean[j]) * self.scale[j])
            .collect();
        sigmoid(dot(&self.weights, &z) + self.bias)
    }

    /// The decision at p = 0.5.
    pub fn decide(&self, x: &[f32]) -> bool {
        self.probability(x) >= 0.5
    }
}

fn sigmoid(v: f32) -> f32 {
    1.0 / (1.0 + (-v).exp())
}

fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// "DC when the feature is below the threshold" (or above, when `below` is false).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Threshold {
    /// The cut.
    pub value: f32,
    /// DC is predicted below the cut.
    pub below: bool,
}

impl Threshold {
    /// The cut and direction with the best accuracy on `(feature, label)` pairs.
    pub fn tune(values: &[f32], truth: &[u8]) -> Self {
        let mut cuts: Vec<f32> = values.iter().copied().filter(|v| v.is_finite()).collect();
        cuts.sort_by(f32::total_cmp);
        cuts.dedup();
        cuts.push(f32::MAX);
        let mut best = (
            0usize,
            Self {
                value: 0.0,
                below: true,
            },
        );
        for &c in &cuts {
            for below in [true, false] {
                let t = Self { value: c, below };
                let ok = values
                    .iter()
                    .zip(truth)
                    .filter(|(v, y)| t.decide(**v) == (**y == 1))
                    .count();
                if ok > best.0 {
                    best = (ok, t);
                }
            }
        }
        best.1
    }

    /// The decision for one value.
    pub fn decide(&self, v: f32) -> bool {
        if self.below {
            v < self.value
        } else {
            v >= self.value
        }
    }
}

/// Height above the support plane from which a pixel counts as standing on it, m.
pub const ABOVE_PLANE: f32 = 0.01;

/// Distance in the support plane from the placing point to the nearest pixel of the ROI
/// more than [`ABOVE_PLANE`] above the plane, m; the ROI's half-diagonal on the plane when
/// none stands out, 0 when no support plane is found.
pub fn free_distance(seg: &Segmentation, place: &Placement) -> f32 {
    DepthStats::of(seg, place).free_distance_roi
}
