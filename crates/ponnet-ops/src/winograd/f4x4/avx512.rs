//! F(4×4, 3×3)'s transforms on 16 tiles at a time in AVX-512 registers: a tile row's six
//! columns are four streams of every fourth float (two `vpermt2ps` levels) and two of them
//! again one tile on. The arithmetic is the portable `bt` and `at` step for step (products
//! by powers of two are exact, so `a·2ᵏ + b` fused or not rounds once): the same bits.

use std::arch::x86_64::*;

/// An index vector for `vpermt2ps` (0–15 the first operand, 16–31 the second).
#[inline(always)]
unsafe fn indices(v: [i32; 16]) -> __m512i {
    // SAFETY: 16 i32s are one unaligned 512-bit load.
    unsafe { _mm512_loadu_si512(v.as_ptr().cast()) }
}

/// `s[m][t] = p[4t + m]` for `t < 16`, `m < 4`, from the 64 floats at `p`.
#[target_feature(enable = "avx512f")]
unsafe fn deinterleave(p: *const f32) -> [__m512; 4] {
    // SAFETY: the caller's 64 floats at p.
    unsafe {
        let [a, b, c, d] = std::array::from_fn(|i| _mm512_loadu_ps(p.add(16 * i)));
        let pairs = indices([0, 1, 4, 5, 8, 9, 12, 13, 16, 17, 20, 21, 24, 25, 28, 29]);
        let others = indices([2, 3, 6, 7, 10, 11, 14, 15, 18, 19, 22, 23, 26, 27, 30, 31]);
        let (p01, p23) = (
            _mm512_permutex2var_ps(a, pairs, b),
            _mm512_permutex2var_ps(a, others, b),
        );
        let (q01, q23) = (
            _mm512_permutex2var_ps(c, pairs, d),
            _mm512_permutex2var_ps(c, others, d),
        );
        let even = indices([0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30]);
        let odd = indices([1, 3, 5, 7, 9, 11, 13, 15, 17, 19, 21, 23, 25, 27, 29, 31]);
        [
            _mm512_permutex2var_ps(p01, even, q01),
            _mm512_permutex2var_ps(p01, odd, q01),
            _mm512_permutex2var_ps(p23, even, q23),
            _mm512_permutex2var_ps(p23, odd, q23),
        ]
    }
}

/// The inverse of [`deinterleave`]: 64 floats `o[4t + m] = s[m][t]` in four registers.
#[target_feature(enable = "avx512f")]
unsafe fn interleave(s: [__m512; 4]) -> [__m512; 4] {
    // SAFETY: register operations only.
    unsafe {
        let low = indices([0, 16, 1, 17, 2, 18, 3, 19, 4, 20, 5, 21, 6, 22, 7, 23]);
        let high = indices([8, 24, 9, 25, 10, 26, 11, 27, 12, 28, 13, 29, 14, 30, 15, 31]);
        let (p0, p1) = (
            _mm512_permutex2var_ps(s[0], low, s[1]),
            _mm512_permutex2var_ps(s[0], high, s[1]),
        );
        let (q0, q1) = (
            _mm512_permutex2var_ps(s[2], low, s[3]),
            _mm512_permutex2var_ps(s[2], high, s[3]),
        );
        let first = indices([0, 1, 16, 17, 2, 3, 18, 19, 4, 5, 20, 21, 6, 7, 22, 23]);
        let second = indices([8, 9, 24, 25, 10, 11, 26, 27, 12, 13, 28, 29, 14, 15, 30, 31]);
        [
            _mm512_permutex2var_ps(p0, first, q0),
            _mm512_permutex2var_ps(p0, second, q0),
            _mm512_permutex2var_ps(p1, first, q1),
            _mm512_permutex2var_ps(p1, second, q1),
        ]
    }
}

/// The portable `bt`, lane by lane.
#[target_feature(enable = "avx512f")]
fn bt(s: [__m512; 6]) -> [__m512; 6] {
    let (two, four) = (_mm512_set1_ps(2.0), _mm512_set1_ps(4.0));
    let (d02, d13) = (_mm512_sub_ps(s[0], s[2]), _mm512_sub_ps(s[1], s[3]));
    let (e42, e53) = (_mm512_sub_ps(s[4], s[2]), _mm512_sub_ps(s[5], s[3]));
    let (p34, p12) = (_mm512_add_ps(s[3], s[4]), _mm512_add_ps(s[1], s[2]));
    let (m43, m12) = (_mm512_sub_ps(s[4], s[3]), _mm512_sub_ps(s[1], s[2]));
    let d31 = _mm512_sub_ps(s[3], s[1]);
    [
        _mm512_fmadd_ps(four, d02, e42),
        _mm512_fnmadd_ps(four, p12, p34),
        _mm512_fmadd_ps(four, m12, m43),
        _mm512_fmadd_ps(two, d31, e42),
        _mm512_fnmadd_ps(two, d31, e42),
        _mm512_fmadd_ps(four, d13, e53),
    ]
}

