//! `maxpool(relu(x))` on host planes and its gradient: the stem's pool on Flex, in one pass
//! each way at this CPU's vector width. Since `relu(max(window)) = max(0, window)`, the ReLU
//! is the running maximum's initial value, and the zero padding costs nothing (a padded zero
//! never beats it).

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

/// The gradient of [`max_pool_relu`] with respect to `x` given the output's `grad`
/// (`[planes, OH, OW]`): each output's gradient is added at its window's first maximum in
/// row-major window order (as PyTorch's and Burn's pools choose among ties), and nowhere
/// where that maximum is not positive (the ReLU's zero slope; the padding never wins).
/// Planes over the threads.
///
/// # Panics
/// If `x` or `grad` does not hold the geometry's number of floats.
pub fn max_pool_relu_backward(g: &PoolGeometry, x: &[f32], grad: &[f32]) -> Vec<f32> {
    let [h, w] = g.input;
    let [oh, ow] = g.output().expect("a pool geometry with an output");
    assert_eq!(x.len(), g.planes * h * w, "input of the pool's geometry");
    assert_eq!(
        grad.len(),
        g.planes * oh * ow,
        "gradient of the pool's output"
    );
    let mut dx = vec![0f32; x.len()];
    let padded = w + 2 * g.padding[1] + g.kernel[1];
    dx.par_chunks_mut(h * w)
        .zip(x.par_chunks(h * w).zip(grad.par_chunks(oh * ow)))
        .for_each_init(
            || (vec![0f32; padded + 2 * ow], vec![NONE; ow]),
            |(scratch, at), (dst, (src, grad))| grad_plane(g, src, grad, dst, scratch, at),
        );
    dx
}

/// No maximum above zero (yet) in an output's window.
const NONE: u32 = u32::MAX;

multiversion! {
    /// One plane of [`max_pool_relu_backward`]; `scratch` holds a padded row, one window
    /// column and the running maxima (`OW` floats each), `at` their positions.
    fn grad_plane(
        g: &PoolGeometry,
        src: &[f32],
        grad: &[f32],
        dst: &mut [f32],
        scratch: &mut [f32],
        at: &mut [u32],
    ) => grad_plane_body
}

