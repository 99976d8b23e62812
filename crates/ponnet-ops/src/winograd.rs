//! Winograd's minimal filtering F(2×2, 3×3) (Lavin & Gray 2016) for the forward pass of a
//! 3×3 stride-1 convolution padded by one on every side — ResNet's and the attention
//! branches' main convolutions — and for its weight gradient ([`weight_grad`]).
//!
//! Each 2×2 output tile is `Aᵀ [(G g Gᵀ) ⊙ (Bᵀ d B)] A` of the 4×4 input tile `d` around
//! it: over channels the element-wise product is 16 GEMMs
//! `M[ξ] = U[ξ] (C_out × C_in) · V[ξ] (C_in × tiles)`, with 16 multiplications per tile and
//! channel pair where im2col's GEMM takes 36 (2.25× fewer). The transforms add and subtract
//! only (exact halves in `G`), so results differ from im2col's by float rounding (~1e-6
//! relative).

use gemm::Parallelism;
use rayon::prelude::*;

use crate::conv::{ConvGeometry, Epilogue, SharedOutput, finish_row, matmul, with_buffer};
use crate::isa::{Isa, isa, multiversion};

#[cfg(target_arch = "x86_64")]
mod avx512;
mod f4x4;
mod gradient;

pub(crate) use gradient::weight_grad;

/// Convolutions with fewer input or output channels than this keep im2col (the attention
/// map's 2 → 1 convolution: its transforms would cost more than its GEMM).
const MIN_CHANNELS: usize = 16;

/// Maps smaller than this (either side) keep im2col: on layer4's 7×7 the tiles overhang the
/// map by a quarter and the weight transform of 512 × 512 kernels outweighs the GEMM saved;
/// on 8×8 (training at 64²) Winograd measured slower too (b8, 128 → 128: 1.77–1.81 against
/// 1.57–1.61 ms).
const MIN_SIDE: usize = 12;

/// Tiles per block at most: one block's transformed input and products (`16 · C · tiles`
/// floats each) stay in the thread's caches.
const MAX_TILES: usize = 256;

/// Where the threads' blocks would have fewer tiles than this, the batch is one block whose
/// 16 GEMMs spread over the threads instead (b1 at 14², 2 threads: blocks of 21–28 tiles
/// are too thin for the vector units).
const MIN_TILES: usize = 64;

/// Whether [`forward`] computes `g`: 3×3, stride 1, padding 1 on every side, on maps of at
/// least [`MIN_SIDE`]² with at least [`MIN_CHANNELS`] channels in and out.
pub(crate) fn applies(g: &ConvGeometry) -> bool {
    kernels_apply(g) && g.input[0] >= MIN_SIDE && g.input[1] >= MIN_SIDE
}

/// The part of [`applies`] that the kernels decide (3×3, stride 1, padding 1, at least
/// [`MIN_CHANNELS`] in and out; batch and map size are not read): where the kernels'
/// transform ([`transform_weights`]) is worth keeping for later calls.
pub(crate) fn kernels_apply(g: &ConvGeometry) -> bool {
    g.kernel == [3, 3]
        && g.stride == [1, 1]
        && g.padding == [1; 4]
        && g.c_in >= MIN_CHANNELS
        && g.c_out >= MIN_CHANNELS
}

/// Tile rows per block: the tile rows of the batch spread evenly over the threads, at most
/// [`MAX_TILES`] tiles per block.
fn block_rows(g: &ConvGeometry) -> usize {
    let (th, tw) = (g.input[0].div_ceil(2), g.input[1].div_ceil(2));
    let threads = rayon::current_num_threads().max(1);
    (g.batch * th)
        .div_ceil(threads)
        .clamp(1, (MAX_TILES / tw).max(1))
}

/// `act(conv(x, w) + bias + residual)` for a geometry that [`applies`]: `x`
/// `[B, C_in, H, W]`, `w` `[C_out, C_in·9]`, the result `[B, C_out, H, W]`.
///
/// The work is cut into blocks of whole tile rows (2 output rows of one image each),
/// spread over the threads; each block's input transform, 16 GEMMs and output transform
/// run on one thread (where those blocks would be too thin, the batch is one block and its
/// GEMMs spread over the threads). The transforms run along rows (vectorisable loops).
///
/// On maps where [`f4x4::applies`], F(4×4, 3×3) computes it instead.
pub(crate) fn forward(g: &ConvGeometry, x: &[f32], w: &[f32], epilogue: Epilogue<'_>) -> Vec<f32> {
    if f4x4::applies(g) {
        return f4x4::forward(g, x, w, epilogue);
    }
    let (c_in, c_out) = (g.c_in, g.c_out);
    with_buffer(&U, c_out * 16 * c_in, |u| {
        weight_transform(w, u); // [16, C_out, C_in]
        transformed_forward(g, x, u, epilogue)
    })
}

