//! The kernels' instruction-set copies give the same bits: every convolution path (Winograd
//! F(2×2) and F(4×4), im2col per image and batched, the col2im input gradient, the weight
//! gradient), BatchNorm's forward and backward, the Adam step and the stem's pool, run under
//! [`limit_isa`] at each instruction set this CPU has, against the widest. The unit tests
//! check the widest against the definition (`f64` references, Burn's own ops), so this
//! covers the narrower ones too (the AVX2 and baseline copies on an AVX-512 machine).
//!
//! Its own test binary: the limit is process-wide, so here it never reaches a unit test
//! running beside it (which then took the narrower path and checked it, not the widest).

use ponnet_ops::adam::{self, AdamStep};
use ponnet_ops::conv::{self, ConvGeometry, Epilogue};
use ponnet_ops::isa::{Isa, detected, isa, limit_isa};
use ponnet_ops::norm::{self, NormGeometry};
use ponnet_ops::pool::{self, PoolGeometry};

#[path = "../src/test_values.rs"]
mod test_values;
use test_values::values;

/// `(name, geometry)`: the stem, Winograd 3×3s (F(2×2) and, on a map of 26 × 70, F(4×4)
/// with more than one group of 16 tiles a row), a strided 3×3, at odd and even sizes.
fn geometries() -> Vec<(&'static str, ConvGeometry)> {
    let g = |batch, [c_in, c_out]: [usize; 2], k, s, p, input| ConvGeometry {
        batch,
        c_in,
        c_out,
        input,
        kernel: [k, k],
        stride: [s, s],
        padding: [p; 4],
    };
    vec![
        ("stem 7x7/2 b1", g(1, [3, 16], 7, 2, 3, [23, 20])),
        ("stem 7x7/2 b3", g(3, [3, 16], 7, 2, 3, [18, 21])),
        ("stem 7x7/2 wide b1", g(1, [3, 8], 7, 2, 3, [9, 100])),
        ("winograd 3x3 b1", g(1, [16, 24], 3, 1, 1, [13, 14])),
        ("winograd 3x3 b2", g(2, [24, 16], 3, 1, 1, [16, 15])),
        ("winograd 4x4 tiles b1", g(1, [16, 17], 3, 1, 1, [26, 70])),
        ("strided 3x3 b2", g(2, [16, 32], 3, 2, 1, [13, 12])),
        ("small 3x3 b1", g(1, [4, 8], 3, 1, 1, [7, 9])),
    ]
}

/// Forward with bias, residual and ReLU, the input gradient and the weight gradient.
fn run(g: &ConvGeometry) -> [Vec<f32>; 3] {
    let [oh, ow] = g.output().expect("valid geometry");
    let n_out = g.batch * g.c_out * oh * ow;
    let x = values(g.batch * g.c_in * g.input[0] * g.input[1], 1);
    let w = values(g.c_out * g.c_in * g.kernel[0] * g.kernel[1], 2);
    let (bias, residual, dy) = (values(g.c_out, 3), values(n_out, 4), values(n_out, 5));
    let epilogue = Epilogue {
        bias: Some(&bias),
        residual: Some(&residual),
        relu: true,
    };
    [
        conv::forward(g, &x, &w, epilogue),
        conv::input_grad(g, &w, &dy),
        conv::weight_grad(g, &x, &dy),
    ]
}

/// BatchNorm with residual and ReLU, forward and backward, and two Adam steps, on `[3, 5, 37]`
/// (a plane that is no multiple of any vector width); the stem's pool forward and backward
/// on an odd map.
fn run_norm_adam_and_pool() -> Vec<Vec<f32>> {
    let g = NormGeometry {
        batch: 3,
        channels: 5,
        plane: 37,
    };
    let n = g.batch * g.channels * g.plane;
    let (x, residual, dy) = (values(n, 6), values(n, 7), values(n, 8));
    let (gamma, beta) = (values(g.channels, 9), values(g.channels, 10));
    let f = norm::forward(&g, &x, &gamma, &beta, Some(&residual), true, 1e-5);
    let (mean, var) = (&f.mean, &f.variance);
    let b = norm::backward(&g, &x, &gamma, mean, var, Some(&f.output), 1e-5, &dy);
    let (mut p, mut m, mut v) = (values(n, 11), vec![0f32; n], vec![0f32; n]);
    for time in 1..=2 {
        let s = AdamStep {
            lr: 1e-3,
            beta_1: 0.9,
            beta_2: 0.999,
            epsilon: 1e-8,
            time,
        };
        adam::step(&s, &mut p, &dy, &mut m, &mut v);
    }
    let masked = b.masked.unwrap_or_default();
    let pool = PoolGeometry {
        planes: 4,
        input: [37, 35],
        kernel: [3, 3],
        stride: [2, 2],
        padding: [1, 1],
    };
    let (px, pdy) = (values(4 * 37 * 35, 12), values(4 * 19 * 18, 13));
    let (py, pdx) = (
        pool::max_pool_relu(&pool, &px),
        pool::max_pool_relu_backward(&pool, &px, &pdy),
    );
    vec![
        f.output, f.mean, f.variance, b.x, b.gamma, b.beta, masked, p, m, v, py, pdx,
    ]
}

/// The index of the first element whose bits differ, if any.
fn first_difference(got: &[f32], want: &[f32]) -> Option<usize> {
    assert_eq!(got.len(), want.len());
    got.iter()
        .zip(want)
        .position(|(a, b)| a.to_bits() != b.to_bits())
}

#[test]
fn every_instruction_set_gives_the_widest_ones_bits() {
    let widest = detected();
    assert_eq!(isa(), widest, "no limit before the first call");
    let cases = geometries();
    let expected: Vec<_> = cases.iter().map(|(_, g)| run(g)).collect();
    let expected_norm = run_norm_adam_and_pool();
    let narrower: Vec<Isa> = Isa::ALL.into_iter().filter(|&i| i < widest).collect();
    for &set in &narrower {
        assert_eq!(
            limit_isa(set),
            set,
            "{set:?} is narrower than this CPU's {widest:?}"
        );
        for ((name, g), want) in cases.iter().zip(&expected) {
            for (what, (got, want)) in ["forward", "input grad", "weight grad"]
                .iter()
                .zip(run(g).iter().zip(want))
            {
                let first = first_difference(got, want);
                assert!(
                    first.is_none(),
                    "{name}, {what} on {set:?}: element {first:?} differs from {widest:?}"
                );
            }
        }
        let names = [
            "bn output",
            "mean",
            "variance",
            "dx",
            "dγ",
            "dβ",
            "masked",
            "p",
            "m",
            "v",
            "pool",
            "pool dx",
        ];
        for ((what, got), want) in names
            .iter()
            .zip(run_norm_adam_and_pool())
            .zip(&expected_norm)
        {
            let first = first_difference(&got, want);
            assert!(
                first.is_none(),
                "{what} on {set:?}: element {first:?} differs from {widest:?}"
            );
        }
    }
    assert_eq!(
        limit_isa(Isa::Avx512),
        widest,
        "a limit never widens past the CPU"
    );
    println!(
        "{widest:?} against {narrower:?}: {} geometries",
        cases.len()
    );
}
