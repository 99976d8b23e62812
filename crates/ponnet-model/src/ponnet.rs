//! The PonNet network (docs/model.md) and the ablation variants that
//! are configurations of the same code.

use burn::module::Module;
use burn::nn::{Linear, LinearConfig};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};
use ponnet_attention::{
    AttentionBranch, AttentionBranchConfig, SelfAttentionFusion, SelfAttentionFusionConfig,
};
use ponnet_domain::CollisionType;
use ponnet_resnet::{BatchNorm, Folded, Norm, ResNet, ResNetConfig, global_avg_pool};

use crate::config::{AttentionKind, CollisionHeads, FusionKind, Modality, PonNetConfig};
use crate::input::PonNetInput;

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
}

/// PonNet: shared (or separate) ResNet backbone split after layer3, one attention branch per
/// modality, perception FCs, self-attention fusion and the heuristic head.
///
/// `N` is the normalisation of the backbones and branches: [`BatchNorm`] (the trainable
/// model, the default) or [`Folded`] (inside [`crate::InferencePonNet`]).
#[derive(Module, Debug)]
pub struct PonNet<N: Norm = BatchNorm> {
    /// Backbone of both streams when shared; of the RGB (or only) stream otherwise.
    pub backbone: ResNet<N>,
    /// Depth-stream backbone when backbones are separate.
    pub backbone_depth: Option<ResNet<N>>,
    /// Attention branch of the RGB (or only) stream.
    pub att_rgb: Option<AttentionBranch<N>>,
    /// Attention branch of the depth stream.
    pub att_depth: Option<AttentionBranch<N>>,
    /// `fc_r`: pooled layer4 features → `o_r` (or `o` of a single-stream model).
    pub fc_rgb: Linear,
    /// `fc_d`: pooled layer4 features → `o_d`.
    pub fc_depth: Option<Linear>,
    /// Self-attention fusion (absent for concatenation and single-stream models).
    pub fusion: Option<SelfAttentionFusion>,
    /// Heuristic head: `[m, x_h]` → 256 → ReLU → 16 → ReLU → 2.
    pub head: Vec<Linear>,
    /// Per-type outputs from the head's 16-d hidden layer: 16 → 4 × 2.
    pub type_heads: Option<Linear>,
    /// The configuration this model was built from.
    #[module(skip)]
    pub config: PonNetConfig,
}

impl PonNetConfig {
    /// Builds the model with default (random) initialisation on `device`.
    pub fn init(&self, device: &Device) -> PonNet {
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
        let two = self.two_stream();
        let features = self.backbone.features();
        let fc = || LinearConfig::new(features, self.feature_dim).init(device);
        let fused = match (two, self.fusion) {
            (true, FusionKind::Concat) => 2 * self.feature_dim,
            _ => self.feature_dim,
        };
        let head_in = fused + self.heuristic_dim;
        let stream_stats = two && self.shared_backbone && self.per_stream_statistics;
        PonNet {
            backbone: match stream_stats {
                true => resnet().with_depth_statistics(),
                false => resnet(),
            },
            backbone_depth: (two && !self.shared_backbone).then(resnet),
            att_rgb: (self.attention != AttentionKind::None).then(branch),
            att_depth: two.then(branch),
            fc_rgb: fc(),
            fc_depth: two.then(fc),
            fusion: (two && self.fusion == FusionKind::SelfAttention).then(|| {
                SelfAttentionFusionConfig::new()
                    .with_features(self.feature_dim)
                    .init(device)
            }),
            head: vec![
                LinearConfig::new(head_in, 256).init(device),
                LinearConfig::new(256, 16).init(device),
                LinearConfig::new(16, 2).init(device),
            ],
            type_heads: (self.heads == CollisionHeads::PerType)
                .then(|| LinearConfig::new(16, 2 * CollisionType::ALL.len()).init(device)),
            config: self.clone(),
        }
    }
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

impl<N: Norm> PonNet<N> {
    /// The forward pass: logits, branch logits, attention maps and fusion weights.
    pub fn forward(&self, input: PonNetInput) -> PonNetOutput {
        let PonNetInput { x_r, x_d, x_h } = input;
        if self.config.two_stream() {
            self.forward_two_stream(x_r, x_d, x_h)
        } else {
            self.forward_single_stream(x_r, x_d, x_h)
        }
    }

