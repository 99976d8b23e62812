//! Attention measured against where the damaging collision happens: on the DC samples of a
//! split whose simulator wrote instance masks and contacts (docs/dataset-format.md), the
//! pointing game and the attention mass on the involved bodies for `att_r` and `att_d`
//! against a centre prior and a uniform map ([`ponnet_data::pointing`]), deletion and
//! insertion curves of p(DC) ([`curve_frames`], [`area`]), and overlays marking the
//! involved bodies.
//!
//! Maps are scored as [`InferencePonNet::predict`] gives them to a robot: upsampled to the
//! input's `S × S`, where the involved cells are sampled from the mask.

mod curves;
mod overlay;
mod report;

use std::path::{Path, PathBuf};

use ponnet_data::pointing::{self, InvolvedCells, PointingScore};
use ponnet_data::{
    DataError, PonNetSample, PreparedFrame, SampleRecord, Split, Splits, frames_to_input,
    load_record_sizes, map_values, preprocess::crop_resize, shuffle,
};
use ponnet_model::{AttentionKind, InferencePonNet};

pub use curves::{CurveKind, Order, Stream, area, curve_frames, pixel_order};
pub use overlay::{marked_overlay, side_by_side};
pub use report::{AreaTest, AttentionReport, CurveSummary, MapName, MapScore, PointingTest};

use burn::tensor::Device;

/// What `ponnet attention-eval` measures, and how much of it.
#[derive(Debug, Clone)]
pub struct AttentionEvalConfig {
    /// The split whose DC samples are scored.
    pub split: Split,
    /// Pointing-game tolerance in input pixels; `None`: the usual 15 px at 224², scaled to
    /// the input side.
    pub tolerance: Option<usize>,
    /// Scored samples (the first ones) whose deletion and insertion curves are computed.
    pub curve_samples: usize,
    /// Steps of each curve (removed fractions 0, 1/steps, …, 1).
    pub steps: usize,
    /// Scored samples (the first ones) written as overlays.
    pub overlays: usize,
    /// Seed of the random pixel orders and of the bootstrap.
    pub seed: u64,
}

impl Default for AttentionEvalConfig {
    fn default() -> Self {
        Self {
            split: Split::Test,
            tolerance: None,
            curve_samples: 200,
            steps: 8,
            overlays: 8,
            seed: 0,
        }
    }
}

