//! The weight gradient of a convolution that [`super::applies`] to, in Winograd's domain.
//!
//! With `U = G g Gᵀ`, `V = Bᵀ d B` and `M = U ⊙ V` summed over input channels, each output
//! tile is `Y = Aᵀ M A`, so `∂M = A ∂Y Aᵀ` (4×4 from the tile's 2×2 output gradient),
//! `∂U[ξ] = Σ_tiles ∂M[ξ]ᵀ V[ξ]` (16 GEMMs, `C_out × C_in` each, over the tiles) and
//! `∂g = Gᵀ ∂U G` per kernel: 16 multiplications per tile and channel pair where the pixel
//! rows' GEMM takes 36. Output positions past an odd map's edge (the tiles overhang it)
//! have no gradient: they enter as zeros.
//!
//! Both maps are turned channels-last first, so that each tile's transform is a few sums
//! of runs of channels (vector loops, nothing to shuffle) and both GEMM operands are read
//! along their rows (tile-major `[n, C]`), which gemm packs at the speed of a copy.

use gemm::Parallelism;
use rayon::prelude::*;

use super::{M, V, block_rows, kron_g};
use crate::conv::{ConvGeometry, channels_last, matmul, with_buffer};
use crate::isa::{Isa, isa, multiversion};

/// Channels per step of the transforms: one AVX-512 register.
const RUN: usize = 16;

/// `∂L/∂w` `[C_out, C_in·9]` of a convolution that [`super::applies`] to, from its input
/// `x` `[B, C_in, H, W]` and output gradient `dy` `[B, C_out, H, W]`.
///
/// The tile rows are cut into blocks as in the forward pass; each thread sums the products
/// of its share of the blocks into its own `∂U` `[16, C_out, C_in]`, and the threads' sums
/// are added in a fixed order (the same bits on every run at a given thread count).
pub(crate) fn weight_grad(g: &ConvGeometry, x: &[f32], dy: &[f32]) -> Vec<f32> {
    let p = g.input[0] * g.input[1];
    let x = channels_last(x, [g.batch, g.c_in, p]); // [B, H, W, C_in]
    let dy = channels_last(dy, [g.batch, g.c_out, p]); // [B, H, W, C_out]
    let units = g.batch * g.input[0].div_ceil(2); // tile rows
    let rows = block_rows(g);
    let blocks = units.div_ceil(rows);
    let groups = rayon::current_num_threads().clamp(1, blocks);
    let len = 16 * g.c_out * g.c_in;
    let mut sums: Vec<Vec<f32>> = (0..groups)
        .into_par_iter()
        .map(|t| {
            let mut du = vec![0f32; len];
            for blk in t * blocks / groups..(t + 1) * blocks / groups {
                let first = blk * rows;
                accumulate(g, &x, &dy, (first, rows.min(units - first)), &mut du);
            }
            du
        })
        .collect();
    let (du, rest) = sums.split_first_mut().expect("at least one group");
    for other in rest {
        du.par_chunks_mut(4096)
            .zip(other.par_chunks(4096))
            .for_each(|(a, b)| a.iter_mut().zip(b).for_each(|(a, b)| *a += b));
    }
    kernel_gradient(du)
}

/// `∂L/∂w` `[kernels, 9]` from `∂L/∂U` `[16, kernels]`: `∂w = ∂Uᵀ · (G ⊗ G)`, one GEMM.
fn kernel_gradient(du: &[f32]) -> Vec<f32> {
    let kernels = du.len() / 16;
    let coefficients = kron_g();
    let mut dw = vec![0f32; kernels * 9];
    // SAFETY: dw is kernels×9 row-major, du read as kernels×16 (column stride `kernels`,
    // row stride 1) and the coefficients 16×9 row-major.
    unsafe {
        matmul(
            kernels,
            9,
            16,
            &mut dw,
            (1, 9),
            false,
            du,
            (kernels, 1),
            &coefficients,
            (1, 9),
            crate::conv::gemm_parallelism(),
        )
    }
    dw
}

