//! The project's own CPU convolution for inference (issue "CPU speed").
//!
//! Burn's Flex convolution re-arranges the weights and the input on every call, parallelises
//! over tiles of 512 output pixels (one tile for a 14×14 map, so one core) and scatters the
//! result back. This kernel keeps the weights in PyTorch's `[C_out, C_in·k·k]` layout, which is
//! already the left matrix of `Y = W · im2col(X)`, builds `im2col(X)` straight from NCHW,
//! spreads the images (or, for one image, blocks of output channels) over the threads and
//! writes `Y` in NCHW in place, starting from the bias (and residual) and applying ReLU
//! right after.
//!
//! It runs only for evaluation on a CPU device (Flex or NdArray, no autodiff) and only after
//! [`crate::ResNet::fold_batch_norm`] packed the weights; everywhere else the layer uses
//! Burn's `conv2d`.

use std::sync::Arc;

use burn::backend::DispatchDevice;
use burn::nn::PaddingConfig2d;
use burn::nn::conv::Conv2d;
use burn::tensor::activation::relu;
use burn::tensor::{Tensor, TensorData};
use gemm::Parallelism;
use rayon::prelude::*;

/// A 2-D convolution (groups 1, dilation 1) packed for the CPU inference kernel.
#[derive(Debug)]
pub struct CpuConv {
    /// `[C_out, C_in·kh·kw]`, row-major (PyTorch's weight layout flattened).
    weight: Vec<f32>,
    /// `[C_out]`.
    bias: Vec<f32>,
    c_out: usize,
    c_in: usize,
    kernel: [usize; 2],
    stride: [usize; 2],
    /// Top, left, bottom, right.
    padding: [usize; 4],
}

/// A packed convolution beside the Burn one it mirrors (`None` until the model is folded).
pub type Packed = Option<Arc<CpuConv>>;

impl CpuConv {
    /// Packs `conv`; `None` for what the kernel does not cover (groups, dilation, `Same`).
    pub fn pack(conv: &Conv2d) -> Option<Arc<Self>> {
        let padding = match &conv.padding {
            PaddingConfig2d::Valid => [0; 4],
            PaddingConfig2d::Explicit(top, left, bottom, right) => [*top, *left, *bottom, *right],
            PaddingConfig2d::Same => return None,
        };
        if conv.groups != 1 || conv.dilation != [1, 1] {
            return None;
        }
        let w = conv.weight.val().inner();
        let [c_out, c_in, kh, kw] = w.dims();
        let weight = w.into_data().convert::<f32>().try_into_vec::<f32>().ok()?;
        let bias = match &conv.bias {
            Some(b) => b
                .val()
                .inner()
                .into_data()
                .convert::<f32>()
                .try_into_vec::<f32>()
                .ok()?,
            None => vec![0.0; c_out],
        };
        Some(Arc::new(Self {
            weight,
            bias,
            c_out,
            c_in,
            kernel: [kh, kw],
            stride: conv.stride,
            padding,
        }))
    }

    fn out_size(&self, h: usize, w: usize) -> Option<[usize; 2]> {
        let [pt, pl, pb, pr] = self.padding;
        let (hp, wp) = (h + pt + pb, w + pl + pr);
        let [kh, kw] = self.kernel;
        (hp >= kh && wp >= kw).then(|| {
            [
                (hp - kh) / self.stride[0] + 1,
                (wp - kw) / self.stride[1] + 1,
            ]
        })
    }

    fn k(&self) -> usize {
        self.c_in * self.kernel[0] * self.kernel[1]
    }

