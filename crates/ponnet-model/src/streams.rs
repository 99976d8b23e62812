//! What reads the images, up to the fused feature `m`: the stream layouts of the paper's
//! variants as types. A single stream pooled (type1, type2), a single stream with an ABN
//! branch (type3), or RGB and depth streams each with its branch (type4, PonNet), their
//! backbone shared or one each, fused by concatenation or self-attention.
//!
//! Field names are the reference layout's (docs/model.md): checkpoints name tensors
//! `backbone.*`, `att_rgb.*`, … ([`crate::reference_key_map`] adds the `streams.` prefix).

use std::borrow::Cow;

use burn::module::Module;
use burn::nn::Linear;
use burn::tensor::Tensor;
use ponnet_attention::{AttentionBranch, SelfAttentionFusion};
use ponnet_resnet::{BatchNorm, Folded, Norm, ResNet, global_avg_pool};

use crate::config::Modality;
use crate::schedule::StreamSchedule;

/// The stream layout of a PonNet variant.
#[derive(Module, Debug)]
pub enum Streams<N: Norm = BatchNorm> {
    /// One backbone over one modality, pooled (type1, type2).
    Plain(PlainStream<N>),
    /// One backbone with an ABN attention branch (type3).
    Attended(AttendedStream<N>),
    /// RGB and depth streams, each with its attention branch (type4, PonNet).
    Two(TwoStreams<N>),
}

/// A backbone over one modality, pooled into `o`.
#[derive(Module, Debug)]
pub struct PlainStream<N: Norm = BatchNorm> {
    /// The backbone (ResNet without classifier).
    pub backbone: ResNet<N>,
    /// Pooled layer4 features → `o`.
    pub fc_rgb: Linear,
}

/// A backbone over one modality with an ABN branch after layer3.
#[derive(Module, Debug)]
pub struct AttendedStream<N: Norm = BatchNorm> {
    /// The backbone, split at the branch.
    pub backbone: ResNet<N>,
    /// The attention branch (named for RGB whatever the modality, as the reference does).
    pub att_rgb: AttentionBranch<N>,
    /// Pooled layer4 features → `o`.
    pub fc_rgb: Linear,
}

/// RGB and depth streams, one attention branch each, fused into `m`.
#[derive(Module, Debug)]
pub struct TwoStreams<N: Norm = BatchNorm> {
    /// One backbone for both streams, or one each.
    pub backbone: Backbones<N>,
    /// The RGB stream's attention branch.
    pub att_rgb: AttentionBranch<N>,
    /// The depth stream's attention branch.
    pub att_depth: AttentionBranch<N>,
    /// `fc_r`: pooled RGB features → `o_r`.
    pub fc_rgb: Linear,
    /// `fc_d`: pooled depth features → `o_d`.
    pub fc_depth: Linear,
    /// How `o_r` and `o_d` become `m`.
    pub fusion: Fusion,
}

/// The backbones of two streams.
#[derive(Module, Debug)]
pub enum Backbones<N: Norm = BatchNorm> {
    /// One network for both (with per-stream running statistics, or one set).
    Shared(ResNet<N>),
    /// One network per stream.
    Separate(BackbonePair<N>),
}

/// A backbone per stream (reference names `backbone_rgb.*`, `backbone_depth.*`).
#[derive(Module, Debug)]
pub struct BackbonePair<N: Norm = BatchNorm> {
    /// The RGB stream's.
    pub rgb: ResNet<N>,
    /// The depth stream's.
    pub depth: ResNet<N>,
}

/// The fusion of the two streams' features.
#[derive(Module, Debug)]
pub enum Fusion {
    /// `m = [o_r, o_d]` (type4).
    Concat(ConcatFusion),
    /// `m = α_r o_r + α_d o_d` (PonNet).
    SelfAttention(SelfAttentionFusion),
}

/// Concatenation: no parameters.
#[derive(Module, Debug)]
pub struct ConcatFusion;

/// What the streams give the head.
pub struct StreamsOutput {
    /// The fused feature `m`. `[B, F]` (`[B, 2F]` for concatenation)
    pub m: Tensor<2>,
    /// `(logits, map)` of the RGB branch (or of a single stream's branch over RGB / RGBD).
    pub rgb: Option<(Tensor<2>, Tensor<4>)>,
    /// `(logits, map)` of the depth branch.
    pub depth: Option<(Tensor<2>, Tensor<4>)>,
    /// Fusion weights `[B, 2]` (self-attention only).
    pub alpha: Option<Tensor<2>>,
}

