//! Host kernels of the 2-D convolution (groups 1, dilation 1) on `f32` NCHW buffers.
//!
//! With `W` in PyTorch's `[C_out, C_in·kh·kw]` layout and `col = im2col(x)` (`[K, P]`,
//! `K = C_in·kh·kw`, `P = OH·OW`), every pass is a GEMM:
//!
//! - forward: `y = W · col (+ bias, + residual, ReLU)` per image, written in NCHW in place
//!   (over the whole batch on the tiniest maps); 3×3 stride-1 "same" convolutions on maps of
//!   at least 12×12 take Winograd's F(2×2, 3×3) instead (`winograd.rs`), and stride-2
//!   convolutions of at most 4 input channels (the stem) a direct kernel (`direct.rs`);
//! - input gradient: `dcol = Wᵀ · dy`, then `col2im` (the adjoint of `im2col`) adds it into
//!   `dx`; per image on large maps, over the whole batch on small ones; on mid-sized maps a
//!   stride-1 "same" convolution's is a convolution of `dy` with the turned, transposed
//!   kernel instead;
//! - weight gradient: one GEMM over the batch, `dW = dy[C_out, B·P] · col[K, B·P]ᵀ`, instead
//!   of Burn's generic fallback (a convolution with the output gradient as kernel); in
//!   Winograd's domain where the forward takes Winograd's path (`winograd/gradient.rs`).
//!
//! Per-image passes spread the images over the threads when there are at least as many
//! as threads (single-threaded GEMMs); with fewer, each GEMM uses all threads.

use std::ops::Range;

use gemm::Parallelism;
use rayon::prelude::*;

use crate::isa::multiversion;

use crate::{direct, strided, winograd};

/// The shape of one convolution: input and output maps, kernel, stride and padding.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConvGeometry {
    /// Images in the batch.
    pub batch: usize,
    /// Input channels.
    pub c_in: usize,
    /// Output channels.
    pub c_out: usize,
    /// Input height and width.
    pub input: [usize; 2],
    /// Kernel height and width.
    pub kernel: [usize; 2],
    /// Stride (rows, columns).
    pub stride: [usize; 2],
    /// Padding: top, left, bottom, right.
    pub padding: [usize; 4],
}

impl ConvGeometry {
    /// Output height and width; `None` when the padded input is smaller than the kernel or
    /// a stride is 0.
    pub fn output(&self) -> Option<[usize; 2]> {
        let [pt, pl, pb, pr] = self.padding;
        let [h, w] = self.input;
        let (hp, wp) = (h + pt + pb, w + pl + pr);
        let [kh, kw] = self.kernel;
        let [sh, sw] = self.stride;
        (hp >= kh && wp >= kw && sh > 0 && sw > 0).then(|| [(hp - kh) / sh + 1, (wp - kw) / sw + 1])
    }

    fn out(&self) -> [usize; 2] {
        self.output().expect("geometry checked by the caller")
    }

    /// `K = C_in·kh·kw`, the columns of the weight matrix.
    fn k(&self) -> usize {
        self.c_in * self.kernel[0] * self.kernel[1]
    }

    /// Pixels per input plane.
    fn hw(&self) -> usize {
        self.input[0] * self.input[1]
    }

    /// Pixels per output plane.
    fn p(&self) -> usize {
        let [oh, ow] = self.out();
        oh * ow
    }

    /// A 1×1 stride-1 unpadded convolution: `col` is the input itself.
    fn direct(&self) -> bool {
        self.kernel == [1, 1] && self.stride == [1, 1] && self.padding == [0; 4]
    }
}

/// What the forward pass adds after the convolution.
#[derive(Debug, Clone, Copy, Default)]
pub struct Epilogue<'a> {
    /// `[C_out]`, added per channel.
    pub bias: Option<&'a [f32]>,
    /// `[B, C_out, OH, OW]`, added element-wise.
    pub residual: Option<&'a [f32]>,
    /// Whether ReLU follows.
    pub relu: bool,
}

impl Epilogue<'_> {
    /// The floor of the output: 0 with ReLU, −∞ without.
    pub(crate) fn floor(&self) -> f32 {
        if self.relu { 0.0 } else { f32::NEG_INFINITY }
    }
}

/// `dst = max(src + bias [+ residual], floor)`: one output row of an epilogue.
#[inline(always)]
pub(crate) fn finish_row(
    dst: &mut [f32],
    src: &[f32],
    bias: f32,
    residual: Option<&[f32]>,
    floor: f32,
) {
    match residual {
        Some(r) => dst
            .iter_mut()
            .zip(src.iter().zip(r))
            .for_each(|(d, (s, r))| *d = (s + bias + r).max(floor)),
        None => dst
            .iter_mut()
            .zip(src)
            .for_each(|(d, s)| *d = (s + bias).max(floor)),
    }
}

/// `act(conv(x, w) + bias + residual)`: `x` `[B, C_in, H, W]`, `w` `[C_out, K]`, the result
/// `[B, C_out, OH, OW]`.
pub fn forward(g: &ConvGeometry, x: &[f32], w: &[f32], epilogue: Epilogue<'_>) -> Vec<f32> {
    if winograd::applies(g) {
        return winograd::forward(g, x, w, epilogue);
    }
    if direct::applies(g) {
        return direct::forward(g, x, w, epilogue);
    }
    if g.batch > 1 && g.p() < FORWARD_BATCHED_BELOW {
        return forward_batched(g, x, w, epilogue);
    }
    let (p, c_out, hw) = (g.p(), g.c_out, g.hw());
    let mut out = vec![0f32; g.batch * c_out * p];
    let per_image = |(i, dst): (usize, &mut [f32]), par: Parallelism| {
        // dst starts as bias (+ residual) and the GEMM accumulates onto it; without either
        // (the convolutions before a BatchNorm in training) the GEMM writes it.
        let accumulate = epilogue.bias.is_some() || epilogue.residual.is_some();
        let res = epilogue
            .residual
            .map(|r| &r[i * c_out * p..(i + 1) * c_out * p]);
        for (c, plane) in dst.chunks_mut(p).enumerate().filter(|_| accumulate) {
            let b = epilogue.bias.map_or(0.0, |b| b[c]);
            match res {
                Some(r) => plane
                    .iter_mut()
                    .zip(&r[c * p..(c + 1) * p])
                    .for_each(|(v, r)| *v = b + r),
                None => plane.fill(b),
            }
        }
        let src = &x[i * g.c_in * hw..(i + 1) * g.c_in * hw];
        if let Some(rows) = col_block_rows(g, par) {
            blocked_gemm(g, src, w, (dst, accumulate), rows, par);
        } else {
            full_gemm(g, src, w, (dst, accumulate), par);
        }
        if epilogue.relu {
            dst.iter_mut().for_each(|v| *v = v.max(0.0));
        }
    };
    over_images(out.chunks_mut(c_out * p), g.batch, per_image);
    out
}

/// Where one image's im2col buffer would be larger than this many floats (layer2's strided
/// 3×3 at 224²: 576 × 28², 1.8 MB; a stem that the direct kernel does not take: 147 × 112²,
/// 7.4 MB, written and then read back from memory), it is built and
/// multiplied in blocks of whole output rows of about this size, each block in the
/// thread's L2 cache.
const COL_BLOCK: usize = 64 * 1024;

/// Output columns of a block at least: thinner GEMMs leave the microkernel's 6 columns
/// half empty (layer4's 7-pixel rows stay one block).
const MIN_BLOCK_COLUMNS: usize = 128;

/// The output rows per block of [`blocked_gemm`] for `g`, or `None` where one im2col of the
/// whole image is best: a direct 1×1, a buffer under [`COL_BLOCK`], a stride-1 "same"
/// convolution (whose rows [`fill_row`] copies whole), or fewer blocks than `par` has
/// threads.
fn col_block_rows(g: &ConvGeometry, par: Parallelism) -> Option<usize> {
    let [oh, ow] = g.out();
    let same = g.stride == [1, 1] && g.out() == g.input;
    if g.direct() || same || g.k() * g.p() <= COL_BLOCK {
        return None;
    }
    let rows = (COL_BLOCK / (g.k() * ow)).max(MIN_BLOCK_COLUMNS.div_ceil(ow));
    let blocks = oh.div_ceil(rows);
    let threads = match par {
        Parallelism::Rayon(n) => n,
        _ => 1,
    };
    (blocks >= threads.max(2)).then(|| oh.div_ceil(blocks))
}

