//! A direct forward kernel for stride-2 convolutions of maps with few channels: the stem
//! (7×7, 3 → 64), whose im2col rows are 49 taps per input channel — 147 rows per output
//! pixel, built and read back for every image.
//!
//! Per output row, each input row the kernel reads is split once into its even and odd
//! padded columns; tap `(c, ki, kj)` of 16 adjacent output pixels is then one contiguous
//! load from one of them. Accumulators hold [`CO`] output channels × [`GROUP`] runs of 16
//! pixels; every tap is one load per run and one broadcast weight per channel (fused
//! multiply-adds in tap order `(c, ki, kj)`, each output starting from its bias and
//! residual), and the finished runs are stored straight into the NCHW output rows.

use rayon::prelude::*;

use crate::conv::{ConvGeometry, Epilogue, SharedOutput};
use crate::isa::{Isa, isa, multiversion};

/// Output channels per block of accumulators.
const CO: usize = 8;

/// Output pixels per run: one AVX-512 register.
const LANES: usize = 16;

/// Runs of output pixels per step (`CO · GROUP` accumulators).
const GROUP: usize = 3;

/// Whether [`forward`] computes `g`: stride 2, at most 4 input channels, output channels a
/// multiple of [`CO`].
pub(crate) fn applies(g: &ConvGeometry) -> bool {
    g.stride == [2, 2] && g.c_in <= 4 && g.c_out.is_multiple_of(CO) && g.output().is_some()
}

/// `act(conv(x, w) + bias + residual)` for a geometry that [`applies`]: `x`
/// `[B, C_in, H, W]`, `w` `[C_out, C_in·kh·kw]`, the result `[B, C_out, OH, OW]`. Output rows
/// over the threads.
pub(crate) fn forward(g: &ConvGeometry, x: &[f32], w: &[f32], epilogue: Epilogue<'_>) -> Vec<f32> {
    let [oh, ow] = out(g);
    let taps = g.c_in * g.kernel[0] * g.kernel[1];
    let offsets: Vec<usize> = (0..taps).map(|t| tap_offset(g, t)).collect();
    // [C_out / CO, taps, CO]: one block's weights for a tap side by side.
    let mut packed = vec![0f32; g.c_out * taps];
    for (co, kernel) in w.chunks_exact(taps).enumerate() {
        for (t, v) in kernel.iter().enumerate() {
            packed[((co / CO) * taps + t) * CO + co % CO] = *v;
        }
    }
    let mut out = vec![0f32; g.batch * g.c_out * oh * ow];
    let shared = SharedOutput(out.as_mut_ptr());
    let image = g.c_in * g.input[0] * g.input[1];
    (0..g.batch * oh).into_par_iter().for_each(|r| {
        let (b, oy) = (r / oh, r % oh);
        let halves = split_rows(g, &x[b * image..(b + 1) * image], oy);
        for block in 0..g.c_out / CO {
            let wb = &packed[block * taps * CO..(block + 1) * taps * CO];
            let split = Split {
                halves: &halves,
                offsets: &offsets,
                weights: wb,
            };
            // SAFETY: row oy of planes (b, block·CO ..) is written by this task only.
            unsafe { output_block(g, split, epilogue, (b, oy, block), &shared) };
        }
    });
    out
}

/// The output size of a geometry that [`applies`].
fn out(g: &ConvGeometry) -> [usize; 2] {
    g.output().expect("checked by applies")
}

/// Floats per split row: every run of [`LANES`] from any tap's offset stays inside.
fn half_len(g: &ConvGeometry) -> usize {
    out(g)[1].next_multiple_of(LANES) + g.kernel[1]
}

/// For output row `oy` of one image, each input row `(c, ki)` that it reads split into its
/// even and odd padded columns (`[c, ki, parity, half_len]`; zeros in the padding and past
/// the row): padded column `q` is the row's column `q − pad_left`.
fn split_rows(g: &ConvGeometry, x: &[f32], oy: usize) -> Vec<f32> {
    let ([h, w], [kh, _]) = (g.input, g.kernel);
    let (pt, pl) = (g.padding[0], g.padding[1]);
    let hl = half_len(g);
    let mut halves = vec![0f32; g.c_in * kh * 2 * hl];
    for (r, pair) in halves.chunks_exact_mut(2 * hl).enumerate() {
        let (c, ki) = (r / kh, r % kh);
        let Some(iy) = (2 * oy + ki).checked_sub(pt).filter(|&y| y < h) else {
            continue;
        };
        let row = &x[(c * h + iy) * w..(c * h + iy + 1) * w];
        let (even, odd) = pair.split_at_mut(hl);
        for (ix, v) in row.iter().enumerate() {
            let q = ix + pl;
            if q / 2 < hl {
                match q % 2 {
                    0 => even[q / 2] = *v,
                    _ => odd[q / 2] = *v,
                }
            }
        }
    }
    halves
}