/// One block of tile rows (`count` from `first`) added into `du`: its inputs' `V`
/// `[16, n, C_in]` and its output gradients' `∂M` `[16, n, C_out]` (channels-last maps in),
/// then `du[ξ] += ∂M[ξ]ᵀ · V[ξ]` for each ξ.
fn accumulate(g: &ConvGeometry, x: &[f32], dy: &[f32], rows: (usize, usize), du: &mut [f32]) {
    let (c_in, c_out) = (g.c_in, g.c_out);
    let n = rows.1 * g.input[1].div_ceil(2);
    with_buffer(&V, 16 * n * c_in, |v| {
        with_buffer(&M, 16 * n * c_out, |m| {
            transforms(g, x, dy, rows, v, m);
            for (xi, dst) in du.chunks_mut(c_out * c_in).enumerate() {
                // SAFETY: dst is c_out×c_in row-major; ∂M's ξ-slice n×c_out row-major, read
                // transposed (column stride c_out, row stride 1), and V's n×c_in row-major.
                unsafe {
                    matmul(
                        c_out,
                        c_in,
                        n,
                        dst,
                        (1, c_in),
                        true,
                        &m[xi * n * c_out..],
                        (c_out, 1),
                        &v[xi * n * c_in..],
                        (1, c_in),
                        Parallelism::None,
                    )
                }
            }
        })
    })
}

multiversion! {
    /// A block's `V` and `∂M` ([`accumulate`]'s layouts), at this CPU's vector width.
    fn transforms(
        g: &ConvGeometry,
        x: &[f32],
        dy: &[f32],
        rows: (usize, usize),
        v: &mut [f32],
        m: &mut [f32],
    ) => transforms_body
}

/// [`transforms`]'s body (inlined into each instruction set's copy): tile by tile, each
/// tile's entries for a run of [`RUN`] channels at a time.
#[inline(always)]
fn transforms_body(
    g: &ConvGeometry,
    x: &[f32],
    dy: &[f32],
    (first, count): (usize, usize),
    v: &mut [f32],
    m: &mut [f32],
) {
    let [h, w] = g.input;
    let (th, tw) = (h.div_ceil(2), w.div_ceil(2));
    let n = count * tw;
    let wide = isa() == Isa::Avx512;
    // The channels of pixel (y, x) of image b in a channels-last map of `c` channels; `None`
    // outside the map.
    fn pixel(
        map: &[f32],
        [h, w, c]: [usize; 3],
        b: usize,
        y: Option<usize>,
        x: Option<usize>,
    ) -> Option<&[f32]> {
        let (y, x) = (y.filter(|&y| y < h)?, x.filter(|&x| x < w)?);
        let at = ((b * h + y) * w + x) * c;
        Some(&map[at..at + c])
    }
    for k in 0..count {
        let (b, ty) = ((first + k) / th, (first + k) % th);
        for tx in 0..tw {
            let t = k * tw + tx;
            let mut d: [Option<&[f32]>; 16] = [None; 16];
            for (q, d) in d.iter_mut().enumerate() {
                let (y, xx) = (
                    (2 * ty + q / 4).checked_sub(1),
                    (2 * tx + q % 4).checked_sub(1),
                );
                *d = pixel(x, [h, w, g.c_in], b, y, xx);
            }
            for c0 in (0..g.c_in).step_by(RUN) {
                let (run, at) = ((c0, RUN.min(g.c_in - c0)), |xi| (xi * n + t) * g.c_in + c0);
                #[cfg(target_arch = "x86_64")]
                if wide {
                    // SAFETY: `isa` found AVX-512 on this CPU.
                    unsafe { super::avx512::input_tile(&d, run, v, at) };
                    continue;
                }
                input_tile(&d, run, v, at);
            }
            let mut e: [Option<&[f32]>; 4] = [None; 4];
            for (q, e) in e.iter_mut().enumerate() {
                let (y, xx) = (Some(2 * ty + q / 2), Some(2 * tx + q % 2));
                *e = pixel(dy, [h, w, g.c_out], b, y, xx);
            }
            for c0 in (0..g.c_out).step_by(RUN) {
                let (run, at) = ((c0, RUN.min(g.c_out - c0)), |xi| {
                    (xi * n + t) * g.c_out + c0
                });
                #[cfg(target_arch = "x86_64")]
                if wide {
                    // SAFETY: `isa` found AVX-512 on this CPU.
                    unsafe { super::avx512::output_grad_tile(&e, run, m, at) };
                    continue;
                }
                output_grad_tile(&e, run, m, at);
            }
        }
    }
}