/// `dst[C_out, P] (+)= W · im2col(src)` (`+=` when `accumulate`), blocks of `rows` output
/// rows at a time (over the threads when `par`): each block's im2col rows, then its GEMM
/// on all output channels.
fn blocked_gemm(
    g: &ConvGeometry,
    src: &[f32],
    w: &[f32],
    (dst, accumulate): (&mut [f32], bool),
    rows: usize,
    par: Parallelism,
) {
    let ([oh, ow], k, c_out, p) = (g.out(), g.k(), g.c_out, g.p());
    assert_eq!(dst.len(), c_out * p, "one image's output");
    let out = SharedOutput(dst.as_mut_ptr());
    let block = |b: usize| {
        let oy = b * rows..((b + 1) * rows).min(oh);
        let n = oy.len() * ow;
        with_buffer(&SCRATCH, k * n, |col| {
            for (r, row) in col.chunks_mut(n).enumerate() {
                fill_row(g, r, src, oy.clone(), row);
            }
            // SAFETY: the block's columns oy.start·OW .. + n of the c_out rows (stride P)
            // lie inside dst, and no other block writes them; w is c_out×k and col k×n.
            unsafe {
                gemm_raw(
                    [c_out, n, k],
                    out.at(oy.start * ow),
                    (1, p),
                    accumulate,
                    (w, (1, k)),
                    (col, (1, n)),
                    Parallelism::None,
                )
            }
        })
    };
    match par {
        Parallelism::Rayon(_) => (0..oh.div_ceil(rows)).into_par_iter().for_each(block),
        _ => (0..oh.div_ceil(rows)).for_each(block),
    }
}

/// `dst[C_out, P] (+)= W · im2col(src)` (`+=` when `accumulate`) on one im2col of the
/// whole image (threaded over blocks of output channels when `par`).
fn full_gemm(
    g: &ConvGeometry,
    src: &[f32],
    w: &[f32],
    (dst, accumulate): (&mut [f32], bool),
    par: Parallelism,
) {
    let (p, k, c_out) = (g.p(), g.k(), g.c_out);
    with_col(g, src, par, |col| {
        // dst[C_out, P] (+)= W[C_out, K] · col[K, P]
        let rows = |n: usize, dst: &mut [f32], w: &[f32]| {
            // SAFETY: dst is n×p, w n×k and col k×p, all row-major and in bounds.
            unsafe {
                matmul(
                    n,
                    p,
                    k,
                    dst,
                    (1, p),
                    accumulate,
                    w,
                    (1, k),
                    col,
                    (1, p),
                    Parallelism::None,
                )
            }
        };
        match par {
            // Output-channel parallelism: each thread one block of rows of W (and dst);
            // better than gemm's own split on the small maps of layer3/4 and the branches.
            Parallelism::Rayon(n) => {
                let block = c_out.div_ceil(n);
                dst.par_chunks_mut(block * p)
                    .zip(w.par_chunks(block * k))
                    .for_each(|(d, wt)| rows(d.len() / p, d, wt));
            }
            _ => rows(c_out, dst, w),
        }
    });
}

/// Whether [`forward_transformed`] reads the transformed kernels for `g` (where the map is
/// large enough): 3×3, stride 1, padding 1, 16 channels or more in and out. `g.batch` and
/// `g.input` are not read.
pub fn takes_transformed_kernels(g: &ConvGeometry) -> bool {
    winograd::kernels_apply(g)
}

/// 3×3 kernels `w` `[C_out, C_in·9]` in the domain of Winograd's F(2×2, 3×3),
/// `[16, C_out, C_in]`, followed, for kernels of at most 128² channel pairs, by their 36
/// entries of F(4×4, 3×3) (`[52, C_out, C_in]` in all): what [`forward`] computes from `w`
/// on every call that takes a Winograd path, once for [`forward_transformed`].
pub fn transform_kernels(w: &[f32]) -> Vec<f32> {
    winograd::transform_weights(w)
}

/// [`forward`] with `kernels` = [`transform_kernels`] of the same `w`: the same result,
/// without transforming `w` again (`kernels` read where Winograd's path is taken, `w`
/// elsewhere).
///
/// # Panics
/// If `kernels` is not as long as [`transform_kernels`] makes it.
pub fn forward_transformed(
    g: &ConvGeometry,
    x: &[f32],
    w: &[f32],
    kernels: &[f32],
    epilogue: Epilogue<'_>,
) -> Vec<f32> {
    let pairs = g.c_out * g.c_in;
    assert_eq!(
        kernels.len(),
        winograd::entries(pairs) * pairs,
        "transformed kernels' length"
    );
    if winograd::applies(g) {
        return winograd::transformed_forward(g, x, kernels, epilogue);
    }
    forward(g, x, w, epilogue)
}

/// The input gradient `dx` `[B, C_in, H, W]` from `dy` `[B, C_out, OH, OW]` and `w`.
pub fn input_grad(g: &ConvGeometry, w: &[f32], dy: &[f32]) -> Vec<f32> {
    // Mid-sized maps, and large ones where the convolution of dy takes Winograd's path.
    let takes = |gt: &ConvGeometry| {
        g.p() >= TRANSPOSED_FROM && (g.p() < BATCHED_BELOW || winograd::applies(gt))
    };
    if let Some(gt) = transposed(g).filter(takes) {
        let wt = flipped_transposed(g, w);
        return forward(&gt, dy, &wt, Epilogue::default());
    }
    if batched(g) {
        return input_grad_batched(g, w, dy);
    }
    let (p, k, c_out, hw) = (g.p(), g.k(), g.c_out, g.hw());
    let mut dx = vec![0f32; g.batch * g.c_in * hw];
    let per_image = |(i, dst): (usize, &mut [f32]), par: Parallelism| {
        let dyi = &dy[i * c_out * p..(i + 1) * c_out * p];
        // dcol[K, P] = Wᵀ[K, C_out] · dy[C_out, P]; for a direct 1×1 dcol is dx itself.
        if g.direct() {
            transposed_weight_gemm(dst, par, k, p, c_out, w, dyi);
            return;
        }
        with_buffer(&SCRATCH, k * p, |dcol| {
            transposed_weight_gemm(dcol, par, k, p, c_out, w, dyi);
            col2im(g, dcol, dst, matches!(par, Parallelism::Rayon(_)));
        });
    };
    over_images(dx.chunks_mut(g.c_in * hw), g.batch, per_image);
    dx
}

/// Maps of at least this many pixels (and fewer than [`BATCHED_BELOW`], or any larger where
/// that convolution takes Winograd's path) take the input gradient of a "same" convolution
/// as a convolution of `dy` ([`transposed`]): per image, images over the threads, its GEMMs
/// are deeper than the batched `Wᵀ · dy` (b8, 3×3: 64→64 at 24² 3.3–3.4 vs 4.6–4.7 ms,
/// 128→128 at 12² 3.3–3.4 vs 3.8–3.9 ms); on smaller maps the batched GEMM is faster
/// (512→512 at 2²: 2.2–2.5 vs 5.8–8.1 ms). On larger ones col2im per image beat the im2col
/// GEMM (64→64 at 56²: 21–25 vs 29–30 ms) but not Winograd (b16, 64→64, medians of 8
/// interleaved pairs: 6.3 vs 9.0 ms at 32², 18.0 vs 28.6 ms at 56²).
const TRANSPOSED_FROM: usize = 64;

