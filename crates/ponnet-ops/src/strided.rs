//! `dst[i] = src[i · 2]`: the columns of a stride-2 convolution's im2col rows (the stem, the
//! downsampling 3×3 and 1×1 convolutions), with AVX-512 registers where the CPU has them —
//! two loads and one permute for 16 columns, where the portable loop moves one float at a
//! time.

use crate::isa::{Isa, isa};

/// `dst[i] = src[i · stride]` for every `i` of `dst` (`src` holds at least
/// `(dst.len() − 1) · stride + 1` floats).
#[inline(always)]
pub(crate) fn gather(src: &[f32], stride: usize, dst: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if stride == 2 && isa() == Isa::Avx512 {
        // SAFETY: `isa` found AVX-512 on this CPU.
        return unsafe { avx512::every_other(src, dst) };
    }
    let taps = src.iter().step_by(stride);
    dst.iter_mut().zip(taps).for_each(|(d, s)| *d = *s);
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    use crate::isa::lanes;
    use std::arch::x86_64::{
        _mm512_loadu_ps, _mm512_mask_storeu_ps, _mm512_maskz_loadu_ps, _mm512_permutex2var_ps,
        _mm512_setr_epi32, _mm512_storeu_ps,
    };

    /// `dst[i] = src[2i]`, 16 at a time.
    #[target_feature(enable = "avx512f")]
    pub(super) fn every_other(src: &[f32], dst: &mut [f32]) {
        if dst.is_empty() {
            return;
        }
        assert!(src.len() > 2 * (dst.len() - 1), "src too short for dst");
        let even = _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30);
        for (chunk, out) in dst.chunks_mut(16).enumerate() {
            let from = 32 * chunk;
            let rest = &src[from..];
            let (lo, hi) = (rest.len().min(16), rest.len().saturating_sub(16).min(16));
            // SAFETY: the loads read `rest[..lo]` and `rest[16..16 + hi]` (whole registers
            // unmasked, a tail masked), inside `src`; the stores `out`'s elements.
            unsafe {
                let (a, b) = match hi {
                    16 => (
                        _mm512_loadu_ps(rest.as_ptr()),
                        _mm512_loadu_ps(rest[16..].as_ptr()),
                    ),
                    0 => {
                        let a = _mm512_maskz_loadu_ps(lanes(0, lo), rest.as_ptr());
                        (a, a)
                    }
                    _ => (
                        _mm512_loadu_ps(rest.as_ptr()),
                        _mm512_maskz_loadu_ps(lanes(0, hi), rest[16..].as_ptr()),
                    ),
                };
                let value = _mm512_permutex2var_ps(a, even, b);
                match out.len() {
                    16 => _mm512_storeu_ps(out.as_mut_ptr(), value),
                    n => _mm512_mask_storeu_ps(out.as_mut_ptr(), lanes(0, n), value),
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::gather;

    /// Every stride from 1 to 4, every length from 0 to 50 and every slack of `src` past
    /// the last tap (0 to 2 floats): the definition's values.
    #[test]
    fn gather_takes_every_strideth_float() {
        for stride in 1..=4 {
            for n in 0..=50usize {
                for slack in 0..=2 {
                    let len = (n.saturating_sub(1) * stride + 1) * usize::from(n > 0) + slack;
                    let src: Vec<f32> = (0..len).map(|i| i as f32 * 0.5 - 3.0).collect();
                    let mut dst = vec![f32::NAN; n];
                    gather(&src, stride, &mut dst);
                    let want: Vec<f32> = (0..n).map(|i| src[i * stride]).collect();
                    assert_eq!(dst, want, "stride {stride}, {n} taps, slack {slack}");
                }
            }
        }
    }
}
