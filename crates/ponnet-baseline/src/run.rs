//! The baseline over a dataset: plane extraction per frame, rule tuned on the validation
//! split, then frozen for the evaluated split; debug images.

use std::path::Path;
use std::time::Instant;

use ponnet_domain::{Confusion, DataError, SampleRecord, Split, Splits, load_record_depth};
use rayon::prelude::*;
use serde::Serialize;

use crate::free_area::{FreeAreaRule, MARGINS, Placement, score_footprint};
use crate::planes::{PlaneParams, Segmentation, extract_planes};

/// Scores of one frame for every margin of [`MARGINS`].
pub fn frame_scores(
    root: &Path,
    r: &SampleRecord,
) -> Result<([f32; MARGINS.len()], Segmentation, f64), DataError> {
    let depth = load_record_depth(root, r)?;
    // The placement is scored inside the ROI: one outside the frame is the record's error.
    r.roi
        .check_inside(depth.width, depth.height)
        .map_err(|reason| DataError::Invalid {
            path: root.join(&r.rgb),
            reason,
        })?;
    let (w, h) = (depth.width as usize, depth.height as usize);
    // minSupport is 3000 points at 640×480; keep the same fraction of the frame.
    let params = PlaneParams {
        min_support: ((3000.0 * (w * h) as f64 / (640.0 * 480.0)) as usize).max(50),
        ..PlaneParams::default()
    };
    let t = Instant::now();
    let seg = extract_planes(&depth.data, w, h, r.intrinsics, &params);
    let ms = t.elapsed().as_secs_f64() * 1e3;
    let place = Placement {
        roi: r.roi,
        intrinsics: r.intrinsics,
        footprint: (r.target.w, r.target.l),
    };
    Ok((
        MARGINS.map(|m| score_footprint(&seg, &place, m).score()),
        seg,
        ms,
    ))
}

/// The baseline's figures, in the shape of `ponnet evaluate --json`.
#[derive(Debug, Clone, Serialize)]
pub struct BaselineReport {
    /// Evaluated split.
    pub split: String,
    /// Samples.
    pub samples: usize,
    /// Accuracy.
    pub accuracy: f64,
    /// Majority-class rate of the split.
    pub majority_rate: f64,
    /// `[true][predicted]`, 0 = NDC.
    pub confusion: [[u64; 2]; 2],
    /// The rule tuned on the validation split.
    pub rule: FreeAreaRule,
    /// Mean plane-extraction time per frame, ms.
    pub ms_per_frame: f64,
    /// Each evaluated sample's id and whether the rule got it right, in the split's order
    /// (for paired comparisons; not in the JSON).
    #[serde(skip)]
    pub correct: Vec<(String, bool)>,
}

/// Tunes on `valid`, evaluates on `split` of the dataset `splits` was read from.
pub fn run_baseline(
    splits: &Splits,
    split: Split,
    mut progress: impl FnMut(usize) + Send,
) -> Result<BaselineReport, DataError> {
    let root = splits.root();
    let why = format!("the baseline is tuned on valid and scored on {split}");
    let get = |s: Split| splits.require(s, &why);
    let score_all = |recs: &[(usize, SampleRecord)]| -> Result<Vec<([f32; MARGINS.len()], u8, f64)>, DataError> {
        recs.par_iter().map(|(_, r)| frame_scores(root, r).map(|(s, _, ms)| (s, r.labels.any, ms))).collect()
    };
    let valid = score_all(get(Split::Valid)?)?;
    progress(valid.len());
    let rule = FreeAreaRule::tune(
        &valid.iter().map(|v| v.0).collect::<Vec<_>>(),
        &valid.iter().map(|v| v.1).collect::<Vec<_>>(),
    );
    let eval = if split == Split::Valid {
        valid.clone()
    } else {
        score_all(get(split)?)?
    };
    progress(eval.len());
    let mut confusion = Confusion::default();
    let mut correct = Vec::with_capacity(eval.len());
    for ((s, t, _), (_, r)) in eval.iter().zip(get(split)?) {
        let decided = rule.decide(s) as u8;
        confusion.add(*t as usize, decided as usize);
        correct.push((r.id.clone(), decided == *t));
    }
    let n = eval.len();
    let all: Vec<f64> = valid.iter().chain(eval.iter()).map(|v| v.2).collect();
    Ok(BaselineReport {
        split: split.to_string(),
        samples: n,
        accuracy: confusion.accuracy(),
        majority_rate: confusion.majority_rate(),
        confusion: confusion.m,
        rule,
        ms_per_frame: all.iter().sum::<f64>() / all.len().max(1) as f64,
        correct,
    })
}

/// A debug image: planes in colours (the support plane green), the ROI in white and the
/// footprint's projected outline in red.
pub fn debug_image(seg: &Segmentation, place: &Placement, margin: f32) -> image::RgbImage {
    let palette = [
        [230, 25, 75],
        [60, 180, 245],
        [255, 225, 25],
        [245, 130, 48],
        [145, 30, 180],
        [70, 240, 240],
        [240, 50, 230],
        [0, 128, 128],
    ];
    let support = crate::free_area::support_plane(seg, place.roi);
    let mut img = image::RgbImage::from_fn(seg.width as u32, seg.height as u32, |u, v| {
        let i = v as usize * seg.width + u as usize;
        match seg.labels[i] {
            l if l >= 0 && Some(l as usize) == support => image::Rgb([40, 200, 60]),
            l if l >= 0 => image::Rgb(palette[l as usize % palette.len()]),
            _ if seg.points[i].is_none() => image::Rgb([0, 0, 0]),
            _ => image::Rgb([90, 90, 90]),
        }
    });
    let r = place.roi;
    for u in r.x..r.x + r.w {
        for v in [r.y, r.y + r.h - 1] {
            img.put_pixel(
                u.min(img.width() - 1),
                v.min(img.height() - 1),
                image::Rgb([255, 255, 255]),
            );
        }
    }
    for v in r.y..r.y + r.h {
        for u in [r.x, r.x + r.w - 1] {
            img.put_pixel(
                u.min(img.width() - 1),
                v.min(img.height() - 1),
                image::Rgb([255, 255, 255]),
            );
        }
    }
    let s = score_footprint(seg, place, margin);
    if let Some(k) = s.support {
        // Outline: sample the footprint border on the plane and project it.
        let kk = place.intrinsics;
        let Some(crate::free_area::FootprintFrame { p0, e1, e2 }) =
            crate::free_area::footprint_frame(&seg.planes[k], place)
        else {
            return img;
        };
        let (hx, hy) = (
            place.footprint.0 / 2.0 + margin,
            place.footprint.1 / 2.0 + margin,
        );
        for i in 0..400 {
            let f = i as f32 / 100.0;
            let (a, b) = match i / 100 {
                0 => (-hx + 2.0 * hx * (f - 0.0), -hy),
                1 => (hx, -hy + 2.0 * hy * (f - 1.0)),
                2 => (hx - 2.0 * hx * (f - 2.0), hy),
                _ => (-hx, hy - 2.0 * hy * (f - 3.0)),
            };
            let q = [0, 1, 2].map(|c| p0[c] + a * e1[c] + b * e2[c]);
            let (u, v) = (q[0] / q[2] * kk.fx + kk.cx, q[1] / q[2] * kk.fy + kk.cy);
            if u >= 0.0 && v >= 0.0 && (u as u32) < img.width() && (v as u32) < img.height() {
                img.put_pixel(u as u32, v as u32, image::Rgb([255, 0, 0]));
            }
        }
    }
    img
}