/// The input gradient of a stride-1 convolution whose output has its input's size (the
/// 3×3 "same" convolutions) as a convolution of `dy`: `dx = conv(dy, w')` with
/// `w'[ci, co, ki, kj] = w[co, ci, kh−1−ki, kw−1−kj]`, padded by `k − 1 − pad`. `None` for
/// the other convolutions.
fn transposed(g: &ConvGeometry) -> Option<ConvGeometry> {
    let [pt, pl, pb, pr] = g.padding;
    let [kh, kw] = g.kernel;
    let same = g.stride == [1, 1] && g.out() == g.input && !g.direct();
    (same && pt.max(pb) < kh && pl.max(pr) < kw).then(|| ConvGeometry {
        batch: g.batch,
        c_in: g.c_out,
        c_out: g.c_in,
        input: g.input,
        kernel: g.kernel,
        stride: [1, 1],
        padding: [kh - 1 - pt, kw - 1 - pl, kh - 1 - pb, kw - 1 - pr],
    })
}

/// `w` `[C_out, C_in, kh, kw]` → `w'` `[C_in, C_out, kh, kw]`, each kernel turned by 180°.
fn flipped_transposed(g: &ConvGeometry, w: &[f32]) -> Vec<f32> {
    let taps = g.kernel[0] * g.kernel[1];
    let mut out = vec![0f32; w.len()];
    out.par_chunks_mut(g.c_out * taps)
        .enumerate()
        .for_each(|(ci, dst)| {
            for (co, kernel) in dst.chunks_mut(taps).enumerate() {
                let src = &w[(co * g.c_in + ci) * taps..(co * g.c_in + ci + 1) * taps];
                kernel
                    .iter_mut()
                    .zip(src.iter().rev())
                    .for_each(|(d, s)| *d = *s);
            }
        });
    out
}

/// Forward passes on maps of fewer pixels than this (layer4's 2×2, 3×3 and 4×4 at 64², 96²
/// and 128² input) are one GEMM over the batch: per image they are too thin for the vector
/// units (b8, 3×3 512→512: 2.6–3.0 vs 4.8–5.7 ms at 2², 4.6–4.7 vs 6.6–6.7 ms at 3²; at 4²
/// on Zen 5, where gemm turns a 16-pixel image into 16-row products, 2.6–3.8 vs 4.2–4.8 ms;
/// at 7² and 8² one GEMM per image is faster).
const FORWARD_BATCHED_BELOW: usize = 17;

/// [`forward`] as one GEMM over the batch, `y[C_out, B·P] = W · col[K, B·P]` threaded by gemm,
/// then the epilogue on the way back to `[B, C_out, P]`.
fn forward_batched(g: &ConvGeometry, x: &[f32], w: &[f32], epilogue: Epilogue<'_>) -> Vec<f32> {
    let (p, k, c_out) = (g.p(), g.k(), g.c_out);
    let n = g.batch * p;
    let mut y_t = vec![0f32; c_out * n];
    let mut gemm_with = |col: &[f32]| {
        // SAFETY: y_t is c_out×n, w c_out×k, col k×n, all row-major.
        unsafe {
            matmul(
                c_out,
                n,
                k,
                &mut y_t,
                (1, n),
                false,
                w,
                (1, k),
                col,
                (1, n),
                gemm_parallelism(),
            )
        }
    };
    if g.direct() {
        gemm_with(&channels_first(x, [g.batch, g.c_in, p]));
    } else {
        with_buffer(&SCRATCH, k * n, |col| {
            im2col_batch(g, x, col);
            gemm_with(col);
        });
    }
    let mut out = vec![0f32; y_t.len()];
    let floor = epilogue.floor();
    out.par_chunks_mut(p).enumerate().for_each(|(j, dst)| {
        let (i, c) = (j / c_out, j % c_out);
        let src = &y_t[c * n + i * p..c * n + (i + 1) * p];
        let b = epilogue.bias.map_or(0.0, |b| b[c]);
        let residual = epilogue.residual.map(|r| &r[j * p..(j + 1) * p]);
        finish_row(dst, src, b, residual, floor);
    });
    out
}

/// In the input gradient, maps of fewer pixels than this go through one GEMM over the whole
/// batch: per image their GEMMs are too thin to keep the vector units busy (layer3/4 at 64²
/// input have 16 and 4). The forward keeps one GEMM per image spread over the threads on
/// these maps (one over the batch measured slower, PonNet eval b8 224²: 500–534 vs
/// 433–437 ms) and batches only below [`FORWARD_BATCHED_BELOW`].
const BATCHED_BELOW: usize = 1024;

fn batched(g: &ConvGeometry) -> bool {
    g.batch > 1 && g.p() < BATCHED_BELOW
}

/// [`input_grad`] as one GEMM over the batch. A direct 1×1 convolution's is
/// `dx[C_in, B·P] = Wᵀ · dy[C_out, B·P]`; any other's gives tap-major rows,
/// `rows[B·P, K] = dyᵀ · W'` (`W'`'s columns in `(ki, kj, c)` order, as in [`weight_grad`]),
/// each tap's run of `C_in` values added into a channels-last map ([`add_taps`]), then
/// turned back: where im2col's `[K, B·P]` added rows of `P` pixels (16 at layer3 of a 64²
/// input, 7 % of a training step), every add is a run of `C_in` channels.
fn input_grad_batched(g: &ConvGeometry, w: &[f32], dy: &[f32]) -> Vec<f32> {
    let (p, k, c_out, c_in) = (g.p(), g.k(), g.c_out, g.c_in);
    let n = g.batch * p;
    let dy_t = channels_first(dy, [g.batch, c_out, p]); // [C_out, B·P]
    if g.direct() {
        let mut dx_t = vec![0f32; k * n];
        // SAFETY: dx_t is k×n, Wᵀ read through strides (k, 1) of w, dy_t c_out×n.
        unsafe {
            matmul(
                k,
                n,
                c_out,
                &mut dx_t,
                (1, n),
                false,
                w,
                (k, 1),
                &dy_t,
                (1, n),
                gemm_parallelism(),
            )
        };
        return batch_first(&dx_t, [g.batch, c_in, p]);
    }
    let order = TapOrder::for_rows(g, n);
    let w_rows = match order {
        TapOrder::TapMajor => {
            std::borrow::Cow::Owned(turn_kernels(w, [c_in, g.kernel[0] * g.kernel[1]]))
        }
        TapOrder::ChannelMajor => std::borrow::Cow::Borrowed(w),
    };
    let hw = g.hw();
    let mut dx = vec![0f32; g.batch * c_in * hw];
    with_buffer(&PIXELS, n * k, |rows| {
        // SAFETY: rows is n×k, dyᵀ read through strides (n, 1) of dy_t, w_rows c_out×k.
        unsafe {
            matmul(
                n,
                k,
                c_out,
                rows,
                (1, k),
                false,
                &dy_t,
                (n, 1),
                &w_rows,
                (1, k),
                gemm_parallelism(),
            )
        };
        dx.par_chunks_mut(c_in * hw)
            .zip(rows.par_chunks(p * k))
            .for_each(|(dxi, rows)| {
                with_buffer(&SCRATCH, hw * c_in, |last| {
                    last.fill(0.0);
                    add_taps(g, rows, last, order); // [H·W, C_in]
                    transpose(last, [hw, c_in], dxi);
                })
            });
    });
    dx
}

multiversion! {
    /// Adds one image's pixel rows (`[P, K]` in `order`, [`pixel_rows`]' layout) into its
    /// channels-last map `last` `[H·W, C_in]`: the inverse of [`gather_taps`].
    fn add_taps(g: &ConvGeometry, rows: &[f32], last: &mut [f32], order: TapOrder) => add_taps_body
}

/// [`add_taps`]' body (inlined into each instruction set's copy).
#[inline(always)]
fn add_taps_body(g: &ConvGeometry, rows: &[f32], last: &mut [f32], order: TapOrder) {
    let (c_in, taps) = (g.c_in, g.kernel[0] * g.kernel[1]);
    for (j, row) in rows.chunks_exact(g.k()).enumerate() {
        for t in 0..taps {
            let Some(q) = tap_source(g, j, t) else {
                continue;
            };
            let dst = &mut last[q * c_in..(q + 1) * c_in];
            match order {
                TapOrder::TapMajor => {
                    let run = &row[t * c_in..(t + 1) * c_in];
                    dst.iter_mut().zip(run).for_each(|(d, s)| *d += s);
                }
                TapOrder::ChannelMajor => {
                    let run = row[t..].iter().step_by(taps);
                    dst.iter_mut().zip(run).for_each(|(d, s)| *d += s);
                }
            }
        }
    }
}