/// A run of [`RUN`] channels of one value (one register under AVX-512).
type Run = [f32; RUN];

/// Channels `c0 .. c0 + len` (`len` ≤ [`RUN`]) of a pixel, zeros past `len` and for `None`
/// (the padding).
#[inline(always)]
fn load(src: Option<&[f32]>, (c0, len): (usize, usize)) -> Run {
    let mut out = [0f32; RUN];
    match src {
        Some(src) if len == RUN => out.copy_from_slice(&src[c0..c0 + RUN]),
        Some(src) => out[..len].copy_from_slice(&src[c0..c0 + len]),
        None => {}
    }
    out
}

/// The first `len` lanes of `run` to the start of `dst`.
#[inline(always)]
fn put(dst: &mut [f32], run: &Run, len: usize) {
    match len == RUN {
        true => dst[..RUN].copy_from_slice(run),
        false => dst[..len].copy_from_slice(&run[..len]),
    }
}

/// `a − b` lane by lane.
#[inline(always)]
fn sub(a: &Run, b: &Run) -> Run {
    let mut out = [0f32; RUN];
    for l in 0..RUN {
        out[l] = a[l] - b[l];
    }
    out
}

/// `a + b` lane by lane.
#[inline(always)]
fn plus(a: &Run, b: &Run) -> Run {
    let mut out = [0f32; RUN];
    for l in 0..RUN {
        out[l] = a[l] + b[l];
    }
    out
}

/// `0 − a` lane by lane (the AVX-512 copy's subtraction: `+0` for `a = 0`, not `−0`).
#[inline(always)]
fn neg(a: &Run) -> Run {
    sub(&[0f32; RUN], a)
}

/// `Bᵀ d B` of one tile for channels `c0 .. c0 + len`, entry ξ to `v[at(ξ)..]`; `d` the
/// tile's 16 pixels in row-major order. `Bᵀ`'s rows: (1, 0, −1, 0), (0, 1, 1, 0),
/// (0, −1, 1, 0), (0, 1, 0, −1).
#[inline(always)]
fn input_tile(
    d: &[Option<&[f32]>; 16],
    run: (usize, usize),
    v: &mut [f32],
    at: impl Fn(usize) -> usize,
) {
    // Bᵀ d, column by column: s[i][j] is row i's column j.
    let mut s = [[[0f32; RUN]; 4]; 4];
    for j in 0..4 {
        let (d0, d1) = (load(d[j], run), load(d[4 + j], run));
        let (d2, d3) = (load(d[8 + j], run), load(d[12 + j], run));
        s[0][j] = sub(&d0, &d2);
        s[1][j] = plus(&d1, &d2);
        s[2][j] = sub(&d2, &d1);
        s[3][j] = sub(&d1, &d3);
    }
    // (Bᵀ d) B, row by row.
    let len = run.1;
    for (i, [a, b, c, d]) in s.iter().enumerate() {
        put(&mut v[at(4 * i)..], &sub(a, c), len);
        put(&mut v[at(4 * i + 1)..], &plus(b, c), len);
        put(&mut v[at(4 * i + 2)..], &sub(c, b), len);
        put(&mut v[at(4 * i + 3)..], &sub(b, d), len);
    }
}