    /// `act(conv(x) + residual)` with `act` = ReLU when `relu`, on host memory: `x`
    /// `[B, C_in, H, W]`, `residual` and the result `[B, C_out, OH, OW]`.
    ///
    /// One GEMM per image; with at least as many images as threads the images are spread
    /// over the threads (single-threaded GEMMs), else each GEMM uses all threads. (One GEMM
    /// over the whole batch, packing the weights once, measured slower: 870–950 vs 820–910 ms
    /// for PonNet b8.)
    fn run(
        &self,
        x: &[f32],
        [b, h, w]: [usize; 3],
        [oh, ow]: [usize; 2],
        residual: Option<&[f32]>,
        relu: bool,
    ) -> Vec<f32> {
        let (p, k) = (oh * ow, self.k());
        let direct = self.kernel == [1, 1] && self.stride == [1, 1] && self.padding == [0; 4];
        let mut out = vec![0f32; b * self.c_out * p];
        let threads = rayon::current_num_threads();
        let per_image = |(i, dst): (usize, &mut [f32]), par: Parallelism| {
            // dst starts as bias (+ residual); the GEMM accumulates onto it.
            let res = residual.map(|r| &r[i * self.c_out * p..(i + 1) * self.c_out * p]);
            for (c, plane) in dst.chunks_mut(p).enumerate() {
                match res {
                    Some(r) => plane
                        .iter_mut()
                        .zip(&r[c * p..(c + 1) * p])
                        .for_each(|(v, r)| *v = self.bias[c] + r),
                    None => plane.fill(self.bias[c]),
                }
            }
            let src = &x[i * self.c_in * h * w..(i + 1) * self.c_in * h * w];
            with_scratch(if direct { 0 } else { k * p }, |scratch| {
                let col: &[f32] = if direct {
                    src
                } else {
                    let parallel = matches!(par, Parallelism::Rayon(_));
                    self.im2col(src, 1, [h, w], [oh, ow], scratch, parallel);
                    scratch
                };
                // dst[C_out, P] += W[C_out, K] · col[K, P]
                let gemm_rows = |rows: usize, dst: &mut [f32], weight: &[f32]| unsafe {
                    gemm::gemm(
                        rows,
                        p,
                        k,
                        dst.as_mut_ptr(),
                        1,
                        p as isize,
                        true,
                        weight.as_ptr(),
                        1,
                        k as isize,
                        col.as_ptr(),
                        1,
                        p as isize,
                        1.0,
                        1.0,
                        false,
                        false,
                        false,
                        Parallelism::None,
                    );
                };
                if let Parallelism::Rayon(n) = par {
                    // Output-channel parallelism: each thread one block of rows of W (and dst);
                    // better than gemm's own split on the small maps of layer3/4 and branches.
                    let rows = self.c_out.div_ceil(n);
                    dst.par_chunks_mut(rows * p)
                        .zip(self.weight.par_chunks(rows * k))
                        .for_each(|(d, wt)| gemm_rows(d.len() / p, d, wt));
                } else {
                    gemm_rows(self.c_out, dst, &self.weight);
                }
            });
            if relu {
                dst.iter_mut().for_each(|v| *v = v.max(0.0));
            }
        };
        let chunks = out.chunks_mut(self.c_out * p).enumerate();
        if b >= threads && threads > 1 {
            chunks
                .collect::<Vec<_>>()
                .into_par_iter()
                .for_each(|c| per_image(c, Parallelism::None));
        } else {
            let par = gemm_parallelism();
            chunks.for_each(|c| per_image(c, par));
        }
        out
    }