/// `[C, B·P]` → `[B, C, P]`, the inverse of [`channels_first`].
fn batch_first(v: &[f32], [b, c, p]: [usize; 3]) -> Vec<f32> {
    let mut out = vec![0f32; v.len()];
    out.par_chunks_mut(p).enumerate().for_each(|(j, seg)| {
        let (i, ch) = (j / c, j % c);
        seg.copy_from_slice(&v[ch * b * p + i * p..ch * b * p + (i + 1) * p]);
    });
    out
}

/// `dcol = Wᵀ · dy` for one image; with `Parallelism::Rayon(n)` the rows of `dcol` (the `K`
/// taps) are split over the `n` threads.
fn transposed_weight_gemm(
    dcol: &mut [f32],
    par: Parallelism,
    k: usize,
    p: usize,
    c_out: usize,
    w: &[f32],
    dy: &[f32],
) {
    let n = match par {
        Parallelism::Rayon(n) => n,
        _ => 1,
    };
    let block = k.div_ceil(n);
    let rows = |(j, d): (usize, &mut [f32])| {
        // SAFETY: rows j·block… of Wᵀ are columns j·block… of w (stride k per output
        // channel); d is (len / p)×p and dy c_out×p.
        unsafe {
            matmul(
                d.len() / p,
                p,
                c_out,
                d,
                (1, p),
                false,
                &w[j * block..],
                (k, 1),
                dy,
                (1, p),
                Parallelism::None,
            )
        }
    };
    if n == 1 {
        rows((0, dcol));
    } else {
        dcol.par_chunks_mut(block * p).enumerate().for_each(rows);
    }
}

/// The weight gradient `dW` `[C_out, K]` from `x` and `dy`: one GEMM over the batch,
/// `dW = dy[C_out, B·P] · rows[B·P, K]`, threaded by gemm, on pixel rows ([`pixel_rows`];
/// tap-major ones give `dW`'s columns in `(ki, kj, c)` order, put back after). gemm reads
/// this operand along `K` (it computes `dWᵀ`): from im2col's `[K, B·P]` it gathered it at a
/// stride of `B·P`, in every thread — 11 % of a b16 64² training step. Where Winograd's
/// forward applies (`winograd::applies`), the gradient is taken in Winograd's domain instead:
/// 16 multiplications per tile and channel pair where these rows take 36 (b8, on Zen 5,
/// in-process interleaved: 64→64 at 32² and 56² 0.60–0.65× the time, 128→128 at 16² and 28²
/// 0.63–0.72×, 256→256 at 14² and 16² 0.70–0.73×).
pub fn weight_grad(g: &ConvGeometry, x: &[f32], dy: &[f32]) -> Vec<f32> {
    if winograd::applies(g) {
        return winograd::weight_grad(g, x, dy);
    }
    let (k, c_out) = (g.k(), g.c_out);
    let n = g.batch * g.p();
    let order = TapOrder::for_rows(g, n);
    let deep = n >= DEEP_FROM * k;
    // dy as [C_out, B·P] (rows of dW), or where deep as [B·P, C_out] (columns of dWᵀ).
    let dy_op = if deep {
        channels_last(dy, [g.batch, c_out, g.p()])
    } else {
        channels_first(dy, [g.batch, c_out, g.p()])
    };
    let mut dw = vec![0f32; c_out * k];
    with_buffer(&PIXELS, n * k, |rows| {
        pixel_rows(g, x, rows, order);
        // (column, row) strides of dW or dWᵀ [K, C_out], and of dy's layout above.
        let (dst, lhs) = if deep {
            ((c_out, 1), (c_out, 1))
        } else {
            ((1, k), (1, n))
        };
        // SAFETY: dw holds c_out×k, dy_op c_out×n and rows n×k, laid out by those strides.
        unsafe {
            matmul(
                c_out,
                k,
                n,
                &mut dw,
                dst,
                false,
                &dy_op,
                lhs,
                rows,
                (1, k),
                gemm_parallelism(),
            )
        }
    });
    if deep {
        let mut turned = vec![0f32; dw.len()];
        transpose(&dw, [k, c_out], &mut turned);
        dw = turned;
    }
    match order {
        TapOrder::TapMajor => turn_kernels(&dw, [g.kernel[0] * g.kernel[1], g.c_in]),
        TapOrder::ChannelMajor => dw,
    }
}

/// Pixel rows per column of `dW` from which the weight gradient's GEMM takes `dy`
/// channels-last and writes `dWᵀ` (turned after): on such deep, narrow products (64×147 over
/// 32,768 rows at the stem of b8 128², 64×576 over 8,192–25,088 at layer1) gemm ran that
/// layout at 1.2–2× the rate of the row-major one, and slower on shallow ones (256×2304
/// over 512 rows: 85 vs 118 GFLOP/s, 2 threads).
const DEEP_FROM: usize = 4;

/// The order of a pixel row's `K = C_in · kh · kw` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum TapOrder {
    /// `(ki, kj, c)`: each tap one contiguous run of `C_in` channels.
    TapMajor,
    /// `(c, ki, kj)`, the weights' own order: a tap's channels `kh · kw` apart.
    ChannelMajor,
}

impl TapOrder {
    /// The cheaper order for `n` rows of `g`: tap-major rows move runs of channels but
    /// need the kernels turned (`C_out · K` values, [`turn_kernels`]), channel-major ones
    /// move single values (`n · K` of them). For a 1×1 kernel the two orders are one, and
    /// channel-major turns nothing.
    fn for_rows(g: &ConvGeometry, n: usize) -> Self {
        match n >= g.c_out && g.kernel != [1, 1] {
            true => TapOrder::TapMajor,
            false => TapOrder::ChannelMajor,
        }
    }
}

/// Each row of `w` (`C_out` rows of `K = a · b` values, `[a, b]` row-major) turned to
/// `[b, a]`: `(c, ki, kj)` ↔ `(ki, kj, c)` with `[a, b] = [C_in, kh·kw]` or `[kh·kw, C_in]`.
fn turn_kernels(w: &[f32], [a, b]: [usize; 2]) -> Vec<f32> {
    let mut out = vec![0f32; w.len()];
    out.par_chunks_mut(a * b)
        .zip(w.par_chunks(a * b))
        .for_each(|(dst, src)| transpose(src, [a, b], dst));
    out
}

/// `rows[(i, oy, ox), ·] = x[i, c, oy·s + ki − pad, ox·s + kj − pad]` (0 outside) in
/// `order`, `[B·P, K]`: each image turned channels-last once, then each tap of a pixel
/// read as one run of `C_in` values. Images over the threads; every element is written.
fn pixel_rows(g: &ConvGeometry, x: &[f32], rows: &mut [f32], order: TapOrder) {
    let (p, k, hw, c_in) = (g.p(), g.k(), g.hw(), g.c_in);
    rows.par_chunks_mut(p * k).enumerate().for_each(|(i, dst)| {
        let src = &x[i * c_in * hw..(i + 1) * c_in * hw];
        if g.direct() {
            transpose(src, [c_in, hw], dst);
            return;
        }
        with_buffer(&SCRATCH, hw * c_in, |last| {
            transpose(src, [c_in, hw], last); // [H·W, C_in]
            gather_taps(g, last, dst, order);
        });
    });
}

/// The input pixel (`iy · W + ix`) that tap `t` of output pixel `j` reads; `None` in the
/// padding.
#[inline(always)]
fn tap_source(g: &ConvGeometry, j: usize, t: usize) -> Option<usize> {
    let ([h, w], ow, kw) = (g.input, g.out()[1], g.kernel[1]);
    let ([sh, sw], [pt, pl, _, _]) = (g.stride, g.padding);
    let (oy, ox) = (j / ow, j % ow);
    let iy = (oy * sh + t / kw).checked_sub(pt).filter(|&y| y < h)?;
    let ix = (ox * sw + t % kw).checked_sub(pl).filter(|&x| x < w)?;
    Some(iy * w + ix)
}