/// Where tap `t = (c, ki, kj)` of output pixel 0 reads in the split rows: padded column
/// `2·ox + kj` is `kj`'s parity's half at `ox + kj / 2`.
fn tap_offset(g: &ConvGeometry, t: usize) -> usize {
    let [kh, kw] = g.kernel;
    let (c, ki, kj) = (t / (kh * kw), (t / kw) % kh, t % kw);
    (((c * kh + ki) * 2) + kj % 2) * half_len(g) + kj / 2
}

/// One output row's inputs: the split rows, each tap's offset in them, and one block's
/// weights `[taps, CO]`.
#[derive(Clone, Copy)]
struct Split<'a> {
    halves: &'a [f32],
    offsets: &'a [usize],
    weights: &'a [f32],
}

/// Output row `oy` of image `b` for channels `block·CO ..`: runs of pixels in groups of
/// [`GROUP`], at this CPU's width.
///
/// # Safety
/// Row `oy` of those planes of `out` is written by this call only.
unsafe fn output_block(
    g: &ConvGeometry,
    split: Split<'_>,
    epilogue: Epilogue<'_>,
    (b, oy, block): (usize, usize, usize),
    out: &SharedOutput,
) {
    let [oh, ow] = self::out(g);
    let at = |i: usize| ((b * g.c_out + block * CO + i) * oh + oy) * ow;
    // SAFETY: the rows `at(i) .. at(i) + ow` are this call's (the caller's promise).
    let mut rows: [&mut [f32]; CO] = std::array::from_fn(|i| unsafe { out.slice(at(i), ow) });
    let bias: [f32; CO] = std::array::from_fn(|i| epilogue.bias.map_or(0.0, |b| b[block * CO + i]));
    let residual: Option<[&[f32]; CO]> = epilogue
        .residual
        .map(|r| std::array::from_fn(|i| &r[at(i)..at(i) + ow]));
    let floor = epilogue.floor();
    for first in (0..ow).step_by(GROUP * LANES) {
        let pixels = first..(first + GROUP * LANES).min(ow);
        let start = Start {
            bias,
            residual,
            pixels,
        };
        #[cfg(target_arch = "x86_64")]
        if isa() == Isa::Avx512 {
            // SAFETY: `isa` found AVX-512 on this CPU.
            unsafe { avx512::group(split, &start, floor, &mut rows) };
            continue;
        }
        group(split, &start, floor, &mut rows);
    }
}

/// Where a group's outputs start: each channel's bias plus, where there is one, its
/// residual at the group's pixels.
struct Start<'a> {
    bias: [f32; CO],
    residual: Option<[&'a [f32]; CO]>,
    pixels: std::ops::Range<usize>,
}

multiversion! {
    /// The pixels `start.pixels` of [`CO`] output rows: each output starts from its bias
    /// (plus residual), gets one fused multiply-add per tap in tap order, then its floor;
    /// 8 pixels a step at this CPU's width. The AVX-512 copy's values to the bit (a fused
    /// multiply-add rounds once either way; without FMA in the CPU, `mul_add` is libm's).
    fn group(split: Split<'_>, start: &Start<'_>, floor: f32, rows: &mut [&mut [f32]; CO]) => group_body
}

/// Pixels per step of the portable [`group`].
const STEP: usize = 8;

