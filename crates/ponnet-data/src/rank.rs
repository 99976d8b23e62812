//! Choosing where to place: candidate placing areas of one frame scored in one batched
//! forward and ranked by p(damaging collision), lowest first.

use burn::tensor::Device;
use ponnet_domain::{InvalidReason, Roi};
use ponnet_model::InferencePonNet;

use crate::preprocess::{Frame, frames_to_input, prepare_rois};

/// One scored candidate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RankedRoi {
    /// Its position in the candidates given.
    pub index: usize,
    /// The placing area.
    pub roi: Roi,
    /// p(damaging collision) at the model's temperature.
    pub p_dc: f32,
}

/// Why candidates could not be ranked.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RankError {
    /// No candidate was given.
    #[error("no candidate placing area to rank")]
    NoCandidates,
    /// The frame, or candidate `index`, is invalid (`index` 0 for the frame's own checks).
    #[error("candidate {index}: {reason}")]
    Invalid {
        /// The candidate.
        index: usize,
        /// The rule it breaks.
        reason: InvalidReason,
    },
    /// The model's output could not be read back.
    #[error("the model output cannot be read: {0}")]
    Output(String),
    /// The model gave a probability that is not one (a broken checkpoint or input).
    #[error("candidate {index}: the model gave p(DC) = {p}: no decision")]
    NotFinite {
        /// The candidate.
        index: usize,
        /// What it gave.
        p: f32,
    },
}

/// Grid candidates: squares of side `side` every `stride` pixels over a `width × height`
/// frame, row by row.
pub fn grid_rois(width: u32, height: u32, side: u32, stride: u32) -> Vec<Roi> {
    if side == 0 || stride == 0 || side > width || side > height {
        return Vec::new();
    }
    let xs = (0..=width - side).step_by(stride as usize);
    let ys = (0..=height - side).step_by(stride as usize);
    ys.flat_map(|y| {
        xs.clone().map(move |x| Roi {
            x,
            y,
            w: side,
            h: side,
        })
    })
    .collect()
}

/// Scores every candidate ROI of `frame` (its own `roi` is not used) in one batched
/// forward of `model` on `device` and returns them ranked by p(DC), lowest first (ties by
/// index).
pub fn rank_rois(
    model: &InferencePonNet,
    frame: &Frame<'_>,
    rois: &[Roi],
    device: &Device,
) -> Result<Vec<RankedRoi>, RankError> {
    if rois.is_empty() {
        return Err(RankError::NoCandidates);
    }
    let prepared = prepare_rois(frame, rois, model.config().input_size)
        .map_err(|(index, reason)| RankError::Invalid { index, reason })?;
    let p: Vec<f32> = model
        .predict(frames_to_input(&prepared, device))
        .p_dc
        .into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .map_err(|e| RankError::Output(format!("{e:?}")))?;
    let mut ranked = Vec::with_capacity(rois.len());
    for (index, (&roi, &p_dc)) in rois.iter().zip(&p).enumerate() {
        if !(p_dc.is_finite() && (0.0..=1.0).contains(&p_dc)) {
            return Err(RankError::NotFinite { index, p: p_dc });
        }
        ranked.push(RankedRoi { index, roi, p_dc });
    }
    ranked.sort_by(|a, b| a.p_dc.total_cmp(&b.p_dc).then(a.index.cmp(&b.index)));
    Ok(ranked)
}
