//! One serialisable configuration for PonNet and every ablation row of the paper's
//! Table "results", plus named presets.

use burn::config::Config;
use ponnet_resnet::ResNetDepth;

/// How many attention branches.
#[derive(Config, Debug, Copy, PartialEq, Eq)]
pub enum AttentionKind {
    /// No attention branch: backbone → perception (type1, type2).
    None,
    /// One ABN branch on a single stream (type3).
    Single,
    /// One branch per modality (type4, PonNet).
    Multi,
}

/// How the two modality features are combined before the head (two-stream models only).
#[derive(Config, Debug, Copy, PartialEq, Eq)]
pub enum FusionKind {
    /// Self-attention fusion `m = α_r o_r + α_d o_d` (PonNet).
    SelfAttention,
    /// Concatenation `[o_r, o_d]` (type4).
    Concat,
}

/// Which images a single-stream model sees.
#[derive(Config, Debug, Copy, PartialEq, Eq)]
pub enum Modality {
    /// RGB only.
    Rgb,
    /// Colourised depth only.
    Depth,
    /// RGB and depth concatenated channel-wise (early fusion, 6 input channels); the
    /// two-stream models always use both images.
    Rgbd,
}

/// Which collision outputs the head has.
#[derive(Config, Debug, Copy, PartialEq, Eq)]
pub enum CollisionHeads {
    /// One output: any damaging collision (the paper's main model).
    Any,
    /// The main `Any` output plus one 2-class output each for AO, TO, OO, OD
    /// (paper, Table "collisions").
    PerType,
    /// The main `Any` output plus auxiliary heads trained on the simulator's privileged
    /// labels (beyond the paper; [`ponnet_domain::Privileged`]): the inputs at test time
    /// are unchanged, the auxiliary outputs only shape the features in training.
    Privileged,
}

/// A configuration value that breaks its rule: the field, its value and the rule
/// (`threshold 1.5 must be within [0, 1]`).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{field} {value} {rule}")]
pub struct InvalidConfig {
    /// The field (`input_size`, `threshold`, …).
    pub field: &'static str,
    /// Its value, as written.
    pub value: String,
    /// The rule it breaks.
    pub rule: &'static str,
}

/// PonNet configuration; saved beside every checkpoint.
#[derive(Config, Debug)]
pub struct PonNetConfig {
    /// ResNet depth of the backbone.
    #[config(default = "ResNetDepth::ResNet18")]
    pub backbone: ResNetDepth,
    /// Attention branches: none, single, multi.
    #[config(default = "AttentionKind::Multi")]
    pub attention: AttentionKind,
    /// Fusion of the two streams (ignored by single-stream models).
    #[config(default = "FusionKind::SelfAttention")]
    pub fusion: FusionKind,
    /// Input of single-stream models (attention `None`/`Single`).
    #[config(default = "Modality::Rgbd")]
    pub modality: Modality,
    /// Share the backbone between the RGB and depth streams (the paper's ~18 M parameters).
    #[config(default = true)]
    pub shared_backbone: bool,
    /// With a shared backbone, keep separate BatchNorm running statistics for the depth
    /// stream, so that evaluation normalises each stream as training did (each stream's
    /// batch statistics); off, one running average blends both streams (plain PyTorch
    /// `BatchNorm2d` called once per stream). See [`ponnet_resnet::stream_statistics`].
    #[config(default = true)]
    pub per_stream_statistics: bool,
    /// `Any` only, or per-type heads too.
    #[config(default = "CollisionHeads::Any")]
    pub heads: CollisionHeads,
    /// Side of the square input images.
    #[config(default = 224)]
    pub input_size: usize,
    /// Width of the perception feature `o_k` (`fc_k`: backbone features → this).
    #[config(default = 256)]
    pub feature_dim: usize,
    /// Length of the heuristic vector `x_h` (target w, h, l, camera height).
    #[config(default = 4)]
    pub heuristic_dim: usize,
    /// Loss weight λ_r of the RGB attention branch.
    #[config(default = 1.0)]
    pub lambda_r: f64,
    /// Loss weight λ_d of the depth attention branch.
    #[config(default = 1.0)]
    pub lambda_d: f64,
    /// Loss weight λ_p of the perception branch.
    #[config(default = 0.3)]
    pub lambda_p: f64,
    /// Loss weight of each per-type head (used only with `CollisionHeads::PerType`).
    #[config(default = 0.3)]
    pub lambda_type: f64,
    /// Loss weight of the auxiliary heads, their four losses summed (used only with
    /// `CollisionHeads::Privileged`).
    #[config(default = 0.3)]
    pub lambda_privileged: f64,
    /// Loss weight of the attention maps' supervision by the simulator's instance masks
    /// (beyond the paper): the binary cross-entropy of each map against the share of its
    /// cell's pixels that show an obstacle of a damaging contact, on DC samples with such
    /// an obstacle in view. 0 (the default, the paper's model): no supervision; above 0
    /// training needs a dataset simulated with masks.
    #[config(default = 0.0)]
    pub lambda_attention: f64,
    /// Decision threshold on p(DC).
    #[config(default = 0.5)]
    pub threshold: f64,
    /// Temperature of p(DC) = softmax(logits_p / T) (1 = uncalibrated; fit on validation
    /// by `ponnet calibrate`).
    #[config(default = 1.0)]
    pub temperature: f64,
}

