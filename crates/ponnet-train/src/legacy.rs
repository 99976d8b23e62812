//! Training checkpoints of runs started before the model's variants became types: their
//! model record names tensors by the old, flat module tree (`backbone.*`, `backbone_depth.*`,
//! `att_rgb.*`, `head.*`, `type_heads.*`); the tree now nests them under `streams.` and
//! `heads.` with the variant's name (`streams.Two.backbone.Shared.*`). Renamed on resume,
//! such a run continues where it stopped, optimiser state included (it is keyed by the
//! parameter ids the record keeps).

use std::collections::{HashMap, HashSet};

use burn::module::Module;
use burn::store::burn_pack::{Bytes, Reader, Tensor, Writer};
use ponnet_model::PonNet;

/// Segments of the typed tree that the flat one did not have: the containers and the enum
/// variants of [`ponnet_model::Streams`], [`ponnet_model::Backbones`],
/// [`ponnet_model::Fusion`] and [`ponnet_model::Heads`].
const NEW_SEGMENTS: [&str; 11] = [
    "streams",
    "heads",
    "Plain",
    "Attended",
    "Two",
    "Shared",
    "Separate",
    "SelfAttention",
    "Concat",
    "Any",
    "PerType",
];

/// The flat tree's path of a typed tree's `path`.
fn legacy_path(path: &str) -> String {
    let kept: Vec<&str> = path
        .split('.')
        .filter(|s| !NEW_SEGMENTS.contains(s))
        .collect();
    let flat = kept.join(".");
    // Separate backbones were `backbone` (RGB) and `backbone_depth`.
    if let Some(rest) = flat.strip_prefix("backbone.rgb.") {
        format!("backbone.{rest}")
    } else if let Some(rest) = flat.strip_prefix("backbone.depth.") {
        format!("backbone_depth.{rest}")
    } else {
        flat
    }
}

/// Why an older record cannot be put on the current tree.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum UpgradeError {
    /// A record's bytes do not parse, or the renamed record cannot be written.
    #[error("record: {0}")]
    Record(String),
    /// A tensor of the old record has no place in the model.
    #[error("tensor '{0}' has no place in this model")]
    Unplaced(String),
}

/// A reader over a burnpack record's bytes.
fn reader(bytes: &[u8]) -> Result<Reader, UpgradeError> {
    Reader::from_bytes(Bytes::from_bytes_vec(bytes.to_vec()))
        .map_err(|e| UpgradeError::Record(e.to_string()))
}

/// `bytes` (a model record) renamed to `model`'s tree when it is in the flat one; `None`
/// when it already fits `model`. An error names the first tensor with no place in it.
pub fn upgrade_record(bytes: &[u8], model: &PonNet) -> Result<Option<Vec<u8>>, UpgradeError> {
    let record = |e: &dyn std::fmt::Debug| UpgradeError::Record(format!("{e:?}"));
    let current = model
        .clone()
        .into_record()
        .into_bytes()
        .map_err(|e| record(&e))?;
    let current = reader(&current)?;
    let current: HashSet<&str> = current.tensor_names().into_iter().collect();
    let old = reader(bytes)?;
    if old.tensor_names().iter().all(|n| current.contains(n)) {
        return Ok(None);
    }
    let by_legacy: HashMap<String, &str> = current.iter().map(|n| (legacy_path(n), *n)).collect();
    let mut renamed = Vec::new();
    for tensor in old.into_tensors().map_err(|e| record(&e))? {
        let (name, dtype, shape, id, data) = tensor.into_parts().map_err(|e| record(&e))?;
        let Some(new) = by_legacy.get(&name) else {
            return Err(UpgradeError::Unplaced(name));
        };
        renamed.push(Tensor::new(new.to_string(), dtype, shape, id, data));
    }
    let bytes = Writer::new(renamed).into_bytes().map_err(|e| record(&e))?;
    Ok(Some(bytes.to_vec()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::store::ModuleRecord;
    use burn::tensor::Device;
    use ponnet_model::{PonNetConfig, Preset};

    /// `model`'s record with every tensor named as the flat tree named it.
    fn flat_record(model: &PonNet) -> Vec<u8> {
        let bytes = model.clone().into_record().into_bytes().unwrap().to_vec();
        let reader = Reader::from_bytes(Bytes::from_bytes_vec(bytes)).unwrap();
        let tensors = reader.into_tensors().unwrap().into_iter().map(|t| {
            let (name, dtype, shape, id, data) = t.into_parts().unwrap();
            Tensor::new(legacy_path(&name), dtype, shape, id, data)
        });
        Writer::new(tensors.collect())
            .into_bytes()
            .unwrap()
            .to_vec()
    }

    fn first_weight(model: &PonNet) -> Vec<f32> {
        let w = model.heads.layers()[0].weight.val();
        w.into_data().convert::<f32>().try_to_vec::<f32>().unwrap()
    }

    #[test]
    fn a_flat_record_loads_into_the_typed_tree_and_a_current_one_is_left_alone() {
        let device = Device::flex();
        let separate = PonNetConfig::new()
            .with_input_size(32)
            .with_shared_backbone(false);
        for config in [Preset::Tiny.config(), separate] {
            let trained = config.init(&device);
            let flat = flat_record(&trained);
            let fresh = config.init(&device);
            assert_ne!(first_weight(&fresh), first_weight(&trained));
            let upgraded = upgrade_record(&flat, &fresh)
                .unwrap()
                .expect("a flat record");
            let record = ModuleRecord::from_bytes(Bytes::from_bytes_vec(upgraded)).unwrap();
            let loaded = fresh.try_load_record(record).unwrap();
            assert_eq!(first_weight(&loaded), first_weight(&trained));
            let current = trained.clone().into_record().into_bytes().unwrap().to_vec();
            assert!(upgrade_record(&current, &trained).unwrap().is_none());
        }
        let other = Preset::Tiny.config().init(&device);
        // ResNet-50's bottleneck blocks have no place in a ResNet-18 PonNet.
        let resnet50 = Preset::Type1Depth.config().with_input_size(32);
        let flat = flat_record(&resnet50.init(&device));
        match upgrade_record(&flat, &other) {
            Err(e) => assert!(
                matches!(&e, UpgradeError::Unplaced(name) if name.contains("Bottleneck")),
                "{e}"
            ),
            Ok(_) => panic!("a ResNet-50 record upgraded into a ResNet-18 model"),
        }
    }

    #[test]
    fn typed_paths_map_back_to_the_flat_tree() {
        let cases = [
            (
                "streams.Two.backbone.Shared.layer1.0.Basic.conv1.weight",
                "backbone.layer1.0.Basic.conv1.weight",
            ),
            (
                "streams.Two.backbone.Separate.rgb.bn1.gamma",
                "backbone.bn1.gamma",
            ),
            (
                "streams.Two.backbone.Separate.depth.bn1.gamma",
                "backbone_depth.bn1.gamma",
            ),
            (
                "streams.Two.fusion.SelfAttention.query.weight",
                "fusion.query.weight",
            ),
            (
                "streams.Attended.att_rgb.bn_att.beta",
                "att_rgb.bn_att.beta",
            ),
            ("streams.Plain.fc_rgb.bias", "fc_rgb.bias"),
            ("heads.PerType.type_heads.weight", "type_heads.weight"),
            ("heads.Any.head.2.weight", "head.2.weight"),
        ];
        for (typed, flat) in cases {
            assert_eq!(legacy_path(typed), flat, "{typed}");
        }
    }
}
