//! Winograd's input transform `Bᵀ d B` with AVX-512 registers: 16 tiles of a tile row per
//! step, whatever the map's width. The portable [`super::input_row`] runs its loops along
//! a row of `tw` tiles, which on the 14² and 28² maps of a b1 frame (7 and 14 tiles) leaves
//! most lanes and every loop's tail scalar; here every row of the tile is loaded once
//! (masked: the zero padding comes from the mask), split into even and odd columns by one
//! permute each, and each of the 16 entries is one subtraction or addition and one masked
//! store. The operations and their order are the portable ones, so the values are the
//! same to the bit.

use crate::isa::lanes;
use std::arch::x86_64::{
    __m512, __m512i, _mm512_add_ps, _mm512_mask_storeu_ps, _mm512_maskz_loadu_ps,
    _mm512_permutex2var_ps, _mm512_set1_ps, _mm512_setr_epi32, _mm512_setzero_ps, _mm512_sub_ps,
};

/// Tiles per step: the lanes of one register.
const LANES: usize = 16;

/// Padded columns `q .. q + 16` of one input row (padded column `p` is the row's column
/// `p − 1`; outside the row, and for a row outside the map (`None`), zeros).
#[target_feature(enable = "avx512f")]
#[inline]
fn padded(row: Option<&[f32]>, q: usize) -> __m512 {
    let Some(row) = row else {
        return _mm512_setzero_ps();
    };
    let first = 1usize.saturating_sub(q); // the first lane on the row's column 0 or later
    let end = (row.len() + 1).saturating_sub(q).min(LANES); // lanes before column w
    if first >= end {
        return _mm512_setzero_ps();
    }
    // Lane l reads column q + l − 1; only lanes `first..end` are read, and they lie inside
    // the row (the pointer itself may start one column before it: never dereferenced there).
    let start = row.as_ptr().wrapping_add(q).wrapping_sub(1);
    // SAFETY: the masked-off lanes are not read (no fault); the others are in `row`.
    unsafe { _mm512_maskz_loadu_ps(lanes(first, end), start) }
}

/// One row's padded columns `2·t0 ..` split: the 16 even ones, the 16 odd ones, and the
/// two after them (lanes 0 and 1 of the third).
#[target_feature(enable = "avx512f")]
#[inline]
fn split(row: Option<&[f32]>, t0: usize, [even, odd]: [__m512i; 2]) -> [__m512; 3] {
    let (lo, hi) = (padded(row, 2 * t0), padded(row, 2 * t0 + 16));
    [
        _mm512_permutex2var_ps(lo, even, hi),
        _mm512_permutex2var_ps(lo, odd, hi),
        padded(row, 2 * t0 + 32),
    ]
}

/// Permute indices: even columns of two registers, odd columns, and the one-lane shift of
/// a register continued by lane 0 (even) or lane 1 (odd) of a second one.
#[target_feature(enable = "avx512f")]
#[inline]
fn indices() -> [__m512i; 4] {
    [
        _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30),
        _mm512_setr_epi32(1, 3, 5, 7, 9, 11, 13, 15, 17, 19, 21, 23, 25, 27, 29, 31),
        _mm512_setr_epi32(1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16),
        _mm512_setr_epi32(1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 17),
    ]
}