/// [`pixel_rows`] of one image from its channels-last map `last` `[H·W, C_in]`.
fn gather_taps(g: &ConvGeometry, last: &[f32], dst: &mut [f32], order: TapOrder) {
    let (c_in, taps) = (g.c_in, g.kernel[0] * g.kernel[1]);
    let run = g.kernel[1] * c_in; // one kernel row's taps, tap-major
    for (j, row) in dst.chunks_exact_mut(g.k()).enumerate() {
        if order == TapOrder::ChannelMajor {
            row.fill(0.0);
        }
        if order == TapOrder::TapMajor {
            // A kernel row's taps read adjacent pixels: inside the map, one run of channels.
            for (ki, dst) in row.chunks_exact_mut(run).enumerate() {
                match kernel_row_source(g, j, ki) {
                    Some(q) => copy_run(dst, &last[q * c_in..q * c_in + run]),
                    None => gather_kernel_row(g, last, j, ki, dst),
                }
            }
            continue;
        }
        for t in 0..taps {
            if let Some(q) = tap_source(g, j, t) {
                let src = &last[q * c_in..(q + 1) * c_in];
                for (d, v) in row[t..].iter_mut().step_by(taps).zip(src) {
                    *d = *v;
                }
            }
        }
    }
}

/// The first input pixel of kernel row `ki` of output pixel `j` where that row's taps all
/// lie inside the map (then they read `kw` adjacent pixels); `None` where one is in the
/// padding.
#[inline(always)]
fn kernel_row_source(g: &ConvGeometry, j: usize, ki: usize) -> Option<usize> {
    let ([h, w], ow, kw) = (g.input, g.out()[1], g.kernel[1]);
    let ([sh, sw], [pt, pl, _, _]) = (g.stride, g.padding);
    let (oy, ox) = (j / ow, j % ow);
    let iy = (oy * sh + ki).checked_sub(pt).filter(|&y| y < h)?;
    let ix = (ox * sw).checked_sub(pl).filter(|&x| x + kw <= w)?;
    Some(iy * w + ix)
}

/// Kernel row `ki` of output pixel `j`, tap by tap (zeros in the padding), tap-major.
fn gather_kernel_row(g: &ConvGeometry, last: &[f32], j: usize, ki: usize, dst: &mut [f32]) {
    let (c_in, kw) = (g.c_in, g.kernel[1]);
    for (kj, dst) in dst.chunks_exact_mut(c_in).enumerate() {
        match tap_source(g, j, ki * kw + kj) {
            Some(q) => copy_run(dst, &last[q * c_in..(q + 1) * c_in]),
            None => dst.fill(0.0),
        }
    }
}

/// `dst = src`; short runs (the stem's 3 channels) in a loop, not a call to `memcpy`.
#[inline(always)]
fn copy_run(dst: &mut [f32], src: &[f32]) {
    if src.len() < 32 {
        dst.iter_mut().zip(src).for_each(|(d, s)| *d = *s);
    } else {
        dst.copy_from_slice(src);
    }
}

multiversion! {
    /// `dst[c, r] = src[r, c]` of a `rows × cols` row-major `src`, in tiles that stay in
    /// the first-level cache.
    fn transpose(src: &[f32], shape: [usize; 2], dst: &mut [f32]) => transpose_body
}

/// [`transpose`]'s body (inlined into each instruction set's copy): whole 8×8 blocks
/// through a fixed-size array (loads and stores of 8 contiguous values, the turn in
/// registers), the edges one value at a time.
#[inline(always)]
fn transpose_body(src: &[f32], [rows, cols]: [usize; 2], dst: &mut [f32]) {
    const B: usize = 8;
    let (src, dst) = (&src[..rows * cols], &mut dst[..rows * cols]);
    let (full_rows, full_cols) = (rows / B * B, cols / B * B);
    for r0 in (0..full_rows).step_by(B) {
        for c0 in (0..full_cols).step_by(B) {
            let block: [[f32; B]; B] = std::array::from_fn(|i| {
                let at = (r0 + i) * cols + c0;
                src[at..at + B].try_into().expect("8 values")
            });
            let turned: [[f32; B]; B] = std::array::from_fn(|j| block.map(|row| row[j]));
            for (j, column) in turned.iter().enumerate() {
                let at = (c0 + j) * rows + r0;
                dst[at..at + B].copy_from_slice(column);
            }
        }
    }
    for r in 0..rows {
        let from = if r < full_rows { full_cols } else { 0 };
        for c in from..cols {
            dst[c * rows + r] = src[r * cols + c];
        }
    }
}

/// `Σ_{b, p} dy[b, c, p]` per channel of `dy` `[B, C, P]`.
pub fn bias_grad(dy: &[f32], [batch, c_out, p]: [usize; 3]) -> Vec<f32> {
    (0..c_out)
        .into_par_iter()
        .map(|c| {
            (0..batch)
                .map(|i| {
                    let o = (i * c_out + c) * p;
                    dy[o..o + p].iter().map(|v| *v as f64).sum::<f64>()
                })
                .sum::<f64>() as f32
        })
        .collect()
}