/// `A ∂Y Aᵀ` of one tile for channels `c0 .. c0 + len`, entry ξ to `m[at(ξ)..]`; `e` the
/// tile's output gradients `a b` over `c d`. `A`'s rows: (1, 0), (1, 1), (1, −1), (0, −1).
#[inline(always)]
fn output_grad_tile(
    e: &[Option<&[f32]>; 4],
    run: (usize, usize),
    m: &mut [f32],
    at: impl Fn(usize) -> usize,
) {
    let (a, b) = (load(e[0], run), load(e[1], run));
    let (c, d) = (load(e[2], run), load(e[3], run));
    // A ∂Y: row r is (left, right).
    let rows = [
        (a, b),
        (plus(&a, &c), plus(&b, &d)),
        (sub(&a, &c), sub(&b, &d)),
        (neg(&c), neg(&d)),
    ];
    // (A ∂Y) Aᵀ: entries left, left + right, left − right, −right.
    let len = run.1;
    for (r, (left, right)) in rows.iter().enumerate() {
        put(&mut m[at(4 * r)..], left, len);
        put(&mut m[at(4 * r + 1)..], &plus(left, right), len);
        put(&mut m[at(4 * r + 2)..], &sub(left, right), len);
        put(&mut m[at(4 * r + 3)..], &neg(right), len);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::conv::tests::{definition, relative, same_3x3, values};

    #[test]
    fn the_winograd_weight_gradient_matches_the_definition_on_odd_and_even_maps() {
        // Odd heights and widths (tiles past the edge), channel counts off the register's
        // 16 (a masked tail), one block and several (threads summing unequal shares).
        for (batch, c_in, c_out, h, w) in [
            (1, 16, 24, 13, 14),
            (2, 24, 16, 16, 15),
            (3, 17, 16, 12, 12),
            (3, 16, 33, 40, 38),
        ] {
            let g = same_3x3(batch, c_in, c_out, [h, w]);
            assert!(super::super::applies(&g), "{g:?}");
            let x = values(batch * c_in * h * w, 21);
            let dy = values(batch * c_out * h * w, 22);
            let w = values(c_out * c_in * 9, 23); // the definition's y and dx read it
            let [_, _, want] = definition(&g, &x, &w, &dy);
            let got = weight_grad(&g, &x, &dy);
            let err = relative(&got, &want);
            assert!(err <= 1e-5, "{g:?}: off by {err:e}");
        }
    }

    /// The AVX-512 tile transforms give the portable ones' bits, on full and partial runs of
    /// channels, with pixels in the padding and signed zeros among the values.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_avx512_tile_transforms_give_the_portable_bits() {
        if crate::isa::detected() < Isa::Avx512 {
            println!("no AVX-512 on this CPU: nothing to compare");
            return;
        }
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let channels = 21;
        let mut pixels: Vec<Vec<f32>> = (0..16).map(|q| values(channels, q as u64)).collect();
        for (q, p) in pixels.iter_mut().enumerate() {
            p[q % channels] = if q % 2 == 0 { -0.0 } else { 0.0 };
        }
        for missing in [0usize, 0b1000_0000_0000_0001, 0b0110_0110_0000_1111] {
            let d: [Option<&[f32]>; 16] =
                std::array::from_fn(|q| (missing >> q & 1 == 0).then(|| &pixels[q][..]));
            let e = [d[5], d[6], d[9], d[10]];
            for run in [(0, 16), (16, 5)] {
                let at = |xi: usize| xi * 17 + 1;
                let (mut want, mut got) = (vec![f32::NAN; 16 * 17], vec![f32::NAN; 16 * 17]);
                input_tile(&d, run, &mut want, at);
                // SAFETY: checked above that this CPU has AVX-512.
                unsafe { crate::winograd::avx512::input_tile(&d, run, &mut got, at) };
                assert_eq!(
                    bits(&got),
                    bits(&want),
                    "input, padding {missing:b}, run {run:?}"
                );
                output_grad_tile(&e, run, &mut want, at);
                // SAFETY: as above.
                unsafe { crate::winograd::avx512::output_grad_tile(&e, run, &mut got, at) };
                assert_eq!(
                    bits(&got),
                    bits(&want),
                    "output, padding {missing:b}, run {run:?}"
                );
            }
        }
    }
}
