//! torchvision checkpoints for [`ResNet`]: load (safetensors or `.pth`) and save, in
//! torchvision's key names.

use std::path::Path;

use burn::store::{bridge, burn_pack::Tensor as PackTensor};
use burn::tensor::{Tensor, TensorData};

use crate::resnet::ResNet;
use crate::torch_io::{self, KeyMap, LoadOptions, WeightsError};

/// torchvision key ↔ Burn path: `downsample` is an `nn.Sequential(conv, bn)` there.
pub fn torchvision_key_map() -> KeyMap {
    KeyMap::default()
        .rename("downsample.0.", "downsample.conv.")
        .rename("downsample.1.", "downsample.bn.")
}

/// What to accept when a torchvision checkpoint does not fit the model exactly.
#[derive(Debug, Clone, Default)]
pub struct TorchvisionLoad {
    /// Key-level strictness; use `ignoring(r"^fc\.")` for a different class count or a
    /// backbone without classifier.
    pub options: LoadOptions,
    /// For a model with 6 input channels (RGBD early fusion) and a 3-channel checkpoint:
    /// initialise `conv1` as `[W, W] / 2`, so an input whose depth half equals its RGB half
    /// gives the pretrained activations.
    pub conv1_from_rgb: bool,
}

impl TorchvisionLoad {
    /// Every key must match.
    pub fn strict() -> Self {
        Self::default()
    }

    /// For a backbone: the `fc.*` keys are neither required nor loaded.
    pub fn backbone() -> Self {
        Self {
            options: LoadOptions::strict()
                .ignoring(r"^fc\.")
                .expect("a constant, valid regex"),
            conv1_from_rgb: false,
        }
    }

    /// Also build a 6-channel `conv1` from a 3-channel checkpoint.
    pub fn with_conv1_from_rgb(mut self) -> Self {
        self.conv1_from_rgb = true;
        self
    }
}

impl ResNet {
    /// Loads torchvision weights from `path` (`.safetensors`, `.pth`, `.pt`).
    pub fn load_torchvision(
        self,
        path: &Path,
        how: &TorchvisionLoad,
    ) -> Result<Self, WeightsError> {
        let mut tensors = torch_io::read_tensors(path)?;
        if how.conv1_from_rgb
            && self.in_channels() == 6
            && let Some(w) = tensors
                .get("conv1.weight")
                .filter(|t| t.shape.as_slice().len() == 4 && t.shape.as_slice()[1] == 3)
        {
            let expanded = repeat_rgb_filters(w, &self.conv1.weight.device(), path)?;
            tensors.insert("conv1.weight".into(), expanded);
        }
        // torchvision's layout has one set of BatchNorm statistics: both streams of a
        // network with depth statistics start from it.
        ResNet::load_one_set(
            self,
            |net| net,
            |net| torch_io::apply_tensors(net, tensors, &torchvision_key_map(), &how.options, path),
        )
    }

    /// Saves in torchvision's names (`fc.*` only if the model has a classifier).
    pub fn save_torchvision(&self, path: &Path) -> Result<(), WeightsError> {
        // torchvision's layout: the (RGB) running statistics only.
        torch_io::save_file(
            &self.clone().without_depth_statistics(),
            path,
            &torchvision_key_map(),
        )
    }
}

/// torchvision's RGB stem filters repeated over a 6-channel stem and halved, so an input
/// whose two 3-channel halves agree gets the RGB model's response.
fn repeat_rgb_filters(
    w: &PackTensor,
    device: &burn::tensor::Device,
    path: &Path,
) -> Result<PackTensor, WeightsError> {
    let data: TensorData = bridge::to_data(w).map_err(|e| WeightsError::Read {
        path: path.into(),
        message: e.to_string(),
    })?;
    let t: Tensor<4> = Tensor::from_data(data.convert::<f32>(), device);
    let six = Tensor::cat(vec![t.clone(), t], 1).mul_scalar(0.5);
    Ok(bridge::from_data(
        six.into_data(),
        "conv1.weight".into(),
        None,
    ))
}
