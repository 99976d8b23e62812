//! The PonNet network (docs/model.md) and the ablation variants, built from a
//! configuration: the stream layout and the head are types ([`Streams`], [`Heads`]).

use burn::module::Module;
use burn::nn::LinearConfig;
use burn::tensor::{Device, Tensor};
use ponnet_attention::{AttentionBranchConfig, SelfAttentionFusionConfig};
use ponnet_domain::CollisionType;
use ponnet_resnet::{BatchNorm, Folded, Norm, ResNetConfig};

use crate::config::{AttentionKind, CollisionHeads, FusionKind, PonNetConfig};
use crate::heads::{
    AnyHead, Heads, PRIVILEGED_OUTPUTS, PerTypeHeads, PrivilegedHeads, PrivilegedOutput,
    head_layers,
};
use crate::input::PonNetInput;
use crate::streams::{
    AttendedStream, BackbonePair, Backbones, ConcatFusion, Fusion, PlainStream, Streams, TwoStreams,
};

/// Everything a forward pass gives. Branch fields of a single-stream model are filled
/// under the modality it reads (RGBD early fusion counts as `_r`).
#[derive(Debug, Clone)]
pub struct PonNetOutput {
    /// Perception logits (class 1 = DC). `[B, 2]`
    pub logits_p: Tensor<2>,
    /// RGB attention-branch logits. `[B, 2]`
    pub logits_r: Option<Tensor<2>>,
    /// Depth attention-branch logits. `[B, 2]`
    pub logits_d: Option<Tensor<2>>,
    /// RGB attention map. `[B, 1, S/16, S/16]`
    pub att_r: Option<Tensor<4>>,
    /// Depth attention map. `[B, 1, S/16, S/16]`
    pub att_d: Option<Tensor<4>>,
    /// Fusion weights (column 0 = α_r, 1 = α_d). `[B, 2]`
    pub alpha: Option<Tensor<2>>,
    /// Per-type logits in [`CollisionType::ALL`] order. `[B, 4, 2]`
    pub logits_types: Option<Tensor<3>>,
    /// The auxiliary heads' outputs (`CollisionHeads::Privileged`).
    pub privileged: Option<PrivilegedOutput>,
    /// The head's hidden layer after its ReLU ([`crate::HeadsOutput::hidden`]). `[B, 16]`
    pub head_hidden: Tensor<2>,
}

/// PonNet: shared (or separate) ResNet backbone split after layer3, one attention branch per
/// modality, perception FCs, self-attention fusion and the heuristic head — or, by its
/// configuration, one of the paper's ablation variants ([`Streams`], [`Heads`]).
///
/// `N` is the normalisation of the backbones and branches: [`BatchNorm`] (the trainable
/// model, the default) or [`Folded`] (inside [`crate::InferencePonNet`]).
#[derive(Module, Debug)]
pub struct PonNet<N: Norm = BatchNorm> {
    /// The streams, up to the fused feature `m`.
    pub streams: Streams<N>,
    /// The heuristic head over `[m, x_h]`.
    pub heads: Heads,
    /// The configuration this model was built from.
    #[module(skip)]
    pub config: PonNetConfig,
}

impl PonNetConfig {
    /// Builds the model with default (random) initialisation on `device`.
    pub fn init(&self, device: &Device) -> PonNet {
        // Streams first, then the head: the order parameters draw from the seeded generator.
        let streams = self.init_streams(device);
        let fused = match (self.two_stream(), self.fusion) {
            (true, FusionKind::Concat) => 2 * self.feature_dim,
            _ => self.feature_dim,
        };
        let head = head_layers(fused + self.heuristic_dim, device);
        let heads = match self.heads {
            CollisionHeads::Any => Heads::Any(AnyHead { head }),
            CollisionHeads::PerType => Heads::PerType(PerTypeHeads {
                head,
                type_heads: LinearConfig::new(16, 2 * CollisionType::ALL.len()).init(device),
            }),
            CollisionHeads::Privileged => Heads::Privileged(PrivilegedHeads {
                head,
                privileged_heads: LinearConfig::new(16, PRIVILEGED_OUTPUTS).init(device),
            }),
        };
        PonNet {
            streams,
            heads,
            config: self.clone(),
        }
    }

    fn init_streams(&self, device: &Device) -> Streams {
        let resnet = || {
            ResNetConfig::new(self.backbone)
                .with_in_channels(self.in_channels())
                .with_num_classes(None)
                .init(device)
        };
        let branch = || {
            AttentionBranchConfig::new()
                .with_channels(self.backbone.pre_channels())
                .init(device)
        };
        let fc = || LinearConfig::new(self.backbone.features(), self.feature_dim).init(device);
        match self.attention {
            AttentionKind::None => Streams::Plain(PlainStream {
                backbone: resnet(),
                fc_rgb: fc(),
            }),
            AttentionKind::Single => Streams::Attended(AttendedStream {
                backbone: resnet(),
                att_rgb: branch(),
                fc_rgb: fc(),
            }),
            AttentionKind::Multi => Streams::Two(TwoStreams {
                backbone: match (self.shared_backbone, self.per_stream_statistics) {
                    (true, true) => Backbones::Shared(resnet().with_depth_statistics()),
                    (true, false) => Backbones::Shared(resnet()),
                    (false, _) => Backbones::Separate(BackbonePair {
                        rgb: resnet(),
                        depth: resnet(),
                    }),
                },
                att_rgb: branch(),
                att_depth: branch(),
                fc_rgb: fc(),
                fc_depth: fc(),
                fusion: match self.fusion {
                    FusionKind::Concat => Fusion::Concat(ConcatFusion),
                    FusionKind::SelfAttention => Fusion::SelfAttention(
                        SelfAttentionFusionConfig::new()
                            .with_features(self.feature_dim)
                            .init(device),
                    ),
                },
            }),
        }
    }
}

impl<N: Norm> PonNet<N> {
    /// The forward pass: logits, branch logits, attention maps and fusion weights.
    pub fn forward(&self, input: PonNetInput) -> PonNetOutput {
        let PonNetInput { x_r, x_d, x_h } = input;
        let out = self.streams.forward(x_r, x_d, self.config.modality);
        let heads = self.heads.forward(out.m, x_h);
        let (logits_r, att_r) = out.rgb.unzip();
        let (logits_d, att_d) = out.depth.unzip();
        PonNetOutput {
            logits_p: heads.logits_p,
            logits_r,
            logits_d,
            att_r,
            att_d,
            alpha: out.alpha,
            logits_types: heads.logits_types,
            privileged: heads.privileged,
            head_hidden: heads.hidden,
        }
    }

    /// Whether the RGB (or only, or shared) backbone keeps depth-stream statistics.
    pub fn has_depth_statistics(&self) -> bool {
        self.streams.backbone().has_depth_statistics()
    }

    /// The configuration of this model.
    pub fn config(&self) -> &PonNetConfig {
        &self.config
    }
}

impl PonNet {
    /// The model in evaluation mode with every foldable BatchNorm folded into a
    /// convolution ([`ponnet_resnet::fold`]), behind [`PonNet::into_inference`].
    pub(crate) fn fold_batch_norm(self) -> PonNet<Folded> {
        let model = self.valid();
        PonNet {
            streams: model.streams.fold_batch_norm(),
            heads: model.heads,
            config: model.config,
        }
    }

    /// The backbone of the RGB (or only) stream, which a shared backbone is.
    pub fn backbone_mut(&mut self) -> &mut ponnet_resnet::ResNet {
        self.streams.backbone_mut()
    }
}