/// How many transformed kernels [`transform_weights`] keeps per channel pair for kernels
/// of `pairs = C_out · C_in` channel pairs: F(2×2)'s 16, and F(4×4)'s 36 after them where
/// its kernels apply.
pub(crate) fn entries(pairs: usize) -> usize {
    16 + if f4x4::kernels_apply_to(pairs) {
        f4x4::ENTRIES
    } else {
        0
    }
}

/// The kernels `w` `[C_out, C_in·9]` in Winograd's domain, `[entries, C_out, C_in]` (see
/// [`entries`]): what [`forward`] computes on every call, for [`transformed_forward`] to
/// reuse.
pub(crate) fn transform_weights(w: &[f32]) -> Vec<f32> {
    let pairs = w.len() / 9;
    let mut u = vec![0f32; entries(pairs) * pairs];
    let (small, large) = u.split_at_mut(16 * pairs);
    weight_transform(w, small);
    if !large.is_empty() {
        f4x4::weight_transform(w, large);
    }
    u
}

/// [`forward`] with the kernels already transformed by [`transform_weights`].
pub(crate) fn transformed_forward(
    g: &ConvGeometry,
    x: &[f32],
    u: &[f32],
    epilogue: Epilogue<'_>,
) -> Vec<f32> {
    let pairs = g.c_in * g.c_out;
    if f4x4::applies(g) {
        return f4x4::transformed_forward(g, x, &u[16 * pairs..], epilogue);
    }
    let [h, wd] = g.input;
    let (th, tw) = (h.div_ceil(2), wd.div_ceil(2));
    let (c_in, c_out) = (g.c_in, g.c_out);
    let p = h * wd;
    let units = g.batch * th; // tile rows
    let rows = block_rows(g);
    let thin = rows * tw < MIN_TILES;
    let rows = if thin { units } else { rows };
    let mut out = vec![0f32; g.batch * c_out * p];
    let shared = SharedOutput(out.as_mut_ptr());
    (0..units.div_ceil(rows)).into_par_iter().for_each(|blk| {
        let first = blk * rows;
        let count = rows.min(units - first);
        let n = count * tw;
        with_buffer(&V, 16 * c_in * n, |v| {
            with_buffer(&M, 16 * c_out * n, |m| {
                block(g, x, u, epilogue, &shared, (first, count), thin, v, m)
            })
        })
    });
    out
}

multiversion! {
    /// One block of `count` tile rows from tile row `first` (`rows`): input transform into
    /// `v` (`[16, C_in, n]`), 16 GEMMs into `m` (`[16, C_out, n]`, threaded when `thin`),
    /// output transform and epilogue into `out`; the transforms at this CPU's vector width.
    #[allow(clippy::too_many_arguments)]
    fn block(
        g: &ConvGeometry,
        x: &[f32],
        u: &[f32],
        epilogue: Epilogue<'_>,
        out: &SharedOutput,
        rows: (usize, usize),
        thin: bool,
        v: &mut [f32],
        m: &mut [f32],
    ) => block_body
}

