//! Host kernel of one Adam step, fused: the two moments and the parameter updated in one pass
//! over each parameter's values (Burn's Adam makes a dozen tensor passes of its own).
//!
//! The update is Burn's (`burn::optim::Adam`): `m ← β₁m + (1−β₁)g`, `v ← β₂v + (1−β₂)g²`,
//! `p ← p − lr · m·c / (√v + ε·√(1−β₂ᵗ))` with `c = √(1−β₂ᵗ) / (1−β₁ᵗ)`.

use rayon::prelude::*;

use crate::isa::multiversion;

/// The hyper-parameters of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamStep {
    /// Learning rate.
    pub lr: f64,
    /// Decay of the first moment.
    pub beta_1: f32,
    /// Decay of the second moment.
    pub beta_2: f32,
    /// Added to `√v` (scaled by the bias correction, as Burn does).
    pub epsilon: f32,
    /// The step's number, from 1.
    pub time: usize,
}

impl AdamStep {
    /// `(c, ε·√(1−β₂ᵗ))` of the update.
    pub fn factors(&self) -> (f32, f32) {
        let t = self.time as i32;
        let bc2 = (1.0 - self.beta_2.powi(t)).sqrt();
        (bc2 / (1.0 - self.beta_1.powi(t)), self.epsilon * bc2)
    }
}

/// Values per parallel task.
const CHUNK: usize = 1 << 14;

/// Updates `param`, `m` and `v` in place from `grad`.
pub fn step(s: &AdamStep, param: &mut [f32], grad: &[f32], m: &mut [f32], v: &mut [f32]) {
    let (c, eps) = s.factors();
    let (b1, b2, lr) = (s.beta_1, s.beta_2, s.lr as f32);
    param
        .par_chunks_mut(CHUNK)
        .zip(grad.par_chunks(CHUNK))
        .zip(m.par_chunks_mut(CHUNK).zip(v.par_chunks_mut(CHUNK)))
        .for_each(|((p, g), (m, v))| chunk(p, g, m, v, [b1, b2, lr, c, eps]));
}

multiversion! {
    /// [`step`] on one chunk; `k = [β₁, β₂, lr, c, ε·√(1−β₂ᵗ)]`.
    fn chunk(p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], k: [f32; 5]) => chunk_body
}

/// [`chunk`]'s body (inlined into each instruction set's copy).
#[inline(always)]
fn chunk_body(p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], k: [f32; 5]) {
    let [b1, b2, lr, c, eps] = k;
    for (((p, g), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
        *m = b1 * *m + (1.0 - b1) * g;
        *v = b2 * *v + (1.0 - b2) * g * g;
        *p -= lr * (*m * c / (v.sqrt() + eps));
    }
}