/// `Bᵀ d B` of every tile of tile row `ty` of `plane` (`[h, w]`), entry ξ of tile `tx`
/// written to `v[dst(ξ) + tx]`: [`super::input_row`]'s arguments (without its scratch)
/// and values.
///
/// A row outside the map is zeros, as there, except as the addend of `s1 = d1 + d2`, where
/// the portable code leaves `d1` itself: `d1 + (−0)` is `d1` to the bit (`d1 + 0` is not
/// for `d1 = −0`).
#[target_feature(enable = "avx512f")]
pub(super) fn input_row(
    plane: &[f32],
    [h, w]: [usize; 2],
    ty: usize,
    v: &mut [f32],
    dst: impl Fn(usize) -> usize,
) {
    let tw = w.div_ceil(2);
    let row = |i: usize| -> Option<&[f32]> {
        let y = (2 * ty + i).checked_sub(1)?;
        (y < h).then(|| &plane[y * w..(y + 1) * w])
    };
    let rows = [row(0), row(1), row(2), row(3)];
    let [even, odd, next_even, next_odd] = indices();
    let addend = match rows[2] {
        Some(_) => None,
        None => Some(_mm512_set1_ps(-0.0)),
    };
    for t0 in (0..tw).step_by(LANES) {
        let count = (tw - t0).min(LANES);
        // Split before the column combination (a permutation commutes with it).
        let d0 = split(rows[0], t0, [even, odd]);
        let d1 = split(rows[1], t0, [even, odd]);
        let d2 = split(rows[2], t0, [even, odd]);
        let d3 = split(rows[3], t0, [even, odd]);
        let mut s = [[_mm512_setzero_ps(); 3]; 4];
        for p in 0..3 {
            // Bᵀ d: s0 = d0 − d2, s1 = d1 + d2, s2 = d2 − d1, s3 = d1 − d3.
            s[0][p] = _mm512_sub_ps(d0[p], d2[p]);
            s[1][p] = _mm512_add_ps(d1[p], addend.unwrap_or(d2[p]));
            s[2][p] = _mm512_sub_ps(d2[p], d1[p]);
            s[3][p] = _mm512_sub_ps(d1[p], d3[p]);
        }
        let mask = lanes(0, count);
        for (i, [e, o, rest]) in s.into_iter().enumerate() {
            // Tile tx's padded columns 2tx .. 2tx+3 are (a, b, c, d) = (e, o, e', o').
            let c = _mm512_permutex2var_ps(e, next_even, rest);
            let d = _mm512_permutex2var_ps(o, next_odd, rest);
            let entries = [
                _mm512_sub_ps(e, c),
                _mm512_add_ps(o, c),
                _mm512_sub_ps(c, o),
                _mm512_sub_ps(o, d),
            ];
            for (j, value) in entries.into_iter().enumerate() {
                let at = dst(4 * i + j) + t0;
                let out = &mut v[at..at + count];
                // SAFETY: the mask's `count` lanes are `out`'s elements.
                unsafe { _mm512_mask_storeu_ps(out.as_mut_ptr(), mask, value) };
            }
        }
    }
}

/// `out[2i] = a[i]`, `out[2i + 1] = b[i]` for every `i` of `a` (`b` as long, `out` twice
/// as long): a row of output tiles' left and right columns, 16 tiles a step.
#[target_feature(enable = "avx512f")]
pub(super) fn interleave(a: &[f32], b: &[f32], out: &mut [f32]) {
    assert!(b.len() == a.len() && out.len() == 2 * a.len());
    let low = _mm512_setr_epi32(0, 16, 1, 17, 2, 18, 3, 19, 4, 20, 5, 21, 6, 22, 7, 23);
    let high = _mm512_setr_epi32(8, 24, 9, 25, 10, 26, 11, 27, 12, 28, 13, 29, 14, 30, 15, 31);
    for t0 in (0..a.len()).step_by(LANES) {
        let count = (a.len() - t0).min(LANES);
        let mask = lanes(0, count);
        // SAFETY: the mask's lanes are `a[t0..t0 + count]` and `b[..]`'s.
        let (x, y) = unsafe {
            (
                _mm512_maskz_loadu_ps(mask, a[t0..].as_ptr()),
                _mm512_maskz_loadu_ps(mask, b[t0..].as_ptr()),
            )
        };
        let pairs = [
            _mm512_permutex2var_ps(x, low, y),
            _mm512_permutex2var_ps(x, high, y),
        ];
        for (half, value) in pairs.into_iter().enumerate() {
            let from = 2 * t0 + LANES * half;
            let n = (2 * count).saturating_sub(LANES * half).min(LANES);
            if n == 0 {
                break;
            }
            let dst = &mut out[from..from + n];
            // SAFETY: the mask's `n` lanes are `dst`'s elements.
            unsafe { _mm512_mask_storeu_ps(dst.as_mut_ptr(), lanes(0, n), value) };
        }
    }
}

