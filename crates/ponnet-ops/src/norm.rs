//! Host kernels of BatchNorm in training mode on `f32` `[B, C, …]` buffers, in closed form,
//! with an optional residual sum and ReLU after it (`relu(bn(x) + r)`: a ResNet block's end).
//!
//! Forward: per channel the batch mean `μ` and biased variance `σ²` over `N = B·HW` values
//! (sums in `f64`), `z = γ·(x − μ)/√(σ² + ε) + β [+ r]`, `y = relu(z)` or `z`. Backward, with
//! `g = dy·[y > 0]` (or `dy` without ReLU; also the residual's gradient) and
//! `x̂ = (x − μ)/√(σ² + ε)`: `dβ = Σ g`, `dγ = Σ g·x̂`, `dx = γ/√(σ² + ε) · (g − dβ/N − x̂·dγ/N)`.
//!
//! Every pass runs over the `B·C` planes in parallel; per-plane partial sums are added per
//! channel in image order, so results do not depend on the thread count.

use rayon::prelude::*;

use crate::isa::multiversion;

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

    /// Planes per parallel task: at least [`TASK`] values (layer4's planes hold 4 to 49).
    fn min_planes(&self) -> usize {
        TASK.div_ceil(self.plane.max(1))
    }

    /// Per-plane sums (`f(plane index)`, planes in parallel) added per channel.
    fn per_channel(&self, f: impl Fn(usize) -> [f64; 2] + Sync + Send) -> Vec<[f64; 2]> {
        let planes: Vec<[f64; 2]> = (0..self.batch * self.channels)
            .into_par_iter()
            .with_min_len(self.min_planes())
            .map(f)
            .collect();
        channel_totals(&planes, self.channels)
    }

    /// Plane `j` of `v` (`j = image·C + channel`).
    fn plane<'a>(&self, v: &'a [f32], j: usize) -> &'a [f32] {
        &v[j * self.plane..(j + 1) * self.plane]
    }
}

/// Per-plane `[a, b]` sums (`[B·C]`, image-major) added per channel in image order.
fn channel_totals(planes: &[[f64; 2]], channels: usize) -> Vec<[f64; 2]> {
    let mut totals = vec![[0.0; 2]; channels];
    for (j, [a, b]) in planes.iter().enumerate() {
        let t = &mut totals[j % channels];
        t[0] += a;
        t[1] += b;
    }
    totals
}

/// Values per parallel task, at least.
const TASK: usize = 4096;

/// Lanes of the `f64` accumulators (independent sums the compiler can vectorise).
const LANES: usize = 8;

multiversion! {
    /// `Σ f(i, v[i])` in `f64`, in `LANES` interleaved partial sums (the same order, so the
    /// same bits, at every vector width).
    fn sum(v: &[f32], f: impl Fn(usize, f32) -> f64) -> f64 => sum_body
}

/// [`sum`]'s body (inlined into each instruction set's copy).
#[inline(always)]
fn sum_body(v: &[f32], f: impl Fn(usize, f32) -> f64) -> f64 {
    let mut acc = [0f64; LANES];
    let chunks = v.chunks_exact(LANES);
    let tail = chunks.remainder();
    for (c, chunk) in chunks.enumerate() {
        for (l, x) in chunk.iter().enumerate() {
            acc[l] += f(c * LANES + l, *x);
        }
    }
    let start = v.len() - tail.len();
    let rest: f64 = tail.iter().enumerate().map(|(i, x)| f(start + i, *x)).sum();
    acc.iter().sum::<f64>() + rest
}

/// The forward pass: the output and the per-channel batch mean and biased variance.
pub struct NormForward {
    /// `[B, C, …]`.
    pub output: Vec<f32>,
    /// `[C]`.
    pub mean: Vec<f32>,
    /// `[C]`, biased (divided by `N`).
    pub variance: Vec<f32>,
}

/// The gradients of the input, `γ`, `β` and (with a ReLU) the ReLU's input.
pub struct NormBackward {
    /// `[B, C, …]`.
    pub x: Vec<f32>,
    /// `[C]`.
    pub gamma: Vec<f32>,
    /// `[C]`.
    pub beta: Vec<f32>,
    /// `dy·[y > 0]`, `[B, C, …]`: the gradient of the ReLU's input and of the residual;
    /// `None` without ReLU (then it is `dy` itself).
    pub masked: Option<Vec<f32>>,
}

/// Batch statistics and `relu(bn(x) + residual)` (each part when asked for).
pub fn forward(
    g: &NormGeometry,
    x: &[f32],
    gamma: &[f32],
    beta: &[f32],
    residual: Option<&[f32]>,
    relu: bool,
    epsilon: f64,
) -> NormForward {
    let n = g.count();
    let means: Vec<f64> = g
        .per_channel(|j| [sum(g.plane(x, j), |_, v| v as f64), 0.0])
        .iter()
        .map(|s| s[0] / n)
        .collect();
    let vars: Vec<f64> = g
        .per_channel(|j| {
            let mean = means[j % g.channels];
            [sum(g.plane(x, j), |_, v| (v as f64 - mean).powi(2)), 0.0]
        })
        .iter()
        .map(|s| s[0] / n)
        .collect();
    // z = a·x + b per channel, a = γ/√(σ² + ε), b = β − μ·a.
    let affine: Vec<[f32; 2]> = (0..g.channels)
        .map(|c| {
            let a = gamma[c] as f64 / (vars[c] + epsilon).sqrt();
            [a as f32, (beta[c] as f64 - means[c] * a) as f32]
        })
        .collect();
    let floor = if relu { 0.0 } else { f32::NEG_INFINITY };
    let mut output = vec![0f32; x.len()];
    output
        .par_chunks_mut(g.plane)
        .with_min_len(g.min_planes())
        .enumerate()
        .for_each(|(j, dst)| {
            let residual = residual.map(|r| g.plane(r, j));
            affine_plane(dst, g.plane(x, j), residual, affine[j % g.channels], floor);
        });
    NormForward {
        output,
        mean: means.iter().map(|m| *m as f32).collect(),
        variance: vars.iter().map(|v| *v as f32).collect(),
    }
}