    fn forward_two_stream(&self, x_r: Tensor<4>, x_d: Tensor<4>, x_h: Tensor<2>) -> PonNetOutput {
        // A shared backbone with per-stream statistics runs the depth stream through a view
        // reading (and in training updating) its depth statistics.
        let depth_view;
        let backbone_d = match &self.backbone_depth {
            Some(b) => b,
            None if self.backbone.has_depth_statistics() => {
                depth_view = self.backbone.depth_view();
                &depth_view
            }
            None => &self.backbone,
        };
        let (att_rgb, att_depth) = match (&self.att_rgb, &self.att_depth) {
            (Some(r), Some(d)) => (r, d),
            _ => unreachable!("a two-stream PonNet is built with both attention branches"),
        };
        let fc_depth = self
            .fc_depth
            .as_ref()
            .expect("two-stream PonNet has fc_depth");
        // Training: one backbone call per stream, so each stream's BN sees its own batch.
        // Evaluation with one backbone and one set of running statistics: one call on
        // [x_r; x_d], the same numbers with twice the work per convolution call.
        let batched = self.backbone_depth.is_none()
            && !self.backbone.has_depth_statistics()
            && !self.uses_batch_statistics(&x_r);
        let (f_r, f_d) = streams(
            batched,
            (x_r, x_d),
            |x| self.backbone.forward_pre(x),
            |x| backbone_d.forward_pre(x),
        ); // [B, 256, 14, 14]
        let a_r = att_rgb.forward(f_r);
        let a_d = att_depth.forward(f_d);
        let (g_r, g_d) = streams(
            batched,
            (a_r.weighted, a_d.weighted),
            |w| global_avg_pool(self.backbone.forward_post(w)),
            |w| global_avg_pool(backbone_d.forward_post(w)),
        ); // [B, 512]
        let o_r = self.fc_rgb.forward(g_r); // [B, 256]
        let o_d = fc_depth.forward(g_d); // [B, 256]
        let (m, alpha) = match &self.fusion {
            Some(fusion) => {
                let out = fusion.forward(o_r, o_d);
                (out.fused, Some(out.alpha))
            }
            None => (Tensor::cat(vec![o_r, o_d], 1), None), // [B, 512]
        };
        let (logits_p, logits_types) = self.head_forward(m, x_h);
        PonNetOutput {
            logits_p,
            logits_r: Some(a_r.logits),
            logits_d: Some(a_d.logits),
            att_r: Some(a_r.map),
            att_d: Some(a_d.map),
            alpha,
            logits_types,
        }
    }

    fn forward_single_stream(
        &self,
        x_r: Tensor<4>,
        x_d: Tensor<4>,
        x_h: Tensor<2>,
    ) -> PonNetOutput {
        let modality = self.config.modality;
        let x = match modality {
            Modality::Rgb => x_r,
            Modality::Depth => x_d,
            Modality::Rgbd => Tensor::cat(vec![x_r, x_d], 1), // [B, 6, S, S]
        };
        let f = self.backbone.forward_pre(x);
        let (w, branch) = match &self.att_rgb {
            Some(att) => {
                let out = att.forward(f);
                (out.weighted, Some((out.logits, out.map)))
            }
            None => (f, None),
        };
        let o = self
            .fc_rgb
            .forward(global_avg_pool(self.backbone.forward_post(w)));
        let (logits_p, logits_types) = self.head_forward(o, x_h);
        let (logits, map) = branch.unzip();
        let depth = modality == Modality::Depth;
        PonNetOutput {
            logits_p,
            logits_r: if depth { None } else { logits.clone() },
            logits_d: if depth { logits } else { None },
            att_r: if depth { None } else { map.clone() },
            att_d: if depth { map } else { None },
            alpha: None,
            logits_types,
        }
    }

    /// `concat(m, x_h)` → 256 → ReLU → 16 → ReLU → 2 (plus the per-type outputs).
    fn head_forward(&self, m: Tensor<2>, x_h: Tensor<2>) -> (Tensor<2>, Option<Tensor<3>>) {
        let z = Tensor::cat(vec![m, x_h], 1); // [B, 260]
        let z = relu(self.head[0].forward(z)); // [B, 256]
        let hidden = relu(self.head[1].forward(z)); // [B, 16]
        let types = self.type_heads.as_ref().map(|h| {
            let [b, _] = hidden.dims();
            h.forward(hidden.clone())
                .reshape([b, CollisionType::ALL.len(), 2]) // [B, 4, 2]
        });
        (self.head[2].forward(hidden), types)
    }

    /// Whether BatchNorm normalises with batch statistics in this call (autodiff device in
    /// training mode) rather than the running ones.
    fn uses_batch_statistics(&self, x: &Tensor<4>) -> bool {
        self.backbone.bn1.uses_batch_statistics(&x.device())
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
        let mut model = self.valid();
        if model.backbone.has_depth_statistics() {
            // Folded, the streams' statistics give different weights: one network each.
            model.backbone_depth = Some(model.backbone.depth_view());
            model.backbone = model.backbone.without_depth_statistics();
        }
        PonNet {
            backbone: model.backbone.fold_batch_norm(),
            backbone_depth: model.backbone_depth.map(ResNet::fold_batch_norm),
            att_rgb: model.att_rgb.map(AttentionBranch::fold_batch_norm),
            att_depth: model.att_depth.map(AttentionBranch::fold_batch_norm),
            fc_rgb: model.fc_rgb,
            fc_depth: model.fc_depth,
            fusion: model.fusion,
            head: model.head,
            type_heads: model.type_heads,
            config: model.config,
        }
    }

    /// Every BatchNorm of the model: backbones, then attention branches.
    pub fn batch_norms_mut(&mut self) -> Vec<&mut BatchNorm> {
        let mut out = self.backbone.batch_norms_mut();
        if let Some(b) = &mut self.backbone_depth {
            out.extend(b.batch_norms_mut());
        }
        for branch in [&mut self.att_rgb, &mut self.att_depth]
            .into_iter()
            .flatten()
        {
            out.extend(branch.batch_norms_mut());
        }
        out
    }
}
