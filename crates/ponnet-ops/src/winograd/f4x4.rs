//! Winograd's F(4×4, 3×3) for the forward pass on large maps: 6×6 input tiles, 36 GEMMs,
//! 2.25 multiplications per output and channel pair where F(2×2, 3×3) takes 4 — and 2.25
//! transformed values per output pixel to write and read where F(2×2) has 4.
//!
//! Every transform multiplies by powers of two only (`Bᵀ`'s −5 is written −4 − 1), so each
//! step is one rounding of an addition: the AVX-512 copy and the portable one give the same
//! bits. The kernels' transform `G` has sixths and twenty-fourths, so results differ from
//! F(2×2)'s by float rounding (≈ 1e-5 relative instead of ≈ 1e-6).

use rayon::prelude::*;

use crate::conv::{ConvGeometry, Epilogue, SharedOutput, finish_row, matmul, with_buffer};
use crate::isa::{Isa, isa, multiversion};

#[cfg(target_arch = "x86_64")]
mod avx512;

/// Maps smaller than this (either side) keep F(2×2): below it a batch has too few tiles of
/// 4×4 for the 36 GEMMs (b8 at 14², 256 channels: 12 tiles an image).
const MIN_SIDE: usize = 24;

/// Kernels with more than this many channel pairs keep F(2×2): their 36 transformed copies
/// (`36 · C_out · C_in` floats, kept beside F(2×2)'s 16 by the folded network) would cost
/// more memory than the maps they serve are worth (in a ResNet the wide kernels are at
/// S/16 and below, under [`MIN_SIDE`] for the inputs PonNet takes).
const MAX_PAIRS: usize = 128 * 128;

/// Tiles per block at most: the block's 36 transformed planes of inputs and products stay
/// near the thread's L2 (b8: 56 tiles at 56², 63 at 28²).
const MAX_TILES: usize = 64;

/// Transformed kernels per channel pair.
pub(crate) const ENTRIES: usize = 36;

/// Whether [`forward`] computes `g`: a geometry of F(2×2, 3×3) (`super::applies`) on maps
/// of at least [`MIN_SIDE`]² whose kernels [`kernels_apply`].
pub(crate) fn applies(g: &ConvGeometry) -> bool {
    super::applies(g) && kernels_apply(g) && g.input[0] >= MIN_SIDE && g.input[1] >= MIN_SIDE
}

/// Whether kernels of `g` are kept transformed for this path too (the map size not read):
/// F(2×2)'s kernels with at most [`MAX_PAIRS`] channel pairs.
pub(crate) fn kernels_apply(g: &ConvGeometry) -> bool {
    super::kernels_apply(g) && kernels_apply_to(g.c_in * g.c_out)
}

/// The part of [`kernels_apply`] that the channel pairs decide (`C_out · C_in`).
pub(crate) fn kernels_apply_to(pairs: usize) -> bool {
    pairs <= MAX_PAIRS
}

/// `Bᵀ` of F(4, 3) applied to six values: rows (4, 0, −5, 0, 1, 0), (0, −4, −4, 1, 1, 0),
/// (0, 4, −4, −1, 1, 0), (0, −2, −1, 2, 1, 0), (0, 2, −1, −2, 1, 0), (0, 4, 0, −5, 0, 1), each
/// as sums and differences scaled by powers of two (the order the AVX-512 copy follows).
#[inline(always)]
pub(crate) fn bt(s: [f32; 6]) -> [f32; 6] {
    let (d02, d13) = (s[0] - s[2], s[1] - s[3]);
    let (e42, e53) = (s[4] - s[2], s[5] - s[3]);
    let (p34, p12) = (s[3] + s[4], s[1] + s[2]);
    let (m43, m12) = (s[4] - s[3], s[1] - s[2]);
    let d31 = s[3] - s[1];
    [
        4.0 * d02 + e42,
        p34 - 4.0 * p12,
        m43 + 4.0 * m12,
        e42 + 2.0 * d31,
        e42 - 2.0 * d31,
        4.0 * d13 + e53,
    ]
}

/// `Aᵀ` of F(4, 3) applied to six values: rows (1, 1, 1, 1, 1, 0), (0, 1, −1, 2, −2, 0),
/// (0, 1, 1, 4, 4, 0), (0, 1, −1, 8, −8, 1).
#[inline(always)]
pub(crate) fn at(m: [f32; 6]) -> [f32; 4] {
    let (a, b) = (m[1] + m[2], m[1] - m[2]);
    let (c, d) = (m[3] + m[4], m[3] - m[4]);
    [m[0] + a + c, b + 2.0 * d, a + 4.0 * c, b + 8.0 * d + m[5]]
}

