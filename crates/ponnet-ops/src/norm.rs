//! Host kernels of BatchNorm in training mode on `f32` `[B, C, …]` buffers, in closed form.
//!
//! Forward: per channel the batch mean `μ` and biased variance `σ²` over `N = B·HW` values
//! (sums in `f64`), `y = γ·(x − μ)/√(σ² + ε) + β`. Backward, with `x̂ = (x − μ)/√(σ² + ε)`:
//! `dβ = Σ dy`, `dγ = Σ dy·x̂`, `dx = γ/√(σ² + ε) · (dy − dβ/N − x̂·dγ/N)`.

use rayon::prelude::*;

/// `[B, C, HW]` of a BatchNorm input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NormGeometry {
    /// Images.
    pub batch: usize,
    /// Channels (dimension 1).
    pub channels: usize,
    /// Values per channel and image (the product of the trailing dimensions).
    pub plane: usize,
}

impl NormGeometry {
    fn count(&self) -> f64 {
        (self.batch * self.plane) as f64
    }

    /// `f(sum over channel c)` for every channel, in parallel.
    fn per_channel(&self, f: impl Fn(usize) -> [f64; 2] + Sync + Send) -> Vec<[f64; 2]> {
        (0..self.channels).into_par_iter().map(f).collect()
    }

    /// The planes of channel `c`.
    fn planes<'a>(&self, v: &'a [f32], c: usize) -> impl Iterator<Item = &'a [f32]> {
        let (p, ch) = (self.plane, self.channels);
        (0..self.batch).map(move |i| &v[(i * ch + c) * p..(i * ch + c + 1) * p])
    }
}

/// The forward pass: the normalised output and the per-channel batch mean and biased
/// variance.
pub struct NormForward {
    /// `[B, C, …]`.
    pub output: Vec<f32>,
    /// `[C]`.
    pub mean: Vec<f32>,
    /// `[C]`, biased (divided by `N`).
    pub variance: Vec<f32>,
}

/// The gradients of the input, `γ` and `β`.
pub struct NormBackward {
    /// `[B, C, …]`.
    pub x: Vec<f32>,
    /// `[C]`.
    pub gamma: Vec<f32>,
    /// `[C]`.
    pub beta: Vec<f32>,
}

/// Batch statistics and the normalised output.
pub fn forward(
    g: &NormGeometry,
    x: &[f32],
    gamma: &[f32],
    beta: &[f32],
    epsilon: f64,
) -> NormForward {
    let n = g.count();
    let stats = g.per_channel(|c| {
        let mean = g.planes(x, c).flatten().map(|v| *v as f64).sum::<f64>() / n;
        let var = g
            .planes(x, c)
            .flatten()
            .map(|v| (*v as f64 - mean).powi(2))
            .sum::<f64>()
            / n;
        [mean, var]
    });
    // y = a·x + b per channel, a = γ/√(σ² + ε), b = β − μ·a.
    let affine: Vec<[f32; 2]> = stats
        .iter()
        .zip(gamma.iter().zip(beta))
        .map(|([mean, var], (gm, bt))| {
            let a = *gm as f64 / (var + epsilon).sqrt();
            [a as f32, (*bt as f64 - mean * a) as f32]
        })
        .collect();
    let mut output = vec![0f32; x.len()];
    output
        .par_chunks_mut(g.plane)
        .zip(x.par_chunks(g.plane))
        .enumerate()
        .for_each(|(j, (dst, src))| {
            let [a, b] = affine[j % g.channels];
            dst.iter_mut().zip(src).for_each(|(d, s)| *d = a * s + b);
        });
    NormForward {
        output,
        mean: stats.iter().map(|s| s[0] as f32).collect(),
        variance: stats.iter().map(|s| s[1] as f32).collect(),
    }
}

/// Gradients from the forward's input, `γ`, batch statistics and the output gradient.
pub fn backward(
    g: &NormGeometry,
    x: &[f32],
    gamma: &[f32],
    mean: &[f32],
    variance: &[f32],
    epsilon: f64,
    dy: &[f32],
) -> NormBackward {
    let n = g.count();
    let inv_std: Vec<f64> = variance
        .iter()
        .map(|v| 1.0 / (*v as f64 + epsilon).sqrt())
        .collect();
    let sums = g.per_channel(|c| {
        let (mu, is) = (mean[c] as f64, inv_std[c]);
        g.planes(x, c)
            .zip(g.planes(dy, c))
            .flat_map(|(xs, ds)| xs.iter().zip(ds))
            .fold([0.0, 0.0], |[s, sx], (xv, dv)| {
                let d = *dv as f64;
                [s + d, sx + d * (*xv as f64 - mu) * is]
            })
    });
    // dx = k·(dy − dβ/N − x̂·dγ/N) = k·dy − k·(x − μ)·is·dγ/N − k·dβ/N per channel, k = γ·is.
    let coef: Vec<[f32; 3]> = (0..g.channels)
        .map(|c| {
            let [db, dg] = sums[c];
            let k = gamma[c] as f64 * inv_std[c];
            let slope = k * inv_std[c] * dg / n;
            [
                k as f32,
                slope as f32,
                (-k * db / n + slope * mean[c] as f64) as f32,
            ]
        })
        .collect();
    let mut dx = vec![0f32; x.len()];
    dx.par_chunks_mut(g.plane)
        .zip(x.par_chunks(g.plane).zip(dy.par_chunks(g.plane)))
        .enumerate()
        .for_each(|(j, (dst, (xs, ds)))| {
            let [k, slope, offset] = coef[j % g.channels];
            dst.iter_mut()
                .zip(xs.iter().zip(ds))
                .for_each(|(d, (xv, dv))| *d = k * dv - slope * xv + offset);
        });
    NormBackward {
        x: dx,
        gamma: sums.iter().map(|s| s[1] as f32).collect(),
        beta: sums.iter().map(|s| s[0] as f32).collect(),
    }
}
