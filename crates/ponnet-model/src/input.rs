//! What goes into PonNet, and the labels that come with a training batch.

use burn::tensor::{Int, Tensor};

/// One batch of model input (docs/model.md "Inputs").
#[derive(Debug, Clone)]
pub struct PonNetInput {
    /// RGB of the placing area, ImageNet-normalised. `[B, 3, S, S]`
    pub x_r: Tensor<4>,
    /// Surface-normal image of the depth, ImageNet-normalised. `[B, 3, S, S]`
    pub x_d: Tensor<4>,
    /// Heuristic vector: target width, height, length, camera height (metres). `[B, 4]`
    pub x_h: Tensor<2>,
}

/// Labels of a batch. Class 0 = NDC, 1 = DC.
#[derive(Debug, Clone)]
pub struct PonNetTargets {
    /// Any damaging collision. `[B]`
    pub any: Tensor<1, Int>,
    /// AO, TO, OO, OD labels, for models with per-type heads. `[B, 4]`
    pub types: Option<Tensor<2, Int>>,
    /// The simulator's privileged labels, for models with auxiliary heads (when every
    /// sample of the batch has them).
    pub privileged: Option<PrivilegedTargets>,
    /// Where the damaging contacts' obstacles are in the input, for supervising the
    /// attention maps (when every sample of the batch has an instance mask).
    pub involved: Option<InvolvedTargets>,
}

/// A batch's involved-body masks at input resolution: the attention maps' targets
/// (`lambda_attention`, beyond the paper). `cells` is 1 where the model's `S × S` input
/// shows an obstacle of a damaging contact; `weight` is 1 for the samples whose maps are
/// supervised (damaging collisions with an involved body in view), 0 for the others.
#[derive(Debug, Clone)]
pub struct InvolvedTargets {
    /// Involved pixels (1) and others (0). `[B, 1, S, S]`
    pub cells: Tensor<4>,
    /// Which samples' maps are supervised. `[B]`
    pub weight: Tensor<1>,
}

impl InvolvedTargets {
    /// The targets of `masks` (one per sample, each `S × S` row-major; `None`: not
    /// supervised) on `device`.
    ///
    /// # Panics
    /// If a mask is not `size²` long.
    pub fn of(masks: &[Option<&[bool]>], size: usize, device: &burn::tensor::Device) -> Self {
        use burn::tensor::TensorData;
        let b = masks.len();
        let mut cells = Vec::with_capacity(b * size * size);
        for mask in masks {
            match mask {
                Some(m) => {
                    assert_eq!(m.len(), size * size, "an involved mask of side {size}");
                    cells.extend(m.iter().map(|&c| c as u8 as f32));
                }
                None => cells.extend(std::iter::repeat_n(0.0, size * size)),
            }
        }
        let weight: Vec<f32> = masks.iter().map(|m| m.is_some() as u8 as f32).collect();
        Self {
            cells: Tensor::from_data(TensorData::new(cells, [b, 1, size, size]), device),
            weight: Tensor::from_data(TensorData::new(weight, [b]), device),
        }
    }
}

/// A batch's privileged labels ([`ponnet_domain::Privileged`]), as the auxiliary heads'
/// targets.
#[derive(Debug, Clone)]
pub struct PrivilegedTargets {
    /// `ln(1 + v / 0.1 m/s)` of the peak contact speed per type, AO, TO, OO, OD. `[B, 4]`
    pub peak_speeds: Tensor<2>,
    /// Whether the swept path hits an obstacle (class 1). `[B]`
    pub swept_path_hit: Tensor<1, Int>,
    /// `ln(1 + d / 1 cm)` of the most-displaced obstacle's travel. `[B]`
    pub max_displacement: Tensor<1>,
    /// The phase of the first damaging collision ([`ponnet_domain::DcPhase::index`]). `[B]`
    pub dc_phase: Tensor<1, Int>,
}

/// The speed (m/s) and the travel (m) the privileged regression targets are scaled by.
pub const PRIVILEGED_SCALES: (f32, f32) = (0.1, 0.01);

impl PrivilegedTargets {
    /// The targets of `labels` (one per sample) on `device`.
    pub fn of(labels: &[ponnet_domain::Privileged], device: &burn::tensor::Device) -> Self {
        use burn::tensor::TensorData;
        let b = labels.len();
        let (speed, travel) = PRIVILEGED_SCALES;
        let speeds: Vec<f32> = labels
            .iter()
            .flat_map(|l| l.peak_speeds.map(|v| (v / speed).ln_1p()))
            .collect();
        let hit: Vec<i64> = labels.iter().map(|l| l.swept_path_hit as i64).collect();
        let moved: Vec<f32> = labels
            .iter()
            .map(|l| (l.max_displacement / travel).ln_1p())
            .collect();
        let phase: Vec<i64> = labels.iter().map(|l| l.dc_phase.index() as i64).collect();
        Self {
            peak_speeds: Tensor::from_data(TensorData::new(speeds, [b, 4]), device),
            swept_path_hit: Tensor::from_data(TensorData::new(hit, [b]), device),
            max_displacement: Tensor::from_data(TensorData::new(moved, [b]), device),
            dc_phase: Tensor::from_data(TensorData::new(phase, [b]), device),
        }
    }
}