/// `G`, the 6×3 kernel transform of F(4, 3).
const G: [[f64; 3]; 6] = [
    [1.0 / 4.0, 0.0, 0.0],
    [-1.0 / 6.0, -1.0 / 6.0, -1.0 / 6.0],
    [-1.0 / 6.0, 1.0 / 6.0, -1.0 / 6.0],
    [1.0 / 24.0, 1.0 / 12.0, 1.0 / 6.0],
    [1.0 / 24.0, -1.0 / 12.0, 1.0 / 6.0],
    [0.0, 0.0, 1.0],
];

/// `G ⊗ G`, `[36, 9]` row-major (each product of two entries of `G` rounded once).
pub(crate) fn kron_g() -> [f32; ENTRIES * 9] {
    let mut coefficients = [0f32; ENTRIES * 9];
    for (row, dst) in coefficients.chunks_mut(9).enumerate() {
        let (r, c) = (row / 6, row % 6);
        for (tap, value) in dst.iter_mut().enumerate() {
            *value = (G[r][tap / 3] * G[c][tap % 3]) as f32;
        }
    }
    coefficients
}

/// `U = G g Gᵀ` of every 3×3 kernel, `w` `[C_out·C_in, 9]` → `u` `[36, C_out·C_in]`: one
/// GEMM `u = (G ⊗ G) · wᵀ`.
pub(crate) fn weight_transform(w: &[f32], u: &mut [f32]) {
    let kernels = w.len() / 9;
    let coefficients = kron_g();
    // SAFETY: u is 36×kernels row-major, the coefficients 36×9, and w read as 9×kernels
    // (column stride 9, row stride 1) stays inside w.
    unsafe {
        matmul(
            ENTRIES,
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

thread_local! {
    /// Per-thread buffers of the transformed weights, inputs and products, and of the
    /// padded input rows and assembled output rows: reused across calls.
    static U: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
    static V: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
    static M: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
    static ROWS: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// `act(conv(x, w) + bias + residual)` for a geometry that [`applies`]: `x`
/// `[B, C_in, H, W]`, `w` `[C_out, C_in·9]`, the result `[B, C_out, H, W]`.
pub(crate) fn forward(g: &ConvGeometry, x: &[f32], w: &[f32], epilogue: Epilogue<'_>) -> Vec<f32> {
    with_buffer(&U, ENTRIES * g.c_out * g.c_in, |u| {
        weight_transform(w, u);
        transformed_forward(g, x, u, epilogue)
    })
}

/// [`forward`] with the kernels already transformed by [`weight_transform`].
///
/// Blocks of whole tile rows (4 output rows of one image each) spread over the threads;
/// each block's input transform, 36 GEMMs and output transform run on one thread.
pub(crate) fn transformed_forward(
    g: &ConvGeometry,
    x: &[f32],
    u: &[f32],
    epilogue: Epilogue<'_>,
) -> Vec<f32> {
    let [h, w] = g.input;
    let (th, tw) = (h.div_ceil(4), w.div_ceil(4));
    let units = g.batch * th;
    let threads = rayon::current_num_threads().max(1);
    let rows = units.div_ceil(threads).clamp(1, (MAX_TILES / tw).max(1));
    let mut out = vec![0f32; g.batch * g.c_out * h * w];
    let shared = SharedOutput(out.as_mut_ptr());
    (0..units.div_ceil(rows)).into_par_iter().for_each(|blk| {
        let (first, count) = (blk * rows, rows.min(units - blk * rows));
        let n = count * tw;
        with_buffer(&V, ENTRIES * g.c_in * n, |v| {
            with_buffer(&M, ENTRIES * g.c_out * n, |m| {
                with_buffer(&ROWS, 6 * padded_width(tw), |rows| {
                    block(g, x, u, epilogue, &shared, (first, count), v, m, rows)
                })
            })
        })
    });
    out
}

/// Floats of one padded row: column −1 at 0, then the row, then zeros past the last tile's
/// reach, rounded up to whole groups of 16 tiles (the AVX-512 copy reads 4 floats past
/// them).
fn padded_width(tw: usize) -> usize {
    4 * tw.div_ceil(16) * 16 + 8
}

multiversion! {
    /// One block of `count` tile rows from tile row `first`: input transform into `v`
    /// (`[36, C_in, n]`), 36 GEMMs into `m` (`[36, C_out, n]`), output transform and
    /// epilogue into `out`; `rows` is scratch for six padded rows.
    #[allow(clippy::too_many_arguments)]
    fn block(
        g: &ConvGeometry,
        x: &[f32],
        u: &[f32],
        epilogue: Epilogue<'_>,
        out: &SharedOutput,
        tile_rows: (usize, usize),
        v: &mut [f32],
        m: &mut [f32],
        rows: &mut [f32],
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
    v: &mut [f32],
    m: &mut [f32],
    rows: &mut [f32],
) {
    let [h, w] = g.input;
    let (th, tw) = (h.div_ceil(4), w.div_ceil(4));
    let (c_in, c_out, n) = (g.c_in, g.c_out, count * tw);
    let wide = isa() == Isa::Avx512;
    let pw = padded_width(tw);
    rows.fill(0.0);
    for c in 0..c_in {
        for k in 0..count {
            let (b, ty) = ((first + k) / th, (first + k) % th);
            let plane = &x[(b * c_in + c) * h * w..][..h * w];
            let live = pad_rows(plane, [h, w], ty, rows, pw);
            input_tiles(rows, pw, live, tw, v, (c * n + k * tw, c_in * n), wide);
        }
    }
    super::products(u, v, m, [c_out, c_in, n], false);
    output_block(g, m, epilogue, out, (first, count), rows, wide);
}

/// Copies the six input rows of tile row `ty` into `rows` (each at column offset 1 of its
/// `pw` floats, zeros around it); returns which of them lie inside the map (the others are
/// left zero).
#[inline(always)]
fn pad_rows(
    plane: &[f32],
    [h, w]: [usize; 2],
    ty: usize,
    rows: &mut [f32],
    pw: usize,
) -> [bool; 6] {
    std::array::from_fn(|q| {
        let dst = &mut rows[q * pw..(q + 1) * pw];
        match (4 * ty + q).checked_sub(1).filter(|&y| y < h) {
            Some(y) => {
                dst[1..1 + w].copy_from_slice(&plane[y * w..(y + 1) * w]);
                true
            }
            None => {
                dst[1..1 + w].fill(0.0);
                false
            }
        }
    })
}

/// `Bᵀ d B` of each of the `tw` tiles of six padded rows, written to
/// `v[ξ · stride + offset + tx]` for `(offset, stride) = at` (16 tiles a step in AVX-512
/// registers where `wide`).
#[inline(always)]
fn input_tiles(
    rows: &[f32],
    pw: usize,
    live: [bool; 6],
    tw: usize,
    v: &mut [f32],
    (offset, stride): (usize, usize),
    wide: bool,
) {
    #[cfg(target_arch = "x86_64")]
    if wide {
        // SAFETY: `wide` says `isa` found AVX-512; `rows` holds six rows of `pw` floats
        // (`padded_width`) and `v` every entry's plane of the block's tiles.
        return unsafe { avx512::input_tiles(rows, pw, live, tw, v, (offset, stride)) };
    }
    for tx in 0..tw {
        let mut cols = [[0f32; 6]; 6]; // [q][j]: Bᵀ along each row's six columns
        for (q, col) in cols.iter_mut().enumerate() {
            if live[q] {
                let r = &rows[q * pw + 4 * tx..][..6];
                *col = bt(std::array::from_fn(|m| r[m]));
            }
        }
        for j in 0..6 {
            let t = bt(std::array::from_fn(|q| cols[q][j]));
            for (i, value) in t.into_iter().enumerate() {
                v[(i * 6 + j) * stride + offset + tx] = value;
            }
        }
    }
}

/// `Aᵀ M A` of every tile of the block into its four output rows, then the epilogue into
/// `out`; `rows` is scratch (four rows of whole groups of 16 tiles).
#[inline(always)]
fn output_block(
    g: &ConvGeometry,
    m: &[f32],
    epilogue: Epilogue<'_>,
    out: &SharedOutput,
    (first, count): (usize, usize),
    rows: &mut [f32],
    wide: bool,
) {
    let [h, w] = g.input;
    let (th, tw) = (h.div_ceil(4), w.div_ceil(4));
    let (c_out, n) = (g.c_out, count * tw);
    let pw = padded_width(tw);
    let floor = epilogue.floor();
    for co in 0..c_out {
        let bias = epilogue.bias.map_or(0.0, |bias| bias[co]);
        for k in 0..count {
            let (b, ty) = ((first + k) / th, (first + k) % th);
            output_tiles(m, (co * n + k * tw, c_out * n), tw, rows, pw, wide);
            let oy = 4 * ty;
            let height = 4.min(h - oy);
            let offset = (b * c_out + co) * h * w + oy * w;
            // SAFETY: rows oy..oy+4 of plane (b, co) belong to tile row (b, ty), which
            // only this block computes; the range lies inside `out`.
            let dst = unsafe { out.slice(offset, height * w) };
            let residual = epilogue.residual.map(|r| &r[offset..offset + height * w]);
            for (p, row) in dst.chunks_mut(w).enumerate() {
                let r = residual.map(|r| &r[p * w..(p + 1) * w]);
                finish_row(row, &rows[p * pw..p * pw + w], bias, r, floor);
            }
        }
    }
}

/// The four output rows of `tw` tiles, `rows[p · pw + 4·tx + q] = (Aᵀ M A)[p][q]`, from
/// `m[ξ · stride + offset + tx]` for `(offset, stride) = at` (16 tiles a step in AVX-512
/// registers where `wide`).
#[inline(always)]
fn output_tiles(
    m: &[f32],
    (offset, stride): (usize, usize),
    tw: usize,
    rows: &mut [f32],
    pw: usize,
    wide: bool,
) {
    #[cfg(target_arch = "x86_64")]
    if wide {
        // SAFETY: `wide` says `isa` found AVX-512; `m` holds every entry's plane of the
        // block's tiles and `rows` four rows of `pw` floats (`padded_width`).
        return unsafe { avx512::output_tiles(m, (offset, stride), tw, rows, pw) };
    }
    for tx in 0..tw {
        let entry = |i: usize, j: usize| m[(i * 6 + j) * stride + offset + tx];
        // [j][p]: Aᵀ down each of the six columns, then along each of the four rows.
        let columns: [[f32; 4]; 6] =
            std::array::from_fn(|j| at(std::array::from_fn(|i| entry(i, j))));
        for p in 0..4 {
            let y = at(std::array::from_fn(|j| columns[j][p]));
            rows[p * pw + 4 * tx..][..4].copy_from_slice(&y);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::conv::tests::{assert_every_epilogue, same_3x3};

    #[test]
    fn f4x4_matches_the_definition_on_odd_and_even_maps_with_every_epilogue() {
        // Maps with partial tiles at the bottom and right, one group of 16 tiles and more.
        for (batch, c_in, c_out, input) in [
            (1, 16, 24, [24, 24]),
            (2, 17, 16, [25, 27]),
            (1, 16, 16, [30, 26]),
            (1, 16, 17, [28, 70]),
        ] {
            let g = same_3x3(batch, c_in, c_out, input);
            assert!(applies(&g), "{g:?}");
            assert_every_epilogue(&g, 11, 5e-5, forward);
        }
    }

    #[test]
    fn the_transforms_are_btdb_and_atma() {
        // Bᵀ and Aᵀ as matrices (the rows the doc comments give) against the sums.
        let bt_rows = [
            [4., 0., -5., 0., 1., 0.],
            [0., -4., -4., 1., 1., 0.],
            [0., 4., -4., -1., 1., 0.],
            [0., -2., -1., 2., 1., 0.],
            [0., 2., -1., -2., 1., 0.],
            [0., 4., 0., -5., 0., 1.],
        ];
        let at_rows = [
            [1., 1., 1., 1., 1., 0.],
            [0., 1., -1., 2., -2., 0.],
            [0., 1., 1., 4., 4., 0.],
            [0., 1., -1., 8., -8., 1.],
        ];
        let s = [0.5f32, -1.25, 2.0, 0.75, -3.5, 1.5];
        let dot = |r: &[f32; 6]| r.iter().zip(&s).map(|(a, b)| a * b).sum::<f32>();
        for (got, row) in bt(s).iter().zip(&bt_rows) {
            assert_eq!(*got, dot(row));
        }
        for (got, row) in at(s).iter().zip(&at_rows) {
            assert_eq!(*got, dot(row));
        }
    }

    #[test]
    fn only_large_maps_of_at_most_128_squared_channel_pairs_apply() {
        assert!(applies(&same_3x3(1, 64, 64, [56, 56])));
        assert!(applies(&same_3x3(1, 128, 128, [28, 28])));
        assert!(
            !applies(&same_3x3(1, 128, 128, [23, 28])),
            "a side under 24"
        );
        assert!(
            !applies(&same_3x3(1, 256, 256, [28, 28])),
            "256 × 256 kernels"
        );
        assert!(
            kernels_apply(&same_3x3(1, 128, 128, [1, 1])),
            "the map is not read"
        );
        let mut strided = same_3x3(1, 64, 64, [56, 56]);
        strided.stride = [2, 2];
        assert!(!applies(&strided));
    }
}