    /// `col[(c, ki, kj), (i, oy, ox)] = x[i, c, oy·s + ki − pad, ox·s + kj − pad]` (0 outside)
    /// for the `b` images of `x`, image `i` in columns `i·P … (i+1)·P` of each row; every
    /// element of `col` is written (it is a reused buffer).
    fn im2col(
        &self,
        x: &[f32],
        b: usize,
        [h, w]: [usize; 2],
        [oh, ow]: [usize; 2],
        col: &mut [f32],
        par: bool,
    ) {
        let [kh, kw] = self.kernel;
        let [sh, sw] = self.stride;
        let [pt, pl, ..] = self.padding;
        let p = oh * ow;
        let c_in = self.c_in;
        // Stride 1 with "same" output size: each row of `col` is the input plane shifted by
        // one offset, so one contiguous copy plus zeroed border columns builds it.
        let same = [sh, sw] == [1, 1] && [oh, ow] == [h, w];
        let fill = |(r, row): (usize, &mut [f32])| {
            let (c, ki, kj) = (r / (kh * kw), (r / kw) % kh, r % kw);
            // Output columns whose input column ox·sw + kj − pl lies inside [0, w).
            let ox_lo = pl.saturating_sub(kj).div_ceil(sw).min(ow);
            let ox_hi = ((w + pl).saturating_sub(kj)).div_ceil(sw).clamp(ox_lo, ow);
            for (i, seg) in row.chunks_mut(p).enumerate() {
                let plane = &x[(i * c_in + c) * h * w..(i * c_in + c + 1) * h * w];
                if same {
                    let d = (ki as isize - pt as isize) * w as isize + kj as isize - pl as isize;
                    let lo = (-d).clamp(0, p as isize) as usize;
                    let hi = (p as isize - d).clamp(lo as isize, p as isize) as usize;
                    seg[..lo].fill(0.0);
                    seg[hi..].fill(0.0);
                    if hi > lo {
                        let s0 = (lo as isize + d) as usize;
                        seg[lo..hi].copy_from_slice(&plane[s0..s0 + (hi - lo)]);
                    }
                    if ox_lo > 0 || ox_hi < ow {
                        for dst in seg.chunks_mut(ow) {
                            dst[..ox_lo].fill(0.0);
                            dst[ox_hi..].fill(0.0);
                        }
                    }
                    continue;
                }
                for (oy, dst) in seg.chunks_mut(ow).enumerate() {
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
                        let taps = src[ix0..].iter().step_by(sw);
                        dst[ox_lo..ox_hi]
                            .iter_mut()
                            .zip(taps)
                            .for_each(|(d, s)| *d = *s);
                    }
                }
            }
        };
        if par {
            col.par_chunks_mut(b * p).enumerate().for_each(fill);
        } else {
            col.chunks_mut(b * p).enumerate().for_each(fill);
        }
    }
}

fn gemm_parallelism() -> Parallelism {
    match rayon::current_num_threads() {
        0 | 1 => Parallelism::None,
        n => Parallelism::Rayon(n),
    }
}