impl PonNetConfig {
    /// The variant in words, for reports: backbone, streams and what they see, attention
    /// branches, fusion (two streams only), heads and input size; e.g. `ResNet18, one
    /// stream (depth), no attention branch, heads Any, input 64²`.
    pub fn describe(&self) -> String {
        let branch = match self.attention {
            AttentionKind::None => "no attention branch",
            _ => "one ABN attention branch",
        };
        let streams = match (self.attention, self.modality) {
            (AttentionKind::Multi, _) => {
                let backbone = match self.shared_backbone {
                    true => "one shared backbone",
                    false => "a backbone each",
                };
                let fusion = match self.fusion {
                    FusionKind::SelfAttention => "self-attention fusion",
                    FusionKind::Concat => "concatenation fusion",
                };
                format!(
                    "two streams (RGB and depth, {backbone}), an ABN attention branch each, {fusion}"
                )
            }
            (_, Modality::Rgb) => format!("one stream (RGB), {branch}"),
            (_, Modality::Depth) => format!("one stream (depth), {branch}"),
            (_, Modality::Rgbd) => {
                format!("one stream (RGB and depth stacked, 6 channels), {branch}")
            }
        };
        let supervised = match self.lambda_attention > 0.0 {
            true => format!(", attention maps supervised (λ {})", self.lambda_attention),
            false => String::new(),
        };
        format!(
            "{:?}, {streams}{supervised}, heads {:?}, input {}²",
            self.backbone, self.heads, self.input_size
        )
    }

    /// Checks the numbers a configuration (from a checkpoint's metadata or flags) carries:
    /// input side 16..=1024, feature width 1..=4096, `heuristic_dim` 4 (target w, h, l and
    /// camera height), finite non-negative loss weights, a finite threshold in [0, 1], a
    /// temperature in (0, 100].
    pub fn check(&self) -> Result<(), InvalidConfig> {
        let invalid = |field, value: &dyn std::fmt::Display, rule| {
            Err(InvalidConfig {
                field,
                value: value.to_string(),
                rule,
            })
        };
        if !(16..=1024).contains(&self.input_size) {
            return invalid("input_size", &self.input_size, "is outside 16..=1024");
        }
        if !(1..=4096).contains(&self.feature_dim) {
            return invalid("feature_dim", &self.feature_dim, "is outside 1..=4096");
        }
        if self.heuristic_dim != 4 {
            let rule = "is not 4 (x_h is target w, h, l and camera height)";
            return invalid("heuristic_dim", &self.heuristic_dim, rule);
        }
        for (name, v) in [
            ("lambda_r", self.lambda_r),
            ("lambda_d", self.lambda_d),
            ("lambda_p", self.lambda_p),
            ("lambda_type", self.lambda_type),
            ("lambda_privileged", self.lambda_privileged),
            ("lambda_attention", self.lambda_attention),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return invalid(name, &v, "must be finite and ≥ 0");
            }
        }
        if !(self.threshold.is_finite() && (0.0..=1.0).contains(&self.threshold)) {
            return invalid("threshold", &self.threshold, "must be within [0, 1]");
        }
        let t = self.temperature;
        if !(t.is_finite() && t > 0.0 && t <= 100.0) {
            return invalid("temperature", &t, "must be finite, > 0 and ≤ 100");
        }
        Ok(())
    }

    /// Whether the model has two streams (RGB and depth, each with its own branch).
    pub fn two_stream(&self) -> bool {
        self.attention == AttentionKind::Multi
    }

    /// Input channels of the backbone's `conv1`.
    pub fn in_channels(&self) -> usize {
        if !self.two_stream() && self.modality == Modality::Rgbd {
            6
        } else {
            3
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_description_names_what_the_variant_has_and_nothing_it_lacks() {
        let depth = crate::Preset::Type2Depth.config().describe();
        assert!(
            depth.contains("one stream (depth), no attention branch"),
            "{depth}"
        );
        assert!(!depth.contains("fusion"), "{depth}");
        let ponnet = crate::Preset::PonNet.config().describe();
        assert!(
            ponnet.contains("two streams") && ponnet.contains("self-attention fusion"),
            "{ponnet}"
        );
        let type4 = crate::Preset::Type4.config().describe();
        assert!(type4.contains("concatenation fusion"), "{type4}");
        let type3 = crate::Preset::Type3Rgb.config().describe();
        assert!(
            type3.contains("one stream (RGB), one ABN attention branch"),
            "{type3}"
        );
    }

    #[test]
    fn check_names_the_field_its_value_and_the_rule() {
        assert_eq!(PonNetConfig::new().check(), Ok(()));
        let e = PonNetConfig::new().with_threshold(1.5).check().unwrap_err();
        assert_eq!(e.to_string(), "threshold 1.5 must be within [0, 1]");
        let e = PonNetConfig::new().with_input_size(8).check().unwrap_err();
        assert_eq!((e.field, e.value.as_str()), ("input_size", "8"));
        let e = PonNetConfig::new()
            .with_temperature(f64::NAN)
            .check()
            .unwrap_err();
        assert_eq!(
            e.to_string(),
            "temperature NaN must be finite, > 0 and ≤ 100"
        );
    }
}