/// [`block`]'s body (inlined into each instruction set's copy).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn block_body(
    g: &ConvGeometry,
    x: &[f32],
    u: &[f32],
    epilogue: Epilogue<'_>,
    out: &SharedOutput,
    (first, count): (usize, usize),
    thin: bool,
    v: &mut [f32],
    m: &mut [f32],
) {
    let [h, wd] = g.input;
    let (th, tw) = (h.div_ceil(2), wd.div_ceil(2));
    let (c_in, c_out) = (g.c_in, g.c_out);
    let p = h * wd;
    let n = count * tw;
    let floor = epilogue.floor();
    let mut s = vec![0f32; 4 * (2 * tw + 2)];
    let wide = isa() == Isa::Avx512;
    for c in 0..c_in {
        for k in 0..count {
            let (b, ty) = ((first + k) / th, (first + k) % th);
            let plane = &x[(b * c_in + c) * p..(b * c_in + c + 1) * p];
            let dst = |xi: usize| (xi * c_in + c) * n + k * tw;
            #[cfg(target_arch = "x86_64")]
            if c + 1 < c_in {
                let next = &x[(b * c_in + c + 1) * p..(b * c_in + c + 2) * p];
                prefetch_rows(next, [h, wd], ty);
            }
            #[cfg(target_arch = "x86_64")]
            if wide {
                // SAFETY: `isa` found AVX-512 on this CPU.
                unsafe { avx512::input_row(plane, [h, wd], ty, v, dst) };
                continue;
            }
            input_row(plane, [h, wd], ty, &mut s, v, dst);
        }
    }
    products(u, v, m, [c_out, c_in, n], thin);
    let mut y = vec![0f32; 2 * 2 * tw];
    let mut scratch = vec![0f32; 12 * n];
    for co in 0..c_out {
        let bias = epilogue.bias.map_or(0.0, |bias| bias[co]);
        // The four outputs of every tile of the block (n of them, in tile-row order).
        let entry = |xi: usize| &m[(xi * c_out + co) * n..][..n];
        let [r0, r1, r2, r3] = output_tiles(entry, &mut scratch, n);
        for k in 0..count {
            let (b, ty) = ((first + k) / th, (first + k) % th);
            let (top, bottom) = y.split_at_mut(2 * tw);
            let tiles = k * tw..(k + 1) * tw;
            let r = [
                &r0[tiles.clone()],
                &r1[tiles.clone()],
                &r2[tiles.clone()],
                &r3[tiles],
            ];
            interleave(r[0], r[1], top, wide);
            interleave(r[2], r[3], bottom, wide);
            let oy = 2 * ty;
            let height = 2.min(h - oy);
            let offset = (b * c_out + co) * p + oy * wd;
            // SAFETY: rows oy, oy+1 of plane (b, co) belong to tile row (b, ty), which
            // only this block computes; the range lies inside `out`.
            let dst = unsafe { out.slice(offset, height * wd) };
            let residual = epilogue.residual.map(|r| &r[offset..offset + height * wd]);
            for (i, row) in dst.chunks_mut(wd).enumerate() {
                let src = &y[i * 2 * tw..i * 2 * tw + wd];
                let r = residual.map(|r| &r[i * wd..(i + 1) * wd]);
                finish_row(row, src, bias, r, floor);
            }
        }
    }
}

/// The GEMM of every transformed entry ξ, `m[ξ] = u[ξ] · v[ξ]`: `u` `[entries, C_out, C_in]`,
/// `v` `[entries, C_in, n]`, `m` `[entries, C_out, n]` (its length gives the entries), the
/// entries spread over the threads where `threaded`, one after the other on this one
/// otherwise. Both tile sizes' forward blocks run it.
pub(super) fn products(
    u: &[f32],
    v: &[f32],
    m: &mut [f32],
    [c_out, c_in, n]: [usize; 3],
    threaded: bool,
) {
    let gemm = |(xi, dst): (usize, &mut [f32])| {
        // SAFETY: dst is c_out×n row-major, v's ξ-slice c_in×n and u's c_out×c_in,
        // both row-major inside their buffers.
        unsafe {
            matmul(
                c_out,
                n,
                c_in,
                dst,
                (1, n),
                false,
                &u[xi * c_out * c_in..],
                (1, c_in),
                &v[xi * c_in * n..],
                (1, n),
                Parallelism::None,
            )
        }
    };
    match threaded {
        true => m.par_chunks_mut(c_out * n).enumerate().for_each(gemm),
        false => m.chunks_mut(c_out * n).enumerate().for_each(gemm),
    }
}

/// Asks the caches for the input rows of tile row `ty` of `plane` (`[h, w]`), the next
/// channel's, read one pass over the block's tile rows later: a jump of a whole plane that
/// the hardware prefetcher does not foresee (b8 at 56², 64 channels, on Zen 5: 4.1–4.4
/// against 4.8–5.7 ms a convolution; at b1 the rows are in cache and it changes nothing).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn prefetch_rows(plane: &[f32], [h, w]: [usize; 2], ty: usize) {
    use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
    let rows = (2 * ty).saturating_sub(1)..(2 * ty + 3).min(h);
    for y in rows {
        for at in (y * w..(y + 1) * w).step_by(16) {
            // SAFETY: a prefetch of an address inside `plane` (it never faults anyway).
            unsafe { _mm_prefetch::<_MM_HINT_T0>(plane.as_ptr().add(at).cast()) };
        }
    }
}