/// Runs `per_image` on each image's output chunk: images spread over the threads when
/// there are at least as many as threads, else one after the other with threaded GEMMs.
fn over_images<'a, I, F>(chunks: I, batch: usize, per_image: F)
where
    I: Iterator<Item = &'a mut [f32]>,
    F: Fn((usize, &'a mut [f32]), Parallelism) + Sync,
{
    let threads = rayon::current_num_threads();
    let chunks = chunks.enumerate();
    if batch >= threads && threads > 1 {
        chunks
            .collect::<Vec<_>>()
            .into_par_iter()
            .for_each(|c| per_image(c, Parallelism::None));
    } else {
        let par = gemm_parallelism();
        chunks.for_each(|c| per_image(c, par));
    }
}

/// Runs `f` on `im2col(src)` of one image (`src` itself for a direct 1×1 convolution).
fn with_col<R>(g: &ConvGeometry, src: &[f32], par: Parallelism, f: impl FnOnce(&[f32]) -> R) -> R {
    if g.direct() {
        return f(src);
    }
    with_buffer(&SCRATCH, g.k() * g.p(), |col| {
        im2col(g, src, col, matches!(par, Parallelism::Rayon(_)));
        f(col)
    })
}

/// Output columns `ox` whose input column `ox·sw + kj − pl` lies inside `[0, w)`.
fn inside_columns(g: &ConvGeometry, kj: usize, ow: usize) -> (usize, usize) {
    let [_, pl, ..] = g.padding;
    let sw = g.stride[1];
    let w = g.input[1];
    let lo = pl.saturating_sub(kj).div_ceil(sw).min(ow);
    let hi = ((w + pl).saturating_sub(kj)).div_ceil(sw).clamp(lo, ow);
    (lo, hi)
}

/// `col[(c, ki, kj), (oy, ox)] = x[c, oy·s + ki − pad, ox·s + kj − pad]` (0 outside) for one
/// image; every element of `col` is written (it is a reused buffer).
fn im2col(g: &ConvGeometry, x: &[f32], col: &mut [f32], par: bool) {
    let p = g.p();
    if par {
        col.par_chunks_mut(p)
            .enumerate()
            .for_each(|(r, row)| fill_row(g, r, x, 0..g.out()[0], row));
    } else {
        col.chunks_mut(p)
            .enumerate()
            .for_each(|(r, row)| fill_row(g, r, x, 0..g.out()[0], row));
    }
}

/// [`im2col`] of the whole batch: `col` `[K, B·P]`, image `i` in columns `i·P … (i+1)·P` of
/// every row; rows in parallel.
fn im2col_batch(g: &ConvGeometry, x: &[f32], col: &mut [f32]) {
    let (p, n, img) = (g.p(), g.batch * g.p(), g.c_in * g.hw());
    col.par_chunks_mut(n).enumerate().for_each(|(r, row)| {
        for (i, seg) in row.chunks_mut(p).enumerate() {
            fill_row(g, r, &x[i * img..(i + 1) * img], 0..g.out()[0], seg);
        }
    });
}

multiversion! {
    /// Row `r = (c, ki, kj)` of one image's `im2col`, output rows `oy` of it: `oy.len() · OW`
    /// values, every one written.
    fn fill_row(g: &ConvGeometry, r: usize, x: &[f32], oy: Range<usize>, row: &mut [f32]) => fill_row_body
}

/// [`fill_row`]'s body (inlined into each instruction set's copy).
#[inline(always)]
fn fill_row_body(g: &ConvGeometry, r: usize, x: &[f32], rows: Range<usize>, row: &mut [f32]) {
    let [kh, kw] = g.kernel;
    let [sh, sw] = g.stride;
    let [pt, pl, ..] = g.padding;
    let [h, w] = g.input;
    let [oh, ow] = g.out();
    let p = oh * ow;
    let (c, ki, kj) = (r / (kh * kw), (r / kw) % kh, r % kw);
    let (ox_lo, ox_hi) = inside_columns(g, kj, ow);
    let plane = &x[c * h * w..(c + 1) * h * w];
    // Stride 1 with "same" output size: the row is the input plane shifted by one offset, so
    // one contiguous copy plus zeroed border columns builds it.
    if [sh, sw] == [1, 1] && [oh, ow] == [h, w] && rows == (0..oh) {
        let d = (ki as isize - pt as isize) * w as isize + kj as isize - pl as isize;
        let lo = (-d).clamp(0, p as isize) as usize;
        let hi = (p as isize - d).clamp(lo as isize, p as isize) as usize;
        row[..lo].fill(0.0);
        row[hi..].fill(0.0);
        if hi > lo {
            let s0 = (lo as isize + d) as usize;
            row[lo..hi].copy_from_slice(&plane[s0..s0 + (hi - lo)]);
        }
        if ox_lo > 0 || ox_hi < ow {
            for dst in row.chunks_mut(ow) {
                dst[..ox_lo].fill(0.0);
                dst[ox_hi..].fill(0.0);
            }
        }
        return;
    }
    for (oy, dst) in rows.zip(row.chunks_mut(ow)) {
        let iy = oy * sh + ki;
        if iy < pt || iy - pt >= h || ox_lo == ox_hi {
            dst.fill(0.0);
            continue;
        }
        dst[..ox_lo].fill(0.0);
        dst[ox_hi..].fill(0.0);
        let src = &plane[(iy - pt) * w..(iy - pt + 1) * w];
        let ix0 = ox_lo * sw + kj - pl;
        if sw == 1 {
            dst[ox_lo..ox_hi].copy_from_slice(&src[ix0..ix0 + (ox_hi - ox_lo)]);
        } else {
            strided::gather(&src[ix0..], sw, &mut dst[ox_lo..ox_hi]);
        }
    }
}

/// The adjoint of [`im2col`]: `dx[c, iy, ix] = Σ dcol[(c, ki, kj), (oy, ox)]` over the taps
/// that read `(iy, ix)`. `dx` is one image, overwritten; channels run in parallel when `par`.
fn col2im(g: &ConvGeometry, dcol: &[f32], dx: &mut [f32], par: bool) {
    let (p, hw, taps) = (g.p(), g.hw(), g.kernel[0] * g.kernel[1]);
    let channel = |(c, plane): (usize, &mut [f32])| {
        plane.fill(0.0);
        for t in 0..taps {
            add_row(
                g,
                t,
                &dcol[(c * taps + t) * p..(c * taps + t + 1) * p],
                plane,
            );
        }
    };
    if par {
        dx.par_chunks_mut(hw).enumerate().for_each(channel);
    } else {
        dx.chunks_mut(hw).enumerate().for_each(channel);
    }
}

multiversion! {
    /// Adds tap `t = (ki, kj)`'s row of `dcol` (`P` values of one image) into its input
    /// plane.
    fn add_row(g: &ConvGeometry, t: usize, src_row: &[f32], plane: &mut [f32]) => add_row_body
}

/// [`add_row`]'s body (inlined into each instruction set's copy).
#[inline(always)]
fn add_row_body(g: &ConvGeometry, t: usize, src_row: &[f32], plane: &mut [f32]) {
    let kw = g.kernel[1];
    let [sh, sw] = g.stride;
    let [pt, pl, ..] = g.padding;
    let [h, w] = g.input;
    let ow = g.out()[1];
    let (ki, kj) = (t / kw, t % kw);
    let (ox_lo, ox_hi) = inside_columns(g, kj, ow);
    if ox_lo == ox_hi {
        return;
    }
    for (oy, src) in src_row.chunks(ow).enumerate() {
        let iy = oy * sh + ki;
        if iy < pt || iy - pt >= h {
            continue;
        }
        let dst = &mut plane[(iy - pt) * w..(iy - pt + 1) * w];
        let ix0 = ox_lo * sw + kj - pl;
        if sw == 1 {
            dst[ix0..ix0 + (ox_hi - ox_lo)]
                .iter_mut()
                .zip(&src[ox_lo..ox_hi])
                .for_each(|(d, s)| *d += s);
        } else {
            dst[ix0..]
                .iter_mut()
                .step_by(sw)
                .zip(&src[ox_lo..ox_hi])
                .for_each(|(d, s)| *d += s);
        }
    }
}

/// `v` `[B, C, P]` → `[B·P, C]`: each image's planes turned channels-last.
pub(crate) fn channels_last(v: &[f32], [_, c, p]: [usize; 3]) -> Vec<f32> {
    let mut out = vec![0f32; v.len()];
    out.par_chunks_mut(p * c)
        .zip(v.par_chunks(c * p))
        .for_each(|(dst, src)| transpose(src, [c, p], dst));
    out
}

/// `[B, C, P]` → `[C, B·P]` (each channel's planes side by side), planes copied in parallel.
fn channels_first(v: &[f32], [b, c, p]: [usize; 3]) -> Vec<f32> {
    let mut out = vec![0f32; v.len()];
    out.par_chunks_mut(b * p).enumerate().for_each(|(ch, row)| {
        for (i, seg) in row.chunks_mut(p).enumerate() {
            seg.copy_from_slice(&v[(i * c + ch) * p..(i * c + ch + 1) * p]);
        }
    });
    out
}

/// `dst[m, n] (+)= lhs[m, k] · rhs[k, n]`; each operand given with its (column, row)
/// strides, `dst` read when `accumulate`.
///
/// # Safety
/// Every element the strides reach must lie inside its slice.
#[allow(clippy::too_many_arguments)]
pub(crate) unsafe fn matmul(
    m: usize,
    n: usize,
    k: usize,
    dst: &mut [f32],
    (dst_cs, dst_rs): (usize, usize),
    accumulate: bool,
    lhs: &[f32],
    (lhs_cs, lhs_rs): (usize, usize),
    rhs: &[f32],
    (rhs_cs, rhs_rs): (usize, usize),
    par: Parallelism,
) {
    // SAFETY: forwarded to the caller.
    unsafe {
        gemm_raw(
            [m, n, k],
            dst.as_mut_ptr(),
            (dst_cs, dst_rs),
            accumulate,
            (lhs, (lhs_cs, lhs_rs)),
            (rhs, (rhs_cs, rhs_rs)),
            par,
        )
    }
}

/// [`matmul`] into a destination given by its pointer (for blocks of columns of one
/// output that threads write side by side).
///
/// # Safety
/// Every element the strides reach must lie inside its slice or, for `dst`, inside memory
/// that no one else reads or writes meanwhile.
#[allow(clippy::type_complexity)]
unsafe fn gemm_raw(
    [m, n, k]: [usize; 3],
    dst: *mut f32,
    (dst_cs, dst_rs): (usize, usize),
    accumulate: bool,
    (lhs, (lhs_cs, lhs_rs)): (&[f32], (usize, usize)),
    (rhs, (rhs_cs, rhs_rs)): (&[f32], (usize, usize)),
    par: Parallelism,
) {
    if m == 0 || n == 0 {
        return;
    }
    // SAFETY: forwarded to the caller.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst,
            dst_cs as isize,
            dst_rs as isize,
            accumulate,
            lhs.as_ptr(),
            lhs_cs as isize,
            lhs_rs as isize,
            rhs.as_ptr(),
            rhs_cs as isize,
            rhs_rs as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            par,
        )
    }
}