/// The portable `at`, lane by lane.
#[target_feature(enable = "avx512f")]
fn at(m: [__m512; 6]) -> [__m512; 4] {
    let (a, b) = (_mm512_add_ps(m[1], m[2]), _mm512_sub_ps(m[1], m[2]));
    let (c, d) = (_mm512_add_ps(m[3], m[4]), _mm512_sub_ps(m[3], m[4]));
    [
        _mm512_add_ps(_mm512_add_ps(m[0], a), c),
        _mm512_fmadd_ps(_mm512_set1_ps(2.0), d, b),
        _mm512_fmadd_ps(_mm512_set1_ps(4.0), c, a),
        _mm512_add_ps(_mm512_fmadd_ps(_mm512_set1_ps(8.0), d, b), m[5]),
    ]
}

/// The first `count` (≤ 16) lanes.
fn lanes(count: usize) -> __mmask16 {
    ((1u32 << count) - 1) as __mmask16
}

/// The portable `input_tiles` on 16 tiles a step.
///
/// # Safety
/// AVX-512F; `rows` holds six rows of `pw ≥ 4 · ⌈tw/16⌉ · 16 + 8` floats, and `v` reaches
/// `ξ · stride + offset + tx` for every entry ξ < 36 and tile `tx < tw`.
#[target_feature(enable = "avx512f")]
pub(super) unsafe fn input_tiles(
    rows: &[f32],
    pw: usize,
    live: [bool; 6],
    tw: usize,
    v: &mut [f32],
    (offset, stride): (usize, usize),
) {
    debug_assert!(rows.len() >= 6 * pw && pw >= 4 * tw.div_ceil(16) * 16 + 8);
    let v = v.as_mut_ptr();
    for tx in (0..tw).step_by(16) {
        let mask = lanes((tw - tx).min(16));
        let mut cols = [[_mm512_setzero_ps(); 6]; 6];
        for (q, col) in cols.iter_mut().enumerate() {
            if live[q] {
                // SAFETY: 4·tx + 4 + 64 floats lie inside row q (pw's bound).
                let [s0, s1, s2, s3] = unsafe { deinterleave(rows.as_ptr().add(q * pw + 4 * tx)) };
                let [s4, s5, ..] = unsafe { deinterleave(rows.as_ptr().add(q * pw + 4 * tx + 4)) };
                *col = bt([s0, s1, s2, s3, s4, s5]);
            }
        }
        let columns: [[__m512; 6]; 6] =
            std::array::from_fn(|j| bt(std::array::from_fn(|q| cols[q][j])));
        for (j, t) in columns.into_iter().enumerate() {
            for (i, value) in t.into_iter().enumerate() {
                // SAFETY: the masked lanes are tiles tx.. < tw, inside v (the caller's bound).
                unsafe {
                    _mm512_mask_storeu_ps(v.add((i * 6 + j) * stride + offset + tx), mask, value)
                };
            }
        }
    }
}

/// The portable `output_tiles` on 16 tiles a step.
///
/// # Safety
/// AVX-512F; `m` reaches `ξ · stride + offset + tx` for every ξ < 36 and `tx < tw`, and
/// `rows` holds four rows of `pw ≥ 4 · ⌈tw/16⌉ · 16` floats.
#[target_feature(enable = "avx512f")]
pub(super) unsafe fn output_tiles(
    m: &[f32],
    (offset, stride): (usize, usize),
    tw: usize,
    rows: &mut [f32],
    pw: usize,
) {
    debug_assert!(rows.len() >= 4 * pw && pw >= 4 * tw.div_ceil(16) * 16);
    let (m, out) = (m.as_ptr(), rows.as_mut_ptr());
    for tx in (0..tw).step_by(16) {
        let mask = lanes((tw - tx).min(16));
        // SAFETY: the masked lanes are tiles tx.. < tw of each entry (the caller's bound).
        let entry = |i: usize, j: usize| unsafe {
            _mm512_maskz_loadu_ps(mask, m.add((i * 6 + j) * stride + offset + tx))
        };
        let columns: [[__m512; 4]; 6] =
            std::array::from_fn(|j| at(std::array::from_fn(|i| entry(i, j))));
        let tile_rows: [[__m512; 4]; 4] =
            std::array::from_fn(|p| at(std::array::from_fn(|j| columns[j][p])));
        for (p, y) in tile_rows.into_iter().enumerate() {
            // SAFETY: AVX-512F (this function's feature).
            let o = unsafe { interleave(y) };
            for (z, o) in o.into_iter().enumerate() {
                // SAFETY: 4·tx + 64 ≤ pw floats of row p.
                unsafe { _mm512_storeu_ps(out.add(p * pw + 4 * tx + 16 * z), o) };
            }
        }
    }
}