/// Lanes `c0 ..` of `src` under `mask` (zeros where `src` is `None`, the padding).
#[target_feature(enable = "avx512f")]
#[inline]
fn run(src: Option<&[f32]>, c0: usize, mask: u16) -> __m512 {
    match src {
        Some(src) => {
            let src = &src[c0..c0 + mask.count_ones() as usize];
            // SAFETY: the mask's lanes are `src`'s elements.
            unsafe { _mm512_maskz_loadu_ps(mask, src.as_ptr()) }
        }
        None => _mm512_setzero_ps(),
    }
}

/// `value`'s lanes under `mask` to `dst[at..]`.
#[target_feature(enable = "avx512f")]
#[inline]
fn put(dst: &mut [f32], at: usize, mask: u16, value: __m512) {
    let dst = &mut dst[at..at + mask.count_ones() as usize];
    // SAFETY: the mask's lanes are `dst`'s elements.
    unsafe { _mm512_mask_storeu_ps(dst.as_mut_ptr(), mask, value) }
}

/// [`super::gradient`]'s input transform of one tile for channels `c0 .. c0 + len` (one
/// register): the portable `input_tile`'s arguments, operations and bits.
#[target_feature(enable = "avx512f")]
#[inline]
pub(super) fn input_tile(
    d: &[Option<&[f32]>; 16],
    (c0, len): (usize, usize),
    v: &mut [f32],
    at: impl Fn(usize) -> usize,
) {
    let mask = lanes(0, len);
    let mut s = [[_mm512_setzero_ps(); 4]; 4];
    for j in 0..4 {
        let (d0, d1) = (run(d[j], c0, mask), run(d[4 + j], c0, mask));
        let (d2, d3) = (run(d[8 + j], c0, mask), run(d[12 + j], c0, mask));
        s[0][j] = _mm512_sub_ps(d0, d2);
        s[1][j] = _mm512_add_ps(d1, d2);
        s[2][j] = _mm512_sub_ps(d2, d1);
        s[3][j] = _mm512_sub_ps(d1, d3);
    }
    for (i, [a, b, c, d]) in s.into_iter().enumerate() {
        put(v, at(4 * i), mask, _mm512_sub_ps(a, c));
        put(v, at(4 * i + 1), mask, _mm512_add_ps(b, c));
        put(v, at(4 * i + 2), mask, _mm512_sub_ps(c, b));
        put(v, at(4 * i + 3), mask, _mm512_sub_ps(b, d));
    }
}

/// [`super::gradient`]'s output-gradient transform of one tile for channels
/// `c0 .. c0 + len` (one register): the portable `output_grad_tile`'s arguments,
/// operations and bits.
#[target_feature(enable = "avx512f")]
#[inline]
pub(super) fn output_grad_tile(
    e: &[Option<&[f32]>; 4],
    (c0, len): (usize, usize),
    m: &mut [f32],
    at: impl Fn(usize) -> usize,
) {
    let mask = lanes(0, len);
    let (a, b) = (run(e[0], c0, mask), run(e[1], c0, mask));
    let (c, d) = (run(e[2], c0, mask), run(e[3], c0, mask));
    let zero = _mm512_setzero_ps();
    let rows = [
        (a, b),
        (_mm512_add_ps(a, c), _mm512_add_ps(b, d)),
        (_mm512_sub_ps(a, c), _mm512_sub_ps(b, d)),
        (_mm512_sub_ps(zero, c), _mm512_sub_ps(zero, d)),
    ];
    for (r, (left, right)) in rows.into_iter().enumerate() {
        put(m, at(4 * r), mask, left);
        put(m, at(4 * r + 1), mask, _mm512_add_ps(left, right));
        put(m, at(4 * r + 2), mask, _mm512_sub_ps(left, right));
        put(m, at(4 * r + 3), mask, _mm512_sub_ps(zero, right));
    }
}