/// An output buffer that threads write disjoint parts of: blocks of columns through
/// [`gemm_raw`], Winograd's blocks of rows through [`SharedOutput::slice`].
pub(crate) struct SharedOutput(pub(crate) *mut f32);

// SAFETY: the writers' parts are disjoint (each user says why).
unsafe impl Sync for SharedOutput {}

impl SharedOutput {
    /// The pointer `offset` floats in (a method, so that closures capture the `Sync`
    /// wrapper and not its field).
    fn at(&self, offset: usize) -> *mut f32 {
        self.0.wrapping_add(offset)
    }

    /// `len` floats from `offset`.
    ///
    /// # Safety
    /// The range lies inside the buffer and no other live slice overlaps it.
    #[allow(clippy::mut_from_ref)]
    pub(crate) unsafe fn slice(&self, offset: usize, len: usize) -> &mut [f32] {
        // SAFETY: forwarded to the caller.
        unsafe { std::slice::from_raw_parts_mut(self.0.add(offset), len) }
    }
}

pub(crate) fn gemm_parallelism() -> Parallelism {
    match rayon::current_num_threads() {
        0 | 1 => Parallelism::None,
        n => Parallelism::Rayon(n),
    }
}

thread_local! {
    /// Per-thread im2col buffer, reused across calls (no allocation, no page faults).
    static SCRATCH: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
    /// Per-thread buffer of the gradients' pixel rows ([`pixel_rows`]).
    static PIXELS: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Runs `f` on `len` floats of this thread's buffer `slot` (contents unspecified: every
/// caller writes before it reads), or on a fresh buffer when the slot is in use (a rayon
/// worker that took up a second convolution while waiting inside the first).
pub(crate) fn with_buffer<R>(
    slot: &'static std::thread::LocalKey<std::cell::RefCell<Vec<f32>>>,
    len: usize,
    f: impl FnOnce(&mut [f32]) -> R,
) -> R {
    slot.with(|cell| match cell.try_borrow_mut() {
        Ok(mut buf) => {
            if buf.len() < len {
                buf.resize(len, 0.0);
            }
            f(&mut buf[..len])
        }
        Err(_) => f(&mut vec![0f32; len]),
    })
}

#[cfg(test)]
pub(crate) mod tests {
    //! The kernels against the definition of a convolution, summed in `f64`, at the stem's
    //! geometry and the strided 3×3, at odd and even map sizes, over every kernel path
    //! (per image, batched, the turned-kernel input gradient).

    use super::*;

    pub(crate) use crate::test_values::values;

    /// `f(x index, weight index, y index)` for every weight tap of every output pixel that
    /// reads an input pixel (padding excluded).
    fn taps(g: &ConvGeometry, mut f: impl FnMut(usize, usize, usize)) {
        let [oh, ow] = g.out();
        let ([h, w], [kh, kw], [sh, sw]) = (g.input, g.kernel, g.stride);
        let [pt, pl, ..] = g.padding;
        for b in 0..g.batch {
            for co in 0..g.c_out {
                for (oy, ox) in (0..oh).flat_map(|y| (0..ow).map(move |x| (y, x))) {
                    for ci in 0..g.c_in {
                        for (ky, kx) in (0..kh).flat_map(|y| (0..kw).map(move |x| (y, x))) {
                            let (y, x) = (
                                (oy * sh + ky) as isize - pt as isize,
                                (ox * sw + kx) as isize - pl as isize,
                            );
                            if y < 0 || x < 0 || y >= h as isize || x >= w as isize {
                                continue;
                            }
                            let xi = ((b * g.c_in + ci) * h + y as usize) * w + x as usize;
                            let wi = ((co * g.c_in + ci) * kh + ky) * kw + kx;
                            let yi = ((b * g.c_out + co) * oh + oy) * ow + ox;
                            f(xi, wi, yi);
                        }
                    }
                }
            }
        }
    }

    /// `(y, dx, dW)` of the definition in `f64`.
    pub(crate) fn definition(g: &ConvGeometry, x: &[f32], w: &[f32], dy: &[f32]) -> [Vec<f64>; 3] {
        let [oh, ow] = g.out();
        let mut y = vec![0f64; g.batch * g.c_out * oh * ow];
        let mut dx = vec![0f64; x.len()];
        let mut dw = vec![0f64; w.len()];
        taps(g, |xi, wi, yi| {
            y[yi] += x[xi] as f64 * w[wi] as f64;
            dx[xi] += dy[yi] as f64 * w[wi] as f64;
            dw[wi] += dy[yi] as f64 * x[xi] as f64;
        });
        [y, dx, dw]
    }

    /// `act(conv(x, w) + bias + residual)` by the definition, in `f64`: what each forward
    /// kernel (im2col, Winograd, direct) is compared with.
    pub(crate) fn forward_definition(
        g: &ConvGeometry,
        x: &[f32],
        w: &[f32],
        e: Epilogue<'_>,
    ) -> Vec<f64> {
        let [oh, ow] = g.out();
        let mut y = vec![0f64; g.batch * g.c_out * oh * ow];
        taps(g, |xi, wi, yi| y[yi] += x[xi] as f64 * w[wi] as f64);
        for (o, v) in y.iter_mut().enumerate() {
            *v += e
                .bias
                .map_or(0.0, |bias| bias[o / (oh * ow) % g.c_out] as f64);
            *v += e.residual.map_or(0.0, |r| r[o] as f64);
            if e.relu {
                *v = v.max(0.0);
            }
        }
        y
    }

    /// A 3×3 convolution of stride 1 padded by one: the geometry of Winograd's paths.
    pub(crate) fn same_3x3(
        batch: usize,
        c_in: usize,
        c_out: usize,
        input: [usize; 2],
    ) -> ConvGeometry {
        ConvGeometry {
            batch,
            c_in,
            c_out,
            input,
            kernel: [3, 3],
            stride: [1, 1],
            padding: [1; 4],
        }
    }

    /// Asserts that `forward` of `g` is within `bound` ([`relative`]) of
    /// [`forward_definition`] with each epilogue a kernel serves (none; bias and ReLU; bias,
    /// residual and ReLU), on `x`, `w`, bias and residual drawn with salts `salt`…`salt + 3`.
    pub(crate) fn assert_every_epilogue(
        g: &ConvGeometry,
        salt: u64,
        bound: f64,
        forward: impl Fn(&ConvGeometry, &[f32], &[f32], Epilogue<'_>) -> Vec<f32>,
    ) {
        let x = values(g.batch * g.c_in * g.hw(), salt);
        let w = values(g.c_out * g.k(), salt + 1);
        let bias = values(g.c_out, salt + 2);
        let residual = values(g.batch * g.c_out * g.p(), salt + 3);
        for (with_bias, with_residual, relu) in [
            (false, false, false),
            (true, false, true),
            (true, true, true),
        ] {
            let e = Epilogue {
                bias: with_bias.then_some(&bias[..]),
                residual: with_residual.then_some(&residual[..]),
                relu,
            };
            let err = relative(&forward(g, &x, &w, e), &forward_definition(g, &x, &w, e));
            assert!(
                err <= bound,
                "{g:?} bias {with_bias} residual {with_residual} relu {relu}: relative error {err:e}"
            );
        }
    }

    /// `x`, `w` and `dy` of `g`'s sizes, drawn with salts `salt`, `salt + 1` and `salt + 2`,
    /// and the definition's `[y, dx, dW]` of them.
    fn drawn(g: &ConvGeometry, salt: u64) -> ([Vec<f32>; 3], [Vec<f64>; 3]) {
        let x = values(g.batch * g.c_in * g.hw(), salt);
        let w = values(g.c_out * g.k(), salt + 1);
        let dy = values(g.batch * g.c_out * g.p(), salt + 2);
        let want = definition(g, &x, &w, &dy);
        ([x, w, dy], want)
    }

    /// Largest |got − want| over the largest |want|.
    pub(crate) fn relative(got: &[f32], want: &[f64]) -> f64 {
        assert_eq!(got.len(), want.len());
        let scale = want.iter().fold(0f64, |m, v| m.max(v.abs()));
        let diff = got
            .iter()
            .zip(want)
            .fold(0f64, |m, (g, w)| m.max((*g as f64 - w).abs()));
        diff / scale
    }

    #[test]
    fn gradients_of_wide_convolutions_on_small_maps_match_the_definition() {
        // Fewer pixel rows than output channels (and 1×1 kernels, whose orders are one):
        // the gradients' rows in the weights' own order (TapOrder::ChannelMajor), as at
        // layer4 of a 64² input.
        let kinds = [
            (3, 1, [3, 2], 1),
            (3, 1, [3, 2], 3),
            (3, 2, [4, 4], 2),
            (1, 2, [4, 5], 2),
        ];
        for (kernel, stride, input, batch) in kinds {
            let g = ConvGeometry {
                batch,
                c_in: 4,
                c_out: 40,
                input,
                kernel: [kernel; 2],
                stride: [stride; 2],
                padding: [kernel / 2; 4],
            };
            let [oh, ow] = g.out();
            assert_eq!(
                TapOrder::for_rows(&g, batch * oh * ow),
                TapOrder::ChannelMajor
            );
            let ([x, w, dy], [_, dx, dw]) = drawn(&g, 4);
            for (what, got, want) in [
                ("dx", input_grad(&g, &w, &dy), dx),
                ("dW", weight_grad(&g, &x, &dy), dw),
            ] {
                let err = relative(&got, &want);
                assert!(err < 1e-5, "{g:?}: {what} off by {err:e}");
            }
        }
    }

    #[test]
    fn the_input_gradient_of_a_large_map_through_winograd_matches_the_definition() {
        // 33×32 = 1,056 pixels, at or above BATCHED_BELOW: the convolution of dy on
        // Winograd's path (as layer1 at 128² and 224² input), odd height for the edge tiles.
        let g = same_3x3(2, 16, 24, [33, 32]);
        assert!(g.p() >= BATCHED_BELOW);
        assert!(transposed(&g).is_some_and(|gt| winograd::applies(&gt)));
        let ([_, w, dy], [_, dx, _]) = drawn(&g, 7);
        let err = relative(&input_grad(&g, &w, &dy), &dx);
        assert!(err < 1e-5, "dx off by {err:e}");
    }

    #[test]
    fn weight_gradients_of_deep_products_match_the_definition() {
        // Many pixel rows per column of dW (as at the stem and layer1): dy channels-last,
        // dWᵀ turned after; tap-major rows (3×3, 7×7 stride 2) and channel-major ones (1×1).
        let kinds = [
            (3, 1, [17, 16], 4, 2),
            (7, 2, [45, 44], 3, 2),
            (1, 1, [9, 9], 8, 2),
        ];
        for (kernel, stride, input, c_in, batch) in kinds {
            let g = ConvGeometry {
                batch,
                c_in,
                c_out: 8,
                input,
                kernel: [kernel; 2],
                stride: [stride; 2],
                padding: [kernel / 2; 4],
            };
            let [oh, ow] = g.out();
            assert!(batch * oh * ow >= DEEP_FROM * g.k(), "{g:?} is not deep");
            let ([x, _, dy], [_, _, dw]) = drawn(&g, 10);
            let err = relative(&weight_grad(&g, &x, &dy), &dw);
            assert!(err < 1e-5, "{g:?}: dW off by {err:e}");
        }
    }

    #[test]
    fn transpose_turns_whole_blocks_and_edges() {
        for (rows, cols) in [(1, 1), (3, 10), (8, 8), (17, 9), (16, 24), (9, 3)] {
            let src = values(rows * cols, 7);
            let mut dst = vec![f32::NAN; rows * cols];
            transpose(&src, [rows, cols], &mut dst);
            for r in 0..rows {
                for c in 0..cols {
                    assert_eq!(
                        dst[c * rows + r],
                        src[r * cols + c],
                        "{rows}×{cols} at ({r}, {c})"
                    );
                }
            }
        }
    }

    /// Convolutions whose im2col is built and multiplied in blocks of output rows (the stem
    /// at 66×64, a strided 3×3 with 32 channels in), per image over the threads (batch 1) and
    /// each image's blocks on one thread (batch 3), with bias, residual and ReLU: the
    /// definition's values, with blocks of uneven height.
    #[test]
    fn blocked_im2col_forwards_match_the_definition_with_every_epilogue_part() {
        let g = |c_in, kernel: usize, input| ConvGeometry {
            batch: 1,
            c_in,
            c_out: 20,
            input,
            kernel: [kernel; 2],
            stride: [2, 2],
            padding: [kernel / 2; 4],
        };
        for base in [g(3, 7, [66, 64]), g(32, 3, [41, 40])] {
            for batch in [1, 3] {
                let g = ConvGeometry { batch, ..base };
                for par in [Parallelism::None, Parallelism::Rayon(2)] {
                    let rows = col_block_rows(&g, par).expect("blocked");
                    assert!(g.out()[0].div_ceil(rows) >= 2, "{g:?}: one block");
                }
                let ([x, w, _], [y, ..]) = drawn(&g, 11);
                let (bias, residual) = (values(g.c_out, 12), values(y.len(), 13));
                let e = Epilogue {
                    bias: Some(&bias),
                    residual: Some(&residual),
                    relu: true,
                };
                let p = g.p();
                let want: Vec<f64> = y
                    .iter()
                    .enumerate()
                    .map(|(i, v)| {
                        let c = (i / p) % g.c_out;
                        (v + bias[c] as f64 + residual[i] as f64).max(0.0)
                    })
                    .collect();
                let err = relative(&forward(&g, &x, &w, e), &want);
                assert!(err < 1e-5, "{g:?}: off by {err:e} of its largest value");
            }
        }
    }

    #[test]
    fn forward_and_gradients_match_the_definition_at_the_stem_and_strided_geometries() {
        // (kernel, stride, padding, channels): the stem's 7×7/2 and layer2-4's strided 3×3.
        let kinds = [(7, 2, 3, [3, 4]), (3, 2, 1, [4, 5])];
        let mut checked = 0;
        for (kernel, stride, pad, [c_in, c_out]) in kinds {
            // Odd and even maps; batch 1 (per-image GEMMs) and 3 (the batched GEMM below
            // BATCHED_BELOW output pixels, per image above it: the 66×64 map, 33×32 out).
            for input in [[22, 20], [23, 21], [9, 10], [66, 64]] {
                for batch in [1, 3] {
                    let g = ConvGeometry {
                        batch,
                        c_in,
                        c_out,
                        input,
                        kernel: [kernel; 2],
                        stride: [stride; 2],
                        padding: [pad; 4],
                    };
                    let ([x, w, dy], [y, dx, dw]) = drawn(&g, 1);
                    let case = format!("{kernel}x{kernel}/{stride} on {input:?}, batch {batch}");
                    let got = [
                        forward(&g, &x, &w, Epilogue::default()),
                        input_grad(&g, &w, &dy),
                        weight_grad(&g, &x, &dy),
                    ];
                    for (what, (got, want)) in
                        ["y", "dx", "dW"].iter().zip(got.iter().zip([&y, &dx, &dw]))
                    {
                        let err = relative(got, want);
                        assert!(
                            err < 1e-5,
                            "{case}: {what} off by {err:e} of its largest value"
                        );
                    }
                    checked += 1;
                }
            }
        }
        assert_eq!(checked, 16);
    }
}