/// `(rgb(a), depth(b))`; when `batched` (both closures the same function), as one call
/// `rgb([a; b])` split back into its halves.
fn streams<const I: usize, const O: usize>(
    batched: bool,
    (a, b): (Tensor<I>, Tensor<I>),
    rgb: impl Fn(Tensor<I>) -> Tensor<O>,
    depth: impl Fn(Tensor<I>) -> Tensor<O>,
) -> (Tensor<O>, Tensor<O>) {
    if batched {
        let n = a.dims()[0];
        let both = rgb(Tensor::cat(vec![a, b], 0)); // [2B, ...]
        (both.clone().narrow(0, 0, n), both.narrow(0, n, n))
    } else {
        (rgb(a), depth(b))
    }
}

impl<N: Norm> Streams<N> {
    /// The streams' forward pass on `x_r`, `x_d` (`[B, 3, S, S]` each); a single stream
    /// reads `modality` (RGBD: both, concatenated along channels).
    pub fn forward(&self, x_r: Tensor<4>, x_d: Tensor<4>, modality: Modality) -> StreamsOutput {
        let single = || match modality {
            Modality::Rgb => x_r.clone(),
            Modality::Depth => x_d.clone(),
            Modality::Rgbd => Tensor::cat(vec![x_r.clone(), x_d.clone()], 1), // [B, 6, S, S]
        };
        let (m, branch) = match self {
            Streams::Plain(s) => (s.forward(single()), None),
            Streams::Attended(s) => {
                let (o, logits, map) = s.forward(single());
                (o, Some((logits, map)))
            }
            Streams::Two(s) => return s.forward(x_r, x_d),
        };
        let depth = modality == Modality::Depth;
        let (rgb, depth) = if depth {
            (None, branch)
        } else {
            (branch, None)
        };
        StreamsOutput {
            m,
            rgb,
            depth,
            alpha: None,
        }
    }

    /// The backbone of the RGB (or only) stream, which a shared backbone is.
    pub fn backbone(&self) -> &ResNet<N> {
        match self {
            Streams::Plain(s) => &s.backbone,
            Streams::Attended(s) => &s.backbone,
            Streams::Two(s) => match &s.backbone {
                Backbones::Shared(b) => b,
                Backbones::Separate(pair) => &pair.rgb,
            },
        }
    }
}

impl<N: Norm> PlainStream<N> {
    /// `o = fc(pool(backbone(x)))`. `[B, F]`
    fn forward(&self, x: Tensor<4>) -> Tensor<2> {
        let f = self.backbone.forward_pre(x);
        self.fc_rgb
            .forward(global_avg_pool(self.backbone.forward_post(f)))
    }
}

impl<N: Norm> AttendedStream<N> {
    /// `(o, branch logits, attention map)`. `[B, F]`, `[B, 2]`, `[B, 1, S/16, S/16]`
    fn forward(&self, x: Tensor<4>) -> (Tensor<2>, Tensor<2>, Tensor<4>) {
        attended(&self.backbone, &self.att_rgb, &self.fc_rgb, x)
    }
}

/// Both streams' `(o, branch logits, attention map)`, RGB first.
type StreamPair = (
    (Tensor<2>, Tensor<2>, Tensor<4>),
    (Tensor<2>, Tensor<2>, Tensor<4>),
);

/// One stream with its branch: `(o, branch logits, attention map)` of `x`.
/// `[B, F]`, `[B, 2]`, `[B, 1, S/16, S/16]`
fn attended<N: Norm>(
    backbone: &ResNet<N>,
    branch: &AttentionBranch<N>,
    fc: &Linear,
    x: Tensor<4>,
) -> (Tensor<2>, Tensor<2>, Tensor<4>) {
    let out = branch.forward(backbone.forward_pre(x));
    let o = fc.forward(global_avg_pool(backbone.forward_post(out.weighted)));
    (o, out.logits, out.map)
}

impl<N: Norm> TwoStreams<N> {
    /// The RGB and the depth stream's backbone: a shared backbone with per-stream statistics
    /// runs the depth stream through a view reading (and in training updating) its depth
    /// statistics.
    fn stream_backbones(&self) -> (&ResNet<N>, Cow<'_, ResNet<N>>) {
        match &self.backbone {
            Backbones::Separate(pair) => (&pair.rgb, Cow::Borrowed(&pair.depth)),
            Backbones::Shared(b) if b.has_depth_statistics() => (b, Cow::Owned(b.depth_view())),
            Backbones::Shared(b) => (b, Cow::Borrowed(b)),
        }
    }