thread_local! {
    /// Per-thread im2col buffer, reused across calls (no allocation, no page faults).
    static SCRATCH: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Runs `f` on `len` floats of this thread's scratch buffer, or on a fresh buffer when the
/// thread's is in use (a rayon worker that stole a second convolution while waiting).
fn with_scratch<R>(len: usize, f: impl FnOnce(&mut [f32]) -> R) -> R {
    SCRATCH.with(|cell| match cell.try_borrow_mut() {
        Ok(mut buf) => {
            if buf.len() < len {
                buf.resize(len, 0.0);
            }
            f(&mut buf[..len])
        }
        Err(_) => f(&mut vec![0f32; len]),
    })
}

/// Whether `x` lives where the CPU kernel may run: a Flex or NdArray device, no autodiff.
pub(crate) fn on_cpu_for_inference(x: &Tensor<4>) -> bool {
    let device = x.device();
    #[allow(unreachable_patterns)] // Flex is the only variant in a Flex-only build.
    let cpu = match device.as_dispatch() {
        DispatchDevice::Flex(_) => true,
        #[cfg(feature = "ndarray")]
        DispatchDevice::NdArray(_) => true,
        _ => false,
    };
    !device.is_autodiff() && cpu
}

/// The tensor's values on the host (no copy when the tensor is not shared).
pub(crate) fn host(t: Tensor<4>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .expect("a float tensor converted to f32 holds f32 values")
}

/// `act(conv(x) [+ residual])`, through the packed CPU kernel when there is one and `x` is
/// on a CPU inference device, through Burn's ops otherwise.
pub fn conv_forward(
    conv: &Conv2d,
    packed: Option<&CpuConv>,
    x: Tensor<4>,
    residual: Option<Tensor<4>>,
    act: bool,
) -> Tensor<4> {
    let [b, c, h, w] = x.dims();
    if let Some(k) = packed.filter(|k| k.c_in == c && on_cpu_for_inference(&x))
        && let Some([oh, ow]) = k.out_size(h, w)
    {
        let device = x.device();
        let res = residual.map(|r| {
            debug_assert_eq!(r.dims(), [b, k.c_out, oh, ow]);
            host(r)
        });
        let out = k.run(&host(x), [b, h, w], [oh, ow], res.as_deref(), act);
        return Tensor::from_data(TensorData::new(out, [b, k.c_out, oh, ow]), &device);
    }
    let y = conv.forward(x);
    let y = match residual {
        Some(r) => y + r,
        None => y,
    };
    if act { relu(y) } else { y }
}

#[cfg(test)]
mod tests {
    use burn::module::Param;
    use burn::nn::conv::Conv2dConfig;
    use burn::tensor::{Device, Distribution};

    use super::*;

    fn check(channels: [usize; 2], k: usize, stride: usize, pad: [usize; 4], hw: [usize; 2]) {
        let device = Device::flex();
        let mut conv = Conv2dConfig::new(channels, [k, k])
            .with_stride([stride, stride])
            .with_padding(PaddingConfig2d::Explicit(pad[0], pad[1], pad[2], pad[3]))
            .init(&device);
        conv.bias = Some(Param::from_tensor(Tensor::random(
            [channels[1]],
            Distribution::Normal(0.0, 1.0),
            &device,
        )));
        let packed = CpuConv::pack(&conv).unwrap();
        for b in [1, 3] {
            let x = Tensor::<4>::random(
                [b, channels[0], hw[0], hw[1]],
                Distribution::Normal(0.0, 1.0),
                &device,
            );
            let want = conv.forward(x.clone());
            let res = Tensor::<4>::random(want.dims(), Distribution::Normal(0.0, 1.0), &device);
            for (residual, act) in [(None, false), (None, true), (Some(res.clone()), true)] {
                let mut expect = want.clone();
                if let Some(r) = &residual {
                    expect = expect + r.clone();
                }
                if act {
                    expect = relu(expect);
                }
                let got = conv_forward(&conv, Some(&packed), x.clone(), residual, act);
                assert_eq!(got.dims(), expect.dims());
                let scale: f32 = expect.clone().abs().max().into_scalar();
                let diff: f32 = (got - expect).abs().max().into_scalar();
                assert!(
                    diff <= 1e-5 * scale.max(1.0),
                    "{channels:?} k{k} s{stride} {pad:?} {hw:?} b{b}: {diff} (scale {scale})"
                );
            }
        }
    }

    #[test]
    fn matches_burn_conv2d_on_every_resnet_geometry() {
        check([3, 8], 7, 2, [3, 3, 3, 3], [20, 18]); // stem
        check([8, 8], 3, 1, [1, 1, 1, 1], [9, 11]); // 3×3 in a block
        check([8, 16], 3, 2, [1, 1, 1, 1], [9, 10]); // strided 3×3
        check([8, 16], 1, 2, [0; 4], [9, 10]); // strided 1×1 shortcut
        check([16, 2], 1, 1, [0; 4], [5, 5]); // att_conv (direct GEMM path)
        check([2, 1], 3, 1, [1, 1, 1, 1], [1, 1]); // att_conv3 on a 1×1 map
        check([4, 5], 3, 1, [2, 0, 1, 2], [6, 7]); // asymmetric padding
    }

    #[test]
    fn runs_from_inside_rayon_tasks() {
        // Robot code may call the model from its own rayon pool: a worker that steals a second
        // convolution while its own waits must not trip over its scratch buffer.
        let device = Device::flex();
        let conv = Conv2dConfig::new([4, 6], [3, 3])
            .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
            .init(&device);
        let packed = CpuConv::pack(&conv).unwrap();
        let x = Tensor::<4>::random([1, 4, 30, 30], Distribution::Normal(0.0, 1.0), &device);
        let want = conv.forward(x.clone());
        let outs: Vec<Tensor<4>> = (0..8)
            .into_par_iter()
            .map(|_| conv_forward(&conv, Some(&packed), x.clone(), None, false))
            .collect();
        for got in outs {
            let diff: f32 = (got - want.clone()).abs().max().into_scalar();
            assert!(diff < 1e-4, "{diff}");
        }
    }

    #[test]
    fn falls_back_to_burn_off_the_cpu_path() {
        let device = Device::flex().autodiff();
        let conv = Conv2dConfig::new([2, 3], [3, 3]).init(&device);
        let packed = CpuConv::pack(&conv).unwrap();
        let x = Tensor::<4>::random([1, 2, 5, 5], Distribution::Normal(0.0, 1.0), &device);
        assert!(!on_cpu_for_inference(&x));
        let got = conv_forward(&conv, Some(&packed), x.clone(), None, false);
        assert!(got.is_autodiff());
        let diff: f32 = (got - conv.forward(x)).abs().max().into_scalar();
        assert_eq!(diff, 0.0);
    }
}
