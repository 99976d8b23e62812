//! `maxpool(relu(x))` on host planes: the stem's pool on the CPU inference path, in one pass
//! at this CPU's vector width. Since `relu(max(window)) = max(0, window)`, the ReLU is the
//! running maximum's initial value, and the zero padding costs nothing (a padded zero never
//! beats it).

use rayon::prelude::*;

use crate::isa::multiversion;
use crate::strided;

/// A max pool's sizes: `planes` planes of `input` pixels, `kernel`, `stride` and symmetric
/// `padding` (rows, columns), no dilation, floor mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PoolGeometry {
    /// Planes (batch × channels).
    pub planes: usize,
    /// Input rows and columns.
    pub input: [usize; 2],
    /// Window rows and columns.
    pub kernel: [usize; 2],
    /// Stride along rows and columns.
    pub stride: [usize; 2],
    /// Padding on each side, rows and columns.
    pub padding: [usize; 2],
}

impl PoolGeometry {
    /// Output rows and columns, or `None` where the padded input is smaller than the
    /// window or a size is zero.
    pub fn output(&self) -> Option<[usize; 2]> {
        let side = |i: usize| {
            let padded = self.input[i] + 2 * self.padding[i];
            let ok = self.kernel[i] > 0 && self.stride[i] > 0 && padded >= self.kernel[i];
            ok.then(|| (padded - self.kernel[i]) / self.stride[i] + 1)
        };
        Some([side(0)?, side(1)?])
    }
}

/// `maxpool(relu(x))`, `x` `[planes, H, W]` → `[planes, OH, OW]`, planes over the threads.
///
/// # Panics
/// If `x` does not hold `planes · H · W` floats or the geometry has no output.
pub fn max_pool_relu(g: &PoolGeometry, x: &[f32]) -> Vec<f32> {
    let [h, w] = g.input;
    let [oh, ow] = g.output().expect("a pool geometry with an output");
    assert_eq!(x.len(), g.planes * h * w, "input of the pool's geometry");
    let mut out = vec![0f32; g.planes * oh * ow];
    let padded = w + 2 * g.padding[1] + g.kernel[1];
    out.par_chunks_mut(oh * ow)
        .zip(x.par_chunks(h * w))
        .for_each_init(
            || vec![0f32; padded + ow],
            |scratch, (dst, src)| plane(g, src, dst, scratch),
        );
    out
}

multiversion! {
    /// One plane of [`max_pool_relu`]; `scratch` holds a padded row and one window column
    /// (`OW` floats).
    fn plane(g: &PoolGeometry, src: &[f32], dst: &mut [f32], scratch: &mut [f32]) => plane_body
}

/// [`plane`]'s body (inlined into each instruction set's copy): per output row the
/// vertical maximum of the window's rows into a zero-padded row, then per window column
/// `j` the row's columns `ox · sw + j` gathered side by side, and their maximum.
#[inline(always)]
fn plane_body(g: &PoolGeometry, src: &[f32], dst: &mut [f32], scratch: &mut [f32]) {
    let ([h, w], [kh, kw], [sh, sw], [ph, pw]) = (g.input, g.kernel, g.stride, g.padding);
    let [_, ow] = g.output().expect("checked by max_pool_relu");
    let (row, column) = scratch.split_at_mut(w + 2 * pw + kw);
    for (oy, drow) in dst.chunks_mut(ow).enumerate() {
        row.fill(0.0);
        let y0 = (oy * sh) as isize - ph as isize;
        for y in y0.max(0)..(y0 + kh as isize).min(h as isize) {
            let srow = &src[y as usize * w..(y as usize + 1) * w];
            row[pw..pw + w]
                .iter_mut()
                .zip(srow)
                .for_each(|(m, v)| *m = m.max(*v));
        }
        drow.fill(0.0);
        for j in 0..kw {
            strided::gather(&row[j..], sw, column);
            drow.iter_mut()
                .zip(column.iter())
                .for_each(|(d, v)| *d = d.max(*v));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::conv::tests::values;

    /// The definition: each window's maximum over the pixels inside the map, and 0.
    fn reference(g: &PoolGeometry, x: &[f32]) -> Vec<f32> {
        let ([h, w], [kh, kw], [sh, sw], [ph, pw]) = (g.input, g.kernel, g.stride, g.padding);
        let [oh, ow] = g.output().expect("output");
        let mut out = Vec::new();
        for p in 0..g.planes {
            for oy in 0..oh {
                for ox in 0..ow {
                    let mut m = 0f32;
                    for ky in 0..kh {
                        for kx in 0..kw {
                            let (y, xx) = (
                                (oy * sh + ky) as isize - ph as isize,
                                (ox * sw + kx) as isize - pw as isize,
                            );
                            if (0..h as isize).contains(&y) && (0..w as isize).contains(&xx) {
                                m = m.max(x[p * h * w + y as usize * w + xx as usize]);
                            }
                        }
                    }
                    out.push(m);
                }
            }
        }
        out
    }

    /// The stem's 3×3/2 pool padded by one at odd, even and tiny maps, and other windows,
    /// strides and paddings: the definition's values.
    #[test]
    fn max_pool_relu_matches_the_definition() {
        let g = |input, kernel, stride, padding| PoolGeometry {
            planes: 3,
            input,
            kernel,
            stride,
            padding,
        };
        for geometry in [
            g([112, 112], [3, 3], [2, 2], [1, 1]),
            g([9, 7], [3, 3], [2, 2], [1, 1]),
            g([2, 2], [3, 3], [2, 2], [1, 1]),
            g([33, 40], [3, 3], [2, 2], [1, 1]),
            g([10, 11], [2, 2], [2, 2], [0, 0]),
            g([8, 9], [3, 2], [1, 3], [1, 0]),
        ] {
            let [h, w] = geometry.input;
            let x = values(geometry.planes * h * w, 21);
            assert_eq!(
                max_pool_relu(&geometry, &x),
                reference(&geometry, &x),
                "{geometry:?}"
            );
        }
    }

    #[test]
    fn a_window_larger_than_the_padded_map_has_no_output() {
        let g = PoolGeometry {
            planes: 1,
            input: [1, 1],
            kernel: [3, 3],
            stride: [2, 2],
            padding: [0, 0],
        };
        assert_eq!(g.output(), None);
    }
}