    fn forward(&self, x_r: Tensor<4>, x_d: Tensor<4>) -> StreamsOutput {
        let (backbone_r, backbone_d) = self.stream_backbones();
        let backbone_d = &*backbone_d;
        let schedule = StreamSchedule::choose(
            &x_r.device(),
            backbone_r.bn1.uses_batch_statistics(&x_r.device()),
            matches!(&self.backbone, Backbones::Shared(b) if !b.has_depth_statistics()),
        );
        let ((o_r, logits_r, map_r), (o_d, logits_d, map_d)) = match schedule {
            // Each stream start to end on its own thread: one hand-off for the whole pass.
            StreamSchedule::Concurrent => rayon::join(
                || attended(backbone_r, &self.att_rgb, &self.fc_rgb, x_r),
                || attended(backbone_d, &self.att_depth, &self.fc_depth, x_d),
            ),
            _ => self.in_phases(
                schedule == StreamSchedule::Batched,
                (backbone_r, backbone_d),
                (x_r, x_d),
            ),
        };
        let (m, alpha) = match &self.fusion {
            Fusion::SelfAttention(fusion) => {
                let out = fusion.forward(o_r, o_d);
                (out.fused, Some(out.alpha))
            }
            Fusion::Concat(_) => (Tensor::cat(vec![o_r, o_d], 1), None), // [B, 2F]
        };
        StreamsOutput {
            m,
            rgb: Some((logits_r, map_r)),
            depth: Some((logits_d, map_d)),
            alpha,
        }
    }

    /// Both streams phase by phase (backbones to layer3, branches, layer4 and pooling), each
    /// backbone phase one call per stream (in training, each stream's BatchNorm sees its own
    /// batch) or, `batched`, one call on both.
    fn in_phases(
        &self,
        batched: bool,
        (backbone_r, backbone_d): (&ResNet<N>, &ResNet<N>),
        x: (Tensor<4>, Tensor<4>),
    ) -> StreamPair {
        let (f_r, f_d) = streams(
            batched,
            x,
            |x| backbone_r.forward_pre(x),
            |x| backbone_d.forward_pre(x),
        ); // [B, C3, S/16, S/16]
        let a_r = self.att_rgb.forward(f_r);
        let a_d = self.att_depth.forward(f_d);
        let (g_r, g_d) = streams(
            batched,
            (a_r.weighted, a_d.weighted),
            |w| global_avg_pool(backbone_r.forward_post(w)),
            |w| global_avg_pool(backbone_d.forward_post(w)),
        ); // [B, C4]
        let o_r = self.fc_rgb.forward(g_r); // [B, F]
        let o_d = self.fc_depth.forward(g_d); // [B, F]
        ((o_r, a_r.logits, a_r.map), (o_d, a_d.logits, a_d.map))
    }
}

impl Streams {
    /// The backbone of the RGB (or only) stream, which a shared backbone is.
    pub fn backbone_mut(&mut self) -> &mut ResNet {
        match self {
            Streams::Plain(s) => &mut s.backbone,
            Streams::Attended(s) => &mut s.backbone,
            Streams::Two(s) => match &mut s.backbone {
                Backbones::Shared(b) => b,
                Backbones::Separate(pair) => &mut pair.rgb,
            },
        }
    }

    /// Every backbone passed through `f` (e.g. loading torchvision weights into each).
    pub fn try_map_backbones<E>(
        self,
        mut f: impl FnMut(ResNet) -> Result<ResNet, E>,
    ) -> Result<Self, E> {
        Ok(match self {
            Streams::Plain(s) => Streams::Plain(PlainStream {
                backbone: f(s.backbone)?,
                ..s
            }),
            Streams::Attended(s) => Streams::Attended(AttendedStream {
                backbone: f(s.backbone)?,
                ..s
            }),
            Streams::Two(s) => {
                let backbone = match s.backbone {
                    Backbones::Shared(b) => Backbones::Shared(f(b)?),
                    Backbones::Separate(pair) => Backbones::Separate(BackbonePair {
                        rgb: f(pair.rgb)?,
                        depth: f(pair.depth)?,
                    }),
                };
                Streams::Two(TwoStreams { backbone, ..s })
            }
        })
    }

