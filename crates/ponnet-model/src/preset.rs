//! The named configurations: the paper's table rows and the CPU-sized presets, as a type.

use std::fmt;
use std::str::FromStr;

use ponnet_resnet::ResNetDepth;

use crate::PonNetConfig;
use crate::config::{AttentionKind, CollisionHeads, FusionKind, Modality};

/// A named [`PonNetConfig`]: `--preset` on the command line, a row of `ponnet ablate`.
///
/// The paper's Table "results" rows ([`Preset::paper_rows`]): `type1-*` (ResNet-50, no
/// attention), `type2-*` (ResNet-18, no attention), `type3-*` (ResNet-18, one attention
/// branch) on RGB, depth or both channels stacked; `type4` (two streams with attention,
/// concatenated) and `ponnet` (self-attention fusion). Then `ponnet-types` (per-type heads),
/// `ponnet-privileged` (auxiliary heads on the simulator's privileged labels),
/// `ponnet-att-supervised` (attention maps supervised by the simulator's masks), `small`
/// (PonNet at 64², CPU training in minutes) and `tiny` (at 32², for tests).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[allow(missing_docs)] // each variant is its name, documented above
pub enum Preset {
    Type1Rgb,
    Type1Depth,
    Type1Rgbd,
    Type2Rgb,
    Type2Depth,
    Type2Rgbd,
    Type3Rgb,
    Type3Depth,
    Type3Rgbd,
    Type4,
    PonNet,
    PonNetTypes,
    PonNetPrivileged,
    PonNetAttSupervised,
    Small,
    Tiny,
}

/// A name that is no [`Preset`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown preset '{name}'; one of {}", Preset::names().join(", "))]
pub struct UnknownPreset {
    /// The name given.
    pub name: String,
}

impl Preset {
    /// Every preset: the paper's rows in the table's order, then `ponnet-types`,
    /// `ponnet-privileged`, `ponnet-att-supervised`, `small`, `tiny`.
    pub const ALL: [Preset; 16] = [
        Preset::Type1Rgb,
        Preset::Type1Depth,
        Preset::Type1Rgbd,
        Preset::Type2Rgb,
        Preset::Type2Depth,
        Preset::Type2Rgbd,
        Preset::Type3Rgb,
        Preset::Type3Depth,
        Preset::Type3Rgbd,
        Preset::Type4,
        Preset::PonNet,
        Preset::PonNetTypes,
        Preset::PonNetPrivileged,
        Preset::PonNetAttSupervised,
        Preset::Small,
        Preset::Tiny,
    ];

    /// Every preset, in [`Preset::ALL`] order.
    pub fn all() -> impl Iterator<Item = Preset> {
        Self::ALL.into_iter()
    }

    /// The paper's Table "results" rows (type1-rgb … type4, ponnet), in order.
    pub fn paper_rows() -> impl Iterator<Item = Preset> {
        Self::all().filter(|p| p.is_paper_row())
    }

    /// Whether it is a row of the paper's table.
    pub fn is_paper_row(self) -> bool {
        !matches!(
            self,
            Preset::PonNetTypes
                | Preset::PonNetPrivileged
                | Preset::PonNetAttSupervised
                | Preset::Small
                | Preset::Tiny
        )
    }