/// `out[2i] = a[i]`, `out[2i + 1] = b[i]`: a tile row's two output rows from its tiles'
/// columns (with AVX-512 registers where `wide`).
#[inline(always)]
fn interleave(a: &[f32], b: &[f32], out: &mut [f32], wide: bool) {
    #[cfg(target_arch = "x86_64")]
    if wide {
        // SAFETY: `wide` says `isa` found AVX-512 on this CPU.
        return unsafe { avx512::interleave(a, b, out) };
    }
    for ((pair, a), b) in out.chunks_exact_mut(2).zip(a).zip(b) {
        (pair[0], pair[1]) = (*a, *b);
    }
}

thread_local! {
    /// Per-thread buffers of the transformed weights (`U`), inputs (`V`) and products (`M`),
    /// reused across calls: no allocation and no page faults per convolution.
    static U: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
    static V: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
    static M: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// `Bᵀ d B` of every tile of tile row `ty` of one input plane, written to `v` at
/// `dst(ξ) + tx` for each of the 16 entries ξ. `s` is scratch of `4 · (2·tw + 2)` floats.
///
/// `Bᵀ` rows: (1, 0, −1, 0), (0, 1, 1, 0), (0, −1, 1, 0), (0, 1, 0, −1).
#[inline(always)]
fn input_row(
    plane: &[f32],
    [h, w]: [usize; 2],
    ty: usize,
    s: &mut [f32],
    v: &mut [f32],
    dst: impl Fn(usize) -> usize,
) {
    let tw = w.div_ceil(2);
    let width = 2 * tw + 2; // padded columns −1 ..= 2·tw
    let row = |i: usize| -> Option<&[f32]> {
        let y = (2 * ty + i).checked_sub(1)?;
        (y < h).then(|| &plane[y * w..(y + 1) * w])
    };
    let (d0, d1, d2, d3) = (row(0), row(1), row(2), row(3));
    // Bᵀ d along columns: s0 = d0 − d2, s1 = d1 + d2, s2 = d2 − d1, s3 = d1 − d3.
    let (s0, rest) = s.split_at_mut(width);
    let (s1, rest) = rest.split_at_mut(width);
    let (s2, s3) = rest.split_at_mut(width);
    fn get(r: Option<&[f32]>) -> &[f32] {
        r.unwrap_or(&[])
    }
    let combine = |out: &mut [f32], a: &[f32], sa: f32, b: &[f32], sb: f32| {
        out.fill(0.0);
        for (o, v) in out[1..].iter_mut().zip(a) {
            *o = sa * v;
        }
        for (o, v) in out[1..].iter_mut().zip(b) {
            *o += sb * v;
        }
    };
    combine(s0, get(d0), 1.0, get(d2), -1.0);
    combine(s1, get(d1), 1.0, get(d2), 1.0);
    combine(s2, get(d2), 1.0, get(d1), -1.0);
    combine(s3, get(d1), 1.0, get(d3), -1.0);
    // (Bᵀ d) B along rows, for tile tx on padded columns 2tx .. 2tx+3 = (a, b, c, d):
    // split by parity, a = e[tx], b = o[tx], c = e[tx + 1], d = o[tx + 1], so that every
    // entry is a contiguous (vectorisable) difference or sum of two shifted rows.
    let mut e = [0f32; SPLIT];
    let mut o = [0f32; SPLIT];
    for (i, si) in [&*s0, &*s1, &*s2, &*s3].into_iter().enumerate() {
        let [o0, o1, o2, o3] = [0, 1, 2, 3].map(|j| dst(4 * i + j));
        for chunk in 0..tw.div_ceil(SPLIT - 1) {
            let from = chunk * (SPLIT - 1);
            let len = (SPLIT - 1).min(tw - from);
            let (e, o) = (&mut e[..=len], &mut o[..=len]);
            for ((e, o), pair) in e
                .iter_mut()
                .zip(o.iter_mut())
                .zip(si[2 * from..].chunks_exact(2))
            {
                (*e, *o) = (pair[0], pair[1]);
            }
            let at = |offset: usize| offset + from..offset + from + len;
            let (a, b, c, d) = (&e[..len], &o[..len], &e[1..], &o[1..]);
            difference(&mut v[at(o0)], a, c);
            sum(&mut v[at(o1)], b, c);
            difference(&mut v[at(o2)], c, b);
            difference(&mut v[at(o3)], b, d);
        }
    }
}

/// Tiles per chunk of [`input_row`]'s parity split (on the stack), plus one.
const SPLIT: usize = 65;

/// `out = a − b` element by element.
#[inline(always)]
fn difference(out: &mut [f32], a: &[f32], b: &[f32]) {
    for ((o, a), b) in out.iter_mut().zip(a).zip(b) {
        *o = a - b;
    }
}

/// `out = a + b` element by element.
#[inline(always)]
fn sum(out: &mut [f32], a: &[f32], b: &[f32]) {
    for ((o, a), b) in out.iter_mut().zip(a).zip(b) {
        *o = a + b;
    }
}

/// `Aᵀ m A` of `n` tiles: `entry(ξ)` gives entry ξ of each; returns the tiles' four
/// outputs (top left, top right, bottom left, bottom right), `n` each, inside `scratch`
/// (`12·n` floats). `Aᵀ` rows: (1, 1, 1, 0), (0, 1, −1, −1). Each step is a contiguous
/// three-term sum or difference over the tiles (vector loops).
#[inline(always)]
fn output_tiles<'a, 's>(
    entry: impl Fn(usize) -> &'a [f32],
    scratch: &'s mut [f32],
    n: usize,
) -> [&'s [f32]; 4] {
    let (q, r) = scratch.split_at_mut(8 * n);
    // q_ij = Σ_k Aᵀ[i][k] m[4k + j]: q_0j = m_j + m_4+j + m_8+j, q_1j = m_4+j − m_8+j − m_12+j.
    for (j, q) in q.chunks_exact_mut(n).enumerate() {
        let (i, j) = (j / 4, j % 4);
        match i {
            0 => add3(q, entry(j), entry(4 + j), entry(8 + j)),
            _ => sub3(q, entry(4 + j), entry(8 + j), entry(12 + j)),
        }
    }
    let q = &*q;
    let q: [&[f32]; 8] = std::array::from_fn(|i| &q[i * n..(i + 1) * n]);
    let (r01, r23) = r.split_at_mut(2 * n);
    let (r0, r1) = r01.split_at_mut(n);
    let (r2, r3) = r23.split_at_mut(n);
    // The outputs Σ_l q_il Aᵀ[j][l].
    add3(r0, q[0], q[1], q[2]);
    sub3(r1, q[1], q[2], q[3]);
    add3(r2, q[4], q[5], q[6]);
    sub3(r3, q[5], q[6], q[7]);
    [&*r0, &*r1, &*r2, &*r3]
}

/// `out = a + b + c` element by element.
#[inline(always)]
fn add3(out: &mut [f32], a: &[f32], b: &[f32], c: &[f32]) {
    for (((o, a), b), c) in out.iter_mut().zip(a).zip(b).zip(c) {
        *o = a + b + c;
    }
}

/// `out = a − b − c` element by element.
#[inline(always)]
fn sub3(out: &mut [f32], a: &[f32], b: &[f32], c: &[f32]) {
    for (((o, a), b), c) in out.iter_mut().zip(a).zip(b).zip(c) {
        *o = a - b - c;
    }
}

/// `G`, the 4×3 kernel transform of F(2, 3).
const G: [[f32; 3]; 4] = [
    [1.0, 0.0, 0.0],
    [0.5, 0.5, 0.5],
    [0.5, -0.5, 0.5],
    [0.0, 0.0, 1.0],
];

/// The coefficients of [`transform_weights`] for kernels of `pairs` channel pairs,
/// `[entries(pairs), 9]`: F(2×2)'s [`kron_g`], then F(4×4)'s where it keeps kernels.
pub(crate) fn transform_coefficients(pairs: usize) -> Vec<f32> {
    let mut all = kron_g().to_vec();
    if entries(pairs) > 16 {
        all.extend(f4x4::kron_g());
    }
    all
}

/// `G ⊗ G`, `[16, 9]` row-major: entry ξ = 4r + c of `G g Gᵀ` is row ξ times the kernel's
/// nine taps.
pub(crate) fn kron_g() -> [f32; 16 * 9] {
    let mut coefficients = [0f32; 16 * 9];
    for (row, dst) in coefficients.chunks_mut(9).enumerate() {
        let (r, c) = (row / 4, row % 4);
        for (tap, value) in dst.iter_mut().enumerate() {
            *value = G[r][tap / 3] * G[c][tap % 3];
        }
    }
    coefficients
}

/// `U = G g Gᵀ` of every 3×3 kernel, `w` `[C_out·C_in, 9]` → `u` `[16, C_out·C_in]`: one GEMM
/// `u = (G ⊗ G) · wᵀ` (16 × 9 coefficients, `wᵀ` read through strides).
fn weight_transform(w: &[f32], u: &mut [f32]) {
    let kernels = w.len() / 9;
    let coefficients = kron_g();
    // SAFETY: u is 16×kernels row-major, the coefficients 16×9, and w read as 9×kernels
    // (column stride 9, row stride 1) stays inside w.
    unsafe {
        matmul(
            16,
            kernels,
            9,
            u,
            (1, kernels),
            false,
            &coefficients,
            (1, 9),
            w,
            (9, 1),
            crate::conv::gemm_parallelism(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::conv::tests::{assert_every_epilogue, same_3x3, values};

    #[test]
    fn winograd_matches_the_definition_on_odd_and_even_maps_with_every_epilogue() {
        for (batch, c_in, c_out, h, w) in [
            (1, 16, 24, 9, 9),
            (3, 17, 16, 8, 11),
            (2, 32, 16, 10, 8),
            (2, 16, 16, 24, 22),
            (1, 16, 16, 6, 134), // 67 tiles a row: more than one chunk of the parity split
        ] {
            let g = same_3x3(batch, c_in, c_out, [h, w]);
            assert!(!f4x4::applies(&g), "{g:?} is F(4×4)'s");
            assert_every_epilogue(&g, 1, 1e-5, forward);
        }
    }

    /// The AVX-512 input transform gives the portable one's bits on every width from 1 to
    /// 70 (1 to 35 tiles: one, two and three registers a row, every tail) and on the first,
    /// inner and last tile rows of odd and even heights (missing rows above and below), with
    /// signed zeros in the plane (where `d1 + 0` and `d1` differ).
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_avx512_input_transform_gives_the_portable_bits_on_every_width() {
        if crate::isa::detected() < Isa::Avx512 {
            println!("no AVX-512 on this CPU: nothing to compare");
            return;
        }
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for w in 1..=70 {
            for h in [1, 2, 5, 6] {
                let mut plane = values(h * w, w as u64);
                for (i, x) in plane.iter_mut().enumerate().filter(|(i, _)| i % 5 == 0) {
                    *x = if i % 2 == 0 { -0.0 } else { 0.0 };
                }
                let tw = w.div_ceil(2);
                let dst = |xi: usize| xi * (tw + 3) + 1;
                for ty in 0..h.div_ceil(2) {
                    let mut want = vec![f32::NAN; 16 * (tw + 3)];
                    let mut got = want.clone();
                    let mut s = vec![0f32; 4 * (2 * tw + 2)];
                    input_row(&plane, [h, w], ty, &mut s, &mut want, dst);
                    // SAFETY: checked above that this CPU has AVX-512.
                    unsafe { avx512::input_row(&plane, [h, w], ty, &mut got, dst) };
                    assert_eq!(bits(&got), bits(&want), "{h}×{w}, tile row {ty}");
                }
            }
        }
    }

    /// The AVX-512 interleave of a tile row's output columns gives the portable one's values
    /// for every length from 0 to 40 tiles.
    #[test]
    fn the_interleave_of_output_columns_is_the_same_on_every_instruction_set() {
        let wide = crate::isa::detected() == Isa::Avx512;
        for n in 0..=40 {
            let (a, b) = (values(n, 1), values(n, 2));
            let (mut got, mut want) = (vec![f32::NAN; 2 * n], vec![f32::NAN; 2 * n]);
            interleave(&a, &b, &mut got, wide);
            interleave(&a, &b, &mut want, false);
            assert_eq!(got, want, "{n} tiles");
            assert!(want.iter().step_by(2).eq(a.iter()), "{n}: left columns");
            assert!(
                want.iter().skip(1).step_by(2).eq(b.iter()),
                "{n}: right columns"
            );
        }
    }

    #[test]
    fn only_padded_stride_one_3x3_convolutions_with_enough_channels_apply() {
        let base = same_3x3(8, 64, 64, [56, 56]);
        assert!(applies(&base));
        assert!(!applies(&ConvGeometry {
            stride: [2, 2],
            ..base
        }));
        assert!(!applies(&ConvGeometry {
            kernel: [1, 1],
            padding: [0; 4],
            ..base
        }));
        assert!(!applies(&ConvGeometry {
            padding: [0; 4],
            ..base
        }));
        assert!(!applies(&ConvGeometry { c_out: 1, ..base }));
        assert!(!applies(&ConvGeometry {
            input: [7, 7],
            ..base
        }));
    }
}
