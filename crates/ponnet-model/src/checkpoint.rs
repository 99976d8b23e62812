//! PonNet checkpoints in the spec's "Reference checkpoint layout" (safetensors, PyTorch
//! names, Linear `[out, in]`), with the configuration stored in the file's metadata so that
//! one file is a complete, loadable model.

use std::collections::HashMap;
use std::io::Read;
use std::path::{Path, PathBuf};

use burn::tensor::Device;
use ponnet_resnet::torch_io::{self, KeyMap, LoadOptions, WeightsError};
use ponnet_resnet::{ResNet, torchvision_key_map};

use crate::config::PonNetConfig;
use crate::ponnet::PonNet;

/// Metadata key holding the JSON of the [`PonNetConfig`].
pub const CONFIG_METADATA_KEY: &str = "ponnet_config";

/// An error loading or saving a PonNet checkpoint; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// Tensor-level problem (unreadable file, missing / unexpected / mis-shaped keys).
    #[error(transparent)]
    Weights(#[from] WeightsError),
    /// The file carries no configuration, or an unreadable one.
    #[error("checkpoint {path} has no usable PonNet configuration: {message}")]
    Config {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
}

/// Reference-layout names ↔ Burn paths for a model of this configuration: the module tree
/// nests the streams under `streams.` and the head under `heads.` ([`crate::Streams`],
/// [`crate::Heads`]), the reference names them at the top.
pub fn reference_key_map(config: &PonNetConfig) -> KeyMap {
    let _ = config; // one map serves every variant: their names do not overlap
    // head is nn.Sequential(Linear, ReLU, Linear, ReLU, Linear): indices 0, 2, 4.
    let map = KeyMap::default()
        .rename_regex(r"^head\.2\.", "head.1.", r"^head\.1\.", "head.2.")
        .rename_regex(r"^head\.4\.", "head.2.", r"^head\.2\.", "head.4.")
        .extend(torchvision_key_map());
    // Separate backbones are a pair (`backbone.rgb`, `backbone.depth`) in the tree.
    map.rename_regex(
        r"^backbone_(rgb|depth)\.",
        "backbone.$1.",
        r"^backbone\.(rgb|depth)\.",
        "backbone_$1.",
    )
    .rename_regex(
        r"^(backbone|att_rgb|att_depth|fc_rgb|fc_depth|fusion)\.",
        "streams.$1.",
        r"^streams\.",
        "",
    )
    .rename_regex(
        r"^(head|type_heads|privileged_heads)\.",
        "heads.$1.",
        r"^heads\.",
        "",
    )
}

impl PonNet {
    /// Loads weights in the reference layout into this model (strict unless `options`
    /// ignores keys).
    pub fn load_reference(self, path: &Path, options: &LoadOptions) -> Result<Self, WeightsError> {
        let map = reference_key_map(self.config());
        let tensors = torch_io::read_tensors(path)?;
        let one_set = !tensors.keys().any(|k| k.ends_with(".running_mean_depth"));
        let apply = |model| torch_io::apply_tensors(model, tensors, &map, options, path);
        if !one_set {
            return apply(self);
        }
        // A file with one set of BatchNorm statistics (the PyTorch reference's): both streams
        // start from it.
        ResNet::load_one_set(self, PonNet::backbone_mut, apply)
    }

    /// Saves the weights in the reference layout, with the configuration in the metadata.
    /// Atomic: a crash leaves the previous file intact.
    pub fn save_reference(&self, path: &Path) -> Result<(), WeightsError> {
        let map = reference_key_map(self.config());
        let meta = HashMap::from([(CONFIG_METADATA_KEY.to_string(), self.config().to_json())]);
        torch_io::save_file_with_metadata(self, path, &map, meta)
    }

    /// Builds a model from a checkpoint written by [`PonNet::save_reference`]: the
    /// configuration comes from the file, or from `config` when given (needed for files
    /// made elsewhere, like the PyTorch reference's).
    pub fn from_checkpoint(
        path: &Path,
        config: Option<&PonNetConfig>,
        device: &Device,
    ) -> Result<Self, CheckpointError> {
        let config = match config {
            Some(c) => c.clone(),
            None => read_config(path)?,
        };
        config.check().map_err(|e| CheckpointError::Config {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        Ok(config
            .init(device)
            .load_reference(path, &LoadOptions::strict())?)
    }
}

impl PonNetConfig {
    /// The configuration as pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a config always serialises")
    }
}

/// Reads the [`PonNetConfig`] stored in a checkpoint's safetensors metadata (header only).
pub fn read_config(path: &Path) -> Result<PonNetConfig, CheckpointError> {
    let err = |message: String| CheckpointError::Config {
        path: path.to_path_buf(),
        message,
    };
    let mut file = std::fs::File::open(path).map_err(|e| err(e.to_string()))?;
    let mut len = [0u8; 8];
    file.read_exact(&mut len)
        .map_err(|e| err(format!("not a safetensors file ({e})")))?;
    let len = u64::from_le_bytes(len);
    if len > 100 << 20 {
        return Err(err(format!(
            "header of {len} bytes: not a safetensors file"
        )));
    }
    let mut header = vec![0u8; len as usize];
    file.read_exact(&mut header)
        .map_err(|e| err(format!("truncated header ({e})")))?;
    let header: serde_json::Value =
        serde_json::from_slice(&header).map_err(|e| err(format!("header is not JSON ({e})")))?;
    let json = header
        .get("__metadata__")
        .and_then(|m| m.get(CONFIG_METADATA_KEY))
        .and_then(|v| v.as_str())
        .ok_or_else(|| {
            err(format!(
                "no '{CONFIG_METADATA_KEY}' in the metadata; pass the configuration explicitly"
            ))
        })?;
    serde_json::from_str(json)
        .and_then(PonNetConfig::from_json_value)
        .map_err(|e| err(format!("invalid configuration JSON ({e})")))
}

impl PonNetConfig {
    /// Reads a configuration written by this ponnet or an older one: a field an older
    /// version did not have (Burn's `Config` requires every field) takes its default.
    pub fn from_json_value(mut value: serde_json::Value) -> Result<Self, serde_json::Error> {
        Self::fill_defaults(&mut value);
        serde_json::from_value(value)
    }

    /// Adds to `value` (a configuration's JSON object) the fields it lacks, with their
    /// defaults; anything else is left for deserialisation to judge.
    pub fn fill_defaults(value: &mut serde_json::Value) {
        let serde_json::Value::Object(fields) = value else {
            return;
        };
        if let Ok(serde_json::Value::Object(defaults)) = serde_json::to_value(Self::new()) {
            for (key, default) in defaults {
                fields.entry(key).or_insert(default);
            }
        }
    }
}