/// [`group`]'s body (inlined into each instruction set's copy).
#[inline(always)]
fn group_body(split: Split<'_>, start: &Start<'_>, floor: f32, rows: &mut [&mut [f32]; CO]) {
    for ox in start.pixels.clone().step_by(STEP) {
        let len = STEP.min(start.pixels.end - ox);
        let mut acc = [[0f32; STEP]; CO];
        for (i, acc) in acc.iter_mut().enumerate() {
            for (l, a) in acc.iter_mut().enumerate().take(len) {
                *a = start
                    .residual
                    .map_or(start.bias[i], |r| start.bias[i] + r[i][ox + l]);
            }
        }
        for (t, offset) in split.offsets.iter().enumerate() {
            let x: &[f32; STEP] = split.halves[offset + ox..offset + ox + STEP]
                .try_into()
                .expect("a whole step inside the split row");
            for (acc, w) in acc.iter_mut().zip(&split.weights[t * CO..(t + 1) * CO]) {
                for (a, x) in acc.iter_mut().zip(x) {
                    *a = x.mul_add(*w, *a);
                }
            }
        }
        for (row, acc) in rows.iter_mut().zip(&acc) {
            for (d, a) in row[ox..ox + len].iter_mut().zip(acc) {
                *d = a.max(floor);
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    //! [`super::group`] with `CO · GROUP` accumulators in AVX-512 registers.

    use std::arch::x86_64::{
        __m512, _mm512_add_ps, _mm512_fmadd_ps, _mm512_loadu_ps, _mm512_mask_storeu_ps,
        _mm512_maskz_loadu_ps, _mm512_max_ps, _mm512_set1_ps, _mm512_setzero_ps,
    };

    use super::{CO, LANES, Split, Start};
    use crate::isa::lanes;

    /// [`super::group`]'s arguments and values.
    #[target_feature(enable = "avx512f")]
    pub(super) fn group(
        split: Split<'_>,
        start: &Start<'_>,
        floor: f32,
        rows: &mut [&mut [f32]; CO],
    ) {
        match start.pixels.len().div_ceil(LANES) {
            3 => runs::<3>(split, start, floor, rows),
            2 => runs::<2>(split, start, floor, rows),
            _ => runs::<1>(split, start, floor, rows),
        }
    }

    /// [`group`] for `N` runs of pixels (a constant, so that the `CO · N` accumulators stay
    /// in registers).
    #[target_feature(enable = "avx512f")]
    fn runs<const N: usize>(
        split: Split<'_>,
        start: &Start<'_>,
        floor: f32,
        rows: &mut [&mut [f32]; CO],
    ) {
        let (ox0, n) = (start.pixels.start, start.pixels.len());
        let mut masks = [u16::MAX; N];
        masks[N - 1] = lanes(0, n - (N - 1) * LANES);
        let width = |j: usize| masks[j].count_ones() as usize;
        let mut acc = [[_mm512_setzero_ps(); N]; CO];
        for (i, acc) in acc.iter_mut().enumerate() {
            for (j, a) in acc.iter_mut().enumerate() {
                *a = _mm512_set1_ps(start.bias[i]);
                if let Some(r) = start.residual {
                    let r = &r[i][ox0 + j * LANES..ox0 + j * LANES + width(j)];
                    // SAFETY: the mask's lanes are `r`'s elements.
                    let r = unsafe { _mm512_maskz_loadu_ps(masks[j], r.as_ptr()) };
                    *a = _mm512_add_ps(*a, r);
                }
            }
        }
        assert!(split.weights.len() >= split.offsets.len() * CO);
        for (t, &offset) in split.offsets.iter().enumerate() {
            let src = &split.halves[offset + ox0..offset + ox0 + N * LANES];
            let mut xs = [_mm512_setzero_ps(); N];
            for (j, x) in xs.iter_mut().enumerate() {
                // SAFETY: `src` holds N whole runs.
                *x = unsafe { _mm512_loadu_ps(src.as_ptr().add(j * LANES)) };
            }
            // SAFETY: asserted above: the weights hold CO values for every tap.
            let w = unsafe { split.weights.as_ptr().add(t * CO) };
            for (i, acc) in acc.iter_mut().enumerate() {
                // SAFETY: as above.
                let wv = _mm512_set1_ps(unsafe { *w.add(i) });
                for (a, x) in acc.iter_mut().zip(xs) {
                    *a = _mm512_fmadd_ps(x, wv, *a);
                }
            }
        }
        let floor = _mm512_set1_ps(floor);
        for (row, acc) in rows.iter_mut().zip(acc) {
            for (j, a) in acc.into_iter().enumerate() {
                let from = ox0 + j * LANES;
                let dst = &mut row[from..from + width(j)];
                let value: __m512 = _mm512_max_ps(a, floor);
                // SAFETY: the mask's lanes are `dst`'s elements.
                unsafe { _mm512_mask_storeu_ps(dst.as_mut_ptr(), masks[j], value) };
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::conv::tests::assert_every_epilogue;

    #[test]
    fn the_direct_kernel_matches_the_definition_on_odd_and_even_maps_with_every_epilogue() {
        // (batch, c_in, c_out, kernel, padding, input): the stem, other kernels and paddings,
        // output rows of one partial run, of several groups and of a tail.
        for (batch, c_in, c_out, k, pad, input) in [
            (1, 3, 16, 7, 3, [23, 20]),
            (2, 3, 8, 7, 3, [20, 131]),
            (1, 1, 24, 3, 1, [9, 100]),
            (3, 4, 8, 5, 2, [16, 33]),
        ] {
            let g = ConvGeometry {
                batch,
                c_in,
                c_out,
                input,
                kernel: [k, k],
                stride: [2, 2],
                padding: [pad; 4],
            };
            assert!(applies(&g), "{g:?}");
            assert_every_epilogue(&g, 31, 1e-5, crate::conv::forward);
        }
    }

    #[test]
    fn only_stride_two_convolutions_of_few_channels_in_blocks_of_eight_out_apply() {
        let stem = ConvGeometry {
            batch: 8,
            c_in: 3,
            c_out: 64,
            input: [224, 224],
            kernel: [7, 7],
            stride: [2, 2],
            padding: [3; 4],
        };
        assert!(applies(&stem));
        assert!(!applies(&ConvGeometry {
            stride: [1, 1],
            ..stem
        }));
        assert!(!applies(&ConvGeometry { c_in: 5, ..stem }));
        assert!(!applies(&ConvGeometry { c_out: 60, ..stem }));
    }
}