    /// Every name, in [`Preset::ALL`] order.
    pub fn names() -> Vec<&'static str> {
        Self::all().map(Preset::name).collect()
    }

    /// The preset's name (`type1-rgb`, `ponnet`, `small` …).
    pub fn name(self) -> &'static str {
        match self {
            Preset::Type1Rgb => "type1-rgb",
            Preset::Type1Depth => "type1-depth",
            Preset::Type1Rgbd => "type1-rgbd",
            Preset::Type2Rgb => "type2-rgb",
            Preset::Type2Depth => "type2-depth",
            Preset::Type2Rgbd => "type2-rgbd",
            Preset::Type3Rgb => "type3-rgb",
            Preset::Type3Depth => "type3-depth",
            Preset::Type3Rgbd => "type3-rgbd",
            Preset::Type4 => "type4",
            Preset::PonNet => "ponnet",
            Preset::PonNetTypes => "ponnet-types",
            Preset::PonNetPrivileged => "ponnet-privileged",
            Preset::PonNetAttSupervised => "ponnet-att-supervised",
            Preset::Small => "small",
            Preset::Tiny => "tiny",
        }
    }

    /// Its configuration.
    pub fn config(self) -> PonNetConfig {
        use AttentionKind::{None as NoAttention, Single};
        use Modality::{Depth, Rgb, Rgbd};
        use ResNetDepth::{ResNet18, ResNet50};
        let single = |depth: ResNetDepth, attention: AttentionKind, modality: Modality| {
            PonNetConfig::new()
                .with_backbone(depth)
                .with_attention(attention)
                .with_modality(modality)
        };
        match self {
            Preset::Type1Rgb => single(ResNet50, NoAttention, Rgb),
            Preset::Type1Depth => single(ResNet50, NoAttention, Depth),
            Preset::Type1Rgbd => single(ResNet50, NoAttention, Rgbd),
            Preset::Type2Rgb => single(ResNet18, NoAttention, Rgb),
            Preset::Type2Depth => single(ResNet18, NoAttention, Depth),
            Preset::Type2Rgbd => single(ResNet18, NoAttention, Rgbd),
            Preset::Type3Rgb => single(ResNet18, Single, Rgb),
            Preset::Type3Depth => single(ResNet18, Single, Depth),
            Preset::Type3Rgbd => single(ResNet18, Single, Rgbd),
            Preset::Type4 => PonNetConfig::new().with_fusion(FusionKind::Concat),
            Preset::PonNet => PonNetConfig::new(),
            Preset::PonNetTypes => PonNetConfig::new().with_heads(CollisionHeads::PerType),
            Preset::PonNetPrivileged => PonNetConfig::new().with_heads(CollisionHeads::Privileged),
            Preset::PonNetAttSupervised => {
                PonNetConfig::new().with_lambda_attention(ATTENTION_SUPERVISION)
            }
            Preset::Small => PonNetConfig::new().with_input_size(64),
            Preset::Tiny => PonNetConfig::new().with_input_size(32),
        }
    }
}

/// `lambda_attention` of `ponnet-att-supervised`: the weight of each branch loss
/// (`λ_r = λ_d = 1`), so a map's supervision counts as much as its branch's decision.
pub const ATTENTION_SUPERVISION: f64 = 1.0;

impl From<Preset> for PonNetConfig {
    fn from(preset: Preset) -> Self {
        preset.config()
    }
}

impl FromStr for Preset {
    type Err = UnknownPreset;

    fn from_str(s: &str) -> Result<Self, UnknownPreset> {
        Self::all()
            .find(|p| p.name() == s.trim())
            .ok_or_else(|| UnknownPreset {
                name: s.to_string(),
            })
    }
}

impl fmt::Display for Preset {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_preset_parses_round_trips_and_builds() {
        for p in Preset::all() {
            assert_eq!(p.name().parse::<Preset>(), Ok(p));
            assert!(p.config().check().is_ok(), "{p}");
        }
        assert_eq!(Preset::paper_rows().count(), 11);
        assert_eq!(Preset::paper_rows().last(), Some(Preset::PonNet));
        let err = "typo".parse::<Preset>().unwrap_err().to_string();
        assert!(err.contains("'typo'") && err.contains("small"), "{err}");
        assert!("type9".parse::<Preset>().is_err() && "type1-infrared".parse::<Preset>().is_err());
    }

    #[test]
    fn the_rows_are_the_networks_the_paper_names() {
        let c = Preset::Type1Depth.config();
        assert_eq!(
            (c.backbone, c.attention, c.modality),
            (ResNetDepth::ResNet50, AttentionKind::None, Modality::Depth)
        );
        assert_eq!(Preset::Type3Rgbd.config().attention, AttentionKind::Single);
        assert_eq!(Preset::Type4.config().fusion, FusionKind::Concat);
        assert_eq!(
            Preset::PonNet.config().to_json(),
            PonNetConfig::new().to_json()
        );
        assert_eq!(Preset::Small.config().input_size, 64);
        assert_eq!(Preset::Tiny.config().input_size, 32);
    }
}