    /// The same streams with every foldable BatchNorm folded (evaluation mode). A shared
    /// backbone with per-stream statistics becomes one folded network per stream: folded,
    /// the two sets of statistics give different weights.
    pub fn fold_batch_norm(self) -> Streams<Folded> {
        match self {
            Streams::Plain(s) => Streams::Plain(PlainStream {
                backbone: s.backbone.fold_batch_norm(),
                fc_rgb: s.fc_rgb,
            }),
            Streams::Attended(s) => Streams::Attended(AttendedStream {
                backbone: s.backbone.fold_batch_norm(),
                att_rgb: s.att_rgb.fold_batch_norm(),
                fc_rgb: s.fc_rgb,
            }),
            Streams::Two(s) => {
                let backbone = match s.backbone {
                    Backbones::Shared(b) if b.has_depth_statistics() => {
                        Backbones::Separate(BackbonePair {
                            depth: b.depth_view().fold_batch_norm(),
                            rgb: b.without_depth_statistics().fold_batch_norm(),
                        })
                    }
                    Backbones::Shared(b) => Backbones::Shared(b.fold_batch_norm()),
                    Backbones::Separate(pair) => Backbones::Separate(BackbonePair {
                        rgb: pair.rgb.fold_batch_norm(),
                        depth: pair.depth.fold_batch_norm(),
                    }),
                };
                Streams::Two(TwoStreams {
                    backbone,
                    att_rgb: s.att_rgb.fold_batch_norm(),
                    att_depth: s.att_depth.fold_batch_norm(),
                    fc_rgb: s.fc_rgb,
                    fc_depth: s.fc_depth,
                    fusion: s.fusion,
                })
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use burn::tensor::{Device, Distribution, Tensor};

    use super::*;
    use crate::{PonNetConfig, Preset};

    /// The two-stream part of a tiny PonNet (random weights) and a random pair of inputs.
    fn two_streams(config: PonNetConfig) -> (TwoStreams, [Tensor<4>; 2]) {
        let device = Device::flex();
        let Streams::Two(streams) = config.init(&device).streams else {
            panic!("PonNet has two streams");
        };
        let x = || Tensor::random([2, 3, 32, 32], Distribution::Normal(0.0, 1.0), &device);
        (streams, [x(), x()])
    }

    #[test]
    fn the_concurrent_streams_give_the_phased_and_the_batched_numbers() {
        // Separate backbones, one shared with one set of statistics, one shared with the
        // depth stream's own (the default).
        for (shared, per_stream) in [(false, false), (true, false), (true, true)] {
            let mut config = Preset::Tiny.config();
            config.shared_backbone = shared;
            config.per_stream_statistics = per_stream;
            let (s, [x_r, x_d]) = two_streams(config);
            let concurrent = s.forward(x_r.clone(), x_d.clone());
            let (b_r, b_d) = s.stream_backbones();
            let (phased_r, phased_d) = s.in_phases(false, (b_r, &*b_d), (x_r.clone(), x_d.clone()));
            // The same kernels on the same batches: the same numbers.
            let (map_r, map_d) = (concurrent.rgb.unwrap().1, concurrent.depth.unwrap().1);
            map_r
                .clone()
                .into_data()
                .assert_eq(&phased_r.2.into_data(), true);
            map_d.into_data().assert_eq(&phased_d.2.into_data(), true);
            concurrent
                .m
                .into_data()
                .assert_eq(&fused(&s, phased_r.0, phased_d.0), true);
            if shared && !per_stream {
                // One call on both streams: the same numbers up to float rounding.
                let (batched_r, _) = s.in_phases(true, (b_r, b_r), (x_r, x_d));
                let diff = (map_r - batched_r.2).abs().max().into_scalar::<f32>();
                assert!(diff < 1e-5, "batched and concurrent maps differ by {diff}");
            }
        }
    }

    /// `m` of the streams' features (self-attention fusion: the tiny preset's).
    fn fused(s: &TwoStreams, o_r: Tensor<2>, o_d: Tensor<2>) -> burn::tensor::TensorData {
        let Fusion::SelfAttention(fusion) = &s.fusion else {
            panic!("the tiny preset fuses by self-attention");
        };
        fusion.forward(o_r, o_d).fused.into_data()
    }
}