/// [`grad_plane`]'s body (inlined into each instruction set's copy): per output row, the
/// window's pixels in row-major order, each window position's column gathered for the whole
/// row and compared (strictly: the first maximum stays) with the running maxima; then each
/// output's gradient added at its maximum.
#[inline(always)]
fn grad_plane_body(
    g: &PoolGeometry,
    src: &[f32],
    grad: &[f32],
    dst: &mut [f32],
    scratch: &mut [f32],
    at: &mut [u32],
) {
    let ([h, w], [kh, kw], [sh, sw], [ph, pw]) = (g.input, g.kernel, g.stride, g.padding);
    let [_, ow] = g.output().expect("checked by max_pool_relu_backward");
    let (row, rest) = scratch.split_at_mut(w + 2 * pw + kw);
    let (column, best) = rest.split_at_mut(ow);
    row.fill(0.0); // the padding columns stay zero
    for (oy, grow) in grad.chunks(ow).enumerate() {
        best.fill(0.0);
        at.fill(NONE);
        let y0 = (oy * sh) as isize - ph as isize;
        for y in y0.max(0) as usize..(y0 + kh as isize).min(h as isize) as usize {
            row[pw..pw + w].copy_from_slice(&src[y * w..(y + 1) * w]);
            for j in 0..kw {
                strided::gather(&row[j..], sw, column);
                // Pixel (y, ox·sw + j − pw): a padded column holds 0 and never wins.
                let first = (y * w + j) as i64 - pw as i64;
                for (ox, ((b, a), v)) in
                    best.iter_mut().zip(at.iter_mut()).zip(&*column).enumerate()
                {
                    if *v > *b {
                        *b = *v;
                        *a = (first + (ox * sw) as i64) as u32;
                    }
                }
            }
        }
        for (a, gv) in at.iter().zip(grow) {
            if *a != NONE {
                dst[*a as usize] += gv;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::conv::tests::values;

    /// The indices in `x` of output `(oy, ox)`'s window on plane `p`, row-major, the pixels
    /// inside the map only.
    fn window(g: &PoolGeometry, p: usize, (oy, ox): (usize, usize)) -> Vec<usize> {
        let ([h, w], [kh, kw], [sh, sw], [ph, pw]) = (g.input, g.kernel, g.stride, g.padding);
        let taps = (0..kh).flat_map(|ky| (0..kw).map(move |kx| (ky, kx)));
        taps.filter_map(|(ky, kx)| {
            let y = (oy * sh + ky).checked_sub(ph).filter(|&y| y < h)?;
            let xx = (ox * sw + kx).checked_sub(pw).filter(|&xx| xx < w)?;
            Some(p * h * w + y * w + xx)
        })
        .collect()
    }

    /// Every `(plane, (oy, ox))` of `g`'s output, in output order.
    fn outputs(g: &PoolGeometry) -> impl Iterator<Item = (usize, (usize, usize))> {
        let [oh, ow] = g.output().expect("output");
        (0..g.planes)
            .flat_map(move |p| (0..oh).flat_map(move |y| (0..ow).map(move |x| (p, (y, x)))))
    }

    /// The definition: each window's maximum over the pixels inside the map, and 0.
    fn reference(g: &PoolGeometry, x: &[f32]) -> Vec<f32> {
        outputs(g)
            .map(|(p, o)| window(g, p, o).iter().map(|&i| x[i]).fold(0f32, f32::max))
            .collect()
    }

    /// The definition of the gradient: each output's gradient added (in output order) at
    /// the first pixel of its window, in row-major order, that holds the window's maximum,
    /// when that maximum is positive.
    fn reference_backward(g: &PoolGeometry, x: &[f32], grad: &[f32]) -> Vec<f32> {
        let mut dx = vec![0f32; x.len()];
        for ((p, o), gv) in outputs(g).zip(grad) {
            let pixels = window(g, p, o);
            let max = pixels.iter().map(|&i| x[i]).fold(0f32, f32::max);
            if let Some(&at) = pixels.iter().find(|&&i| max > 0.0 && x[i] == max) {
                dx[at] += gv;
            }
        }
        dx
    }

    /// The stem's 3×3/2 pool padded by one at odd, even and tiny maps, and other windows,
    /// strides and paddings.
    fn geometries() -> [PoolGeometry; 7] {
        let g = |input, kernel, stride, padding| PoolGeometry {
            planes: 3,
            input,
            kernel,
            stride,
            padding,
        };
        [
            g([112, 112], [3, 3], [2, 2], [1, 1]),
            g([32, 32], [3, 3], [2, 2], [1, 1]),
            g([9, 7], [3, 3], [2, 2], [1, 1]),
            g([2, 2], [3, 3], [2, 2], [1, 1]),
            g([33, 40], [3, 3], [2, 2], [1, 1]),
            g([10, 11], [2, 2], [2, 2], [0, 0]),
            g([8, 9], [3, 2], [1, 3], [1, 0]),
        ]
    }

    #[test]
    fn max_pool_relu_matches_the_definition() {
        for geometry in geometries() {
            let [h, w] = geometry.input;
            let x = values(geometry.planes * h * w, 21);
            assert_eq!(
                max_pool_relu(&geometry, &x),
                reference(&geometry, &x),
                "{geometry:?}"
            );
        }
    }

    /// Values on a coarse grid (ties within windows, zeros and negative windows) and fine
    /// ones.
    #[test]
    fn max_pool_relu_backward_matches_the_definition_with_ties() {
        for geometry in geometries() {
            let [h, w] = geometry.input;
            let [oh, ow] = geometry.output().expect("output");
            let fine = values(geometry.planes * h * w, 5);
            let coarse: Vec<f32> = fine.iter().map(|v| (v * 2.0).round() / 2.0).collect();
            let grad = values(geometry.planes * oh * ow, 6);
            for x in [fine, coarse] {
                assert_eq!(
                    max_pool_relu_backward(&geometry, &x, &grad),
                    reference_backward(&geometry, &x, &grad),
                    "{geometry:?}"
                );
            }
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