/// Gradients from the forward's input, `γ`, batch statistics, its output when it ended in a
/// ReLU (`relu_output`), and the output gradient.
#[allow(clippy::too_many_arguments)]
pub fn backward(
    g: &NormGeometry,
    x: &[f32],
    gamma: &[f32],
    mean: &[f32],
    variance: &[f32],
    relu_output: Option<&[f32]>,
    epsilon: f64,
    dy: &[f32],
) -> NormBackward {
    let n = g.count();
    let inv_std: Vec<f64> = variance
        .iter()
        .map(|v| 1.0 / (*v as f64 + epsilon).sqrt())
        .collect();
    // Σ g and Σ g·(x − μ) per plane; with a ReLU, g is written out on the way.
    let plane_sums = |j: usize, gs: &[f32]| {
        let mu = mean[j % g.channels] as f64;
        let xs = g.plane(x, j);
        [
            sum(gs, |_, d| d as f64),
            sum(gs, |i, d| d as f64 * (xs[i] as f64 - mu)),
        ]
    };
    let (masked, sums) = match relu_output {
        Some(y) => {
            let mut m = vec![0f32; dy.len()];
            let planes: Vec<[f64; 2]> = m
                .par_chunks_mut(g.plane)
                .with_min_len(g.min_planes())
                .enumerate()
                .map(|(j, dst)| {
                    mask_plane(dst, g.plane(dy, j), g.plane(y, j));
                    plane_sums(j, dst)
                })
                .collect();
            (Some(m), channel_totals(&planes, g.channels))
        }
        None => (None, g.per_channel(|j| plane_sums(j, g.plane(dy, j)))),
    };
    let gs = masked.as_deref().unwrap_or(dy);
    // dx = k·(g − dβ/N − x̂·dγ/N) = k·g − k·is²·dγ/N·(x − μ) − k·dβ/N per channel, k = γ·is.
    let coef: Vec<[f32; 3]> = (0..g.channels)
        .map(|c| {
            let [db, dxm] = sums[c];
            let k = gamma[c] as f64 * inv_std[c];
            let slope = k * inv_std[c] * inv_std[c] * dxm / n;
            [
                k as f32,
                slope as f32,
                (-k * db / n + slope * mean[c] as f64) as f32,
            ]
        })
        .collect();
    let mut dx = vec![0f32; x.len()];
    dx.par_chunks_mut(g.plane).enumerate().for_each(|(j, dst)| {
        input_grad_plane(dst, g.plane(x, j), g.plane(gs, j), coef[j % g.channels]);
    });
    NormBackward {
        x: dx,
        gamma: sums
            .iter()
            .zip(&inv_std)
            .map(|(s, is)| (s[1] * is) as f32)
            .collect(),
        beta: sums.iter().map(|s| s[0] as f32).collect(),
        masked,
    }
}

multiversion! {
    /// One plane of `relu(a·x + b [+ residual])` (`floor` −∞ without ReLU), `ab = [a, b]`.
    fn affine_plane(
        dst: &mut [f32],
        src: &[f32],
        residual: Option<&[f32]>,
        ab: [f32; 2],
        floor: f32,
    ) => affine_plane_body
}

/// [`affine_plane`]'s body (inlined into each instruction set's copy).
#[inline(always)]
fn affine_plane_body(
    dst: &mut [f32],
    src: &[f32],
    residual: Option<&[f32]>,
    [a, b]: [f32; 2],
    floor: f32,
) {
    match residual {
        Some(r) => dst
            .iter_mut()
            .zip(src.iter().zip(r))
            .for_each(|(d, (s, r))| *d = (a * s + b + r).max(floor)),
        None => dst
            .iter_mut()
            .zip(src)
            .for_each(|(d, s)| *d = (a * s + b).max(floor)),
    }
}

multiversion! {
    /// One plane of `dy·[y > 0]`.
    fn mask_plane(dst: &mut [f32], dy: &[f32], y: &[f32]) => mask_plane_body
}

/// [`mask_plane`]'s body (inlined into each instruction set's copy).
#[inline(always)]
fn mask_plane_body(dst: &mut [f32], dy: &[f32], y: &[f32]) {
    dst.iter_mut()
        .zip(dy.iter().zip(y))
        .for_each(|(d, (dv, yv))| *d = if *yv > 0.0 { *dv } else { 0.0 });
}

multiversion! {
    /// One plane of the input gradient `k·g − slope·x + offset`, `coef = [k, slope, offset]`.
    fn input_grad_plane(dst: &mut [f32], x: &[f32], gs: &[f32], coef: [f32; 3]) => input_grad_plane_body
}

/// [`input_grad_plane`]'s body (inlined into each instruction set's copy).
#[inline(always)]
fn input_grad_plane_body(dst: &mut [f32], x: &[f32], gs: &[f32], [k, slope, offset]: [f32; 3]) {
    dst.iter_mut()
        .zip(x.iter().zip(gs))
        .for_each(|(d, (xv, gv))| *d = k * gv - slope * xv + offset);
}