/// Why an attention evaluation could not be made; each names the file, flag or sample.
#[derive(Debug, thiserror::Error)]
pub enum AttentionError {
    /// Unreadable data, or a record without a mask.
    #[error(transparent)]
    Data(#[from] DataError),
    /// A type1/type2 model has no map to measure.
    #[error("the model has no attention branch (attention {0:?}): there is no map to measure")]
    NoAttention(AttentionKind),
    /// No DC sample shows an involved body inside its ROI.
    #[error(
        "{data}: no damaging-collision sample of the {split} split shows an involved body inside its ROI"
    )]
    NoSamples {
        /// The dataset.
        data: PathBuf,
        /// The split.
        split: Split,
    },
    /// The model gave a NaN or infinite output.
    #[error("sample '{0}': the model output is not finite: the checkpoint or the input is broken")]
    NotFinite(String),
    /// A flag out of its range.
    #[error("--{flag} {value}: {rule}")]
    Flag {
        /// The flag's name.
        flag: &'static str,
        /// Its value.
        value: usize,
        /// The rule it breaks.
        rule: &'static str,
    },
    /// An output file or folder could not be written.
    #[error(transparent)]
    File(#[from] ponnet_fs::FileError),
    /// A plot or overlay could not be written.
    #[error(transparent)]
    Plot(#[from] crate::plots::PlotError),
    /// The report does not serialise.
    #[error("cannot serialise the attention report: {0}")]
    Report(#[from] serde_json::Error),
}

/// A scored sample kept for its curves or its overlay.
struct Kept {
    record: SampleRecord,
    sample: PonNetSample,
    maps: [Option<Vec<f32>>; 2],
}

/// Per-sample results of the pointing pass, in [`MapName::ALL`] order.
#[derive(Default)]
struct Scores {
    hits: [Vec<f64>; 4],
    mass: [Vec<f64>; 4],
    /// Per scored sample: the fusion's `(α_r, α_d)`, when the model fuses with weights.
    alpha: Vec<(f64, f64)>,
    dc_samples: usize,
    not_in_view: usize,
}

/// Samples decoded and scored per model call.
const BATCH: usize = 16;

/// Evaluates `model`'s attention maps on the DC samples of `cfg.split` of the dataset at
/// `data`, writes overlays under `out/overlays`, and returns the report (the caller writes
/// it: [`AttentionReport::write`]). `progress` gets the number of samples done, pointing
/// pass then curves.
pub fn attention_eval(
    model: &InferencePonNet,
    data: &Path,
    cfg: &AttentionEvalConfig,
    out: &Path,
    device: &Device,
    progress: &mut dyn FnMut(Phase, usize),
) -> Result<AttentionReport, AttentionError> {
    cfg.check()?;
    let size = model.config().input_size;
    let tolerance = cfg.tolerance.unwrap_or((15 * size + 112) / 224);
    let splits = Splits::open(data, crate::SPLIT_SEED)?;
    let records: Vec<SampleRecord> = splits
        .require(cfg.split, "")?
        .iter()
        .filter(|(_, r)| r.labels.any == 1)
        .map(|(_, r)| r.clone())
        .collect();
    let keep = cfg.curve_samples.max(cfg.overlays);
    let (scores, kept) = score_all(model, data, &records, tolerance, keep, device, progress)?;
    if scores.hits[0].is_empty() && scores.hits[1].is_empty() {
        return Err(AttentionError::NoSamples {
            data: data.to_path_buf(),
            split: cfg.split,
        });
    }
    let overlays = write_overlays(data, &kept[..cfg.overlays.min(kept.len())], out)?;
    let curve_set = &kept[..cfg.curve_samples.min(kept.len())];
    let areas = run_curves(model, curve_set, cfg, device, progress)?;
    Ok(report::summarise(
        data,
        cfg,
        size,
        tolerance,
        &scores,
        &areas,
        curve_set.len(),
        overlays,
    ))
}

/// Which pass `progress` is counting.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Pointing game and mass share (DC samples read).
    Pointing,
    /// Deletion and insertion curves (samples done).
    Curves,
}

impl AttentionEvalConfig {
    /// The flags' rules: `--steps` within 1..=64, `--tolerance` at most 1024 pixels.
    pub fn check(&self) -> Result<(), AttentionError> {
        let flag = |flag, value, rule| Err(AttentionError::Flag { flag, value, rule });
        if !(1..=64).contains(&self.steps) {
            return flag("steps", self.steps, "must be within 1..=64");
        }
        if let Some(t) = self.tolerance.filter(|t| *t > 1024) {
            return flag("tolerance", t, "must be at most 1024 pixels");
        }
        Ok(())
    }
}

/// The pointing pass over `records` (DC samples) in batches: every map scored, the first
/// `keep` scored samples kept with their maps.
fn score_all(
    model: &InferencePonNet,
    data: &Path,
    records: &[SampleRecord],
    tolerance: usize,
    keep: usize,
    device: &Device,
    progress: &mut dyn FnMut(Phase, usize),
) -> Result<(Scores, Vec<Kept>), AttentionError> {
    let mut scores = Scores {
        dc_samples: records.len(),
        ..Default::default()
    };
    let mut kept = Vec::new();
    let size = model.config().input_size;
    let centre = pointing::centre_prior(size);
    for chunk in records.chunks(BATCH) {
        let mut batch = Vec::new();
        for record in chunk {
            let sample = load_record_sizes(data, record, &[size])?.remove(0);
            let Some(involved) = sample.involved.clone() else {
                return Err(pointing::missing_mask(data, record).into());
            };
            if !involved.any() {
                scores.not_in_view += 1;
                continue;
            }
            batch.push((record, sample, involved));
        }
        progress(Phase::Pointing, chunk.len());
        if batch.is_empty() {
            continue;
        }
        let frames: Vec<PreparedFrame> = batch.iter().map(|(_, s, _)| s.frame.clone()).collect();
        let (maps, alpha) = predict_maps(model, &frames, device, &batch[0].1.id)?;
        scores.alpha.extend(alpha);
        for (k, (record, sample, involved)) in batch.into_iter().enumerate() {
            let own = [maps[0].as_ref(), maps[1].as_ref()].map(|m| m.map(|m| m[k].clone()));
            let uniform = pointing::uniform(&involved, tolerance);
            let all = [own[0].as_deref(), own[1].as_deref(), Some(&centre[..])];
            for (i, map) in all.into_iter().enumerate() {
                if let Some(map) = map {
                    push(&mut scores, i, score(map, &involved, tolerance)?);
                }
            }
            push(&mut scores, 3, uniform);
            if kept.len() < keep {
                kept.push(Kept {
                    record: record.clone(),
                    sample,
                    maps: own,
                });
            }
        }
    }
    Ok((scores, kept))
}

fn push(scores: &mut Scores, i: usize, s: PointingScore) {
    scores.hits[i].push(s.hit);
    scores.mass[i].push(s.mass_share);
}

fn score(
    map: &[f32],
    involved: &InvolvedCells,
    tolerance: usize,
) -> Result<PointingScore, AttentionError> {
    pointing::score(map, involved, tolerance).map_err(|reason| {
        AttentionError::Data(DataError::Invalid {
            path: PathBuf::from("attention map"),
            reason,
        })
    })
}

/// Maps of each frame, `None` for one the model lacks.
type Maps = [Option<Vec<Vec<f32>>>; 2];

/// `att_r` and `att_d` of each frame (`S × S` each) and the fusion weights `(α_r, α_d)` of
/// each (none without self-attention fusion); an error when the model has neither map or
/// its output is not finite.
fn predict_maps(
    model: &InferencePonNet,
    frames: &[PreparedFrame],
    device: &Device,
    first_id: &str,
) -> Result<(Maps, Vec<(f64, f64)>), AttentionError> {
    let pred = model.predict(frames_to_input(frames, device));
    if pred.att_r.is_none() && pred.att_d.is_none() {
        return Err(AttentionError::NoAttention(model.config().attention));
    }
    let plane = frames[0].size * frames[0].size;
    let split =
        |m| map_values(m).map(|v: Vec<f32>| v.chunks_exact(plane).map(<[f32]>::to_vec).collect());
    let alpha: Vec<f32> =
        map_values(pred.output.alpha.map(|a| a.unsqueeze::<4>())).unwrap_or_default();
    let maps = [split(pred.att_r), split(pred.att_d)];
    let finite = maps
        .iter()
        .flatten()
        .flatten()
        .flatten()
        .all(|v: &f32| v.is_finite());
    if !finite || alpha.iter().any(|a| !a.is_finite()) {
        return Err(AttentionError::NotFinite(first_id.to_string()));
    }
    let alpha = alpha
        .chunks_exact(2)
        .map(|a| (a[0] as f64, a[1] as f64))
        .collect();
    Ok((maps, alpha))
}

/// p(DC) of each frame, checked finite.
fn p_dc(
    model: &InferencePonNet,
    frames: &[PreparedFrame],
    device: &Device,
    id: &str,
) -> Result<Vec<f64>, AttentionError> {
    let p: Vec<f32> = model
        .predict(frames_to_input(frames, device))
        .p_dc
        .into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .map_err(|_| AttentionError::NotFinite(id.to_string()))?;
    if p.iter().any(|v| !v.is_finite()) {
        return Err(AttentionError::NotFinite(id.to_string()));
    }
    Ok(p.into_iter().map(f64::from).collect())
}

/// Per stream, order and kind: each curve sample's p(DC) at every step.
pub(crate) type CurveValues = Vec<((Stream, Order, CurveKind), Vec<Vec<f64>>)>;

/// Deletion and insertion curves of every kept sample, for each stream the model has a map
/// of, in the orders of [`Order::ALL`]; one model call per sample and stream.
fn run_curves(
    model: &InferencePonNet,
    kept: &[Kept],
    cfg: &AttentionEvalConfig,
    device: &Device,
    progress: &mut dyn FnMut(Phase, usize),
) -> Result<CurveValues, AttentionError> {
    let mut values: CurveValues = Vec::new();
    let size = model.config().input_size;
    let centre = pointing::centre_prior(size);
    for (n, k) in kept.iter().enumerate() {
        let mut tie: Vec<usize> = (0..size * size).collect();
        shuffle(
            &mut tie,
            cfg.seed ^ (n as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
        );
        for (stream, map) in Stream::ALL.into_iter().zip(&k.maps) {
            let Some(map) = map else { continue };
            let orders = [
                pixel_order(map, &tie),
                pixel_order(&centre, &tie),
                tie.clone(),
            ];
            let mut frames = Vec::new();
            let mut keys = Vec::new();
            for (order, pixels) in Order::ALL.into_iter().zip(&orders) {
                for kind in CurveKind::ALL {
                    frames.extend(curve_frames(
                        &k.sample.frame,
                        stream,
                        pixels,
                        kind,
                        cfg.steps,
                    ));
                    keys.push((stream, order, kind));
                }
            }
            let p = p_dc(model, &frames, device, &k.sample.id)?;
            for (key, curve) in keys.into_iter().zip(p.chunks_exact(cfg.steps + 1)) {
                match values.iter_mut().find(|(k, _)| *k == key) {
                    Some((_, v)) => v.push(curve.to_vec()),
                    None => values.push((key, vec![curve.to_vec()])),
                }
            }
        }
        progress(Phase::Curves, 1);
    }
    Ok(values)
}

/// One PNG per kept sample under `out/overlays`: RGB with `att_r` and normals with `att_d`
/// at the ROI's resolution, involved bodies outlined, the placing point crossed.
fn write_overlays(data: &Path, kept: &[Kept], out: &Path) -> Result<Vec<PathBuf>, AttentionError> {
    let dir = out.join("overlays");
    ponnet_fs::create_dir_all(&dir)?;
    let mut written = Vec::new();
    for k in kept {
        let size = k.sample.frame.size;
        let roi = k.record.roi;
        let side = (roi.w.max(roi.h) as usize).clamp(size, ponnet_data::preprocess::MAX_INPUT_SIZE);
        let full = load_record_sizes(data, &k.record, &[side])?.remove(0);
        let Some(involved) = full.involved else {
            return Err(pointing::missing_mask(data, &k.record).into());
        };
        let full = full.frame;
        let whole = ponnet_data::Roi {
            x: 0,
            y: 0,
            w: size as u32,
            h: size as u32,
        };
        let panels: Vec<_> = [(&full.rgb, &k.maps[0]), (&full.normals, &k.maps[1])]
            .into_iter()
            .filter_map(|(img, map)| {
                let up = crop_resize(map.as_ref()?, size, size, whole, side);
                Some(marked_overlay(img, Some(&up), &involved))
            })
            .collect();
        let path = dir.join(format!("{}.png", k.record.id));
        crate::plots::save_image(&side_by_side(&panels), &path)?;
        written.push(path);
    }
    Ok(written)
}
